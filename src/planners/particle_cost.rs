//! Candidates' costs through a compiled plan, on particles.

use super::BatchCost;
use crate::belief::Gaussian;
use crate::error::Result;
use crate::graph::Plan;

/// Each candidate's J(θ) as the mean over `particles` particle rollouts of `plan`
/// from `x0` ([`Plan::rollout_candidates`]): a candidate is the plan's marked
/// parameters — for an open-loop node marked per step
/// ([`GraphBuilder::mark_per_step`](crate::graph::GraphBuilder::mark_per_step)), the
/// action sequence in the planners' step-by-step layout. All candidates share the
/// random numbers of `seed`, so they are ranked on the same initial states and
/// model draws.
#[derive(Debug, Clone, Copy)]
pub struct ParticleCost<'a> {
    /// The compiled plan.
    pub plan: &'a Plan,
    /// The belief the rollouts start from.
    pub x0: &'a Gaussian,
    /// Steps per rollout.
    pub horizon: usize,
    /// Particles per candidate (at least 2).
    pub particles: usize,
    /// The seed of the common random numbers.
    pub seed: u64,
}

impl BatchCost for ParticleCost<'_> {
    fn costs(&self, candidates: &[Vec<f64>]) -> Result<Vec<f64>> {
        Ok(self
            .plan
            .rollout_candidates(candidates, self.x0, self.horizon, self.particles, self.seed)?
            .iter()
            .map(|r| r.value)
            .collect())
    }
}
