//! Sampling planners: random shooting, the cross-entropy method (CEM, as PETS uses it:
//! Chua et al. 2018) and model-predictive path-integral control (MPPI: Williams et
//! al. 2017). Each chooses an open-loop action sequence over a horizon from the costs
//! of many candidate sequences, evaluated a population at a time, and keeps what it
//! learnt for the next re-plan ([`Planner::shift`]).
//!
//! A planner sees the problem only through [`BatchCost`]: the cost of every
//! candidate of a population, in one call, so that the caller can roll the candidates
//! out in parallel (through a learned model on particles, or a simulator). Any
//! closure `Fn(&[Vec<f64>]) -> Result<Vec<f64>>` is one.
//!
//! * [`ActionBox`]: the horizon and the bounds of each action.
//! * [`RandomShooting`], [`Cem`], [`Mppi`]: the planners, one file each.
//! * [`ParticleCost`]: candidates rolled out through a compiled plan on particles,
//!   in parallel, with common random numbers.
//!
//! CEM on a one-dimensional quadratic: the best constant action is 0.3.
//!
//! ```
//! use propel::planners::{ActionBox, Cem, CemConfig, Planner};
//! use rand::SeedableRng;
//! let space = ActionBox::new(4, vec![-1.0], vec![1.0])?;
//! let cost = |candidates: &[Vec<f64>]| -> propel::Result<Vec<f64>> {
//!     Ok(candidates.iter().map(|u| u.iter().map(|a| (a - 0.3).powi(2)).sum()).collect())
//! };
//! let mut cem = Cem::new(space, CemConfig::default())?;
//! let mut rng = rand::rngs::StdRng::seed_from_u64(1);
//! let plan = cem.plan(&cost, &mut rng)?;
//! assert!(plan.actions.iter().all(|a| (a - 0.3).abs() < 0.05));
//! # Ok::<(), propel::Error>(())
//! ```

mod action_box;
mod cem;
mod mppi;
mod particle_cost;
mod random_shooting;

pub use action_box::ActionBox;
pub use cem::{Cem, CemConfig};
pub use mppi::{Mppi, MppiConfig, mppi_update};
pub use particle_cost::ParticleCost;
pub use random_shooting::RandomShooting;

use crate::error::{Error, Result};
use rand::rngs::StdRng;

/// The costs of a population of candidate action sequences (each H·A values, step
/// by step), one per candidate, lower is better.
pub trait BatchCost {
    /// One cost per candidate, in order.
    fn costs(&self, candidates: &[Vec<f64>]) -> Result<Vec<f64>>;
}

impl<F: Fn(&[Vec<f64>]) -> Result<Vec<f64>>> BatchCost for F {
    fn costs(&self, candidates: &[Vec<f64>]) -> Result<Vec<f64>> {
        self(candidates)
    }
}

/// What one re-plan chose.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanOutcome {
    /// The chosen sequence, H·A values step by step (its first A are applied).
    pub actions: Vec<f64>,
    /// The cost of the chosen sequence: the lowest cost evaluated for random
    /// shooting and CEM, the cost of the updated mean for MPPI.
    pub cost: f64,
    /// Candidates evaluated.
    pub evaluations: usize,
}

impl PlanOutcome {
    /// The first step's actions, the ones to apply now.
    pub fn first(&self, action_dim: usize) -> &[f64] {
        &self.actions[..action_dim.min(self.actions.len())]
    }
}

/// A sampling planner: re-plans from what it kept, and shifts that by one step when
/// the first action has been applied (receding horizon).
pub trait Planner {
    /// Chooses an action sequence by evaluating populations of candidates.
    fn plan(&mut self, cost: &dyn BatchCost, rng: &mut StdRng) -> Result<PlanOutcome>;

    /// Drops the first step of the kept solution and appends a fresh last step: the
    /// next re-plan's warm start.
    fn shift(&mut self);

    /// The box the candidates live in.
    fn space(&self) -> &ActionBox;
}

/// The population's costs, checked: one finite number per candidate.
fn checked_costs(cost: &dyn BatchCost, candidates: &[Vec<f64>]) -> Result<Vec<f64>> {
    let costs = cost.costs(candidates)?;
    if costs.len() != candidates.len() {
        return Err(Error::dims(
            "candidate costs (one per candidate)",
            candidates.len(),
            costs.len(),
        ));
    }
    if let Some(i) = costs.iter().position(|c| !c.is_finite()) {
        return Err(Error::NonFinite {
            context: "the cost of a candidate action sequence".into(),
            index: i,
            value: costs[i],
        });
    }
    Ok(costs)
}

/// The index of the lowest cost (the first on ties; `costs` is not empty).
fn argmin(costs: &[f64]) -> usize {
    let mut best = 0;
    for (i, c) in costs.iter().enumerate() {
        if *c < costs[best] {
            best = i;
        }
    }
    best
}
