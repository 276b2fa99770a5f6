//! Model-predictive path-integral control (Williams, Aldrich & Theodorou 2017).

use super::{ActionBox, BatchCost, PlanOutcome, Planner, checked_costs};
use crate::error::{Error, Result};
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Settings of [`Mppi`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MppiConfig {
    /// Perturbed sequences per iteration, K (default 400).
    pub samples: usize,
    /// The temperature λ of the weights exp(−(S_k − min S)/λ), in cost units
    /// (default 1).
    pub temperature: f64,
    /// The perturbations' standard deviation per action, as a fraction of the box's
    /// width (default 0.25; Σ is diagonal and the same at every step).
    pub noise_std: f64,
    /// Updates per re-plan (default 1, as in the paper's controller; more refine the
    /// mean on one re-plan).
    pub iterations: usize,
}

impl Default for MppiConfig {
    fn default() -> Self {
        MppiConfig {
            samples: 400,
            temperature: 1.0,
            noise_std: 0.25,
            iterations: 1,
        }
    }
}

/// MPPI over action sequences: K perturbations ε_k ~ N(0, Σ) of the mean sequence U
/// (clipped so that U + ε_k stays in the box), their costs S_k, and the
/// path-integral update U ← U + Σ_k w_k ε_k with w_k ∝ exp(−(S_k − min S)/λ)
/// ([`mppi_update`]). The re-plan's answer is the updated mean; shifted by one step
/// it is the next re-plan's warm start.
#[derive(Debug, Clone, PartialEq)]
pub struct Mppi {
    space: ActionBox,
    config: MppiConfig,
    mean: Vec<f64>,
}

impl Mppi {
    /// MPPI in `space`, starting from the box's centre.
    pub fn new(space: ActionBox, config: MppiConfig) -> Result<Self> {
        if config.samples == 0 || config.iterations == 0 {
            return Err(Error::invalid(
                "MPPI",
                "needs at least one sample and one iteration",
            ));
        }
        for (name, v) in [
            ("temperature", config.temperature),
            ("noise_std", config.noise_std),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(Error::invalid(
                    "MPPI",
                    format!("{name} must be > 0, got {v}"),
                ));
            }
        }
        Ok(Mppi {
            mean: space.centre(),
            space,
            config,
        })
    }

    /// The mean sequence U.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }
}

/// The path-integral update of `mean` from the perturbations ε_k and their costs
/// S_k at temperature λ: U + Σ_k w_k ε_k, w_k = exp(−(S_k − min S)/λ) / Σ_j
/// exp(−(S_j − min S)/λ) (the minimum subtracted for numerical range).
///
/// For U + ε ~ N(μ, σ²) and S(u) = (u − a)²/2, the update tends to the mean of the
/// density ∝ N(u; μ, σ²)·exp(−S(u)/λ), (μλ + aσ²)/(λ + σ²), as K grows.
pub fn mppi_update(
    mean: &[f64],
    perturbations: &[Vec<f64>],
    costs: &[f64],
    temperature: f64,
) -> Result<Vec<f64>> {
    if perturbations.len() != costs.len() || costs.is_empty() {
        return Err(Error::dims(
            "MPPI costs (one per perturbation, at least one)",
            perturbations.len().max(1),
            costs.len(),
        ));
    }
    if !(temperature > 0.0 && temperature.is_finite()) {
        return Err(Error::invalid(
            "MPPI",
            format!("the temperature must be > 0, got {temperature}"),
        ));
    }
    let lowest = costs.iter().copied().fold(f64::INFINITY, f64::min);
    let w: Vec<f64> = costs
        .iter()
        .map(|s| (-(s - lowest) / temperature).exp())
        .collect();
    let total: f64 = w.iter().sum();
    let mut out = mean.to_vec();
    for (eps, wk) in perturbations.iter().zip(&w) {
        if eps.len() != mean.len() {
            return Err(Error::dims("MPPI perturbation", mean.len(), eps.len()));
        }
        for (o, e) in out.iter_mut().zip(eps) {
            *o += wk / total * e;
        }
    }
    Ok(out)
}

impl Planner for Mppi {
    fn plan(&mut self, cost: &dyn BatchCost, rng: &mut StdRng) -> Result<PlanOutcome> {
        let (s, c) = (&self.space, &self.config);
        let n = s.len();
        let mut mean = self.mean.clone();
        let mut evaluations = 0;
        for _ in 0..c.iterations {
            let perturbations: Vec<Vec<f64>> = (0..c.samples)
                .map(|_| {
                    (0..n)
                        .map(|i| {
                            let z: f64 = StandardNormal.sample(rng);
                            s.clip_at(i, mean[i] + c.noise_std * s.width_at(i) * z) - mean[i]
                        })
                        .collect()
                })
                .collect();
            let candidates: Vec<Vec<f64>> = perturbations
                .iter()
                .map(|e| mean.iter().zip(e).map(|(m, d)| m + d).collect())
                .collect();
            let costs = checked_costs(cost, &candidates)?;
            evaluations += candidates.len();
            mean = mppi_update(&mean, &perturbations, &costs, c.temperature)?
                .into_iter()
                .enumerate()
                .map(|(i, v)| s.clip_at(i, v))
                .collect();
        }
        let final_cost = checked_costs(cost, std::slice::from_ref(&mean))?[0];
        self.mean = mean.clone();
        Ok(PlanOutcome {
            actions: mean,
            cost: final_cost,
            evaluations: evaluations + 1,
        })
    }

    fn shift(&mut self) {
        let s = &self.space;
        self.mean = s.shifted(&self.mean, |i| s.centre_at(i));
    }

    fn space(&self) -> &ActionBox {
        &self.space
    }
}
