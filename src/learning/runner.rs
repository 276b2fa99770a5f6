//! The learning loop: seeds, trials, time limit, observers and checkpoints.

use super::{Algorithm, Observer, RunReport};
use crate::error::{Error, Result};
use rand::SeedableRng;
use rand::rngs::StdRng;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The checkpoint file inside a run's folder.
pub const CHECKPOINT: &str = "checkpoint.json";

/// What a checkpoint holds: the runner's settings, the report so far and the
/// algorithm's state after the last finished trial.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint<S> {
    /// The runner that wrote it.
    pub runner: Runner,
    /// Every finished trial.
    pub report: RunReport,
    /// The algorithm's state.
    pub state: S,
}

/// Drives an [`Algorithm`] through its trials.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Runner {
    /// Seed of the run; trial k draws from its own stream derived from it, so a
    /// resumed run continues exactly.
    pub seed: u64,
    /// Learning trials after the exploration trial.
    pub trials: usize,
    /// No new trial starts after this much wall-clock time.
    pub time_limit: Option<Duration>,
    /// Where the checkpoint is written after every trial.
    pub checkpoint_dir: Option<PathBuf>,
    /// Stop at the first solved trial.
    pub stop_when_solved: bool,
}

impl Runner {
    /// A runner for `trials` learning trials with no time limit or checkpoints.
    pub fn new(seed: u64, trials: usize) -> Self {
        Runner {
            seed,
            trials,
            time_limit: None,
            checkpoint_dir: None,
            stop_when_solved: false,
        }
    }

    /// The random stream of trial `k`.
    pub fn trial_rng(&self, k: usize) -> StdRng {
        StdRng::seed_from_u64(
            self.seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(k as u64 + 1),
        )
    }

    /// Runs the exploration trial and the learning trials from the start.
    pub fn run<A: Algorithm>(
        &self,
        algorithm: &mut A,
        observer: &mut dyn Observer,
    ) -> Result<RunReport> {
        let report = RunReport {
            seed: self.seed,
            solved_at_trial: None,
            wall_seconds: 0.0,
            trials: Vec::new(),
        };
        self.continue_run(algorithm, observer, report)
    }

    /// Loads the checkpoint in `dir`: the runner that wrote it, the report so far and
    /// the algorithm's state.
    pub fn load<S: DeserializeOwned>(dir: &Path) -> Result<Checkpoint<S>> {
        let path = dir.join(CHECKPOINT);
        let text = std::fs::read_to_string(&path).map_err(|e| Error::Load {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        serde_json::from_str(&text).map_err(|e| Error::Load {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
    }

    /// Continues the run saved in `checkpoint` (restoring the algorithm's state) up
    /// to this runner's number of trials.
    pub fn resume<A: Algorithm>(
        &self,
        algorithm: &mut A,
        observer: &mut dyn Observer,
        checkpoint: Checkpoint<A::State>,
    ) -> Result<RunReport> {
        algorithm.restore(checkpoint.state)?;
        self.continue_run(algorithm, observer, checkpoint.report)
    }

    fn continue_run<A: Algorithm>(
        &self,
        algorithm: &mut A,
        observer: &mut dyn Observer,
        mut report: RunReport,
    ) -> Result<RunReport> {
        let start = Instant::now();
        let before = report.wall_seconds;
        for k in report.trials.len()..=self.trials {
            if report.solved_at_trial.is_some() && self.stop_when_solved {
                break;
            }
            if let Some(limit) = self.time_limit
                && start.elapsed() + Duration::from_secs_f64(before) > limit
            {
                break;
            }
            observer.trial_started(k);
            let trial = algorithm.trial(k, &mut self.trial_rng(k), observer)?;
            if trial.summary.solved && k > 0 && report.solved_at_trial.is_none() {
                report.solved_at_trial = Some(k);
            }
            observer.trial_finished(&trial);
            report.trials.push(trial);
            report.wall_seconds = before + start.elapsed().as_secs_f64();
            if let Some(dir) = &self.checkpoint_dir {
                let path = self.write_checkpoint(dir, &report, algorithm.state())?;
                observer.checkpoint_written(&path);
            }
        }
        Ok(report)
    }

    /// Writes the checkpoint atomically (a temporary file renamed over the old one),
    /// so that an interrupted write never loses the previous one.
    fn write_checkpoint<S: Serialize>(
        &self,
        dir: &Path,
        report: &RunReport,
        state: S,
    ) -> Result<PathBuf> {
        let io = |e: std::io::Error| Error::Write {
            path: dir.display().to_string(),
            reason: e.to_string(),
        };
        std::fs::create_dir_all(dir).map_err(io)?;
        let checkpoint = Checkpoint {
            runner: self.clone(),
            report: report.clone(),
            state,
        };
        let text = serde_json::to_string(&checkpoint).map_err(|e| Error::Write {
            path: dir.display().to_string(),
            reason: e.to_string(),
        })?;
        let path = dir.join(CHECKPOINT);
        let tmp = dir.join(format!("{CHECKPOINT}.tmp"));
        std::fs::write(&tmp, text).map_err(io)?;
        std::fs::rename(&tmp, &path).map_err(io)?;
        Ok(path)
    }
}
