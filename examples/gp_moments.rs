//! Train a GP on a small simulated data set and push a Gaussian through it.
//!
//! The data are one-step transitions of a damped pendulum under random torques,
//! x = [angular velocity, angle], u = torque, learnt as differences
//! Δ = x_{t+1} − x_t from inputs [x; u]. The trained GP then maps an uncertain
//! state-action N(m, S) to the exact mean, covariance and input-output covariance of
//! the predicted difference (with derivatives), and a Monte-Carlo estimate shows that
//! they are right.
//!
//! Run: `cargo run --release --example gp_moments` (add `--smoke` for a quick run).

use clap::Parser;
use nalgebra::{DMatrix, DVector};
use propel::belief::Gaussian;
use propel::models::{Gp, MomentWorkspace, TrainingOptions};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use std::time::Instant;

#[derive(Parser)]
#[command(about = "Train a GP on pendulum transitions and propagate a Gaussian through it")]
struct Args {
    /// Number of training transitions.
    #[arg(long, default_value_t = 200)]
    points: usize,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Monte-Carlo samples for the check.
    #[arg(long, default_value_t = 200_000)]
    samples: usize,
    /// A small, fast run for CI.
    #[arg(long)]
    smoke: bool,
}

/// One 0.1 s step of a damped pendulum (RK4, 10 substeps).
fn pendulum_step(x: [f64; 2], u: f64) -> [f64; 2] {
    let f = |s: [f64; 2]| [(u - 0.05 * s[0] - 9.81 * s[1].sin()) / 1.0, s[0]];
    let h = 0.01;
    let mut s = x;
    for _ in 0..10 {
        let k1 = f(s);
        let k2 = f([s[0] + 0.5 * h * k1[0], s[1] + 0.5 * h * k1[1]]);
        let k3 = f([s[0] + 0.5 * h * k2[0], s[1] + 0.5 * h * k2[1]]);
        let k4 = f([s[0] + h * k3[0], s[1] + h * k3[1]]);
        for i in 0..2 {
            s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    s
}

fn main() -> propel::Result<()> {
    let args = Args::parse();
    let (n, samples) = if args.smoke {
        (40, 20_000)
    } else {
        (args.points, args.samples)
    };
    let mut rng = StdRng::seed_from_u64(args.seed);
    let mut inputs = DMatrix::zeros(n, 3);
    let mut targets = DMatrix::zeros(n, 2);
    for i in 0..n {
        let x = [rng.random_range(-4.0..4.0), rng.random_range(-3.2..3.2)];
        let u = rng.random_range(-2.5..2.5);
        let next = pendulum_step(x, u);
        let noise = |r: &mut StdRng| 0.01 * r.sample::<f64, _>(StandardNormal);
        inputs.row_mut(i).copy_from_slice(&[x[0], x[1], u]);
        targets[(i, 0)] = next[0] - x[0] + noise(&mut rng);
        targets[(i, 1)] = next[1] - x[1] + noise(&mut rng);
    }

    let t = Instant::now();
    let (gp, report) = Gp::fit(inputs, targets, &TrainingOptions::default())?;
    println!(
        "trained a GP on {n} pendulum transitions in {:.2} s",
        t.elapsed().as_secs_f64()
    );
    for (a, fit) in report.outputs.iter().enumerate() {
        let h = gp.data().log_hyp.column(a).map(f64::exp);
        println!(
            "  output {a}: {} iterations, -log likelihood {:.2}, length-scales [{:.2}, {:.2}, {:.2}], sf {:.3}, sn {:.4} ({})",
            fit.iterations, fit.neg_log_likelihood, h[0], h[1], h[2], h[3], h[4], fit.termination
        );
    }

    let m = DVector::from_vec(vec![0.5, 1.0, 0.3]);
    let s = DMatrix::from_row_slice(3, 3, &[0.20, 0.02, 0.0, 0.02, 0.05, 0.0, 0.0, 0.0, 0.10]);
    let input = Gaussian::new(m, s)?;
    let mut ws = MomentWorkspace::new();
    let t = Instant::now();
    let jac = gp.moment_jacobian(&input, &mut ws)?;
    let us = t.elapsed().as_secs_f64() * 1e6;
    let mo = &jac.moments;
    println!("\nx ~ N(m, S), m = {:?}", input.mean().as_slice());
    println!("exact moments of the predicted difference ({us:.0} µs with derivatives):");
    println!("  E[Δ]        = [{:.5}, {:.5}]", mo.mean[0], mo.mean[1]);
    println!(
        "  Cov[Δ]      = [[{:.6}, {:.6}], [{:.6}, {:.6}]]",
        mo.cov[(0, 0)],
        mo.cov[(0, 1)],
        mo.cov[(1, 0)],
        mo.cov[(1, 1)]
    );
    let cross = mo.cross_cov(input.cov());
    println!(
        "  Cov[x, Δ]ᵀ  = [{:.5}, {:.5}, {:.5}; {:.5}, {:.5}, {:.5}]",
        cross[(0, 0)],
        cross[(1, 0)],
        cross[(2, 0)],
        cross[(0, 1)],
        cross[(1, 1)],
        cross[(2, 1)]
    );
    println!(
        "  dE[Δ0]/dm   = [{:.5}, {:.5}, {:.5}]",
        jac.dm[(0, 0)],
        jac.dm[(0, 1)],
        jac.dm[(0, 2)]
    );

    // Monte Carlo: sample x, then f(x) from the GP posterior at x.
    let l = input
        .cov()
        .clone()
        .cholesky()
        .map(|c| c.l())
        .ok_or_else(|| propel::Error::invalid("S", "not positive definite"))?;
    let mut sum = DVector::zeros(2);
    let mut sq = DMatrix::zeros(2, 2);
    for _ in 0..samples {
        let z = DVector::from_fn(3, |_, _| rng.sample::<f64, _>(StandardNormal));
        let x = input.mean() + &l * z;
        let (mu, var) = gp.predict(&x)?;
        let y = DVector::from_fn(2, |a, _| {
            mu[a] + var[a].sqrt() * rng.sample::<f64, _>(StandardNormal)
        });
        sum += &y;
        sq += &y * y.transpose();
    }
    let mean = &sum / samples as f64;
    let cov = &sq / samples as f64 - &mean * mean.transpose();
    println!("Monte Carlo with {samples} samples:");
    println!("  E[Δ]        = [{:.5}, {:.5}]", mean[0], mean[1]);
    println!(
        "  Cov[Δ]      = [[{:.6}, {:.6}], [{:.6}, {:.6}]]",
        cov[(0, 0)],
        cov[(0, 1)],
        cov[(1, 0)],
        cov[(1, 1)]
    );
    let worst = (0..2)
        .map(|a| (mean[a] - mo.mean[a]).abs() / (mo.cov[(a, a)] / samples as f64).sqrt())
        .fold(0.0, f64::max);
    println!("  largest mean difference: {worst:.2} standard errors");
    if !worst.is_finite() || worst > 5.0 {
        return Err(propel::Error::Optimisation {
            reason: format!("exact and Monte-Carlo means disagree by {worst:.1} standard errors"),
        });
    }
    Ok(())
}
