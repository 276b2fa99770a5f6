//! Hand-derived exact GP moment matching in f64, with the Jacobians with respect to
//! the input mean and covariance.
//!
//! This is the hot path of every PILCO step. It computes the same numbers as the
//! generic [`gp_moments`](super::moment_matching::gp_moments) (a test checks the
//! values and the dual-number Jacobians against it), organised for speed:
//!
//! * the E(E+1)/2 n×n matrices Q_ab are never stored: with ζ_i = Λ_a⁻¹ν_i and
//!   T = (I + sΛ_ab)⁻¹s, log Q_ab(i, j) = α_i + γ_j + (Tζ_a,i)·ζ_b,j, a rank-D product
//!   plus one exponential per entry, evaluated row by row
//!   ([`exp_row`](crate::linalg::exp_row): a vectorised exp, and at AVX-512 an
//!   intrinsics kernel that keeps the exponents in registers) and folded at once into
//!   the sums the moments and derivatives need;
//! * for the derivatives, each pair needs only the row sums r, column sums c and the
//!   n×D product (ΩQ)ζ_b of the weighted matrix ΩQ (Ω = β_aβ_bᵀ, minus W on the
//!   diagonal pairs, or plus Σ_a for Bayesian linear regression over the kernels),
//!   from the same exponentials:
//!   ∂E_ab/∂m = (I − Λ_ab T)(Σ r_i ζ_a,i + Σ c_j ζ_b,j),
//!   ∂E_ab/∂s = −½ E_ab R⁻ᵀΛ_ab + ½ R⁻ᵀ Ξ R⁻¹ with Ξ = Σ ω_ij z_ij z_ijᵀ; row i of
//!   (ΩQ)ζ_bᵀ is summed by the row kernel from the ζ_b it loads for the exponents, so
//!   ΩQ is never written out;
//! * every pair and every output's part is compiled three times, plainly, for AVX2
//!   and for AVX-512 ([`SimdTask`]), and runs at the workspace's [`SimdLevel`] (the
//!   widest the processor has unless asked otherwise);
//! * the outputs' parts, then the pairs, are independent and run in parallel
//!   (rayon), each on its own scratch;
//! * all scratch lives in a reusable [`MomentWorkspace`]: no allocation per step once
//!   it has grown to the model's size.

use super::moment_matching::{GpSummary, VarianceTerm};
use super::se_expectations::log_det;
use crate::belief::Moments;
use crate::derivatives::MomentJacobian;
use crate::error::{Error, Result};
use crate::linalg::exp_row::{ExpRow, RowKernel, RowOut};
use crate::linalg::vexp::{Arith, dot, exp_approx, sum};
use crate::linalg::{SimdLevel, SimdTask, run_at, small_mul};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

/// A GP summary laid out for the fast path (built once per fitted model).
#[derive(Debug, Clone)]
pub struct MomentMatcher {
    d: usize,
    n: Vec<usize>,
    /// Per output, the centres transposed: D×n_a, row k contiguous over i.
    xt: Vec<Vec<f64>>,
    beta: Vec<Vec<f64>>,
    /// Per output, Ω_aa = β_aβ_aᵀ − W_a (row-major n_a×n_a) for models with variance
    /// (β_aβ_aᵀ + Σ_a for Bayesian linear regression).
    omega: Vec<Option<Vec<f64>>>,
    /// Whether S_aa has the prior variance σ_f² (the GP's, not the BLR's).
    prior: bool,
    log_hyp: DMatrix<f64>,
    /// Diagonal jitter of mean-only models (None for full models).
    mean_only_jitter: Option<f64>,
}

/// Reusable scratch memory for [`MomentMatcher`]; grows to the model's size once.
///
/// One set of buffers per output and one per output pair, so that the E outputs and
/// then the E(E+1)/2 pairs run in parallel (rayon) without sharing mutable state. It
/// also holds the instruction set the kernels run with (the widest the processor has
/// unless [`with_simd`](Self::with_simd) says otherwise).
#[derive(Debug, Clone, Default)]
pub struct MomentWorkspace {
    /// One per output, so that the outputs' parts run in parallel too.
    out: Vec<OutputBuffers>,
    pairs: Vec<PairBuffers>,
    simd: SimdLevel,
}

/// Scratch of one output: ν, ζ = Λ⁻¹ν and log k (read by the pairs after); w = Pν,
/// β∘q and a temporary.
#[derive(Debug, Clone, Default)]
struct OutputBuffers {
    nu: Vec<f64>,
    zeta: Vec<f64>,
    logk: Vec<f64>,
    wv: Vec<f64>,
    bq: Vec<f64>,
    tmp: Vec<f64>,
}

/// Scratch of one output pair.
#[derive(Debug, Clone, Default)]
struct PairBuffers {
    ya: Vec<f64>,
    yb: Vec<f64>,
    alpha: Vec<f64>,
    gamma: Vec<f64>,
    rsum: Vec<f64>,
    csum: Vec<f64>,
    acc: Vec<f64>,
    /// Scratch of the row kernel (one row of ΩQ, and 8·D lane partials).
    row: Vec<f64>,
    /// The diagonal of ΩQ (diagonal pairs, derivative pass).
    diag: Vec<f64>,
    /// One row of (ΩQ)ζ_bᵀ (derivative pass).
    zdot: Vec<f64>,
}

impl PairBuffers {
    fn fit(&mut self, d: usize, nmax: usize) {
        for v in [&mut self.ya, &mut self.yb, &mut self.acc] {
            v.resize(d * nmax, 0.0);
        }
        for v in [
            &mut self.alpha,
            &mut self.gamma,
            &mut self.rsum,
            &mut self.csum,
            &mut self.diag,
        ] {
            v.resize(nmax, 0.0);
        }
        self.row.resize(nmax.max(8 * d), 0.0);
        self.zdot.resize(d, 0.0);
    }
}

impl MomentWorkspace {
    /// An empty workspace running the widest instruction set the processor has.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty workspace whose kernels run with `simd`; an error if the processor
    /// lacks it.
    pub fn with_simd(simd: SimdLevel) -> Result<Self> {
        Ok(MomentWorkspace {
            simd: simd.check()?,
            ..Self::default()
        })
    }

    /// The instruction set the kernels run with.
    pub fn simd(&self) -> SimdLevel {
        self.simd
    }

    fn fit(&mut self, e: usize, d: usize, n: &[usize]) {
        let nmax = n.iter().copied().max().unwrap_or(0);
        self.out.resize_with(e, OutputBuffers::default);
        for (o, &na) in self.out.iter_mut().zip(n) {
            for v in [&mut o.nu, &mut o.zeta, &mut o.wv] {
                v.resize(d * na, 0.0);
            }
            for v in [&mut o.logk, &mut o.bq, &mut o.tmp] {
                v.resize(na, 0.0);
            }
        }
        self.pairs
            .resize_with(e * (e + 1) / 2, PairBuffers::default);
        for p in &mut self.pairs {
            p.fit(d, nmax);
        }
    }
}

/// Per-output results: M_a, V_a and (optionally) their derivatives.
struct OutputPart {
    mean: f64,
    v: DVector<f64>,
    dm_dm: DVector<f64>,
    dm_ds: DMatrix<f64>,
    dv_dm: DMatrix<f64>,
    /// dV_c/ds_kl at [c][k + D l].
    dv_ds: DMatrix<f64>,
}

/// What every pair reads: the input covariance, the per-output buffers and results.
#[derive(Clone, Copy)]
struct PairJob<'a> {
    simd: SimdLevel,
    s: &'a DMatrix<f64>,
    out: &'a [OutputBuffers],
    parts: &'a [OutputPart],
    derivs: bool,
}

/// S_ab, ∂S_ab/∂m and ∂S_ab/∂s (empty without derivatives).
type PairResult = (f64, DVector<f64>, DMatrix<f64>);

/// Sums over one pair's weighted n_a×n_b matrix ΩQ.
///
/// Off-diagonal pairs: `rsum`, `csum` are the row and column sums and
/// acc_i = Σ_j ω_ij ζ_b,j. Diagonal pairs (only j < i evaluated): `rsum` = `csum` are
/// the full row sums, acc_i = Σ_{j<i} ω_ij ζ_j and `diag` holds ω_ii.
struct PairSums<'a> {
    total: f64,
    rsum: &'a [f64],
    csum: &'a [f64],
    acc: &'a [f64],
    diag: &'a [f64],
}

impl MomentMatcher {
    /// Lays out a summary for the fast path.
    pub fn new(g: &GpSummary<f64>) -> Self {
        let d = g.log_hyp.nrows() - 2;
        let e = g.beta.len();
        let n: Vec<usize> = g.centres.iter().map(|c| c.nrows()).collect();
        let xt = g
            .centres
            .iter()
            .map(|c| {
                let mut t = vec![0.0; c.len()];
                for k in 0..d {
                    for i in 0..c.nrows() {
                        t[k * c.nrows() + i] = c[(i, k)];
                    }
                }
                t
            })
            .collect();
        let beta: Vec<Vec<f64>> = g.beta.iter().map(|b| b.as_slice().to_vec()).collect();
        // Ω_aa = β_aβ_aᵀ + sign·W_a
        let weighted = |w: &[DMatrix<f64>], sign: f64| {
            (0..e)
                .map(|a| {
                    let na = n[a];
                    let mut o = vec![0.0; na * na];
                    for i in 0..na {
                        for j in 0..na {
                            o[i * na + j] = beta[a][i] * beta[a][j] + sign * w[a][(i, j)];
                        }
                    }
                    Some(o)
                })
                .collect()
        };
        let (omega, mean_only_jitter) = match &g.variance {
            VarianceTerm::Model(w) => (weighted(w, -1.0), None),
            VarianceTerm::Weights(w) => (weighted(w, 1.0), None),
            VarianceTerm::MeanOnly(j) => (vec![None; e], Some(*j)),
        };
        let prior = matches!(g.variance, VarianceTerm::Model(_));
        MomentMatcher {
            d,
            n,
            xt,
            beta,
            omega,
            prior,
            log_hyp: g.log_hyp.clone(),
            mean_only_jitter,
        }
    }

    /// Input dimension D.
    pub fn input_dim(&self) -> usize {
        self.d
    }

    /// Number of outputs E.
    pub fn output_dim(&self) -> usize {
        self.beta.len()
    }

    fn check(&self, m: &DVector<f64>, s: &DMatrix<f64>) -> Result<()> {
        if m.len() != self.d {
            return Err(Error::dims("GP input mean", self.d, m.len()));
        }
        if s.nrows() != self.d || s.ncols() != self.d {
            return Err(Error::dims("GP input covariance", self.d, s.nrows()));
        }
        Ok(())
    }

    /// Exact moments for x ~ N(m, s).
    pub fn moments(
        &self,
        m: &DVector<f64>,
        s: &DMatrix<f64>,
        ws: &mut MomentWorkspace,
    ) -> Result<Moments<f64>> {
        Ok(self.run(m, s, ws, false)?.moments)
    }

    /// Exact moments and their Jacobians with respect to m and s (layout of
    /// [`MomentJacobian`]; `dp` is empty).
    pub fn jacobian(
        &self,
        m: &DVector<f64>,
        s: &DMatrix<f64>,
        ws: &mut MomentWorkspace,
    ) -> Result<MomentJacobian> {
        self.run(m, s, ws, true)
    }

    fn run(
        &self,
        m: &DVector<f64>,
        s: &DMatrix<f64>,
        ws: &mut MomentWorkspace,
        derivs: bool,
    ) -> Result<MomentJacobian> {
        self.check(m, s)?;
        let d = self.d;
        let e = self.output_dim();
        ws.fit(e, d, &self.n);
        let simd = ws.simd;
        let parts = ws
            .out
            .par_iter_mut()
            .enumerate()
            .map(|(a, buf)| self.output_part(a, m, s, buf, derivs, simd))
            .collect::<Result<Vec<_>>>()?;
        let rows = e + e * e + d * e;
        let (mut dm, mut ds) = if derivs {
            (DMatrix::zeros(rows, d), DMatrix::zeros(rows, d * d))
        } else {
            (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0))
        };
        let mean = DVector::from_fn(e, |a, _| parts[a].mean);
        let mut io = DMatrix::zeros(d, e);
        for (a, part) in parts.iter().enumerate() {
            io.column_mut(a).copy_from(&part.v);
            if derivs {
                dm.row_mut(a).copy_from(&part.dm_dm.transpose());
                ds.row_mut(a)
                    .copy_from(&DVector::from_column_slice(part.dm_ds.as_slice()).transpose());
                for c in 0..d {
                    let r = e + e * e + c + d * a;
                    dm.row_mut(r).copy_from(&part.dv_dm.row(c));
                    ds.row_mut(r).copy_from(&part.dv_ds.row(c));
                }
            }
        }
        let mut cov = DMatrix::zeros(e, e);
        let pairs: Vec<(usize, usize)> =
            (0..e).flat_map(|a| (0..=a).map(move |b| (a, b))).collect();
        let job = PairJob {
            simd: ws.simd,
            s,
            out: &ws.out,
            parts: &parts,
            derivs,
        };
        let results: Vec<Result<PairResult>> = pairs
            .par_iter()
            .zip(ws.pairs.par_iter_mut())
            .map(|(&(a, b), buf)| self.pair(a, b, &job, buf))
            .collect();
        for (&(a, b), result) in pairs.iter().zip(results) {
            let (sab, dsdm, dsds) = result?;
            cov[(a, b)] = sab;
            cov[(b, a)] = sab;
            if derivs {
                for r in [e + a + e * b, e + b + e * a] {
                    dm.row_mut(r).copy_from(&dsdm.transpose());
                    ds.row_mut(r)
                        .copy_from(&DVector::from_column_slice(dsds.as_slice()).transpose());
                }
            }
        }
        Ok(MomentJacobian {
            moments: Moments { mean, cov, io },
            dm,
            ds,
            dp: DMatrix::zeros(rows, 0),
        })
    }

    /// M_a, V_a and their derivatives; fills ν, ζ and log k for output a (at the
    /// instruction set `simd`).
    fn output_part(
        &self,
        a: usize,
        m: &DVector<f64>,
        s: &DMatrix<f64>,
        ws: &mut OutputBuffers,
        derivs: bool,
        simd: SimdLevel,
    ) -> Result<OutputPart> {
        run_at(
            simd,
            OutputTask {
                matcher: self,
                a,
                m,
                s,
                ws,
                derivs,
            },
        )
    }

    /// [`output_part`](Self::output_part) with arithmetic `A`.
    #[inline(always)]
    fn output_part_body<A: Arith>(
        &self,
        a: usize,
        m: &DVector<f64>,
        s: &DMatrix<f64>,
        ws: &mut OutputBuffers,
        derivs: bool,
    ) -> Result<OutputPart> {
        let d = self.d;
        let n = self.n[a];
        let ell2: Vec<f64> = (0..d).map(|k| (2.0 * self.log_hyp[(k, a)]).exp()).collect();
        let log_sf2 = 2.0 * self.log_hyp[(d, a)];
        let mut spl = s.clone();
        for k in 0..d {
            spl[(k, k)] += ell2[k];
        }
        let chol = spl
            .cholesky()
            .ok_or_else(|| Error::invalid("input covariance", "s + Λ is not positive definite"))?;
        let p = chol.inverse();
        let log_det_spl: f64 = 2.0
            * chol
                .l_dirty()
                .diagonal()
                .iter()
                .map(|x| x.ln())
                .sum::<f64>();
        let log_c = log_sf2 + 0.5 * (ell2.iter().map(|x| x.ln()).sum::<f64>() - log_det_spl);
        let xt = &self.xt[a];
        let (nu, zeta, logk) = (&mut ws.nu, &mut ws.zeta, &mut ws.logk);
        for k in 0..d {
            for i in 0..n {
                let v = xt[k * n + i] - m[k];
                nu[k * n + i] = v;
                zeta[k * n + i] = v / ell2[k];
            }
        }
        // Column-oriented (D×n, contiguous over i) so that every loop vectorises:
        // w = Pν, quad_i = ν_iᵀPν_i, bq_i = β_i q_i.
        let (wv, bq, tmp) = (&mut ws.wv[..d * n], &mut ws.bq[..n], &mut ws.tmp[..n]);
        wv.fill(0.0);
        logk[..n].fill(log_sf2);
        tmp.fill(0.0);
        for k in 0..d {
            let nk = &nu[k * n..(k + 1) * n];
            for (lk, (x, z)) in logk[..n]
                .iter_mut()
                .zip(nk.iter().zip(&zeta[k * n..(k + 1) * n]))
            {
                *lk -= 0.5 * x * z;
            }
            for l in 0..d {
                let pkl = p[(k, l)];
                for (w, x) in wv[k * n..(k + 1) * n]
                    .iter_mut()
                    .zip(&nu[l * n..(l + 1) * n])
                {
                    *w = A::mul_add(pkl, *x, *w);
                }
            }
            for (q, (x, w)) in tmp.iter_mut().zip(nk.iter().zip(&wv[k * n..(k + 1) * n])) {
                *q = A::mul_add(*x, *w, *q);
            }
        }
        for ((b, q), beta) in bq.iter_mut().zip(tmp.iter()).zip(&self.beta[a]) {
            *b = beta * exp_approx::<A>(log_c - 0.5 * q);
        }
        let mean = sum(bq);
        let u = DVector::from_fn(d, |k, _| dot::<A>(bq, &nu[k * n..(k + 1) * n]));
        let mut g = DMatrix::zeros(d, d);
        let mut h = if derivs {
            vec![0.0; d * d * d]
        } else {
            Vec::new()
        };
        if derivs {
            for k in 0..d {
                for (t, (b, x)) in tmp.iter_mut().zip(bq.iter().zip(&nu[k * n..(k + 1) * n])) {
                    *t = b * x;
                }
                for l in 0..=k {
                    let v = dot::<A>(tmp, &nu[l * n..(l + 1) * n]);
                    g[(k, l)] = v;
                    g[(l, k)] = v;
                }
            }
            // H_ckl = Σ_i bq_i w_ci w_ki w_li is symmetric in (c, k, l): c ≤ k ≤ l only.
            for c in 0..d {
                for k in c..d {
                    let (wc, wk) = (&wv[c * n..(c + 1) * n], &wv[k * n..(k + 1) * n]);
                    for (t, (b, (x, y))) in tmp.iter_mut().zip(bq.iter().zip(wc.iter().zip(wk))) {
                        *t = b * x * y;
                    }
                    for l in k..d {
                        let v = dot::<A>(tmp, &wv[l * n..(l + 1) * n]);
                        for (x, y, z) in [
                            (c, k, l),
                            (c, l, k),
                            (k, c, l),
                            (k, l, c),
                            (l, c, k),
                            (l, k, c),
                        ] {
                            h[(x * d + y) * d + z] = v;
                        }
                    }
                }
            }
        }
        let v = &p * &u;
        if !derivs {
            return Ok(OutputPart {
                mean,
                v,
                dm_dm: DVector::zeros(0),
                dm_ds: DMatrix::zeros(0, 0),
                dv_dm: DMatrix::zeros(0, 0),
                dv_ds: DMatrix::zeros(0, 0),
            });
        }
        let pgp = small_mul(&small_mul(&p, &g), &p);
        let dv_dm = &pgp - &p * mean;
        let dm_ds = &dv_dm * 0.5;
        let mut dv_ds = DMatrix::zeros(d, d * d);
        for c in 0..d {
            for k in 0..d {
                for l in 0..d {
                    dv_ds[(c, k + d * l)] = -0.5 * (p[(c, k)] * v[l] + p[(c, l)] * v[k])
                        + 0.5 * h[(c * d + k) * d + l]
                        - 0.5 * v[c] * p[(k, l)];
                }
            }
        }
        Ok(OutputPart {
            mean,
            dm_dm: v.clone(),
            v,
            dm_ds,
            dv_dm,
            dv_ds,
        })
    }

    /// S_ab and (optionally) its derivatives with respect to m and s, at the
    /// workspace's instruction set.
    fn pair(
        &self,
        a: usize,
        b: usize,
        job: &PairJob<'_>,
        ws: &mut PairBuffers,
    ) -> Result<PairResult> {
        run_at(
            job.simd,
            PairTask {
                matcher: self,
                a,
                b,
                job,
                ws,
            },
        )
    }

    /// [`pair`](Self::pair) with arithmetic `A`.
    #[inline(always)]
    fn pair_body<A: Arith>(
        &self,
        a: usize,
        b: usize,
        job: &PairJob<'_>,
        ws: &mut PairBuffers,
    ) -> Result<PairResult> {
        let PairJob {
            simd: _,
            s,
            out,
            parts,
            derivs,
        } = *job;
        let d = self.d;
        let (na, nb) = (self.n[a], self.n[b]);
        let lam = DVector::from_fn(d, |k, _| {
            (-2.0 * self.log_hyp[(k, a)]).exp() + (-2.0 * self.log_hyp[(k, b)]).exp()
        });
        // R = sΛ_ab + I (a product with a diagonal: no general multiplication).
        let r = DMatrix::from_fn(d, d, |i, j| {
            s[(i, j)] * lam[j] + if i == j { 1.0 } else { 0.0 }
        });
        let singular = || {
            Error::invalid(
                "input covariance",
                "I + s(Λa⁻¹ + Λb⁻¹) is singular or has a non-positive determinant",
            )
        };
        // The log-determinant from the LU factors, as the generic path: the
        // determinant itself overflows for extreme length-scales.
        let lu = r.lu();
        let half_log_det = 0.5 * log_det(&lu).ok_or_else(singular)?;
        let rinv = lu.try_inverse().ok_or_else(singular)?;
        let mut t = small_mul(&rinv, s);
        crate::linalg::symmetrise(&mut t);
        // y = T ζ for both outputs, α and γ.
        let za = &out[a].zeta;
        let zb = &out[b].zeta;
        for (y, z, nn, out, lk) in [
            (&mut ws.ya, za, na, &mut ws.alpha, &out[a].logk),
            (&mut ws.yb, zb, nb, &mut ws.gamma, &out[b].logk),
        ] {
            // y_k = Σ_l T_kl z_l and α = log k + ½ Σ_k z_k y_k, as contiguous axpys.
            let out = &mut out[..nn];
            out.copy_from_slice(&lk[..nn]);
            for k in 0..d {
                let yk = &mut y[k * nn..(k + 1) * nn];
                let tk0 = t[(k, 0)];
                for (yy, zz) in yk.iter_mut().zip(&z[..nn]) {
                    *yy = tk0 * zz;
                }
                for l in 1..d {
                    let tkl = t[(k, l)];
                    for (yy, zz) in yk.iter_mut().zip(&z[l * nn..(l + 1) * nn]) {
                        *yy = A::mul_add(tkl, *zz, *yy);
                    }
                }
                for ((o, yy), zz) in out.iter_mut().zip(yk.iter()).zip(&z[k * nn..(k + 1) * nn]) {
                    *o += 0.5 * yy * zz;
                }
            }
        }
        for i in 0..na {
            ws.alpha[i] -= half_log_det;
        }
        let weights = match (a == b, &self.omega[a]) {
            (true, Some(o)) => Weights::Matrix(o),
            _ => Weights::Outer(&self.beta[a], &self.beta[b]),
        };
        let args = PairArgs {
            d,
            na,
            nb,
            ya: &ws.ya,
            zb,
            alpha: &ws.alpha,
            gamma: &ws.gamma,
            weights,
            derivs,
            symmetric: a == b,
            // log Q ≤ log σ_fa² + log σ_fb² (Q/σ_f⁴ is the expectation of a
            // product of two kernels), on the exponent before the log-det offset
            // that α carries, as the generic path bounds it.
            bound: 2.0 * (self.log_hyp[(d, a)] + self.log_hyp[(d, b)]) - half_log_det,
        };
        let mut scratch = PairScratch {
            rsum: &mut ws.rsum,
            csum: &mut ws.csum,
            acc: &mut ws.acc,
            row: &mut ws.row,
            diag: &mut ws.diag,
            zdot: &mut ws.zdot,
        };
        let total = pair_rows_body::<A>(args, &mut scratch)?;
        let sums = PairSums {
            total,
            rsum: scratch.rsum,
            csum: scratch.csum,
            acc: scratch.acc,
            diag: scratch.diag,
        };
        let (ma, mb) = (parts[a].mean, parts[b].mean);
        let mut sab = sums.total - ma * mb;
        let mut clamped = false;
        if a == b {
            if self.prior {
                sab += (2.0 * self.log_hyp[(d, a)]).exp();
            }
            // A variance is never negative; the sums cancel to a negative number when
            // huge length-scales make the weights huge (as in the generic path).
            if sab < 0.0 {
                sab = 0.0;
                clamped = true;
            }
            if let Some(j) = self.mean_only_jitter {
                sab += j;
            }
        }
        if !derivs {
            return Ok((sab, DVector::zeros(0), DMatrix::zeros(0, 0)));
        }
        if clamped {
            return Ok((sab, DVector::zeros(d), DMatrix::zeros(d, d)));
        }
        // zsum = Za r + Zb c and Ξ = Σ ω_ij z_ij z_ijᵀ (z_ij = ζa_i + ζb_j, the columns
        // of Za and Zb the ζ's, of Acc the acc's) from D² + D(D+1)/2 contiguous dots:
        // Ξ = M + Mᵀ + Zb diag(c) Zbᵀ with M = Za (½ r∘Za + Acc)ᵀ. On a diagonal pair
        // acc sums j < i only and r = c are the full row sums: with the symmetric
        // C = Σ_ij ω_ij ζ_i ζ_jᵀ = L + Lᵀ + Dg (L = Za Accᵀ from that acc,
        // Dg = Za diag(ω_ii) Zaᵀ), Ξ = Za diag(2r) Zaᵀ + 2C = M + Mᵀ with
        // M = Za ((r + ω_ii)∘Za + 2 Acc)ᵀ.
        let (p, q, weight) = (
            &mut ws.ya[..d * na],
            &mut ws.yb[..d * nb],
            &mut ws.alpha[..na],
        );
        let acc_scale = if a == b {
            for (w, (r, g)) in weight.iter_mut().zip(sums.rsum.iter().zip(sums.diag)) {
                *w = r + g;
            }
            2.0
        } else {
            for (w, r) in weight.iter_mut().zip(sums.rsum) {
                *w = 0.5 * r;
            }
            1.0
        };
        for k in 0..d {
            let zk = &za[k * na..(k + 1) * na];
            let acc_k = &sums.acc[k * na..(k + 1) * na];
            for (o, (w, (z, c))) in p[k * na..(k + 1) * na]
                .iter_mut()
                .zip(weight.iter().zip(zk.iter().zip(acc_k)))
            {
                *o = A::mul_add(*w, *z, acc_scale * c);
            }
            if a != b {
                for (o, (c, z)) in q[k * nb..(k + 1) * nb]
                    .iter_mut()
                    .zip(sums.csum[..nb].iter().zip(&zb[k * nb..(k + 1) * nb]))
                {
                    *o = c * z;
                }
            }
        }
        // Plain loops, not closures: a closure is not compiled with the task's
        // instruction set, and its fused multiply-adds would become library calls.
        let mut xi = DMatrix::zeros(d, d);
        let mut zsum = DVector::zeros(d);
        for k in 0..d {
            let za_k = &za[k * na..(k + 1) * na];
            for l in 0..d {
                let v = dot::<A>(za_k, &p[l * na..(l + 1) * na]);
                xi[(k, l)] += v;
                xi[(l, k)] += v;
            }
            zsum[k] = dot::<A>(za_k, &sums.rsum[..na]);
            if a == b {
                zsum[k] *= 2.0;
                continue;
            }
            let (q_k, zb) = (&q[k * nb..(k + 1) * nb], &zb[..d * nb]);
            for l in 0..=k {
                let v = dot::<A>(q_k, &zb[l * nb..(l + 1) * nb]);
                xi[(k, l)] += v;
                if l != k {
                    xi[(l, k)] += v;
                }
            }
            zsum[k] += dot::<A>(&zb[k * nb..(k + 1) * nb], &sums.csum[..nb]);
        }
        // (I − Λ_ab T) zsum and ½ R⁻ᵀ Ξ R⁻¹ − ½ E R⁻ᵀΛ_ab.
        let i_lt = DMatrix::from_fn(d, d, |i, j| {
            let delta = if i == j { 1.0 } else { 0.0 };
            delta - lam[i] * t[(i, j)]
        });
        let de_dm = i_lt * zsum;
        let rinv_t = rinv.transpose();
        let mut de_ds = small_mul(&small_mul(&rinv_t, &xi), &rinv) * 0.5
            - DMatrix::from_fn(d, d, |i, j| rinv_t[(i, j)] * lam[j] * (0.5 * sums.total));
        crate::linalg::symmetrise(&mut de_ds);
        let dsdm = de_dm - &parts[b].dm_dm * ma - &parts[a].dm_dm * mb;
        let dsds = de_ds - &parts[b].dm_ds * ma - &parts[a].dm_ds * mb;
        Ok((sab, dsdm, dsds))
    }
}

/// One output's part as a [`SimdTask`].
struct OutputTask<'a> {
    matcher: &'a MomentMatcher,
    a: usize,
    m: &'a DVector<f64>,
    s: &'a DMatrix<f64>,
    ws: &'a mut OutputBuffers,
    derivs: bool,
}

impl SimdTask for OutputTask<'_> {
    type Output = Result<OutputPart>;
    #[inline(always)]
    fn run<A: Arith>(self) -> Self::Output {
        self.matcher
            .output_part_body::<A>(self.a, self.m, self.s, self.ws, self.derivs)
    }
}

/// One pair's pass as a [`SimdTask`].
struct PairTask<'a, 'j> {
    matcher: &'a MomentMatcher,
    a: usize,
    b: usize,
    job: &'a PairJob<'j>,
    ws: &'a mut PairBuffers,
}

impl SimdTask for PairTask<'_, '_> {
    type Output = Result<PairResult>;
    #[inline(always)]
    fn run<A: Arith>(self) -> Self::Output {
        self.matcher
            .pair_body::<A>(self.a, self.b, self.job, self.ws)
    }
}

/// The weights Ω of a pair.
#[derive(Clone, Copy)]
enum Weights<'a> {
    /// Ω_ij = β_a,i β_b,j.
    Outer(&'a [f64], &'a [f64]),
    /// Ω_ij from a precomputed row-major matrix (diagonal pairs of full models).
    Matrix(&'a [f64]),
}

#[derive(Clone, Copy)]
struct PairArgs<'a> {
    d: usize,
    na: usize,
    nb: usize,
    ya: &'a [f64],
    zb: &'a [f64],
    alpha: &'a [f64],
    gamma: &'a [f64],
    weights: Weights<'a>,
    derivs: bool,
    /// a = b: Q and Ω are symmetric, evaluate j ≤ i only.
    symmetric: bool,
    /// The largest exponent α_i + γ_j + y_i·z_j allowed (rounding at extreme
    /// length-scales would overflow exp otherwise). Where it binds, the derivatives
    /// treat the entry as unbounded: only at such absurd parameters do they differ
    /// from the generic path's.
    bound: f64,
}

/// Mutable sums of one pair pass (rows of ws).
struct PairScratch<'w> {
    rsum: &'w mut [f64],
    csum: &'w mut [f64],
    acc: &'w mut [f64],
    row: &'w mut [f64],
    diag: &'w mut [f64],
    zdot: &'w mut [f64],
}

/// The factor of row i in ω_ij: β_a,i for outer-product weights (applied once per row),
/// 1 for a weight matrix.
#[inline(always)]
fn row_scale(args: &PairArgs<'_>, i: usize) -> f64 {
    match args.weights {
        Weights::Outer(ba, _) => ba[i],
        Weights::Matrix(_) => 1.0,
    }
}

/// One entry ω_ij / row_scale(i).
#[inline(always)]
fn entry<A: Arith>(args: &PairArgs<'_>, i: usize, j: usize) -> f64 {
    let (na, nb) = (args.na, args.nb);
    let mut e = args.alpha[i] + args.gamma[j];
    for k in 0..args.d {
        e = A::mul_add(args.ya[k * na + i], args.zb[k * nb + j], e);
    }
    let q = exp_approx::<A>(if e > args.bound { args.bound } else { e });
    match args.weights {
        Weights::Outer(_, bb) => q * bb[j],
        Weights::Matrix(o) => q * o[i * nb + j],
    }
}

/// Σ_j `scale`·ω_ij / row_scale(i) = Σ_j `scale`·Ω_ij exp(α_i + γ_j + y_i·z_j) /
/// row_scale(i) over j < the row's length (`i` on diagonal pairs, n_b otherwise), one
/// [`exp_row`](crate::linalg::exp_row::exp_row) of `kernel` (with `out` its entries,
/// for the derivative pass).
#[inline(always)]
fn row_sum<A: Arith>(
    args: &PairArgs<'_>,
    kernel: RowKernel,
    i: usize,
    scale: f64,
    out: RowOut<'_>,
) -> Result<f64> {
    let (na, nb) = (args.na, args.nb);
    let len = if args.symmetric { i } else { nb };
    let weights = match args.weights {
        Weights::Outer(_, bb) => bb,
        Weights::Matrix(o) => &o[i * nb..],
    };
    let row = ExpRow {
        c: args.alpha[i],
        gamma: &args.gamma[..len],
        d: args.d,
        y: &args.ya[i..],
        y_stride: na,
        z: args.zb,
        z_stride: nb,
        weights,
        scale,
        bound: args.bound,
    };
    kernel.run::<A>(&row, out)
}

/// Row i's contribution to Σ ω given the sum of its evaluated entries: on diagonal
/// pairs twice the lower row plus the diagonal entry (kept in `sc.diag`); records the
/// row sum for the derivatives. A function, not a closure, so that it is compiled with
/// the caller's instruction set (a closure's `mul_add` became a library call).
#[inline(always)]
fn finish_row<A: Arith>(
    args: &PairArgs<'_>,
    i: usize,
    row_sum: f64,
    sc: &mut PairScratch<'_>,
) -> f64 {
    if args.symmetric {
        let v = row_scale(args, i) * entry::<A>(args, i, i);
        if args.derivs {
            sc.rsum[i] = row_sum + v;
            sc.diag[i] = v;
        }
        2.0 * row_sum + v
    } else {
        if args.derivs {
            sc.rsum[i] = row_sum;
        }
        row_sum
    }
}

/// Sums Σ ω, row sums, column sums and (ΩQ)ζ_b over the pair (see [`PairSums`]). On
/// diagonal pairs (`args.symmetric`) only j < i (and the diagonal) is evaluated and the
/// rest follows by symmetry. With derivatives, each row's [`exp_row`] also adds into
/// the column sums and gives row i of (ΩQ)ζ_bᵀ from the coordinates it has loaded.
///
/// [`exp_row`]: crate::linalg::exp_row::exp_row
#[inline(always)]
fn pair_rows_body<A: Arith>(args: PairArgs<'_>, sc: &mut PairScratch<'_>) -> Result<f64> {
    let (d, na, nb, derivs, sym) = (args.d, args.na, args.nb, args.derivs, args.symmetric);
    let kernel = RowKernel::new::<A>();
    let mut total = 0.0;
    if !derivs {
        for i in 0..na {
            let row_sum =
                row_scale(&args, i) * row_sum::<A>(&args, kernel, i, 1.0, RowOut::Sum(sc.row))?;
            total += finish_row::<A>(&args, i, row_sum, sc);
        }
        return Ok(total);
    }
    sc.csum[..nb].fill(0.0);
    for i in 0..na {
        let sums = RowOut::Sums {
            scratch: &mut sc.row[..],
            csum: &mut sc.csum[..],
            zdot: &mut sc.zdot[..],
        };
        let row_sum = row_sum::<A>(&args, kernel, i, row_scale(&args, i), sums)?;
        for (k, z) in sc.zdot[..d].iter().enumerate() {
            sc.acc[k * na + i] = *z;
        }
        total += finish_row::<A>(&args, i, row_sum, sc);
    }
    if sym {
        // Full row sums: the lower row, the diagonal and the lower column.
        for (r, c) in sc.rsum[..na].iter_mut().zip(sc.csum[..na].iter_mut()) {
            *r += *c;
            *c = *r;
        }
    }
    Ok(total)
}
