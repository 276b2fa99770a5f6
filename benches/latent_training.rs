//! One evaluation of the latent-task SVGP's training objective and its hand-derived
//! gradient (`task_bound_and_gradient`) at the meta-RL example's size: 6 tasks × 240
//! transitions, D = 6 known inputs, H = 2 latent coordinates, E = 4 outputs, M = 100
//! inducing inputs. One L-BFGS iteration of the meta-model's training costs one to a
//! few of these.
//!
//! Id: `latent_training/bound_and_gradient/<M>`, M ∈ {50, 100}.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::DMatrix;
use propel::models::latent_training::task_bound_and_gradient;
use propel::models::task_statistics::TaskRows;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

fn bound_and_gradient(c: &mut Criterion) {
    let mut group = c.benchmark_group("latent_training/bound_and_gradient");
    group.sample_size(20);
    let (tasks, per, d, h, e) = (6, 240, 6, 2, 4);
    let mut rng = StdRng::seed_from_u64(3);
    let n = tasks * per;
    let x = DMatrix::from_fn(n, d, |_, _| rng.random_range(-2.0..2.0));
    let task: Vec<usize> = (0..n).map(|i| i / per).collect();
    let y = DMatrix::from_fn(n, e, |i, a| {
        (x[(i, a)] + 0.3 * task[i] as f64).sin() + 0.01 * rng.random_range(-1.0..1.0)
    });
    let rows = TaskRows::new(&x, &task, &y, tasks).expect("rows");
    let hyp = DMatrix::from_fn(d + h + 2, e, |k, _| match k {
        k if k < d + h => rng.random_range(0.0..1.0),
        k if k == d + h => 0.0,
        _ => -3.0,
    });
    let mu = DMatrix::from_fn(tasks, h, |_, _| rng.random_range(-1.0..1.0));
    let var = DMatrix::from_element(tasks, h, 0.1);
    for m in [50, 100] {
        let z = DMatrix::from_fn(m, d + h, |_, _| rng.random_range(-2.0..2.0));
        group.bench_with_input(BenchmarkId::from_parameter(m), &m, |b, _| {
            b.iter(|| {
                let (f, g) = task_bound_and_gradient(&rows, &hyp, &z, &mu, &var).expect("bound");
                black_box((f, g))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bound_and_gradient);
criterion_main!(benches);
