//! Exact moments of SE-ARD GP predictions under a Gaussian input, generic over the
//! scalar (pilco-matlab's gp0/gp1/gp2 formulas; conformance README §5.2–5.4).
//!
//! The kernel expectations q and Q are [`se_expectations`](super::se_expectations)'s,
//! shared with the RBF features of Bayesian linear regression.
//!
//! A GP here is summarised by its per-output centres X_a (training or inducing
//! inputs), weights β_a and the variance term: for the full GP W_a = (K_a + σ_n²I)⁻¹,
//! for FITC W_a = K_mm⁻¹ − B⁻¹, or none for the posterior mean alone. With ν_i = x_i − m,
//!
//! * M_a = Σ_i β_ai q_ai, q_ai = σ_f² |sΛ_a⁻¹ + I|^{-½} exp(−½ ν_iᵀ(s + Λ_a)⁻¹ν_i)
//! * C(:, a) = Σ_i β_ai q_ai (s + Λ_a)⁻¹ ν_i
//! * S_ab = β_aᵀ Q_ab β_b − M_a M_b + [a = b](σ_f² − tr(W_a Q_aa))   (full GP, FITC)
//!   or + 1e-6 [a = b] (posterior mean only, as pilco's gp2)
//!   or + [a = b] tr(Σ_a Q_aa)   (Bayesian linear regression over the kernels as
//!   features, β_a and Σ_a the weight posterior's mean and covariance: the BLR's RBF
//!   features take this path, so both models share it).

use super::se_expectations::{SeFirst, se_first, se_second};
use crate::belief::Moments;
use crate::error::{Error, Result};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};

/// The variance contribution of the model.
#[derive(Debug, Clone)]
pub enum VarianceTerm<T: Scalar> {
    /// Full GP or FITC: σ_f² − tr(W_a Q_aa) per output.
    Model(Vec<DMatrix<T>>),
    /// Posterior mean only: a fixed diagonal jitter (1e-6 in pilco's gp2).
    MeanOnly(f64),
    /// Bayesian linear regression with the kernels as features: the weight
    /// covariances Σ_a; + tr(Σ_a Q_aa) per output, no prior variance.
    Weights(Vec<DMatrix<T>>),
}

/// What moment matching needs of a GP posterior.
#[derive(Debug, Clone)]
pub struct GpSummary<T: Scalar> {
    /// Per output, the n_a×D centres (training or inducing inputs).
    pub centres: Vec<DMatrix<T>>,
    /// Per output, the weights β_a (length n_a).
    pub beta: Vec<DVector<T>>,
    /// (D+2)×E log hyper-parameters.
    pub log_hyp: DMatrix<T>,
    /// The variance term.
    pub variance: VarianceTerm<T>,
}

/// Exact moments of the GP prediction for x ~ N(m, s).
pub fn gp_moments<T: Scalar>(
    g: &GpSummary<T>,
    m: &DVector<T>,
    s: &DMatrix<T>,
) -> Result<Moments<T>> {
    let d = m.len();
    let e = g.beta.len();
    let mut mean = DVector::zeros(e);
    let mut io = DMatrix::zeros(d, e);
    let mut first: Vec<SeFirst<T>> = Vec::with_capacity(e);
    for a in 0..e {
        let log_ell: Vec<T> = (0..d).map(|k| g.log_hyp[(k, a)]).collect();
        let f = se_first(&g.centres[a], &log_ell, g.log_hyp[(d, a)], m, s)?;
        let bq = f.q.component_mul(&g.beta[a]);
        mean[a] = bq.sum();
        // C(:, a) = Σ_i β_ai q_ai d_ai
        io.column_mut(a).copy_from(&(&f.dir * bq));
        first.push(f);
    }
    let mut cov = DMatrix::zeros(e, e);
    for a in 0..e {
        for b in 0..=a {
            let (ba, bb) = (&g.beta[a], &g.beta[b]);
            let w = match &g.variance {
                VarianceTerm::Model(w) | VarianceTerm::Weights(w) if a == b => Some(&w[a]),
                _ => None,
            };
            let mut acc = T::zero();
            let mut tr = T::zero();
            se_second(&first[a], &first[b], s, |i, j, q| {
                acc += ba[i] * q * bb[j];
                if let Some(w) = w {
                    tr += w[(i, j)] * q;
                }
            })?;
            let mut sab = acc - mean[a] * mean[b];
            if a == b {
                match &g.variance {
                    VarianceTerm::Model(_) => sab += (g.log_hyp[(d, a)] * T::cst(2.0)).exp() - tr,
                    VarianceTerm::Weights(_) => sab += tr,
                    VarianceTerm::MeanOnly(_) => {}
                }
                // A variance is never negative; βᵀQβ − M² cancels to a negative
                // number when huge length-scales make the weights β huge.
                if sab.re() < 0.0 {
                    sab = T::zero();
                }
                if let VarianceTerm::MeanOnly(j) = &g.variance {
                    sab += T::cst(*j);
                }
            }
            cov[(a, b)] = sab;
            cov[(b, a)] = sab;
        }
    }
    Ok(Moments { mean, cov, io })
}

/// The GP prediction at a point over any scalar: mean Σ_i β_i k(x, c_i) and, for
/// models with variance, σ_f² − kᵀ W k (the latent variance, without noise). The
/// summary's numbers may be f64 constants or of the point's scalar type.
pub fn predict_summary<S: Scalar, T: Scalar + From<S>>(
    g: &GpSummary<S>,
    x: &DVector<T>,
) -> crate::node::Prediction<T> {
    let d = x.len();
    let e = g.beta.len();
    let half = T::cst(0.5);
    let mut mean = DVector::zeros(e);
    let mut var = DVector::zeros(e);
    for a in 0..e {
        let c = &g.centres[a];
        let inv_ell: Vec<T> = (0..d).map(|k| T::from(-g.log_hyp[(k, a)]).exp()).collect();
        let sf2 = (T::from(g.log_hyp[(d, a)]) * T::cst(2.0)).exp();
        let k = DVector::from_fn(c.nrows(), |i, _| {
            let mut r2 = T::zero();
            for kk in 0..d {
                let u = (T::from(c[(i, kk)]) - x[kk]) * inv_ell[kk];
                r2 += u * u;
            }
            sf2 * (-r2 * half).exp()
        });
        let mut m = T::zero();
        for i in 0..k.len() {
            m += k[i] * T::from(g.beta[a][i]);
        }
        mean[a] = m;
        if let VarianceTerm::Model(w) | VarianceTerm::Weights(w) = &g.variance {
            let mut q = T::zero();
            for j in 0..k.len() {
                let mut row = T::zero();
                for i in 0..k.len() {
                    row += T::from(w[a][(i, j)]) * k[i];
                }
                q += row * k[j];
            }
            var[a] = match g.variance {
                VarianceTerm::Weights(_) => q,
                _ => sf2 - q,
            };
        }
    }
    let variance = match g.variance {
        VarianceTerm::Model(_) | VarianceTerm::Weights(_) => Some(var),
        VarianceTerm::MeanOnly(_) => None,
    };
    crate::node::Prediction { mean, variance }
}

/// Predictive mean and latent variance (clamped at 0) of a GP summary at one point.
pub(crate) fn predict_point(
    g: &GpSummary<f64>,
    x: &DVector<f64>,
) -> Result<(DVector<f64>, DVector<f64>)> {
    let d = g.log_hyp.nrows() - 2;
    if x.len() != d {
        return Err(Error::dims("GP prediction point", d, x.len()));
    }
    let p = predict_summary::<f64, f64>(g, x);
    let var = p
        .variance
        .unwrap_or_else(|| DVector::zeros(p.mean.len()))
        .map(|v| v.max(0.0));
    Ok((p.mean, var))
}
