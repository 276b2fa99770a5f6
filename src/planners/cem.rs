//! The cross-entropy method as PETS uses it (Chua et al. 2018; Botev et al. 2013).

use super::{ActionBox, BatchCost, PlanOutcome, Planner, checked_costs};
use crate::error::{Error, Result};
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Settings of [`Cem`]; the defaults are PETS's cart-pole settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CemConfig {
    /// Candidates per iteration (default 400).
    pub population: usize,
    /// The cheapest candidates the distribution is refitted to (default 40).
    pub elites: usize,
    /// Iterations per re-plan (default 5).
    pub iterations: usize,
    /// The weight α of the old distribution in each refit, mean ← α·mean + (1 − α)·
    /// elite mean, likewise the variance (default 0.1).
    pub smoothing: f64,
    /// The standard deviation a re-plan starts from, as a fraction of the box's
    /// width (default 0.25: PETS's variance (upper − lower)²/16).
    pub initial_std: f64,
    /// Stop early when every standard deviation is below this fraction of the box's
    /// width (default 1e-3).
    pub min_std: f64,
}

impl Default for CemConfig {
    fn default() -> Self {
        CemConfig {
            population: 400,
            elites: 40,
            iterations: 5,
            smoothing: 0.1,
            initial_std: 0.25,
            min_std: 1e-3,
        }
    }
}

/// CEM over action sequences: a diagonal Gaussian over the sequence, sampled with
/// its spread capped so that ±2σ stays inside the box (PETS's constrained variance),
/// clipped to the box, and refitted to the elites every iteration with smoothing.
/// The re-plan's answer is the cheapest candidate evaluated; the mean, shifted by
/// one step, is the next re-plan's warm start, its variance reset.
#[derive(Debug, Clone, PartialEq)]
pub struct Cem {
    space: ActionBox,
    config: CemConfig,
    mean: Vec<f64>,
}

impl Cem {
    /// CEM in `space`, starting from the box's centre.
    pub fn new(space: ActionBox, config: CemConfig) -> Result<Self> {
        if config.population == 0 || config.elites == 0 || config.elites > config.population {
            return Err(Error::invalid(
                "CEM",
                format!(
                    "needs 1 ≤ elites ≤ population, got {} elites of {}",
                    config.elites, config.population
                ),
            ));
        }
        if config.iterations == 0 {
            return Err(Error::invalid("CEM", "needs at least one iteration"));
        }
        if !(0.0..1.0).contains(&config.smoothing) {
            return Err(Error::invalid(
                "CEM",
                format!("smoothing must be in [0, 1), got {}", config.smoothing),
            ));
        }
        if !(config.initial_std > 0.0 && config.initial_std.is_finite()) {
            return Err(Error::invalid(
                "CEM",
                format!("initial_std must be > 0, got {}", config.initial_std),
            ));
        }
        Ok(Cem {
            mean: space.centre(),
            space,
            config,
        })
    }

    /// The mean the next re-plan starts from.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Replaces the warm start (e.g. a sequence from elsewhere), checked against the
    /// box and clipped into it.
    pub fn set_mean(&mut self, mean: &[f64]) -> Result<()> {
        self.space.check("CEM mean", mean)?;
        self.mean = mean
            .iter()
            .enumerate()
            .map(|(i, v)| self.space.clip_at(i, *v))
            .collect();
        Ok(())
    }
}

impl Planner for Cem {
    fn plan(&mut self, cost: &dyn BatchCost, rng: &mut StdRng) -> Result<PlanOutcome> {
        let (s, c) = (&self.space, &self.config);
        let n = s.len();
        let mut mean = self.mean.clone();
        let mut var: Vec<f64> = (0..n)
            .map(|i| (c.initial_std * s.width_at(i)).powi(2))
            .collect();
        let mut best: Option<(f64, Vec<f64>)> = None;
        let mut evaluations = 0;
        for _ in 0..c.iterations {
            // The spread at each entry, capped so that mean ± 2σ stays in the box.
            let std: Vec<f64> = (0..n)
                .map(|i| {
                    let room = (mean[i] - s.lower_at(i)).min(s.upper_at(i) - mean[i]) / 2.0;
                    var[i].min(room * room).max(0.0).sqrt()
                })
                .collect();
            let candidates: Vec<Vec<f64>> = (0..c.population)
                .map(|_| {
                    (0..n)
                        .map(|i| {
                            let z: f64 = StandardNormal.sample(rng);
                            s.clip_at(i, mean[i] + std[i] * z)
                        })
                        .collect()
                })
                .collect();
            let costs = checked_costs(cost, &candidates)?;
            evaluations += candidates.len();
            let mut order: Vec<usize> = (0..costs.len()).collect();
            order.sort_by(|a, b| costs[*a].total_cmp(&costs[*b]));
            let elites = &order[..c.elites];
            if best.as_ref().is_none_or(|(b, _)| costs[elites[0]] < *b) {
                best = Some((costs[elites[0]], candidates[elites[0]].clone()));
            }
            let k = elites.len() as f64;
            for i in 0..n {
                let m = elites.iter().map(|&e| candidates[e][i]).sum::<f64>() / k;
                let v = elites
                    .iter()
                    .map(|&e| (candidates[e][i] - m).powi(2))
                    .sum::<f64>()
                    / k;
                mean[i] = c.smoothing * mean[i] + (1.0 - c.smoothing) * m;
                var[i] = c.smoothing * var[i] + (1.0 - c.smoothing) * v;
            }
            if (0..n).all(|i| var[i].sqrt() < c.min_std * s.width_at(i)) {
                break;
            }
        }
        self.mean = mean;
        let (cost, actions) = best.ok_or_else(|| Error::invalid("CEM", "no iteration ran"))?;
        Ok(PlanOutcome {
            actions,
            cost,
            evaluations,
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
