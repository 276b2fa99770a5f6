//! Exact moment matching of Bayesian linear regression with random Fourier features
//! for the cart-pole model shape (D = 6 inputs, E = 4 outputs), F features, the
//! posterior fitted to 500 transitions at fixed hyper-parameters.
//!
//! * `forward/<F>`: mean, covariance and input-output covariance;
//! * `forward_with_derivatives/<F>`: the same plus their derivatives with respect to
//!   the input mean and covariance (the dense Jacobian, dual numbers);
//! * `forward_with_adjoint/<F>`: the forward pass and the hand-derived
//!   vector–Jacobian product that the engine's reverse pass applies.
//!
//! Compare with `gp_moment_matching/forward/250` in the same sitting.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector};
use propel::belief::{Gaussian, Moments};
use propel::derivatives::moment_jacobian;
use propel::models::{Blr, Features};
use propel::node::ExactMoments;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

const D: usize = 6;
const E: usize = 4;

fn model(f: usize) -> (Blr, Gaussian) {
    let mut rng = StdRng::seed_from_u64(7);
    let x = DMatrix::from_fn(500, D, |_, _| rng.random_range(-2.0f64..2.0));
    let y = DMatrix::from_fn(500, E, |i, a| {
        (x[(i, a)] + 0.5 * x[(i, a + 2)]).sin() + 0.1 * rng.random_range(-1.0..1.0)
    });
    let phi = Features::rff_sampled(f, DVector::from_element(D, 0.2), &mut rng).expect("rff");
    let blr = Blr::posterior(phi, &x, &y, &[0.0; E], &[(0.05f64).ln(); E]).expect("posterior");
    let a = DMatrix::from_fn(D, D, |_, _| rng.random_range(-0.3..0.3));
    let s = &a * a.transpose() + DMatrix::identity(D, D) * 0.05;
    let m = DVector::from_fn(D, |_, _| rng.random_range(-0.5..0.5));
    (blr, Gaussian::new(m, s).expect("input"))
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("blr_moment_matching");
    for f in [50, 200, 500] {
        let (blr, input) = model(f);
        group.bench_with_input(BenchmarkId::new("forward", f), &f, |b, _| {
            b.iter(|| black_box(blr.propagate(black_box(&input)).expect("moments")))
        });
        group.bench_with_input(
            BenchmarkId::new("forward_with_derivatives", f),
            &f,
            |b, _| {
                b.iter(|| {
                    black_box(moment_jacobian(&blr, black_box(&input), false).expect("jacobian"))
                })
            },
        );
        let bar = Moments {
            mean: DVector::from_element(E, 1.0),
            cov: DMatrix::from_fn(E, E, |a, b| 1.0 / (1 + a + b) as f64),
            io: DMatrix::from_element(D, E, 0.5),
        };
        group.bench_with_input(BenchmarkId::new("forward_with_adjoint", f), &f, |b, _| {
            b.iter(|| {
                let adjoint = blr
                    .moments_with_adjoint(None, black_box(&input))
                    .expect("has an adjoint")
                    .expect("adjoint");
                black_box(adjoint.vjp(black_box(&bar)).expect("vjp"))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
