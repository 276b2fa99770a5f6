//! Training of the FITC sparse GP: hyper-parameters of every output and the shared
//! inducing inputs, jointly, by L-BFGS on the FITC negative log marginal likelihood
//! with the same safeguards as the full GP ([`Curb`](super::training::Curb)).
//!
//! For one output, with U = K_mm⁻¹K_mn, Γ = diag(σ_f² − diag(K_nm U)) + σ_n²I and
//! C = K_nm U + Γ, the objective is ½ yᵀC⁻¹y + ½ log|C| + n/2 log 2π, evaluated with
//! the Woodbury identity in O(n n_p²) (B = K_mm + K_mn Γ⁻¹ K_nm). Its gradient is
//! hand-derived: with α = C⁻¹y, Φ = C⁻¹ − ααᵀ and Φ̃ = Φ − diag(Φ),
//!
//! d nlml = tr(A₁ dK_nm) − ½ tr(A₂ dK_mm) + ½ (dσ_f² + dσ_n²) tr Φ,
//! A₁ = UΦ̃ (n_p×n), A₂ = A₁Uᵀ,
//!
//! chained to the log hyper-parameters and the inducing inputs through the SE-ARD
//! kernel. A property test checks it against dual numbers on an independent dense
//! formula ([`fitc_neg_log_likelihood_dense`]).

use super::kernel::se_ard_cross;
use super::posterior::FITC_RIDGE;
use super::training::{OutputFit, TrainingOptions, curb_penalty, input_std};
use crate::error::{Error, Result};
use crate::linalg::cholesky_generic;
use crate::optim::{Objective, minimize};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

/// FITC negative log marginal likelihood of one output and its gradient with respect
/// to θ = [log ℓ (D); log σ_f; log σ_n] and to the inducing inputs `z` (n_p×D).
pub fn fitc_likelihood_and_gradient(
    x: &DMatrix<f64>,
    y: &DVector<f64>,
    theta: &[f64],
    z: &DMatrix<f64>,
) -> Result<(f64, Vec<f64>, DMatrix<f64>)> {
    let (n, d) = x.shape();
    let np = z.nrows();
    if theta.len() != d + 2 || z.ncols() != d {
        return Err(Error::dims(
            "FITC hyper-parameters (D + 2)",
            d + 2,
            theta.len(),
        ));
    }
    if let Some(i) = theta.iter().chain(z.iter()).position(|t| !t.is_finite()) {
        return Err(Error::NonFinite {
            context: "FITC hyper-parameters and inducing inputs".into(),
            index: i,
            value: theta
                .iter()
                .chain(z.iter())
                .nth(i)
                .copied()
                .unwrap_or(f64::NAN),
        });
    }
    let hyp = DVector::from_column_slice(theta);
    let sf2 = (2.0 * theta[d]).exp();
    let sn2 = (2.0 * theta[d + 1]).exp();
    let kmm_se = se_ard_cross(z, z, hyp.rows(0, d + 2));
    let mut kmm = kmm_se.clone();
    for i in 0..np {
        kmm[(i, i)] += FITC_RIDGE;
    }
    let kmn = se_ard_cross(z, x, hyp.rows(0, d + 2));
    let cmm = cholesky_generic("FITC K_mm", kmm.clone())?;
    let u = cmm.solve(&kmn);
    let gamma = DVector::from_fn(n, |j, _| sf2 - kmn.column(j).dot(&u.column(j)) + sn2);
    if let Some(j) = gamma.iter().position(|g| *g <= 0.0) {
        return Err(Error::NotPositiveDefinite {
            context: "FITC diagonal Γ".into(),
            pivot: j,
            jitter_tried: 0.0,
        });
    }
    let v = DMatrix::from_fn(np, n, |i, j| kmn[(i, j)] / gamma[j]);
    let b = &kmm + &v * kmn.transpose();
    let cb = cholesky_generic("FITC B", b)?;
    let binv_v = cb.solve(&v);
    // α = C⁻¹y = Γ⁻¹y − Vᵀ B⁻¹ V y (Woodbury).
    let y_gamma = DVector::from_fn(n, |j, _| y[j] / gamma[j]);
    let alpha = &y_gamma - binv_v.transpose() * (&kmn * &y_gamma);
    let log_det_c = cb.log_det() - cmm.log_det() + gamma.iter().map(|g| g.ln()).sum::<f64>();
    let nlml =
        0.5 * y.dot(&alpha) + 0.5 * log_det_c + 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
    // diag(Φ) and UΦ̃.
    let diag_phi = DVector::from_fn(n, |j, _| {
        1.0 / gamma[j] - v.column(j).dot(&binv_v.column(j)) - alpha[j] * alpha[j]
    });
    let tr_phi = diag_phi.sum();
    let u_gamma = DMatrix::from_fn(np, n, |i, j| u[(i, j)] / gamma[j]);
    let u_cinv = u_gamma - (&u * v.transpose()) * &binv_v;
    let u_alpha = &u * &alpha;
    let mut a1 = u_cinv - &u_alpha * alpha.transpose();
    for j in 0..n {
        for i in 0..np {
            a1[(i, j)] -= u[(i, j)] * diag_phi[j];
        }
    }
    let a2 = &a1 * u.transpose();
    // Chain to θ and Z.
    let inv_ell2: Vec<f64> = (0..d).map(|k| (-2.0 * theta[k]).exp()).collect();
    let mut g = vec![0.0; d + 2];
    let mut gz = DMatrix::zeros(np, d);
    for j in 0..n {
        for i in 0..np {
            let w = a1[(i, j)] * kmn[(i, j)];
            g[d] += 2.0 * w;
            for k in 0..d {
                let dx = z[(i, k)] - x[(j, k)];
                g[k] += w * dx * dx * inv_ell2[k];
                gz[(i, k)] -= w * dx * inv_ell2[k];
            }
        }
    }
    for l in 0..np {
        for i in 0..np {
            let w = a2[(i, l)] * kmm_se[(i, l)];
            g[d] -= w;
            for k in 0..d {
                let dz = z[(i, k)] - z[(l, k)];
                g[k] -= 0.5 * w * dz * dz * inv_ell2[k];
                gz[(i, k)] += w * dz * inv_ell2[k];
            }
        }
    }
    g[d] += sf2 * tr_phi;
    g[d + 1] = sn2 * tr_phi;
    Ok((nlml, g, gz))
}

/// The same likelihood from the dense n×n matrix C = K_nm K_mm⁻¹ K_mn + Γ, over any
/// scalar: an independent formula (no Woodbury identity) for testing the gradient.
pub fn fitc_neg_log_likelihood_dense<T: Scalar>(
    x: &DMatrix<T>,
    y: &DVector<T>,
    theta: &[T],
    z: &DMatrix<T>,
) -> Result<T> {
    let (n, d) = x.shape();
    let hyp = DVector::from_column_slice(theta);
    let mut kmm = se_ard_cross(z, z, hyp.rows(0, d + 2));
    for i in 0..z.nrows() {
        kmm[(i, i)] += T::cst(FITC_RIDGE);
    }
    let kmn = se_ard_cross(z, x, hyp.rows(0, d + 2));
    let mut c = kmn.transpose() * cholesky_generic("FITC K_mm", kmm)?.solve(&kmn);
    // The FITC diagonal: Q_jj + Γ_j = σ_f² + σ_n².
    let sf2 = (theta[d] * T::cst(2.0)).exp();
    let sn2 = (theta[d + 1] * T::cst(2.0)).exp();
    for j in 0..n {
        c[(j, j)] = sf2 + sn2;
    }
    let cc = cholesky_generic("FITC C", c)?;
    Ok(y.dot(&cc.solve_vec(y)) * T::cst(0.5)
        + cc.log_det() * T::cst(0.5)
        + T::cst(0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln()))
}

/// The joint objective over all outputs' θ and the shared inducing inputs.
struct FitcObjective<'a> {
    x: &'a DMatrix<f64>,
    y: &'a DMatrix<f64>,
    np: usize,
    std_x: Vec<f64>,
    options: &'a TrainingOptions,
}

impl FitcObjective<'_> {
    fn split(&self, p: &[f64]) -> (DMatrix<f64>, DMatrix<f64>) {
        let d = self.x.ncols();
        let e = self.y.ncols();
        let h = (d + 2) * e;
        (
            DMatrix::from_column_slice(d + 2, e, &p[..h]),
            DMatrix::from_column_slice(self.np, d, &p[h..]),
        )
    }
}

impl Objective for FitcObjective<'_> {
    fn value_and_gradient(&self, p: &[f64]) -> Result<(f64, Vec<f64>)> {
        let (hyp, z) = self.split(p);
        let d = self.x.ncols();
        let parts: Vec<(f64, Vec<f64>, DMatrix<f64>)> = (0..self.y.ncols())
            .into_par_iter()
            .map(|a| {
                let theta: Vec<f64> = hyp.column(a).iter().copied().collect();
                let (f, mut g, gz) = fitc_likelihood_and_gradient(
                    self.x,
                    &self.y.column(a).into_owned(),
                    &theta,
                    &z,
                )?;
                let (pf, pg) = curb_penalty(&theta, &self.std_x, &self.options.curb);
                for (gi, pi) in g.iter_mut().zip(pg) {
                    *gi += pi;
                }
                Ok((f + pf, g, gz))
            })
            .collect::<Result<_>>()?;
        let mut grad = vec![0.0; p.len()];
        let mut total = 0.0;
        let mut gz_total = DMatrix::zeros(self.np, d);
        for (a, (f, g, gz)) in parts.into_iter().enumerate() {
            total += f;
            grad[a * (d + 2)..(a + 1) * (d + 2)].copy_from_slice(&g);
            gz_total += gz;
        }
        let h = (d + 2) * self.y.ncols();
        grad[h..].copy_from_slice(gz_total.as_slice());
        Ok((total, grad))
    }
}

/// Trains all outputs' log hyper-parameters and the shared inducing inputs jointly,
/// from `init_hyp` ((D+2)×E) and `init_induce` (n_p×D). Returns the trained values
/// and one report per output (iterations and evaluations are those of the joint run).
pub fn train_fitc(
    inputs: &DMatrix<f64>,
    targets: &DMatrix<f64>,
    init_hyp: &DMatrix<f64>,
    init_induce: &DMatrix<f64>,
    options: &TrainingOptions,
) -> Result<(DMatrix<f64>, DMatrix<f64>, Vec<OutputFit>)> {
    super::training::check_data(inputs, targets)?;
    let d = inputs.ncols();
    if init_induce.ncols() != d {
        return Err(Error::dims(
            "FITC inducing inputs (columns = D)",
            d,
            init_induce.ncols(),
        ));
    }
    let objective = FitcObjective {
        x: inputs,
        y: targets,
        np: init_induce.nrows(),
        std_x: input_std(inputs),
        options,
    };
    let mut p0: Vec<f64> = init_hyp.as_slice().to_vec();
    p0.extend_from_slice(init_induce.as_slice());
    let min = minimize(&objective, p0, &options.optimizer)?;
    let (hyp, z) = objective.split(&min.x);
    let reports = (0..targets.ncols())
        .map(|a| {
            let theta: Vec<f64> = hyp.column(a).iter().copied().collect();
            let (nlml, _, _) =
                fitc_likelihood_and_gradient(inputs, &targets.column(a).into_owned(), &theta, &z)?;
            let (penalty, _) = curb_penalty(&theta, &objective.std_x, &options.curb);
            Ok(OutputFit {
                iterations: min.iterations,
                evaluations: min.evaluations,
                neg_log_likelihood: nlml,
                penalty,
                termination: min.termination.clone(),
            })
        })
        .collect::<Result<_>>()?;
    Ok((hyp, z, reports))
}
