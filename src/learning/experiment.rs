//! Experiments for black-box optimisation of controllers: θ in, one measured cost
//! out.

use super::{Episode, Scenario, Transitions};
use crate::bayesopt::ParamBox;
use crate::env::Dynamics;
use crate::error::{Error, Result};
use crate::node::Evaluate;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

/// What one experiment measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The cost to minimise (for a controller: its episode's Σₜ c(xₜ)).
    pub cost: f64,
    /// Whether the experiment met the task's goal.
    pub solved: bool,
    /// The episode behind the cost, when there is one.
    pub episode: Option<Episode>,
}

/// Runs one experiment with parameters θ (in the optimiser's box) and its own random
/// numbers. Closures `Fn(&[f64], &mut StdRng) -> Result<Outcome>` are experiments.
pub trait Experiment {
    /// Measures the cost of θ.
    fn run(&self, theta: &[f64], rng: &mut StdRng) -> Result<Outcome>;
}

impl<F: Fn(&[f64], &mut StdRng) -> Result<Outcome>> Experiment for F {
    fn run(&self, theta: &[f64], rng: &mut StdRng) -> Result<Outcome> {
        self(theta, rng)
    }
}

/// One experiment as an optimiser remembers it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// The parameters tried.
    pub theta: Vec<f64>,
    /// The cost measured.
    pub cost: f64,
    /// Whether it met the goal.
    pub solved: bool,
}

/// The optimiser's best guess after an experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Incumbent {
    /// Experiments so far (1 after the first).
    pub experiments: usize,
    /// The parameters believed best.
    pub theta: Vec<f64>,
    /// Their cost as the optimiser believes it: Bayesian optimisation's posterior
    /// mean, random search's measured cost.
    pub cost: f64,
}

/// Checks that saved observations fit `space` (a checkpoint of another box is an
/// error, not a run continued from misread state).
pub(crate) fn check_observations(space: &ParamBox, observations: &[Observation]) -> Result<()> {
    for o in observations {
        space.to_unit(&o.theta)?;
    }
    Ok(())
}

impl<D: Dynamics + Clone, C: Evaluate> Scenario<D, C> {
    /// One experiment on this task: an episode of the controller `act` (its
    /// transitions discarded), scored by its real cost Σₜ c(xₜ) and the task's solved
    /// rule.
    pub fn experiment(
        &self,
        rng: &mut StdRng,
        act: impl FnMut(&[f64], &mut StdRng) -> Result<Vec<f64>>,
    ) -> Result<Outcome> {
        let episode = self.run_episode(rng, &mut Transitions::default(), act)?;
        Ok(Outcome {
            cost: episode.real_cost(),
            solved: self.solved(&episode.costs),
            episode: Some(episode),
        })
    }
}

/// Runs `experiment` at θ and checks that its cost is a number.
pub(crate) fn measure<E: Experiment>(
    experiment: &E,
    theta: &[f64],
    rng: &mut StdRng,
) -> Result<Outcome> {
    let outcome = experiment.run(theta, rng)?;
    if !outcome.cost.is_finite() {
        return Err(Error::NonFinite {
            context: format!("the cost of the experiment at θ = {theta:?}"),
            index: 0,
            value: outcome.cost,
        });
    }
    Ok(outcome)
}
