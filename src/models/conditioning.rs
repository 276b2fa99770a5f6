//! Conditioning a full GP on more training points with its hyper-parameters fixed, in
//! O(n²) per point and output instead of the O(n³) of a new posterior: GP-MPC's
//! update of the model within a trial.
//!
//! With W = (K + σ_n²I)⁻¹ on the n points so far, a new input x with
//! k = k(X, x), w = W k and the Schur complement s = k(x, x) + σ_n² − kᵀw (the square of
//! the new diagonal entry of the extended Cholesky factor, so this is the rank-one
//! extension of the factor written for its inverse), the extended inverse is
//!
//! W⁺ = [[W + w wᵀ/s, −w/s], [−wᵀ/s, 1/s]]
//!
//! and β⁺ = W⁺ [y; y_x]. The result equals [`full_posterior`](super::posterior::full_posterior)
//! on the extended data up to rounding (a test checks both) — except for jitter:
//! where the first factorisation needed jitter, the extension adds none for the new
//! point.

use super::kernel::se_ard_cross;
use super::moment_matching::{GpSummary, VarianceTerm};
use crate::error::{Error, Result};
use crate::linalg::check_finite;
use nalgebra::{DMatrix, DVector};

/// Schur complements below this multiple of σ_n² mean that the new point repeats one
/// the posterior has already seen (to rounding): the extension would be singular.
const MIN_SCHUR: f64 = 1e-9;

/// The full GP summary `g` (training inputs `inputs`, n×D, and targets `targets`,
/// n×E) extended by the point `x` (D) with targets `y` (E): the summary on n + 1
/// points with the same hyper-parameters.
pub fn extend_full_posterior(
    g: &GpSummary<f64>,
    targets: &DMatrix<f64>,
    x: &[f64],
    y: &[f64],
) -> Result<GpSummary<f64>> {
    let d = g.log_hyp.nrows().saturating_sub(2);
    let e = g.beta.len();
    let VarianceTerm::Model(w) = &g.variance else {
        return Err(Error::invalid(
            "GP summary",
            "only a full GP with its variance term can be conditioned on new points",
        ));
    };
    if x.len() != d {
        return Err(Error::dims("new GP training input", d, x.len()));
    }
    if y.len() != e || targets.ncols() != e {
        return Err(Error::dims("new GP training targets (outputs)", e, y.len()));
    }
    check_finite("new GP training input", x)?;
    check_finite("new GP training targets", y)?;
    let xrow = DMatrix::from_row_slice(1, d, x);
    let (mut centres, mut beta, mut ws) = (Vec::new(), Vec::new(), Vec::new());
    for a in 0..e {
        let c = &g.centres[a];
        let n = c.nrows();
        if targets.nrows() != n || w[a].shape() != (n, n) {
            return Err(Error::dims(
                "GP training targets (rows = training points)",
                n,
                targets.nrows(),
            ));
        }
        let hyp = g.log_hyp.column(a);
        let k = se_ard_cross(c, &xrow, hyp).column(0).into_owned();
        let sn2 = (2.0 * hyp[d + 1]).exp();
        let kss = (2.0 * hyp[d]).exp() + sn2;
        let wk = &w[a] * &k;
        let s = kss - k.dot(&wk);
        if s.is_nan() || s <= MIN_SCHUR * sn2 {
            return Err(Error::NotPositiveDefinite {
                context: format!(
                    "GP kernel matrix of output {a} extended by a new point (Schur complement {s:e})"
                ),
                pivot: n,
                jitter_tried: 0.0,
            });
        }
        let mut wn = DMatrix::zeros(n + 1, n + 1);
        wn.view_mut((0, 0), (n, n))
            .copy_from(&(&w[a] + &wk * wk.transpose() / s));
        for i in 0..n {
            wn[(i, n)] = -wk[i] / s;
            wn[(n, i)] = -wk[i] / s;
        }
        wn[(n, n)] = 1.0 / s;
        let yn = DVector::from_iterator(n + 1, targets.column(a).iter().copied().chain([y[a]]));
        beta.push(&wn * yn);
        ws.push(wn);
        centres.push(with_row(c, x));
    }
    Ok(GpSummary {
        centres,
        beta,
        log_hyp: g.log_hyp.clone(),
        variance: VarianceTerm::Model(ws),
    })
}

/// `m` with `row` appended (its length the number of columns).
pub(crate) fn with_row(m: &DMatrix<f64>, row: &[f64]) -> DMatrix<f64> {
    let n = m.nrows();
    let mut out = m.clone().insert_row(n, 0.0);
    out.row_mut(n).copy_from_slice(row);
    out
}
