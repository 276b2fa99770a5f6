//! Receding-horizon planning (model-predictive control): at every control step,
//! optimise an open-loop action sequence on the model from the current state belief,
//! apply its first action, and shift the rest as the next step's warm start.
//!
//! The plan's marked parameters are H per-step blocks θ = [v₀; …; v_{H−1}] (an
//! [`OpenLoop`](crate::policies::OpenLoop) node, usually
//! [`Squashed`](crate::policies::Squashed), marked with
//! [`GraphBuilder::mark_per_step`](crate::graph::GraphBuilder::mark_per_step)); the
//! objective is J = Σₜ E\[c(xₜ)\] plus a [`BeliefObjective`] Σₜ gₜ(mₜ, Sₜ) (chance
//! constraints), minimised with L-BFGS on the gradient of one reverse pass.
//!
//! **The reverse pass is the costate recursion.** Kamthe & Deisenroth (2018) write
//! the planning problem on the belief zₜ = (mₜ, Sₜ) with the deterministic
//! moment-matching dynamics zₜ₊₁ = f(zₜ, uₜ) and solve it with Pontryagin's principle:
//! the Hamiltonian Hₜ = ℓ(zₜ) + λₜ₊₁ᵀ f(zₜ, uₜ), the costate λₜ = ∂ℓ/∂zₜ +
//! (∂f/∂zₜ)ᵀλₜ₊₁ run backwards from λ_H = ∂ℓ/∂z_H, and ∂J/∂uₜ = (∂f/∂uₜ)ᵀλₜ₊₁. The
//! engine's reverse pass carries exactly that backwards: the adjoint (m̄ₜ, S̄ₜ) it
//! hands from step t + 1 to step t is λₜ (the step cost's E\[c\] and the term gₜ give
//! ∂ℓ/∂zₜ, the nodes' vector–Jacobian products give (∂f/∂zₜ)ᵀλₜ₊₁), and the
//! parameter part of step t's product is ∂H/∂uₜ, the gradient block of vₜ.

use crate::belief::Gaussian;
use crate::error::{Error, Result};
use crate::graph::{BeliefObjective, ObjectiveRollout, Plan};
use crate::node::Evaluate;
use crate::optim::{MinimizeOptions, Minimum, Objective, minimize};
use nalgebra::DVector;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};

/// What [`RecedingHorizon::replan`] appends to the termination of a plan found from
/// the plan's own θ after the warm start could not move.
pub const RESTARTED: &str = "; re-planned from the plan's own θ";

/// What [`RecedingHorizon::replan`] appends to the termination of a plan found from a
/// random start after every other start was flat.
pub const RANDOM_RESTARTED: &str = "; re-planned from a random θ";

/// The seed of the random starts: every re-plan draws the same ones, so a re-plan
/// is a function of its belief and warm start alone.
const RANDOM_START_SEED: u64 = 0x5eed;

/// Plans an open-loop action sequence on a compiled plan (see the module docs).
#[derive(Clone, Copy)]
pub struct RecedingHorizon<'a, O: ?Sized> {
    /// The compiled plan, its marked parameters the H per-step action blocks.
    pub plan: &'a Plan,
    /// The planning horizon H.
    pub horizon: usize,
    /// The belief objective added to J (chance constraints).
    pub objective: &'a O,
    /// L-BFGS settings of one re-plan.
    pub options: &'a MinimizeOptions,
    /// Random starts tried when neither the warm start nor the plan's own θ moves
    /// (see [`RecedingHorizon::replan`]); 0 for none.
    pub random_starts: usize,
}

impl<O: BeliefObjective + ?Sized> RecedingHorizon<'_, O> {
    /// Optimises the action sequence from the state belief `x`, starting at `warm`
    /// (θ, as long as the plan's parameters).
    ///
    /// A warm start L-BFGS cannot move from (at most one iteration) is re-planned
    /// from the plan's own θ as well (for GP-MPC the zero actions), the better kept,
    /// with [`RESTARTED`] appended to its termination. Such a start is a trap of the
    /// squashed actions: where every action is saturated at ±max the squash's slope
    /// is zero, so is the whole gradient, and the shifted plan stays saturated step
    /// after step. Before this rule, GP-MPC drove the cart off at full force (2–46
    /// m, 25–37 of 40 steps saturated) in 8 of 75 cart-pole learning trials on seeds
    /// 1–5, with the track bound and without.
    ///
    /// When the plan's own θ cannot move either, the re-plan tries `random_starts`
    /// action sequences with every parameter drawn from N(0, 1) (for squashed
    /// actions u = u_max sin v, spread over the whole action range; the same draws at
    /// every re-plan), and keeps the best plan, with [`RANDOM_RESTARTED`] appended
    /// if a random start gave it. This is the other flat start: at rest with the
    /// pole hanging, zero actions over a short horizon predict no swing-up that any
    /// small change of the actions improves, and the re-plans stop where they start
    /// step after step (the meta-RL program's held-out pole (0.7 m, 0.5 kg) stayed
    /// at rest for three trials of seed 5 until the rule was added).
    pub fn replan(&self, x: &Gaussian, warm: Vec<f64>) -> Result<Minimum> {
        let own = self.plan.params();
        if warm.len() != own.len() {
            return Err(Error::dims(
                "warm start of the action sequence",
                own.len(),
                warm.len(),
            ));
        }
        let objective = PlanObjective { planner: self, x };
        let stuck = |m: &Minimum| m.iterations <= 1;
        let found = minimize(&objective, warm.clone(), self.options);
        let mut best = match found {
            Ok(m) if !stuck(&m) || warm.as_slice() == own => m,
            first => {
                let fresh = minimize(&objective, own.to_vec(), self.options);
                match (first, fresh) {
                    (Ok(m), Ok(f)) if m.value <= f.value => m,
                    (_, Ok(mut f)) => {
                        f.termination.push_str(RESTARTED);
                        f
                    }
                    (first, Err(_)) => first?,
                }
            }
        };
        if !stuck(&best) {
            return Ok(best);
        }
        let mut rng = StdRng::seed_from_u64(RANDOM_START_SEED);
        for _ in 0..self.random_starts {
            let start: Vec<f64> = StandardNormal
                .sample_iter(&mut rng)
                .take(own.len())
                .collect();
            if let Ok(mut m) = minimize(&objective, start, self.options)
                && m.value < best.value
            {
                m.termination.push_str(RANDOM_RESTARTED);
                best = m;
            }
        }
        Ok(best)
    }

    /// The rollout of θ from `x`: the predicted beliefs, J and the objective's terms.
    pub fn predict(&self, theta: &[f64], x: &Gaussian) -> Result<ObjectiveRollout> {
        self.plan
            .rollout_with_objective_at(theta, x, self.horizon, self.objective)
    }
}

/// The next step's warm start: θ's blocks of `block` parameters moved one step
/// earlier, the last block repeated.
///
/// ```
/// use propel::learning::shift_blocks;
/// assert_eq!(shift_blocks(&[1.0, 2.0, 3.0], 1).unwrap(), vec![2.0, 3.0, 3.0]);
/// ```
pub fn shift_blocks(theta: &[f64], block: usize) -> Result<Vec<f64>> {
    if block == 0 || !theta.len().is_multiple_of(block) || theta.is_empty() {
        return Err(Error::invalid(
            "action sequence",
            format!(
                "{} parameters are not a whole number of blocks of {block}",
                theta.len()
            ),
        ));
    }
    let mut next = theta[block..].to_vec();
    next.extend_from_slice(&theta[theta.len() - block..]);
    Ok(next)
}

/// The action a receding-horizon controller applies: the open-loop `actions` (a
/// policy whose parameters are one step's action block, e.g.
/// [`Scenario::open_loop_actions`](super::Scenario::open_loop_actions)) at θ's first
/// block.
pub fn first_action<P: Evaluate>(actions: &P, theta: &[f64]) -> Result<Vec<f64>> {
    let block = actions.params().len();
    let Some(first) = theta.get(..block) else {
        return Err(Error::dims(
            "action sequence (at least one block)",
            block,
            theta.len(),
        ));
    };
    let u = actions.evaluate_with(first, &DVector::zeros(actions.input_dim()))?;
    Ok(u.mean.as_slice().to_vec())
}

/// The planning objective as L-BFGS sees it.
struct PlanObjective<'a, 'p, O: ?Sized> {
    planner: &'a RecedingHorizon<'p, O>,
    x: &'a Gaussian,
}

impl<O: BeliefObjective + ?Sized> Objective for PlanObjective<'_, '_, O> {
    fn value_and_gradient(&self, theta: &[f64]) -> Result<(f64, Vec<f64>)> {
        let r = self.planner.predict(theta, self.x)?;
        Ok((r.value, r.gradient))
    }
}
