//! Learning from interaction: an [`Algorithm`] runs one trial at a time, a [`Runner`]
//! owns the loop (seed, number of trials, time limit), tells [`Observer`]s what
//! happens and writes a checkpoint after every trial, from which a run continues
//! exactly (written atomically, versioned, the trial before kept beside it; the
//! caller's settings ride along in [`Runner::settings`]). [`Pilco`] is PILCO over the engine; [`Scenario`] holds pilco-matlab's
//! tasks. The parts PILCO is written from serve other algorithms too: the data store
//! ([`Transitions`]), the dynamics model with its full/sparse switch and warm start
//! ([`DynamicsModel`]), the policy's parameter space ([`RbfPolicySpace`]), multi-start
//! L-BFGS on a plan's J(θ) ([`PolicySearch`]) and a trial on the system
//! ([`Scenario::run_episode`], [`Episode`]). [`GpMpc`] is GP-MPC written from the
//! same parts, with a receding-horizon controller ([`RecedingHorizon`]) instead of a
//! policy search. [`Pets`] plans with sampling planners
//! ([`crate::planners`]) on particle rollouts of a network ensemble or the GP.
//! [`BayesOpt`] tunes a controller from measured episode costs alone
//! (no dynamics model), with [`RandomSearch`] as its baseline; both run
//! [`Experiment`]s.
//!
//! ```no_run
//! use propel::learning::{Pilco, PilcoConfig, Runner, Scenario, Silent};
//! let mut pilco = Pilco::new(Scenario::cart_pole()?, PilcoConfig::default());
//! let report = Runner::new(1, 15).run(&mut pilco, &mut Silent)?;
//! println!("solved at trial {:?}", report.solved_at_trial);
//! # Ok::<(), propel::Error>(())
//! ```

mod algorithm;
mod bayes_opt;
mod dynamics_model;
mod episode;
mod experiment;
mod gp_mpc;
mod observer;
mod pets;
mod pilco;
mod policy_search;
mod random_search;
mod rbf_policy_space;
mod receding_horizon;
mod report;
mod runner;
mod scenario;
mod state_bound;
mod transitions;

pub use algorithm::Algorithm;
pub use bayes_opt::{BayesOpt, BayesOptConfig, BayesOptState};
pub use dynamics_model::{DynamicsModel, ModelChoice, ModelFamily};
pub use episode::Episode;
pub use experiment::{Experiment, Incumbent, Observation, Outcome};
pub use gp_mpc::{GpMpc, GpMpcConfig, GpMpcState, MpcVariant};
pub use observer::{Observer, Silent};
pub use pets::{Pets, PetsConfig, PetsModel, PetsState, PlannerChoice};
pub use pilco::{Pilco, PilcoConfig, PilcoState};
pub use policy_search::{PolicySearch, SearchOutcome};
pub use random_search::{RandomSearch, RandomSearchState};
pub use rbf_policy_space::RbfPolicySpace;
pub use receding_horizon::{
    RANDOM_RESTARTED, RESTARTED, RecedingHorizon, first_action, shift_blocks,
};
pub use report::{RunReport, Trial, TrialSummary};
pub use runner::{CHECKPOINT, CHECKPOINT_FORMAT, Checkpoint, PREVIOUS_CHECKPOINT, Runner};
pub use scenario::Scenario;
pub use state_bound::{BoundPenalty, StateBound, StateConstraints};
pub use transitions::Transitions;
