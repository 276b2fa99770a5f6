//! Gaussian expectations of the SE-ARD kernel, written once for every model that
//! needs them: the GP's moment matching (pilco-matlab's q and Q, conformance README
//! §5.2) and the RBF features of Bayesian linear regression.
//!
//! For x ~ N(m, s), a kernel k(x, c) = σ_f² exp(−½ (x − c)ᵀΛ⁻¹(x − c)) with
//! Λ = diag(ℓ²), centres c_i and ν_i = c_i − m:
//!
//! * q_i = E\[k(x, c_i)\] = σ_f² |sΛ⁻¹ + I|^{-½} exp(−½ ν_iᵀ(s + Λ)⁻¹ν_i);
//! * Cov\[x, k(x, c_i)\] = q_i s (s + Λ)⁻¹ ν_i, so s⁻¹Cov\[x, k(x, c_i)\] = q_i d_i with the
//!   direction d_i = (s + Λ)⁻¹ν_i (no inverse of s is formed);
//! * Q_ij = E\[k_a(x, c_i) k_b(x, c'_j)\] for two kernels a, b =
//!   k_a(c_i, m) k_b(c'_j, m) |R|^{-½} exp(½ zᵀ R⁻¹ s z), R = s(Λ_a⁻¹ + Λ_b⁻¹) + I,
//!   z = Λ_a⁻¹ν_i + Λ_b⁻¹ν'_j, evaluated as an exponent that is bounded above by
//!   log σ_fa² + log σ_fb² (Q/(σ_fa² σ_fb²) is the expectation of a product of two
//!   kernels ≤ 1), so that rounding never overflows exp for extreme length-scales.

use crate::error::{Error, Result};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector, Dyn, LU};

/// First moments of one SE-ARD kernel over its centres, and what [`se_second`] needs
/// of them.
#[derive(Debug, Clone)]
pub struct SeFirst<T: Scalar> {
    /// q_i = E\[k(x, c_i)\].
    pub q: DVector<T>,
    /// D×n: column i is d_i = (s + Λ)⁻¹(c_i − m), so s⁻¹Cov\[x, k(x, c_i)\] = q_i d_i.
    pub dir: DMatrix<T>,
    /// n×D: row i is Λ⁻¹(c_i − m).
    scaled: DMatrix<T>,
    /// log k(c_i, m).
    logk: DVector<T>,
    /// Λ⁻¹ diagonal.
    inv_lambda: DVector<T>,
    /// log σ_f².
    log_sf2: T,
}

/// q, the directions and the terms of Q for the kernel with log length-scales
/// `log_ell` (D) and log signal std `log_sf` over the rows of `centres` (n×D), for
/// x ~ N(m, s).
pub fn se_first<T: Scalar>(
    centres: &DMatrix<T>,
    log_ell: &[T],
    log_sf: T,
    m: &DVector<T>,
    s: &DMatrix<T>,
) -> Result<SeFirst<T>> {
    let d = m.len();
    let n = centres.nrows();
    let half = T::cst(0.5);
    let inv_ell: Vec<T> = log_ell.iter().map(|l| (-*l).exp()).collect();
    let log_sf2 = log_sf * T::cst(2.0);
    // inp = ν diag(1/ℓ); B = ℓ⁻¹ s ℓ⁻¹ + I, so (s + Λ)⁻¹ν = ℓ⁻¹ B⁻¹ ℓ⁻¹ ν.
    let inp = DMatrix::from_fn(n, d, |i, k| (centres[(i, k)] - m[k]) * inv_ell[k]);
    let il = DMatrix::from_diagonal(&DVector::from_vec(inv_ell.clone()));
    let b = &il * s * &il + DMatrix::<T>::identity(d, d);
    let lu = b.clone().lu();
    let t = lu
        .solve(&inp.transpose())
        .ok_or_else(|| singular("I + ℓ⁻¹ s ℓ⁻¹"))?; // d × n = B⁻¹ inpᵀ
    let log_det = log_det(&lu).ok_or_else(|| singular("I + ℓ⁻¹ s ℓ⁻¹"))?;
    let c = (log_sf2 - log_det * half).exp();
    let q = DVector::from_fn(n, |i, _| {
        let mut r = T::zero();
        for k in 0..d {
            r += inp[(i, k)] * t[(k, i)];
        }
        (-r * half).exp() * c
    });
    let dir = &il * t;
    let scaled = DMatrix::from_fn(n, d, |i, k| inp[(i, k)] * inv_ell[k]);
    let logk = DVector::from_fn(n, |i, _| {
        let mut r = T::zero();
        for k in 0..d {
            r += inp[(i, k)] * inp[(i, k)];
        }
        log_sf2 - r * half
    });
    let inv_lambda = DVector::from_fn(d, |k, _| inv_ell[k] * inv_ell[k]);
    Ok(SeFirst {
        q,
        dir,
        scaled,
        logk,
        inv_lambda,
        log_sf2,
    })
}

/// Visits Q_ij = E\[k_a(x, c_i) k_b(x, c'_j)\] for every pair of centres of two kernels
/// (`a`, `b` from [`se_first`] at the same x ~ N(m, s)), in column order (j outer).
pub fn se_second<T: Scalar>(
    a: &SeFirst<T>,
    b: &SeFirst<T>,
    s: &DMatrix<T>,
    mut visit: impl FnMut(usize, usize, T),
) -> Result<()> {
    let d = s.nrows();
    let half = T::cst(0.5);
    let lam = DMatrix::from_diagonal(&(&a.inv_lambda + &b.inv_lambda));
    let r = s * lam + DMatrix::<T>::identity(d, d);
    let lu = r.clone().lu();
    let log_det = log_det(&lu).ok_or_else(|| singular("I + s(Λa⁻¹ + Λb⁻¹)"))?;
    let tm = lu.solve(s).ok_or_else(|| singular("I + s(Λa⁻¹ + Λb⁻¹)"))? * half;
    let zat = &a.scaled * &tm; // n_a × d
    let zbt = &b.scaled * &tm;
    let qa = DVector::from_fn(a.scaled.nrows(), |i, _| {
        a.logk[i] + zat.row(i).dot(&a.scaled.row(i))
    });
    let qb = DVector::from_fn(b.scaled.nrows(), |j, _| {
        b.logk[j] + zbt.row(j).dot(&b.scaled.row(j))
    });
    let cross = &zat * b.scaled.transpose() * T::cst(2.0);
    let bound = a.log_sf2 + b.log_sf2;
    let offset = -log_det * half;
    for j in 0..qb.len() {
        for i in 0..qa.len() {
            let mut expo = qa[i] + qb[j] + cross[(i, j)];
            if expo.re() > bound.re() {
                expo = bound;
            }
            visit(i, j, (expo + offset).exp());
        }
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;

    /// q, the directions and Q against 4·10⁵ samples of x (3 standard errors).
    #[test]
    fn expectations_agree_with_monte_carlo() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let d = 2;
        let centres = DMatrix::from_fn(3, d, |_, _| rng.random_range(-1.0..1.0));
        let (la, lb) = ([0.1f64, -0.3], [-0.2f64, 0.4]);
        let m = DVector::from_vec(vec![0.2, -0.1]);
        let s = DMatrix::from_row_slice(2, 2, &[0.3, 0.1, 0.1, 0.2]);
        let fa = se_first(&centres, &la, 0.2, &m, &s).expect("first");
        let fb = se_first(&centres, &lb, -0.1, &m, &s).expect("first");
        let mut qq = DMatrix::<f64>::zeros(3, 3);
        se_second(&fa, &fb, &s, |i, j, v| qq[(i, j)] = v).expect("second");
        let chol = s.clone().cholesky().expect("spd");
        let k = |x: &DVector<f64>, c: usize, l: &[f64], sf: f64| {
            let r2: f64 = (0..d)
                .map(|t| ((x[t] - centres[(c, t)]) / l[t].exp()).powi(2))
                .sum();
            (2.0 * sf).exp() * (-0.5 * r2).exp()
        };
        let n = 400_000;
        let (mut mq, mut mq2) = (DVector::<f64>::zeros(3), DVector::<f64>::zeros(3));
        let mut mqq = DMatrix::<f64>::zeros(3, 3);
        let mut cov = DMatrix::<f64>::zeros(d, 3);
        for _ in 0..n {
            let z = DVector::from_fn(d, |_, _| rng.sample::<f64, _>(StandardNormal));
            let x = &m + chol.l() * z;
            for i in 0..3 {
                let ki = k(&x, i, &la, 0.2);
                mq[i] += ki / n as f64;
                mq2[i] += ki * ki / n as f64;
                for t in 0..d {
                    cov[(t, i)] += (x[t] - m[t]) * ki / n as f64;
                }
                for j in 0..3 {
                    mqq[(i, j)] += ki * k(&x, j, &lb, -0.1) / n as f64;
                }
            }
        }
        for i in 0..3 {
            let se = ((mq2[i] - mq[i] * mq[i]) / n as f64).sqrt();
            assert!((fa.q[i] - mq[i]).abs() < 3.0 * se + 1e-12, "q_{i}");
            let want = &s * fa.dir.column(i) * fa.q[i];
            for t in 0..d {
                assert!((want[t] - cov[(t, i)]).abs() < 3e-3, "cov_{t}{i}");
            }
            for j in 0..3 {
                assert!((qq[(i, j)] - mqq[(i, j)]).abs() < 3e-3, "Q_{i}{j}");
            }
        }
    }
}
