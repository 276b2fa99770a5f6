//! PETS (Chua et al. 2018) learns the cart-pole swing-up of the PILCO scenario: one
//! trial of random actions, then per trial an ensemble of probabilistic networks
//! (each on a bootstrap resample, from fresh weights) and a 4 s trial in which CEM
//! re-plans the H-step action sequence at every control step on 20 TS∞ particles per
//! candidate.
//!
//! `--planner cem|mppi|random` and `--model pnn-ensemble|gp` pick the parts, so GP +
//! CEM and ensemble + MPPI are this same program. Prints the per-trial table (GP s:
//! the model's fit; policy s: all re-plans of the trial; predicted J: the trial's
//! first plan over H steps, on particles), writes the plots and a checkpoint as the
//! PILCO examples, and with `--report FILE` the JSON summary with the re-plan times
//! per trial (the GP-MPC example's schema: `gp_mpc_cartpole --compare` reads it).
//!
//! Run: `cargo run --release --example pets_cartpole [-- --seed 2 --planner mppi]`.

mod common;
#[path = "common/mpc.rs"]
mod mpc;

use propel::learning::{Pets, PetsConfig, PetsModel, PlannerChoice, Scenario};
use propel::planners::{CemConfig, MppiConfig};
use std::error::Error;

/// Options: the PILCO examples' plus the planner's.
#[derive(clap::Parser, Debug, Clone)]
struct Args {
    #[command(flatten)]
    common: common::Args,
    /// cem, mppi or random.
    #[arg(long, default_value = "cem")]
    planner: String,
    /// The planning horizon H (default: `PetsConfig`'s).
    #[arg(long)]
    horizon: Option<usize>,
    /// Particles per candidate (default: `PetsConfig`'s).
    #[arg(long)]
    particles: Option<usize>,
    /// Candidates per population (CEM, MPPI) or per re-plan (random shooting); the
    /// planner's default when absent.
    #[arg(long)]
    population: Option<usize>,
    /// The networks' hidden widths (default: `PetsConfig`'s).
    #[arg(long, value_delimiter = ',')]
    hidden: Option<Vec<usize>>,
}

fn main() -> Result<(), Box<dyn Error>> {
    let (mut args, settings) = common::parse_args::<Args>("pets_cartpole")?;
    args.common.settings = settings;
    let scenario = Scenario::cart_pole()?;
    let trial_seconds = scenario.system.dt * scenario.horizon as f64;
    let plots = common::Plots::of(&scenario, None);
    let config = config(&args)?;
    let method = format!(
        "{}+{}",
        match config.model {
            PetsModel::PnnEnsemble { .. } => "pnn-ensemble",
            PetsModel::Gp { .. } => "gp",
        },
        args.planner
    );
    let mut run_args = args.common.clone();
    // The report is written below, with the re-plan times; the PILCO smoke check (J
    // improved by the optimiser) does not apply: `mpc::check_smoke` does.
    run_args.report = None;
    if args.common.smoke {
        run_args.smoke = false;
        run_args.trials = Some(2);
    }
    let mut pets = Pets::new(scenario, config);
    let report = common::run(&run_args, &format!("pets-{method}"), &mut pets, plots)?;
    if args.common.smoke {
        mpc::check_smoke(&report)?;
    }
    let summary = mpc::summary(&report, &method, None, trial_seconds)?;
    if let Some(path) = &args.common.report {
        std::fs::write(path, serde_json::to_string_pretty(&summary)?)?;
        println!("report: {}", path.display());
    }
    Ok(())
}

/// PETS's settings from the command line; under `--smoke` a small budget.
fn config(args: &Args) -> Result<PetsConfig, Box<dyn Error>> {
    let mut config = PetsConfig::default();
    let smoke = args.common.smoke;
    let hidden = args.hidden.clone().or(smoke.then(|| vec![16, 16]));
    config.model = match args.common.model.unwrap_or(common::Model::PnnEnsemble) {
        common::Model::PnnEnsemble => match hidden {
            Some(h) => PetsModel::pnn_ensemble(h),
            None => config.model,
        },
        common::Model::Gp => PetsModel::gp(),
        other => return Err(format!("PETS plans on pnn-ensemble or gp, not {other:?}").into()),
    };
    let population = args.population.or(smoke.then_some(16));
    config.planner = match args.planner.as_str() {
        "cem" => {
            let mut c = CemConfig::default();
            if let Some(p) = population {
                // PETS's share of elites, a tenth.
                (c.population, c.elites) = (p, (p / 10).max(1));
            }
            if smoke {
                c.iterations = 2;
            }
            PlannerChoice::Cem(c)
        }
        "mppi" => {
            let mut c = MppiConfig::default();
            if let Some(p) = population {
                c.samples = p;
            }
            PlannerChoice::Mppi(c)
        }
        "random" => PlannerChoice::RandomShooting {
            candidates: population.unwrap_or(2000),
        },
        other => return Err(format!("unknown planner {other} (cem, mppi or random)").into()),
    };
    if let Some(h) = args.horizon.or(smoke.then_some(5)) {
        config.horizon = h;
    }
    if let Some(p) = args.particles.or(smoke.then_some(4)) {
        config.particles = p;
    }
    if smoke {
        match &mut config.model {
            PetsModel::PnnEnsemble {
                min_gradient_steps,
                network,
                ..
            } => {
                *min_gradient_steps = 50;
                network.epochs = 5;
            }
            PetsModel::Gp { training, .. } => training.optimizer.max_iterations = 30,
        }
    }
    Ok(config)
}
