//! GP-MPC (Kamthe & Deisenroth, AISTATS 2018) as an [`Algorithm`] over the engine:
//! the same dynamics GP, moment matching, gradients and runner as [`Pilco`](super::Pilco),
//! but instead of a feedback policy an open-loop action sequence re-planned at every
//! control step from the measured state ([`RecedingHorizon`]), and state constraints
//! as chance constraints on the predicted beliefs.
//!
//! Per trial: fit the GP on all transitions so far (warm-started), build the PILCO step
//! graph with a squashed [`OpenLoop`] action marked per step, and run the system with
//! the controller that, at every step, plans H actions from N(observed state,
//! measurement noise), applies the first and shifts the rest as the next warm start.
//! The variants ([`MpcVariant`]) are configuration of this one program.

use super::{
    Algorithm, BoundPenalty, DynamicsModel, ModelChoice, Observer, RANDOM_RESTARTED, RESTARTED,
    RecedingHorizon, Scenario, SearchOutcome, StateConstraints, Transitions, Trial, first_action,
    shift_blocks,
};
use crate::belief::Gaussian;
use crate::env::Dynamics;
use crate::error::{Error, Result};
use crate::graph::{BeliefObjective, Plan, Strategy, pilco_graph};
use crate::models::TrainingOptions;
use crate::node::{Evaluate, ExactMoments};
use crate::optim::MinimizeOptions;
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Which GP-MPC: how much uncertainty the plan sees and what the constraint bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MpcVariant {
    /// GP-MPC-Var: beliefs propagated by exact moment matching, the state bound as a
    /// chance constraint on every predicted marginal.
    Var,
    /// GP-MPC-Mean: beliefs propagated as in `Var`, the bound on the predicted means
    /// only.
    Mean,
    /// Zero-Var: no uncertainty at all — the GP's posterior mean as a deterministic
    /// model ([`GpMean`](crate::models::GpMean) on all transitions with the fitted hyper-parameters, also
    /// past `sparse_above`) from the observed state taken as exact, the bound on the
    /// states. Its adjoint refactorises the n×n Gram matrices at every step (O(n³)).
    ZeroVar,
}

/// GP-MPC's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GpMpcConfig {
    /// The variant.
    pub variant: MpcVariant,
    /// The planning horizon H (control steps).
    pub horizon: usize,
    /// L-BFGS settings of a re-plan from the shifted warm start.
    pub replan: MinimizeOptions,
    /// The iteration budget of a trial's first plan (warm-started from the last
    /// trial's first plan, which saw another model).
    pub first_iterations: u64,
    /// The state bound and its penalty, if any: chance constraints under `Var`,
    /// mean constraints under `Mean` and `ZeroVar`.
    pub constraint: Option<BoundPenalty>,
    /// Past this many transitions the model is FITC …
    pub sparse_above: usize,
    /// … with this many inducing inputs.
    pub inducing: usize,
    /// GP hyper-parameter training.
    pub model_training: TrainingOptions,
    /// Whether the model is conditioned on every transition of the trial as it is
    /// observed (hyper-parameters fixed, [`DynamicsModel::condition`]), so that each
    /// re-plan sees the data up to its step; otherwise the model stays as fitted
    /// before the trial. FITC models are never conditioned.
    #[serde(default)]
    pub condition_within_trial: bool,
    /// Random starts of a re-plan that neither the shifted warm start nor zero
    /// actions can move ([`RecedingHorizon::random_starts`]); 0 (the default) for
    /// none: GP-MPC's measured figures were taken without, and on the cart-pole the
    /// zero-action restart was enough for it, whose first trial is random.
    #[serde(default)]
    pub random_starts: usize,
}

impl Default for GpMpcConfig {
    /// GP-MPC-Var without a bound; H = 10 (1 s of the cart-pole); 20 L-BFGS
    /// iterations per re-plan (stopping earlier when an iteration gains less than
    /// 1e-4), 100 for a trial's first plan; the model as PILCO's.
    ///
    /// H = 10 rather than 20: an open-loop plan cannot count on later feedback, so
    /// over 2 s the predicted spread of a balanced pole makes balancing look no
    /// better than letting it fall and swinging it round again, and the controller
    /// did that. From seed 1's first 240 transitions, five trials from fresh initial
    /// states kept the pole up after the swing-up in 4 of 5 with H = 10, 2 of 3 with
    /// H = 15 and 1 of 4 with H = 20 (2 of 3 with H = 20 and 100 iterations per
    /// re-plan, at 5× the budget: the objective more than the budget). One second is
    /// enough to see the swing-up once the model has seen it; before, the first
    /// plan's J is flat at H and the re-plans find it step by step.
    fn default() -> Self {
        GpMpcConfig {
            variant: MpcVariant::Var,
            horizon: 10,
            replan: MinimizeOptions {
                max_iterations: 20,
                tolerance_cost: 1e-4,
                retries: 1,
                ..MinimizeOptions::default()
            },
            first_iterations: 100,
            constraint: None,
            sparse_above: 700,
            inducing: 300,
            model_training: TrainingOptions::default(),
            condition_within_trial: false,
            random_starts: 0,
        }
    }
}

impl GpMpcConfig {
    /// The belief objective of the variant: both sides of the bound as chance
    /// constraints (`Var`) or as mean constraints; nothing without a bound.
    pub fn constraints(&self) -> Result<StateConstraints> {
        match (self.constraint, self.variant) {
            (None, _) => Ok(StateConstraints::None),
            (Some(c), MpcVariant::Var) => c.chance(),
            (Some(c), MpcVariant::Mean | MpcVariant::ZeroVar) => c.mean(),
        }
    }

    /// L-BFGS settings of a trial's first plan: [`replan`](Self::replan)'s with
    /// [`first_iterations`](Self::first_iterations).
    pub fn first_options(&self) -> MinimizeOptions {
        MinimizeOptions {
            max_iterations: self.first_iterations,
            ..self.replan.clone()
        }
    }

    /// The receding-horizon planner of these settings (horizon, random starts) on
    /// `plan` with the belief objective `objective` and the L-BFGS settings
    /// `options` ([`replan`](Self::replan) or [`first_options`](Self::first_options)).
    pub fn planner<'a, O: BeliefObjective + ?Sized>(
        &self,
        plan: &'a Plan,
        objective: &'a O,
        options: &'a MinimizeOptions,
    ) -> RecedingHorizon<'a, O> {
        RecedingHorizon {
            plan,
            horizon: self.horizon,
            objective,
            options,
            random_starts: self.random_starts,
        }
    }

    fn model_choice(&self) -> ModelChoice<'_> {
        ModelChoice {
            family: super::ModelFamily::Gp,
            sparse_above: self.sparse_above,
            inducing: self.inducing,
            training: &self.model_training,
        }
    }
}

/// What GP-MPC keeps between trials.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GpMpcState {
    /// All transitions so far.
    pub data: Transitions,
    /// The last model's log hyper-parameters (warm start of the next fit).
    pub model_log_hyp: Option<DMatrix<f64>>,
    /// The last sparse model's inducing inputs.
    pub inducing: Option<DMatrix<f64>>,
    /// The last trial's first plan θ (H blocks): the next trial's first warm start
    /// (the zero sequence before the first: a random one, v uniform in ±1, solved
    /// later on seeds 1–5 — trials 6, 6, none in 6, 2 and 4 against 3, 6, 2, 4 and 6).
    pub first_plan: Vec<f64>,
}

/// GP-MPC on a [`Scenario`].
#[derive(Debug, Clone)]
pub struct GpMpc<D, C> {
    /// The task.
    pub scenario: Scenario<D, C>,
    /// The settings.
    pub config: GpMpcConfig,
    state: GpMpcState,
}

impl<D, C> GpMpc<D, C>
where
    D: Dynamics + Clone,
    C: ExactMoments + Evaluate + Clone + Send + Sync + std::fmt::Debug + 'static,
{
    /// GP-MPC with empty data.
    pub fn new(scenario: Scenario<D, C>, config: GpMpcConfig) -> Self {
        GpMpc {
            scenario,
            config,
            state: GpMpcState::default(),
        }
    }

    /// The planning plan on `model`: the PILCO step with the action sequence marked
    /// per step; under `ZeroVar` the dynamics are the GP's posterior mean.
    fn plan(&self, model: DynamicsModel) -> Result<Plan> {
        let (layout, cost) = (&self.scenario.layout, self.scenario.cost.clone());
        let mut g = match self.config.variant {
            MpcVariant::Var | MpcVariant::Mean => {
                pilco_graph(layout, self.scenario.open_loop_actions()?, model, cost)?
            }
            MpcVariant::ZeroVar => {
                let mean = model.posterior_mean()?;
                pilco_graph(layout, self.scenario.open_loop_actions()?, mean, cost)?
            }
        };
        g.mark_per_step("policy", self.config.horizon)?;
        g.compile(&[Strategy::Exact])
    }

    /// The planning belief at an observation: N(obs, measurement noise), or exact
    /// under `ZeroVar`.
    fn belief(&self, obs: &[f64]) -> Result<Gaussian> {
        match self.config.variant {
            MpcVariant::ZeroVar => Gaussian::new(
                DVector::from_column_slice(obs),
                DMatrix::zeros(obs.len(), obs.len()),
            ),
            _ => self.scenario.measured_belief(obs),
        }
    }
}

impl<D, C> Algorithm for GpMpc<D, C>
where
    D: Dynamics + Clone,
    C: ExactMoments + Evaluate + Clone + Send + Sync + std::fmt::Debug + 'static,
{
    type State = GpMpcState;

    fn trial(
        &mut self,
        trial: usize,
        rng: &mut StdRng,
        observer: &mut dyn Observer,
    ) -> Result<Trial> {
        let scenario = &self.scenario;
        if trial == 0 {
            observer.phase(trial, "random actions");
            return scenario.explore(trial, rng, &mut self.state.data);
        }
        let n = self.state.data.len();
        observer.phase(trial, "fitting the dynamics model");
        let clock = Instant::now();
        let st = &mut self.state;
        let model = DynamicsModel::refit(
            &st.data,
            &scenario.layout,
            self.config.model_choice(),
            (&mut st.model_log_hyp, &mut st.inducing),
            rng,
        )?;
        let gp_seconds = clock.elapsed().as_secs_f64();

        observer.phase(trial, "planning at every step");
        let plan = self.plan(model.clone())?;
        let objective = self.config.constraints()?;
        let block = scenario.max_u.len();
        let actions = self.scenario.open_loop_actions()?;
        let first_options = self.config.first_options();
        let mut controller = Controller {
            warm: match self.state.first_plan.len() == plan.params().len() {
                true => self.state.first_plan.clone(),
                false => plan.params().to_vec(),
            },
            block,
            seconds: Vec::new(),
            iterations: 0,
            notes: Vec::new(),
            first: None,
            best: f64::INFINITY,
            restarted: 0,
            randomly_restarted: 0,
            model,
            last: None,
        };
        observer.optimisation_started(0, scenario.horizon);
        let mut data = std::mem::take(&mut self.state.data);
        let this = &*self;
        // The plan on the model conditioned on the trial's transitions so far, once
        // there are any (with `condition_within_trial`).
        let mut conditioned = None;
        let episode = this.scenario.run_episode(rng, &mut data, |obs, _| {
            let clock = Instant::now();
            if this.config.condition_within_trial
                && let Some(p) = controller.condition(this, obs)?
            {
                conditioned = Some(p);
            }
            let x = this.belief(obs)?;
            let options = match controller.first {
                None => &first_options,
                Some(_) => &this.config.replan,
            };
            let planner =
                this.config
                    .planner(conditioned.as_ref().unwrap_or(&plan), &objective, options);
            let theta = controller.step(&planner, &x, observer, clock)?;
            // The open-loop action reads no state: any point of its input size.
            let u = first_action(&actions, &theta)?;
            controller.last = Some((obs.to_vec(), u.clone()));
            Ok(u)
        });
        self.state.data = data;
        let episode = episode?;
        if controller.restarted > 0 {
            controller.notes.push(format!(
                "{} re-plans could not move from the shifted plan (saturated actions) and \
                 were re-planned from zero actions",
                controller.restarted
            ));
        }
        if controller.randomly_restarted > 0 {
            controller.notes.push(format!(
                "{} re-plans could not move from the shifted plan nor from zero actions \
                 and were re-planned from a random start",
                controller.randomly_restarted
            ));
        }
        let (theta, x0) = controller.first.take().ok_or_else(|| Error::Optimisation {
            reason: "the trial had no control step".into(),
        })?;
        let planner = self.config.planner(&plan, &objective, &first_options);
        let predicted = planner.predict(&theta.x, &x0)?;
        self.state.first_plan = theta.x.clone();
        let solved = self.scenario.solved(&episode.costs);
        let outcome = SearchOutcome {
            best: theta,
            minima: Vec::new(),
            iterations: controller.iterations,
            notes: controller.notes,
            prediction: predicted.rollout,
        };
        let plan_seconds = controller.seconds.iter().sum();
        let mut result = Trial::learnt(
            trial,
            n,
            (gp_seconds, plan_seconds),
            outcome,
            episode,
            solved,
        );
        result.replan_seconds = controller.seconds;
        Ok(result)
    }

    fn state(&self) -> GpMpcState {
        self.state.clone()
    }

    fn restore(&mut self, state: GpMpcState) -> Result<()> {
        self.state = state;
        Ok(())
    }
}

/// The receding-horizon loop's memory within a trial.
struct Controller {
    /// The next re-plan's warm start.
    warm: Vec<f64>,
    /// Actions per step.
    block: usize,
    /// Seconds of every re-plan.
    seconds: Vec<f64>,
    /// L-BFGS iterations of all re-plans.
    iterations: u64,
    notes: Vec<String>,
    /// The first plan and the belief it started from.
    first: Option<(crate::optim::Minimum, Gaussian)>,
    best: f64,
    /// Re-plans whose warm start could not move, re-planned from zero actions.
    restarted: usize,
    /// Re-plans that moved from neither, re-planned from a random start.
    randomly_restarted: usize,
    /// The model the current plan was compiled on.
    model: DynamicsModel,
    /// The last observation and the action applied there.
    last: Option<(Vec<f64>, Vec<f64>)>,
}

impl Controller {
    /// Conditions the model on the transition that ended at `obs` (from the last
    /// observation and action) and returns the plan compiled on it. A model that
    /// cannot be conditioned (FITC, or a transition the factorisation rejects) is
    /// kept (`None`), and for the latter the notes say so.
    fn condition<D, C>(&mut self, mpc: &GpMpc<D, C>, obs: &[f64]) -> Result<Option<Plan>>
    where
        D: Dynamics + Clone,
        C: ExactMoments + Evaluate + Clone + Send + Sync + std::fmt::Debug + 'static,
    {
        let Some((x, u)) = self.last.take() else {
            return Ok(None);
        };
        let mut step = Transitions::default();
        step.push(x, u, obs.to_vec());
        let (inputs, targets) = step.model_data(&mpc.scenario.layout)?;
        match self.model.condition(&inputs, &targets) {
            Ok(Some(model)) => {
                let plan = mpc.plan(model.clone())?;
                self.model = model;
                Ok(Some(plan))
            }
            Ok(None) => Ok(None),
            Err(e) => {
                self.notes.push(format!(
                    "step {}: the model was not conditioned on the last transition ({e})",
                    self.seconds.len()
                ));
                Ok(None)
            }
        }
    }

    /// Re-plans from `x` and returns the plan to apply; a re-plan that fails keeps the
    /// shifted warm start (and says so in the notes). The step's time counts from
    /// `clock` (started before any conditioning of the model).
    fn step<O: BeliefObjective + ?Sized>(
        &mut self,
        planner: &RecedingHorizon<'_, O>,
        x: &Gaussian,
        observer: &mut dyn Observer,
        clock: Instant,
    ) -> Result<Vec<f64>> {
        let found = planner.replan(x, self.warm.clone());
        self.seconds.push(clock.elapsed().as_secs_f64());
        let theta = match found {
            Ok(m) => {
                self.iterations += m.iterations;
                if m.termination.ends_with(RESTARTED) {
                    self.restarted += 1;
                }
                if m.termination.ends_with(RANDOM_RESTARTED) {
                    self.randomly_restarted += 1;
                }
                self.best = self.best.min(m.value);
                observer.evaluation(m.value, self.best);
                let theta = m.x.clone();
                if self.first.is_none() {
                    self.first = Some((m, x.clone()));
                }
                theta
            }
            Err(e) => {
                self.notes.push(format!(
                    "step {}: re-plan failed ({e}); applied the shifted plan",
                    self.seconds.len() - 1
                ));
                self.warm.clone()
            }
        };
        self.warm = shift_blocks(&theta, self.block)?;
        Ok(theta)
    }
}
