//! GP-MPC (Kamthe & Deisenroth 2018) learns the cart-pole swing-up, optionally with a
//! track bound |x| ≤ x_max: one trial of random actions, then per trial a GP dynamics
//! model and a 4 s trial in which the H-step action sequence is re-planned on the
//! model at every control step. `--system double-pendulum` learns pilco-matlab's
//! double-pendulum swing-up instead (3 s trials, two torques; no track).
//!
//! `--method gp-mpc-var|gp-mpc-mean|zero-var|pilco` picks the variant (PILCO for the
//! comparison, with a cost of 0.1 for every step off the track added to its cost). Prints the per-trial table (policy s:
//! all re-plans of the trial; predicted J: the trial's first plan over H steps),
//! writes the plots and a checkpoint as the PILCO examples, and with `--report FILE`
//! the JSON summary with the constraint violations and re-plan times per trial.
//!
//! `--compare` runs every method of `--methods` on every seed of `--seeds` (a run
//! whose report is already in `--out` is read, not run again), then prints the
//! comparison table — seeds solved, experience to solve, constraint violations per
//! 100 trials, re-plan times — and plots success and violations against the trial
//! number (`compare.rs`).
//!
//! Run: `cargo run --release --example gp_mpc_cartpole [-- --x-max 0.75 --seed 2]`;
//! `cargo run --release --example gp_mpc_cartpole -- --compare --x-max 0.75 --out cmp`;
//! `cargo run --release --example gp_mpc_cartpole -- --system double-pendulum --compare
//! --out cmp-dp`.

#[path = "../common/mod.rs"]
mod common;
mod compare;
#[path = "../common/mpc.rs"]
mod mpc;
#[path = "../common/pilco_settings.rs"]
mod pilco_settings;

use propel::costs::TrigSaturatingCost;
use propel::env::Dynamics;
use propel::learning::{BoundPenalty, GpMpc, GpMpcConfig, MpcVariant, Pilco, Scenario, StateBound};
use std::error::Error;

/// The systems the example learns.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum System {
    /// pilco-matlab's cart-pole swing-up.
    CartPole,
    /// pilco-matlab's double-pendulum swing-up.
    DoublePendulum,
}

/// Options: the PILCO examples' plus the method and the bound.
#[derive(clap::Parser, Debug, Clone)]
struct Args {
    #[command(flatten)]
    common: common::Args,
    /// The system to swing up.
    #[arg(long, value_enum, default_value = "cart-pole")]
    system: System,
    /// gp-mpc-var, gp-mpc-mean, zero-var or pilco.
    #[arg(long, default_value = "gp-mpc-var")]
    method: String,
    /// The track bound |x| ≤ x_max (m); none without.
    #[arg(long)]
    x_max: Option<f64>,
    /// The planning horizon H (default: `GpMpcConfig`'s).
    #[arg(long)]
    horizon: Option<usize>,
    /// PILCO's cost of a step off the track (default: `PilcoConfig`'s).
    #[arg(long)]
    violation_cost: Option<f64>,
    /// L-BFGS iterations per re-plan (default: `GpMpcConfig`'s).
    #[arg(long)]
    replan_iterations: Option<u64>,
    /// Condition the GP-MPC model on every transition of a trial as it comes.
    #[arg(long)]
    condition: bool,
    /// The allowed violation probability δ of GP-MPC-Var's chance constraints
    /// (default: `BoundPenalty::new`'s).
    #[arg(long)]
    delta: Option<f64>,
    /// The weight of GP-MPC's constraint penalty (default: `BoundPenalty::new`'s).
    #[arg(long)]
    constraint_weight: Option<f64>,
    /// Run and compare `--methods` over `--seeds` instead of one run.
    #[arg(long)]
    compare: bool,
    /// The methods `--compare` runs.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "gp-mpc-var,gp-mpc-mean,zero-var,pilco"
    )]
    methods: Vec<String>,
    /// The seeds `--compare` runs.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,4,5")]
    seeds: Vec<u64>,
}

fn main() -> Result<(), Box<dyn Error>> {
    let (mut args, settings) = common::parse_args::<Args>("gp_mpc_cartpole")?;
    args.common.settings = settings;
    if let System::DoublePendulum = args.system {
        // pilco-matlab's 20 policy searches.
        args.common.trials.get_or_insert(20);
    }
    if !args.compare {
        let summary = run(&args)?;
        if let Some(path) = &args.common.report {
            std::fs::write(path, serde_json::to_string_pretty(&summary)?)?;
            println!("report: {}", path.display());
        }
        return Ok(());
    }
    let root = args
        .common
        .out
        .clone()
        .unwrap_or_else(|| "gp_mpc_compare".into());
    let mut reports = Vec::new();
    for method in &args.methods {
        for &seed in &args.seeds {
            let path = root.join(format!("{method}-seed{seed}.json"));
            let summary = match std::fs::read_to_string(&path) {
                Ok(text) => serde_json::from_str(&text)?,
                Err(_) => {
                    let mut one = args.clone();
                    (one.method, one.common.seed) = (method.clone(), seed);
                    one.common.out = Some(root.join(format!("{method}-seed{seed}")));
                    // Its own method and seed, not the comparison's command line.
                    one.common.settings = serde_json::Value::Null;
                    let summary = run(&one)?;
                    std::fs::write(&path, serde_json::to_string_pretty(&summary)?)?;
                    summary
                }
            };
            reports.push(summary);
        }
    }
    let table = compare::Table::new(&reports)?;
    println!("{table}");
    let plot = root.join("comparison.svg");
    table.plot(&plot)?;
    println!("plot: {}", plot.display());
    Ok(())
}

/// One run of `args.method` on `args.common.seed`: its JSON summary.
fn run(args: &Args) -> Result<serde_json::Value, Box<dyn Error>> {
    match args.system {
        System::CartPole => run_on(args, Scenario::cart_pole()?, "gp-mpc"),
        System::DoublePendulum if args.x_max.is_some() => {
            Err("--x-max bounds the cart-pole's track: the double pendulum has none".into())
        }
        System::DoublePendulum => {
            run_on(args, Scenario::double_pendulum()?, "gp-mpc-double-pendulum")
        }
    }
}

/// One run of `args.method` on `scenario`, its plots and checkpoints in
/// `<prefix>-<method>-seed<seed>` unless `--out` says where.
fn run_on<D: Dynamics + Clone>(
    args: &Args,
    scenario: Scenario<D, TrigSaturatingCost>,
    prefix: &str,
) -> Result<serde_json::Value, Box<dyn Error>> {
    let bound = args.x_max.map(|b| StateBound { index: 0, bound: b });
    let drawn = bound.map(|b| (b.index, b.bound));
    let dt = scenario.system.dt * scenario.horizon as f64;
    let plots = common::Plots::of(&scenario, drawn);
    let name = format!("{prefix}-{}", args.method);
    // The report is written here, with the constraint's figures.
    let mut run_args = args.common.clone();
    run_args.report = None;
    let report = match args.method.as_str() {
        "pilco" => {
            let mut config = pilco_settings::config(&args.common)?;
            config.bound = bound;
            if let Some(w) = args.violation_cost {
                config.violation_cost = w;
            }
            let mut pilco = Pilco::new(scenario, config);
            common::run(&run_args, &name, &mut pilco, plots)?
        }
        method => {
            let variant = match method {
                "gp-mpc-var" => MpcVariant::Var,
                "gp-mpc-mean" => MpcVariant::Mean,
                "zero-var" => MpcVariant::ZeroVar,
                other => return Err(format!("unknown method {other}").into()),
            };
            let mut config = GpMpcConfig {
                variant,
                constraint: bound.map(BoundPenalty::new),
                condition_within_trial: args.condition,
                ..GpMpcConfig::default()
            };
            if let Some(h) = args.horizon {
                config.horizon = h;
            }
            if let Some(c) = config.constraint.as_mut() {
                c.delta = args.delta.unwrap_or(c.delta);
                c.weight = args.constraint_weight.unwrap_or(c.weight);
            }
            if let Some(k) = args.replan_iterations {
                config.replan.max_iterations = k;
            }
            if args.common.smoke {
                config.horizon = 5;
                config.replan.max_iterations = 3;
                config.first_iterations = 5;
                config.model_training.optimizer.max_iterations = 30;
                // The PILCO smoke check asks the optimiser to improve J; a re-plan
                // is checked below instead.
                run_args.smoke = false;
                run_args.trials = Some(2);
            }
            let mut mpc = GpMpc::new(scenario, config);
            let report = common::run(&run_args, &name, &mut mpc, plots)?;
            if args.common.smoke {
                mpc::check_smoke(&report)?;
            }
            report
        }
    };
    mpc::summary(&report, &args.method, bound, dt)
}
