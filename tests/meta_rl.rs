//! The meta-RL pieces outside the models: the task family, the cost on a state that
//! carries a latent task variable, and the plan over [x, h].

use nalgebra::{DMatrix, DVector};
use propel::Result;
use propel::belief::Gaussian;
use propel::costs::TrigSaturatingCost;
use propel::graph::{PilcoLayout, Strategy, latent_task_graph, pilco_graph};
use propel::learning::Scenario;
use propel::models::Svgp;
use propel::node::{Evaluate, ExactMoments};
use propel::policies::OpenLoop;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::f64::consts::PI;

fn random_spd(rng: &mut StdRng, n: usize, scale: f64) -> DMatrix<f64> {
    let a = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    (&a * a.transpose()) * scale + DMatrix::identity(n, n) * 1e-3
}

/// The cost on [x, h] is the cost on x: the same expected value and variance for any
/// belief whatever its h block and correlations, the same point costs.
#[test]
fn a_cost_with_unscored_states_ignores_them() -> Result<()> {
    let mut rng = StdRng::seed_from_u64(3);
    let cost = TrigSaturatingCost::cart_pole(
        0.6,
        DVector::from_vec(vec![0.0, 0.0, 0.0, PI]),
        vec![0.25, 0.5],
    )?;
    let padded = cost.with_unscored_states(2)?;
    for _ in 0..5 {
        let m = DVector::from_fn(6, |_, _| rng.random_range(-2.0..2.0));
        let s = random_spd(&mut rng, 6, 0.2);
        let full = padded.moments(&m, &s)?;
        let part = cost.moments(
            &m.rows(0, 4).into_owned(),
            &s.view((0, 0), (4, 4)).into_owned(),
        )?;
        assert!((full.mean[0] - part.mean[0]).abs() < 1e-13);
        assert!((full.cov[(0, 0)] - part.cov[(0, 0)]).abs() < 1e-13);
        let point = padded.evaluate(&m)?.mean[0];
        assert!((point - cost.evaluate(&m.rows(0, 4).into_owned())?.mean[0]).abs() < 1e-14);
    }
    Ok(())
}

/// With h known exactly (variance 0), the plan over [x, h] predicts x as the plain
/// PILCO plan does with h fixed inside the model's input, and h stays where it is.
#[test]
fn the_latent_plan_with_a_known_task_is_the_plan_on_that_task() -> Result<()> {
    let mut rng = StdRng::seed_from_u64(8);
    let layout = PilcoLayout::pendulum();
    let (d, m, h) = (5, 8, 1);
    let hyp = DMatrix::from_fn(d + 2, 2, |k, _| match k {
        k if k < d => rng.random_range(0.0..0.6),
        k if k == d => -0.5,
        _ => -3.0,
    });
    let z = DMatrix::from_fn(m, d, |_, _| rng.random_range(-1.0..1.0));
    let v_mean = DMatrix::from_fn(m, 2, |_, _| rng.random_range(-0.3..0.3));
    let v_sqrt = vec![DMatrix::identity(m, m) * 0.05; 2];
    let model = Svgp::new(hyp.clone(), z.clone(), v_mean.clone(), v_sqrt.clone())?;
    let cost = TrigSaturatingCost::pendulum(1.0, DVector::from_vec(vec![0.0, PI]), vec![0.5])?;
    let policy = OpenLoop::new(layout.policy_inputs.len(), DVector::from_vec(vec![0.4]))?;
    let latent = latent_task_graph(
        &layout,
        h,
        policy.clone(),
        model,
        cost.with_unscored_states(h)?,
    )?
    .compile(&[Strategy::Exact])?;
    // With every inducing input's latent coordinate at 0.7 and h = 0.7 exactly, the
    // kernel's latent factor is 1 everywhere: the model is the SVGP over the four
    // known inputs with the same inducing inputs and q(u).
    let mut z_fixed = z.clone();
    for j in 0..m {
        z_fixed[(j, d - 1)] = 0.7;
    }
    let model = Svgp::new(hyp.clone(), z_fixed.clone(), v_mean.clone(), v_sqrt.clone())?;
    let latent_fixed = latent_task_graph(
        &layout,
        h,
        policy.clone(),
        model,
        cost.with_unscored_states(h)?,
    )?
    .compile(&[Strategy::Exact])?;
    let known = Svgp::new(
        hyp.clone().remove_row(d - 1),
        z_fixed.clone().remove_column(d - 1),
        v_mean,
        v_sqrt,
    )?;
    let plain = pilco_graph(&layout, policy, known, cost)?.compile(&[Strategy::Exact])?;
    let s0 = DMatrix::from_diagonal(&DVector::from_vec(vec![0.02, 0.03]));
    let x0 = Gaussian::new(DVector::from_vec(vec![0.1, 0.2]), s0.clone())?;
    let mut s1 = DMatrix::zeros(3, 3);
    s1.view_mut((0, 0), (2, 2)).copy_from(&s0);
    let xh = Gaussian::new(DVector::from_vec(vec![0.1, 0.2, 0.7]), s1)?;
    let a = latent_fixed.rollout(&xh, 4)?;
    let b = plain.rollout(&x0, 4)?;
    for (p, q) in a.beliefs.iter().zip(&b.beliefs) {
        for i in 0..2 {
            assert!((p.mean()[i] - q.mean()[i]).abs() < 1e-10);
            for j in 0..2 {
                assert!((p.cov()[(i, j)] - q.cov()[(i, j)]).abs() < 1e-10);
            }
        }
        assert!((p.mean()[2] - 0.7).abs() < 1e-14 && p.cov()[(2, 2)].abs() < 1e-14);
    }
    assert!((a.value - b.value).abs() < 1e-10);
    // And h's belief with variance never changes, whatever the model.
    let mut s2 = DMatrix::from_diagonal(&DVector::from_vec(vec![0.02, 0.03, 0.4]));
    s2[(0, 2)] = 0.01;
    s2[(2, 0)] = 0.01;
    let r = latent.rollout(
        &Gaussian::new(DVector::from_vec(vec![0.1, 0.2, -0.3]), s2)?,
        4,
    )?;
    for p in &r.beliefs {
        assert!((p.mean()[2] + 0.3).abs() < 1e-14 && (p.cov()[(2, 2)] - 0.4).abs() < 1e-14);
    }
    Ok(())
}

#[test]
fn the_cart_pole_family_changes_the_pole() -> Result<()> {
    let task = Scenario::cart_pole_with(0.7, 0.4)?;
    assert_eq!(
        (task.system.dynamics.length, task.system.dynamics.pole_mass),
        (0.7, 0.4)
    );
    assert!(Scenario::cart_pole_with(-0.5, 0.5).is_err());
    assert!(Scenario::cart_pole_with(0.5, f64::NAN).is_err());
    Ok(())
}
