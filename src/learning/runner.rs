//! The learning loop: seeds, trials, time limit, observers and checkpoints.

use super::{Algorithm, Observer, RunReport};
use crate::error::{Error, Result};
use rand::SeedableRng;
use rand::rngs::StdRng;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The checkpoint file inside a run's folder.
pub const CHECKPOINT: &str = "checkpoint.json";

/// The checkpoint of the trial before the last one, kept beside [`CHECKPOINT`] so
/// that a checkpoint damaged after it was written (a full disk, a hand edit) does
/// not lose the run: copy it over `checkpoint.json` to resume from it.
pub const PREVIOUS_CHECKPOINT: &str = "checkpoint.previous.json";

/// The checkpoint format this propel writes and reads. Loading another one is an
/// [`Error::CheckpointFormat`] rather than a run continued from misread state.
pub const CHECKPOINT_FORMAT: u32 = 1;

/// What a checkpoint holds: the runner's settings, the report so far and the
/// algorithm's state after the last finished trial.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint<S> {
    /// The format it was written in ([`CHECKPOINT_FORMAT`]; 0 when absent: written
    /// before checkpoints carried one).
    #[serde(default)]
    pub format: u32,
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
    /// The caller's own record of how the run was started (the examples keep their
    /// command line here), saved in every checkpoint so that a resumed run can
    /// finish the run it continues. Null unless set.
    #[serde(default)]
    pub settings: serde_json::Value,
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
            settings: serde_json::Value::Null,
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
    ///
    /// A missing, truncated or corrupted file is an [`Error::Load`] (naming
    /// [`PREVIOUS_CHECKPOINT`] when it is there to resume from instead), one of
    /// another format an [`Error::CheckpointFormat`]; neither touches a file.
    pub fn load<S: DeserializeOwned>(dir: &Path) -> Result<Checkpoint<S>> {
        let path = dir.join(CHECKPOINT);
        let fail = |reason: String| {
            let previous = dir.join(PREVIOUS_CHECKPOINT);
            let hint = if previous.exists() {
                format!(
                    "; the trial before it is in {} (copy it over {CHECKPOINT} to resume from it)",
                    previous.display()
                )
            } else {
                String::new()
            };
            Error::Load {
                path: path.display().to_string(),
                reason: format!("{reason}{hint}"),
            }
        };
        let text = std::fs::read_to_string(&path).map_err(|e| fail(e.to_string()))?;
        let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
            fail(format!(
                "not a whole JSON document, truncated or corrupted ({e})"
            ))
        })?;
        let found = value
            .get("format")
            .map_or(Some(0), serde_json::Value::as_u64)
            .ok_or_else(|| fail("its format is not a number".into()))?;
        if found != u64::from(CHECKPOINT_FORMAT) {
            return Err(Error::CheckpointFormat {
                path: path.display().to_string(),
                found: u32::try_from(found).unwrap_or(u32::MAX),
                expected: CHECKPOINT_FORMAT,
            });
        }
        serde_json::from_value(value)
            .map_err(|e| fail(format!("not a checkpoint of this run ({e})")))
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

    /// Writes the checkpoint atomically: the new one goes to a temporary file, synced
    /// to disk, which is renamed over the old one after the old one is copied to
    /// [`PREVIOUS_CHECKPOINT`]. A write interrupted at any point leaves a
    /// `checkpoint.json` that loads (the old or the new one).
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
            format: CHECKPOINT_FORMAT,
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
        let mut file = std::fs::File::create(&tmp).map_err(io)?;
        file.write_all(text.as_bytes()).map_err(io)?;
        file.sync_all().map_err(io)?;
        if path.exists() {
            let previous = dir.join(PREVIOUS_CHECKPOINT);
            let copy = dir.join(format!("{PREVIOUS_CHECKPOINT}.tmp"));
            std::fs::copy(&path, &copy).map_err(io)?;
            std::fs::rename(&copy, &previous).map_err(io)?;
        }
        std::fs::rename(&tmp, &path).map_err(io)?;
        Ok(path)
    }
}
