//! How far do the Gaussian strategies drift from the truth over a cart-pole rollout?
//!
//! The PILCO cart-pole step graph (trig augmentation, squashed RBF policy, GP dynamics
//! trained on random transitions, saturating cost) is rolled out 20 steps by Exact,
//! Linearize, Unscented and 100 particles, and compared with 10⁵ particles as the
//! reference. Per strategy and at steps 1, 5 and 20 it prints the mean error (largest
//! |μ − μ_ref| over the state, in reference standard deviations), the covariance error
//! ‖Σ − Σ_ref‖_F / ‖Σ_ref‖_F and the milliseconds per step.
//!
//! Run: `cargo run --release --example compare_strategies [-- --json FILE] [--smoke]`.

use clap::Parser;
use nalgebra::{DMatrix, DVector};
use propel::belief::Gaussian;
use propel::costs::TrigSaturatingCost;
use propel::env::{CartPole, random_transitions};
use propel::graph::{PilcoLayout, Plan, Strategy, pilco_graph};
use propel::models::{Gp, TrainingOptions};
use propel::optim::MinimizeOptions;
use propel::policies::{RbfPolicy, Squashed};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::Serialize;
use std::f64::consts::PI;
use std::time::Instant;

#[derive(Parser)]
#[command(about = "Compare propagation strategies against a large particle reference")]
struct Args {
    /// Write the comparison as JSON to this file.
    #[arg(long)]
    json: Option<std::path::PathBuf>,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A small, fast run for CI.
    #[arg(long)]
    smoke: bool,
}

#[derive(Serialize)]
struct Row {
    strategy: &'static str,
    step: usize,
    mean_err: f64,
    cov_err: f64,
    ms_per_step: f64,
}

fn compare(b: &Gaussian, r: &Gaussian) -> (f64, f64) {
    let mean_err = (0..r.dim())
        .map(|i| (b.mean()[i] - r.mean()[i]).abs() / r.cov()[(i, i)].sqrt())
        .fold(0.0, f64::max);
    (mean_err, (b.cov() - r.cov()).norm() / r.cov().norm())
}

fn main() -> propel::Result<()> {
    let args = Args::parse();
    let (n, horizon, reference, steps): (usize, usize, usize, Vec<usize>) = if args.smoke {
        (40, 5, 4_000, vec![1, 3, 5])
    } else {
        (200, 20, 100_000, vec![1, 5, 20])
    };
    let mut rng = StdRng::seed_from_u64(args.seed);

    // 1. A GP on n random transitions of the cart-pole.
    let cart_pole = CartPole::default();
    let (states, actions, next) =
        random_transitions(&cart_pole, n, &[1.0, 2.0, 6.0, PI], 10.0, 0.1, &mut rng)?;
    let layout = PilcoLayout::cart_pole();
    let (inputs, targets) = layout.model_data(&states, &actions, &next)?;
    let options = TrainingOptions {
        optimizer: MinimizeOptions {
            max_iterations: if args.smoke { 30 } else { 150 },
            ..MinimizeOptions::default()
        },
        ..TrainingOptions::default()
    };
    let t = Instant::now();
    let (gp, _) = Gp::fit(inputs, targets, &options)?;
    println!(
        "GP on {n} random cart-pole transitions trained in {:.1} s",
        t.elapsed().as_secs_f64()
    );

    // 2. A random squashed RBF policy and the saturating cost.
    let centres = DMatrix::from_fn(10, 5, |_, _| rng.random_range(-1.0..1.0));
    let targets = DMatrix::from_fn(10, 1, |_, _| rng.random_range(-1.0..1.0));
    let hyp =
        DMatrix::from_column_slice(7, 1, &[1.0f64, 1.0, 1.0, 0.7, 0.7, 1.0, 0.01].map(f64::ln));
    let policy = Squashed::new(RbfPolicy::new(hyp, centres, targets)?, vec![10.0])?;
    let cost =
        TrigSaturatingCost::cart_pole(0.5, DVector::from_vec(vec![0.0, 0.0, 0.0, PI]), vec![0.25])?;
    let plan = |strategy: Strategy| -> propel::Result<Plan> {
        pilco_graph(&layout, policy.clone(), gp.clone(), cost.clone())?.compile(&[strategy])
    };
    let x0 = Gaussian::new(DVector::zeros(4), DMatrix::identity(4, 4) * 0.01)?;

    // 3. The reference, then every strategy.
    let exact = plan(Strategy::Exact)?;
    let t = Instant::now();
    let truth = exact.rollout_particles(&x0, horizon, reference, args.seed.wrapping_add(1000))?;
    println!(
        "reference: {reference} particles in {:.1} s\n",
        t.elapsed().as_secs_f64()
    );
    let mut rows = Vec::new();
    for (name, strategy) in [
        ("exact", Some(Strategy::Exact)),
        ("linearize", Some(Strategy::Linearize)),
        ("unscented", Some(Strategy::unscented())),
        ("particles", None),
    ] {
        let t = Instant::now();
        let beliefs = match strategy {
            Some(s) => plan(s)?.rollout(&x0, horizon)?.beliefs,
            None => {
                exact
                    .rollout_particles(&x0, horizon, 100, args.seed)?
                    .beliefs
            }
        };
        let ms = t.elapsed().as_secs_f64() * 1e3 / horizon as f64;
        for &step in &steps {
            let (mean_err, cov_err) = compare(&beliefs[step], &truth.beliefs[step]);
            rows.push(Row {
                strategy: name,
                step,
                mean_err,
                cov_err,
                ms_per_step: ms,
            });
        }
    }
    println!(
        "{:<10} {:>5} {:>10} {:>10} {:>12}",
        "strategy", "step", "mean err", "cov err", "ms/step"
    );
    for r in &rows {
        println!(
            "{:<10} {:>5} {:>10.4} {:>10.4} {:>12.3}",
            r.strategy, r.step, r.mean_err, r.cov_err, r.ms_per_step
        );
    }
    if rows
        .iter()
        .any(|r| !r.mean_err.is_finite() || !r.cov_err.is_finite())
    {
        return Err(propel::Error::invalid(
            "comparison",
            "a strategy produced non-finite moments",
        ));
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&rows)
            .map_err(|e| propel::Error::invalid("json", e.to_string()))?;
        std::fs::write(path, text).map_err(|e| propel::Error::Load {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        println!("\nwrote {}", path.display());
    }
    Ok(())
}
