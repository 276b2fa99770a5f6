//! PILCO (Deisenroth & Rasmussen 2011) as an [`Algorithm`] over the engine: fit the
//! dynamics GP on all transitions so far, optimise the squashed RBF policy on the
//! exact-moment-matching J(θ) with L-BFGS and the engine's gradient, apply the policy
//! to the system, repeat.

use super::{Algorithm, Observer, Scenario, Trial, TrialSummary};
use crate::belief::Gaussian;
use crate::env::{Dynamics, OdeSystem, System};
use crate::error::{Error, Result};
use crate::graph::{Plan, Rollout, Strategy, pilco_graph};
use crate::models::{Gp, SparseGp, TrainingOptions};
use crate::node::{Evaluate, ExactMoments};
use crate::optim::{MinimizeOptions, Minimum, Objective, minimize};
use crate::policies::{RbfPolicy, Squashed};
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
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
    /// the policy search stalled at J ≈ 33 of 40 for nine trials; the parameter
    /// Jacobian's cost grows with the square of the basis, 50 would cost 1.5 s per
    /// J(θ) evaluation), L-BFGS for at most 150 iterations per start, stopping when an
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
            model_training: TrainingOptions {
                optimizer: MinimizeOptions {
                    max_iterations: 150,
                    ..MinimizeOptions::default()
                },
                ..TrainingOptions::default()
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

/// Observed transitions (x, u, x'), measurement noise included.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Transitions {
    /// States xₜ.
    pub states: Vec<Vec<f64>>,
    /// Actions uₜ.
    pub actions: Vec<Vec<f64>>,
    /// Successor states xₜ₊₁.
    pub next: Vec<Vec<f64>>,
}

impl Transitions {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    fn matrix(rows: &[Vec<f64>]) -> DMatrix<f64> {
        let c = rows.first().map_or(0, Vec::len);
        DMatrix::from_fn(rows.len(), c, |r, k| rows[r][k])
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

/// PILCO on a scenario.
#[derive(Debug, Clone)]
pub struct Pilco<D, C> {
    /// The task.
    pub scenario: Scenario<D, C>,
    /// The settings.
    pub config: PilcoConfig,
    state: PilcoState,
}

type Policy = Squashed<RbfPolicy>;

/// The policy's J(θ) and gradient, with every evaluation reported.
struct PolicyObjective<'a> {
    plan: Plan,
    x0: &'a Gaussian,
    horizon: usize,
    observer: RefCell<&'a mut dyn Observer>,
    best: RefCell<f64>,
}

impl Objective for PolicyObjective<'_> {
    fn value_and_gradient(&self, theta: &[f64]) -> Result<(f64, Vec<f64>)> {
        let (rollout, grad) = self
            .plan
            .rollout_with_gradient_at(theta, self.x0, self.horizon)?;
        let mut best = self.best.borrow_mut();
        if rollout.value < *best {
            *best = rollout.value;
        }
        self.observer.borrow_mut().evaluation(rollout.value, *best);
        Ok((rollout.value, grad))
    }
}

impl<D, C> Pilco<D, C>
where
    D: Dynamics + Clone,
    C: ExactMoments + Evaluate + Clone + Send + Sync + std::fmt::Debug + 'static,
{
    /// PILCO with empty data.
    pub fn new(scenario: Scenario<D, C>, config: PilcoConfig) -> Self {
        Pilco {
            scenario,
            config,
            state: PilcoState::default(),
        }
    }

    fn system(&self) -> &OdeSystem<D> {
        &self.scenario.system
    }

    /// A policy from θ ([`RbfPolicy`]'s parameter layout).
    fn policy(&self, theta: &[f64]) -> Result<Policy> {
        let (n, d, u) = self.policy_shape();
        let (h, c) = ((d + 2) * u, n * d);
        if theta.len() != h + c + n * u {
            return Err(Error::dims("policy parameters", h + c + n * u, theta.len()));
        }
        let rbf = RbfPolicy::new(
            DMatrix::from_column_slice(d + 2, u, &theta[..h]),
            DMatrix::from_column_slice(n, d, &theta[h..h + c]),
            DMatrix::from_column_slice(n, u, &theta[h + c..]),
        )?;
        Squashed::new(rbf, self.scenario.max_u.clone())
    }

    fn policy_shape(&self) -> (usize, usize, usize) {
        (
            self.config.basis_functions,
            self.scenario.layout.policy_inputs.len(),
            self.system().action_dim(),
        )
    }

    /// pilco's initialisation: centres drawn from the policy input's distribution at
    /// x₀, targets 0.1·N(0, 1), length-scales 1 (0.7 for sin/cos inputs).
    fn random_policy<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Vec<f64>> {
        let (n, d, u) = self.policy_shape();
        let layout = &self.scenario.layout;
        let d0 = layout.state_dim;
        let mut log_hyp = DMatrix::zeros(d + 2, u);
        for a in 0..u {
            for (k, &i) in layout.policy_inputs.iter().enumerate() {
                log_hyp[(k, a)] = if i >= d0 { 0.7f64.ln() } else { 0.0 };
            }
            log_hyp[(d + 1, a)] = 0.01f64.ln();
        }
        let mut centres = DMatrix::zeros(n, d);
        for r in 0..n {
            let x = self.system().reset(rng)?;
            let aug = layout.augment(&x);
            for (k, &i) in layout.policy_inputs.iter().enumerate() {
                centres[(r, k)] = aug[i];
            }
        }
        let targets = DMatrix::from_fn(n, u, |_, _| 0.1 * rng.sample::<f64, _>(StandardNormal));
        Ok(log_hyp
            .iter()
            .chain(centres.iter())
            .chain(targets.iter())
            .copied()
            .collect())
    }

    /// Runs one trial on the system: actions from `act` on the observed state.
    fn interact<R: Rng + ?Sized>(
        &mut self,
        rng: &mut R,
        mut act: impl FnMut(&[f64], &mut R) -> Result<Vec<f64>>,
    ) -> Result<Episode> {
        let sys = self.scenario.system.clone();
        let mut x = sys.reset(rng)?;
        let mut obs = sys.observe(&x, rng);
        let (mut states, mut actions, mut costs) = (vec![x.clone()], Vec::new(), Vec::new());
        for _ in 0..self.scenario.horizon {
            let u = act(&obs, rng)?;
            x = sys.step(&x, &u)?;
            let next_obs = sys.observe(&x, rng);
            let c = self
                .scenario
                .cost
                .evaluate(&DVector::from_column_slice(&x))?;
            costs.push(c.mean[0]);
            let data = &mut self.state.data;
            data.states
                .push(std::mem::replace(&mut obs, next_obs.clone()));
            data.actions.push(u.clone());
            data.next.push(next_obs);
            states.push(x.clone());
            actions.push(u);
        }
        Ok(Episode {
            states,
            actions,
            costs,
        })
    }

    fn solved(&self, costs: &[f64]) -> bool {
        let k = self.scenario.solved_steps.min(costs.len());
        k > 0
            && costs[costs.len() - k..]
                .iter()
                .all(|&c| c < self.scenario.solved_below)
    }

    /// Optimises the policy on the model `model` from the warm start and the random
    /// restarts; returns the best minimum, the total iterations and notes.
    fn optimise<G>(
        &self,
        model: &G,
        rng: &mut StdRng,
        observer: &mut dyn Observer,
    ) -> Result<(Minimum, u64, Vec<String>, Rollout)>
    where
        G: ExactMoments + Evaluate + Clone + Send + Sync + std::fmt::Debug + 'static,
    {
        let mut starts = Vec::new();
        if !self.state.policy.is_empty() {
            starts.push(self.state.policy.clone());
        }
        // Random restarts explore other policies while the task is unsolved.
        let restarts = if self.state.solved {
            0
        } else {
            self.config.restarts
        };
        while starts.len() < 1 + restarts {
            starts.push(self.random_policy(rng)?);
        }
        let x0 = self.system().initial().clone();
        let mut best: Option<Minimum> = None;
        let (mut iterations, mut notes) = (0, Vec::new());
        let mut restart = 0;
        while restart < starts.len() {
            let theta0 = starts[restart].clone();
            let plan = self.plan(model, &theta0)?;
            let budget = self.config.policy_optimizer.max_iterations as usize;
            observer.optimisation_started(restart, budget);
            let objective = PolicyObjective {
                plan,
                x0: &x0,
                horizon: self.scenario.horizon,
                observer: RefCell::new(&mut *observer),
                best: RefCell::new(f64::INFINITY),
            };
            match minimize(&objective, theta0, &self.config.policy_optimizer) {
                Ok(m) => {
                    iterations += m.iterations;
                    if !m.termination.contains("iterations") && !m.termination.contains("gradient")
                    {
                        notes.push(format!("start {restart}: {}", m.termination));
                    }
                    if best.as_ref().is_none_or(|b| m.value < b.value) {
                        best = Some(m);
                    }
                }
                Err(e) => {
                    notes.push(format!("start {restart} failed: {e}"));
                    // The previous policy may be unusable under the new model: a
                    // fresh random start takes its place (a few times at most).
                    if best.is_none() && restart < 3 + restarts {
                        starts.push(self.random_policy(rng)?);
                    }
                }
            }
            restart += 1;
        }
        let best = best.ok_or_else(|| Error::Optimisation {
            reason: format!("no policy start could be evaluated: {}", notes.join("; ")),
        })?;
        let prediction = self
            .plan(model, &best.x)?
            .rollout(&x0, self.scenario.horizon)?;
        Ok((best, iterations, notes, prediction))
    }

    /// The PILCO step graph with policy parameters θ (marked), compiled exact.
    fn plan<G>(&self, model: &G, theta: &[f64]) -> Result<Plan>
    where
        G: ExactMoments + Evaluate + Clone + Send + Sync + std::fmt::Debug + 'static,
    {
        let mut g = pilco_graph(
            &self.scenario.layout,
            self.policy(theta)?,
            model.clone(),
            self.scenario.cost.clone(),
        )?;
        g.mark("policy")?;
        g.compile(&[Strategy::Exact])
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
            let max_u = self.scenario.max_u.clone();
            let Episode {
                states,
                actions,
                costs,
            } = self.interact(rng, |_, rng| {
                Ok(max_u.iter().map(|&m| rng.random_range(-m..m)).collect())
            })?;
            let real_cost = costs.iter().sum();
            return Ok(Trial {
                summary: TrialSummary {
                    trial,
                    data_points: 0,
                    gp_seconds: 0.0,
                    policy_seconds: 0.0,
                    policy_iterations: 0,
                    predicted_cost: None,
                    predicted_cost_std: None,
                    real_cost,
                    solved: self.solved(&costs),
                },
                predicted: Vec::new(),
                states,
                actions,
                costs,
                notes: Vec::new(),
            });
        }
        let data = &self.state.data;
        let n = data.len();
        let (inputs, targets) = self.scenario.layout.model_data(
            &Transitions::matrix(&data.states),
            &Transitions::matrix(&data.actions),
            &Transitions::matrix(&data.next),
        )?;
        observer.phase(trial, "fitting the dynamics model");
        let clock = Instant::now();
        let warm = self
            .state
            .model_log_hyp
            .clone()
            .filter(|h| h.shape() == (inputs.ncols() + 2, targets.ncols()));
        let options = &self.config.model_training;
        let sparse = n > self.config.sparse_above;
        let inducing = self
            .state
            .inducing
            .clone()
            .filter(|z| z.shape() == (self.config.inducing, inputs.ncols()));
        let (fit, log_hyp) = if sparse {
            let (gp, _) = match (warm, inducing) {
                (Some(h), Some(z)) => SparseGp::fit_from(inputs, targets, &h, &z, options)?,
                _ => SparseGp::fit(inputs, targets, self.config.inducing, options, rng.random())?,
            };
            self.state.inducing = gp.data().induce.first().cloned();
            let h = gp.data().gp.log_hyp.clone();
            (Model::Sparse(gp), h)
        } else {
            let (gp, _) = match warm {
                Some(h) => Gp::fit_from(inputs, targets, &h, options)?,
                None => Gp::fit(inputs, targets, options)?,
            };
            let h = gp.data().log_hyp.clone();
            (Model::Full(gp), h)
        };
        let gp_seconds = clock.elapsed().as_secs_f64();
        self.state.model_log_hyp = Some(log_hyp);

        observer.phase(trial, "optimising the policy");
        let clock = Instant::now();
        let (best, iterations, notes, prediction) = match &fit {
            Model::Full(gp) => self.optimise(gp, rng, observer)?,
            Model::Sparse(gp) => self.optimise(gp, rng, observer)?,
        };
        let policy_seconds = clock.elapsed().as_secs_f64();
        self.state.policy = best.x.clone();
        observer.phase(trial, "applying the policy");
        let policy = self.policy(&best.x)?;
        let layout = self.scenario.layout.clone();
        let Episode {
            states,
            actions,
            costs,
        } = self.interact(rng, |obs, _| {
            let aug = layout.augment(obs);
            let x = DVector::from_iterator(
                layout.policy_inputs.len(),
                layout.policy_inputs.iter().map(|&i| aug[i]),
            );
            Ok(policy.evaluate(&x)?.mean.iter().copied().collect())
        })?;
        self.state.solved = self.solved(&costs);
        Ok(Trial {
            summary: TrialSummary {
                trial,
                data_points: n,
                gp_seconds,
                policy_seconds,
                policy_iterations: iterations,
                predicted_cost: Some(prediction.value),
                predicted_cost_std: Some(prediction.cost_var.iter().sum::<f64>().max(0.0).sqrt()),
                real_cost: costs.iter().sum(),
                solved: self.solved(&costs),
            },
            predicted: prediction.beliefs,
            states,
            actions,
            costs,
            notes,
        })
    }

    fn state(&self) -> PilcoState {
        self.state.clone()
    }

    fn restore(&mut self, state: PilcoState) -> Result<()> {
        let (n, d, u) = self.policy_shape();
        let want = (d + 2) * u + n * d + n * u;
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

/// The real states, actions and step costs of one trial.
struct Episode {
    states: Vec<Vec<f64>>,
    actions: Vec<Vec<f64>>,
    costs: Vec<f64>,
}

/// The dynamics model of a trial.
enum Model {
    Full(Gp),
    Sparse(SparseGp),
}
