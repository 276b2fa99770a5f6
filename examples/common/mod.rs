//! What the PILCO examples share: command-line options, the screen (a per-trial
//! table and a progress bar while the policy is optimised), plots and the report.

mod plots;
mod settings;

pub use plots::Plots;
pub use settings::parse_args;

use clap::{Parser, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use propel::learning::{Algorithm, Observer, RunReport, Runner, Trial};
use std::error::Error;
use std::path::{Path, PathBuf};

/// Options of the PILCO examples.
#[derive(Parser, Debug, Clone)]
pub struct Args {
    /// Seed of the run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Learning trials after the initial random one (the example's default when
    /// absent: 15; pilco-matlab's 20 and 40 policy searches for the double pendulums).
    #[arg(long)]
    pub trials: Option<usize>,
    /// Folder for the plots and the checkpoint.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the run whose checkpoint is in this folder (plots go there too).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Write the run's summary as JSON to this file.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// A small budget for CI: the whole pipeline, checked for degenerate results.
    #[arg(long)]
    pub smoke: bool,
    /// The dynamics model (default: the example's own, a GP but for PETS).
    #[arg(long, value_enum)]
    pub model: Option<Model>,
    /// What the run keeps in its checkpoints to be resumed with ([`parse_args`]).
    #[arg(skip)]
    pub settings: serde_json::Value,
    /// Random Fourier features per BLR (`--model blr|blr-ensemble`).
    #[arg(long, default_value_t = 200)]
    pub features: usize,
    /// BLRs in the ensemble (`--model blr-ensemble`).
    #[arg(long, default_value_t = 5)]
    pub members: usize,
    /// End the run at the first solved trial (a sweep's figure is that trial).
    #[arg(long)]
    pub stop_when_solved: bool,
    /// RBF basis functions of the policy (the scenario's when absent: 20 for the
    /// cart-pole and the pendulum, pilco-matlab's 100 and 200 for the double pendulums).
    #[arg(long)]
    pub basis: Option<usize>,
    /// PILCO's model becomes a sparse GP (FITC) past this many transitions (700 when
    /// absent; pilco-matlab's settings switch at the number of inducing inputs).
    #[arg(long)]
    pub sparse_above: Option<usize>,
    /// The sparse GP's inducing inputs (300 when absent; pilco-matlab's
    /// cart-double-pendulum uses 400).
    #[arg(long)]
    pub inducing: Option<usize>,
}

/// The dynamics models the examples offer.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Model {
    /// A full GP (FITC past `--sparse-above` transitions, 700 by default).
    Gp,
    /// Bayesian linear regression on random Fourier features.
    Blr,
    /// A bootstrap ensemble of them, planned on by mixture moments.
    BlrEnsemble,
    /// A bootstrap ensemble of probabilistic networks, on particles only (PETS).
    PnnEnsemble,
}

impl Args {
    /// Where plots and checkpoints go.
    pub fn out_dir(&self, name: &str) -> PathBuf {
        self.resume
            .clone()
            .or_else(|| self.out.clone())
            .unwrap_or_else(|| PathBuf::from(format!("pilco_out/{name}-seed{}", self.seed)))
    }
}

/// Runs (or, with `--resume`, continues) `algorithm` with checkpoints, the table and
/// the figures of `plots`; writes the report; under `--smoke` fails on a degenerate result. Returns the run's report.
pub fn run<A: Algorithm>(
    args: &Args,
    name: &str,
    algorithm: &mut A,
    plots: Plots,
) -> Result<RunReport, Box<dyn Error>> {
    let out = args.out_dir(name);
    let trials = args.trials.unwrap_or(15);
    let mut runner = Runner::new(args.seed, if args.smoke { 2 } else { trials });
    runner.checkpoint_dir = Some(out.clone());
    runner.settings = args.settings.clone();
    runner.stop_when_solved = args.stop_when_solved;
    let mut screen = Screen::new(&out, plots);
    let report = match &args.resume {
        Some(dir) => {
            let checkpoint = Runner::load(dir)?;
            if checkpoint.runner.settings.is_null() {
                // Written before checkpoints kept their settings.
                runner.seed = checkpoint.runner.seed;
            }
            runner.resume(algorithm, &mut screen, checkpoint)?
        }
        None => runner.run(algorithm, &mut screen)?,
    };
    screen.finish(&report, args.report.as_deref())?;
    if args.smoke {
        screen.check_smoke(&report)?;
    }
    Ok(report)
}

/// The state variables of the scenario `name` (`"cart-pole"`, `"pendulum"`,
/// `"double-pendulum"` or `"cart-double-pendulum"`), for the plots.
pub fn state_labels(name: &str) -> Vec<&'static str> {
    match name {
        "pendulum" => vec!["angular velocity (rad/s)", "angle θ (rad)"],
        "double-pendulum" => vec![
            "inner angular velocity (rad/s)",
            "outer angular velocity (rad/s)",
            "inner angle θ₁ (rad)",
            "outer angle θ₂ (rad)",
        ],
        "cart-double-pendulum" => vec![
            "cart position x (m)",
            "cart velocity (m/s)",
            "inner angular velocity (rad/s)",
            "outer angular velocity (rad/s)",
            "inner angle θ₂ (rad)",
            "outer angle θ₃ (rad)",
        ],
        _ => vec![
            "cart position x (m)",
            "cart velocity (m/s)",
            "angular velocity (rad/s)",
            "angle θ (rad)",
        ],
    }
}

/// The table, the progress bar and the plots.
pub struct Screen {
    out: PathBuf,
    plots: Plots,
    bar: Option<ProgressBar>,
    /// Per learning trial: the first and the best J the optimiser saw.
    pub improvement: Vec<(f64, f64)>,
    /// Learning trials this session ran (none when a resumed run was finished).
    learning_trials: usize,
    first: Option<f64>,
    best: f64,
}

impl Screen {
    /// A screen writing the figures of `plots` into `out`.
    pub fn new(out: &Path, plots: Plots) -> Self {
        println!(
            "{:>5} {:>6} {:>7} {:>9} {:>6} {:>17} {:>9}  solved",
            "trial", "data", "GP s", "policy s", "iters", "predicted J ± sd", "real J"
        );
        Screen {
            out: out.to_path_buf(),
            plots,
            bar: None,
            improvement: Vec::new(),
            learning_trials: 0,
            first: None,
            best: f64::INFINITY,
        }
    }

    /// Writes the learning curve and the report, and says where everything is.
    pub fn finish(&self, report: &RunReport, path: Option<&Path>) -> Result<(), Box<dyn Error>> {
        let curve = self.out.join("learning_curve.svg");
        self.plots.learning_curve(report, &curve)?;
        match report.solved_at_trial {
            Some(k) => println!("solved at trial {k}"),
            None => println!("not solved"),
        }
        println!(
            "{:.0} s; plots and checkpoint in {}",
            report.wall_seconds,
            self.out.display()
        );
        if let Some(path) = path {
            std::fs::write(path, serde_json::to_string_pretty(&report.summary_json())?)?;
            println!("report: {}", path.display());
        }
        Ok(())
    }

    /// Fails when the smoke run is degenerate: NaN anywhere, or an optimisation that
    /// never improved J.
    pub fn check_smoke(&self, report: &RunReport) -> Result<(), Box<dyn Error>> {
        for t in &report.trials[1..] {
            let s = &t.summary;
            if !(s.predicted_cost.is_some_and(f64::is_finite) && s.real_cost.is_finite()) {
                return Err(format!("trial {}: non-finite cost", s.trial).into());
            }
        }
        let none = self.learning_trials > 0 && self.improvement.is_empty();
        if none || self.improvement.iter().any(|(f, b)| b >= f) {
            return Err(format!("J did not improve: {:?}", self.improvement).into());
        }
        Ok(())
    }
}

impl Observer for Screen {
    fn optimisation_started(&mut self, restart: usize, budget: usize) {
        let bar = ProgressBar::new(budget as u64);
        bar.set_style(
            ProgressStyle::with_template("  start {prefix} [{bar:30}] {pos}/{len} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.set_prefix(restart.to_string());
        self.bar = Some(bar);
    }

    fn evaluation(&mut self, value: f64, best: f64) {
        if self.first.is_none() {
            self.first = Some(value);
        }
        self.best = self.best.min(best);
        if let Some(bar) = &self.bar {
            bar.inc(1);
            bar.set_message(format!("J = {value:.3} (best {best:.3})"));
        }
    }

    fn trial_finished(&mut self, trial: &Trial) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
        if let Some(first) = self.first.take() {
            self.improvement.push((first, self.best));
        }
        self.best = f64::INFINITY;
        let s = &trial.summary;
        self.learning_trials += usize::from(s.trial > 0);
        println!(
            "{:>5} {:>6} {:>7.1} {:>9.1} {:>6} {:>17} {:>9.2}  {}",
            s.trial,
            s.data_points,
            s.gp_seconds,
            s.policy_seconds,
            s.policy_iterations,
            match (s.predicted_cost, s.predicted_cost_std) {
                (Some(j), Some(sd)) => format!("{j:.2} ± {sd:.2}"),
                _ => "—".into(),
            },
            s.real_cost,
            if s.solved { "yes" } else { "no" }
        );
        for note in &trial.notes {
            println!("        note: {note}");
        }
        if let Err(e) = self.plots.trial(trial, &self.out) {
            println!("        (plot failed: {e})");
        }
    }
}
