//! The draws behind noisy expected improvement (Letham, Karrer, Ottoni & Bakshy,
//! "Constrained Bayesian optimization with noisy experiments", 2019).
//!
//! Given draws f_s ~ p(f(x_1 … x_n) | y) of the latent costs at the observed points,
//! f(x) is independent of the noisy y, so p(f(x) | f_s, y) is the noise-free GP
//! conditioned on f_s: mean k(x)ᵀK⁻¹f_s, variance σ_f² − k(x)ᵀK⁻¹k(x), the same for
//! every draw. Noisy EI is then the mean over the draws of the exact expected
//! improvement below min_i f_s,i.

use super::Surrogate;
use super::point_prediction::PointPrediction;
use crate::error::{Error, Result};
use crate::linalg::{JitteredCholesky, symmetrise};
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// The ridge on the noise-free Gram matrix K, relative to σ_f²: it keeps K⁻¹f_s
/// computable when observations cluster around the optimum (a latent standard
/// deviation of 10⁻⁴ σ_f at an observed point, far below any episode cost's noise).
pub const NOISE_FREE_RIDGE: f64 = 1e-8;

/// The draws of one maximisation: K⁻¹f_s, min_i f_s,i and (K + ridge)⁻¹.
#[derive(Debug, Clone)]
pub(crate) struct NoisyImprovement {
    alphas: Vec<DVector<f64>>,
    best: Vec<f64>,
    w0: DMatrix<f64>,
}

impl NoisyImprovement {
    /// `samples` draws of the latent costs at the surrogate's observed points:
    /// f_s = Kβ + L z_s with LLᵀ = K − K(K + σ_n²I)⁻¹K.
    pub fn draw<R: Rng + ?Sized>(
        surrogate: &Surrogate,
        samples: usize,
        rng: &mut R,
    ) -> Result<Self> {
        if samples == 0 {
            return Err(Error::invalid(
                "noisy expected improvement",
                "needs at least one draw",
            ));
        }
        let k = surrogate.gram();
        let n = k.nrows();
        let (w, beta) = surrogate.posterior_parts()?;
        let mean = &k * beta;
        let kw = &k * w;
        let mut cov = &k - &kw * &k;
        symmetrise(&mut cov);
        let ridge = NOISE_FREE_RIDGE * k.diagonal().max();
        for i in 0..n {
            cov[(i, i)] += ridge;
        }
        let l = JitteredCholesky::factor("posterior covariance at the observed points", &cov)?
            .factor_l();
        let mut k0 = k;
        for i in 0..n {
            k0[(i, i)] += ridge;
        }
        let chol0 = JitteredCholesky::factor("noise-free kernel matrix", &k0)?;
        let mut alphas = Vec::with_capacity(samples);
        let mut best = Vec::with_capacity(samples);
        for _ in 0..samples {
            let z = DVector::from_fn(n, |_, _| StandardNormal.sample(rng));
            let f = &mean + &l * z;
            best.push(f.iter().copied().fold(f64::INFINITY, f64::min));
            let a = chol0.solve(&DMatrix::from_column_slice(n, 1, f.as_slice()));
            alphas.push(a.column(0).into_owned());
        }
        Ok(NoisyImprovement {
            alphas,
            best,
            w0: chol0.inverse(),
        })
    }

    /// min_i f_s,i per draw.
    pub fn best(&self) -> &[f64] {
        &self.best
    }

    /// The noise-free GPs' means (one per draw) and their common variance at u.
    pub fn predict(&self, surrogate: &Surrogate, u: &[f64]) -> Result<PointPrediction> {
        surrogate.kernel_with(&self.alphas, &self.w0, u)
    }
}
