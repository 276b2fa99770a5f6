//! Exact GP moment matching for the cart-pole model shape: D = 6 inputs, E = 4
//! outputs, fixed hyper-parameters, n training points.
//!
//! * `forward/<n>`: mean, covariance and input-output covariance;
//! * `forward_with_derivatives/<n>`: the same plus their derivatives with respect to
//!   the input mean and covariance (hand-derived path);
//! * `forward_with_adjoint/<n>`: the moments and one vector–Jacobian product with an
//!   output adjoint, as a plan's reverse pass uses them (the model's own adjoint,
//!   [`ExactMoments::moments_with_adjoint`], with its scratch kept between calls).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector};
use propel::belief::Gaussian;
use propel::belief::Moments;
use propel::models::{Gp, MomentWorkspace};
use propel::node::ExactMoments;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

const D: usize = 6;
const E: usize = 4;

fn model(n: usize) -> (Gp, Gaussian) {
    let mut rng = StdRng::seed_from_u64(7);
    let x = DMatrix::from_fn(n, D, |_, _| rng.random_range(-2.0f64..2.0));
    let y = DMatrix::from_fn(n, E, |i, a| {
        (x[(i, a)] + 0.5 * x[(i, a + 2)]).sin() + 0.1 * rng.random_range(-1.0..1.0)
    });
    let mut hyp = DMatrix::zeros(D + 2, E);
    for a in 0..E {
        for k in 0..D {
            hyp[(k, a)] = (1.0 + 0.2 * ((k + a) % 3) as f64).ln();
        }
        hyp[(D, a)] = 0.0;
        hyp[(D + 1, a)] = (0.05f64).ln();
    }
    let gp = Gp::new(x, y, hyp).expect("model");
    let a = DMatrix::from_fn(D, D, |_, _| rng.random_range(-0.3..0.3));
    let s = &a * a.transpose() + DMatrix::identity(D, D) * 0.05;
    let m = DVector::from_fn(D, |_, _| rng.random_range(-0.5..0.5));
    (gp, Gaussian::new(m, s).expect("input"))
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("gp_moment_matching");
    for n in [50, 100, 250, 500] {
        let (gp, input) = model(n);
        let mut ws = MomentWorkspace::new();
        group.bench_with_input(BenchmarkId::new("forward", n), &n, |b, _| {
            b.iter(|| {
                black_box(
                    gp.moments_fast(black_box(&input), &mut ws)
                        .expect("moments"),
                )
            })
        });
        group.bench_with_input(
            BenchmarkId::new("forward_with_derivatives", n),
            &n,
            |b, _| {
                b.iter(|| {
                    black_box(
                        gp.moment_jacobian(black_box(&input), &mut ws)
                            .expect("jacobian"),
                    )
                })
            },
        );
        let bar = Moments {
            mean: DVector::from_element(E, 1.0),
            cov: DMatrix::from_fn(E, E, |a, b| 1.0 / (1 + a + b) as f64),
            io: DMatrix::from_element(D, E, 0.5),
        };
        group.bench_with_input(BenchmarkId::new("forward_with_adjoint", n), &n, |b, _| {
            b.iter(|| {
                let adjoint = gp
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
