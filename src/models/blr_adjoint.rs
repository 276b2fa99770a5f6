//! The hand-derived reverse-mode derivative of a BLR's moments over random Fourier
//! features: the vector–Jacobian product the engine's reverse pass applies, in
//! O(F²(E + D)) instead of the dual-number Jacobian's 2–3 passes of the generic
//! O(F²D) moments per eight directions.
//!
//! With phases u = Ωx + b + π/2 ~ N(μ, Σ), μ = Ωm + b + π/2, Σ = ΩsΩᵀ, the features
//! are φ_j = A_j sin u_j, and with e_j = exp(−Σ_jj/2):
//!
//! * E\[φ_j\] = A_j e_j sin μ_j, s⁻¹Cov\[x, φ_j\] = A_j e_j cos μ_j ω_j;
//! * P_jl = E\[φ_jφ_l\] = ½A_jA_l (E⁻_jl cos(μ_j − μ_l) − E⁺_jl cos(μ_j + μ_l)), with
//!   E∓_jl = e_j e_l exp(±Σ_jl).
//!
//! For the output adjoint (M̄, S̄, V̄), with S̄ symmetrised, the covariance terms
//! contract into L = Σ_jl W_jl P_jl − M ᵀS̄M, W = μ_w S̄ μ_wᵀ + Σ_a S̄_aa Σ_a (μ_w the
//! F×E weight means, Σ_a the weight covariances). With α_jl = ½W_jlA_jA_l E⁻cos⁻ and
//! β_jl = ½W_jlA_jA_l E⁺cos⁺:
//!
//! * μ̄_k = Σ_l W_kl A_kA_l (E⁺_kl sin(μ_k + μ_l) − E⁻_kl sin(μ_k − μ_l));
//! * Σ̄ = α + β + diag(Σ_l (β − α)_kl);
//!
//! plus the terms of the mean (adjoint M̄ − 2S̄M through E\[φ\]) and of V; then
//! m̄ = Ωᵀμ̄ and s̄ = ΩᵀΣ̄Ω. A test checks it against the dual-number Jacobian.

use super::blr::BlrData;
use super::features::RffPhases;
use crate::belief::Moments;
use crate::derivatives::{InputAdjoint, MomentAdjoint, check_adjoint_shape};
use crate::error::{Error, Result};
use crate::linalg::vexp::{Arith, sum};
use crate::linalg::{SimdLevel, SimdTask, run_at};
use crate::transforms::SineColumn;
use nalgebra::{DMatrix, DVector};
use std::sync::Arc;

/// The pair exponentials exp(±Σ_jl − (Σ_jj + Σ_ll)/2) of one forward pass over the
/// upper triangle, column by column (column l holds rows 0..=l), kept so that the
/// reverse pass needs no exponentials of its own.
#[derive(Debug, Clone)]
pub(crate) struct PairExponentials {
    /// exp(Σ_jl − (Σ_jj + Σ_ll)/2): E⁻_jl.
    minus: Vec<f64>,
    /// exp(−Σ_jl − (Σ_jj + Σ_ll)/2): E⁺_jl.
    plus: Vec<f64>,
}

impl PairExponentials {
    /// Room for `n` pairs.
    pub fn with_capacity(n: usize) -> Self {
        PairExponentials {
            minus: Vec::with_capacity(n),
            plus: Vec::with_capacity(n),
        }
    }

    /// Appends the next column of the forward pass.
    pub fn push(&mut self, col: &SineColumn<'_>) {
        self.minus.extend_from_slice(col.minus);
        self.plus.extend_from_slice(col.plus);
    }

    /// Appends the columns of `other`, which follow these.
    pub fn append(&mut self, mut other: PairExponentials) {
        self.minus.append(&mut other.minus);
        self.plus.append(&mut other.plus);
    }

    /// Whether it holds the whole upper triangle of `f` features.
    fn is_complete(&self, f: usize) -> bool {
        let n = f * (f + 1) / 2;
        self.minus.len() == n && self.plus.len() == n
    }
}

/// What the reverse pass needs of one BLR-RFF forward pass.
#[derive(Debug)]
pub(crate) struct BlrRffAdjoint {
    moments: Moments<f64>,
    phases: RffPhases<f64>,
    pairs: PairExponentials,
    data: Arc<BlrData>,
    /// The weight covariances' upper triangles, packed by columns.
    packed_cov: Arc<[Vec<f64>]>,
    simd: SimdLevel,
}

impl BlrRffAdjoint {
    /// The adjoint of `moments`, computed with `phases` (whose pair exponentials are
    /// `pairs`) from `data` (whose weight covariances, packed, are `packed_cov`); its
    /// pair loop runs at `simd`.
    pub fn new(
        moments: Moments<f64>,
        phases: RffPhases<f64>,
        pairs: PairExponentials,
        data: Arc<BlrData>,
        packed_cov: Arc<[Vec<f64>]>,
        simd: SimdLevel,
    ) -> Self {
        BlrRffAdjoint {
            moments,
            phases,
            pairs,
            data,
            packed_cov,
            simd,
        }
    }
}

impl MomentAdjoint for BlrRffAdjoint {
    fn moments(&self) -> &Moments<f64> {
        &self.moments
    }

    fn vjp(&self, bar: &Moments<f64>) -> Result<InputAdjoint> {
        check_adjoint_shape(&self.moments, bar)?;
        let ph = &self.phases;
        let weights = &self.data.weight_mean;
        let f = ph.mu.len();
        if !self.pairs.is_complete(f) {
            return Err(Error::dims(
                "BLR adjoint pair exponentials",
                f * (f + 1) / 2,
                self.pairs.minus.len(),
            ));
        }
        let sbar = (&bar.cov + bar.cov.transpose()) * 0.5;
        let mbar = &bar.mean - (&sbar * &self.moments.mean) * 2.0;
        // W = μ_w S̄ μ_wᵀ + Σ_a S̄_aa Σ_a, of which the pair loop reads the upper
        // triangle.
        let mut w = (weights * &sbar) * weights.transpose();
        for (a, sigma) in self.packed_cov.iter().enumerate() {
            let scale = sbar[(a, a)];
            let ws = w.as_mut_slice();
            let mut start = 0;
            for l in 0..f {
                let col = &sigma[start..start + l + 1];
                start += l + 1;
                for (x, y) in ws[l * f..l * f + l + 1].iter_mut().zip(col) {
                    *x += scale * y;
                }
            }
        }
        let amp = &ph.amplitude;
        let damp: Vec<f64> = (0..f)
            .map(|j| (-0.5 * ph.omega_s.row(j).dot(&ph.omega.row(j))).exp())
            .collect();
        let (sin, cos): (Vec<f64>, Vec<f64>) = ph.mu.iter().map(|u| u.sin_cos()).unzip();
        let pairs = run_at(
            self.simd,
            PairAdjoint {
                f,
                w: w.as_slice(),
                amp,
                minus: &self.pairs.minus,
                plus: &self.pairs.plus,
                sin: &sin,
                cos: &cos,
                upper: vec![0.0; f * f],
                mu_bar: vec![0.0; f],
                diag: vec![0.0; f],
            },
        );
        let PairAdjoint {
            upper,
            mut mu_bar,
            diag,
            ..
        } = pairs;
        // Σ̄ = U + Uᵀ − diag(U) for the upper triangle U of Σ̄ (diagonal included).
        let mut upper = DMatrix::from_vec(f, f, upper);
        // The mean, through E[φ], and V, through s⁻¹Cov[x, φ].
        let ubar = weights * &mbar;
        let ov = &ph.omega * &bar.io;
        for j in 0..f {
            let g = amp[j] * damp[j] * sin[j];
            let h = amp[j] * damp[j] * cos[j];
            let r = ov.row(j).dot(&weights.row(j));
            mu_bar[j] += ubar[j] * h - r * g;
            upper[(j, j)] += diag[j] - 0.5 * (ubar[j] * g + r * h);
        }
        let mean = ph.omega.tr_mul(&DVector::from_vec(mu_bar));
        let half = ph.omega.tr_mul(&(&upper * &ph.omega));
        let on_diag =
            DMatrix::from_fn(f, ph.omega.ncols(), |j, k| upper[(j, j)] * ph.omega[(j, k)]);
        let cov = &half + half.transpose() - ph.omega.tr_mul(&on_diag);
        Ok(InputAdjoint {
            mean,
            cov,
            params: DVector::zeros(0),
        })
    }
}

/// The F×F pair terms of the adjoint: Σ̄'s α + β (the upper triangle, column by
/// column), the row sums of β − α and μ̄'s pair sums, each pair once, vectorised
/// along the columns, from the forward pass's exponentials.
struct PairAdjoint<'a> {
    f: usize,
    w: &'a [f64],
    amp: &'a [f64],
    /// E⁻, packed by columns of the upper triangle.
    minus: &'a [f64],
    /// E⁺, packed likewise.
    plus: &'a [f64],
    sin: &'a [f64],
    cos: &'a [f64],
    /// Σ̄'s upper triangle (column-major F×F, zero below the diagonal).
    upper: Vec<f64>,
    mu_bar: Vec<f64>,
    diag: Vec<f64>,
}

impl SimdTask for PairAdjoint<'_> {
    type Output = Self;

    #[inline(always)]
    fn run<A: Arith>(mut self) -> Self {
        let f = self.f;
        let (mut row_diag, mut row_mu) = (vec![0.0; f], vec![0.0; f]);
        let mut start = 0;
        for l in 0..f {
            let col = l * f;
            let n = l + 1;
            let (al, sl, cl) = (self.amp[l], self.sin[l], self.cos[l]);
            let w = &self.w[col..col + n];
            let (minus, plus) = (&self.minus[start..start + n], &self.plus[start..start + n]);
            start += n;
            let out = &mut self.upper[col..col + n];
            let (amp, sin, cos) = (&self.amp[..n], &self.sin[..n], &self.cos[..n]);
            let (diag, mu_bar) = (&mut self.diag[..n], &mut self.mu_bar[..n]);
            let (row_diag, row_mu) = (&mut row_diag[..n], &mut row_mu[..n]);
            for j in 0..n {
                let half = 0.5 * w[j] * amp[j] * al;
                let (em, ep) = (minus[j], plus[j]);
                let (cc, ss) = (cos[j] * cl, sin[j] * sl);
                let (sc, cs) = (sin[j] * cl, cos[j] * sl);
                let alpha = half * em * (cc + ss);
                let beta = half * ep * (cc - ss);
                out[j] = alpha + beta;
                let (p, q) = (ep * (sc + cs), em * (sc - cs));
                // Row j of the pair (j, l), and row l of its mirror (l, j).
                row_diag[j] = beta - alpha;
                row_mu[j] = 2.0 * half * (p + q);
                diag[j] += beta - alpha;
                mu_bar[j] += 2.0 * half * (p - q);
            }
            // The mirror images (l, j), j < l; the diagonal pair counts once.
            self.diag[l] += sum(&row_diag[..l]);
            self.mu_bar[l] += sum(&row_mu[..l]);
        }
        self
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use crate::belief::{Gaussian, Moments};
    use crate::derivatives::{MomentAdjoint, adjoint_rel_diff, moment_jacobian};
    use crate::linalg::SimdLevel;
    use crate::models::{Blr, Features};
    use crate::node::ExactMoments;
    use nalgebra::{DMatrix, DVector};
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    /// A BLR on `f` random Fourier features of a `d`-dimensional input with `e`
    /// outputs, random weight means and covariances (for the adjoint tests).
    pub(crate) fn random_rff_blr(rng: &mut StdRng, d: usize, f: usize, e: usize) -> Blr {
        let ell = DVector::from_fn(d, |_, _| rng.random_range(-0.5..0.5));
        let features = Features::rff_sampled(f, ell, rng).expect("features");
        let mean = DMatrix::from_fn(f, e, |_, _| rng.random_range(-1.0..1.0));
        let cov = (0..e)
            .map(|_| {
                let a = DMatrix::from_fn(f, f, |_, _| rng.random_range(-0.3..0.3));
                &a * a.transpose()
            })
            .collect();
        Blr::new(features, mean, cov, DVector::from_element(e, 0.1)).expect("blr")
    }

    #[test]
    fn hand_adjoint_matches_dual_numbers() {
        let mut rng = StdRng::seed_from_u64(9);
        // the last past the split of the pair loop between threads
        for (d, f, e) in [(1, 3, 1), (3, 12, 2), (5, 30, 4), (4, 70, 3)] {
            let blr = random_rff_blr(&mut rng, d, f, e);
            let a = DMatrix::from_fn(d, d, |_, _| rng.random_range(-0.5..0.5));
            let s = &a * a.transpose() + DMatrix::identity(d, d) * 0.05;
            let m = DVector::from_fn(d, |_, _| rng.random_range(-1.0..1.0));
            let input = Gaussian::new(m, s).expect("input");
            let dense = moment_jacobian(&blr, &input, false).expect("jacobian");
            assert!(blr.moments_with_adjoint(None, &input).is_some());
            let bars: Vec<Moments<f64>> = (0..3)
                .map(|_| Moments {
                    mean: DVector::from_fn(e, |_, _| rng.random_range(-1.0..1.0)),
                    cov: DMatrix::from_fn(e, e, |_, _| rng.random_range(-1.0..1.0)),
                    io: DMatrix::from_fn(d, e, |_, _| rng.random_range(-1.0..1.0)),
                })
                .collect();
            for simd in SimdLevel::supported() {
                let hand = blr
                    .rff_adjoint(&input, simd)
                    .expect("an RFF BLR has an adjoint")
                    .expect("adjoint");
                assert!((&hand.moments().cov - &dense.moments.cov).amax() < 1e-12);
                for bar in &bars {
                    let got = hand.vjp(bar).expect("hand");
                    let want = dense.vjp(bar).expect("dense");
                    let diff = adjoint_rel_diff(&got, &want);
                    assert!(diff < 1e-10, "{simd:?}, D {d}, F {f}, E {e}: {diff:e}");
                }
            }
        }
    }

    /// Phases far wider than 2π (an input far wider than the length-scales): every
    /// pair term underflows to 0 cleanly, never 0 · ∞.
    #[test]
    fn wide_phases_give_a_finite_adjoint() {
        let mut rng = StdRng::seed_from_u64(3);
        let features =
            Features::rff_sampled(20, DVector::from_element(2, -3.0), &mut rng).expect("rff");
        let mean = DMatrix::from_element(20, 1, 0.3);
        let blr = Blr::new(
            features,
            mean,
            vec![DMatrix::identity(20, 20) * 0.01],
            DVector::from_element(1, 0.1),
        )
        .expect("blr");
        let input =
            Gaussian::new(DVector::zeros(2), DMatrix::identity(2, 2) * 100.0).expect("input");
        let hand = blr
            .rff_adjoint(&input, SimdLevel::detected())
            .expect("RFF")
            .expect("adjoint");
        let bar = Moments {
            mean: DVector::from_element(1, 1.0),
            cov: DMatrix::from_element(1, 1, 1.0),
            io: DMatrix::from_element(2, 1, 1.0),
        };
        let got = hand.vjp(&bar).expect("vjp");
        assert!(
            got.mean.iter().chain(got.cov.iter()).all(|v| v.is_finite()),
            "{got:?}"
        );
        let want = moment_jacobian(&blr, &input, false)
            .expect("jacobian")
            .vjp(&bar)
            .expect("dense");
        // Both are zero up to rounding here (the features average out).
        assert!((&got.mean - &want.mean).amax() < 1e-12, "{got:?}\n{want:?}");
        assert!((&got.cov - &want.cov).amax() < 1e-12, "{got:?}\n{want:?}");
    }
}
