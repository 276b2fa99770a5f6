//! Random shooting: the best of uniformly random action sequences.

use super::{ActionBox, BatchCost, PlanOutcome, Planner, argmin, checked_costs};
use crate::error::{Error, Result};
use rand::RngExt;
use rand::rngs::StdRng;

/// Draws `samples` sequences uniformly in the box, one population, and keeps the
/// cheapest (Nagabandi et al. 2018). Nothing carries over between re-plans.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomShooting {
    space: ActionBox,
    samples: usize,
}

impl RandomShooting {
    /// Random shooting with `samples` ≥ 1 candidates per re-plan.
    pub fn new(space: ActionBox, samples: usize) -> Result<Self> {
        if samples == 0 {
            return Err(Error::invalid(
                "random shooting",
                "needs at least one sample",
            ));
        }
        Ok(RandomShooting { space, samples })
    }
}

impl Planner for RandomShooting {
    fn plan(&mut self, cost: &dyn BatchCost, rng: &mut StdRng) -> Result<PlanOutcome> {
        let s = &self.space;
        let candidates: Vec<Vec<f64>> = (0..self.samples)
            .map(|_| {
                (0..s.len())
                    .map(|i| rng.random_range(s.lower_at(i)..=s.upper_at(i)))
                    .collect()
            })
            .collect();
        let costs = checked_costs(cost, &candidates)?;
        let best = argmin(&costs);
        Ok(PlanOutcome {
            actions: candidates[best].clone(),
            cost: costs[best],
            evaluations: self.samples,
        })
    }

    fn shift(&mut self) {}

    fn space(&self) -> &ActionBox {
        &self.space
    }
}
