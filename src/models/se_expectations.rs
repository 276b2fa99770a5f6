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
//!   kernels ≤ 1), so that rounding never overflows exp for extreme length-scales;
//! * for one kernel and a diagonal s = diag v, the covariance Q_ij − q_i q_j =
//!   Cov\[k(x, c_i), k(x, c_j)\] = q_i q_j expm1(Σ_k ρ_ijk) ([`se_excess`]), with, per
//!   coordinate (a = m_k − c_ik, b = m_k − c_jk, l = ℓ_k²),
//!   ρ = −(a − b)²v/(4l(l + v)) + (a + b)²v/(4(l + v)(l + 2v)) + ½ log1p(v²/(l(l + 2v))):
//!   every term vanishes with v, so the covariance keeps its relative accuracy when
//!   it is a small part of Q (inputs of small variance, or length-scales much larger
//!   than the spread of the inputs), where Q − qqᵀ would cancel.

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

/// Cov\[k(x, c_i), k(x, c_j)\] = Q_ij − q_i q_j for one SE-ARD kernel and x ~ N(m,
/// diag v), without the cancellation of Q − qqᵀ (see the module docs): `centres`
/// holds the centres from column `first` on (one column per coordinate of `m`),
/// `ell2` the squared length-scales of those coordinates and `q` (one per centre)
/// the first moments q_i = E\[k(x, c_i)\]. Coordinates of zero variance contribute
/// nothing, so a kernel that factors into a known and an uncertain part passes the
/// uncertain coordinates only, with q the uncertain part's first moments. Shapes
/// that do not conform are a `DimensionMismatch`.
pub fn se_excess<T: Scalar>(
    centres: &DMatrix<T>,
    first: usize,
    ell2: &[T],
    m: &[T],
    v: &[T],
    q: &[T],
) -> Result<DMatrix<T>> {
    let n = q.len();
    let h = m.len();
    if centres.nrows() != n {
        return Err(Error::dims(
            "centres of se_excess (one per q)",
            n,
            centres.nrows(),
        ));
    }
    if centres.ncols() < first + h {
        return Err(Error::dims(
            "columns of se_excess's centres (first + coordinates)",
            first + h,
            centres.ncols(),
        ));
    }
    if ell2.len() != h || v.len() != h {
        return Err(Error::dims(
            "squared length-scales and variances of se_excess (one per coordinate)",
            h,
            if ell2.len() != h { ell2.len() } else { v.len() },
        ));
    }
    let (two, quarter, half) = (T::cst(2.0), T::cst(0.25), T::cst(0.5));
    // Per coordinate: the weights of (a − b)² and (a + b)², and the log-determinant
    // term.
    let terms: Vec<(T, T, T)> = (0..m.len())
        .map(|k| {
            let (l, v) = (ell2[k], v[k]);
            let (lv, l2v) = (l + v, l + v * two);
            (
                -v * quarter / (l * lv),
                v * quarter / (lv * l2v),
                (v * v / (l * l2v)).ln_1p() * half,
            )
        })
        .collect();
    let mut out = DMatrix::zeros(n, n);
    for j in 0..n {
        for i in j..n {
            let mut rho = T::zero();
            for (k, &(minus, plus, det)) in terms.iter().enumerate() {
                let (a, b) = (
                    m[k] - centres[(i, first + k)],
                    m[k] - centres[(j, first + k)],
                );
                let (diff, sum) = (a - b, a + b);
                rho += minus * diff * diff + plus * sum * sum + det;
            }
            let c = q[i] * q[j] * rho.exp_m1();
            out[(i, j)] = c;
            out[(j, i)] = c;
        }
    }
    Ok(out)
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

    /// The covariance of two kernel values: Q − qqᵀ itself where that is accurate
    /// (moderate variances), and the linearisation Σ_k v_k q_i q_j a_ik a_jk / ℓ_k⁴
    /// where Q − qqᵀ cancels (variances 10⁻⁷ of ℓ², where it is 10⁻⁷ of Q).
    #[test]
    fn the_excess_is_q_minus_qq_without_its_cancellation() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let (d, n) = (3, 5);
        let centres = DMatrix::from_fn(n, d, |_, _| rng.random_range(-1.5..1.5));
        let log_ell = [0.2f64, -0.4, 0.5];
        let ell2: Vec<f64> = log_ell.iter().map(|l| (2.0 * l).exp()).collect();
        let m = DVector::from_vec(vec![0.3, -0.2, 0.1]);
        let first = |v: &[f64]| {
            let s = DMatrix::from_diagonal(&DVector::from_column_slice(v));
            (se_first(&centres, &log_ell, 0.3, &m, &s).expect("first"), s)
        };
        let v = [0.4, 0.1, 0.7];
        let (f, s) = first(&v);
        let mut qq = DMatrix::<f64>::zeros(n, n);
        se_second(&f, &f, &s, |i, j, q| qq[(i, j)] = q).expect("second");
        let cov = &qq - &f.q * f.q.transpose();
        let ex = se_excess(&centres, 0, &ell2, m.as_slice(), &v, f.q.as_slice()).expect("excess");
        assert!((&ex - &cov).amax() <= 1e-12 * qq.amax(), "{ex} vs {cov}");
        let v: Vec<f64> = ell2.iter().map(|l| 1e-7 * l).collect();
        let (f, _) = first(&v);
        let ex = se_excess(&centres, 0, &ell2, m.as_slice(), &v, f.q.as_slice()).expect("excess");
        let lin = DMatrix::from_fn(n, n, |i, j| {
            (0..d)
                .map(|k| {
                    let (a, b) = (m[k] - centres[(i, k)], m[k] - centres[(j, k)]);
                    v[k] * f.q[i] * f.q[j] * a * b / (ell2[k] * ell2[k])
                })
                .sum::<f64>()
        });
        assert!((&ex - &lin).amax() <= 1e-5 * lin.amax(), "{ex} vs {lin}");
        // Shapes that do not conform are typed errors.
        let q = f.q.as_slice();
        assert!(se_excess(&centres, 1, &ell2, m.as_slice(), &v, q).is_err());
        assert!(se_excess(&centres, 0, &ell2[..2], m.as_slice(), &v, q).is_err());
        assert!(se_excess(&centres, 0, &ell2, m.as_slice(), &v, &q[..4]).is_err());
    }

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
