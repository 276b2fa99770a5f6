//! Learning from interaction: an [`Algorithm`] runs one trial at a time, a [`Runner`]
//! owns the loop (seed, number of trials, time limit), tells [`Observer`]s what
//! happens and writes a checkpoint after every trial, from which a run continues
//! exactly. [`Pilco`] is PILCO over the engine; [`Scenario`] holds pilco-matlab's
//! tasks.
//!
//! ```no_run
//! use propel::learning::{Pilco, PilcoConfig, Runner, Scenario, Silent};
//! let mut pilco = Pilco::new(Scenario::cart_pole()?, PilcoConfig::default());
//! let report = Runner::new(1, 15).run(&mut pilco, &mut Silent)?;
//! println!("solved at trial {:?}", report.solved_at_trial);
//! # Ok::<(), propel::Error>(())
//! ```

mod algorithm;
mod observer;
mod pilco;
mod report;
mod runner;
mod scenario;

pub use algorithm::Algorithm;
pub use observer::{Observer, Silent};
pub use pilco::{Pilco, PilcoConfig, PilcoState, Transitions};
pub use report::{RunReport, Trial, TrialSummary};
pub use runner::{CHECKPOINT, Checkpoint, Runner};
pub use scenario::Scenario;
