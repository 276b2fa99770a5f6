//! The hand-derived adjoint (reverse mode) of the mean-only GP's exact moments
//! (pilco's gp2, the RBF-network policy), with respect to the input mean and
//! covariance and to what the moments read of the parameters: the log
//! hyper-parameters, the centres and the weights β.
//!
//! The dual-number Jacobian of these moments costs ⌈(D + D(D+1)/2 + P)/8⌉ forward
//! passes with P = (D+2)E + nD + nE parameters, each refactorising the n×n Gram
//! matrix in duals: O(n³) per step in all. The reverse pass below costs one forward
//! evaluation plus O(n²D) per output pair.
//!
//! With νᵢ = xᵢ − m, R_a = s + Λ_a, P_a = R_a⁻¹ and qᵢ = σ_f² |R_aΛ_a⁻¹|^{-½}
//! exp(−½ νᵢᵀP_aνᵢ), the forward quantities are M_a = Σβᵢqᵢ, C_a = P_a Σβᵢqᵢνᵢ and
//! S_ab = Σᵢⱼ β_aᵢ Q_ij β_bⱼ − M_aM_b with
//! log Q_ij = log k_a(xᵢ, m) + log k_b(xⱼ, m) + ½ zᵢⱼᵀTzᵢⱼ − ½ log|R_ab|, zᵢⱼ = Λ_a⁻¹νᵢ + Λ_b⁻¹νⱼ, R_ab = s(Λ_a⁻¹ + Λ_b⁻¹) + I,
//! T = R_ab⁻¹s. Their adjoints, given S̄, M̄, C̄ (G_ij = S̄_ab β_aᵢ Q_ij β_bⱼ, r and c
//! its row and column sums, Z_a = \[ζ_aᵢ\] the rows Λ_a⁻¹νᵢ):
//!
//! * Ȳ_a = (diag(r) Z_a + G Z_b) T gives ν̄_aᵢ += (Ȳ_aᵢ − rᵢ νᵢ) ∘ ℓ_a⁻²;
//! * T̄ = ½ (Z_aᵀdiag(r)Z_a + Z_bᵀdiag(c)Z_b + Z_aᵀGZ_b + Z_bᵀGᵀZ_a), then
//!   s̄ += R⁻ᵀT̄ and R̄ = −R⁻ᵀT̄Tᵀ − ½ΣG R⁻ᵀ, s̄ += R̄Λ_ab, Λ̄_ab = diag(sᵀR̄);
//! * the mean part: w = Σβᵢqᵢνᵢ, w̄ = P C̄, q̄ᵢ = βᵢ(M̄ + νᵢᵀw̄), gᵢ = q̄ᵢqᵢ,
//!   ν̄ᵢ += βᵢqᵢw̄ − gᵢPνᵢ, P̄ = C̄wᵀ − ½Σgᵢνᵢνᵢᵀ, R̄ = −P P̄ P − ½(Σg) P.
//!
//! β̄ is where this adjoint stops: β's own adjoint (through the Gram matrix, to the
//! centres, targets and length-scales) depends on the parameters alone and runs once
//! per rollout in [`MeanGpPrepared`](super::mean_gp_prepared::MeanGpPrepared).
//!
//! The clamps of the forward pass (log Q at its bound, a negative variance set to 0)
//! have the derivatives the generic code's duals give them. A property test checks
//! the whole adjoint against the dual-number Jacobian.

use super::moment_matching::{GpSummary, VarianceTerm};
use super::pair_sums::PairSums;
use super::se_expectations::log_det;
use crate::belief::Moments;
use crate::derivatives::{InputAdjoint, MomentAdjoint, check_adjoint_shape};
use crate::error::{Error, Result};
use crate::linalg::{SimdLevel, run_at};
use nalgebra::{DMatrix, DVector};

/// What the reverse pass keeps of one evaluation of the mean-only GP's moments.
#[derive(Debug)]
pub struct MeanGpAdjoint {
    moments: Moments<f64>,
    m: DVector<f64>,
    s: DMatrix<f64>,
    /// n×D centres (shared by the outputs).
    inputs: DMatrix<f64>,
    /// (D+2)×E log hyper-parameters.
    log_hyp: DMatrix<f64>,
    beta: Vec<DVector<f64>>,
    /// The diagonal jitter added to the variances.
    jitter: f64,
    /// Whether the adjoint of the log hyper-parameters, centres and β is wanted (else
    /// only m̄ and s̄).
    intermediates: bool,
}

impl MeanGpAdjoint {
    /// Keeps what the adjoint of the mean-only GP `post` (shared centres, weights β
    /// already solved) at N(`m`, `s`) needs, given its `moments` there (from the fast
    /// path, [`MomentMatcher`](super::MomentMatcher)); with `intermediates` the
    /// adjoint's parameter part is with respect to
    /// `[vec(log_hyp); vec(centres); vec(β)]` (the moments' direct dependencies, which
    /// [`MeanGpPrepared`](super::mean_gp_prepared::MeanGpPrepared)'s pullback maps to
    /// the parameters), else it is empty.
    pub fn at_posterior(
        post: &GpSummary<f64>,
        m: &DVector<f64>,
        s: &DMatrix<f64>,
        moments: Moments<f64>,
        intermediates: bool,
    ) -> Result<Self> {
        let VarianceTerm::MeanOnly(jitter) = post.variance else {
            return Err(Error::invalid(
                "mean-only GP posterior",
                "the adjoint of the mean-only GP needs a posterior without a variance term",
            ));
        };
        let e = post.beta.len();
        let inputs = post
            .centres
            .first()
            .ok_or_else(|| Error::dims("mean-only GP centres (outputs)", e, 0))?;
        let (n, d) = inputs.shape();
        if post.log_hyp.nrows() != d + 2 || post.log_hyp.ncols() != e {
            return Err(Error::dims(
                "mean-only GP log hyper-parameters",
                d + 2,
                post.log_hyp.nrows(),
            ));
        }
        if let Some(b) = post.beta.iter().find(|b| b.len() != n) {
            return Err(Error::dims("mean-only GP weights", n, b.len()));
        }
        if moments.cov.shape() != (e, e) || moments.io.shape() != (d, e) || m.len() != d {
            return Err(Error::dims(
                "mean-only GP moments (entries of [M; vec(S); vec(C)])",
                e + e * e + d * e,
                moments.flatten().len(),
            ));
        }
        Ok(MeanGpAdjoint {
            moments,
            m: m.clone(),
            s: s.clone(),
            inputs: inputs.clone(),
            log_hyp: post.log_hyp.clone(),
            beta: post.beta.clone(),
            jitter,
            intermediates,
        })
    }
}

/// Adjoint accumulators of the summary's numbers.
struct Bars {
    m: DVector<f64>,
    s: DMatrix<f64>,
    /// Per output, ν̄ (n×D): the centres get +ν̄, the mean −Σν̄.
    nu: Vec<DMatrix<f64>>,
    beta: Vec<DVector<f64>>,
    log_hyp: DMatrix<f64>,
    mean: DVector<f64>,
}

/// Per output: ν = X − m (n×D), ℓ⁻² (D).
struct Output {
    nu: DMatrix<f64>,
    inv_l2: Vec<f64>,
}

impl MomentAdjoint for MeanGpAdjoint {
    fn moments(&self) -> &Moments<f64> {
        &self.moments
    }

    fn vjp(&self, bar: &Moments<f64>) -> Result<InputAdjoint> {
        check_adjoint_shape(&self.moments, bar)?;
        let (n, d) = self.inputs.shape();
        let e = self.beta.len();
        let outs: Vec<Output> = (0..e)
            .map(|a| Output {
                nu: DMatrix::from_fn(n, d, |i, k| self.inputs[(i, k)] - self.m[k]),
                inv_l2: (0..d)
                    .map(|k| (-2.0 * self.log_hyp[(k, a)]).exp())
                    .collect(),
            })
            .collect();
        let mut bars = Bars {
            m: DVector::zeros(d),
            s: DMatrix::zeros(d, d),
            nu: vec![DMatrix::zeros(n, d); e],
            beta: vec![DVector::zeros(n); e],
            log_hyp: DMatrix::zeros(d + 2, e),
            mean: bar.mean.clone(),
        };
        for a in 0..e {
            for b in 0..=a {
                let sbar = if a == b {
                    bar.cov[(a, a)]
                } else {
                    bar.cov[(a, b)] + bar.cov[(b, a)]
                };
                if sbar != 0.0 {
                    self.cov_pair(a, b, sbar, &outs, &mut bars)?;
                }
            }
        }
        for (a, out) in outs.iter().enumerate() {
            self.mean_output(a, bar.io.column(a).into_owned(), out, &mut bars)?;
        }
        // ν = X − m.
        let mut x_bar = DMatrix::zeros(n, d);
        for nb in &bars.nu {
            x_bar += nb;
            for k in 0..d {
                bars.m[k] -= nb.column(k).sum();
            }
        }
        let cov = (&bars.s + bars.s.transpose()) * 0.5;
        let mut params = Vec::new();
        if self.intermediates {
            params.reserve((d + 2) * e + n * d + n * e);
            params.extend_from_slice(bars.log_hyp.as_slice());
            params.extend_from_slice(x_bar.as_slice());
            for b in &bars.beta {
                params.extend_from_slice(b.as_slice());
            }
        }
        Ok(InputAdjoint {
            mean: bars.m,
            cov,
            params: DVector::from_vec(params),
        })
    }
}

impl MeanGpAdjoint {
    /// The adjoint of S_ab (weight `sbar`) into the accumulators, M̄ included.
    fn cov_pair(
        &self,
        a: usize,
        b: usize,
        sbar: f64,
        outs: &[Output],
        bars: &mut Bars,
    ) -> Result<()> {
        let (n, d) = self.inputs.shape();
        let (oa, ob) = (&outs[a], &outs[b]);
        // The forward pass clamps a negative variance at 0 (derivative 0): then the
        // variance is the jitter alone.
        if a == b && self.moments.cov[(a, a)] <= self.jitter {
            return Ok(());
        }
        let lam = DVector::from_fn(d, |k, _| oa.inv_l2[k] + ob.inv_l2[k]);
        let r = &self.s * DMatrix::from_diagonal(&lam) + DMatrix::identity(d, d);
        let (r_inv, log_det) = inverse_and_log_det(&r, "I + s(Λa⁻¹ + Λb⁻¹)")?;
        let t = &r_inv * &self.s;
        let za = DMatrix::from_fn(n, d, |i, k| oa.nu[(i, k)] * oa.inv_l2[k]);
        let zb = DMatrix::from_fn(n, d, |i, k| ob.nu[(i, k)] * ob.inv_l2[k]);
        let logk = |o: &Output, c: usize| {
            let lsf2 = 2.0 * self.log_hyp[(d, c)];
            DVector::from_fn(n, |i, _| {
                let mut r2 = 0.0;
                for k in 0..d {
                    r2 += o.nu[(i, k)] * o.nu[(i, k)] * o.inv_l2[k];
                }
                lsf2 - 0.5 * r2
            })
        };
        let (ka, kb) = (logk(oa, a), logk(ob, b));
        // log Q_ij before the log-det offset = α_i + γ_j + (ζ_aᵢᵀTζ_bⱼ), as the forward
        // pass: the per-row and per-column parts once, the cross term and the sums
        // over G column by column ([`PairSums`]).
        let zat = &za * &t;
        let zbt = &zb * &t;
        let alpha = DVector::from_fn(n, |i, _| ka[i] + 0.5 * zat.row(i).dot(&za.row(i)));
        let gamma = DVector::from_fn(n, |j, _| kb[j] + 0.5 * zbt.row(j).dot(&zb.row(j)));
        let bound = 2.0 * (self.log_hyp[(d, a)] + self.log_hyp[(d, b)]);
        let sums = run_at(
            SimdLevel::detected(),
            PairSums {
                alpha: alpha.as_slice(),
                gamma: gamma.as_slice(),
                zat: &zat,
                za: &za,
                zb: &zb,
                beta_a: self.beta[a].as_slice(),
                beta_b: self.beta[b].as_slice(),
                sbar,
                bound,
                half_log_det: 0.5 * log_det,
            },
        );
        let (ma, mb) = (self.moments.mean[a], self.moments.mean[b]);
        bars.mean[a] -= sbar * mb;
        bars.mean[b] -= sbar * ma;
        for i in 0..n {
            bars.beta[a][i] += sbar * sums.q_beta_b[i];
            bars.beta[b][i] += sbar * sums.beta_a_q[i];
        }
        let (rsum, csum) = (&sums.rsum, &sums.csum);
        bars.log_hyp[(d, a)] += 2.0 * (sums.clamped + rsum.iter().sum::<f64>());
        bars.log_hyp[(d, b)] += 2.0 * (sums.clamped + csum.iter().sum::<f64>());
        // log k terms.
        for k in 0..d {
            for i in 0..n {
                let (va, vb) = (oa.nu[(i, k)], ob.nu[(i, k)]);
                bars.nu[a][(i, k)] -= rsum[i] * va * oa.inv_l2[k];
                bars.nu[b][(i, k)] -= csum[i] * vb * ob.inv_l2[k];
                bars.log_hyp[(k, a)] += rsum[i] * va * va * oa.inv_l2[k];
                bars.log_hyp[(k, b)] += csum[i] * vb * vb * ob.inv_l2[k];
            }
        }
        // ½ zᵀTz: diag(r) Z_a and diag(c) Z_b as row scalings.
        let r_za = DMatrix::from_fn(n, d, |i, k| rsum[i] * za[(i, k)]);
        let c_zb = DMatrix::from_fn(n, d, |j, k| csum[j] * zb[(j, k)]);
        let ya = (&r_za + &sums.g_zb) * &t;
        let yb = (&c_zb + &sums.gt_za) * &t;
        for k in 0..d {
            for i in 0..n {
                bars.nu[a][(i, k)] += ya[(i, k)] * oa.inv_l2[k];
                bars.nu[b][(i, k)] += yb[(i, k)] * ob.inv_l2[k];
                bars.log_hyp[(k, a)] -= 2.0 * ya[(i, k)] * oa.nu[(i, k)] * oa.inv_l2[k];
                bars.log_hyp[(k, b)] -= 2.0 * yb[(i, k)] * ob.nu[(i, k)] * ob.inv_l2[k];
            }
        }
        let gsum = sums.gsum;
        let t_bar = (za.tr_mul(&r_za) + zb.tr_mul(&c_zb)) * 0.5 + za.tr_mul(&sums.g_zb);
        // T = R⁻¹s and −½ log|R|.
        let r_inv_t = r_inv.transpose();
        bars.s += &r_inv_t * &t_bar;
        let r_bar = -(&r_inv_t * &t_bar * t.transpose()) - &r_inv_t * (0.5 * gsum);
        // R = sΛ + I.
        bars.s += &r_bar * DMatrix::from_diagonal(&lam);
        let sr = self.s.tr_mul(&r_bar);
        for k in 0..d {
            let lbar = sr[(k, k)];
            bars.log_hyp[(k, a)] -= 2.0 * oa.inv_l2[k] * lbar;
            bars.log_hyp[(k, b)] -= 2.0 * ob.inv_l2[k] * lbar;
        }
        Ok(())
    }

    /// The adjoint of M_a (its accumulated M̄_a) and C_a (`cbar`).
    fn mean_output(&self, a: usize, cbar: DVector<f64>, o: &Output, bars: &mut Bars) -> Result<()> {
        let (n, d) = self.inputs.shape();
        let lam = DMatrix::from_fn(d, d, |i, j| if i == j { 1.0 / o.inv_l2[i] } else { 0.0 });
        let r = &self.s + lam;
        let (p, _) = inverse_and_log_det(&r, "s + Λ")?;
        let pnu = &o.nu * &p; // rows Pνᵢ (P symmetric)
        // log c = 2 log σ_f − ½ log|I + ℓ⁻¹sℓ⁻¹|, as the forward pass computes it.
        let il = DMatrix::from_fn(d, d, |i, j| if i == j { o.inv_l2[i].sqrt() } else { 0.0 });
        let (_, log_det_b) = inverse_and_log_det(
            &(&il * &self.s * &il + DMatrix::identity(d, d)),
            "I + ℓ⁻¹sℓ⁻¹",
        )?;
        let log_c = 2.0 * self.log_hyp[(d, a)] - 0.5 * log_det_b;
        let q = DVector::from_fn(n, |i, _| (log_c - 0.5 * o.nu.row(i).dot(&pnu.row(i))).exp());
        let beta = &self.beta[a];
        let mut w = DVector::zeros(d);
        for i in 0..n {
            w.axpy(beta[i] * q[i], &o.nu.row(i).transpose(), 1.0);
        }
        let wbar = &p * &cbar;
        let mbar = bars.mean[a];
        let mut p_bar = &cbar * w.transpose();
        let mut gsum = 0.0;
        for i in 0..n {
            let nu_i = o.nu.row(i).transpose();
            let lin = mbar + nu_i.dot(&wbar);
            bars.beta[a][i] += q[i] * lin;
            let g = beta[i] * lin * q[i];
            gsum += g;
            let mut nb = &wbar * (beta[i] * q[i]);
            nb.axpy(-g, &pnu.row(i).transpose(), 1.0);
            for k in 0..d {
                bars.nu[a][(i, k)] += nb[k];
            }
            p_bar.ger(-0.5 * g, &nu_i, &nu_i, 1.0);
        }
        bars.log_hyp[(d, a)] += 2.0 * gsum;
        for k in 0..d {
            bars.log_hyp[(k, a)] += gsum;
        }
        let r_bar = -(&p * &p_bar * &p) - &p * (0.5 * gsum);
        bars.s += &r_bar;
        for k in 0..d {
            bars.log_hyp[(k, a)] += r_bar[(k, k)] * 2.0 / o.inv_l2[k];
        }
        Ok(())
    }
}

/// A⁻¹ and log|A| (from the LU factors, as the forward pass) of a small matrix with
/// positive determinant.
fn inverse_and_log_det(a: &DMatrix<f64>, what: &str) -> Result<(DMatrix<f64>, f64)> {
    let singular = || {
        Error::invalid(
            "input covariance",
            format!("{what} is singular or has a non-positive determinant"),
        )
    };
    let lu = a.clone().lu();
    let log_det = log_det(&lu).ok_or_else(singular)?;
    let inv = lu.try_inverse().ok_or_else(singular)?;
    Ok((inv, log_det))
}
