//! PETS (Chua, Calandra, McAllister & Levine 2018: probabilistic ensembles with
//! trajectory sampling) as an [`Algorithm`] over the engine, and with it any learned
//! model under any sampling planner.
//!
//! Per trial: fit the model on all transitions so far — an ensemble of probabilistic
//! networks, each on its own bootstrap resample ([`PetsModel::PnnEnsemble`]), or the
//! GP of [`Pilco`](super::Pilco) ([`PetsModel::Gp`]) — put it into the PILCO step
//! with an open-loop action marked per step ([`pilco_graph_with`]), and run the
//! system under model-predictive control: at every control step the planner
//! ([`PlannerChoice`]: CEM, MPPI or random shooting) scores candidate action sequences
//! by the mean cost of their particle rollouts from N(observed state, measurement
//! noise) ([`ParticleCost`]: TS∞ or TS1 for the ensemble, fantasy draws for the GP,
//! common random numbers for all candidates of a population), the first action of
//! its choice is applied, and its solution is shifted as the next step's warm start.
//! The first trial is PILCO's: random actions.

use super::{Algorithm, DynamicsModel, ModelChoice, ModelFamily, Observer, Scenario, Trial};
use super::{SearchOutcome, Transitions};
use crate::belief::Gaussian;
use crate::env::Dynamics;
use crate::error::{Error, Result};
use crate::graph::{Plan, Rollout, Strategy, pilco_graph, pilco_graph_with};
use crate::models::{
    BatchPrecision, Ensemble, Pnn, PnnOptions, TrainingOptions, TrajectorySampling,
};
use crate::node::{Evaluate, ExactMoments};
use crate::optim::Minimum;
use crate::planners::{
    ActionBox, Cem, CemConfig, Mppi, MppiConfig, ParticleCost, Planner, RandomShooting,
};
use crate::policies::OpenLoop;
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The learned dynamics model PETS plans on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum PetsModel {
    /// K probabilistic networks ([`Pnn`]), each trained on its own bootstrap
    /// resample of the transitions from fresh weights, particles assigned to members
    /// by `sampling`.
    PnnEnsemble {
        /// K, the ensemble size.
        members: usize,
        /// Each network's shape and training.
        network: PnnOptions,
        /// At least this many Adam steps per fit: the epochs are raised to reach it
        /// while the data are few (40 transitions after the first trial are two
        /// minibatches an epoch).
        min_gradient_steps: usize,
        /// TS∞ (a member per particle for the whole rollout) or TS1.
        sampling: TrajectorySampling,
        /// The arithmetic of the networks' batch forward pass in the planner's
        /// rollouts (f32 is PETS's own; absent in a stored configuration: f64).
        #[serde(default)]
        precision: BatchPrecision,
    },
    /// The full GP of PILCO, FITC past `sparse_above` transitions; particles drawn
    /// with fantasy data.
    Gp {
        /// Past this many transitions the model is FITC …
        sparse_above: usize,
        /// … with this many inducing inputs.
        inducing: usize,
        /// Hyper-parameter training.
        training: TrainingOptions,
    },
}

impl PetsModel {
    /// PETS's model: 5 networks, TS∞, at least 2000 Adam steps per fit, each network
    /// `hidden` swish layers wide (PETS's cart-pole used 3 × 500; 3 × 200 is the
    /// benchmark's), rolled out in f32 as PETS's code does (training stays f64).
    pub fn pnn_ensemble(hidden: Vec<usize>) -> Self {
        PetsModel::PnnEnsemble {
            members: 5,
            network: PnnOptions {
                hidden,
                ..PnnOptions::default()
            },
            min_gradient_steps: 2000,
            sampling: TrajectorySampling::TsInf,
            precision: BatchPrecision::Single,
        }
    }

    /// The GP as PILCO fits it (FITC with 300 inducing inputs past 700 transitions).
    pub fn gp() -> Self {
        PetsModel::Gp {
            sparse_above: 700,
            inducing: 300,
            training: TrainingOptions::default(),
        }
    }
}

/// The sampling planner and its settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum PlannerChoice {
    /// The cross-entropy method (PETS's).
    Cem(CemConfig),
    /// Model-predictive path-integral control.
    Mppi(MppiConfig),
    /// Random shooting with this many candidates per re-plan.
    RandomShooting {
        /// Candidates per re-plan.
        candidates: usize,
    },
}

impl PlannerChoice {
    /// The planner in `space`.
    pub fn build(&self, space: ActionBox) -> Result<Box<dyn Planner>> {
        Ok(match self {
            PlannerChoice::Cem(c) => Box::new(Cem::new(space, c.clone())?),
            PlannerChoice::Mppi(c) => Box::new(Mppi::new(space, c.clone())?),
            PlannerChoice::RandomShooting { candidates } => {
                Box::new(RandomShooting::new(space, *candidates)?)
            }
        })
    }
}

/// PETS's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PetsConfig {
    /// The model.
    pub model: PetsModel,
    /// The planner.
    pub planner: PlannerChoice,
    /// The planning horizon H (control steps).
    pub horizon: usize,
    /// Particles per candidate (PETS: 20).
    pub particles: usize,
}

impl Default for PetsConfig {
    /// PETS: a 5-network ensemble of 3 × 100 units with TS∞, CEM with PETS's settings
    /// (400 candidates, 40 elites, 5 iterations), 20 particles, H = 20 (2 s of the
    /// cart-pole: the swing-up takes about 1.5 s). 3 × 100 rather than the
    /// benchmark's 3 × 200: a cart-pole re-plan costs 1.8 s with it against 4.4 s,
    /// and it learnt the swing-up by trial 3 on seed 1.
    fn default() -> Self {
        PetsConfig {
            model: PetsModel::pnn_ensemble(vec![100, 100, 100]),
            planner: PlannerChoice::Cem(CemConfig::default()),
            horizon: 20,
            particles: 20,
        }
    }
}

/// What PETS keeps between trials.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PetsState {
    /// All transitions so far.
    pub data: Transitions,
    /// The last GP's log hyper-parameters (warm start of the next fit).
    pub model_log_hyp: Option<DMatrix<f64>>,
    /// The last sparse GP's inducing inputs.
    pub inducing: Option<DMatrix<f64>>,
}

/// PETS on a [`Scenario`].
#[derive(Debug, Clone)]
pub struct Pets<D, C> {
    /// The task.
    pub scenario: Scenario<D, C>,
    /// The settings.
    pub config: PetsConfig,
    state: PetsState,
}

impl<D, C> Pets<D, C>
where
    D: Dynamics + Clone,
    C: ExactMoments + Evaluate + Clone + Send + Sync + std::fmt::Debug + 'static,
{
    /// PETS with empty data.
    pub fn new(scenario: Scenario<D, C>, config: PetsConfig) -> Self {
        Pets {
            scenario,
            config,
            state: PetsState::default(),
        }
    }

    /// Fits the model on all transitions and compiles the planning plan on it.
    fn fit_plan(&mut self, rng: &mut StdRng) -> Result<Plan> {
        let scenario = &self.scenario;
        let layout = &scenario.layout;
        let block = scenario.max_u.len();
        let actions = OpenLoop::new(layout.policy_inputs.len(), DVector::zeros(block))?;
        let cost = scenario.cost.clone();
        let st = &mut self.state;
        let mut g = match &self.config.model {
            PetsModel::PnnEnsemble {
                members,
                network,
                min_gradient_steps,
                sampling,
                precision,
            } => {
                let (inputs, targets) = st.data.model_data(layout)?;
                let per_epoch = inputs.nrows().div_ceil(network.batch_size.max(1));
                let options = PnnOptions {
                    epochs: network
                        .epochs
                        .max(min_gradient_steps.div_ceil(per_epoch.max(1))),
                    ..network.clone()
                };
                let mut seeded = StdRng::seed_from_u64(rng.random());
                let ensemble = Ensemble::fit_bootstrap(
                    *members,
                    &inputs,
                    &targets,
                    &mut seeded,
                    |x, y, r| {
                        Pnn::fit(x, y, &options, r)
                            .map(|(net, _)| net.with_batch_precision(*precision))
                    },
                )?
                .with_sampling(*sampling);
                pilco_graph_with(layout, actions, cost, |g, input| {
                    g.point_node("dynamics", ensemble, input)
                })?
            }
            PetsModel::Gp {
                sparse_above,
                inducing,
                training,
            } => {
                let choice = ModelChoice {
                    family: ModelFamily::Gp,
                    sparse_above: *sparse_above,
                    inducing: *inducing,
                    training,
                };
                let warm = (&mut st.model_log_hyp, &mut st.inducing);
                let model = DynamicsModel::refit(&st.data, layout, choice, warm, rng)?;
                pilco_graph(layout, actions, model, cost)?
            }
        };
        g.mark_per_step("policy", self.config.horizon)?;
        g.compile(&[Strategy::Exact, Strategy::Linearize])
    }
}

impl<D, C> Algorithm for Pets<D, C>
where
    D: Dynamics + Clone,
    C: ExactMoments + Evaluate + Clone + Send + Sync + std::fmt::Debug + 'static,
{
    type State = PetsState;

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
        let plan = self.fit_plan(rng)?;
        let model_seconds = clock.elapsed().as_secs_f64();

        observer.phase(trial, "planning at every step");
        let (horizon, particles) = (self.config.horizon, self.config.particles);
        let block = self.scenario.max_u.len();
        let mut planner = self
            .config
            .planner
            .build(ActionBox::symmetric(horizon, &self.scenario.max_u)?)?;
        observer.optimisation_started(0, self.scenario.horizon);
        let mut seconds = Vec::new();
        let mut evaluations = 0;
        let mut best = f64::INFINITY;
        let mut first: Option<(Vec<f64>, f64, Gaussian)> = None;
        let mut data = std::mem::take(&mut self.state.data);
        let this = &*self;
        let episode = this.scenario.run_episode(rng, &mut data, |obs, rng| {
            let clock = Instant::now();
            let x0 = this.scenario.measured_belief(obs)?;
            let cost = ParticleCost {
                plan: &plan,
                x0: &x0,
                horizon,
                particles,
                seed: rng.random(),
            };
            let chosen = planner.plan(&cost, rng)?;
            planner.shift();
            seconds.push(clock.elapsed().as_secs_f64());
            evaluations += chosen.evaluations;
            best = best.min(chosen.cost);
            observer.evaluation(chosen.cost, best);
            let u = chosen.first(block).to_vec();
            if first.is_none() {
                first = Some((chosen.actions, chosen.cost, x0));
            }
            Ok(u)
        });
        self.state.data = data;
        let episode = episode?;
        let (theta, value, x0) = first.ok_or_else(|| Error::Optimisation {
            reason: "the trial had no control step".into(),
        })?;
        // The first plan's prediction, on the particles it was chosen on (a fresh
        // seed: its own cost was the best of many noisy estimates).
        let predicted = plan.rollout_particles_at(&theta, &x0, horizon, particles, rng.random())?;
        let solved = self.scenario.solved(&episode.costs);
        let outcome = SearchOutcome {
            best: Minimum {
                x: theta,
                value,
                iterations: seconds.len() as u64,
                evaluations,
                termination: format!(
                    "the first of {} re-plans ({evaluations} candidates over the trial)",
                    seconds.len()
                ),
                budget_exhausted: false,
            },
            minima: Vec::new(),
            iterations: seconds.len() as u64,
            notes: Vec::new(),
            prediction: Rollout {
                beliefs: predicted.beliefs,
                cost_mean: predicted.cost_mean,
                cost_var: predicted.cost_var,
                value: predicted.value,
            },
        };
        let plan_seconds = seconds.iter().sum();
        let mut result = Trial::learnt(
            trial,
            n,
            (model_seconds, plan_seconds),
            outcome,
            episode,
            solved,
        );
        result.replan_seconds = seconds;
        Ok(result)
    }

    fn state(&self) -> PetsState {
        self.state.clone()
    }

    fn restore(&mut self, state: PetsState) -> Result<()> {
        self.state = state;
        Ok(())
    }
}
