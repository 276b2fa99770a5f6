//! Exact mixture moment matching of an ensemble of K full GPs (the cart-pole model
//! shape, D = 6, E = 4, n = 250 each): `ensemble/mixture_forward/<K>`, K ∈ {5, 10}.
//! The members are bootstrap resamples of one trained GP's transitions with its
//! hyper-parameters; compare with `gp_moment_matching/forward/250` (one member).
//!
//! `ensemble/pnn_fit/5x3x200/<n>`: training PETS's model, 5 probabilistic networks
//! of 3×200 swish units with the default options (50 epochs, minibatches of 32), on
//! n = 1,000 cart-pole transitions (D = 6, E = 4), the members in parallel.

mod support;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector};
use propel::belief::Gaussian;
use propel::models::{Ensemble, Gp, Pnn, PnnOptions};
use propel::node::ExactMoments;
use rand::SeedableRng;
use rand::rngs::StdRng;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(11);
    let gp = support::cart_pole_gp(250, &mut rng);
    let data = gp.data().clone();
    let input = Gaussian::new(
        DVector::from_vec(vec![0.1, -0.2, 0.3, 0.4, 0.9, -0.5]),
        DMatrix::from_fn(6, 6, |i, j| if i == j { 0.02 } else { 0.002 }),
    )
    .expect("input");
    let mut group = c.benchmark_group("ensemble");
    for k in [5, 10] {
        let ens = Ensemble::fit_bootstrap(k, &data.inputs, &data.targets, &mut rng, |x, y, _| {
            Gp::new(x.clone(), y.clone(), data.log_hyp.clone())
        })
        .expect("ensemble");
        group.bench_with_input(BenchmarkId::new("mixture_forward", k), &k, |b, _| {
            b.iter(|| black_box(ens.propagate(black_box(&input)).expect("moments")))
        });
    }
    group.finish();
    let mut group = c.benchmark_group("ensemble");
    group.sample_size(10);
    let n = 1000;
    let (inputs, targets) = support::cart_pole_data(n, &mut rng);
    group.bench_with_input(BenchmarkId::new("pnn_fit/5x3x200", n), &n, |b, _| {
        b.iter(|| {
            let mut r = StdRng::seed_from_u64(3);
            black_box(
                Ensemble::fit_bootstrap(5, &inputs, &targets, &mut r, |x, y, r| {
                    Pnn::fit(x, y, &PnnOptions::default(), r).map(|f| f.0)
                })
                .expect("ensemble"),
            )
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
