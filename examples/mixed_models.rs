//! Different learned models in one step graph, each with its own strategy.
//!
//! The cart-pole's one-step graph is PILCO's, except that its dynamics are two
//! models of different types reading the same input [x_c, v, ω, sin θ, cos θ, u]:
//!
//! * the cart (Δx_c, Δv) by Bayesian linear regression on 200 random Fourier features
//!   (evidence-maximised), propagated by exact moment matching;
//! * the pole (Δω, Δθ) by a full GP (exact moment matching), or with `--pole pnn` by
//!   a probabilistic neural network propagated by the unscented transform (it has no
//!   exact moments: the compiler picks the next strategy in the preference list).
//!
//! The example prints the plan (every node and its strategy), rolls the belief out with
//! dJ/dθ over the policy's parameters, checks a few of those derivatives against
//! central differences, and compares the beliefs with 10⁵ particles of the same
//! graph (GP nodes drawing function-consistent samples, the others their predictive
//! distributions).
//!
//! Run: `cargo run --release --example mixed_models [-- --pole gp|pnn] [--smoke]`.

use clap::{Parser, ValueEnum};
use nalgebra::{DMatrix, DVector};
use propel::belief::Gaussian;
use propel::costs::TrigSaturatingCost;
use propel::env::{CartPole, random_transitions};
use propel::graph::{GraphBuilder, PilcoLayout, Plan, Port, Strategy};
use propel::models::{Blr, BlrFitOptions, Features, Gp, Pnn, PnnOptions, TrainingOptions};
use propel::optim::MinimizeOptions;
use propel::policies::{RbfPolicy, Squashed};
use propel::transforms::{Affine, Trig};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::f64::consts::PI;
use std::time::Instant;

#[derive(Clone, Copy, ValueEnum)]
enum Pole {
    /// A full GP, exact moments.
    Gp,
    /// A probabilistic neural network, unscented transform.
    Pnn,
}

#[derive(Parser)]
#[command(about = "A BLR and a GP (or a network) in one cart-pole step graph")]
struct Args {
    /// The model of the pole's dynamics.
    #[arg(long, value_enum, default_value = "gp")]
    pole: Pole,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A small, fast run for CI.
    #[arg(long)]
    smoke: bool,
}

/// Adds the pole's model node to the graph, reading the given port.
type AddPole = Box<dyn Fn(&mut GraphBuilder, &Port) -> propel::Result<Port>>;

/// Columns `cols` of `m`.
fn columns(m: &DMatrix<f64>, cols: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), cols.len(), |r, c| m[(r, cols[c])])
}

/// PILCO's cart-pole step with the dynamics split into a cart and a pole node.
fn step_graph(
    layout: &PilcoLayout,
    policy: Squashed<RbfPolicy>,
    cart: Blr,
    pole: &AddPole,
) -> propel::Result<GraphBuilder> {
    let mut g = GraphBuilder::new(4);
    let x = g.state();
    let trig = g.node("trig", Trig::unit(4, layout.angles.clone())?, &x)?;
    let aug = g.concat(&[&x, &trig]);
    let policy_in = g.select(&aug, &layout.policy_inputs)?;
    let u = g.node("policy", policy, &policy_in)?;
    let model_in = g.concat(&[&g.select(&aug, &layout.dynamics_inputs)?, &u]);
    let cart = g.node("cart model", cart, &model_in)?;
    let pole = pole(&mut g, &model_in)?;
    let x_delta = g.concat(&[&x, &cart, &pole]);
    let mut p = DMatrix::zeros(4, 8);
    for k in 0..4 {
        p[(k, k)] = 1.0;
        p[(k, 4 + k)] = 1.0;
    }
    let next = g.node("next state", Affine::new(p, DVector::zeros(4))?, &x_delta)?;
    g.set_next_state(&next)?;
    let cost =
        TrigSaturatingCost::cart_pole(0.5, DVector::from_vec(vec![0.0, 0.0, 0.0, PI]), vec![0.25])?;
    g.cost("cost", cost, &next)?;
    g.mark("policy")?;
    Ok(g)
}

fn main() -> propel::Result<()> {
    let args = Args::parse();
    let (n, horizon, reference) = if args.smoke {
        (80, 5, 5_000)
    } else {
        (300, 20, 100_000)
    };
    let mut rng = StdRng::seed_from_u64(args.seed);
    let layout = PilcoLayout::cart_pole();
    let (states, actions, next) = random_transitions(
        &CartPole::default(),
        n,
        &[1.0, 2.0, 6.0, PI],
        10.0,
        0.1,
        &mut rng,
    )?;
    let (inputs, targets) = layout.model_data(&states, &actions, &next)?;

    // The cart by BLR on random Fourier features.
    let t = Instant::now();
    let features = Features::rff_sampled(200, DVector::from_element(6, 0.0), &mut rng)?;
    let (cart, _) = Blr::fit(
        features,
        &inputs,
        &columns(&targets, &[0, 1]),
        &BlrFitOptions::default(),
    )?;
    println!(
        "cart: BLR on 200 random Fourier features, {n} transitions, fitted in {:.1} s",
        t.elapsed().as_secs_f64()
    );

    // The pole by a GP or a network.
    let t = Instant::now();
    let pole_targets = columns(&targets, &[2, 3]);
    let pole: AddPole = match args.pole {
        Pole::Gp => {
            let options = TrainingOptions {
                optimizer: MinimizeOptions {
                    max_iterations: if args.smoke { 30 } else { 150 },
                    ..MinimizeOptions::default()
                },
                ..TrainingOptions::default()
            };
            let (gp, _) = Gp::fit(inputs.clone(), pole_targets, &options)?;
            println!(
                "pole: full GP, fitted in {:.1} s",
                t.elapsed().as_secs_f64()
            );
            Box::new(move |g, input| g.node("pole model", gp.clone(), input))
        }
        Pole::Pnn => {
            let options = PnnOptions {
                hidden: vec![64, 64],
                epochs: if args.smoke { 30 } else { 300 },
                ..PnnOptions::default()
            };
            let (net, report) = Pnn::fit(&inputs, &pole_targets, &options, &mut rng)?;
            println!(
                "pole: probabilistic network 2×64, fitted in {:.1} s (final NLL {:.3})",
                t.elapsed().as_secs_f64(),
                report.loss.last().copied().unwrap_or(f64::NAN)
            );
            Box::new(move |g, input| g.point_node("pole model", net.clone(), input))
        }
    };

    // A random squashed RBF policy.
    let centres = DMatrix::from_fn(10, 5, |_, _| rng.random_range(-1.0..1.0));
    let policy_targets = DMatrix::from_fn(10, 1, |_, _| rng.random_range(-1.0..1.0));
    let hyp =
        DMatrix::from_column_slice(7, 1, &[1.0f64, 1.0, 1.0, 0.7, 0.7, 1.0, 0.01].map(f64::ln));
    let policy = Squashed::new(RbfPolicy::new(hyp, centres, policy_targets)?, vec![10.0])?;

    // Exact where a node has it, else the unscented transform.
    let plan: Plan = step_graph(&layout, policy, cart, &pole)?
        .compile(&[Strategy::Exact, Strategy::unscented()])?;
    println!("\n{}", plan.explain());
    let x0 = Gaussian::new(DVector::zeros(4), DMatrix::identity(4, 4) * 0.01)?;

    let t = Instant::now();
    let (rollout, grad) = plan.rollout_with_gradient(&x0, horizon)?;
    println!(
        "J over {horizon} steps = {:.6}, with dJ/dθ ({} parameters) in {:.1} ms",
        rollout.value,
        grad.len(),
        t.elapsed().as_secs_f64() * 1e3
    );
    // Central differences on a few parameters.
    let theta = plan.params().to_vec();
    let mut worst: f64 = 0.0;
    let scale = grad.iter().fold(1e-8f64, |m, g| m.max(g.abs()));
    for k in (0..theta.len()).step_by((theta.len() / 5).max(1)) {
        let central = |h: f64| -> propel::Result<f64> {
            let (mut a, mut b) = (theta.clone(), theta.clone());
            a[k] += h;
            b[k] -= h;
            Ok((plan.rollout_at(&a, &x0, horizon)?.value
                - plan.rollout_at(&b, &x0, horizon)?.value)
                / (2.0 * h))
        };
        // Richardson-extrapolated from large steps: the GP's fast moment matching
        // leaves J a non-smooth noise of ~1e-9 over 20 steps (measured), which
        // smaller steps would amplify.
        let fd = (4.0 * central(5e-3)? - central(1e-2)?) / 3.0;
        worst = worst.max((fd - grad[k]).abs() / scale);
    }
    println!("largest |dJ/dθ − central difference| / max |dJ/dθ|: {worst:.2e}");

    let t = Instant::now();
    let truth = plan.rollout_particles(&x0, horizon, reference, args.seed.wrapping_add(1000))?;
    println!(
        "reference: {reference} particles in {:.1} s; J = {:.6} (± {:.6})\n",
        t.elapsed().as_secs_f64(),
        truth.value,
        truth
            .cost_var
            .iter()
            .map(|v| v / reference as f64)
            .sum::<f64>()
            .sqrt()
    );
    println!("{:>5} {:>12} {:>12}", "step", "mean err", "cov err");
    let mut bad = false;
    for step in [1, horizon / 2, horizon] {
        let (b, r) = (&rollout.beliefs[step], &truth.beliefs[step]);
        let mean_err = (0..4)
            .map(|i| (b.mean()[i] - r.mean()[i]).abs() / r.cov()[(i, i)].sqrt())
            .fold(0.0, f64::max);
        let cov_err = (b.cov() - r.cov()).norm() / r.cov().norm();
        bad |= !mean_err.is_finite() || !cov_err.is_finite();
        println!("{step:>5} {mean_err:>12.4} {cov_err:>12.4}");
    }
    println!(
        "(mean err: largest |μ − μ_ref| in reference standard deviations; cov err: ‖Σ − Σ_ref‖_F / ‖Σ_ref‖_F)"
    );
    if bad || !worst.is_finite() || worst > 1e-4 {
        return Err(propel::Error::invalid(
            "mixed-model rollout",
            format!("non-finite moments, or derivatives off by {worst:.2e}"),
        ));
    }
    Ok(())
}
