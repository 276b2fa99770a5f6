//! Random search over a box, the baseline Bayesian optimisation is measured against.

use super::experiment::{check_observations, measure};
use super::{Algorithm, Experiment, Incumbent, Observation, Observer, Trial, TrialSummary};
use crate::bayesopt::ParamBox;
use crate::error::Result;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

/// What a checkpoint of [`RandomSearch`] holds.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RandomSearchState {
    /// Every experiment so far.
    pub observations: Vec<Observation>,
    /// The lowest measured cost after every experiment.
    pub incumbents: Vec<Incumbent>,
}

/// One experiment per trial at θ drawn uniformly from the box; the incumbent is the
/// lowest cost measured.
///
/// ```
/// use propel::bayesopt::ParamBox;
/// use propel::learning::{Outcome, RandomSearch, Runner, Silent};
/// let cost = |theta: &[f64], _: &mut rand::rngs::StdRng| {
///     Ok(Outcome { cost: theta[0].abs(), solved: theta[0].abs() < 0.1, episode: None })
/// };
/// let mut rs = RandomSearch::new(ParamBox::symmetric(&[1.0])?, cost);
/// Runner::new(1, 49).run(&mut rs, &mut Silent)?;
/// assert_eq!(rs.observations().len(), 50);
/// assert!(rs.incumbents().last().unwrap().cost < 0.1);
/// # Ok::<(), propel::Error>(())
/// ```
pub struct RandomSearch<E> {
    space: ParamBox,
    experiment: E,
    state: RandomSearchState,
}

impl<E: Experiment> RandomSearch<E> {
    /// Searches `space` by running `experiment`.
    pub fn new(space: ParamBox, experiment: E) -> Self {
        RandomSearch {
            space,
            experiment,
            state: RandomSearchState::default(),
        }
    }

    /// Every experiment so far.
    pub fn observations(&self) -> &[Observation] {
        &self.state.observations
    }

    /// The incumbent after every experiment.
    pub fn incumbents(&self) -> &[Incumbent] {
        &self.state.incumbents
    }
}

impl<E: Experiment> Algorithm for RandomSearch<E> {
    type State = RandomSearchState;

    fn trial(
        &mut self,
        trial: usize,
        rng: &mut StdRng,
        observer: &mut dyn Observer,
    ) -> Result<Trial> {
        let theta = self.space.from_unit(&self.space.random_unit(rng))?;
        observer.phase(trial, "running the experiment");
        let outcome = measure(&self.experiment, &theta, rng)?;
        let n = self.state.observations.len() + 1;
        let incumbent = match self.state.incumbents.last() {
            Some(i) if i.cost <= outcome.cost => Incumbent {
                experiments: n,
                ..i.clone()
            },
            _ => Incumbent {
                experiments: n,
                theta: theta.clone(),
                cost: outcome.cost,
            },
        };
        self.state.incumbents.push(incumbent);
        self.state.observations.push(Observation {
            theta,
            cost: outcome.cost,
            solved: outcome.solved,
        });
        let summary = TrialSummary {
            trial,
            data_points: n - 1,
            gp_seconds: 0.0,
            policy_seconds: 0.0,
            policy_iterations: 0,
            predicted_cost: None,
            predicted_cost_std: None,
            real_cost: outcome.cost,
            solved: outcome.solved,
        };
        Ok(Trial::measured(
            summary,
            outcome.episode.unwrap_or_default(),
        ))
    }

    fn state(&self) -> RandomSearchState {
        self.state.clone()
    }

    fn restore(&mut self, state: RandomSearchState) -> Result<()> {
        check_observations(&self.space, &state.observations)?;
        self.state = state;
        Ok(())
    }
}
