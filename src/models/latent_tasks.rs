//! Latent task inputs of a model learnt across a family of related systems (ML-GP:
//! Sæmundsson, Hofmann & Deisenroth 2018): every training transition belongs to a task
//! p, and the model's input is [x, h_p] with a latent task variable
//! h_p ~ q(h_p) = N(μ_p, diag σ_p²) under the prior N(0, I).
//!
//! [`task_inputs`] lays out the Gaussian training inputs that the sparse variational
//! GP's bounds take ([`Inputs::Gaussian`]: the known coordinates with variance 0, the
//! task's latent coordinates with q(h_p)'s), and [`task_bound`] is the objective of
//! training: the collapsed bound with the Ψ-statistics minus Σ_p KL(q(h_p) ‖ N(0, I)).
//! Everything is generic over the scalar, so dual numbers give its gradient.
//!
//! ```
//! use nalgebra::{DMatrix, dmatrix};
//! use propel::models::latent_tasks::{kl_to_standard_normal, task_bound};
//! // Two tasks, y = sin(x) ± 1, one latent coordinate.
//! let x = DMatrix::from_fn(20, 1, |i, _| (i % 10) as f64 / 3.0 - 1.5);
//! let task: Vec<usize> = (0..20).map(|i| i / 10).collect();
//! let y = DMatrix::from_fn(20, 1, |i, _| x[(i, 0)].sin() + if i < 10 { -1.0 } else { 1.0 });
//! let hyp = DMatrix::from_column_slice(4, 1, &[0.0, 0.0, 0.0, (0.05f64).ln()]);
//! let z = DMatrix::from_fn(8, 2, |i, k| if k == 0 { i as f64 / 2.0 - 1.75 } else { (i % 2) as f64 - 0.5 });
//! let apart = task_bound(&x, &task, &y, &hyp, &z, &dmatrix![-1.0; 1.0], &dmatrix![0.01; 0.01])?;
//! let together = task_bound(&x, &task, &y, &hyp, &z, &dmatrix![0.0; 0.0], &dmatrix![0.01; 0.01])?;
//! assert!(apart > together); // telling the tasks apart explains the data better
//! assert_eq!(kl_to_standard_normal(&dmatrix![0.0], &dmatrix![1.0])?, 0.0);
//! # Ok::<(), propel::Error>(())
//! ```

use super::posterior::FITC_RIDGE;
use super::svgp_bound::{Inputs, collapsed_bound};
use crate::error::{Error, Result};
use crate::scalar::Scalar;
use nalgebra::DMatrix;

/// The Gaussian training inputs [x_i, h_task(i)]: means [x_i, μ_task(i)] and variances
/// [0, σ²_task(i)] (n×(D + H) each), for known inputs `x` (n×D), each row's task index
/// `task` (n) and q(h_p) = N(`mu` row p, diag `var` row p) (P×H each).
pub fn task_inputs<T: Scalar>(
    x: &DMatrix<T>,
    task: &[usize],
    mu: &DMatrix<T>,
    var: &DMatrix<T>,
) -> Result<(DMatrix<T>, DMatrix<T>)> {
    let (n, d) = x.shape();
    let (p, h) = mu.shape();
    if task.len() != n {
        return Err(Error::dims("task of every training row", n, task.len()));
    }
    if var.shape() != (p, h) {
        return Err(Error::dims(
            "latent task variances (P×H entries, as the means)",
            p * h,
            var.len(),
        ));
    }
    if let Some((i, &t)) = task.iter().enumerate().find(|(_, t)| **t >= p) {
        return Err(Error::invalid(
            "task of a training row",
            format!("row {i} belongs to task {t}, but there are {p} task beliefs"),
        ));
    }
    let mean = DMatrix::from_fn(n, d + h, |i, k| {
        if k < d {
            x[(i, k)]
        } else {
            mu[(task[i], k - d)]
        }
    });
    let variance = DMatrix::from_fn(n, d + h, |i, k| {
        if k < d {
            T::zero()
        } else {
            var[(task[i], k - d)]
        }
    });
    Ok((mean, variance))
}

/// Σ_p KL(N(μ_p, diag σ_p²) ‖ N(0, I)) = ½ Σ (σ² + μ² − 1 − log σ²) over every entry;
/// the variances must be positive.
pub fn kl_to_standard_normal<T: Scalar>(mu: &DMatrix<T>, var: &DMatrix<T>) -> Result<T> {
    if var.shape() != mu.shape() {
        return Err(Error::dims(
            "latent task variances (as the means)",
            mu.len(),
            var.len(),
        ));
    }
    if let Some(v) = var.iter().find(|v| v.re() <= 0.0 || v.re().is_nan()) {
        return Err(Error::invalid(
            "latent task variances",
            format!("must be positive, got {}", v.re()),
        ));
    }
    let mut kl = T::zero();
    for (m, v) in mu.iter().zip(var.iter()) {
        kl += *v + *m * *m - T::one() - v.ln();
    }
    Ok(kl * T::cst(0.5))
}

/// The training objective of a latent-task SVGP: Titsias & Lawrence's collapsed bound
/// over the task inputs ([`task_inputs`], [`collapsed_bound`]) minus the tasks' KL
/// terms ([`kl_to_standard_normal`]). `log_hyp` and the inducing inputs `induce` span
/// the D + H input coordinates.
pub fn task_bound<T: Scalar>(
    x: &DMatrix<T>,
    task: &[usize],
    targets: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    induce: &DMatrix<T>,
    mu: &DMatrix<T>,
    var: &DMatrix<T>,
) -> Result<T> {
    let kl = kl_to_standard_normal(mu, var)?;
    let (mean, variance) = task_inputs(x, task, mu, var)?;
    let inputs = Inputs::Gaussian {
        mean: &mean,
        var: &variance,
    };
    Ok(collapsed_bound(inputs, targets, log_hyp, induce, FITC_RIDGE)? - kl)
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::Dual64;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;

    /// The KL term against a Monte Carlo estimate of E_q[log q(h) − log p(h)].
    #[test]
    fn kl_matches_monte_carlo() {
        let mut rng = StdRng::seed_from_u64(4);
        let mu = DMatrix::from_fn(2, 2, |_, _| rng.random_range(-1.5..1.5));
        let var = DMatrix::from_fn(2, 2, |_, _| rng.random_range(0.05..2.0));
        let exact = kl_to_standard_normal(&mu, &var).expect("kl");
        let draws: Vec<f64> = (0..200_000)
            .map(|_| {
                let mut log_ratio = 0.0;
                for (m, v) in mu.iter().zip(var.iter()) {
                    let e: f64 = rng.sample(StandardNormal);
                    let h = m + v.sqrt() * e;
                    log_ratio += -0.5 * e * e - 0.5 * v.ln() + 0.5 * h * h;
                }
                log_ratio
            })
            .collect();
        let n = draws.len() as f64;
        let mean = draws.iter().sum::<f64>() / n;
        let sd = (draws.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        assert!(
            (mean - exact).abs() <= 4.0 * sd / n.sqrt(),
            "{mean} vs {exact}"
        );
    }

    /// The objective's dual-number derivatives with respect to every latent mean and
    /// variance and every hyper-parameter equal central finite differences: the
    /// gradient that training will follow flows through the Ψ-statistics.
    #[test]
    fn dual_gradient_matches_finite_differences() {
        let mut rng = StdRng::seed_from_u64(8);
        let (n, d, h, p) = (24, 2, 1, 3);
        let x: DMatrix<f64> = DMatrix::from_fn(n, d, |_, _| rng.random_range(-2.0..2.0));
        let task: Vec<usize> = (0..n).map(|i| i % p).collect();
        let y = DMatrix::from_fn(n, 1, |i, _| x[(i, 0)].sin() + 0.5 * task[i] as f64);
        let hyp = DMatrix::from_column_slice(d + h + 2, 1, &[0.2, 0.4, 0.0, 0.1, -2.0]);
        let z = DMatrix::from_fn(6, d + h, |_, _| rng.random_range(-2.0..2.0));
        let mu = DMatrix::from_fn(p, h, |_, _| rng.random_range(-1.0..1.0));
        let var = DMatrix::from_fn(p, h, |_, _| rng.random_range(0.05..0.5));
        let lift = |v: &DMatrix<f64>| v.map(Dual64::from_re);
        let bound = |hyp: &DMatrix<f64>, mu: &DMatrix<f64>, var: &DMatrix<f64>| {
            task_bound(&x, &task, &y, hyp, &z, mu, var).expect("bound")
        };
        let value = bound(&hyp, &mu, &var);
        // (which block, entry): 0 hyp, 1 μ, 2 σ².
        for (block, len) in [(0, hyp.len()), (1, mu.len()), (2, var.len())] {
            for k in 0..len {
                let (mut hd, mut md, mut vd) = (lift(&hyp), lift(&mu), lift(&var));
                let target = [&mut hd, &mut md, &mut vd];
                target.into_iter().nth(block).expect("block")[k] += Dual64::new(0.0, 1.0);
                let dual = task_bound(&lift(&x), &task, &lift(&y), &hd, &lift(&z), &md, &vd)
                    .expect("bound")
                    .eps;
                let step = 1e-5;
                let moved = |s: f64| {
                    let (mut hp, mut mp, mut vp) = (hyp.clone(), mu.clone(), var.clone());
                    [&mut hp, &mut mp, &mut vp]
                        .into_iter()
                        .nth(block)
                        .expect("block")[k] += s;
                    bound(&hp, &mp, &vp)
                };
                let fd = (moved(step) - moved(-step)) / (2.0 * step);
                assert!(
                    (dual - fd).abs() <= 1e-6 * (1.0 + fd.abs() + value.abs() * 1e-3),
                    "block {block} entry {k}: dual {dual} vs finite differences {fd}"
                );
            }
        }
    }

    #[test]
    fn bad_tasks_are_typed_errors() {
        let x = DMatrix::from_element(3, 1, 0.5);
        let mu = DMatrix::from_element(2, 1, 0.0);
        let var = DMatrix::from_element(2, 1, 0.1);
        assert!(matches!(
            task_inputs(&x, &[0, 1, 2], &mu, &var),
            Err(Error::InvalidArgument { .. })
        ));
        assert!(matches!(
            task_inputs(&x, &[0, 1], &mu, &var),
            Err(Error::DimensionMismatch { .. })
        ));
        let zero = DMatrix::from_element(2, 1, 0.0);
        assert!(matches!(
            kl_to_standard_normal(&mu, &zero),
            Err(Error::InvalidArgument { .. })
        ));
    }
}
