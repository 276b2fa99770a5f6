//! The squared-exponential ARD kernel.
//!
//! Hyper-parameters follow pilco-matlab: a (D+2)×E matrix of logs, column a =
//! `[log ℓ_a1 … log ℓ_aD, log σ_f,a, log σ_n,a]`, and
//! k_a(x, x') = σ_f,a² exp(−½ (x − x')ᵀ Λ_a⁻¹ (x − x')), Λ_a = diag(ℓ_a²).

use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVectorView};

/// k(x_i, x'_j) for the rows of `x1` (n1×D) and `x2` (n2×D), with log length-scales
/// and log signal std taken from column `a` of `log_hyp`.
pub fn se_ard_cross<T: Scalar>(
    x1: &DMatrix<T>,
    x2: &DMatrix<T>,
    log_hyp: DVectorView<'_, T>,
) -> DMatrix<T> {
    let d = x1.ncols();
    let inv_ell: Vec<T> = (0..d).map(|k| (-log_hyp[k]).exp()).collect();
    let sf2 = (log_hyp[d] * T::cst(2.0)).exp();
    DMatrix::from_fn(x1.nrows(), x2.nrows(), |i, j| {
        let mut r2 = T::zero();
        for k in 0..d {
            let u = (x1[(i, k)] - x2[(j, k)]) * inv_ell[k];
            r2 += u * u;
        }
        sf2 * (-r2 * T::cst(0.5)).exp()
    })
}
