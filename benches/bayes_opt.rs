//! One Bayesian-optimisation iteration at n observations of a noisy 5-parameter
//! cost (the goal: ≤ 0.5 s at n = 100): refit the surrogate from the last
//! hyper-parameters and from pilco-matlab's start, draw noisy expected improvement's
//! samples, maximise it (`AcquisitionSearch`'s defaults).
//!
//! Id: `bayes_opt/iteration/<n>`, n ∈ {50, 100}.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use propel::bayesopt::{Acquisition, AcquisitionFunction, AcquisitionSearch, Surrogate, maximise};
use propel::models::TrainingOptions;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

/// n random points of the unit cube and their noisy costs.
fn observations(n: usize, rng: &mut StdRng) -> (Vec<Vec<f64>>, Vec<f64>) {
    let u: Vec<Vec<f64>> = (0..n)
        .map(|_| (0..5).map(|_| rng.random::<f64>()).collect())
        .collect();
    let y = u
        .iter()
        .map(|p| {
            p.iter()
                .enumerate()
                .map(|(k, x)| (3.0 * x + k as f64).sin())
                .sum::<f64>()
                + 0.1 * rng.random::<f64>()
        })
        .collect();
    (u, y)
}

fn iteration(c: &mut Criterion) {
    let mut group = c.benchmark_group("bayes_opt/iteration");
    group.sample_size(20);
    for n in [50, 100] {
        let mut rng = StdRng::seed_from_u64(5);
        let (u, y) = observations(n, &mut rng);
        let options = TrainingOptions::default();
        let (last, _) = Surrogate::fit(&u[..n - 1], &y[..n - 1], None, &options).expect("fit");
        let warm = last.log_hyp();
        let search = AcquisitionSearch::default();
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                let (s, _) = Surrogate::refit(&u, &y, Some(&warm), &options).expect("fit");
                let a =
                    AcquisitionFunction::new(Acquisition::default(), &s, &mut rng).expect("draws");
                let m = maximise(
                    &|p: &[f64]| a.value_and_gradient(p),
                    5,
                    &[u[0].clone()],
                    &search,
                    &mut rng,
                )
                .expect("max");
                black_box(m.value)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, iteration);
criterion_main!(benches);
