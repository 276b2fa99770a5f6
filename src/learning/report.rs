//! What a trial and a run report.

use super::{Episode, SearchOutcome};
use crate::belief::Gaussian;
use serde::{Deserialize, Serialize};

/// The summary line of one trial (the `--report` schema of the examples).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialSummary {
    /// Trial number: 0 is the initial exploration, learning trials count from 1.
    pub trial: usize,
    /// Transitions the model was trained on (0 for the exploration trial).
    pub data_points: usize,
    /// Seconds spent fitting the dynamics model.
    pub gp_seconds: f64,
    /// Seconds spent optimising the policy.
    pub policy_seconds: f64,
    /// L-BFGS iterations of the policy optimisation (all restarts).
    pub policy_iterations: u64,
    /// The predicted J = Σₜ E\[c(xₜ)\] of the applied policy (none before a model).
    pub predicted_cost: Option<f64>,
    /// √(Σₜ Var\[c(xₜ)\]): the spread of the prediction, ignoring correlations between
    /// steps (pilco's per-step error bars, summed in quadrature).
    pub predicted_cost_std: Option<f64>,
    /// Σₜ c(xₜ) of the real trajectory.
    pub real_cost: f64,
    /// Whether the real cost stayed below the threshold over the trial's end.
    pub solved: bool,
}

/// Everything one trial produced: the summary, the prediction and the real
/// trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// The summary line.
    pub summary: TrialSummary,
    /// The predicted state beliefs x₀ … x_H (empty for the exploration trial).
    pub predicted: Vec<Gaussian>,
    /// The real states x₀ … x_H.
    pub states: Vec<Vec<f64>>,
    /// The actions applied, u₀ … u_{H−1}.
    pub actions: Vec<Vec<f64>>,
    /// The real step costs c(x₁) … c(x_H).
    pub costs: Vec<f64>,
    /// Notes on what went wrong and how it was handled (restarts, line searches).
    pub notes: Vec<String>,
    /// Seconds of every re-plan of a receding-horizon controller (empty for a
    /// policy).
    #[serde(default)]
    pub replan_seconds: Vec<f64>,
    /// The predicted E\[c(xₜ)\] and Var\[c(xₜ)\] of every step t = 1 … H (empty
    /// without a prediction of the whole trial).
    #[serde(default)]
    pub predicted_costs: Vec<(f64, f64)>,
}

impl Trial {
    /// A trial that measured an episode without predicting it (the exploration
    /// trial, black-box optimisation's experiments).
    pub fn measured(summary: TrialSummary, episode: Episode) -> Self {
        Trial {
            summary,
            predicted: Vec::new(),
            states: episode.states,
            actions: episode.actions,
            costs: episode.costs,
            notes: Vec::new(),
            replan_seconds: Vec::new(),
            predicted_costs: Vec::new(),
        }
    }

    /// The exploration trial: an episode without a model or a prediction.
    pub fn exploration(trial: usize, episode: Episode, solved: bool) -> Self {
        let summary = TrialSummary {
            trial,
            data_points: 0,
            gp_seconds: 0.0,
            policy_seconds: 0.0,
            policy_iterations: 0,
            predicted_cost: None,
            predicted_cost_std: None,
            real_cost: episode.real_cost(),
            solved,
        };
        Trial::measured(summary, episode)
    }

    /// A learning trial: a model fitted on `data_points` transitions in
    /// `seconds.0`, a policy search's `outcome` in `seconds.1`, and the episode of
    /// the policy it found.
    pub fn learnt(
        trial: usize,
        data_points: usize,
        seconds: (f64, f64),
        outcome: SearchOutcome,
        episode: Episode,
        solved: bool,
    ) -> Self {
        let prediction = outcome.prediction;
        let predicted_costs = prediction
            .cost_mean
            .iter()
            .copied()
            .zip(prediction.cost_var.iter().copied())
            .collect();
        Trial {
            summary: TrialSummary {
                trial,
                data_points,
                gp_seconds: seconds.0,
                policy_seconds: seconds.1,
                policy_iterations: outcome.iterations,
                predicted_cost: Some(prediction.value),
                predicted_cost_std: Some(prediction.cost_var.iter().sum::<f64>().max(0.0).sqrt()),
                real_cost: episode.real_cost(),
                solved,
            },
            predicted: prediction.beliefs,
            states: episode.states,
            actions: episode.actions,
            costs: episode.costs,
            notes: outcome.notes,
            replan_seconds: Vec::new(),
            predicted_costs,
        }
    }
}

/// A whole run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// The run's seed.
    pub seed: u64,
    /// The first solved learning trial, if any.
    pub solved_at_trial: Option<usize>,
    /// Wall-clock seconds of the run (resumed runs add up).
    pub wall_seconds: f64,
    /// Every trial, the exploration trial first.
    pub trials: Vec<Trial>,
}

impl RunReport {
    /// The `--report` JSON: seed, solved_at_trial, wall_seconds and the summaries.
    pub fn summary_json(&self) -> serde_json::Value {
        serde_json::json!({
            "seed": self.seed,
            "solved_at_trial": self.solved_at_trial,
            "wall_seconds": self.wall_seconds,
            "trials": self.trials.iter().map(|t| &t.summary).collect::<Vec<_>>(),
        })
    }
}
