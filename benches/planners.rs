//! `planners/cem_iteration/<model>`: one CEM iteration of PETS's size — 400 candidate
//! action sequences × 20 particles × H = 30 — rolled out through the cart-pole step
//! (open-loop action per step, the learned model predicting the state change, the
//! saturating cost) by `Plan::rollout_candidates`.
//!
//! * `pnn-ensemble`: 5 probabilistic networks of 3 × 200 swish units (random
//!   weights: the cost does not depend on them) with TS∞ particles, 240 000 network
//!   evaluations an iteration, the workload of `../shared/anchors/jax_cem_timing.py`;
//!   the networks' batch pass in f32 as PETS runs it (and as JAX's is), and
//!   `pnn-ensemble-f64` the same in f64.
//! * `gp`: the cart-pole GP at n = 250, particles drawn with fantasy data.

#[path = "support/mod.rs"]
mod support;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector};
use propel::belief::Gaussian;
use propel::costs::TrigSaturatingCost;
use propel::graph::{GraphBuilder, Plan, Strategy};
use propel::models::{BatchPrecision, Dense, Ensemble, Gp, Pnn, PnnData, TrajectorySampling};
use propel::policies::OpenLoop;
use propel::transforms::{Affine, Trig};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::f64::consts::PI;
use std::hint::black_box;

const H: usize = 30;
const CANDIDATES: usize = 400;
const PARTICLES: usize = 20;

/// A network of `hidden` layers of `width` swish units from `d` inputs to `e`
/// outputs, with random weights of unit-variance activations.
fn random_pnn(d: usize, e: usize, width: usize, hidden: usize, rng: &mut StdRng) -> Pnn {
    let mut layers = Vec::new();
    let mut fan_in = d;
    for l in 0..=hidden {
        let out = if l == hidden { 2 * e } else { width };
        let scale = (1.0 / fan_in as f64).sqrt();
        layers.push(Dense {
            weights: DMatrix::from_fn(fan_in, out, |_, _| scale * rng.random_range(-1.7..1.7)),
            bias: DVector::zeros(out),
        });
        fan_in = out;
    }
    Pnn::new(PnnData {
        layers,
        max_log_var: DVector::from_element(e, 0.5),
        min_log_var: DVector::from_element(e, -10.0),
        input_mean: DVector::zeros(d),
        input_scale: DVector::from_element(d, 1.0),
        output_mean: DVector::zeros(e),
        output_scale: DVector::from_element(e, 0.1),
    })
    .expect("network")
}

/// The learned model of the step.
enum Model {
    Gp(Box<Gp>),
    Ensemble(Ensemble<Pnn>),
}

/// The cart-pole step with an open-loop action sequence marked per step: the model
/// reads [x, ẋ, θ̇, sin θ, cos θ, u] and predicts Δx.
fn plan(model: Model) -> Plan {
    let mut g = GraphBuilder::new(4);
    let x = g.state();
    let trig = g
        .node("trig", Trig::unit(4, vec![3]).expect("trig"), &x)
        .expect("node");
    let aug = g.concat(&[&x, &trig]);
    let u = g
        .node(
            "actions",
            OpenLoop::new(4, DVector::zeros(1)).expect("u"),
            &x,
        )
        .expect("node");
    let seen = g.select(&aug, &[0, 1, 2, 4, 5]).expect("select");
    let model_in = g.concat(&[&seen, &u]);
    let delta = match model {
        Model::Gp(gp) => g.node("dynamics", *gp, &model_in),
        Model::Ensemble(e) => g.point_node("dynamics", e, &model_in),
    }
    .expect("node");
    let x_delta = g.concat(&[&x, &delta]);
    let add = Affine::new(
        DMatrix::from_fn(4, 8, |i, j| f64::from(j % 4 == i)),
        DVector::zeros(4),
    )
    .expect("add");
    let next = g.node("next state", add, &x_delta).expect("node");
    g.set_next_state(&next).expect("next");
    let cost =
        TrigSaturatingCost::cart_pole(0.5, DVector::from_vec(vec![0.0, 0.0, 0.0, PI]), vec![0.25])
            .expect("cost");
    g.cost("cost", cost, &next).expect("cost");
    g.mark_per_step("actions", H).expect("mark");
    g.compile(&[Strategy::Exact, Strategy::Linearize])
        .expect("plan")
}

fn bench(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(5);
    let candidates: Vec<Vec<f64>> = (0..CANDIDATES)
        .map(|_| (0..H).map(|_| rng.random_range(-10.0..10.0)).collect())
        .collect();
    let x0 = Gaussian::new(DVector::zeros(4), DMatrix::identity(4, 4) * 0.01).expect("x0");
    let members: Vec<Pnn> = (0..5).map(|_| random_pnn(6, 4, 200, 3, &mut rng)).collect();
    let ensemble = |precision| {
        let members = members
            .iter()
            .map(|m| m.clone().with_batch_precision(precision))
            .collect();
        let ensemble = Ensemble::new(members)
            .expect("ensemble")
            .with_sampling(TrajectorySampling::TsInf);
        plan(Model::Ensemble(ensemble))
    };
    let plans = [
        ("pnn-ensemble", ensemble(BatchPrecision::Single)),
        ("pnn-ensemble-f64", ensemble(BatchPrecision::Double)),
        (
            "gp",
            plan(Model::Gp(Box::new(support::cart_pole_gp(250, &mut rng)))),
        ),
    ];
    let mut group = c.benchmark_group("planners");
    group.sample_size(10);
    for (name, p) in &plans {
        group.bench_function(format!("cem_iteration/{name}"), |b| {
            b.iter(|| {
                p.rollout_candidates(black_box(&candidates), &x0, H, PARTICLES, 3)
                    .expect("rollouts")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
