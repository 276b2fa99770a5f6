//! Feature maps φ: ℝᴰ → ℝᶠ for Bayesian linear regression, with their exact moments
//! under a Gaussian input.
//!
//! * **Linear**: φ(x) = [x; 1] (F = D + 1).
//! * **RBF**: φ_i(x) = exp(−½ (x − c_i)ᵀΛ⁻¹(x − c_i)), Λ = diag(ℓ²): unit-amplitude SE
//!   kernels at the centres c_i, whose expectations are the GP's q and Q
//!   ([`se_expectations`](super::se_expectations), one implementation for both).
//! * **Random Fourier features**: φ_j(x) = √(2/F) cos(ω_jᵀx + b_j) with ω_j = Λ^{-½}ε_j.
//!   The standard-normal draws ε_j and phases b_j are fixed (by a seed, or given), so
//!   the length-scales stay hyper-parameters; with ε ~ N(0, I) and b ~ U(0, 2π),
//!   φ(x)ᵀφ(x') approximates the unit SE kernel (Rahimi & Recht 2007). Their
//!   expectations are those of sines of Gaussian phases
//!   (one kernel shared with the sine transforms).
//!
//! For x ~ N(m, s), [`Features::moments`] gives E\[φ\], Cov\[φ\] and s⁻¹Cov\[x, φ\].
//!
//! ```
//! use nalgebra::{dmatrix, dvector};
//! use propel::models::Features;
//! let phi = Features::linear(2).unwrap();
//! assert_eq!(phi.len(), 3);
//! let fm = phi.moments(&dvector![1.0, 2.0], &dmatrix![0.5, 0.1; 0.1, 0.2]).unwrap();
//! assert_eq!(fm.mean, dvector![1.0, 2.0, 1.0]);
//! assert_eq!(fm.cov[(0, 1)], 0.1);
//! assert_eq!(fm.io[(1, 1)], 1.0); // s⁻¹Cov\[x, x\] = I
//! ```

use super::se_expectations::{se_first, se_second};
use crate::error::{Error, Result};
use crate::linalg::check_finite;
use crate::scalar::Scalar;
use crate::transforms::sine_moments;
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand::RngExt;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// The stored form of a [`Features`] map (what it is rebuilt from).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum FeatureSpec {
    /// φ(x) = [x; 1] for inputs of dimension `dim`.
    Linear {
        /// D.
        dim: usize,
    },
    /// Unit SE kernels at the rows of `centres` (F×D).
    Rbf {
        /// F×D centres c_i.
        centres: DMatrix<f64>,
        /// log ℓ (D).
        log_lengthscales: DVector<f64>,
    },
    /// √(2/F) cos(ω_jᵀx + b_j), ω_jk = ε_jk / ℓ_k.
    Rff {
        /// F×D standard-normal draws ε (or the frequencies themselves with ℓ = 1).
        draws: DMatrix<f64>,
        /// log ℓ (D).
        log_lengthscales: DVector<f64>,
        /// b (F).
        phase: DVector<f64>,
    },
}

/// A validated feature map (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "FeatureSpec", into = "FeatureSpec")]
pub struct Features {
    spec: FeatureSpec,
}

/// Moments of φ(x) for x ~ N(m, s).
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureMoments<T: Scalar> {
    /// E\[φ\] (F).
    pub mean: DVector<T>,
    /// Cov\[φ\] (F×F).
    pub cov: DMatrix<T>,
    /// s⁻¹Cov\[x, φ\] (D×F).
    pub io: DMatrix<T>,
}

impl TryFrom<FeatureSpec> for Features {
    type Error = Error;
    fn try_from(spec: FeatureSpec) -> Result<Self> {
        match &spec {
            FeatureSpec::Linear { dim } => {
                if *dim == 0 {
                    return Err(Error::invalid("linear features", "input dimension 0"));
                }
            }
            FeatureSpec::Rbf {
                centres,
                log_lengthscales,
            } => {
                check_table("RBF centres", centres, log_lengthscales)?;
            }
            FeatureSpec::Rff {
                draws,
                log_lengthscales,
                phase,
            } => {
                check_table("RFF draws", draws, log_lengthscales)?;
                if phase.len() != draws.nrows() {
                    return Err(Error::dims(
                        "RFF phases (one per feature)",
                        draws.nrows(),
                        phase.len(),
                    ));
                }
                check_finite("RFF phases", phase.as_slice())?;
            }
        }
        Ok(Features { spec })
    }
}

impl From<Features> for FeatureSpec {
    fn from(f: Features) -> FeatureSpec {
        f.spec
    }
}

/// The Gaussian phases of random Fourier features (`Features::rff_phases`).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RffPhases<T: Scalar> {
    /// F×D frequencies Ω (rows ω_j).
    pub(crate) omega: DMatrix<T>,
    /// E\[u\] (F).
    pub(crate) mu: Vec<T>,
    /// Ωs (F×D), so that Cov\[u\] = ΩsΩᵀ = `omega_s`·`omega`ᵀ.
    pub(crate) omega_s: DMatrix<T>,
    /// √(2/F) per feature.
    pub(crate) amplitude: Vec<f64>,
}

/// a·diag(w): column j of `a` times w_j.
fn scale_columns<T: Scalar>(mut a: DMatrix<T>, w: &DVector<T>) -> DMatrix<T> {
    for (j, mut col) in a.column_iter_mut().enumerate() {
        col *= w[j];
    }
    a
}

fn check_table(what: &str, table: &DMatrix<f64>, log_ell: &DVector<f64>) -> Result<()> {
    if table.nrows() == 0 || table.ncols() == 0 {
        return Err(Error::invalid(
            what,
            format!(
                "{}×{}: needs at least one feature and one input",
                table.nrows(),
                table.ncols()
            ),
        ));
    }
    if log_ell.len() != table.ncols() {
        return Err(Error::dims(
            format!("{what}: log length-scales (one per input)"),
            table.ncols(),
            log_ell.len(),
        ));
    }
    check_finite(what, table.as_slice())?;
    check_finite("log length-scales", log_ell.as_slice())
}

impl Features {
    /// φ(x) = [x; 1] for inputs of dimension `dim` (≥ 1).
    pub fn linear(dim: usize) -> Result<Features> {
        Features::try_from(FeatureSpec::Linear { dim })
    }

    /// Unit SE kernels at the rows of `centres` (F×D) with log length-scales (D).
    pub fn rbf(centres: DMatrix<f64>, log_lengthscales: DVector<f64>) -> Result<Features> {
        Features::try_from(FeatureSpec::Rbf {
            centres,
            log_lengthscales,
        })
    }

    /// Random Fourier features with given frequencies ω (F×D, rows ω_j) and phases b
    /// (F); the length-scales start at 1 (ω = ε).
    pub fn rff(omega: DMatrix<f64>, phase: DVector<f64>) -> Result<Features> {
        let d = omega.ncols();
        Features::try_from(FeatureSpec::Rff {
            draws: omega,
            log_lengthscales: DVector::zeros(d),
            phase,
        })
    }

    /// `f` random Fourier features for inputs of dimension `d`, approximating the SE
    /// kernel with log length-scales `log_lengthscales`: ε ~ N(0, I), b ~ U(0, 2π) drawn
    /// from `rng`.
    pub fn rff_sampled(
        f: usize,
        log_lengthscales: DVector<f64>,
        rng: &mut impl Rng,
    ) -> Result<Features> {
        let d = log_lengthscales.len();
        let draws = DMatrix::from_fn(f, d, |_, _| rng.sample::<f64, _>(StandardNormal));
        let phase = DVector::from_fn(f, |_, _| rng.random_range(0.0..2.0 * std::f64::consts::PI));
        Features::try_from(FeatureSpec::Rff {
            draws,
            log_lengthscales,
            phase,
        })
    }

    /// The stored form.
    pub fn spec(&self) -> &FeatureSpec {
        &self.spec
    }

    /// Input dimension D.
    pub fn input_dim(&self) -> usize {
        match &self.spec {
            FeatureSpec::Linear { dim } => *dim,
            FeatureSpec::Rbf { centres, .. } => centres.ncols(),
            FeatureSpec::Rff { draws, .. } => draws.ncols(),
        }
    }

    /// Number of features F.
    pub fn len(&self) -> usize {
        match &self.spec {
            FeatureSpec::Linear { dim } => dim + 1,
            FeatureSpec::Rbf { centres, .. } => centres.nrows(),
            FeatureSpec::Rff { draws, .. } => draws.nrows(),
        }
    }

    /// Never true: a feature map has at least one feature.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The log length-scales (none for linear features).
    pub fn log_lengthscales(&self) -> Option<&DVector<f64>> {
        match &self.spec {
            FeatureSpec::Linear { .. } => None,
            FeatureSpec::Rbf {
                log_lengthscales, ..
            }
            | FeatureSpec::Rff {
                log_lengthscales, ..
            } => Some(log_lengthscales),
        }
    }

    /// The same map with other log length-scales (ignored for linear features).
    pub fn with_log_lengthscales(&self, log_ell: &[f64]) -> Result<Features> {
        let mut spec = self.spec.clone();
        match &mut spec {
            FeatureSpec::Linear { .. } => {}
            FeatureSpec::Rbf {
                log_lengthscales, ..
            }
            | FeatureSpec::Rff {
                log_lengthscales, ..
            } => {
                if log_ell.len() != log_lengthscales.len() {
                    return Err(Error::dims(
                        "log length-scales",
                        log_lengthscales.len(),
                        log_ell.len(),
                    ));
                }
                log_lengthscales.copy_from_slice(log_ell);
            }
        }
        Features::try_from(spec)
    }

    /// φ(x) at a point, over any scalar.
    pub(crate) fn values<T: Scalar>(&self, x: &DVector<T>) -> DVector<T> {
        let log_ell = self.own_log_ell::<T>();
        let mut out = DVector::zeros(self.len());
        self.eval_into(&log_ell, x.as_slice(), out.as_mut_slice());
        out
    }

    /// The n×F design matrix Φ (row i = φ(x_i)) of the rows of `x` (n×D) at the log
    /// length-scales `log_ell` (any scalar, so that dual numbers differentiate the
    /// evidence; empty for linear features).
    pub(crate) fn design<T: Scalar>(&self, log_ell: &[T], x: &DMatrix<f64>) -> DMatrix<T> {
        let (n, f) = (x.nrows(), self.len());
        let mut phi = DMatrix::zeros(f, n);
        let mut row = vec![T::zero(); x.ncols()];
        for i in 0..n {
            for (k, r) in row.iter_mut().enumerate() {
                *r = T::cst(x[(i, k)]);
            }
            self.eval_into(log_ell, &row, phi.column_mut(i).as_mut_slice());
        }
        phi.transpose()
    }

    /// Σ_ij G_ij ∂Φ_ij/∂log ℓ_k for every k: the adjoint of [`Features::design`] with
    /// respect to the log length-scales (empty for linear features), for a seed G
    /// (n×F) of the design matrix of `x`.
    pub(crate) fn design_adjoint(&self, x: &DMatrix<f64>, g: &DMatrix<f64>) -> Vec<f64> {
        let d = x.ncols();
        match &self.spec {
            FeatureSpec::Linear { .. } => Vec::new(),
            FeatureSpec::Rbf {
                centres,
                log_lengthscales,
            } => {
                // ∂φ_i/∂log ℓ_k = φ_i (x_k − c_ik)² / ℓ_k²
                let inv_lam: Vec<f64> = log_lengthscales.iter().map(|l| (-2.0 * l).exp()).collect();
                let mut out = vec![0.0; d];
                for r in 0..x.nrows() {
                    for j in 0..centres.nrows() {
                        let mut r2 = 0.0;
                        for k in 0..d {
                            r2 += (x[(r, k)] - centres[(j, k)]).powi(2) * inv_lam[k];
                        }
                        let w = g[(r, j)] * (-0.5 * r2).exp();
                        for k in 0..d {
                            out[k] += w * (x[(r, k)] - centres[(j, k)]).powi(2) * inv_lam[k];
                        }
                    }
                }
                out
            }
            FeatureSpec::Rff {
                draws,
                log_lengthscales,
                phase,
            } => {
                // ∂φ_j/∂log ℓ_k = √(2/F) sin(ω_jᵀx + b_j) ω_jk x_k
                let f = draws.nrows();
                let amp = (2.0 / f as f64).sqrt();
                let omega = self.omega(draws, log_lengthscales);
                let mut out = vec![0.0; d];
                for r in 0..x.nrows() {
                    for j in 0..f {
                        let mut u = phase[j];
                        for k in 0..d {
                            u += omega[(j, k)] * x[(r, k)];
                        }
                        let w = g[(r, j)] * amp * u.sin();
                        for k in 0..d {
                            out[k] += w * omega[(j, k)] * x[(r, k)];
                        }
                    }
                }
                out
            }
        }
    }

    /// E\[φ\], Cov\[φ\] and s⁻¹Cov\[x, φ\] for x ~ N(m, s), over any scalar.
    pub fn moments<T: Scalar>(&self, m: &DVector<T>, s: &DMatrix<T>) -> Result<FeatureMoments<T>> {
        let d = self.input_dim();
        if m.len() != d || s.nrows() != d || s.ncols() != d {
            return Err(Error::dims("feature input", d, m.len()));
        }
        match &self.spec {
            FeatureSpec::Linear { .. } => {
                let mut mean = DVector::from_element(d + 1, T::one());
                mean.rows_mut(0, d).copy_from(m);
                let mut cov = DMatrix::zeros(d + 1, d + 1);
                cov.view_mut((0, 0), (d, d)).copy_from(s);
                let mut io = DMatrix::zeros(d, d + 1);
                io.view_mut((0, 0), (d, d)).fill_with_identity();
                Ok(FeatureMoments { mean, cov, io })
            }
            FeatureSpec::Rbf {
                centres,
                log_lengthscales,
            } => {
                let c = centres.map(T::cst);
                let log_ell: Vec<T> = log_lengthscales.iter().map(|l| T::cst(*l)).collect();
                let first = se_first(&c, &log_ell, T::zero(), m, s)?;
                let f = centres.nrows();
                let mut cov = DMatrix::zeros(f, f);
                se_second(&first, &first, s, |i, j, q| {
                    cov[(i, j)] = q - first.q[i] * first.q[j];
                })?;
                let io = scale_columns(first.dir.clone(), &first.q);
                Ok(FeatureMoments {
                    mean: first.q,
                    cov,
                    io,
                })
            }
            FeatureSpec::Rff { .. } => {
                let ph = self
                    .rff_phases(m, s)
                    .ok_or_else(|| Error::invalid("features", "not random Fourier features"))?;
                let sig = &ph.omega_s * ph.omega.transpose();
                let sines = sine_moments(&ph.mu, &sig, &ph.amplitude);
                let io = scale_columns(ph.omega.transpose(), &sines.slope);
                Ok(FeatureMoments {
                    mean: sines.mean,
                    cov: sines.cov,
                    io,
                })
            }
        }
    }

    /// For random Fourier features, the Gaussian phase vector u_j = ω_jᵀx + b_j + π/2
    /// (cos u = sin(u + π/2)) for x ~ N(m, s): its mean, the factor Ωs of its
    /// covariance ΩsΩᵀ, the frequencies Ω and the amplitudes √(2/F). `None` for the
    /// other kinds.
    pub(crate) fn rff_phases<T: Scalar>(
        &self,
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Option<RffPhases<T>> {
        let FeatureSpec::Rff {
            draws,
            log_lengthscales,
            phase,
        } = &self.spec
        else {
            return None;
        };
        let f = draws.nrows();
        let omega = self.omega(draws, log_lengthscales).map(T::cst);
        let shift = std::f64::consts::FRAC_PI_2;
        let om = &omega * m;
        let mu = (0..f).map(|j| om[j] + T::cst(phase[j] + shift)).collect();
        let omega_s = &omega * s;
        Some(RffPhases {
            omega,
            mu,
            omega_s,
            amplitude: vec![(2.0 / f as f64).sqrt(); f],
        })
    }

    fn omega(&self, draws: &DMatrix<f64>, log_ell: &DVector<f64>) -> DMatrix<f64> {
        DMatrix::from_fn(draws.nrows(), draws.ncols(), |j, k| {
            draws[(j, k)] * (-log_ell[k]).exp()
        })
    }

    fn own_log_ell<T: Scalar>(&self) -> Vec<T> {
        self.log_lengthscales()
            .map(|l| l.iter().map(|v| T::cst(*v)).collect())
            .unwrap_or_default()
    }

    /// φ(x) into `out` at log length-scales `log_ell`: the one formula of each kind.
    fn eval_into<T: Scalar>(&self, log_ell: &[T], x: &[T], out: &mut [T]) {
        let d = x.len();
        match &self.spec {
            FeatureSpec::Linear { .. } => {
                out[..d].copy_from_slice(x);
                out[d] = T::one();
            }
            FeatureSpec::Rbf { centres, .. } => {
                let inv_ell: Vec<T> = log_ell.iter().map(|l| (-*l).exp()).collect();
                for (i, o) in out.iter_mut().enumerate() {
                    let mut r2 = T::zero();
                    for k in 0..d {
                        let u = (x[k] - T::cst(centres[(i, k)])) * inv_ell[k];
                        r2 += u * u;
                    }
                    *o = (-r2 * T::cst(0.5)).exp();
                }
            }
            FeatureSpec::Rff { draws, phase, .. } => {
                let inv_ell: Vec<T> = log_ell.iter().map(|l| (-*l).exp()).collect();
                let amp = T::cst((2.0 / draws.nrows() as f64).sqrt());
                for (j, o) in out.iter_mut().enumerate() {
                    let mut u = T::cst(phase[j]);
                    for k in 0..d {
                        u += T::cst(draws[(j, k)]) * inv_ell[k] * x[k];
                    }
                    *o = u.cos() * amp;
                }
            }
        }
    }
}
