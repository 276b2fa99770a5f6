//! One GP-MPC re-plan on the cart-pole: the squashed open-loop action sequence over
//! H = 10 steps (GP-MPC's default), the saturating cost and the track bound
//! |x| ≤ 0.75 m as chance constraints, on a GP trained on n random transitions of the
//! cart-pole ODE, n ∈ {100, 300} (the goal: ≤ 1 s median at n ≤ 300).
//!
//! Ids: `objective/<n>` (the MPC objective J + Σₜ gₜ and its gradient, one forward
//! and one reverse pass) and `replan/<n>` (one `RecedingHorizon::replan` from a fixed
//! warm start with `GpMpcConfig`'s default L-BFGS settings: at most 20 iterations).

#[path = "support/mod.rs"]
mod support;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector};
use propel::belief::Gaussian;
use propel::graph::{Plan, Strategy, pilco_graph};
use propel::learning::{
    BoundPenalty, DynamicsModel, GpMpcConfig, RecedingHorizon, Scenario, StateBound,
    StateConstraints,
};
use propel::policies::{OpenLoop, Squashed};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

/// The compiled plan on a GP trained on `n` random transitions, the constraints, the
/// start belief and the warm start.
fn setup(n: usize) -> (Plan, StateConstraints, Gaussian, Vec<f64>, GpMpcConfig) {
    let mut rng = StdRng::seed_from_u64(17);
    let gp = support::cart_pole_gp(n, &mut rng);
    let scenario = Scenario::cart_pole().expect("scenario");
    let config = GpMpcConfig {
        constraint: Some(BoundPenalty::new(StateBound {
            index: 0,
            bound: 0.75,
        })),
        ..GpMpcConfig::default()
    };
    let actions = Squashed::new(
        OpenLoop::new(scenario.layout.policy_inputs.len(), DVector::zeros(1)).expect("u"),
        scenario.max_u.clone(),
    )
    .expect("squashed");
    let mut g = pilco_graph(
        &scenario.layout,
        actions,
        DynamicsModel::Full(gp),
        scenario.cost.clone(),
    )
    .expect("graph");
    g.mark_per_step("policy", config.horizon).expect("mark");
    let plan = g.compile(&[Strategy::Exact]).expect("plan");
    let x0 = Gaussian::new(DVector::zeros(4), DMatrix::identity(4, 4) * 0.01).expect("x0");
    let warm: Vec<f64> = (0..config.horizon)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let constraints = config.constraints().expect("constraints");
    (plan, constraints, x0, warm, config)
}

fn replan(c: &mut Criterion) {
    let mut group = c.benchmark_group("gp_mpc");
    group.sample_size(10);
    for n in [100, 300] {
        let (plan, constraints, x0, warm, config) = setup(n);
        let planner = RecedingHorizon {
            plan: &plan,
            horizon: config.horizon,
            objective: &constraints,
            options: &config.replan,
            random_starts: config.random_starts,
        };
        group.bench_with_input(BenchmarkId::new("objective", n), &n, |b, _| {
            b.iter(|| black_box(planner.predict(&warm, &x0).expect("objective")))
        });
        group.bench_with_input(BenchmarkId::new("replan", n), &n, |b, _| {
            b.iter(|| black_box(planner.replan(&x0, warm.clone()).expect("replan")))
        });
    }
    group.finish();
}

criterion_group!(benches, replan);
criterion_main!(benches);
