//! PILCO (Deisenroth & Rasmussen 2011) as an [`Algorithm`] over the engine: fit the
//! dynamics GP on all transitions so far, optimise the squashed RBF policy on the
//! exact-moment-matching J(θ) with L-BFGS and the engine's gradient, apply the policy
//! to the system, repeat. Written from the learning module's parts
//! ([`Transitions`], [`DynamicsModel`], [`RbfPolicySpace`], [`PolicySearch`],
//! [`Scenario::run_episode`]); `examples/pilco_from_parts/` is the same program as a
//! user would write it.

use super::{
    Algorithm, DynamicsModel, ModelChoice, Observer, PolicySearch, RbfPolicySpace, Scenario,
    SearchOutcome, Transitions, Trial,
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
    /// RBF basis functions of the policy.
    pub basis_functions: usize,
    /// Past this many transitions the model is a sparse GP (FITC) …
    pub sparse_above: usize,
    /// … with this many inducing inputs.
    pub inducing: usize,
    /// GP hyper-parameter training.
    pub model_training: TrainingOptions,
    /// L-BFGS for the policy, per start.
    pub policy_optimizer: MinimizeOptions,
    /// Fresh random policy initialisations tried besides the warm start from the
    /// previous trial's policy (the best J wins).
    pub restarts: usize,
}

impl Default for PilcoConfig {
    /// The settings that learn the cart-pole swing-up: 20 basis functions (with 10
    /// the policy search stalled at J ≈ 33 of 40 for nine trials; pilco-matlab's 50
    /// now cost only 1.7× as much per gradient as 10, with the policy's hand adjoint,
    /// but have not been compared on learning yet), L-BFGS for at most 150 iterations per start, stopping when an
    /// iteration gains less than 1e-4, restarted from the best point after a failed
    /// line search; one random restart besides the warm start while the task is
    /// unsolved; the full GP up to 700 transitions (all of a default 15-trial run),
    /// then FITC with 300 inducing inputs, warm-started from the previous fit.
    ///
    /// pilco-matlab switches to FITC at 300 points. Here, at 320 cart-pole transitions,
    /// FITC predicted the held-out transitions as well as the full GP but took 88 s to
    /// fit against 15.5 s, and its moment-matched predictive variances along the
    /// solved policy's trajectory were ~30× larger at step 20 (predicted J 24.6 against
    /// 7.0; the real cost was 6.7), which turns the policy search against a working
    /// policy. `sparse_above: 300` restores pilco-matlab's behaviour.
    fn default() -> Self {
        PilcoConfig {
            basis_functions: 20,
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
        }
    }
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
    /// Whether the last trial was solved (then no random restarts are tried).
    #[serde(default)]
    pub solved: bool,
}

impl PilcoConfig {
    /// The model choice of these settings.
    pub fn model_choice(&self) -> ModelChoice<'_> {
        ModelChoice {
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
        let (inputs, targets) = self.data.model_data(layout)?;
        let model = DynamicsModel::fit(
            inputs,
            targets,
            choice,
            self.model_log_hyp.as_ref(),
            self.inducing.as_ref(),
            rng,
        )?;
        self.model_log_hyp = Some(model.log_hyp().clone());
        if let Some(z) = model.inducing() {
            self.inducing = Some(z.clone());
        }
        Ok(model)
    }

    /// A trial's policy starts: the last policy (when there is one), then random ones
    /// from `space` up to 1 + `restarts` (no restarts once solved: they explore while
    /// the task is unsolved). Also how many starts may be tried in all: a start the new
    /// model cannot evaluate is replaced by a fresh one, three times at most beyond
    /// the restarts.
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
        let restarts = if self.solved { 0 } else { restarts };
        while starts.len() < 1 + restarts {
            starts.push(space.random(system, rng)?);
        }
        let max_starts = starts.len() + 3 + restarts;
        Ok((starts, max_starts))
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
            space: RbfPolicySpace::new(&scenario, config.basis_functions),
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
        let theta0 = starts[0].clone();
        let plan = pilco_graph(
            &self.scenario.layout,
            self.space.policy(&theta0)?,
            model,
            self.scenario.cost.clone(),
        )?
        .compile(&[Strategy::Exact])?;
        let search = PolicySearch {
            plan: &plan,
            x0: self.scenario.system.initial(),
            horizon: self.scenario.horizon,
            options: &self.config.policy_optimizer,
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
            // Exploration: uniformly random actions, held for one step each.
            observer.phase(trial, "random actions");
            let scenario = &self.scenario;
            let episode = scenario.run_episode(rng, &mut self.state.data, |_, rng| {
                Ok(scenario.random_actions(rng))
            })?;
            let solved = scenario.solved(&episode.costs);
            return Ok(Trial::exploration(trial, episode, solved));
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
        self.state.policy = outcome.best.x.clone();
        observer.phase(trial, "applying the policy");
        let policy = self.space.policy(&outcome.best.x)?;
        let (scenario, space) = (&self.scenario, &self.space);
        let episode =
            scenario.run_episode(rng, &mut self.state.data, |obs, _| space.act(&policy, obs))?;
        self.state.solved = scenario.solved(&episode.costs);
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
