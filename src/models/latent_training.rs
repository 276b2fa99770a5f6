//! Training of a latent-task sparse variational GP (ML-GP: Sæmundsson, Hofmann &
//! Deisenroth 2018): the kernel's log hyper-parameters, the inducing inputs Z and
//! every training task's belief q(h_p) = N(μ_p, diag v_p), jointly, by L-BFGS on the
//! negative of [`task_bound`](super::latent_tasks::task_bound) (Titsias & Lawrence's
//! collapsed bound over the task inputs minus Σ_p KL(q(h_p) ‖ N(0, I))), with the GP
//! training's safeguards ([`Curb`](super::Curb)); then q(u) is the bound's optimum
//! for the trained values.
//!
//! The gradient is hand-derived. For one output, with K = K_mm = LLᵀ,
//! G = L⁻¹Ψ₂L⁻ᵀ, B = σ²I + G, g = L⁻¹Ψ₁ᵀy and α = L⁻ᵀB⁻¹g, the bound F has
//!
//! * ∂F/∂Ψ₂ = ½σ⁻²(L⁻ᵀB⁻¹GL⁻¹ − ααᵀ), ∂F/∂(Ψ₁ᵀy) = σ⁻²α, ∂F/∂ψ₀ = −½σ⁻²,
//! * ∂F/∂K = −½σ⁻² L⁻ᵀGB⁻¹GL⁻¹ − ½ααᵀ,
//! * ∂F/∂σ² = −½[(n − M)σ⁻² + tr B⁻¹ + σ⁻²‖B⁻¹g‖² − σ⁻⁴(yᵀy − gᵀB⁻¹g + ψ₀ − tr G)],
//!
//! (no K⁻¹ is formed: the terms that cancel in ½K⁻¹ − ½σ²A⁻¹ − ½σ⁻²K⁻¹Ψ₂K⁻¹,
//! A = σ²K + Ψ₂, are cancelled in closed form), chained through the Ψ-statistics
//! ([`task_statistics`](super::task_statistics)) and the SE-ARD kernel. A test holds
//! value and gradient to the dual-number derivatives of the generic `task_bound`.
//!
//! ```
//! use nalgebra::DMatrix;
//! use propel::models::latent_training::{LatentTaskOptions, train_latent_tasks};
//! // Two tasks: y = sin(x) shifted up or down.
//! let x = DMatrix::from_fn(40, 1, |i, _| (i % 20) as f64 / 5.0 - 2.0);
//! let task: Vec<usize> = (0..40).map(|i| i / 20).collect();
//! let y = DMatrix::from_fn(40, 1, |i, _| x[(i, 0)].sin() + if i < 20 { -0.5 } else { 0.5 });
//! let options = LatentTaskOptions { latent_dim: 1, inducing: 12, ..Default::default() };
//! let fit = train_latent_tasks(&x, &task, &y, 2, &options)?;
//! // The tasks are told apart: their latent means lie on either side.
//! assert!((fit.mu[(0, 0)] - fit.mu[(1, 0)]).abs() > 3.0 * fit.var.max().sqrt());
//! # Ok::<(), propel::Error>(())
//! ```

use super::posterior::{FITC_RIDGE, svgp_inducing_factor};
use super::svgp::Svgp;
use super::svgp_bound::{DataStats, b_factor};
use super::task_statistics::{
    Beliefs, KnownPart, LatentPart, OutputKernel, PsiAdjoint, TaskGradient, TaskRows, psi_reverse,
    psi_split,
};
use super::training::{TrainingOptions, curb_penalty, initial_log_hyp, input_std};
use crate::error::{Error, Result};
use crate::optim::{MinimizeOptions, Objective, minimize};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand::seq::index::sample;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The first-step length of a latent-task training retry (see
/// [`LatentTaskOptions::training`]): a tenth of a unit in the parameters (log
/// hyper-parameters, inducing coordinates, q(u), the latent means and log variances).
const RETRY_STEP: f64 = 0.1;

/// Settings of [`train_latent_tasks`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatentTaskOptions {
    /// Dimension H of the latent task variable (default 2, as ML-GP's cart-pole).
    pub latent_dim: usize,
    /// Number M of inducing inputs (default 100), started at training rows drawn at
    /// random.
    pub inducing: usize,
    /// Standard deviation of the latent means' start over the tasks (default 0.5;
    /// the start itself is the tasks' linear models' principal components: see
    /// [`train_latent_tasks`]).
    pub initial_spread: f64,
    /// The latent variances' start (default 0.1).
    pub initial_variance: f64,
    /// L-BFGS settings and safeguards (the GP training's defaults, but at most 1 000
    /// iterations: with M·(D + H) inducing coordinates the bound is still rising
    /// after 300; on 6 cart-poles × 240 transitions, M = 100, no run had converged at
    /// 300 or 1 000, and going from 300 to 1 000 (≈ 55 s) raised the held-out poles
    /// solved in their first trial from 3 to 4 of 4 and from 1 to 2 of 4 on the two
    /// seeds tried; 3 000, 187 s, gave no more on the second), and up to 3 restarts
    /// from the best point after a failed line search, each with a first step of
    /// length 0.1 (meta-RL seed 7's training stopped at 24 iterations without them:
    /// its trial points left the region where σ²I + G factorises, and a restart with
    /// the unscaled first step −∇f failed the same way).
    pub training: TrainingOptions,
    /// Seed of the random start.
    pub seed: u64,
}

impl Default for LatentTaskOptions {
    fn default() -> Self {
        LatentTaskOptions {
            latent_dim: 2,
            inducing: 100,
            initial_spread: 0.5,
            initial_variance: 0.1,
            training: TrainingOptions {
                optimizer: MinimizeOptions {
                    max_iterations: 1000,
                    retries: 3,
                    retry_step: Some(RETRY_STEP),
                    ..TrainingOptions::default().optimizer
                },
                ..TrainingOptions::default()
            },
            seed: 0,
        }
    }
}

/// A trained latent-task model (serialisable, to be kept with the data it was
/// trained on).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LatentTaskFit {
    /// The SVGP over [x, h] with the trained hyper-parameters and inducing inputs and
    /// the optimal q(u).
    pub model: Svgp,
    /// The training tasks' latent means μ_p (P×H).
    pub mu: DMatrix<f64>,
    /// The training tasks' latent variances v_p (P×H).
    pub var: DMatrix<f64>,
    /// The trained objective (collapsed bound minus the tasks' KL terms).
    pub bound: f64,
    /// L-BFGS iterations.
    pub iterations: u64,
    /// Objective evaluations.
    pub evaluations: usize,
    /// Why the optimiser stopped.
    pub termination: String,
}

/// The gradient of [`task_bound_and_gradient`]'s bound.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskBoundGradient {
    /// With respect to the (D+H+2)×E log hyper-parameters.
    pub log_hyp: DMatrix<f64>,
    /// With respect to the inducing inputs (M×(D+H)).
    pub induce: DMatrix<f64>,
    /// With respect to the latent means (P×H).
    pub mu: DMatrix<f64>,
    /// With respect to the latent variances (P×H).
    pub var: DMatrix<f64>,
}

/// The adjoints of the collapsed bound of one output with respect to what it is made
/// of (see the module docs).
struct HeadAdjoint {
    value: f64,
    kmm: DMatrix<f64>,
    psi2: DMatrix<f64>,
    psi1y: DVector<f64>,
    sn2: f64,
    psi0: f64,
}

fn head_reverse(t: &DataStats<f64>, a: usize) -> Result<HeadAdjoint> {
    let value = t.collapsed(a)?;
    let (n, m) = (t.n as f64, t.g.nrows());
    let sn2 = t.sn2;
    let b = b_factor(t, a)?;
    let binv = b.inverse();
    let bg = &binv * &t.g;
    let bg = (&bg + bg.transpose()) * 0.5;
    let binv_g = b.solve_vec(&t.gy);
    let l = t.l.factor.l_dirty();
    let singular = || Error::invalid("latent-task bound", "chol(K_mm) has a zero on its diagonal");
    let alpha = l.tr_solve_lower_triangular(&binv_g).ok_or_else(singular)?;
    // L⁻ᵀ X L⁻¹ for symmetric X.
    let sandwich = |x: &DMatrix<f64>| -> Result<DMatrix<f64>> {
        let left = l.tr_solve_lower_triangular(x).ok_or_else(singular)?;
        l.tr_solve_lower_triangular(&left.transpose())
            .ok_or_else(singular)
    };
    let aa = &alpha * alpha.transpose();
    let psi2 = (sandwich(&bg)? - &aa) * (0.5 / sn2);
    let kmm = sandwich(&(&t.g * &bg))? * (-0.5 / sn2) - aa * 0.5;
    let quad = t.gy.dot(&binv_g);
    let rest = t.yy - quad + t.psi0 - t.g.trace();
    let sn2_bar = -0.5
        * ((n - m as f64) / sn2 + binv.trace() + binv_g.norm_squared() / sn2 - rest / (sn2 * sn2));
    Ok(HeadAdjoint {
        value,
        kmm,
        psi1y: &alpha / sn2,
        psi2,
        sn2: sn2_bar,
        psi0: -0.5 / sn2,
    })
}

/// Adds the reverse pass of K_mm = k(Z, Z) + rσ_f²I (r = [`FITC_RIDGE`], adjoint
/// `kmm_bar`) to `grad`.
fn kernel_reverse(
    kmm_bar: &DMatrix<f64>,
    z: &DMatrix<f64>,
    kernel: &OutputKernel,
    grad: &mut TaskGradient,
) {
    let (m, dh) = z.shape();
    grad.log_hyp[dh] += 2.0 * FITC_RIDGE * kernel.sf2 * kmm_bar.trace();
    for j in 0..m {
        for i in 0..m {
            let mut r = 0.0;
            for k in 0..dh {
                let u = z[(i, k)] - z[(j, k)];
                r += u * u / kernel.ell2[k];
            }
            let s = kmm_bar[(i, j)] * kernel.sf2 * (-0.5 * r).exp();
            grad.log_hyp[dh] += 2.0 * s;
            for k in 0..dh {
                let u = z[(i, k)] - z[(j, k)];
                grad.z[(i, k)] -= 2.0 * s * u / kernel.ell2[k];
                grad.log_hyp[k] += s * u * u / kernel.ell2[k];
            }
        }
    }
}

/// One output's statistics of the task inputs.
fn output_stats(
    rows: &TaskRows,
    log_hyp: &DMatrix<f64>,
    z: &DMatrix<f64>,
    q: Beliefs<'_>,
    a: usize,
) -> Result<(DataStats<f64>, OutputKernel, KnownPart, LatentPart)> {
    let kernel = OutputKernel::new(log_hyp, a);
    let known = KnownPart::new(rows, &kernel, z, a);
    let latent = LatentPart::new(q, &kernel, z, rows.known_dim());
    let (psi1t, excess) = psi_split(&known, &latent, &kernel, q, z, rows.known_dim())?;
    let l = svgp_inducing_factor(z, log_hyp, a, FITC_RIDGE)?;
    let n = rows.len();
    let sn2 = (2.0 * log_hyp[(log_hyp.nrows() - 1, a)]).exp();
    let (psi0, y) = (kernel.sf2 * n as f64, rows.targets(a));
    let stats = DataStats::from_split(l, &psi1t, &excess, &y, psi0, rows.yy(a), sn2)?;
    Ok((stats, kernel, known, latent))
}

fn check_model(
    rows: &TaskRows,
    log_hyp: &DMatrix<f64>,
    z: &DMatrix<f64>,
    q: Beliefs<'_>,
) -> Result<()> {
    let (p, h) = q.mu.shape();
    let dh = rows.known_dim() + h;
    if log_hyp.shape() != (dh + 2, rows.outputs()) {
        return Err(Error::dims(
            "latent-task log hyper-parameters ((D+H+2)×E)",
            (dh + 2) * rows.outputs(),
            log_hyp.len(),
        ));
    }
    if z.ncols() != dh {
        return Err(Error::dims(
            "latent-task inducing inputs (columns = D + H)",
            dh,
            z.ncols(),
        ));
    }
    if p != rows.tasks() || q.var.shape() != (p, h) {
        return Err(Error::dims(
            "task beliefs (P×H means and variances)",
            rows.tasks() * h,
            q.var.len(),
        ));
    }
    crate::linalg::check_finite("latent-task log hyper-parameters", log_hyp.as_slice())?;
    crate::linalg::check_finite("latent-task inducing inputs", z.as_slice())?;
    crate::linalg::check_finite("latent task means", q.mu.as_slice())?;
    if let Some(v) = q.var.iter().find(|v| !(**v > 0.0 && v.is_finite())) {
        return Err(Error::invalid(
            "latent task variances",
            format!("must be positive, got {v}"),
        ));
    }
    Ok(())
}

/// [`task_bound`](super::latent_tasks::task_bound) and its gradient, in closed form
/// over the Ψ-statistics of the task inputs: `rows` holds the known inputs and
/// targets by task, `log_hyp` ((D+H+2)×E) and `induce` (M×(D+H)) span the known and
/// the H latent coordinates, `mu` and `var` (P×H) are the tasks' q(h_p).
pub fn task_bound_and_gradient(
    rows: &TaskRows,
    log_hyp: &DMatrix<f64>,
    induce: &DMatrix<f64>,
    mu: &DMatrix<f64>,
    var: &DMatrix<f64>,
) -> Result<(f64, TaskBoundGradient)> {
    let q = Beliefs { mu, var };
    check_model(rows, log_hyp, induce, q)?;
    let (p, h) = mu.shape();
    let (m, dh) = induce.shape();
    let parts: Vec<(f64, TaskGradient)> = (0..rows.outputs())
        .into_par_iter()
        .map(|a| {
            let (stats, kernel, known, latent) = output_stats(rows, log_hyp, induce, q, a)?;
            let head = head_reverse(&stats, a)?;
            let mut grad = TaskGradient::zeros(dh, m, p, h);
            let bar = PsiAdjoint {
                psi1y: &head.psi1y,
                psi2: &head.psi2,
            };
            psi_reverse(
                rows, &known, &latent, &kernel, q, induce, bar, true, &mut grad,
            )?;
            kernel_reverse(&head.kmm, induce, &kernel, &mut grad);
            grad.log_hyp[dh] += 2.0 * head.psi0 * stats.psi0;
            grad.log_hyp[dh + 1] += 2.0 * stats.sn2 * head.sn2;
            Ok((head.value, grad))
        })
        .collect::<Result<_>>()?;
    let mut value = 0.0;
    let mut grad = TaskBoundGradient {
        log_hyp: DMatrix::zeros(dh + 2, rows.outputs()),
        induce: DMatrix::zeros(m, dh),
        mu: mu.clone() * -1.0,
        var: var.map(|v| 0.5 * (1.0 / v - 1.0)),
    };
    value -= super::latent_tasks::kl_to_standard_normal(mu, var)?;
    for (a, (f, g)) in parts.into_iter().enumerate() {
        value += f;
        grad.log_hyp.set_column(a, &g.log_hyp);
        grad.induce += g.z;
        grad.mu += g.mu;
        grad.var += g.var;
    }
    Ok((value, grad))
}

/// The training objective over θ = [vec(log_hyp); vec(Z); vec(μ); vec(log v)].
struct LatentObjective<'a> {
    rows: &'a TaskRows,
    shape: (usize, usize, usize, usize), // (D+H+2, E, M, H)
    std_x: Vec<f64>,
    options: &'a TrainingOptions,
}

impl LatentObjective<'_> {
    fn split(&self, p: &[f64]) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let (r, e, m, h) = self.shape;
        let tasks = self.rows.tasks();
        let mut at = 0;
        let mut take = |rows: usize, cols: usize| {
            let block = DMatrix::from_column_slice(rows, cols, &p[at..at + rows * cols]);
            at += rows * cols;
            block
        };
        let hyp = take(r, e);
        let z = take(m, r - 2);
        let mu = take(tasks, h);
        let log_var = take(tasks, h);
        (hyp, z, mu, log_var.map(f64::exp))
    }
}

impl Objective for LatentObjective<'_> {
    fn value_and_gradient(&self, p: &[f64]) -> Result<(f64, Vec<f64>)> {
        let (hyp, z, mu, var) = self.split(p);
        let (value, grad) = task_bound_and_gradient(self.rows, &hyp, &z, &mu, &var)?;
        let mut f = -value;
        let mut out: Vec<f64> = grad.log_hyp.iter().map(|g| -g).collect();
        for a in 0..hyp.ncols() {
            let theta: Vec<f64> = hyp.column(a).iter().copied().collect();
            let (pf, pg) = curb_penalty(&theta, &self.std_x, &self.options.curb);
            f += pf;
            for (k, g) in pg.into_iter().enumerate() {
                out[a * hyp.nrows() + k] += g;
            }
        }
        out.extend(grad.induce.iter().map(|g| -g));
        out.extend(grad.mu.iter().map(|g| -g));
        out.extend(grad.var.iter().zip(var.iter()).map(|(g, v)| -g * v));
        Ok((f, out))
    }
}

/// The start of the latent means: the tasks' own linear models, reduced to H
/// coordinates. Per task p, the ridge regression of the standardised targets on
/// [standardised x, 1] gives coefficients c_p; the first H principal components of
/// the centred c_p (P × (D+1)E), each scaled to standard deviation `spread`, are the
/// means, plus a jitter of 1 % of `spread` so that no two tasks start equal. A
/// component the tasks do not spread along (fewer tasks than H + 1, or identical
/// tasks) starts at random with that spread instead. Random starts put tasks that
/// differ side by side as often as not, and the bound then has a local optimum that
/// ignores the latent (its length-scale shrinks, the noise explains the tasks'
/// differences): on two tasks y = sin x ± 0.5, 2 of 4 random starts ended there.
fn initial_latent_means(rows: &TaskRows, h: usize, spread: f64, rng: &mut StdRng) -> DMatrix<f64> {
    let (p, d, e) = (rows.tasks(), rows.known_dim(), rows.outputs());
    let all_x = |k: usize| {
        rows.x
            .iter()
            .flat_map(move |x| x.column(k).iter().copied().collect::<Vec<_>>())
    };
    let all_y = |a: usize| {
        rows.y
            .iter()
            .flat_map(move |y| y.column(a).iter().copied().collect::<Vec<_>>())
    };
    let stats = |v: Vec<f64>| {
        let n = v.len().max(1) as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        (mean, if sd > 1e-12 { sd } else { 1.0 })
    };
    let sx: Vec<(f64, f64)> = (0..d).map(|k| stats(all_x(k).collect())).collect();
    let sy: Vec<(f64, f64)> = (0..e).map(|a| stats(all_y(a).collect())).collect();
    let width = (d + 1) * e;
    let mut coef = DMatrix::zeros(p, width);
    for t in 0..p {
        let (x, y) = (&rows.x[t], &rows.y[t]);
        let n = x.nrows();
        let design = DMatrix::from_fn(n, d + 1, |i, k| {
            if k < d {
                (x[(i, k)] - sx[k].0) / sx[k].1
            } else {
                1.0
            }
        });
        let target = DMatrix::from_fn(n, e, |i, a| (y[(i, a)] - sy[a].0) / sy[a].1);
        let mut gram = design.tr_mul(&design);
        for k in 0..=d {
            gram[(k, k)] += 1e-3 * n.max(1) as f64;
        }
        if let Some(w) = gram.cholesky().map(|c| c.solve(&design.tr_mul(&target))) {
            coef.row_mut(t).copy_from_slice(w.as_slice());
        }
    }
    let centre = coef.row_mean();
    for mut row in coef.row_iter_mut() {
        row -= &centre;
    }
    let svd = coef.svd(true, false);
    let mut mu = DMatrix::zeros(p, h);
    for c in 0..h {
        let scores: Option<Vec<f64>> = svd.u.as_ref().and_then(|u| {
            let s = *svd.singular_values.get(c)?;
            (s > 1e-8
                * svd
                    .singular_values
                    .get(0)
                    .copied()
                    .unwrap_or(0.0)
                    .max(1e-300)
                && c < u.ncols())
            .then(|| u.column(c).iter().map(|v| v * s).collect())
        });
        let column: Vec<f64> = match scores {
            Some(v) => {
                let (_, sd) = stats(v.clone());
                v.iter().map(|x| x / sd * spread).collect()
            }
            None => (0..p)
                .map(|_| {
                    let u: f64 = StandardNormal.sample(rng);
                    spread * u
                })
                .collect(),
        };
        for t in 0..p {
            let u: f64 = StandardNormal.sample(rng);
            mu[(t, c)] = column[t] + 0.01 * spread * u;
        }
    }
    mu
}

/// Trains a latent-task SVGP on known inputs `x` (n×D), each row's task index
/// `task` (below `tasks`) and targets `y` (n×E): the model's input is [x, h] with
/// H = `options.latent_dim` latent coordinates.
///
/// The latent means start at the principal components of the tasks' own linear
/// models (ridge regressions of the standardised targets on the standardised inputs),
/// scaled to `initial_spread`: tasks whose dynamics differ start apart, along the
/// directions in which they differ most; the length-scales start at pilco-matlab's
/// (the inputs' standard deviations, the latent start's for the latent coordinates),
/// the inducing inputs at M training rows drawn without replacement.
pub fn train_latent_tasks(
    x: &DMatrix<f64>,
    task: &[usize],
    y: &DMatrix<f64>,
    tasks: usize,
    options: &LatentTaskOptions,
) -> Result<LatentTaskFit> {
    let rows = TaskRows::new(x, task, y, tasks)?;
    let (n, d) = x.shape();
    let (e, h, m) = (y.ncols(), options.latent_dim, options.inducing);
    if h == 0 || m == 0 || m > n {
        return Err(Error::invalid(
            "latent-task training",
            format!("needs H ≥ 1 and 1 ≤ M ≤ n inducing inputs, got H = {h}, M = {m}, n = {n}"),
        ));
    }
    if !(options.initial_variance > 0.0 && options.initial_spread >= 0.0) {
        return Err(Error::invalid(
            "latent-task training",
            format!(
                "initial variance must be positive and spread non-negative, got {} and {}",
                options.initial_variance, options.initial_spread
            ),
        ));
    }
    let mut rng = StdRng::seed_from_u64(options.seed);
    let mu0 = initial_latent_means(&rows, h, options.initial_spread, &mut rng);
    let augmented = DMatrix::from_fn(n, d + h, |i, k| {
        if k < d {
            x[(i, k)]
        } else {
            mu0[(task[i], k - d)]
        }
    });
    let picked = sample(&mut rng, n, m);
    let z0 = DMatrix::from_fn(m, d + h, |j, k| augmented[(picked.index(j), k)]);
    let hyp0 = initial_log_hyp(&augmented, y);
    let mut std_x = input_std(x);
    std_x.extend(std::iter::repeat_n(1.0, h));
    let objective = LatentObjective {
        rows: &rows,
        shape: (d + h + 2, e, m, h),
        std_x,
        options: &options.training,
    };
    let mut p0: Vec<f64> = hyp0.as_slice().to_vec();
    p0.extend_from_slice(z0.as_slice());
    p0.extend_from_slice(mu0.as_slice());
    p0.extend(std::iter::repeat_n(
        options.initial_variance.ln(),
        tasks * h,
    ));
    let min = minimize(&objective, p0, &options.training.optimizer)?;
    let (log_hyp, induce, mu, var) = objective.split(&min.x);
    let q = Beliefs { mu: &mu, var: &var };
    let mut v_mean = DMatrix::zeros(m, e);
    let mut v_sqrt = Vec::with_capacity(e);
    let mut bound = -super::latent_tasks::kl_to_standard_normal(&mu, &var)?;
    for a in 0..e {
        let (stats, ..) = output_stats(&rows, &log_hyp, &induce, q, a)?;
        bound += stats.collapsed(a)?;
        let (mean, sqrt) = stats.optimal_q(a)?;
        v_mean.set_column(a, &mean);
        v_sqrt.push(sqrt);
    }
    Ok(LatentTaskFit {
        model: Svgp::new(log_hyp, induce, v_mean, v_sqrt)?,
        mu,
        var,
        bound,
        iterations: min.iterations,
        evaluations: min.evaluations,
        termination: min.termination,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::latent_tasks::task_bound;
    use num_dual::Dual64;
    use rand::RngExt;

    /// Known inputs, task indices and targets of a test problem.
    type Data = (DMatrix<f64>, Vec<usize>, DMatrix<f64>);
    /// Log hyper-parameters, inducing inputs, latent means and variances.
    type Model = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);

    /// A small three-task problem with two known and two latent coordinates.
    fn problem(seed: u64) -> (Data, Model) {
        let mut rng = StdRng::seed_from_u64(seed);
        let (n, d, e, m, p, h) = (24, 2, 2, 7, 3, 2);
        let x = DMatrix::from_fn(n, d, |_, _| rng.random_range(-2.0..2.0));
        let task: Vec<usize> = (0..n).map(|i| i % p).collect();
        let y = DMatrix::from_fn(n, e, |i, a| {
            (x[(i, 0)] * (1.0 + a as f64)).sin() + 0.4 * task[i] as f64 - 0.3 * x[(i, 1)]
                + 0.05 * rng.random_range(-1.0..1.0)
        });
        let hyp = DMatrix::from_fn(d + h + 2, e, |k, _| match k {
            k if k < d + h => rng.random_range(-0.3..0.5),
            k if k == d + h => rng.random_range(-0.3..0.3),
            _ => rng.random_range(-2.5..-1.5),
        });
        let z = DMatrix::from_fn(m, d + h, |_, _| rng.random_range(-1.5..1.5));
        let mu = DMatrix::from_fn(p, h, |_, _| rng.random_range(-1.0..1.0));
        let var = DMatrix::from_fn(p, h, |_, _| rng.random_range(0.05..0.8));
        ((x, task, y), (hyp, z, mu, var))
    }

    /// Value and every gradient entry against the generic task_bound and its
    /// dual-number derivatives.
    #[test]
    fn gradient_matches_dual_numbers() {
        for seed in 0..3 {
            let ((x, task, y), (hyp, z, mu, var)) = problem(seed);
            let rows = TaskRows::new(&x, &task, &y, mu.nrows()).expect("rows");
            let (value, grad) = task_bound_and_gradient(&rows, &hyp, &z, &mu, &var).expect("fast");
            let want = task_bound(&x, &task, &y, &hyp, &z, &mu, &var).expect("generic");
            assert!(
                (value - want).abs() < 1e-10 * want.abs(),
                "{value} vs {want}"
            );
            let dual = |m: &DMatrix<f64>| m.map(Dual64::from);
            let (xd, yd) = (dual(&x), dual(&y));
            let check = |what: &str,
                         base: &DMatrix<f64>,
                         got: &DMatrix<f64>,
                         f: &dyn Fn(DMatrix<Dual64>) -> Dual64| {
                for i in 0..base.len() {
                    let mut b = dual(base);
                    b[i].eps = 1.0;
                    let d = f(b).eps;
                    assert!(
                        (got[i] - d).abs() < 1e-8 * (1.0 + d.abs()),
                        "{what}[{i}]: {} vs {d} (seed {seed})",
                        got[i]
                    );
                }
            };
            let b = |h: &DMatrix<Dual64>,
                     zz: &DMatrix<Dual64>,
                     m: &DMatrix<Dual64>,
                     v: &DMatrix<Dual64>| {
                task_bound(&xd, &task, &yd, h, zz, m, v).expect("dual")
            };
            check("log_hyp", &hyp, &grad.log_hyp, &|h| {
                b(&h, &dual(&z), &dual(&mu), &dual(&var))
            });
            check("induce", &z, &grad.induce, &|zz| {
                b(&dual(&hyp), &zz, &dual(&mu), &dual(&var))
            });
            check("mu", &mu, &grad.mu, &|m| {
                b(&dual(&hyp), &dual(&z), &m, &dual(&var))
            });
            check("var", &var, &grad.var, &|v| {
                b(&dual(&hyp), &dual(&z), &dual(&mu), &v)
            });
        }
    }

    /// Latent tasks in the near-linear regime (the known coordinates' length-scales
    /// hundreds of times their spread, σ_f² = 70 and 230, σ_n² = 1.4e-3: where
    /// meta-RL seed 7's training went) with beliefs of variance 1e-16: the bound is
    /// the exact-input bound at the inputs [x, μ_p] minus the KL terms, to 1e-9, in
    /// the closed-form path and the generic one. (The variance moves it linearly,
    /// by 4e-7 at 1e-14 and 4e-5 at 1e-12, here: far less.)
    #[test]
    fn near_linear_tasks_of_tiny_variance_have_the_exact_input_bound() {
        let mut rng = StdRng::seed_from_u64(23);
        let (n, d, e, m, p, h) = (600, 4, 2, 80, 3, 2);
        let x = DMatrix::from_fn(n, d, |_, _| rng.random_range(-2.0..2.0));
        let task: Vec<usize> = (0..n).map(|i| i % p).collect();
        let y = DMatrix::from_fn(n, e, |i, a| {
            (0..d)
                .map(|k| (k as f64 - 1.5 + a as f64) * x[(i, k)])
                .sum::<f64>()
                + 0.5 * task[i] as f64
                + 0.03 * rng.random_range(-1.0..1.0)
        });
        let hyp = DMatrix::from_fn(d + h + 2, e, |k, a| match k {
            k if k < d => rng.random_range(5.0..6.0),
            k if k < d + h => rng.random_range(0.0..0.5),
            k if k == d + h => 2.13 + 0.6 * a as f64,
            _ => -3.29,
        });
        let mu = DMatrix::from_fn(p, h, |_, _| rng.random_range(-1.0..1.0));
        let var = DMatrix::from_element(p, h, 1e-16);
        let (mean, _) =
            crate::models::latent_tasks::task_inputs(&x, &task, &mu, &var).expect("task inputs");
        let z = DMatrix::from_fn(m, d + h, |i, k| mean[(7 * i, k)]);
        let rows = TaskRows::new(&x, &task, &y, p).expect("rows");
        let kl = crate::models::latent_tasks::kl_to_standard_normal(&mu, &var).expect("kl");
        let exact = crate::models::svgp_bound::collapsed_bound(
            crate::models::svgp_bound::Inputs::Points(&mean),
            &y,
            &hyp,
            &z,
            FITC_RIDGE,
        )
        .expect("exact-input bound")
            - kl;
        let (fast, _) = task_bound_and_gradient(&rows, &hyp, &z, &mu, &var).expect("fast");
        let generic = task_bound(&x, &task, &y, &hyp, &z, &mu, &var).expect("generic");
        for (what, got) in [("closed form", fast), ("generic", generic)] {
            assert!(
                (got - exact).abs() <= 1e-9 * exact.abs(),
                "{what}: {got} against the exact inputs' {exact}"
            );
        }
    }

    /// Training raises the bound from its start and recovers task structure: tasks
    /// with the same offset end up with latent means closer than tasks with
    /// different offsets.
    #[test]
    fn training_separates_the_tasks() {
        let mut rng = StdRng::seed_from_u64(4);
        let (n, p) = (90, 3);
        let x = DMatrix::<f64>::from_fn(n, 1, |_, _| rng.random_range(-2.0..2.0));
        let task: Vec<usize> = (0..n).map(|i| i % p).collect();
        let offset = [-0.8, 0.8, -0.8];
        let y = DMatrix::from_fn(n, 1, |i, _| {
            x[(i, 0)].sin() + offset[task[i]] + 0.02 * rng.random_range(-1.0..1.0)
        });
        let options = LatentTaskOptions {
            latent_dim: 1,
            inducing: 15,
            seed: 3,
            ..Default::default()
        };
        let fit = train_latent_tasks(&x, &task, &y, p, &options).expect("train");
        let gap = |a: usize, b: usize| (fit.mu[(a, 0)] - fit.mu[(b, 0)]).abs();
        assert!(gap(0, 2) < 0.2 * gap(0, 1), "{}", fit.mu);
        // The model predicts each task from its latent.
        for (t, shift) in offset.iter().enumerate() {
            let input = nalgebra::dvector![0.5, fit.mu[(t, 0)]];
            let (mean, _) = fit.model.predict(&input).expect("predict");
            assert!(
                (mean[0] - 0.5f64.sin() - shift).abs() < 0.1,
                "task {t}: {}",
                mean[0]
            );
        }
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let ((x, task, y), (hyp, z, mu, var)) = problem(0);
        let rows = TaskRows::new(&x, &task, &y, mu.nrows()).expect("rows");
        assert!(task_bound_and_gradient(&rows, &hyp, &z, &mu, &var.map(|v| -v)).is_err());
        assert!(
            task_bound_and_gradient(&rows, &hyp.rows(0, 3).into_owned(), &z, &mu, &var).is_err()
        );
        assert!(TaskRows::new(&x, &task, &y, 2).is_err());
        let options = LatentTaskOptions {
            inducing: 1000,
            ..Default::default()
        };
        assert!(train_latent_tasks(&x, &task, &y, 3, &options).is_err());
    }
}
