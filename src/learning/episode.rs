//! One trial on the real (simulated) system: a controller acts on the observed state
//! for the scenario's horizon, and the observed transitions are recorded.

use super::{Scenario, Transitions, Trial};
use crate::env::{Dynamics, System};
use crate::error::Result;
use crate::node::Evaluate;
use nalgebra::DVector;
use rand::Rng;

/// The real states, actions and step costs of one trial.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Episode {
    /// x₀ … x_H (true states).
    pub states: Vec<Vec<f64>>,
    /// u₀ … u_{H−1}.
    pub actions: Vec<Vec<f64>>,
    /// c(x₁) … c(x_H) on the true states.
    pub costs: Vec<f64>,
}

impl Episode {
    /// Σₜ c(xₜ).
    pub fn real_cost(&self) -> f64 {
        self.costs.iter().sum()
    }
}

impl<D: Dynamics + Clone, C: Evaluate> Scenario<D, C> {
    /// Runs one trial from a reset of the system: `act` maps the observed (noisy)
    /// state to an action; every observed transition is appended to `data`.
    pub fn run_episode<R: Rng + ?Sized>(
        &self,
        rng: &mut R,
        data: &mut Transitions,
        mut act: impl FnMut(&[f64], &mut R) -> Result<Vec<f64>>,
    ) -> Result<Episode> {
        let sys = &self.system;
        let mut x = sys.reset(rng)?;
        let mut obs = sys.observe(&x, rng);
        let (mut states, mut actions, mut costs) = (vec![x.clone()], Vec::new(), Vec::new());
        for _ in 0..self.horizon {
            let u = act(&obs, rng)?;
            x = sys.step(&x, &u)?;
            let next_obs = sys.observe(&x, rng);
            costs.push(self.cost.evaluate(&DVector::from_column_slice(&x))?.mean[0]);
            data.push(
                std::mem::replace(&mut obs, next_obs.clone()),
                u.clone(),
                next_obs,
            );
            states.push(x.clone());
            actions.push(u);
        }
        Ok(Episode {
            states,
            actions,
            costs,
        })
    }

    /// Whether a trial with these real step costs solved the task: the cost stayed
    /// below `solved_below` at every one of the last `solved_steps` steps.
    pub fn solved(&self, costs: &[f64]) -> bool {
        let k = self.solved_steps.min(costs.len());
        k > 0
            && costs[costs.len() - k..]
                .iter()
                .all(|&c| c < self.solved_below)
    }

    /// The exploring first trial of PILCO and GP-MPC: uniformly random actions, held
    /// for one step each; its transitions are appended to `data`.
    pub fn explore<R: Rng + ?Sized>(
        &self,
        trial: usize,
        rng: &mut R,
        data: &mut Transitions,
    ) -> Result<Trial> {
        let episode = self.run_episode(rng, data, |_, rng| Ok(self.random_actions(rng)))?;
        let solved = self.solved(&episode.costs);
        Ok(Trial::exploration(trial, episode, solved))
    }

    /// Uniformly random actions in ±max_u, drawn afresh every step (PILCO's first,
    /// exploring trial).
    pub fn random_actions<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        use rand::RngExt;
        self.max_u
            .iter()
            .map(|&m| rng.random_range(-m..m))
            .collect()
    }
}
