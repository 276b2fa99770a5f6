//! The expected long-term cost J of the PILCO cart-pole configuration and its policy
//! gradient: 10 RBF basis functions squashed to ±10 N, saturating cost of width 0.25,
//! H = 40, a GP trained on n random transitions of the cart-pole ODE.
//!
//! Ids: `exact_J/<n>` (J alone), `<strategy>_J_grad/<n>` (J and dJ/dθ) for the
//! exact, linearize, unscented and particles (100 particles on every node)
//! strategies, and `exact_J_grad_forward/<n>` (the exact gradient by forward
//! sensitivities instead of reverse chaining), n ∈ {100, 250}; and
//! `policy_basis/exact_J/<N>` and `policy_basis/exact_J_grad/<N>`, J and its exact
//! gradient at n = 100 with N ∈ {10, 20, 50, 100, 200} basis functions (the cost of
//! the policy's moments and parameter adjoint; 100 and 200 are pilco-matlab's sizes
//! for the double pendulums).

#[path = "support/mod.rs"]
mod support;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector};
use propel::belief::Gaussian;
use propel::costs::TrigSaturatingCost;
use propel::graph::{PilcoLayout, Plan, Strategy, pilco_graph};
use propel::models::Gp;
use propel::policies::{RbfPolicy, Squashed};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::f64::consts::PI;
use std::hint::black_box;

const H: usize = 40;

/// The trained model, a policy of `basis` functions, the cost and x₀ for n training
/// transitions.
fn setup(n: usize, basis: usize) -> (Gp, Squashed<RbfPolicy>, TrigSaturatingCost, Gaussian) {
    let mut rng = StdRng::seed_from_u64(11);
    let gp = support::cart_pole_gp(n, &mut rng);
    let centres = DMatrix::from_fn(basis, 5, |_, _| rng.random_range(-1.0..1.0));
    let actions = DMatrix::from_fn(basis, 1, |_, _| rng.random_range(-1.0..1.0));
    let mut hyp = DMatrix::zeros(7, 1);
    for (k, l) in [1.0, 1.0, 1.0, 0.7, 0.7, 1.0, 0.01].iter().enumerate() {
        hyp[(k, 0)] = f64::ln(*l);
    }
    let policy = Squashed::new(
        RbfPolicy::new(hyp, centres, actions).expect("policy"),
        vec![10.0],
    )
    .expect("squash");
    let cost =
        TrigSaturatingCost::cart_pole(0.5, DVector::from_vec(vec![0.0, 0.0, 0.0, PI]), vec![0.25])
            .expect("cost");
    let x0 = Gaussian::new(DVector::zeros(4), DMatrix::identity(4, 4) * 0.01).expect("x0");
    (gp, policy, cost, x0)
}

fn compile(
    parts: &(Gp, Squashed<RbfPolicy>, TrigSaturatingCost, Gaussian),
    strategy: Strategy,
) -> Plan {
    let (gp, policy, cost, _) = parts;
    pilco_graph(
        &PilcoLayout::cart_pole(),
        policy.clone(),
        gp.clone(),
        cost.clone(),
    )
    .and_then(|g| g.compile(&[strategy]))
    .expect("plan")
}

/// J's gradient with respect to the marked (policy) parameters.
fn j_grad(plan: &Plan, x0: &Gaussian) -> Vec<f64> {
    plan.rollout_with_gradient(black_box(x0), H)
        .expect("gradient")
        .1
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("cartpole_value");
    group.sample_size(20);
    for n in [100, 250] {
        let parts = setup(n, 10);
        let x0 = parts.3.clone();
        let plan = compile(&parts, Strategy::Exact);
        group.bench_with_input(BenchmarkId::new("exact_J", n), &n, |b, _| {
            b.iter(|| black_box(plan.rollout(black_box(&x0), H).expect("rollout").value))
        });
        for (name, strategy) in [
            ("exact", Strategy::Exact),
            ("linearize", Strategy::Linearize),
            ("unscented", Strategy::unscented()),
            ("particles", Strategy::particles(100, 1)),
        ] {
            let plan = compile(&parts, strategy);
            group.bench_with_input(BenchmarkId::new(format!("{name}_J_grad"), n), &n, |b, _| {
                b.iter(|| black_box(j_grad(&plan, &x0)))
            });
        }
        // The same gradient by forward sensitivities, against the reverse chaining
        // that `rollout_with_gradient` uses for Gaussian plans.
        group.bench_with_input(BenchmarkId::new("exact_J_grad_forward", n), &n, |b, _| {
            b.iter(|| {
                black_box(
                    plan.rollout_with_forward_sensitivities(black_box(&x0), H)
                        .expect("gradient")
                        .1,
                )
            })
        });
    }
    group.finish();
    let mut group = c.benchmark_group("policy_basis");
    group.sample_size(10);
    for basis in [10, 20, 50, 100, 200] {
        let parts = setup(100, basis);
        let plan = compile(&parts, Strategy::Exact);
        let x0 = parts.3;
        group.bench_with_input(BenchmarkId::new("exact_J", basis), &basis, |b, _| {
            b.iter(|| black_box(plan.rollout(black_box(&x0), H).expect("rollout").value))
        });
        group.bench_with_input(BenchmarkId::new("exact_J_grad", basis), &basis, |b, _| {
            b.iter(|| black_box(j_grad(&plan, &x0)))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
