//! The n×n part of the mean-only GP's covariance adjoint for one output pair (a, b),
//! column by column, without storing Q or G.
//!
//! With log Q_ij = α_i + γ_j + (Z_aT)_i·ζ_bj (clamped at `bound`) − ½ log|R| and
//! G_ij = S̄_ab β_ai Q_ij β_bj, the adjoint needs Σ_j Q_ij β_bj, Σ_i β_ai Q_ij, the row
//! and column sums r and c of G (clamped entries left out: their weight goes to σ_f
//! alone), G Z_b and Gᵀ Z_a, ΣG and the clamped entries' weight: O(n·D) per column.
//! Computed as a [`SimdTask`], so that the exponentials and the column updates run in
//! vector registers ([`exp_slice`]).

use crate::linalg::SimdTask;
use crate::linalg::vexp::{Arith, dot, exp_slice, sum};
use nalgebra::DMatrix;

/// The inputs of one pair's sums (n centres, D inputs).
pub(crate) struct PairSums<'a> {
    /// α_i (n).
    pub alpha: &'a [f64],
    /// γ_j (n).
    pub gamma: &'a [f64],
    /// Z_a T (n×D).
    pub zat: &'a DMatrix<f64>,
    /// Z_a (n×D).
    pub za: &'a DMatrix<f64>,
    /// Z_b (n×D).
    pub zb: &'a DMatrix<f64>,
    /// β_a, β_b (n each).
    pub beta_a: &'a [f64],
    /// β_b.
    pub beta_b: &'a [f64],
    /// S̄_ab (both orders summed off the diagonal).
    pub sbar: f64,
    /// The bound on the exponent before the log-determinant offset.
    pub bound: f64,
    /// ½ log|R_ab|.
    pub half_log_det: f64,
}

/// What [`PairSums`] returns.
#[derive(Debug)]
pub(crate) struct PairTotals {
    /// Σ_j Q_ij β_bj (n).
    pub q_beta_b: Vec<f64>,
    /// Σ_i β_ai Q_ij (n).
    pub beta_a_q: Vec<f64>,
    /// Row sums r of G without the clamped entries (n).
    pub rsum: Vec<f64>,
    /// Column sums c of G without the clamped entries (n).
    pub csum: Vec<f64>,
    /// G Z_b (n×D).
    pub g_zb: DMatrix<f64>,
    /// Gᵀ Z_a (n×D).
    pub gt_za: DMatrix<f64>,
    /// Σ G, clamped entries included.
    pub gsum: f64,
    /// Σ G over the clamped entries.
    pub clamped: f64,
}

impl SimdTask for PairSums<'_> {
    type Output = PairTotals;

    #[inline(always)]
    fn run<A: Arith>(self) -> PairTotals {
        let (n, d) = self.za.shape();
        // Column-major slices: column k of an n×D matrix is [k·n, (k + 1)·n).
        let (zat, za, zb) = (self.zat.as_slice(), self.za.as_slice(), self.zb.as_slice());
        let mut q_beta_b = vec![0.0; n];
        let mut beta_a_q = vec![0.0; n];
        let mut rsum = vec![0.0; n];
        let mut csum = vec![0.0; n];
        let mut g_zb = vec![0.0; n * d];
        let mut gt_za = vec![0.0; n * d];
        let (mut gsum, mut clamped) = (0.0, 0.0);
        let mut q = vec![0.0; n];
        let mut g = vec![0.0; n];
        let mut keep = vec![0.0; n];
        let bound = self.bound - self.half_log_det;
        for j in 0..n {
            // The exponents of column j.
            let gj = self.gamma[j] - self.half_log_det;
            for (qi, &ai) in q.iter_mut().zip(self.alpha) {
                *qi = ai + gj;
            }
            for k in 0..d {
                let zbk = zb[k * n + j];
                for (qi, &z) in q.iter_mut().zip(&zat[k * n..(k + 1) * n]) {
                    *qi = A::mul_add(z, zbk, *qi);
                }
            }
            for (qi, kp) in q.iter_mut().zip(keep.iter_mut()) {
                *kp = if *qi > bound { 0.0 } else { 1.0 };
                *qi = qi.min(bound);
            }
            exp_slice::<A>(&mut q);
            let bbj = self.beta_b[j];
            for (qb, &qi) in q_beta_b.iter_mut().zip(&q) {
                *qb = A::mul_add(qi, bbj, *qb);
            }
            // β_ai Q_ij, then G's column without the clamped entries.
            for ((gi, &qi), &ba) in g.iter_mut().zip(&q).zip(self.beta_a) {
                *gi = ba * qi;
            }
            let col_q = sum(&g);
            let weight = self.sbar * bbj;
            for (gi, &kp) in g.iter_mut().zip(&keep) {
                *gi *= weight * kp;
            }
            let col_kept = sum(&g);
            beta_a_q[j] = col_q;
            gsum += weight * col_q;
            clamped += weight * col_q - col_kept;
            for (r, &gi) in rsum.iter_mut().zip(&g) {
                *r += gi;
            }
            csum[j] = col_kept;
            for k in 0..d {
                let zbk = zb[k * n + j];
                let col = k * n..(k + 1) * n;
                for (gz, &gi) in g_zb[col.clone()].iter_mut().zip(&g) {
                    *gz = A::mul_add(gi, zbk, *gz);
                }
                gt_za[k * n + j] = dot::<A>(&g, &za[col]);
            }
        }
        PairTotals {
            q_beta_b,
            beta_a_q,
            rsum,
            csum,
            g_zb: DMatrix::from_vec(n, d, g_zb),
            gt_za: DMatrix::from_vec(n, d, gt_za),
            gsum,
            clamped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::{SimdLevel, run_at};
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    /// Every supported instruction set against the sums written out over a stored G,
    /// with some exponents above the bound.
    #[test]
    fn pair_sums_match_the_stored_matrices_at_every_level() {
        let mut rng = StdRng::seed_from_u64(3);
        let (n, d) = (37, 3);
        let mut u = |s: f64| rng.random_range(-s..s);
        let alpha: Vec<f64> = (0..n).map(|_| u(1.0)).collect();
        let gamma: Vec<f64> = (0..n).map(|_| u(1.0)).collect();
        let zat = DMatrix::from_fn(n, d, |_, _| u(1.0));
        let za = DMatrix::from_fn(n, d, |_, _| u(1.0));
        let zb = DMatrix::from_fn(n, d, |_, _| u(1.0));
        let beta_a: Vec<f64> = (0..n).map(|_| u(2.0)).collect();
        let beta_b: Vec<f64> = (0..n).map(|_| u(2.0)).collect();
        let (sbar, bound, half_log_det) = (0.7, 1.2, 0.3);
        // The reference: Q and G stored.
        let mut g = DMatrix::zeros(n, n);
        let (mut gsum, mut clamped) = (0.0, 0.0);
        let mut q_beta_b = vec![0.0; n];
        let mut beta_a_q = vec![0.0; n];
        let mut any_clamped = false;
        for j in 0..n {
            for i in 0..n {
                let expo = alpha[i] + gamma[j] + zat.row(i).dot(&zb.row(j));
                let is_clamped = expo > bound;
                any_clamped |= is_clamped;
                let q = (expo.min(bound) - half_log_det).exp();
                q_beta_b[i] += q * beta_b[j];
                beta_a_q[j] += beta_a[i] * q;
                let gij = sbar * beta_a[i] * q * beta_b[j];
                gsum += gij;
                if is_clamped {
                    clamped += gij;
                } else {
                    g[(i, j)] = gij;
                }
            }
        }
        assert!(any_clamped);
        let (g_zb, gt_za) = (&g * &zb, g.tr_mul(&za));
        for simd in SimdLevel::supported() {
            let got = run_at(
                simd,
                PairSums {
                    alpha: &alpha,
                    gamma: &gamma,
                    zat: &zat,
                    za: &za,
                    zb: &zb,
                    beta_a: &beta_a,
                    beta_b: &beta_b,
                    sbar,
                    bound,
                    half_log_det,
                },
            );
            let close = |what: &str, a: &[f64], b: &[f64]| {
                for (k, (x, y)) in a.iter().zip(b).enumerate() {
                    assert!(
                        (x - y).abs() <= 1e-12 * (1.0 + y.abs()),
                        "{simd:?} {what}[{k}]: {x} vs {y}"
                    );
                }
            };
            let rows: Vec<f64> = (0..n).map(|i| g.row(i).sum()).collect();
            let cols: Vec<f64> = (0..n).map(|j| g.column(j).sum()).collect();
            close("Qβ_b", &got.q_beta_b, &q_beta_b);
            close("β_aQ", &got.beta_a_q, &beta_a_q);
            close("r", &got.rsum, &rows);
            close("c", &got.csum, &cols);
            close("GZ_b", got.g_zb.as_slice(), g_zb.as_slice());
            close("GᵀZ_a", got.gt_za.as_slice(), gt_za.as_slice());
            close("ΣG, clamped", &[got.gsum, got.clamped], &[gsum, clamped]);
        }
    }
}
