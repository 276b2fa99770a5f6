//! Maximising an acquisition function over the unit cube: many cheap candidates,
//! then L-BFGS from the best of them.
//!
//! L-BFGS here is unconstrained, so it runs in coordinates z with
//! u = (1 − cos πz)/2: every z is inside the cube, the faces are reached (acquisition
//! optima often lie on them), and the map is smooth.

use crate::error::{Error, Result};
use crate::optim::{MinimizeOptions, Objective, minimize};
use rand::{Rng, RngExt};
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// How an acquisition function is maximised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AcquisitionSearch {
    /// Uniformly random candidate points evaluated first (default 512).
    pub random_candidates: usize,
    /// Candidates drawn around each given point, the incumbent (default 64) …
    pub local_candidates: usize,
    /// … with this standard deviation in unit-cube coordinates (default 0.05).
    pub local_spread: f64,
    /// L-BFGS runs, from the best distinct candidates (default 6).
    pub starts: usize,
    /// The settings of each run (default 100 iterations, cost tolerance 1e-9).
    pub optimizer: MinimizeOptions,
}

impl Default for AcquisitionSearch {
    fn default() -> Self {
        AcquisitionSearch {
            random_candidates: 512,
            local_candidates: 64,
            local_spread: 0.05,
            starts: 6,
            optimizer: MinimizeOptions {
                max_iterations: 100,
                tolerance_cost: 1e-9,
                tolerance_grad: 1e-9,
                ..MinimizeOptions::default()
            },
        }
    }
}

/// Where a maximisation ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Maximum {
    /// The best unit-cube point found.
    pub u: Vec<f64>,
    /// The acquisition there.
    pub value: f64,
    /// L-BFGS iterations over all runs.
    pub iterations: u64,
}

/// −a(u(z)) and its gradient in z.
struct InCube<'f, F> {
    f: &'f F,
}

fn to_cube(z: &[f64]) -> Vec<f64> {
    z.iter().map(|z| 0.5 * (1.0 - (PI * z).cos())).collect()
}

fn from_cube(u: &[f64]) -> Vec<f64> {
    // Strictly inside, where du/dz ≠ 0, so that a start on a face can leave it.
    u.iter()
        .map(|u| (1.0 - 2.0 * u.clamp(1e-6, 1.0 - 1e-6)).acos() / PI)
        .collect()
}

impl<F: Fn(&[f64]) -> Result<(f64, Vec<f64>)>> Objective for InCube<'_, F> {
    fn value_and_gradient(&self, z: &[f64]) -> Result<(f64, Vec<f64>)> {
        let (a, g) = (self.f)(&to_cube(z))?;
        let dz = z
            .iter()
            .zip(g)
            .map(|(z, g)| -g * 0.5 * PI * (PI * z).sin())
            .collect();
        Ok((-a, dz))
    }
}

/// Maximises `f` (value and gradient at a unit-cube point) over [0, 1]^`dim`: the
/// random candidates and those around each point of `around` are evaluated, and
/// L-BFGS starts from the best `starts` distinct ones, in parallel.
pub fn maximise<F, R>(
    f: &F,
    dim: usize,
    around: &[Vec<f64>],
    search: &AcquisitionSearch,
    rng: &mut R,
) -> Result<Maximum>
where
    F: Fn(&[f64]) -> Result<(f64, Vec<f64>)> + Sync,
    R: Rng + ?Sized,
{
    if dim == 0 || search.starts == 0 || search.random_candidates + around.len() == 0 {
        return Err(Error::invalid(
            "acquisition search",
            "needs a dimension, a start and a candidate",
        ));
    }
    if !(search.local_spread.is_finite() && search.local_spread > 0.0) {
        return Err(Error::invalid(
            "acquisition search",
            format!("local spread must be positive, got {}", search.local_spread),
        ));
    }
    let mut candidates: Vec<Vec<f64>> = (0..search.random_candidates)
        .map(|_| (0..dim).map(|_| rng.random::<f64>()).collect())
        .collect();
    let spread = Normal::new(0.0, search.local_spread)
        .map_err(|e| Error::invalid("acquisition search", e.to_string()))?;
    for centre in around {
        if centre.len() != dim {
            return Err(Error::dims("acquisition search centre", dim, centre.len()));
        }
        candidates.push(centre.clone());
        for _ in 0..search.local_candidates {
            candidates.push(
                centre
                    .iter()
                    .map(|c| (c + spread.sample(rng)).clamp(0.0, 1.0))
                    .collect(),
            );
        }
    }
    let mut scored: Vec<(f64, Vec<f64>)> = candidates
        .into_par_iter()
        .filter_map(|u: Vec<f64>| {
            let (a, _) = f(&u).ok()?;
            a.is_finite().then_some((a, u))
        })
        .collect();
    if scored.is_empty() {
        return Err(Error::invalid(
            "acquisition search",
            "the acquisition is not finite at any candidate",
        ));
    }
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut starts: Vec<Vec<f64>> = Vec::with_capacity(search.starts);
    for (_, u) in &scored {
        if starts.len() == search.starts {
            break;
        }
        if starts.iter().all(|s| s != u) {
            starts.push(u.clone());
        }
    }
    let objective = InCube { f };
    let runs: Vec<Result<(Vec<f64>, f64, u64)>> = starts
        .par_iter()
        .map(|u| {
            let m = minimize(&objective, from_cube(u), &search.optimizer)?;
            Ok((to_cube(&m.x), -m.value, m.iterations))
        })
        .collect();
    let (best_value, best_u) = scored.swap_remove(0);
    let mut best = Maximum {
        u: best_u,
        value: best_value,
        iterations: 0,
    };
    for run in runs {
        let (u, value, iterations) = run?;
        best.iterations += iterations;
        if value > best.value {
            best.u = u;
            best.value = value;
        }
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn finds_an_interior_maximum_and_one_on_a_face() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let bump = |u: &[f64]| {
            let (a, b) = (u[0] - 0.3, u[1] - 0.8);
            Ok((-(a * a + 4.0 * b * b), vec![-2.0 * a, -8.0 * b]))
        };
        let m = maximise(&bump, 2, &[], &AcquisitionSearch::default(), &mut rng).unwrap();
        assert!(
            (m.u[0] - 0.3).abs() < 1e-5 && (m.u[1] - 0.8).abs() < 1e-5,
            "{m:?}"
        );
        // increasing in u₀: the maximum is on the face u₀ = 1
        let slope = |u: &[f64]| Ok((u[0] - (u[1] - 0.5).powi(2), vec![1.0, -2.0 * (u[1] - 0.5)]));
        let m = maximise(
            &slope,
            2,
            &[vec![0.2, 0.2]],
            &AcquisitionSearch::default(),
            &mut rng,
        )
        .unwrap();
        assert!(m.u[0] > 1.0 - 1e-9 && (m.u[1] - 0.5).abs() < 1e-5, "{m:?}");
    }

    #[test]
    fn bad_settings_are_errors() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let flat = |_: &[f64]| Ok((0.0, vec![0.0]));
        let none = AcquisitionSearch {
            starts: 0,
            ..AcquisitionSearch::default()
        };
        assert!(maximise(&flat, 1, &[], &none, &mut rng).is_err());
        assert!(
            maximise(
                &flat,
                1,
                &[vec![0.5, 0.5]],
                &AcquisitionSearch::default(),
                &mut rng
            )
            .is_err()
        );
    }
}
