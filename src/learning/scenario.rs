//! A learning task: a simulated system, how PILCO sees its state, the cost, the
//! horizon and the action bound.

use crate::belief::Gaussian;
use crate::costs::TrigSaturatingCost;
use crate::env::{CartPole, OdeSystem, Pendulum};
use crate::error::Result;
use crate::graph::PilcoLayout;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// A task with pilco-matlab's settings.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Scenario<D, C> {
    /// A short name ("cart-pole").
    pub name: String,
    /// The simulated system.
    pub system: OdeSystem<D>,
    /// Angles, policy and model inputs, difference targets.
    pub layout: PilcoLayout,
    /// The cost, a node with exact moments (for planning) and point evaluation (for
    /// scoring the real trajectory).
    pub cost: C,
    /// Control steps per trial.
    pub horizon: usize,
    /// Action bound |u| ≤ max_u, per action.
    pub max_u: Vec<f64>,
    /// A trial is solved when the real cost stays below this …
    pub solved_below: f64,
    /// … at every one of the trial's last `solved_steps` steps.
    pub solved_steps: usize,
}

impl<D, C> Scenario<D, C> {
    /// What an observation says of the state: N(obs, the measurement noise's
    /// variance), the belief a re-plan starts from.
    pub fn measured_belief(&self, obs: &[f64]) -> Result<Gaussian> {
        let noise = &self.system.noise_std;
        let var = DVector::from_iterator(noise.len(), noise.iter().map(|s| s * s));
        Gaussian::new(
            DVector::from_column_slice(obs),
            DMatrix::from_diagonal(&var),
        )
    }
}

impl Scenario<CartPole, TrigSaturatingCost> {
    /// pilco-matlab's cart-pole swing-up (scenarios/cartPole/settings_cp.m): state
    /// [x, ẋ, θ̇, θ] with θ = 0 hanging down, dt 0.1 s, 4 s trials, x₀ ~ N(0, 0.1² I),
    /// measurement noise 0.01, target upright with the cart at 0, saturating cost of
    /// width 0.25 on the distance of the pole tip (pole length 0.5 m) to its target,
    /// |u| ≤ 10 N. Solved: cost below 0.2 over the last second.
    pub fn cart_pole() -> Result<Self> {
        let system = CartPole::pilco_system()?;
        let cost = TrigSaturatingCost::cart_pole(
            0.5,
            DVector::from_vec(vec![0.0, 0.0, 0.0, PI]),
            vec![0.25],
        )?;
        Ok(Scenario {
            name: "cart-pole".into(),
            system,
            layout: PilcoLayout::cart_pole(),
            cost,
            horizon: 40,
            max_u: vec![10.0],
            solved_below: 0.2,
            solved_steps: 10,
        })
    }
}

impl Scenario<CartPole, TrigSaturatingCost> {
    /// The cart-pole's balancing task: [`Scenario::cart_pole`] with the pole started
    /// upright, x₀ ~ N([0, 0, 0, π], 0.1² I), and everything else unchanged (cost,
    /// 4 s trials, |u| ≤ 10 N, solved when the cost stays below 0.2 over the last
    /// second).
    pub fn cart_pole_balance() -> Result<Self> {
        let mut task = Self::cart_pole()?;
        task.name = "cart-pole-balance".into();
        task.system.initial = crate::belief::Gaussian::new(
            DVector::from_vec(vec![0.0, 0.0, 0.0, PI]),
            task.system.initial.cov().clone(),
        )?;
        Ok(task)
    }
}

impl Scenario<Pendulum, TrigSaturatingCost> {
    /// pilco-matlab's pendulum swing-up (scenarios/pendulum/settings_pendulum.m):
    /// state [θ̇, θ] with θ = 0 hanging down, dt 0.1 s, 4 s trials, x₀ ~ N(0, 0.1² I),
    /// measurement noise 0.01, target upright, saturating cost of width 0.5 on the tip
    /// (l = 1 m), |u| ≤ 2.5 N m (too weak to lift it directly: it has to swing).
    pub fn pendulum() -> Result<Self> {
        let system = Pendulum::pilco_system()?;
        let cost = TrigSaturatingCost::pendulum(1.0, DVector::from_vec(vec![0.0, PI]), vec![0.5])?;
        Ok(Scenario {
            name: "pendulum".into(),
            system,
            layout: PilcoLayout::pendulum(),
            cost,
            horizon: 40,
            max_u: vec![2.5],
            solved_below: 0.2,
            solved_steps: 10,
        })
    }
}
