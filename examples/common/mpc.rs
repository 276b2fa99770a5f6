//! What the receding-horizon examples (GP-MPC, PETS) share: the run's JSON summary
//! with the re-plan times per trial, and the smoke check of a re-planning run.

use propel::learning::{RunReport, StateBound, Trial};
use serde_json::json;
use std::error::Error;

/// The run's JSON summary: method, seed, solved_at_trial, experience_seconds_to_solve
/// (trials to solve, the first included, times `trial_seconds`), wall_seconds, and per
/// trial the data, the real cost, solved, the bound's violations (none without a
/// bound) and the re-plan times.
pub fn summary(
    report: &RunReport,
    method: &str,
    bound: Option<StateBound>,
    trial_seconds: f64,
) -> Result<serde_json::Value, Box<dyn Error>> {
    let mut trials = Vec::new();
    for t in &report.trials {
        let max_violation = match bound {
            Some(b) => t
                .states
                .iter()
                .map(|x| b.violation(x))
                .collect::<Result<Vec<_>, _>>()?
                .into_iter()
                .fold(0.0, f64::max),
            None => 0.0,
        };
        let (median, max) = replan_times(t);
        trials.push(json!({
            "trial": t.summary.trial,
            "data_points": t.summary.data_points,
            "real_cost": t.summary.real_cost,
            "solved": t.summary.solved,
            "constraint_violated": max_violation > 0.0,
            "max_violation": max_violation,
            "replan_seconds_median": median,
            "replan_seconds_max": max,
        }));
    }
    Ok(json!({
        "method": method,
        "seed": report.seed,
        "solved_at_trial": report.solved_at_trial,
        "experience_seconds_to_solve": report.solved_at_trial.map(|k| (k + 1) as f64 * trial_seconds),
        "wall_seconds": report.wall_seconds,
        "trials": trials,
    }))
}

/// Median and largest re-plan time of a trial (None without re-plans).
fn replan_times(t: &Trial) -> (Option<f64>, Option<f64>) {
    let mut s = t.replan_seconds.clone();
    if s.is_empty() {
        return (None, None);
    }
    s.sort_by(f64::total_cmp);
    (Some(s[s.len() / 2]), s.last().copied())
}

/// The smoke run is degenerate when a cost is not finite or a learning trial has no
/// re-plan.
pub fn check_smoke(report: &RunReport) -> Result<(), Box<dyn Error>> {
    for t in &report.trials[1..] {
        let s = &t.summary;
        if !(s.predicted_cost.is_some_and(f64::is_finite) && s.real_cost.is_finite()) {
            return Err(format!("trial {}: non-finite cost", s.trial).into());
        }
        if t.replan_seconds.len() != t.actions.len() {
            return Err(format!("trial {}: a re-plan per step is missing", s.trial).into());
        }
    }
    Ok(())
}
