//! PILCO (Deisenroth & Rasmussen 2011) as an [`Algorithm`] over the engine: fit the
//! dynamics GP on all transitions so far, optimise the squashed RBF policy on the
//! exact-moment-matching J(θ) with L-BFGS and the engine's gradient, apply the policy
//! to the system, repeat. Written from the learning module's parts
//! ([`Transitions`], [`DynamicsModel`], [`RbfPolicySpace`], [`PolicySearch`],
//! [`Scenario::run_episode`]); `examples/pilco_from_parts/` is the same program as a
//! user would write it.

use super::{
    Algorithm, DynamicsModel, ModelChoice, ModelFamily, Observer, PolicySearch, RbfPolicySpace,
    Scenario, SearchOutcome, StateBound, StateConstraints, Transitions, Trial,
};
use crate::env::{Dynamics, System};
use crate::error::{Error, Result};
use crate::graph::{PilcoLayout, Strategy, pilco_graph};
use crate::models::TrainingOptions;
use crate::node::{Evaluate, ExactMoments};
use crate::optim::MinimizeOptions;
use nalgebra::DMatrix;
use rand::Rng;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// PILCO's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PilcoConfig {
    /// RBF basis functions of the policy; `None` (the default): the scenario's
    /// ([`Scenario::basis_functions`]).
    #[serde(default)]
    pub basis_functions: Option<usize>,
    /// Past this many transitions the model is a sparse GP (FITC) …
    pub sparse_above: usize,
    /// … with this many inducing inputs.
    pub inducing: usize,
    /// GP hyper-parameter training.
    pub model_training: TrainingOptions,
    /// L-BFGS for the policy, per start, while the task is unsolved.
    pub policy_optimizer: MinimizeOptions,
    /// The iteration budget of the policy search once the last trial was solved (the
    /// warm start alone, refining a working policy).
    #[serde(default = "default_refine_iterations")]
    pub refine_iterations: u64,
    /// Starts tried besides the warm start from the previous trial's policy until the
    /// task is first solved (the best J wins): the previous trial's runners-up that ran out
    /// of budget while still descending, carried on, then fresh random policies.
    pub restarts: usize,
    /// A state bound PILCO learns to keep, as a penalty in its cost: every step
    /// outside costs `violation_cost` on top of the task cost, so J gains
    /// `violation_cost` · P(violation) per step ([`StateBound::expected_cost`]); none
    /// by default.
    #[serde(default)]
    pub bound: Option<StateBound>,
    /// The cost of a step outside `bound`: 0.1, a tenth of the saturating cost's
    /// maximum, so a swing-up that leaves the track for its last second pays 1 on a
    /// J of about 10. Heavier penalties stop PILCO from learning at all: the
    /// penalty's gradient draws the search to a policy that leaves the pole hanging,
    /// where the saturating cost is flat and nothing leads back. On seed 1 with a
    /// track of ±0.75 m, a cost of 1 ended every search of ten trials there within two
    /// iterations (J = 39.99), as did GP-MPC-Var's chance constraints (weight 100 on
    /// the squared excess over δ = 0.05) on seeds 1 and 2; with 0.1 trials 2–4 learn
    /// as without a bound (J 32–33).
    #[serde(default = "default_violation_cost")]
    pub violation_cost: f64,
    /// The deterministic-model ablation: plan on the GP's posterior mean alone
    /// ([`GpMean`](crate::models::GpMean) on all transitions with the fitted hyper-parameters), so that the
    /// input distribution is still propagated through the mean function but the model's
    /// uncertainty is discarded (default false). With FITC past `sparse_above` it is
    /// the full GP's mean on the same data and hyper-parameters.
    #[serde(default)]
    pub mean_only_dynamics: bool,
    /// The dynamics model's family (default the GP: full, then FITC past
    /// `sparse_above`).
    #[serde(default)]
    pub model: ModelFamily,
}

impl Default for PilcoConfig {
    /// The settings that learn the cart-pole swing-up: the scenario's policy size;
    /// L-BFGS for at most 150
    /// iterations per start while unsolved (50 once solved: `refine_iterations`),
    /// stopping when an iteration gains less than 1e-4, restarted from the best point
    /// after a failed line search or a run that ended above its best point; one
    /// restart besides the warm start until a trial is first solved (the last search's
    /// unfinished runner-up, else a random policy; after a solved trial a failure from
    /// an unlucky initial state cost 150 s of restarts in two of five runs, and the
    /// warm start repaired it alone); the full GP up to 700 transitions
    /// (all of a default 15-trial run), then FITC with 300 inducing inputs,
    /// warm-started from the previous fit.
    ///
    /// pilco-matlab switches to FITC at 300 points. Here, at 320 cart-pole transitions,
    /// FITC predicted the held-out transitions as well as the full GP but took 88 s to
    /// fit against 15.5 s, and its moment-matched predictive variances along the
    /// solved policy's trajectory were ~30× larger at step 20 (predicted J 24.6 against
    /// 7.0; the real cost was 6.7), which turns the policy search against a working
    /// policy. Re-checked with the stable FITC factorisation (agreeing with an
    /// extended-precision evaluation to 1e-12): on seed 2's first 320 transitions and
    /// its final policy FITC predicts J = 26.1 against the full GP's 7.3, its state
    /// variances 3–30× larger at step 20 and exploding by step 30, so the cause is the
    /// sparse model, not rounding. `sparse_above: 300` restores pilco-matlab's
    /// behaviour.
    fn default() -> Self {
        PilcoConfig {
            basis_functions: None,
            sparse_above: 700,
            inducing: 300,
            model_training: {
                let mut t = TrainingOptions::default();
                t.optimizer.max_iterations = 150;
                t
            },
            policy_optimizer: MinimizeOptions {
                max_iterations: 150,
                tolerance_cost: 1e-4,
                retries: 3,
                ..MinimizeOptions::default()
            },
            restarts: 1,
            refine_iterations: default_refine_iterations(),
            bound: None,
            violation_cost: default_violation_cost(),
            mean_only_dynamics: false,
            model: ModelFamily::Gp,
        }
    }
}

impl PilcoConfig {
    /// The policy's basis functions on `scenario`: these settings' or the scenario's.
    pub fn basis<D, C>(&self, scenario: &Scenario<D, C>) -> usize {
        self.basis_functions.unwrap_or(scenario.basis_functions)
    }
}

/// 50: at 400–600 cart-pole transitions an iteration costs 0.3–0.6 s, and a solved
/// seed spent 470 of its 830 s in 150-iteration searches after solving (predicted J
/// 12.9 → 11.3 over eight trials, every one of them solved).
fn default_refine_iterations() -> u64 {
    50
}

/// 0.1: see [`PilcoConfig::violation_cost`].
fn default_violation_cost() -> f64 {
    0.1
}

/// What PILCO keeps between trials.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PilcoState {
    /// All transitions so far.
    pub data: Transitions,
    /// The policy's parameters (empty before the first learning trial).
    pub policy: Vec<f64>,
    /// The last model's log hyper-parameters (warm start of the next fit).
    pub model_log_hyp: Option<DMatrix<f64>>,
    /// The last sparse model's inducing inputs (warm start of the next sparse fit).
    #[serde(default)]
    pub inducing: Option<DMatrix<f64>>,
    /// Whether the last trial was solved (then the search's budget is
    /// `refine_iterations`).
    #[serde(default)]
    pub solved: bool,
    /// Whether any learning trial so far was solved (from then on no restarts are
    /// tried: the last policy is in the basin of the swing-up, and a later failure
    /// from an unlucky initial state is the warm start's to repair).
    #[serde(default)]
    pub solved_once: bool,
    /// The last policy search's runners-up that were cut short by their budget, best
    /// first: the next trial's restarts continue them.
    #[serde(default)]
    pub unfinished: Vec<Vec<f64>>,
}

impl PilcoConfig {
    /// The policy search's L-BFGS settings for a trial after one that was `solved`
    /// or not: `policy_optimizer`, its budget cut to `refine_iterations` once solved.
    pub fn policy_options(&self, solved: bool) -> MinimizeOptions {
        let mut options = self.policy_optimizer.clone();
        if solved {
            options.max_iterations = options.max_iterations.min(self.refine_iterations);
        }
        options
    }

    /// The model choice of these settings.
    pub fn model_choice(&self) -> ModelChoice<'_> {
        ModelChoice {
            family: self.model,
            sparse_above: self.sparse_above,
            inducing: self.inducing,
            training: &self.model_training,
        }
    }
}

impl PilcoState {
    /// Fits the dynamics model on all transitions so far (in `layout`'s convention),
    /// warm-started from the last fit, and keeps this fit as the next warm start.
    pub fn fit_model<R: Rng + ?Sized>(
        &mut self,
        layout: &PilcoLayout,
        choice: ModelChoice<'_>,
        rng: &mut R,
    ) -> Result<DynamicsModel> {
        DynamicsModel::refit(
            &self.data,
            layout,
            choice,
            (&mut self.model_log_hyp, &mut self.inducing),
            rng,
        )
    }

    /// A trial's policy starts: the last policy (when there is one), then up to
    /// `restarts` more until the task is first solved (then they stop: they explore)
    /// — the last search's unfinished runners-up first, then random policies from
    /// `space`. Also how many starts may be tried in all: a start the new model cannot
    /// evaluate is replaced by a fresh one, three times at most beyond the restarts.
    ///
    /// A random start needs more iterations than one trial's budget to leave the flat
    /// region of J around a policy that hardly acts (measured on cart-pole, 160 points,
    /// 150 iterations a start: 9 of 10 random starts were still descending at J ≈
    /// 29–37, the warm start was stuck at 31.4; continued for 150 more, two of the first
    /// four reached the swing-up, J ≈ 16). Carrying runners-up from trial to trial
    /// gives them that budget at no cost per trial.
    pub fn policy_starts<S: System, R: Rng + ?Sized>(
        &self,
        space: &RbfPolicySpace,
        system: &S,
        restarts: usize,
        rng: &mut R,
    ) -> Result<(Vec<Vec<f64>>, usize)> {
        let mut starts = Vec::new();
        if !self.policy.is_empty() {
            starts.push(self.policy.clone());
        }
        let restarts = if self.solved || self.solved_once {
            0
        } else {
            restarts
        };
        let want = 1 + restarts;
        let carried = self.unfinished.iter().filter(|t| t.len() == space.len());
        starts.extend(carried.take(restarts).cloned());
        while starts.len() < want {
            starts.push(space.random(system, rng)?);
        }
        let max_starts = starts.len() + 3 + restarts;
        Ok((starts, max_starts))
    }

    /// Records whether the last learning trial was `solved`.
    pub fn record(&mut self, solved: bool) {
        self.solved = solved;
        self.solved_once |= solved;
    }

    /// Takes a trial's policy search: its best θ becomes the policy, and the runners-up
    /// it cut short (still descending when their budget ran out) are kept, best first,
    /// at most `restarts`, for the next trial's starts. A runner-up that converged
    /// sits in a local optimum worse than the winner's and is dropped.
    pub fn adopt(&mut self, found: &SearchOutcome, restarts: usize) {
        self.policy = found.best.x.clone();
        self.unfinished = found
            .unfinished_runners_up()
            .into_iter()
            .take(restarts)
            .map(|m| m.x.clone())
            .collect();
    }
}

/// PILCO on a scenario.
#[derive(Debug, Clone)]
pub struct Pilco<D, C> {
    /// The task.
    pub scenario: Scenario<D, C>,
    /// The settings.
    pub config: PilcoConfig,
    space: RbfPolicySpace,
    state: PilcoState,
}

impl<D, C> Pilco<D, C>
where
    D: Dynamics + Clone,
    C: ExactMoments + Evaluate + Clone + Send + Sync + std::fmt::Debug + 'static,
{
    /// PILCO with empty data.
    pub fn new(scenario: Scenario<D, C>, config: PilcoConfig) -> Self {
        Pilco {
            space: RbfPolicySpace::new(&scenario, config.basis(&scenario)),
            scenario,
            config,
            state: PilcoState::default(),
        }
    }

    /// Optimises the policy on `model` from the warm start and the random restarts.
    fn optimise(
        &self,
        model: DynamicsModel,
        rng: &mut StdRng,
        observer: &mut dyn Observer,
    ) -> Result<SearchOutcome> {
        let (starts, max_starts) = self.state.policy_starts(
            &self.space,
            &self.scenario.system,
            self.config.restarts,
            rng,
        )?;
        let (layout, policy, cost) = (
            &self.scenario.layout,
            self.space.policy(&starts[0])?,
            self.scenario.cost.clone(),
        );
        let graph = if self.config.mean_only_dynamics {
            pilco_graph(layout, policy, model.posterior_mean()?, cost)?
        } else {
            pilco_graph(layout, policy, model, cost)?
        };
        let plan = graph.compile(&[Strategy::Exact])?;
        let constraints = match &self.config.bound {
            Some(b) => b.expected_cost(self.config.violation_cost)?,
            None => StateConstraints::None,
        };
        let search = PolicySearch {
            plan: &plan,
            x0: self.scenario.system.initial(),
            horizon: self.scenario.horizon,
            options: &self.config.policy_options(self.state.solved),
            constraints: &constraints,
        };
        search.run(starts, max_starts, observer, || {
            self.space.random(&self.scenario.system, rng)
        })
    }
}

impl<D, C> Algorithm for Pilco<D, C>
where
    D: Dynamics + Clone,
    C: ExactMoments + Evaluate + Clone + Send + Sync + std::fmt::Debug + 'static,
{
    type State = PilcoState;

    fn trial(
        &mut self,
        trial: usize,
        rng: &mut StdRng,
        observer: &mut dyn Observer,
    ) -> Result<Trial> {
        if trial == 0 {
            observer.phase(trial, "random actions");
            return self.scenario.explore(trial, rng, &mut self.state.data);
        }
        let n = self.state.data.len();
        observer.phase(trial, "fitting the dynamics model");
        let clock = Instant::now();
        let model = self
            .state
            .fit_model(&self.scenario.layout, self.config.model_choice(), rng)?;
        let gp_seconds = clock.elapsed().as_secs_f64();

        observer.phase(trial, "optimising the policy");
        let clock = Instant::now();
        let outcome = self.optimise(model, rng, observer)?;
        let policy_seconds = clock.elapsed().as_secs_f64();
        self.state.adopt(&outcome, self.config.restarts);
        observer.phase(trial, "applying the policy");
        let policy = self.space.policy(&outcome.best.x)?;
        let (scenario, space) = (&self.scenario, &self.space);
        let episode =
            scenario.run_episode(rng, &mut self.state.data, |obs, _| space.act(&policy, obs))?;
        self.state.record(scenario.solved(&episode.costs));
        Ok(Trial::learnt(
            trial,
            n,
            (gp_seconds, policy_seconds),
            outcome,
            episode,
            self.state.solved,
        ))
    }

    fn state(&self) -> PilcoState {
        self.state.clone()
    }

    fn restore(&mut self, state: PilcoState) -> Result<()> {
        let want = self.space.len();
        if !state.policy.is_empty() && state.policy.len() != want {
            return Err(Error::dims(
                "checkpoint policy parameters",
                want,
                state.policy.len(),
            ));
        }
        self.state = state;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::Rollout;
    use crate::optim::Minimum;
    use rand::SeedableRng;

    fn minimum(x: f64, value: f64, budget_exhausted: bool) -> Minimum {
        Minimum {
            x: vec![x; 5],
            value,
            iterations: 1,
            evaluations: 1,
            termination: String::new(),
            budget_exhausted,
        }
    }

    #[test]
    fn unfinished_runners_up_become_the_next_restarts() {
        let scenario = Scenario::pendulum().expect("scenario");
        let space = RbfPolicySpace {
            basis: 0,
            ..RbfPolicySpace::new(&scenario, 1)
        };
        assert_eq!(space.len(), 5, "3 length-scales, σ_f and σ_n for 1 action");
        let minima = vec![
            minimum(1.0, 9.0, true),
            minimum(2.0, 5.0, false),
            minimum(3.0, 7.0, true),
            minimum(4.0, 6.0, false),
            minimum(5.0, 8.0, true),
        ];
        let found = SearchOutcome {
            best: minima[1].clone(),
            minima,
            iterations: 5,
            notes: vec![],
            prediction: Rollout {
                beliefs: vec![],
                cost_mean: vec![],
                cost_var: vec![],
                value: 5.0,
            },
        };
        let mut state = PilcoState::default();
        state.adopt(&found, 2);
        assert_eq!(state.policy, vec![2.0; 5]);
        // The converged runner-up (6.0) is dropped; the cut-short ones, best first.
        assert_eq!(state.unfinished, vec![vec![3.0; 5], vec![5.0; 5]]);

        let mut rng = StdRng::seed_from_u64(1);
        let (starts, _) = state
            .policy_starts(&space, &scenario.system, 3, &mut rng)
            .expect("starts");
        assert_eq!(starts.len(), 4);
        assert_eq!(&starts[..3], &[vec![2.0; 5], vec![3.0; 5], vec![5.0; 5]]);
        // Once a trial was solved, the warm start alone, even after a failed trial.
        state.record(true);
        state.record(false);
        assert!(state.solved_once && !state.solved);
        let (starts, _) = state
            .policy_starts(&space, &scenario.system, 3, &mut rng)
            .expect("starts");
        assert_eq!(starts, vec![vec![2.0; 5]]);
    }
}
