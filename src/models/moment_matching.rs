//! Exact moments of SE-ARD GP predictions under a Gaussian input, generic over the
//! scalar (pilco-matlab's gp0/gp1/gp2 formulas; conformance README §5.2–5.4).
//!
//! A GP here is summarised by its per-output centres X_a (training or inducing
//! inputs), weights β_a and the variance term: for the full GP W_a = (K_a + σ_n²I)⁻¹,
//! for FITC W_a = K_mm⁻¹ − B⁻¹, or none for the posterior mean alone. With ν_i = x_i − m,
//!
//! * M_a = Σ_i β_ai q_ai, q_ai = σ_f² |sΛ_a⁻¹ + I|^{-½} exp(−½ ν_iᵀ(s + Λ_a)⁻¹ν_i)
//! * C(:, a) = Σ_i β_ai q_ai (s + Λ_a)⁻¹ ν_i
//! * S_ab = β_aᵀ Q_ab β_b − M_a M_b + [a = b](σ_f² − tr(W_a Q_aa))   (full GP, FITC)
//!   or + 1e-6 [a = b] (posterior mean only, as pilco's gp2).

use crate::belief::Moments;
use crate::error::{Error, Result};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector, Dyn, LU};

/// The variance contribution of the model.
#[derive(Debug, Clone)]
pub enum VarianceTerm<T: Scalar> {
    /// Full GP or FITC: σ_f² − tr(W_a Q_aa) per output.
    Model(Vec<DMatrix<T>>),
    /// Posterior mean only: a fixed diagonal jitter (1e-6 in pilco's gp2).
    MeanOnly(f64),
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
    let half = T::cst(0.5);
    let eye = DMatrix::<T>::identity(d, d);
    let mut mean = DVector::zeros(e);
    let mut io = DMatrix::zeros(d, e);
    // ν_a Λ_a⁻¹ rows and the log kernel values k_a(x_i, m).
    let mut scaled: Vec<DMatrix<T>> = Vec::with_capacity(e);
    let mut logk: Vec<DVector<T>> = Vec::with_capacity(e);
    for a in 0..e {
        let x = &g.centres[a];
        let n = x.nrows();
        let inv_ell: Vec<T> = (0..d).map(|k| (-g.log_hyp[(k, a)]).exp()).collect();
        let sf2 = (g.log_hyp[(d, a)] * T::cst(2.0)).exp();
        // in = ν diag(1/ℓ)
        let inp = DMatrix::from_fn(n, d, |i, k| (x[(i, k)] - m[k]) * inv_ell[k]);
        let il = DMatrix::from_diagonal(&DVector::from_vec(inv_ell.clone()));
        let b = &il * s * &il + &eye;
        let lu = b.clone().lu();
        let t = lu
            .solve(&inp.transpose())
            .ok_or_else(|| singular("I + ℓ⁻¹ s ℓ⁻¹"))?; // d × n = B⁻¹ inᵀ
        let log_det = log_det(&lu).ok_or_else(|| singular("I + ℓ⁻¹ s ℓ⁻¹"))?;
        let c = (sf2.ln() - log_det * half).exp();
        let mut lb = DVector::zeros(n);
        let mut sum = T::zero();
        for i in 0..n {
            let mut q = T::zero();
            for k in 0..d {
                q += inp[(i, k)] * t[(k, i)];
            }
            let l = (-q * half).exp();
            lb[i] = l * g.beta[a][i];
            sum += lb[i];
        }
        mean[a] = sum * c;
        // C(:, a) = c · diag(1/ℓ) B⁻¹ inᵀ lb
        let v = &il * (&t * &lb) * c;
        io.column_mut(a).copy_from(&v);
        let sq = DMatrix::from_fn(n, d, |i, k| inp[(i, k)] * inv_ell[k]);
        scaled.push(sq);
        logk.push(DVector::from_fn(n, |i, _| {
            let mut r = T::zero();
            for k in 0..d {
                r += inp[(i, k)] * inp[(i, k)];
            }
            sf2.ln() - r * half
        }));
    }
    let mut cov = DMatrix::zeros(e, e);
    for a in 0..e {
        for b in 0..=a {
            let lam = DVector::from_fn(d, |k, _| {
                (g.log_hyp[(k, a)] * T::cst(-2.0)).exp() + (g.log_hyp[(k, b)] * T::cst(-2.0)).exp()
            });
            let r = s * DMatrix::from_diagonal(&lam) + &eye;
            let lu = r.clone().lu();
            let log_det = log_det(&lu).ok_or_else(|| singular("I + s(Λa⁻¹ + Λb⁻¹)"))?;
            let tm = lu.solve(s).ok_or_else(|| singular("I + s(Λa⁻¹ + Λb⁻¹)"))? * half;
            let za = &scaled[a];
            let zb = &scaled[b];
            let zat = za * &tm; // n_a × d
            let zbt = zb * &tm;
            let qa = DVector::from_fn(za.nrows(), |i, _| logk[a][i] + zat.row(i).dot(&za.row(i)));
            let qb = DVector::from_fn(zb.nrows(), |j, _| logk[b][j] + zbt.row(j).dot(&zb.row(j)));
            let cross = &zat * zb.transpose() * T::cst(2.0);
            // Q_ij / (σ_fa² σ_fb²) is the expectation of a product of two kernels, so
            // log Q_ij ≤ log σ_fa² + log σ_fb². The expansion below cancels large terms
            // for extreme length-scales; the bound keeps rounding from overflowing exp.
            let bound = (g.log_hyp[(d, a)] + g.log_hyp[(d, b)]) * T::cst(2.0);
            let offset = -log_det * half;
            let mut acc = T::zero();
            let mut tr = T::zero();
            for j in 0..zb.nrows() {
                for i in 0..za.nrows() {
                    let mut expo = qa[i] + qb[j] + cross[(i, j)];
                    if expo.re() > bound.re() {
                        expo = bound;
                    }
                    let q = (expo + offset).exp();
                    acc += g.beta[a][i] * q * g.beta[b][j];
                    if a == b
                        && let VarianceTerm::Model(w) = &g.variance
                    {
                        tr += w[a][(i, j)] * q;
                    }
                }
            }
            let mut sab = acc - mean[a] * mean[b];
            if a == b {
                if let VarianceTerm::Model(_) = &g.variance {
                    sab += (g.log_hyp[(d, a)] * T::cst(2.0)).exp() - tr;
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

/// log |A| from A's LU factors, or `None` when the determinant is not positive (or
/// not finite). Summing log |u_ii| never overflows, unlike the determinant itself,
/// which reaches ∞ for length-scales of e⁻⁹⁰ and turns ∞·0 into NaN.
pub(crate) fn log_det<T: Scalar>(lu: &LU<T, Dyn, Dyn>) -> Option<T> {
    let u = lu.u();
    let mut sign: f64 = lu.p().determinant();
    let mut acc = T::zero();
    for i in 0..u.nrows() {
        let v = u[(i, i)];
        if v.re() < 0.0 {
            sign = -sign;
        }
        acc += v.abs().ln();
    }
    (sign > 0.0 && acc.re().is_finite()).then_some(acc)
}

fn singular(what: &str) -> Error {
    Error::invalid(
        "input covariance",
        format!("{what} is singular or has a non-positive determinant"),
    )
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
        if let VarianceTerm::Model(w) = &g.variance {
            let mut q = T::zero();
            for j in 0..k.len() {
                let mut row = T::zero();
                for i in 0..k.len() {
                    row += T::from(w[a][(i, j)]) * k[i];
                }
                q += row * k[j];
            }
            var[a] = sf2 - q;
        }
    }
    let variance = match g.variance {
        VarianceTerm::Model(_) => Some(var),
        VarianceTerm::MeanOnly(_) => None,
    };
    crate::node::Prediction { mean, variance }
}
