//! A learning task: a simulated system, how PILCO sees its state, the cost, the
//! horizon and the action bound.

use crate::belief::Gaussian;
use crate::costs::TrigSaturatingCost;
use crate::env::{CartDoublePendulum, CartPole, DoublePendulum, OdeSystem, Pendulum};
use crate::error::Result;
use crate::graph::PilcoLayout;
use crate::policies::{OpenLoop, Squashed};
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
    /// The size of the RBF policy PILCO learns this task with unless its settings say
    /// otherwise ([`PilcoConfig::basis_functions`](super::PilcoConfig::basis_functions)).
    #[serde(default = "default_basis_functions")]
    pub basis_functions: usize,
}

/// 20, the cart-pole's ([`Scenario::cart_pole`]), for scenarios written before the
/// field.
fn default_basis_functions() -> usize {
    20
}

impl<D, C> Scenario<D, C> {
    /// The squashed open-loop action (at zero) in the scenario's bounds: the
    /// per-step action block of receding-horizon planning (GP-MPC, meta-RL).
    pub fn open_loop_actions(&self) -> Result<Squashed<OpenLoop>> {
        let inputs = self.layout.policy_inputs.len();
        Squashed::new(
            OpenLoop::new(inputs, DVector::zeros(self.max_u.len()))?,
            self.max_u.clone(),
        )
    }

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
    ///
    /// The policy has 20 basis functions: with 10, pilco-matlab's cart-pole setting,
    /// the policy search stalled at J ≈ 33 of 40 for nine trials; pilco-matlab's 50
    /// solved seeds 1–5 at the same median trial, 4, but took 1.9× the time to the
    /// first solve, median 193 s against 101 s, and 303 s against 190 s for the whole
    /// run: the same learning per trial at more cost per minute.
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
            basis_functions: 20,
        })
    }
}

impl Scenario<CartPole, TrigSaturatingCost> {
    /// A member of the cart-pole family (the meta-RL tasks): [`Scenario::cart_pole`]
    /// with pole length `length` (m) and pole mass `mass` (kg), the cost on the tip of
    /// that pole (width 0.25 as before); everything else unchanged. Lengths and
    /// masses must be positive.
    pub fn cart_pole_with(length: f64, mass: f64) -> Result<Self> {
        if !(length > 0.0 && mass > 0.0 && length.is_finite() && mass.is_finite()) {
            return Err(crate::Error::invalid(
                "cart-pole pole",
                format!("length and mass must be positive, got {length} m and {mass} kg"),
            ));
        }
        let mut task = Self::cart_pole()?;
        task.name = format!("cart-pole l={length} m={mass}");
        task.system.dynamics.length = length;
        task.system.dynamics.pole_mass = mass;
        task.cost = TrigSaturatingCost::cart_pole(length, task.cost.target().clone(), vec![0.25])?;
        Ok(task)
    }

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
            basis_functions: 20,
        })
    }
}

impl Scenario<DoublePendulum, TrigSaturatingCost> {
    /// pilco-matlab's double-pendulum swing-up (scenarios/doublePendulum/settings_dp.m):
    /// state [θ̇₁, θ̇₂, θ₁, θ₂] with absolute angles, θ = 0 upright, x₀ ~ N([0, 0, π, π],
    /// diag(0.1², 0.1², 0.01², 0.01²)) hanging at rest, dt 0.1 s, 3 s trials (H = 30),
    /// measurement noise 0.01, a torque at each joint, |u| ≤ 2 N m each; saturating
    /// cost of width 0.5 on the distance of the outer tip (links 0.5 m) to the upright
    /// target; a policy of 100 basis functions. Solved: cost below 0.2 over the last
    /// second.
    pub fn double_pendulum() -> Result<Self> {
        let system = DoublePendulum::pilco_system()?;
        let cost = TrigSaturatingCost::double_pendulum([0.5, 0.5], DVector::zeros(4), vec![0.5])?;
        Ok(Scenario {
            name: "double-pendulum".into(),
            system,
            layout: PilcoLayout::double_pendulum(),
            cost,
            horizon: 30,
            max_u: vec![2.0, 2.0],
            solved_below: 0.2,
            solved_steps: 10,
            basis_functions: 100,
        })
    }
}

impl Scenario<CartDoublePendulum, TrigSaturatingCost> {
    /// pilco-matlab's cart-double-pendulum swing-up
    /// (scenarios/cartDoublePendulum/settings_cdp.m): state [x, ẋ, θ̇₂, θ̇₃, θ₂, θ₃]
    /// with absolute angles, θ = 0 upright, x₀ ~ N([0, 0, 0, 0, π, π],
    /// diag(0.1², 0.1², 0.1², 0.1², 0.01², 0.01²)), dt 0.05 s, 5 s trials (H = 100),
    /// measurement noise 0.01, |u| ≤ 20 N on the cart; saturating cost of width 0.5 on
    /// the distance of the outer tip to the target above the cart's origin, with
    /// pilco-matlab's cost link lengths of 1 m (`cost.p = [1 1]`, the rods themselves
    /// are 0.6 m: the cost's tip lies further out than the real one, which widens
    /// the cost's basin); a policy of 200 basis functions. Solved: cost below 0.2
    /// over the last second.
    pub fn cart_double_pendulum() -> Result<Self> {
        let system = CartDoublePendulum::pilco_system()?;
        let cost =
            TrigSaturatingCost::cart_double_pendulum([1.0, 1.0], DVector::zeros(6), vec![0.5])?;
        Ok(Scenario {
            name: "cart-double-pendulum".into(),
            system,
            layout: PilcoLayout::cart_double_pendulum(),
            cost,
            horizon: 100,
            max_u: vec![20.0],
            solved_below: 0.2,
            solved_steps: 20,
            basis_functions: 200,
        })
    }
}
