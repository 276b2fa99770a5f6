//! Bayesian optimisation of a controller from episode costs alone: no dynamics
//! model, no analytic cost, one simulated episode per experiment. Random search over
//! the same box runs beside it as the baseline.
//!
//! `--task cartpole-balance`: a linear state-feedback controller u = b + wᵀ(x − x*)
//! (5 parameters, |u| ≤ 10 N clipped) balances the cart-pole started near upright.
//! `--task pendulum-swingup`: a squashed RBF policy with 4 basis functions (their
//! centres and targets: 16 parameters) swings the pendulum up.
//!
//! Prints one row per Bayesian-optimisation experiment and the random search's
//! milestones, writes `best_cost.svg` (the incumbent's cost against experiments for
//! both) and the checkpoints into `--out`; `--report FILE` writes the JSON summary;
//! `--pilco` also runs PILCO on the same task for scale.

mod tasks;

use clap::{Parser, ValueEnum};
use plotters::prelude::*;
use propel::bayesopt::Acquisition;
use propel::learning::{
    Algorithm, BayesOpt, BayesOptConfig, Experiment, Incumbent, Observation, Observer,
    RandomSearch, RunReport, Runner, Silent,
};
use std::error::Error;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tasks::Task;

#[derive(Parser, Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Args {
    /// Which controller on which system.
    #[arg(long, value_enum, default_value = "cartpole-balance")]
    task: TaskName,
    /// Seed of the run.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Bayesian-optimisation experiments (episodes).
    #[arg(long, default_value_t = 40)]
    trials: usize,
    /// Random-search experiments.
    #[arg(long, default_value_t = 400)]
    random_trials: usize,
    /// Folder for the figure and the checkpoints.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run whose checkpoints are in this folder.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Write the run's summary as JSON to this file.
    #[arg(long)]
    report: Option<PathBuf>,
    /// A small budget for CI, checked for degenerate results.
    #[arg(long)]
    smoke: bool,
    /// Also run PILCO on the same task (its experiments to solve, for scale).
    #[arg(long)]
    pilco: bool,
    /// Experiments of the initial design (2 per parameter when absent).
    #[arg(long)]
    initial_design: Option<usize>,
    /// The acquisition function.
    #[arg(long, value_enum, default_value = "nei")]
    acquisition: AcquisitionName,
}

#[derive(Clone, Copy, Debug, ValueEnum, serde::Serialize, serde::Deserialize)]
enum AcquisitionName {
    /// Noisy expected improvement (64 draws).
    Nei,
    /// Expected improvement over the lowest measured cost.
    Ei,
    /// Upper confidence bound of the negated cost, κ = 2.
    Ucb,
}

#[derive(Clone, Copy, Debug, ValueEnum, serde::Serialize, serde::Deserialize)]
enum TaskName {
    CartpoleBalance,
    PendulumSwingup,
}

/// Shows the Bayesian-optimisation experiments as table rows.
struct Table<'a> {
    name: &'a str,
}

impl Observer for Table<'_> {
    fn trial_finished(&mut self, t: &propel::learning::Trial) {
        let s = &t.summary;
        let predicted = s.predicted_cost.map_or("—".to_string(), |p| {
            format!("{p:8.3} ± {:.3}", s.predicted_cost_std.unwrap_or(0.0))
        });
        println!(
            "{:>4} {:>5} {:>10.3} {:>18} {:>7} {:>8.3}",
            self.name,
            s.trial + 1,
            s.real_cost,
            predicted,
            if s.solved { "yes" } else { "" },
            s.gp_seconds + s.policy_seconds
        );
    }
}

/// experiments_to_solve, best_cost and the per-experiment rows of the report.
fn summary(
    observations: &[Observation],
    incumbents: &[Incumbent],
    trials: &RunReport,
) -> serde_json::Value {
    let to_solve = observations.iter().position(|o| o.solved).map(|k| k + 1);
    let best = observations
        .iter()
        .map(|o| o.cost)
        .fold(f64::INFINITY, f64::min);
    let rows: Vec<_> = observations
        .iter()
        .zip(incumbents)
        .zip(&trials.trials)
        .enumerate()
        .map(|(k, ((o, i), t))| {
            serde_json::json!({
                "experiment": k + 1,
                "cost": o.cost,
                "incumbent_cost": i.cost,
                "solved": o.solved,
                "iteration_seconds": t.summary.gp_seconds + t.summary.policy_seconds,
            })
        })
        .collect();
    serde_json::json!({
        "experiments_to_solve": to_solve,
        "best_cost": best,
        "experiments": rows,
    })
}

/// Runs or resumes `algorithm` with checkpoints in `dir`.
fn drive<A: Algorithm>(
    algorithm: &mut A,
    runner: Runner,
    resume: bool,
    observer: &mut dyn Observer,
) -> Result<RunReport, Box<dyn Error>> {
    let dir = runner.checkpoint_dir.clone().ok_or("a checkpoint folder")?;
    if resume && dir.join(propel::learning::CHECKPOINT).exists() {
        let saved = Runner::load::<A::State>(&dir)?;
        let runner = saved.runner.clone();
        Ok(runner.resume(algorithm, observer, saved)?)
    } else {
        Ok(runner.run(algorithm, observer)?)
    }
}

fn run_task<E: Experiment + Clone>(
    args: &Args,
    task: Task<E>,
    out: &Path,
) -> Result<serde_json::Value, Box<dyn Error>> {
    let start = Instant::now();
    let resume = args.resume.is_some();
    let runner = |trials: usize, dir: &str| {
        let mut r = Runner::new(args.seed, trials.saturating_sub(1));
        r.checkpoint_dir = Some(out.join(dir));
        r.settings = serde_json::to_value(args).unwrap_or_default();
        r
    };
    println!(
        "{}: {} parameters, box {:?} … {:?}",
        task.name,
        task.space.dim(),
        task.space.lower(),
        task.space.upper()
    );
    println!(
        "{:>4} {:>5} {:>10} {:>18} {:>7} {:>8}",
        "", "exp", "cost", "predicted", "solved", "iter s"
    );
    let acquisition = match args.acquisition {
        AcquisitionName::Nei => Acquisition::NoisyExpectedImprovement { samples: 64 },
        AcquisitionName::Ei => Acquisition::ExpectedImprovement,
        AcquisitionName::Ucb => Acquisition::UpperConfidenceBound { kappa: 2.0 },
    };
    let config = BayesOptConfig {
        acquisition,
        initial_design: args.initial_design,
        ..BayesOptConfig::default()
    };
    let mut bo = BayesOpt::new(task.space.clone(), task.experiment.clone(), config);
    let bo_report = drive(
        &mut bo,
        runner(args.trials, "bo"),
        resume,
        &mut Table { name: "BO" },
    )?;
    let mut rs = RandomSearch::new(task.space.clone(), task.experiment.clone());
    let rs_report = drive(
        &mut rs,
        runner(args.random_trials, "random"),
        resume,
        &mut Silent,
    )?;
    let bo_json = summary(bo.observations(), bo.incumbents(), &bo_report);
    let rs_json = summary(rs.observations(), rs.incumbents(), &rs_report);
    for (name, j) in [
        ("Bayesian optimisation", &bo_json),
        ("random search", &rs_json),
    ] {
        println!(
            "{name}: solved after {} experiments, best cost {:.3}",
            j["experiments_to_solve"]
                .as_u64()
                .map_or("no".into(), |k| k.to_string()),
            j["best_cost"].as_f64().unwrap_or(f64::NAN)
        );
    }
    plot(
        out,
        &task.name,
        &[
            ("Bayesian optimisation", bo.incumbents()),
            ("random search", rs.incumbents()),
        ],
    )?;
    let mut report = serde_json::json!({
        "task": task.name,
        "seed": args.seed,
        "bo": bo_json,
        "random_search": rs_json,
    });
    if args.smoke {
        tasks::smoke_checks(&bo_report, bo.incumbents())?;
    }
    report["wall_seconds"] = serde_json::json!(start.elapsed().as_secs_f64());
    Ok(report)
}

/// The incumbent's cost against experiments, one line per method.
fn plot(out: &Path, task: &str, lines: &[(&str, &[Incumbent])]) -> Result<(), Box<dyn Error>> {
    let path = out.join("best_cost.svg");
    let root = SVGBackend::new(&path, (800, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let n = lines.iter().map(|(_, l)| l.len()).max().unwrap_or(1).max(2);
    let costs = lines
        .iter()
        .flat_map(|(_, l)| l.iter().map(|i| i.cost))
        .filter(|c| c.is_finite());
    let (lo, hi) = costs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| {
        (a.min(c), b.max(c))
    });
    let (lo, hi) = if lo < hi {
        (lo, hi)
    } else {
        (lo - 1.0, lo + 1.0)
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{task}: incumbent's cost"), ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((1usize..n).log_scale(), lo..hi)?;
    chart
        .configure_mesh()
        .x_desc("experiments")
        .y_desc("incumbent's episode cost")
        .draw()?;
    for (k, (name, line)) in lines.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        chart
            .draw_series(LineSeries::new(
                line.iter().map(|i| (i.experiments, i.cost)),
                colour.stroke_width(2),
            ))?
            .label(*name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

fn main() -> Result<(), Box<dyn Error>> {
    let mut args = Args::parse();
    if let Some(dir) = args.resume.clone() {
        let saved = Runner::load::<serde_json::Value>(&dir.join("bo"))?;
        let report = args.report.clone();
        args = serde_json::from_value(saved.runner.settings)?;
        args.resume = Some(dir.clone());
        args.out = Some(dir.clone());
        args.report = report.or(args.report);
    }
    if args.smoke {
        args.trials = args.trials.min(14);
        args.random_trials = args.random_trials.min(30);
    }
    let name = match args.task {
        TaskName::CartpoleBalance => "cartpole-balance",
        TaskName::PendulumSwingup => "pendulum-swingup",
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("bayes_opt_out/{name}-seed{}", args.seed)));
    std::fs::create_dir_all(&out)?;
    let mut report = match args.task {
        TaskName::CartpoleBalance => run_task(&args, tasks::cart_pole_balance()?, &out)?,
        TaskName::PendulumSwingup => run_task(&args, tasks::pendulum_swing_up()?, &out)?,
    };
    if args.pilco {
        report["pilco"] = tasks::pilco(&args, args.task)?;
    }
    if let Some(path) = &args.report {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)?;
    }
    Ok(())
}
