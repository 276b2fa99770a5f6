//! The deterministic-model ablation of PILCO (Deisenroth & Rasmussen 2011; the
//! seeds' cart-pole figure "GP 94.52 %, deterministic GP 0 %"): PILCO learns the
//! cart-pole swing-up with the full GP, and again planning on the GP's posterior mean
//! alone (`PilcoConfig::mean_only_dynamics`: the input distribution is still
//! propagated through the mean function, the model's uncertainty is discarded). Each
//! run stops at its first solved trial; the table gives, per arm, the seeds solved and
//! the trial that solved them.
//!
//! Run: `cargo run --release --example ablation_deterministic -- --seeds 1,2,3,4,5
//! --trials 10 --out ablation` (each run's summary is written to `ablation/` and read
//! back on the next call instead of being run again; `--arms gp` or `--arms mean`
//! runs one arm). `--smoke`: one seed, one learning trial per arm, small budgets.

use clap::Parser;
use propel::learning::{Pilco, PilcoConfig, Runner, Scenario};
use serde_json::Value;
use std::error::Error;
use std::path::PathBuf;

#[derive(Parser, Debug)]
struct Args {
    /// Seeds to run.
    #[arg(long, value_delimiter = ',', default_values_t = [1u64, 2, 3, 4, 5])]
    seeds: Vec<u64>,
    /// Learning trials per run at most (each run stops once solved).
    #[arg(long, default_value_t = 10)]
    trials: usize,
    /// Arms: `gp` (the full GP) and `mean` (its posterior mean only).
    #[arg(long, value_delimiter = ',', default_values_t = ["gp".to_string(), "mean".to_string()])]
    arms: Vec<String>,
    /// Folder for the runs' summaries (reused when present).
    #[arg(long, default_value = "ablation_out")]
    out: PathBuf,
    /// One seed, one learning trial per arm, small budgets (CI).
    #[arg(long)]
    smoke: bool,
}

fn config(arm: &str, smoke: bool) -> Result<PilcoConfig, Box<dyn Error>> {
    let mut c = PilcoConfig {
        mean_only_dynamics: match arm {
            "gp" => false,
            "mean" => true,
            other => return Err(format!("unknown arm {other} (gp or mean)").into()),
        },
        ..PilcoConfig::default()
    };
    if smoke {
        c.basis_functions = Some(5);
        c.restarts = 0;
        c.policy_optimizer.max_iterations = 8;
        c.model_training.optimizer.max_iterations = 30;
    }
    Ok(c)
}

/// The summary of one run: read from `out` when it is there, else run and written.
fn run(args: &Args, arm: &str, seed: u64) -> Result<Value, Box<dyn Error>> {
    let path = args.out.join(format!("{arm}-seed{seed}.json"));
    if !args.smoke
        && let Ok(text) = std::fs::read_to_string(&path)
    {
        return Ok(serde_json::from_str(&text)?);
    }
    let mut pilco = Pilco::new(Scenario::cart_pole()?, config(arm, args.smoke)?);
    let mut runner = Runner::new(seed, if args.smoke { 1 } else { args.trials });
    runner.stop_when_solved = true;
    let mut quiet = propel::learning::Silent;
    let report = runner.run(&mut pilco, &mut quiet)?;
    let mut summary = report.summary_json();
    summary["arm"] = Value::from(arm);
    std::fs::create_dir_all(&args.out)?;
    std::fs::write(&path, serde_json::to_string_pretty(&summary)?)?;
    Ok(summary)
}

fn main() -> Result<(), Box<dyn Error>> {
    let args = Args::parse();
    let seeds = if args.smoke {
        vec![args.seeds[0]]
    } else {
        args.seeds.clone()
    };
    println!(
        "{:<6} {:>5} {:>10} {:>14} {:>10}",
        "arm", "seed", "solved at", "last real J", "wall (s)"
    );
    for arm in &args.arms {
        let mut solved = Vec::new();
        for &seed in &seeds {
            let s = run(&args, arm, seed)?;
            let at = s["solved_at_trial"].as_u64();
            let trials = s["trials"].as_array().ok_or("summary without trials")?;
            let last = trials.last().ok_or("summary without trials")?;
            let real = last["real_cost"]
                .as_f64()
                .ok_or("trial without real cost")?;
            if !real.is_finite() {
                return Err(format!("{arm} seed {seed}: real cost {real}").into());
            }
            let wall = s["wall_seconds"].as_f64().unwrap_or(f64::NAN);
            let at_text = at.map_or(format!("— ({} trials)", trials.len() - 1), |t| {
                t.to_string()
            });
            println!("{arm:<6} {seed:>5} {at_text:>10} {real:>14.2} {wall:>10.0}");
            solved.extend(at);
        }
        println!(
            "{arm}: {} of {} seeds solved within {} learning trials",
            solved.len(),
            seeds.len(),
            if args.smoke { 1 } else { args.trials }
        );
    }
    Ok(())
}
