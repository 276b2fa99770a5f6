//! A user's own node, written only as a generic point function — no derivative code,
//! no moment code — gets Linearize, Unscented, Particles and gradients for free.
//!
//! The node is one 0.05 s Euler step of a damped, torqued pendulum, with its damping
//! coefficient as a parameter. It sits in a graph with a linear policy and a
//! saturating cost; both the policy's parameters and the damping are marked, so the
//! rollout returns dJ/dθ for all of them. Exact moment matching is refused for the
//! custom node, with the reason. The gradients and the node's derivatives are
//! checked with [`propel::testing`], as a user's own tests would check them.
//!
//! Run: `cargo run --release --example custom_node`.

use nalgebra::{DMatrix, DVector, dmatrix, dvector};
use propel::belief::Gaussian;
use propel::costs::SaturatingCost;
use propel::graph::{GraphBuilder, Plan, PointNode, Strategy};
use propel::node::{Evaluate, Node, Prediction, check_point};
use propel::policies::LinearPolicy;
use propel::scalar::Scalar;
use propel::testing::{check_gradient, check_rollout, check_strategy_derivatives};

/// x = [ω, θ], input [ω, θ, u]; parameter: the damping b.
#[derive(Debug)]
struct Pendulum {
    dt: f64,
    damping: f64,
}

impl Node for Pendulum {
    fn name(&self) -> &'static str {
        "Pendulum"
    }
    fn input_dim(&self) -> usize {
        3
    }
    fn output_dim(&self) -> usize {
        2
    }
    fn params(&self) -> Vec<f64> {
        vec![self.damping]
    }
}

impl Evaluate for Pendulum {
    fn evaluate_with<T: Scalar>(&self, p: &[T], x: &DVector<T>) -> propel::Result<Prediction<T>> {
        check_point(self, x)?;
        let (w, th, u) = (x[0], x[1], x[2]);
        let dt = T::cst(self.dt);
        let acc = u - p[0] * w - th.sin() * T::cst(9.81);
        Ok(Prediction::point(DVector::from_vec(vec![
            w + acc * dt,
            th + w * dt,
        ])))
    }
}

fn graph(strategy: Strategy) -> propel::Result<Plan> {
    let mut g = GraphBuilder::new(2);
    let x = g.state();
    let u = g.node(
        "policy",
        LinearPolicy::new(dmatrix![-1.0, -2.0], dvector![0.0])?,
        &x,
    )?;
    let xu = g.concat(&[&x, &u]);
    let next = g.point_node(
        "pendulum",
        Pendulum {
            dt: 0.05,
            damping: 0.2,
        },
        &xu,
    )?;
    g.set_next_state(&next)?;
    // Bring the swinging pendulum to rest, hanging down.
    let rest = SaturatingCost::new(
        dvector![0.0, 0.0],
        DMatrix::from_diagonal(&dvector![0.1, 1.0]),
    )?;
    g.cost("cost", rest, &next)?;
    g.mark("policy")?;
    g.mark("pendulum")?;
    g.compile(&[strategy])
}

fn main() -> propel::Result<()> {
    let x0 = Gaussian::new(dvector![0.0, 1.0], dmatrix![0.01, 0.0; 0.0, 0.01])?;
    match graph(Strategy::Exact) {
        Err(e) => println!("Exact, as expected, is refused:\n  {e}\n"),
        Ok(_) => {
            return Err(propel::Error::invalid(
                "strategy",
                "Exact should be refused for a point-only node",
            ));
        }
    }
    // Particles: 200 samples with fixed random numbers, so J is a smooth function of
    // θ and its reparameterised gradient is checked the same way.
    for strategy in [
        Strategy::Linearize,
        Strategy::unscented(),
        Strategy::particles(200, 7),
    ] {
        let plan = graph(strategy)?;
        println!("{}", plan.explain());
        let (rollout, grad) = plan.rollout_with_gradient(&x0, 30)?;
        println!("J over 30 steps = {:.6}", rollout.value);

        // The kit's checks, as a user's own test would run them: the gradient
        // against finite differences of J, every belief symmetric PSD, and the
        // node's derivatives under the strategy against finite differences.
        let theta = plan.params().to_vec();
        let gradient = check_gradient(&plan, &theta, &x0, 30, 1e-5)?.ensure()?;
        println!("  dJ/dθ = {grad:+.6?}\n  {gradient}");
        println!("  {}", check_rollout(&rollout)?.ensure()?);
        if !matches!(strategy, Strategy::Particles(_)) {
            let node = PointNode(Pendulum {
                dt: 0.05,
                damping: 0.2,
            });
            let input = Gaussian::new(dvector![0.1, 0.9, -0.5], DMatrix::identity(3, 3) * 0.02)?;
            let local =
                check_strategy_derivatives("pendulum", &node, strategy, &input, true, 1e-6)?;
            println!("  {}", local.ensure()?);
        }
        let last = rollout
            .beliefs
            .last()
            .map(|b| b.mean().clone())
            .unwrap_or_default();
        println!(
            "  mean state after 30 steps: ω = {:.3}, θ = {:.3}\n",
            last[0], last[1]
        );
    }
    Ok(())
}
