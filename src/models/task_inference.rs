//! Online inference of a new task's latent belief q(h) = N(μ, diag v) under a trained
//! latent-task SVGP (ML-GP's adaptation step: the model is kept, only q(h) moves).
//!
//! With the model fixed, q(h) maximises the task's evidence lower bound
//! Σ_a Σ_i E_{q(h)} E_{q(f_a)}[log N(y_ia | f_a(x_i, h), σ_a²)] − KL(q(h) ‖ N(0, I)),
//! which for the SVGP's posterior summary (β_a = K⁻¹m_a, W_a = K⁻¹ − K⁻¹S_aK⁻¹) is
//!
//! −½ Σ_a [n log 2πσ_a² + σ_a⁻²(yᵀy − 2(Ψ₁ᵀy)ᵀβ_a + ⟨Ψ₂, β_aβ_aᵀ − W_a⟩ + nσ_fa²)] − KL,
//!
//! so it needs the same Ψ-statistics as training
//! ([`task_statistics`](super::task_statistics)), of which the known part — the
//! transitions' kernel values against Z — is computed once per update, and each L-BFGS
//! step only recomputes the latent part (O(M²H) per output). A test holds the value
//! and gradient to the generic [`svgp_elbo`](super::svgp_bound::svgp_elbo) over
//! [`task_inputs`](super::latent_tasks::task_inputs) and its dual-number derivatives.
//!
//! ```
//! use nalgebra::DMatrix;
//! use propel::models::latent_training::{LatentTaskOptions, train_latent_tasks};
//! use propel::models::task_inference::infer_task;
//! use propel::optim::MinimizeOptions;
//! let x = DMatrix::from_fn(40, 1, |i, _| (i % 20) as f64 / 5.0 - 2.0);
//! let task: Vec<usize> = (0..40).map(|i| i / 20).collect();
//! let y = DMatrix::from_fn(40, 1, |i, _| x[(i, 0)].sin() + if i < 20 { -0.5 } else { 0.5 });
//! let options = LatentTaskOptions { latent_dim: 1, inducing: 12, ..Default::default() };
//! let fit = train_latent_tasks(&x, &task, &y, 2, &options)?;
//! // Five transitions of the second task place the new belief near its latent.
//! let seen = x.rows(20, 5).into_owned();
//! let belief = infer_task(&fit.model, &seen, &y.rows(20, 5).into_owned(), None, &MinimizeOptions::default())?;
//! assert!((belief.mu[0] - fit.mu[(1, 0)]).abs() < (belief.mu[0] - fit.mu[(0, 0)]).abs());
//! # Ok::<(), propel::Error>(())
//! ```

use super::latent_tasks::kl_to_standard_normal;
use super::moment_matching::VarianceTerm;
use super::svgp::Svgp;
use super::task_statistics::{
    Beliefs, KnownPart, LatentPart, OutputKernel, PsiAdjoint, TaskGradient, TaskRows, psi_reverse,
    psi_statistics,
};
use crate::error::{Error, Result};
use crate::optim::{MinimizeOptions, Objective, minimize};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

const LOG_2PI: f64 = 1.837_877_066_409_345_5;

/// A task belief q(h) = N(μ, diag v) and how its inference went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskBelief {
    /// The latent mean μ (H).
    pub mu: DVector<f64>,
    /// The latent variances v (H).
    pub var: DVector<f64>,
    /// The task's evidence lower bound at the belief (up to the model's constant
    /// KL(q(u) ‖ p(u)) = KL(q(v) ‖ N(0, I))).
    pub elbo: f64,
    /// L-BFGS iterations (0 without transitions: the prior).
    pub iterations: u64,
}

impl TaskBelief {
    /// q(h) as a [`Gaussian`](crate::belief::Gaussian) (an error for variances
    /// that are not finite and non-negative).
    pub fn gaussian(&self) -> Result<crate::belief::Gaussian> {
        crate::belief::Gaussian::new(self.mu.clone(), DMatrix::from_diagonal(&self.var))
    }

    /// The prior N(0, I) over H latent coordinates: the belief before any transition.
    pub fn prior(h: usize) -> Self {
        TaskBelief {
            mu: DVector::zeros(h),
            var: DVector::from_element(h, 1.0),
            elbo: 0.0,
            iterations: 0,
        }
    }
}

/// What each output contributes for a fixed model: its kernel, the known part over
/// the task's transitions, β and W, σ² and Σy².
struct OutputTerm {
    kernel: OutputKernel,
    known: KnownPart,
    beta: DVector<f64>,
    w: DMatrix<f64>,
    sn2: f64,
    yy: f64,
}

/// The negative task ELBO over θ = [μ; log v].
struct TaskObjective<'a> {
    rows: &'a TaskRows,
    z: &'a DMatrix<f64>,
    terms: Vec<OutputTerm>,
}

impl TaskObjective<'_> {
    fn split(&self, p: &[f64]) -> (DMatrix<f64>, DMatrix<f64>) {
        let h = p.len() / 2;
        (
            DMatrix::from_row_slice(1, h, &p[..h]),
            DMatrix::from_row_slice(1, h, &p[h..]).map(f64::exp),
        )
    }

    /// The ELBO at (μ, v) and its gradient with respect to μ and v.
    fn elbo(
        &self,
        mu: &DMatrix<f64>,
        var: &DMatrix<f64>,
    ) -> Result<(f64, DMatrix<f64>, DMatrix<f64>)> {
        let n = self.rows.len() as f64;
        let d = self.rows.known_dim();
        let (m, dh) = self.z.shape();
        let h = mu.ncols();
        let q = Beliefs { mu, var };
        let mut value = -kl_to_standard_normal(mu, var)?;
        let mut grad = TaskGradient::zeros(dh, m, 1, h);
        grad.mu -= mu;
        grad.var += var.map(|v| 0.5 * (1.0 / v - 1.0));
        for t in &self.terms {
            let latent = LatentPart::new(q, &t.kernel, self.z, d);
            let (psi1y, psi2) = psi_statistics(&t.known, &latent, &t.kernel);
            let bb = &t.beta * t.beta.transpose() - &t.w;
            let inner = t.yy - 2.0 * psi1y.dot(&t.beta) + psi2.dot(&bb) + n * t.kernel.sf2;
            value -= 0.5 * (n * (LOG_2PI + t.sn2.ln()) + inner / t.sn2);
            let bar = PsiAdjoint {
                psi1y: &(&t.beta / t.sn2),
                psi2: &(bb * (-0.5 / t.sn2)),
            };
            psi_reverse(
                self.rows, &t.known, &latent, &t.kernel, q, self.z, bar, false, &mut grad,
            )?;
        }
        Ok((value, grad.mu, grad.var))
    }
}

impl Objective for TaskObjective<'_> {
    fn value_and_gradient(&self, p: &[f64]) -> Result<(f64, Vec<f64>)> {
        let (mu, var) = self.split(p);
        let (value, g_mu, g_var) = self.elbo(&mu, &var)?;
        let mut grad: Vec<f64> = g_mu.iter().map(|g| -g).collect();
        grad.extend(g_var.iter().zip(var.iter()).map(|(g, v)| -g * v));
        Ok((-value, grad))
    }
}

fn task_objective<'a>(model: &'a Svgp, rows: &'a TaskRows) -> Result<TaskObjective<'a>> {
    let data = model.data();
    let summary = model.summary();
    let VarianceTerm::Model(w) = &summary.variance else {
        return Err(Error::invalid(
            "task inference",
            "the SVGP's posterior has no variance term",
        ));
    };
    let sn_row = data.log_hyp.nrows() - 1;
    let terms = (0..rows.outputs())
        .map(|a| {
            let kernel = OutputKernel::new(&data.log_hyp, a);
            OutputTerm {
                known: KnownPart::new(rows, &kernel, &data.induce, a),
                kernel,
                beta: summary.beta[a].clone(),
                w: w[a].clone(),
                sn2: (2.0 * data.log_hyp[(sn_row, a)]).exp(),
                yy: rows.yy(a),
            }
        })
        .collect();
    Ok(TaskObjective {
        rows,
        z: &data.induce,
        terms,
    })
}

/// The task's belief q(h) after the transitions with known inputs `x` (n×D: the
/// model's inputs without the H latent coordinates, which come last) and targets `y`
/// (n×E), started from `start` (the previous belief; the prior when `None`). Without
/// transitions it returns the start.
pub fn infer_task(
    model: &Svgp,
    x: &DMatrix<f64>,
    y: &DMatrix<f64>,
    start: Option<&TaskBelief>,
    options: &MinimizeOptions,
) -> Result<TaskBelief> {
    let data = model.data();
    let dh = data.induce.ncols();
    if x.ncols() >= dh {
        return Err(Error::dims(
            "known inputs of a latent-task model (fewer columns than its inputs)",
            dh.saturating_sub(1),
            x.ncols(),
        ));
    }
    if y.ncols() != data.v_mean.ncols() {
        return Err(Error::dims(
            "task targets (columns = E)",
            data.v_mean.ncols(),
            y.ncols(),
        ));
    }
    let h = dh - x.ncols();
    let prior = TaskBelief::prior(h);
    let start = start.unwrap_or(&prior);
    if start.mu.len() != h || start.var.len() != h {
        return Err(Error::dims(
            "start belief (H means and variances)",
            h,
            start.mu.len(),
        ));
    }
    if let Some(v) = start.var.iter().find(|v| !(**v > 0.0 && v.is_finite())) {
        return Err(Error::invalid(
            "start belief variances",
            format!("must be positive, got {v}"),
        ));
    }
    if x.nrows() == 0 {
        return Ok(start.clone());
    }
    let rows = TaskRows::new(x, &vec![0; x.nrows()], y, 1)?;
    let objective = task_objective(model, &rows)?;
    let mut p0: Vec<f64> = start.mu.iter().copied().collect();
    p0.extend(start.var.iter().map(|v| v.ln()));
    let min = minimize(&objective, p0, options)?;
    let (mu, var) = objective.split(&min.x);
    Ok(TaskBelief {
        mu: DVector::from_iterator(h, mu.iter().copied()),
        var: DVector::from_iterator(h, var.iter().copied()),
        elbo: -min.value,
        iterations: min.iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::latent_tasks::task_inputs;
    use crate::models::svgp_bound::{Inputs, svgp_elbo};
    use num_dual::Dual64;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    /// A random SVGP over two known and two latent coordinates, and a task's data.
    fn setup(seed: u64) -> (Svgp, DMatrix<f64>, DMatrix<f64>) {
        let mut rng = StdRng::seed_from_u64(seed);
        let (n, d, h, e, m) = (15, 2, 2, 2, 6);
        let hyp = DMatrix::from_fn(d + h + 2, e, |k, _| match k {
            k if k < d + h => rng.random_range(-0.3..0.5),
            k if k == d + h => rng.random_range(-0.3..0.3),
            _ => rng.random_range(-2.5..-1.5),
        });
        let z = DMatrix::from_fn(m, d + h, |_, _| rng.random_range(-1.5..1.5));
        let v_mean = DMatrix::from_fn(m, e, |_, _| rng.random_range(-1.0..1.0));
        let v_sqrt = (0..e)
            .map(|_| {
                DMatrix::from_fn(m, m, |i, j| match i.cmp(&j) {
                    std::cmp::Ordering::Less => 0.0,
                    std::cmp::Ordering::Equal => rng.random_range(0.05..0.4),
                    _ => rng.random_range(-0.1..0.1),
                })
            })
            .collect();
        let model = Svgp::new(hyp, z, v_mean, v_sqrt).expect("svgp");
        let x = DMatrix::<f64>::from_fn(n, d, |_, _| rng.random_range(-2.0..2.0));
        let y = DMatrix::from_fn(n, e, |i, a| {
            (x[(i, a)]).sin() + 0.1 * rng.random_range(-1.0..1.0)
        });
        (model, x, y)
    }

    /// The fast ELBO's differences between beliefs and its gradient in μ and v equal
    /// the generic svgp_elbo − KL(q(h)) and its dual-number derivatives.
    #[test]
    fn elbo_and_gradient_match_the_generic_bound() {
        for seed in 0..3 {
            let (model, x, y) = setup(seed);
            let rows = TaskRows::new(&x, &vec![0; x.nrows()], &y, 1).expect("rows");
            let objective = task_objective(&model, &rows).expect("objective");
            let data = model.data();
            let generic = |mu: &DMatrix<Dual64>, var: &DMatrix<Dual64>| {
                let dual = |m: &DMatrix<f64>| m.map(Dual64::from);
                let task = vec![0; x.nrows()];
                let (mean, variance) = task_inputs(&dual(&x), &task, mu, var).expect("inputs");
                let v_sqrt: Vec<_> = data.v_sqrt.iter().map(dual).collect();
                svgp_elbo(
                    Inputs::Gaussian {
                        mean: &mean,
                        var: &variance,
                    },
                    &dual(&y),
                    &dual(&data.log_hyp),
                    &dual(&data.induce),
                    &dual(&data.v_mean),
                    &v_sqrt,
                    data.ridge,
                )
                .expect("elbo")
                    - kl_to_standard_normal(mu, var).expect("kl")
            };
            let points = [
                (
                    DMatrix::from_row_slice(1, 2, &[0.3, -0.2]),
                    DMatrix::from_row_slice(1, 2, &[0.2, 0.5]),
                ),
                (
                    DMatrix::from_row_slice(1, 2, &[-0.7, 0.9]),
                    DMatrix::from_row_slice(1, 2, &[0.05, 1.2]),
                ),
            ];
            let mut values = Vec::new();
            for (mu, var) in &points {
                let (value, g_mu, g_var) = objective.elbo(mu, var).expect("fast");
                let dual = |m: &DMatrix<f64>| m.map(Dual64::from);
                values.push((value, generic(&dual(mu), &dual(var)).re));
                for k in 0..2 {
                    let mut md = dual(mu);
                    md[k].eps = 1.0;
                    let want = generic(&md, &dual(var)).eps;
                    assert!(
                        (g_mu[k] - want).abs() < 1e-8 * (1.0 + want.abs()),
                        "μ[{k}]: {} vs {want}",
                        g_mu[k]
                    );
                    let mut vd = dual(var);
                    vd[k].eps = 1.0;
                    let want = generic(&dual(mu), &vd).eps;
                    assert!(
                        (g_var[k] - want).abs() < 1e-8 * (1.0 + want.abs()),
                        "v[{k}]: {} vs {want}",
                        g_var[k]
                    );
                }
            }
            let (fast, slow) = (values[0].0 - values[1].0, values[0].1 - values[1].1);
            assert!(
                (fast - slow).abs() < 1e-9 * (1.0 + slow.abs()),
                "{fast} vs {slow}"
            );
        }
    }

    /// The inferred belief is a stationary point, and no transitions leave the start.
    #[test]
    fn inference_reaches_a_stationary_belief() {
        let (model, x, y) = setup(5);
        let belief = infer_task(&model, &x, &y, None, &MinimizeOptions::default()).expect("infer");
        let rows = TaskRows::new(&x, &vec![0; x.nrows()], &y, 1).expect("rows");
        let objective = task_objective(&model, &rows).expect("objective");
        let mut p: Vec<f64> = belief.mu.iter().copied().collect();
        p.extend(belief.var.iter().map(|v| v.ln()));
        let (_, grad) = objective.value_and_gradient(&p).expect("gradient");
        assert!(grad.iter().all(|g| g.abs() < 1e-4), "{grad:?}");
        assert!(
            -belief.elbo
                <= objective
                    .value_and_gradient(&[0.0, 0.0, 0.0, 0.0])
                    .expect("prior")
                    .0
        );
        let empty = DMatrix::zeros(0, 2);
        let none = infer_task(
            &model,
            &empty,
            &DMatrix::zeros(0, 2),
            None,
            &MinimizeOptions::default(),
        )
        .expect("prior");
        assert_eq!(none, TaskBelief::prior(2));
        assert!(
            infer_task(
                &model,
                &DMatrix::zeros(3, 4),
                &DMatrix::zeros(3, 2),
                None,
                &MinimizeOptions::default()
            )
            .is_err()
        );
    }
}
