//! The Ψ-statistics of latent task inputs in closed form, and their reverse pass: what
//! the training of a latent-task SVGP ([`latent_training`](super::latent_training)) and
//! the online inference of a new task's latent ([`task_inference`](super::task_inference))
//! spend their time on.
//!
//! A row i of task p has the input [x_i, h_p]: x_i known (D coordinates), h_p ~
//! N(μ_p, diag v_p) latent (H coordinates, shared by the task's rows). With the SE-ARD
//! kernel the expectations factor into a known part and a latent part,
//!
//! * Ψ₁ᵢₘ = E k(z_m, [x_i, h_p]) = σ_f² a_im b_pm, with a_im = exp(−½ Σ_{k<D} (x_ik −
//!   z_mk)²/ℓ_k²) and b_pm = Π_j (1 + v_pj/ℓ_j²)^{-½} exp(−½ (μ_pj − z_mj)²/(ℓ_j² + v_pj));
//! * Σ_{i∈p} E k(z_m, ·)k(·, z_m′) = σ_f⁴ c_p,mm′ (A_pᵀA_p)_mm′, with
//!   c_p,mm′ = Π_j (1 + 2v_pj/ℓ_j²)^{-½} exp(−(z_mj − z_m′j)²/(4ℓ_j²) − (μ_pj −
//!   z̄_j)²/(ℓ_j² + 2v_pj)), z̄ = ½(z_m + z_m′),
//!
//! so Ψ₂ = σ_f⁴ Σ_p c_p ∘ (A_pᵀA_p) is one matrix product per task instead of n·M²
//! Gaussian integrals, and Ψ₁ᵀy = σ_f² Σ_p b_p ∘ (A_pᵀy_p). The training bound takes
//! Ψ₂ apart as Ψ₁ᵀΨ₁ + σ_f⁴ Σ_p (A_pᵀA_p) ∘ (c_p − b_p b_pᵀ) (`psi_split`; see
//! [`svgp_bound`](super::svgp_bound) for why). These are Titsias & Lawrence's
//! Ψ-statistics for inputs whose variance is zero on the known coordinates:
//! the generic, dual-number path ([`svgp_bound`](super::svgp_bound) over
//! [`task_inputs`](super::latent_tasks::task_inputs)) computes the same numbers, and the
//! tests hold this path to it.
//!
//! The reverse pass maps adjoints of Ψ₁ᵀy and Ψ₂ to the log hyper-parameters, the
//! inducing inputs and the task beliefs: through A_p with two more matrix products,
//! through b and c entry by entry (P·M²·H).

use super::se_expectations::se_excess;
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// Training rows grouped by task: per task the known inputs (n_p×D) and targets
/// (n_p×E).
#[derive(Debug, Clone)]
pub struct TaskRows {
    pub(crate) x: Vec<DMatrix<f64>>,
    pub(crate) y: Vec<DMatrix<f64>>,
    d: usize,
    e: usize,
}

impl TaskRows {
    /// Groups the rows of `x` (n×D known inputs) and `y` (n×E targets) by `task`
    /// (n indices below `tasks`); a task may have no rows.
    pub fn new(x: &DMatrix<f64>, task: &[usize], y: &DMatrix<f64>, tasks: usize) -> Result<Self> {
        let (n, d) = x.shape();
        if task.len() != n {
            return Err(Error::dims("task of every training row", n, task.len()));
        }
        if y.nrows() != n {
            return Err(Error::dims("training targets (rows)", n, y.nrows()));
        }
        crate::linalg::check_finite("latent-task training inputs", x.as_slice())?;
        crate::linalg::check_finite("latent-task training targets", y.as_slice())?;
        if let Some((i, &t)) = task.iter().enumerate().find(|(_, t)| **t >= tasks) {
            return Err(Error::invalid(
                "task of a training row",
                format!("row {i} belongs to task {t}, but there are {tasks} tasks"),
            ));
        }
        let e = y.ncols();
        let rows: Vec<Vec<usize>> = (0..tasks)
            .map(|p| (0..n).filter(|&i| task[i] == p).collect())
            .collect();
        Ok(TaskRows {
            x: rows.iter().map(|r| x.select_rows(r.iter())).collect(),
            y: rows.iter().map(|r| y.select_rows(r.iter())).collect(),
            d,
            e,
        })
    }

    /// The number of tasks P.
    pub fn tasks(&self) -> usize {
        self.x.len()
    }

    /// The number of rows n over all tasks.
    pub fn len(&self) -> usize {
        self.x.iter().map(|x| x.nrows()).sum()
    }

    /// Whether no task has a row.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The number of known input coordinates D.
    pub fn known_dim(&self) -> usize {
        self.d
    }

    /// The number of outputs E.
    pub fn outputs(&self) -> usize {
        self.e
    }

    /// The targets of output `a`, the tasks' rows in order.
    pub(crate) fn targets(&self, a: usize) -> DVector<f64> {
        DVector::from_iterator(
            self.len(),
            self.y
                .iter()
                .flat_map(|y| y.column(a).iter().copied().collect::<Vec<_>>()),
        )
    }

    /// Σ y² of output `a`.
    pub(crate) fn yy(&self, a: usize) -> f64 {
        self.y.iter().map(|y| y.column(a).norm_squared()).sum()
    }
}

/// One output's kernel: squared length-scales ℓ² over the D + H coordinates and σ_f².
#[derive(Debug, Clone)]
pub(crate) struct OutputKernel {
    pub(crate) ell2: Vec<f64>,
    pub(crate) sf2: f64,
}

impl OutputKernel {
    /// From column `a` of (D+H+2)×E log hyper-parameters.
    pub(crate) fn new(log_hyp: &DMatrix<f64>, a: usize) -> Self {
        let dh = log_hyp.nrows() - 2;
        OutputKernel {
            ell2: (0..dh).map(|k| (2.0 * log_hyp[(k, a)]).exp()).collect(),
            sf2: (2.0 * log_hyp[(dh, a)]).exp(),
        }
    }
}

/// The known part of one output: per task A_p (n_p×M), A_pᵀA_p and A_pᵀy_p.
#[derive(Debug, Clone)]
pub(crate) struct KnownPart {
    output: usize,
    a: Vec<DMatrix<f64>>,
    s: Vec<DMatrix<f64>>,
    w: Vec<DVector<f64>>,
}

impl KnownPart {
    /// The known part of output `a` for inducing inputs `z` (M×(D+H)).
    pub(crate) fn new(rows: &TaskRows, kernel: &OutputKernel, z: &DMatrix<f64>, a: usize) -> Self {
        let (d, m) = (rows.d, z.nrows());
        let inv: Vec<f64> = kernel.ell2[..d].iter().map(|l| 0.5 / l).collect();
        let mut part = KnownPart {
            output: a,
            a: Vec::with_capacity(rows.tasks()),
            s: Vec::with_capacity(rows.tasks()),
            w: Vec::with_capacity(rows.tasks()),
        };
        for (x, y) in rows.x.iter().zip(&rows.y) {
            let am = DMatrix::from_fn(x.nrows(), m, |i, j| {
                let mut r = 0.0;
                for k in 0..d {
                    let u = x[(i, k)] - z[(j, k)];
                    r += u * u * inv[k];
                }
                (-r).exp()
            });
            part.s.push(crate::linalg::gram_cols(&am));
            part.w.push(am.tr_mul(&y.column(a)));
            part.a.push(am);
        }
        part
    }
}

/// The latent part of one output: b (P×M) and c_p (M×M per task).
#[derive(Debug, Clone)]
pub(crate) struct LatentPart {
    b: DMatrix<f64>,
    c: Vec<DMatrix<f64>>,
}

/// The task beliefs: means and variances of q(h_p), P×H each.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Beliefs<'a> {
    pub(crate) mu: &'a DMatrix<f64>,
    pub(crate) var: &'a DMatrix<f64>,
}

impl LatentPart {
    /// b and c for the beliefs `q` and inducing inputs `z` (latent coordinates from
    /// column D on).
    pub(crate) fn new(q: Beliefs<'_>, kernel: &OutputKernel, z: &DMatrix<f64>, d: usize) -> Self {
        let (p, h) = q.mu.shape();
        let m = z.nrows();
        let ell2 = &kernel.ell2[d..];
        let b = DMatrix::from_fn(p, m, |t, j| {
            let mut log = 0.0;
            for k in 0..h {
                let (v, w) = (q.var[(t, k)], ell2[k] + q.var[(t, k)]);
                let u = q.mu[(t, k)] - z[(j, d + k)];
                log -= 0.5 * ((1.0 + v / ell2[k]).ln() + u * u / w);
            }
            log.exp()
        });
        let c = (0..p)
            .map(|t| {
                let mut c = DMatrix::zeros(m, m);
                let scale: f64 = (0..h)
                    .map(|k| -0.5 * (1.0 + 2.0 * q.var[(t, k)] / ell2[k]).ln())
                    .sum();
                let inv_u: Vec<f64> = (0..h)
                    .map(|k| 1.0 / (ell2[k] + 2.0 * q.var[(t, k)]))
                    .collect();
                let inv_4l: Vec<f64> = (0..h).map(|k| 0.25 / ell2[k]).collect();
                for j in 0..m {
                    for i in j..m {
                        let mut log = scale;
                        for k in 0..h {
                            let delta = z[(i, d + k)] - z[(j, d + k)];
                            let bar = q.mu[(t, k)] - 0.5 * (z[(i, d + k)] + z[(j, d + k)]);
                            log -= delta * delta * inv_4l[k] + bar * bar * inv_u[k];
                        }
                        c[(i, j)] = log.exp();
                        c[(j, i)] = c[(i, j)];
                    }
                }
                c
            })
            .collect();
        LatentPart { b, c }
    }
}

/// Ψ₁ᵀy (M) and Ψ₂ (M×M) of one output.
pub(crate) fn psi_statistics(
    known: &KnownPart,
    latent: &LatentPart,
    kernel: &OutputKernel,
) -> (DVector<f64>, DMatrix<f64>) {
    let m = latent.b.ncols();
    let mut psi1y = DVector::zeros(m);
    let mut psi2 = DMatrix::zeros(m, m);
    for (t, (w, s)) in known.w.iter().zip(&known.s).enumerate() {
        for j in 0..m {
            psi1y[j] += latent.b[(t, j)] * w[j];
        }
        psi2 += s.component_mul(&latent.c[t]);
    }
    (psi1y * kernel.sf2, psi2 * (kernel.sf2 * kernel.sf2))
}

/// Ψ₁ᵀ (M×n, the tasks' rows in order) and Δ = Ψ₂ − Ψ₁ᵀΨ₁ (M×M) of one output, what
/// the training bound forms G from ([`DataStats::from_split`]): task p's rows of Ψ₁
/// are σ_f² A_p diag(b_p), and Δ = σ_f⁴ Σ_p (A_pᵀA_p) ∘ D_p with D_p = c_p − b_p b_pᵀ,
/// the covariance of the latent factor under q(h_p), taken without cancellation
/// ([`se_excess`]).
///
/// [`DataStats::from_split`]: super::svgp_bound::DataStats::from_split
pub(crate) fn psi_split(
    known: &KnownPart,
    latent: &LatentPart,
    kernel: &OutputKernel,
    q: Beliefs<'_>,
    z: &DMatrix<f64>,
    d: usize,
) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let m = latent.b.ncols();
    let n: usize = known.a.iter().map(|a| a.nrows()).sum();
    let ell2 = &kernel.ell2[d..];
    let mut psi1t = DMatrix::zeros(m, n);
    let mut excess = DMatrix::zeros(m, m);
    let mut at = 0;
    for (t, (am, s)) in known.a.iter().zip(&known.s).enumerate() {
        let b: Vec<f64> = latent.b.row(t).iter().copied().collect();
        for i in 0..am.nrows() {
            for j in 0..m {
                psi1t[(j, at + i)] = kernel.sf2 * b[j] * am[(i, j)];
            }
        }
        at += am.nrows();
        let mu: Vec<f64> = q.mu.row(t).iter().copied().collect();
        let var: Vec<f64> = q.var.row(t).iter().copied().collect();
        let dp = se_excess(z, d, ell2, &mu, &var, &b)?;
        excess += s.component_mul(&dp);
    }
    Ok((psi1t, excess * (kernel.sf2 * kernel.sf2)))
}

/// Gradients of a scalar with respect to one output's log hyper-parameters (D+H+2:
/// length-scales, σ_f, σ_n), the inducing inputs (M×(D+H)) and the task beliefs'
/// means and variances (P×H each).
#[derive(Debug, Clone)]
pub(crate) struct TaskGradient {
    pub(crate) log_hyp: DVector<f64>,
    pub(crate) z: DMatrix<f64>,
    pub(crate) mu: DMatrix<f64>,
    pub(crate) var: DMatrix<f64>,
}

impl TaskGradient {
    pub(crate) fn zeros(dh: usize, m: usize, p: usize, h: usize) -> Self {
        TaskGradient {
            log_hyp: DVector::zeros(dh + 2),
            z: DMatrix::zeros(m, dh),
            mu: DMatrix::zeros(p, h),
            var: DMatrix::zeros(p, h),
        }
    }
}

/// The adjoints of one output's Ψ₁ᵀy (`psi1y_bar`) and Ψ₂ (`psi2_bar`, symmetric).
pub(crate) struct PsiAdjoint<'a> {
    pub(crate) psi1y: &'a DVector<f64>,
    pub(crate) psi2: &'a DMatrix<f64>,
}

/// Adds to `grad` the reverse pass of [`psi_statistics`] through the latent part
/// (beliefs, latent coordinates of Z and their length-scales, σ_f); `with_known`
/// also runs it through the known part (known coordinates of Z and their
/// length-scales), which online inference, with Z fixed, skips.
#[allow(clippy::too_many_arguments)]
pub(crate) fn psi_reverse(
    rows: &TaskRows,
    known: &KnownPart,
    latent: &LatentPart,
    kernel: &OutputKernel,
    q: Beliefs<'_>,
    z: &DMatrix<f64>,
    bar: PsiAdjoint<'_>,
    with_known: bool,
    grad: &mut TaskGradient,
) -> Result<()> {
    let d = rows.d;
    let (p, h) = q.mu.shape();
    let (m, dh) = z.shape();
    let sf2 = kernel.sf2;
    let sf4 = sf2 * sf2;
    let ell2 = &kernel.ell2;
    let mut known_bar = DMatrix::<f64>::zeros(m, d); // Σ_p T_pᵀX_p
    let mut known_sq = DMatrix::<f64>::zeros(m, d); // Σ_p T_pᵀ(X_p ∘ X_p)
    let mut known_col = DVector::<f64>::zeros(m); // Σ_p 1ᵀT_p
    for t in 0..p {
        // σ_f: Ψ₁ᵀy and Ψ₂ are of degree 2 and 4 in σ_f.
        let (w, s, c) = (&known.w[t], &known.s[t], &latent.c[t]);
        for j in 0..m {
            let e1 = sf2 * bar.psi1y[j] * latent.b[(t, j)] * w[j];
            grad.log_hyp[dh] += 2.0 * e1;
            // b: the log-derivatives of b_tj, weighted by b̄·b = e1.
            for k in 0..h {
                let (v, l2) = (q.var[(t, k)], ell2[d + k]);
                let wv = l2 + v;
                let u = q.mu[(t, k)] - z[(j, d + k)];
                grad.mu[(t, k)] -= e1 * u / wv;
                grad.z[(j, d + k)] += e1 * u / wv;
                grad.var[(t, k)] += e1 * 0.5 * (u * u / (wv * wv) - 1.0 / wv);
                grad.log_hyp[d + k] += e1 * (1.0 - l2 / wv + l2 * u * u / (wv * wv));
            }
        }
        // c: with E = σ_f⁴ Ψ̄₂ ∘ c_p ∘ (A_pᵀA_p) (symmetric), the sums over the pairs
        // of inducing inputs reduce to E·1 and E·z per latent coordinate.
        let e2 = bar.psi2.component_mul(c).component_mul(s) * sf4;
        let r = e2.column_sum();
        let total = r.sum();
        grad.log_hyp[dh] += 4.0 * total;
        for k in 0..h {
            let (mu, v, l2) = (q.mu[(t, k)], q.var[(t, k)], ell2[d + k]);
            let uu = l2 + 2.0 * v;
            let zk = z.column(d + k);
            let ez = &e2 * zk;
            let rz = r.dot(&zk);
            let rz2 = r.dot(&zk.component_mul(&zk));
            let zez = zk.dot(&ez);
            let mid = mu * total - rz; // Σ E (μ − z̄)
            let mid2 = mu * mu * total - 2.0 * mu * rz + 0.5 * (rz2 + zez); // Σ E (μ − z̄)²
            let delta2 = 2.0 * (rz2 - zez); // Σ E (z_i − z_j)²
            grad.mu[(t, k)] -= 2.0 * mid / uu;
            grad.var[(t, k)] += 2.0 * mid2 / (uu * uu) - total / uu;
            grad.log_hyp[d + k] +=
                total * (1.0 - l2 / uu) + 0.5 * delta2 / l2 + 2.0 * l2 * mid2 / (uu * uu);
            for a in 0..m {
                let own = (mu * r[a] - 0.5 * zk[a] * r[a] - 0.5 * ez[a]) / uu;
                grad.z[(a, d + k)] += 2.0 * own - (zk[a] * r[a] - ez[a]) / l2;
            }
        }
        if !with_known || rows.x[t].nrows() == 0 {
            continue;
        }
        // Ā_p = σ_f² y_p (c̄ ∘ b_p)ᵀ + 2 A_p R_p with R_p = σ_f⁴ Ψ̄₂ ∘ c_p; T_p = Ā_p ∘ A_p.
        let a_t = &known.a[t];
        let r = bar.psi2.component_mul(c) * sf4;
        let mut a_bar = crate::linalg::dense_mul(a_t, &(r * 2.0))?;
        let cb = DVector::from_fn(m, |j, _| sf2 * bar.psi1y[j] * latent.b[(t, j)]);
        a_bar.ger(1.0, &rows.y[t].column(known.output), &cb, 1.0);
        let tt = a_bar.component_mul(a_t);
        let x = &rows.x[t];
        known_bar += tt.tr_mul(x);
        known_sq += tt.tr_mul(&x.component_mul(x));
        known_col += tt.row_sum().transpose();
    }
    if !with_known {
        return Ok(());
    }
    // a_im = exp(−½ Σ_k (x_ik − z_mk)²/ℓ_k²): ∂/∂z_mk = a (x − z)/ℓ², ∂/∂log ℓ_k =
    // a (x − z)²/ℓ².
    for k in 0..d {
        for j in 0..m {
            let zj = z[(j, k)];
            grad.z[(j, k)] += (known_bar[(j, k)] - zj * known_col[j]) / ell2[k];
            grad.log_hyp[k] += (known_sq[(j, k)] - 2.0 * zj * known_bar[(j, k)]
                + zj * zj * known_col[j])
                / ell2[k];
        }
    }
    Ok(())
}
