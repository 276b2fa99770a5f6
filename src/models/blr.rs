//! Bayesian linear regression over a feature map: f_a(x) = w_aᵀφ(x) with a Gaussian
//! weight posterior w_a ~ N(μ_a, Σ_a) per output (independent across outputs), and
//! observations y_a = f_a(x) + ε, ε ~ N(0, σ²_n,a).
//!
//! Exact moments for x ~ N(m, s), from the feature moments E\[φ\], Cov\[φ\] and
//! s⁻¹Cov\[x, φ\] ([`Features::moments`]):
//!
//! * M_a = μ_aᵀE\[φ\];
//! * S_ab = μ_aᵀCov\[φ\]μ_b + [a = b] tr(Σ_a E\[φφᵀ\]), with tr(Σ_a E\[φφᵀ\]) =
//!   tr(Σ_a Cov\[φ\]) + E\[φ\]ᵀΣ_a E\[φ\] (the weight uncertainty; no observation noise, as
//!   the GP's moments);
//! * s⁻¹Cov\[x, f_a\] = s⁻¹Cov\[x, φ\] μ_a.
//!
//! Written over any scalar: dual numbers give every derivative. With linear features
//! on linear-Gaussian data the moments are the Kalman prediction. In f64
//! ([`ExactMoments::propagate`]) the F×F pair loop of random Fourier features runs
//! vectorised, with a hand-derived adjoint ([`blr_adjoint`](super::blr_adjoint)).
//! RBF features are the GP's SE kernels at the centres, and a BLR over them has the
//! GP's moment formulas with β_a = μ_a and the variance term tr(Σ_a Q_aa)
//! ([`VarianceTerm::Weights`]): its f64 moments and their Jacobian are the GP's
//! fast moment matching ([`MomentMatcher`]), its generic moments the kernel
//! expectations the GP's generic path also uses, so both models share one
//! implementation of each; tests check each fast path against the generic one.

use super::blr_adjoint::{BlrRffAdjoint, PairExponentials};
use super::fast_moments::MomentMatcher;
use super::features::{FeatureMoments, FeatureSpec, Features, RffPhases};
use super::moment_matching::{GpSummary, VarianceTerm};
use super::workspace_pool::WorkspacePool;
use crate::belief::{Gaussian, Moments};
use crate::derivatives::{MomentAdjoint, MomentJacobian};
use crate::error::{Error, Result};
use crate::linalg::vexp::Arith;
use crate::linalg::{SimdLevel, check_finite, check_psd};
use crate::node::{Evaluate, ExactMoments, Node, Prediction, check_input, check_point};
use crate::scalar::Scalar;
use crate::transforms::{LANES, SineColumn, SineColumns, SineKernel, padded};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Everything a [`Blr`] is rebuilt from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlrData {
    /// The feature map φ.
    pub features: Features,
    /// F×E posterior weight means (column a = μ_a).
    pub weight_mean: DMatrix<f64>,
    /// E posterior weight covariances Σ_a (F×F each).
    pub weight_cov: Vec<DMatrix<f64>>,
    /// Observation noise variances σ²_n,a (E), not part of the moments.
    pub noise_var: DVector<f64>,
}

impl BlrData {
    /// Checks sizes, finiteness, symmetric PSD weight covariances and positive noise.
    pub fn validate(&self) -> Result<()> {
        let f = self.features.len();
        let (rows, e) = self.weight_mean.shape();
        if rows != f {
            return Err(Error::dims("BLR weight means (rows = features)", f, rows));
        }
        if e == 0 {
            return Err(Error::invalid("BLR weight means", "no outputs"));
        }
        if self.weight_cov.len() != e {
            return Err(Error::dims(
                "BLR weight covariances (one per output)",
                e,
                self.weight_cov.len(),
            ));
        }
        if self.noise_var.len() != e {
            return Err(Error::dims(
                "BLR noise variances (one per output)",
                e,
                self.noise_var.len(),
            ));
        }
        check_finite("BLR weight means", self.weight_mean.as_slice())?;
        for (a, c) in self.weight_cov.iter().enumerate() {
            if c.nrows() != f || c.ncols() != f {
                return Err(Error::dims(
                    format!("BLR weight covariance of output {a}"),
                    f,
                    if c.nrows() != f { c.nrows() } else { c.ncols() },
                ));
            }
            check_psd(&format!("BLR weight covariance of output {a}"), c)?;
        }
        check_finite("BLR noise variances", self.noise_var.as_slice())?;
        if let Some((a, v)) = self.noise_var.iter().enumerate().find(|(_, v)| **v <= 0.0) {
            return Err(Error::invalid(
                "BLR noise variances",
                format!("output {a} has σ² = {v}, must be > 0"),
            ));
        }
        Ok(())
    }
}

/// A Bayesian linear regression node with E outputs (see the [module docs](self)).
///
/// Parameters ([`Node::params`]): none; the posterior is fixed once built (fitted by
/// evidence maximisation with [`Blr::fit`](crate::models::Blr::fit)).
///
/// ```
/// use nalgebra::{DMatrix, dmatrix, dvector};
/// use propel::models::{Blr, Features};
/// use propel::node::ExactMoments;
/// // f(x) = 2x + 1 with weight covariance 0.01 I
/// let blr = Blr::new(
///     Features::linear(1).unwrap(),
///     dmatrix![2.0; 1.0],
///     vec![DMatrix::identity(2, 2) * 0.01],
///     dvector![0.1],
/// )
/// .unwrap();
/// let mo = blr.moments(&dvector![0.5], &dmatrix![0.04]).unwrap();
/// assert!((mo.mean[0] - 2.0).abs() < 1e-12);
/// // 4·0.04 + 0.01·(0.5² + 0.04 + 1)
/// assert!((mo.cov[(0, 0)] - (0.16 + 0.01 * 1.29)).abs() < 1e-12);
/// assert!((mo.io[(0, 0)] - 2.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "BlrData", into = "BlrData")]
pub struct Blr {
    /// Shared with the adjoints a rollout keeps (the weight covariances are F×F each).
    data: Arc<BlrData>,
    /// The upper triangles of the weight covariances, column by column (column l holds
    /// rows 0..=l): what the fast paths read, half the memory of the full matrices.
    packed_cov: Arc<[Vec<f64>]>,
    /// For RBF features, the GP's fast moment matching laid out for this posterior
    /// (the kernels' expectations are the GP's: one implementation for both).
    rbf: Option<Arc<MomentMatcher>>,
    /// Scratch memory of the RBF path.
    pool: WorkspacePool,
}

/// Two BLRs are equal when their stored forms are (the rest is derived from them).
impl PartialEq for Blr {
    fn eq(&self, other: &Blr) -> bool {
        self.data == other.data
    }
}

impl TryFrom<BlrData> for Blr {
    type Error = Error;
    fn try_from(data: BlrData) -> Result<Self> {
        data.validate()?;
        let packed_cov = data.weight_cov.iter().map(pack_upper).collect();
        let rbf = rbf_summary(&data).map(|g| Arc::new(MomentMatcher::new(&g)));
        Ok(Blr {
            data: Arc::new(data),
            packed_cov,
            rbf,
            pool: WorkspacePool::default(),
        })
    }
}

/// For RBF features, the posterior as the GP's moment matching reads it: centres c_i
/// and unit signal variance for every output, weights β_a = μ_a and the variance term
/// tr(Σ_a Q_aa) ([`VarianceTerm::Weights`]); `None` for the other kinds.
fn rbf_summary(data: &BlrData) -> Option<GpSummary<f64>> {
    let FeatureSpec::Rbf {
        centres,
        log_lengthscales,
    } = data.features.spec()
    else {
        return None;
    };
    let (d, e) = (centres.ncols(), data.weight_mean.ncols());
    let mut log_hyp = DMatrix::zeros(d + 2, e);
    for a in 0..e {
        log_hyp.view_mut((0, a), (d, 1)).copy_from(log_lengthscales);
        log_hyp[(d + 1, a)] = 0.5 * data.noise_var[a].ln();
    }
    Some(GpSummary {
        centres: vec![centres.clone(); e],
        beta: data
            .weight_mean
            .column_iter()
            .map(|c| c.into_owned())
            .collect(),
        log_hyp,
        variance: VarianceTerm::Weights(data.weight_cov.clone()),
    })
}

/// The upper triangle of a square matrix, column by column, then zeros for the
/// padded loops of the pair contraction (which read up to a vector past a column).
fn pack_upper(m: &DMatrix<f64>) -> Vec<f64> {
    let f = m.nrows();
    let mut out = Vec::with_capacity(f * (f + 1) / 2 + LANES);
    for l in 0..f {
        out.extend_from_slice(&m.as_slice()[l * f..l * f + l + 1]);
    }
    out.resize(f * (f + 1) / 2 + LANES, 0.0);
    out
}

impl From<Blr> for BlrData {
    fn from(b: Blr) -> BlrData {
        Arc::unwrap_or_clone(b.data)
    }
}

impl Blr {
    /// A BLR node from its feature map and weight posterior.
    pub fn new(
        features: Features,
        weight_mean: DMatrix<f64>,
        weight_cov: Vec<DMatrix<f64>>,
        noise_var: DVector<f64>,
    ) -> Result<Blr> {
        Blr::try_from(BlrData {
            features,
            weight_mean,
            weight_cov,
            noise_var,
        })
    }

    /// The stored form.
    pub fn data(&self) -> &BlrData {
        &self.data
    }

    /// The feature map.
    pub fn features(&self) -> &Features {
        &self.data.features
    }

    /// The observation noise variances σ²_n,a.
    pub fn noise_var(&self) -> &DVector<f64> {
        &self.data.noise_var
    }
}

impl Node for Blr {
    fn name(&self) -> &'static str {
        "Blr"
    }
    fn input_dim(&self) -> usize {
        self.data.features.input_dim()
    }
    fn output_dim(&self) -> usize {
        self.data.weight_mean.ncols()
    }
    fn params(&self) -> Vec<f64> {
        Vec::new()
    }
}

impl ExactMoments for Blr {
    fn moments_with<T: Scalar>(
        &self,
        params: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(params), m, s)?;
        self.moments(m, s)
    }

    fn moments<T: Scalar>(&self, m: &DVector<T>, s: &DMatrix<T>) -> Result<Moments<T>> {
        check_input::<_, T>(self, None, m, s)?;
        Ok(self.combine(self.data.features.moments(m, s)?))
    }

    /// The f64 path. For random Fourier features the F×F pair loop runs vectorised
    /// and is contracted with the weights as it goes (the sine kernel), without
    /// storing Cov\[φ\]; RBF features take the GP's fast moment matching
    /// ([`MomentMatcher`]); linear features the generic path. A test runs both.
    fn propagate(&self, input: &Gaussian) -> Result<Moments<f64>> {
        let (m, s) = (input.mean(), input.cov());
        check_input::<_, f64>(self, None, m, s)?;
        if let Some(matcher) = &self.rbf {
            return self.pool.with(|ws| matcher.moments(m, s, ws));
        }
        match self.data.features.rff_phases(m, s) {
            Some(ph) => Ok(self.rff_fast(&ph, SimdLevel::detected(), false).0),
            None => Ok(self.combine(self.data.features.moments(m, s)?)),
        }
    }

    /// For RBF features, the GP's hand-derived Jacobian; none for the other kinds
    /// (dual numbers).
    fn input_jacobian(&self, input: &Gaussian) -> Option<Result<MomentJacobian>> {
        let matcher = self.rbf.as_ref()?;
        let (m, s) = (input.mean(), input.cov());
        Some(
            check_input::<_, f64>(self, None, m, s)
                .and_then(|()| self.pool.with(|ws| matcher.jacobian(m, s, ws))),
        )
    }

    /// For random Fourier features, the hand-derived adjoint
    /// ([`blr_adjoint`](super::blr_adjoint)); for RBF features, the transpose of the
    /// GP's hand-derived Jacobian; the dense dual-number Jacobian for linear features.
    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        if params.is_some_and(|p| !p.is_empty()) {
            return None;
        }
        if self.rbf.is_some() {
            return self
                .input_jacobian(input)
                .map(|j| j.map(|j| Box::new(j) as Box<dyn MomentAdjoint>));
        }
        Some(
            self.rff_adjoint(input, SimdLevel::detected())?
                .map(|a| Box::new(a) as Box<dyn MomentAdjoint>),
        )
    }
}

impl Blr {
    /// The forward pass and the hand-derived adjoint for random Fourier features, its
    /// loops at `simd`; `None` for the other feature kinds.
    pub(crate) fn rff_adjoint(
        &self,
        input: &Gaussian,
        simd: SimdLevel,
    ) -> Option<Result<BlrRffAdjoint>> {
        let (m, s) = (input.mean(), input.cov());
        if let Err(e) = check_input::<_, f64>(self, None, m, s) {
            return Some(Err(e));
        }
        let ph = self.data.features.rff_phases(m, s)?;
        let (moments, Some(pairs)) = self.rff_fast(&ph, simd, true) else {
            return Some(Err(Error::invalid(
                "BLR adjoint",
                "the forward pass kept no pair exponentials",
            )));
        };
        Some(Ok(BlrRffAdjoint::new(
            moments,
            ph,
            pairs,
            self.data.clone(),
            self.packed_cov.clone(),
            simd,
        )))
    }

    /// The moments of a BLR over random Fourier features with phases `ph`: the same
    /// formulas as [`Blr::combine`], with μ_aᵀCov\[φ\]μ_b and tr(Σ_a E\[φφᵀ\])
    /// accumulated column by column over the upper triangle of Cov\[φ\]; with the pair
    /// exponentials for the adjoint if `keep` (else none).
    ///
    /// From `PAIR_SPLIT` features on, the columns are split in two halves of equal
    /// pair counts, run by `rayon::join` and merged in a fixed order, so that the
    /// result does not depend on the number of threads.
    fn rff_fast(
        &self,
        ph: &RffPhases<f64>,
        simd: SimdLevel,
        keep: bool,
    ) -> (Moments<f64>, Option<PairExponentials>) {
        let (w, e) = (&self.data.weight_mean, self.output_dim());
        let f = w.nrows();
        let kernel = SineKernel::new(&ph.mu, &ph.omega_s, &ph.omega, &ph.amplitude);
        let pairs = |cols: usize| cols * (cols + 1) / 2;
        let contraction = |n| {
            RffContraction::new(
                w,
                &self.packed_cov,
                keep.then(|| PairExponentials::with_capacity(n)),
            )
        };
        let mut acc = contraction(pairs(f));
        if let Some(split) = pair_split(f) {
            let mut rest = contraction(pairs(f) - pairs(split));
            rayon::join(
                || kernel.columns(0..split, simd, &mut acc),
                || kernel.columns(split..f, simd, &mut rest),
            );
            acc.merge(rest);
        } else {
            kernel.columns(0..f, simd, &mut acc);
        }
        let slope = &kernel.slope;
        let mean = w.tr_mul(&kernel.mean());
        let (cross, trace) = acc.finish();
        let mut cov = DMatrix::zeros(e, e);
        for a in 0..e {
            for b in 0..=a {
                cov[(a, b)] = cross[(a, b)];
                cov[(b, a)] = cross[(a, b)];
            }
            let v = cov[(a, a)] + trace[a];
            cov[(a, a)] = if v < 0.0 { 0.0 } else { v };
        }
        let io = ph.omega.transpose() * DMatrix::from_fn(f, e, |j, a| slope[j] * w[(j, a)]);
        (Moments { mean, cov, io }, acc.keep)
    }
}

/// The feature count from which the forward pair loop splits between two threads
/// (below it, the join costs more than it saves).
const PAIR_SPLIT: usize = 64;

/// Where the pair loop over F features splits its columns between two threads:
/// columns 0..split hold split(split + 1)/2 of the F(F + 1)/2 pairs, about half;
/// `None` below [`PAIR_SPLIT`] features. The split depends on F only, so results do
/// not depend on the number of threads.
fn pair_split(f: usize) -> Option<usize> {
    (f >= PAIR_SPLIT).then(|| ((f as f64) / std::f64::consts::SQRT_2).round() as usize)
}

/// Contracts the columns of Cov\[φ\] with the weight posterior as the kernel makes
/// them, for μ_aᵀCov\[φ\]μ_b and tr(Σ_a E\[φφᵀ\]). Each column is added into
/// vectors of F (no reductions in the pair loop, so that it vectorises):
/// u_b = U μ_b for the strict upper triangle U of Cov\[φ\], and v_a, the running
/// row sums of P ∘ Σ_a over the strict upper triangle of P = E\[φφᵀ\].
struct RffContraction<'a> {
    w: &'a DMatrix<f64>,
    /// The weight covariances' upper triangles, packed by columns.
    covs: &'a [Vec<f64>],
    /// padded(F)×E, column b is u_b (zero in the padding rows).
    upper: DMatrix<f64>,
    /// padded(F)×E, column a is v_a (zero in the padding rows).
    pairs: DMatrix<f64>,
    /// Σ_j C_jj μ_ja μ_jb (lower triangle).
    diag_cross: DMatrix<f64>,
    /// Σ_j P_jj Σ_a,jj.
    diag_trace: Vec<f64>,
    /// Column j of P above the diagonal.
    second: Vec<f64>,
    /// The pair exponentials of the columns seen, if kept for the adjoint.
    keep: Option<PairExponentials>,
}

impl<'a> RffContraction<'a> {
    /// The contraction with `w` and `covs`, keeping the pair exponentials in `keep`.
    fn new(w: &'a DMatrix<f64>, covs: &'a [Vec<f64>], keep: Option<PairExponentials>) -> Self {
        let (f, e) = w.shape();
        RffContraction {
            w,
            covs,
            upper: DMatrix::zeros(padded(f), e),
            pairs: DMatrix::zeros(padded(f), e),
            diag_cross: DMatrix::zeros(e, e),
            diag_trace: vec![0.0; e],
            second: vec![0.0; padded(f)],
            keep,
        }
    }

    /// Adds the columns that `other` saw, which follow this one's.
    fn merge(&mut self, other: RffContraction<'_>) {
        self.upper += other.upper;
        self.pairs += other.pairs;
        self.diag_cross += other.diag_cross;
        for (a, b) in self.diag_trace.iter_mut().zip(&other.diag_trace) {
            *a += b;
        }
        if let (Some(mine), Some(theirs)) = (&mut self.keep, other.keep) {
            mine.append(theirs);
        }
    }

    /// μ_aᵀCov\[φ\]μ_b = μ_aᵀu_b + μ_bᵀu_a + Σ_j C_jj μ_ja μ_jb (lower triangle), and
    /// tr(Σ_a E\[φφᵀ\]) = 2 Σ v_a + Σ_j P_jj Σ_a,jj.
    fn finish(&self) -> (DMatrix<f64>, Vec<f64>) {
        let e = self.w.ncols();
        let mut cross = DMatrix::zeros(e, e);
        for a in 0..e {
            for b in 0..=a {
                let f = self.w.nrows();
                cross[(a, b)] = self.w.column(a).dot(&self.upper.view((0, b), (f, 1)))
                    + self.w.column(b).dot(&self.upper.view((0, a), (f, 1)))
                    + self.diag_cross[(a, b)];
            }
        }
        let trace = (0..e)
            .map(|a| 2.0 * self.pairs.column(a).sum() + self.diag_trace[a])
            .collect();
        (cross, trace)
    }
}

impl SineColumns for RffContraction<'_> {
    #[inline(always)]
    fn column<A: Arith>(&mut self, j: usize, col: SineColumn<'_>) {
        if let Some(keep) = &mut self.keep {
            keep.push(&col);
        }
        // every loop runs over whole vectors: `col.upper` is zero from row j on, so
        // the padded rows add nothing
        let (c, mean, jp) = (col.upper, col.mean, col.upper.len());
        let (f, e) = self.w.shape();
        let fp = padded(f);
        let ws = self.w.as_slice();
        let mj = mean[j];
        for ((p, cl), ml) in self.second[..jp].iter_mut().zip(c).zip(&mean[..jp]) {
            *p = A::mul_add(mj, *ml, *cl);
        }
        self.second[j..jp].fill(0.0);
        let (upper, pairs) = (self.upper.as_mut_slice(), self.pairs.as_mut_slice());
        for b in 0..e {
            let wjb = ws[b * f + j];
            for (u, cl) in upper[b * fp..b * fp + jp].iter_mut().zip(c) {
                *u = A::mul_add(*cl, wjb, *u);
            }
            let start = j * (j + 1) / 2;
            let sigma = &self.covs[b][start..start + jp];
            for ((v, p), sl) in pairs[b * fp..b * fp + jp]
                .iter_mut()
                .zip(&self.second[..jp])
                .zip(sigma)
            {
                *v = A::mul_add(*p, *sl, *v);
            }
        }
        let (cjj, pjj) = (col.diag, col.diag + mj * mj);
        for a in 0..e {
            let wja = ws[a * f + j];
            for b in 0..=a {
                self.diag_cross[(a, b)] += cjj * wja * ws[b * f + j];
            }
            self.diag_trace[a] += pjj * self.covs[a][j * (j + 1) / 2 + j];
        }
    }
}

impl Blr {
    /// The output moments from the feature moments (the formulas of the
    /// [module docs](self)), for both paths.
    fn combine<T: Scalar>(&self, fm: FeatureMoments<T>) -> Moments<T> {
        let mu = self.data.weight_mean.map(T::cst);
        let mean = mu.tr_mul(&fm.mean);
        let mut cov = mu.tr_mul(&(&fm.cov * &mu));
        // tr(Σ_a E[φφᵀ]) with E[φφᵀ] = Cov[φ] + E[φ]E[φ]ᵀ, both symmetric: one pass
        // over each Σ_a.
        let second = &fm.cov + &fm.mean * fm.mean.transpose();
        for (a, sigma) in self.data.weight_cov.iter().enumerate() {
            let v = cov[(a, a)] + T::dot_real(second.as_slice(), sigma.as_slice());
            // A variance is never negative; rounding of the quadratic forms may be.
            cov[(a, a)] = if v.re() < 0.0 { T::zero() } else { v };
        }
        let io = &fm.io * &mu;
        Moments { mean, cov, io }
    }
}

impl Evaluate for Blr {
    fn evaluate_with<T: Scalar>(&self, params: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        crate::node::check_params(self, params)?;
        self.evaluate(x)
    }

    /// Mean μ_aᵀφ(x) and latent variance φ(x)ᵀΣ_aφ(x) (no observation noise).
    fn evaluate<T: Scalar>(&self, x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        let phi = self.data.features.values(x);
        let mean = self.data.weight_mean.map(T::cst).tr_mul(&phi);
        let variance = DVector::from_fn(self.output_dim(), |a, _| {
            let sp = self.data.weight_cov[a].map(T::cst) * &phi;
            phi.dot(&sp)
        });
        Ok(Prediction {
            mean,
            variance: Some(variance),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::derivatives::moment_jacobian;
    use nalgebra::dmatrix;

    fn input() -> Gaussian {
        Gaussian::new(
            DVector::from_vec(vec![0.3, -0.7]),
            dmatrix![0.4, 0.1; 0.1, 0.25],
        )
        .expect("input")
    }

    /// With linear features and known weights, y = Aᵀx + b: the moments are the
    /// Kalman prediction (AᵀmA + b, AᵀsA, s⁻¹Cov\[x, y\] = A), and the weight uncertainty
    /// adds tr(Σ_a E\[φφᵀ\]) to each output's variance.
    #[test]
    fn linear_features_give_the_kalman_prediction() {
        let a = dmatrix![1.0, -0.5; 0.3, 2.0];
        let b = DVector::from_vec(vec![0.2, -1.0]);
        let mut w = DMatrix::zeros(3, 2);
        w.view_mut((0, 0), (2, 2)).copy_from(&a);
        w.row_mut(2).copy_from(&b.transpose());
        let g = input();
        let (m, s) = (g.mean(), g.cov());
        let zero = vec![DMatrix::zeros(3, 3); 2];
        let exact = Blr::new(
            Features::linear(2).expect("features"),
            w.clone(),
            zero,
            DVector::from_vec(vec![0.1, 0.1]),
        )
        .expect("blr");
        let mo = exact.propagate(&g).expect("moments");
        let tol = 1e-14;
        assert!((&mo.mean - (a.tr_mul(m) + &b)).amax() < tol);
        assert!((&mo.cov - a.tr_mul(&(s * &a))).amax() < tol);
        assert!((&mo.io - &a).amax() < tol);
        let sigma = vec![
            DMatrix::identity(3, 3) * 0.02,
            dmatrix![0.1, 0.0, 0.01; 0.0, 0.05, 0.0; 0.01, 0.0, 0.2],
        ];
        let uncertain = Blr::new(
            Features::linear(2).expect("features"),
            w,
            sigma.clone(),
            DVector::from_vec(vec![0.1, 0.1]),
        )
        .expect("blr");
        let mu = uncertain.propagate(&g).expect("moments");
        let mut second = DMatrix::from_element(3, 3, 1.0);
        second
            .view_mut((0, 0), (2, 2))
            .copy_from(&(s + m * m.transpose()));
        for i in 0..2 {
            second[(i, 2)] = m[i];
            second[(2, i)] = m[i];
        }
        for (k, sk) in sigma.iter().enumerate() {
            let extra = (sk * &second).trace();
            assert!((mu.cov[(k, k)] - mo.cov[(k, k)] - extra).abs() < tol);
        }
        assert!((mu.cov[(0, 1)] - mo.cov[(0, 1)]).abs() < tol);
        assert_eq!(mu.mean, mo.mean);
    }

    /// RBF features take the GP's fast moment matching: its hand-derived Jacobian
    /// (and so the adjoint) equals the dual-number one of the generic BLR formulas,
    /// with full weight covariances and centres away from the input.
    #[test]
    fn rbf_features_share_the_gp_fast_path() {
        let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(11);
        let (f, e) = (12, 3);
        let centres =
            DMatrix::from_fn(f, 2, |_, _| rand::RngExt::random_range(&mut rng, -2.0..2.0));
        let phi = Features::rbf(centres, DVector::from_vec(vec![0.1, -0.4])).expect("rbf");
        let w = DMatrix::from_fn(f, e, |_, _| rand::RngExt::random_range(&mut rng, -1.0..1.0));
        let cov = (0..e)
            .map(|_| {
                let b =
                    DMatrix::from_fn(f, f, |_, _| rand::RngExt::random_range(&mut rng, -0.1..0.1));
                &b * b.transpose() + DMatrix::identity(f, f) * 1e-3
            })
            .collect();
        let blr = Blr::new(phi, w, cov, DVector::from_element(e, 0.1)).expect("blr");
        let g = input();
        let fast = blr
            .input_jacobian(&g)
            .expect("an RBF fast path")
            .expect("jacobian");
        let dual = moment_jacobian(&blr, &g, false).expect("dual");
        for (x, y) in [
            (&fast.dm, &dual.dm),
            (&fast.ds, &dual.ds),
            (&fast.moments.cov, &dual.moments.cov),
            (&fast.moments.io, &dual.moments.io),
        ] {
            assert!((x - y).amax() <= 1e-11 * y.amax(), "{x} vs {y}");
        }
        assert!(blr.moments_with_adjoint(None, &g).is_some());
        let rff = Features::rff_sampled(10, DVector::zeros(2), &mut rng).expect("rff");
        let other = Blr::new(
            rff,
            DMatrix::zeros(10, 1),
            vec![DMatrix::zeros(10, 10)],
            DVector::from_element(1, 0.1),
        )
        .expect("blr");
        assert!(other.input_jacobian(&g).is_none());
    }

    /// `propagate` (the vectorised f64 path) equals the generic moments in f64.
    #[test]
    fn the_fast_path_equals_the_generic_one() {
        let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(4);
        let log_ell = DVector::from_vec(vec![0.2, -0.3]);
        let centres = DMatrix::from_fn(9, 2, |i, k| (i as f64 - 4.0) / 3.0 + k as f64 * 0.1);
        for phi in [
            Features::linear(2).expect("linear"),
            Features::rbf(centres, log_ell.clone()).expect("rbf"),
            Features::rff_sampled(40, log_ell.clone(), &mut rng).expect("rff"),
            // past PAIR_SPLIT: the pair loop in two halves
            Features::rff_sampled(PAIR_SPLIT + 26, log_ell, &mut rng).expect("rff"),
        ] {
            let f = phi.len();
            let w = DMatrix::from_fn(f, 3, |i, a| ((i + 2 * a) % 5) as f64 / 4.0 - 0.5);
            let cov = (0..3)
                .map(|a| DMatrix::identity(f, f) * (0.01 * (a + 1) as f64))
                .collect();
            let blr = Blr::new(phi, w, cov, DVector::from_element(3, 0.1)).expect("blr");
            let g = input();
            let generic = blr.moments(g.mean(), g.cov()).expect("generic");
            let mut paths = vec![blr.propagate(&g).expect("fast")];
            if let Some(ph) = blr.features().rff_phases(g.mean(), g.cov()) {
                paths.extend(
                    SimdLevel::supported()
                        .into_iter()
                        .map(|l| blr.rff_fast(&ph, l, false).0),
                );
            }
            for fast in &paths {
                for (x, y) in [
                    (&fast.cov, &generic.cov),
                    (&fast.io, &generic.io),
                    (
                        &DMatrix::from_column_slice(3, 1, fast.mean.as_slice()),
                        &DMatrix::from_column_slice(3, 1, generic.mean.as_slice()),
                    ),
                ] {
                    assert!((x - y).amax() <= 1e-13 * y.amax().max(1e-300), "{x} vs {y}");
                }
            }
        }
    }

    #[test]
    fn bad_posteriors_give_typed_errors() {
        let phi = Features::linear(2).expect("features");
        let ok = vec![DMatrix::identity(3, 3)];
        let noise = DVector::from_vec(vec![0.1]);
        let mean = DMatrix::zeros(3, 1);
        assert!(matches!(
            Blr::new(phi.clone(), DMatrix::zeros(4, 1), ok.clone(), noise.clone()),
            Err(Error::DimensionMismatch { .. })
        ));
        let indefinite = vec![dmatrix![1.0, 2.0, 0.0; 2.0, 1.0, 0.0; 0.0, 0.0, 1.0]];
        assert!(matches!(
            Blr::new(phi.clone(), mean.clone(), indefinite, noise.clone()),
            Err(Error::NotPositiveSemiDefinite { .. })
        ));
        let mut nan = mean.clone();
        nan[(1, 0)] = f64::NAN;
        assert!(matches!(
            Blr::new(phi.clone(), nan, ok.clone(), noise),
            Err(Error::NonFinite { .. })
        ));
        assert!(matches!(
            Blr::new(phi.clone(), mean.clone(), ok, DVector::from_vec(vec![0.0])),
            Err(Error::InvalidArgument { .. })
        ));
        assert!(Features::linear(0).is_err());
        assert!(Features::rbf(DMatrix::zeros(0, 2), DVector::zeros(2)).is_err());
        assert!(Features::rff(DMatrix::zeros(3, 2), DVector::zeros(2)).is_err());
        let blr = Blr::new(
            phi,
            mean,
            vec![DMatrix::identity(3, 3)],
            DVector::from_vec(vec![0.1]),
        )
        .expect("blr");
        let g3 = Gaussian::new(DVector::zeros(3), DMatrix::identity(3, 3)).expect("g");
        assert!(matches!(
            blr.propagate(&g3),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(moment_jacobian(&blr, &input(), false).is_ok());
    }

    #[test]
    fn a_blr_round_trips_through_serde_and_rejects_corruption() {
        let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(2);
        let phi =
            Features::rff_sampled(5, DVector::from_vec(vec![0.1, -0.2]), &mut rng).expect("rff");
        let blr = Blr::new(
            phi,
            DMatrix::from_element(5, 1, 0.3),
            vec![DMatrix::identity(5, 5) * 0.1],
            DVector::from_vec(vec![0.1]),
        )
        .expect("blr");
        let text = serde_json::to_string(&blr).expect("serialise");
        let back: Blr = serde_json::from_str(&text).expect("deserialise");
        assert_eq!(back, blr);
        let bad = text.replacen("\"noise_var\":[[", "\"noise_var\":[[-", 1);
        assert_ne!(bad, text);
        assert!(serde_json::from_str::<Blr>(&bad).is_err());
    }
}
