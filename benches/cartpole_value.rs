//! The expected long-term cost J of the PILCO cart-pole configuration and its policy
//! gradient: 10 RBF basis functions squashed to ±10 N, saturating cost of width 0.25,
//! H = 40, a GP trained on n random transitions of the cart-pole ODE.
//!
//! Ids: `exact_J/<n>` (J alone) and `<strategy>_J_grad/<n>` (J and dJ/dθ) for the
//! exact, linearize and unscented strategies, n ∈ {100, 250}. (The particle strategy
//! is not implemented yet.)

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector};
use propel::belief::Gaussian;
use propel::costs::TrigSaturatingCost;
use propel::graph::{PilcoLayout, Plan, Strategy, pilco_graph};
use propel::models::{Gp, TrainingOptions};
use propel::optim::MinimizeOptions;
use propel::policies::{RbfPolicy, Squashed};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::f64::consts::PI;
use std::hint::black_box;

const H: usize = 40;

/// pilco-matlab's cart-pole: x = [x_c, v, ω, θ], force u.
fn cart_pole(z: [f64; 4], u: f64) -> [f64; 4] {
    let (l, m, mc, b, g) = (0.5, 0.5, 0.5, 0.1, 9.82);
    let (s, c) = (z[3].sin(), z[3].cos());
    let dv = (2.0 * m * l * z[2] * z[2] * s + 3.0 * m * g * s * c + 4.0 * u - 4.0 * b * z[1])
        / (4.0 * (mc + m) - 3.0 * m * c * c);
    let dw =
        (-3.0 * m * l * z[2] * z[2] * s * c - 6.0 * (mc + m) * g * s - 6.0 * (u - b * z[1]) * c)
            / (4.0 * l * (m + mc) - 3.0 * m * l * c * c);
    [z[1], dv, dw, z[2]]
}

/// One 0.1 s zero-order-hold step, RK4 with 10 substeps.
fn step(z: [f64; 4], u: f64) -> [f64; 4] {
    let h = 0.01;
    let mut x = z;
    let add = |a: [f64; 4], b: [f64; 4], t: f64| {
        [
            a[0] + t * b[0],
            a[1] + t * b[1],
            a[2] + t * b[2],
            a[3] + t * b[3],
        ]
    };
    for _ in 0..10 {
        let k1 = cart_pole(x, u);
        let k2 = cart_pole(add(x, k1, h / 2.0), u);
        let k3 = cart_pole(add(x, k2, h / 2.0), u);
        let k4 = cart_pole(add(x, k3, h), u);
        for i in 0..4 {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    x
}

/// The trained model, the policy, the cost and x₀ for n training transitions.
fn setup(n: usize) -> (Gp, Squashed<RbfPolicy>, TrigSaturatingCost, Gaussian) {
    let mut rng = StdRng::seed_from_u64(11);
    let mut inputs = DMatrix::zeros(n, 6);
    let mut targets = DMatrix::zeros(n, 4);
    for i in 0..n {
        let z = [
            rng.random_range(-1.0..1.0),
            rng.random_range(-2.0..2.0),
            rng.random_range(-6.0..6.0),
            rng.random_range(-PI..PI),
        ];
        let u = rng.random_range(-10.0..10.0);
        let next = step(z, u);
        inputs
            .row_mut(i)
            .copy_from_slice(&[z[0], z[1], z[2], z[3].sin(), z[3].cos(), u]);
        for k in 0..4 {
            targets[(i, k)] = next[k] - z[k] + 0.01 * rng.random_range(-1.0..1.0);
        }
    }
    let options = TrainingOptions {
        optimizer: MinimizeOptions {
            max_iterations: 100,
            ..MinimizeOptions::default()
        },
        ..TrainingOptions::default()
    };
    let (gp, _) = Gp::fit(inputs, targets, &options).expect("GP");
    let centres = DMatrix::from_fn(10, 5, |_, _| rng.random_range(-1.0..1.0));
    let actions = DMatrix::from_fn(10, 1, |_, _| rng.random_range(-1.0..1.0));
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

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("cartpole_value");
    group.sample_size(20);
    for n in [100, 250] {
        let parts = setup(n);
        let x0 = parts.3.clone();
        let plan = compile(&parts, Strategy::Exact);
        group.bench_with_input(BenchmarkId::new("exact_J", n), &n, |b, _| {
            b.iter(|| black_box(plan.rollout(black_box(&x0), H).expect("rollout").value))
        });
        for (name, strategy) in [
            ("exact", Strategy::Exact),
            ("linearize", Strategy::Linearize),
            ("unscented", Strategy::unscented()),
        ] {
            let plan = compile(&parts, strategy);
            group.bench_with_input(BenchmarkId::new(format!("{name}_J_grad"), n), &n, |b, _| {
                b.iter(|| {
                    black_box(
                        plan.rollout_with_gradient(black_box(&x0), H)
                            .expect("gradient")
                            .1,
                    )
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
