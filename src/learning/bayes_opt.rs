//! Bayesian optimisation of controller parameters as an [`Algorithm`]: one
//! experiment per trial, chosen by an acquisition function on a GP surrogate of the
//! map θ ↦ measured cost.

use super::experiment::{check_observations, measure};
use super::{Algorithm, Experiment, Incumbent, Observation, Observer, Trial, TrialSummary};
use crate::bayesopt::{
    Acquisition, AcquisitionFunction, AcquisitionSearch, ParamBox, Surrogate, latin_hypercube,
    maximise,
};
use crate::error::{Error, Result};
use crate::models::TrainingOptions;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Settings of [`BayesOpt`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BayesOptConfig {
    /// Experiments of the Latin-hypercube initial design (`None`: 2 per parameter, at
    /// least 3).
    pub initial_design: Option<usize>,
    /// Latin hypercubes drawn to pick the most spread-out one from (default 20).
    pub design_candidates: usize,
    /// The acquisition function (default noisy expected improvement).
    pub acquisition: Acquisition,
    /// How the acquisition is maximised.
    pub search: AcquisitionSearch,
    /// The surrogate's hyper-parameter training.
    pub training: TrainingOptions,
}

impl Default for BayesOptConfig {
    fn default() -> Self {
        BayesOptConfig {
            initial_design: None,
            design_candidates: 20,
            acquisition: Acquisition::default(),
            search: AcquisitionSearch::default(),
            training: TrainingOptions::default(),
        }
    }
}

/// What a checkpoint of [`BayesOpt`] holds.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BayesOptState {
    /// The initial design in unit-cube coordinates (drawn in the first trial).
    pub design: Vec<Vec<f64>>,
    /// Every experiment so far.
    pub observations: Vec<Observation>,
    /// The surrogate's last log hyper-parameters (the next fit's warm start).
    pub log_hyp: Option<Vec<f64>>,
    /// The incumbent after every experiment.
    pub incumbents: Vec<Incumbent>,
}

/// Bayesian optimisation of θ in a box from experiments alone (no model of the
/// system, no analytic cost): a Latin-hypercube design first, then every trial fits
/// a GP [`Surrogate`] to the costs so far (inputs scaled to the unit cube, costs
/// standardised, hyper-parameters refit every trial from the last ones and from
/// pilco-matlab's starting point, the better kept), maximises the acquisition with
/// multi-start L-BFGS inside the box, and runs the experiment there. The incumbent
/// is the observed θ with the lowest posterior mean, not the luckiest noisy cost.
///
/// ```
/// use propel::bayesopt::ParamBox;
/// use propel::learning::{BayesOpt, BayesOptConfig, Outcome, Runner, Silent};
/// let bowl = |theta: &[f64], _: &mut rand::rngs::StdRng| {
///     let cost = (theta[0] - 0.5).powi(2) + (theta[1] + 1.0).powi(2);
///     Ok(Outcome { cost, solved: cost < 1e-2, episode: None })
/// };
/// let space = ParamBox::symmetric(&[2.0, 2.0])?;
/// let mut bo = BayesOpt::new(space, bowl, BayesOptConfig::default());
/// Runner::new(1, 14).run(&mut bo, &mut Silent)?;
/// assert!(bo.observations().iter().any(|o| o.solved));
/// # Ok::<(), propel::Error>(())
/// ```
pub struct BayesOpt<E> {
    space: ParamBox,
    experiment: E,
    config: BayesOptConfig,
    state: BayesOptState,
}

impl<E: Experiment> BayesOpt<E> {
    /// Optimises over `space` by running `experiment`.
    pub fn new(space: ParamBox, experiment: E, config: BayesOptConfig) -> Self {
        BayesOpt {
            space,
            experiment,
            config,
            state: BayesOptState::default(),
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

    /// The experiments of the initial design.
    pub fn initial_design_size(&self) -> usize {
        self.config
            .initial_design
            .unwrap_or(2 * self.space.dim())
            .max(3)
    }

    /// The settings.
    pub fn config(&self) -> &BayesOptConfig {
        &self.config
    }

    fn unit_points(&self) -> Result<(Vec<Vec<f64>>, Vec<f64>)> {
        let u = self
            .state
            .observations
            .iter()
            .map(|o| self.space.to_unit(&o.theta))
            .collect::<Result<Vec<_>>>()?;
        let y = self.state.observations.iter().map(|o| o.cost).collect();
        Ok((u, y))
    }

    /// The surrogate of the experiments so far under the last fitted
    /// hyper-parameters (none before the first fit).
    pub fn surrogate(&self) -> Result<Option<Surrogate>> {
        let Some(hyp) = &self.state.log_hyp else {
            return Ok(None);
        };
        let (u, y) = self.unit_points()?;
        Surrogate::with_log_hyp(&u, &y, hyp).map(Some)
    }

    /// Refits the surrogate ([`Surrogate::refit`]) and keeps its hyper-parameters.
    fn refit(&mut self) -> Result<Surrogate> {
        let (u, y) = self.unit_points()?;
        let (s, _) =
            Surrogate::refit(&u, &y, self.state.log_hyp.as_deref(), &self.config.training)?;
        self.state.log_hyp = Some(s.log_hyp());
        Ok(s)
    }

    /// The observed θ with the lowest posterior mean under `surrogate`.
    fn incumbent_of(&self, surrogate: &Surrogate) -> Result<Incumbent> {
        let mut best: Option<(f64, &Observation)> = None;
        for o in &self.state.observations {
            let m = surrogate.predict(&self.space.to_unit(&o.theta)?)?.means[0];
            if best.is_none_or(|(b, _)| m < b) {
                best = Some((m, o));
            }
        }
        let (m, o) =
            best.ok_or_else(|| Error::invalid("Bayesian optimisation", "no experiment yet"))?;
        Ok(Incumbent {
            experiments: self.state.observations.len(),
            theta: o.theta.clone(),
            cost: surrogate.to_cost(m),
        })
    }
}

impl<E: Experiment> Algorithm for BayesOpt<E> {
    type State = BayesOptState;

    fn trial(
        &mut self,
        trial: usize,
        rng: &mut StdRng,
        observer: &mut dyn Observer,
    ) -> Result<Trial> {
        if self.state.design.is_empty() {
            self.state.design = latin_hypercube(
                self.initial_design_size(),
                self.space.dim(),
                self.config.design_candidates,
                rng,
            )?;
        }
        let k = self.state.observations.len();
        let mut summary = TrialSummary {
            trial,
            data_points: k,
            gp_seconds: 0.0,
            policy_seconds: 0.0,
            policy_iterations: 0,
            predicted_cost: None,
            predicted_cost_std: None,
            real_cost: 0.0,
            solved: false,
        };
        let u = if let Some(u) = self.state.design.get(k) {
            u.clone()
        } else {
            let s = self.surrogate()?.ok_or_else(|| {
                Error::invalid(
                    "Bayesian optimisation",
                    "no surrogate after the initial design",
                )
            })?;
            observer.phase(trial, "maximising the acquisition");
            let start = Instant::now();
            let a = AcquisitionFunction::new(self.config.acquisition, &s, rng)?;
            let around = match self.state.incumbents.last() {
                Some(i) => vec![self.space.to_unit(&i.theta)?],
                None => Vec::new(),
            };
            let value = |p: &[f64]| a.value_and_gradient(p);
            let m = maximise(&value, self.space.dim(), &around, &self.config.search, rng)?;
            let p = s.predict(&m.u)?;
            summary.predicted_cost = Some(s.to_cost(p.means[0]));
            summary.predicted_cost_std = Some(s.to_cost_variance(p.variance.max(0.0)).sqrt());
            summary.policy_iterations = m.iterations;
            summary.policy_seconds = start.elapsed().as_secs_f64();
            m.u
        };
        let theta = self.space.from_unit(&u)?;
        observer.phase(trial, "running the experiment");
        let outcome = measure(&self.experiment, &theta, rng)?;
        self.state.observations.push(Observation {
            theta: theta.clone(),
            cost: outcome.cost,
            solved: outcome.solved,
        });
        let incumbent = if self.state.observations.len() >= 2 {
            observer.phase(trial, "fitting the surrogate");
            let start = Instant::now();
            let s = self.refit()?;
            summary.gp_seconds = start.elapsed().as_secs_f64();
            self.incumbent_of(&s)?
        } else {
            Incumbent {
                experiments: 1,
                theta,
                cost: outcome.cost,
            }
        };
        self.state.incumbents.push(incumbent);
        summary.real_cost = outcome.cost;
        summary.solved = outcome.solved;
        Ok(Trial::measured(
            summary,
            outcome.episode.unwrap_or_default(),
        ))
    }

    fn state(&self) -> BayesOptState {
        self.state.clone()
    }

    fn restore(&mut self, state: BayesOptState) -> Result<()> {
        check_observations(&self.space, &state.observations)?;
        if let Some(h) = &state.log_hyp
            && h.len() != self.space.dim() + 2
        {
            return Err(Error::dims(
                "saved surrogate log hyper-parameters",
                self.space.dim() + 2,
                h.len(),
            ));
        }
        self.state = state;
        Ok(())
    }
}
