//! Properties of the engine: graphs, compilation, rollouts and gradients.
//!
//! * on random linear-Gaussian graphs, Exact reproduces the Kalman prediction and the
//!   exact expected quadratic cost;
//! * dJ/dθ by reverse chaining agrees with central finite differences of J, on linear
//!   graphs and on a PILCO-style step (GP dynamics, squashed RBF policy, saturating
//!   cost);
//! * every covariance after every step is symmetric PSD;
//! * malformed graphs are typed errors of the builder or the compiler.

use nalgebra::{DMatrix, DVector};
use propel::Error;
use propel::belief::Gaussian;
use propel::costs::{ChanceConstraint, QuadraticCost, TrigSaturatingCost};
use propel::graph::{ExactNode, GraphBuilder, PilcoLayout, Plan, Strategy, pilco_graph};
use propel::models::Gp;
use propel::policies::{LinearPolicy, OpenLoop, RbfPolicy, Squashed};
use propel::testing::{
    LinearGaussian, check_covariance, check_gradient, check_kalman, check_rollout, richardson,
};
use propel::transforms::Affine;
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(20261214),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

fn uniform(rng: &mut StdRng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo..hi)
}

fn random(rng: &mut StdRng, r: usize, c: usize, scale: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| uniform(rng, -scale, scale))
}

fn spd(rng: &mut StdRng, d: usize, scale: f64) -> DMatrix<f64> {
    let a = random(rng, d, d, 1.0);
    (&a * a.transpose()) * (scale / d as f64) + DMatrix::identity(d, d) * (0.05 * scale)
}

/// A random linear-Gaussian graph of the testing kit.
fn linear_graph(rng: &mut StdRng, strategy: Strategy) -> LinearGaussian {
    LinearGaussian::random(rng, strategy).expect("linear graph")
}

/// [A, B] for x' = A x + B u.
fn stacked(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    let (d, u) = (a.nrows(), b.ncols());
    let mut ab = DMatrix::zeros(d, d + u);
    ab.view_mut((0, 0), (d, d)).copy_from(a);
    ab.view_mut((0, d), (d, u)).copy_from(b);
    ab
}

/// x' = A x + B u as the graph's dynamics and next state.
fn linear_step(
    g: &mut GraphBuilder,
    x: &propel::graph::Port,
    u: &propel::graph::Port,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
) -> propel::graph::Port {
    let xu = g.concat(&[x, u]);
    let dynamics = Affine::new(stacked(a, b), DVector::zeros(a.nrows())).expect("A");
    let next = g.node("dynamics", dynamics, &xu).expect("node");
    g.set_next_state(&next).expect("next");
    next
}

fn gaussian(rng: &mut StdRng, d: usize, scale: f64) -> Gaussian {
    Gaussian::new(
        DVector::from_fn(d, |_, _| uniform(rng, -1.0, 1.0)),
        spd(rng, d, scale),
    )
    .expect("gaussian")
}

/// A PILCO-style pendulum step with a small random GP and RBF policy.
fn pilco_plan(rng: &mut StdRng, strategy: Strategy) -> Plan {
    let n = 15;
    let inputs = random(rng, n, 4, 1.5);
    let targets = DMatrix::from_fn(n, 2, |i, a| 0.3 * (inputs[(i, a)] + inputs[(i, 3)]).sin());
    let mut hyp = DMatrix::zeros(6, 2);
    for a in 0..2 {
        for k in 0..4 {
            hyp[(k, a)] = uniform(rng, 0.0, 0.5);
        }
        hyp[(4, a)] = uniform(rng, -1.0, 0.0);
        hyp[(5, a)] = -3.0;
    }
    let gp = Gp::new(inputs, targets, hyp).expect("gp");
    let mut phyp = DMatrix::zeros(5, 1);
    for k in 0..3 {
        phyp[(k, 0)] = uniform(rng, -0.3, 0.3);
    }
    let rbf = RbfPolicy::new(phyp, random(rng, 4, 3, 1.0), random(rng, 4, 1, 1.0)).expect("rbf");
    let policy = Squashed::new(rbf, vec![2.5]).expect("squash");
    let cost = TrigSaturatingCost::pendulum(
        1.0,
        DVector::from_vec(vec![0.0, std::f64::consts::PI]),
        vec![0.5],
    )
    .expect("cost");
    let mut g = pilco_graph(&PilcoLayout::pendulum(), policy, gp, cost).expect("graph");
    g.discount(0.95);
    g.compile(&[strategy]).expect("compile")
}

fn check_psd(what: &str, c: &DMatrix<f64>) -> Result<(), TestCaseError> {
    check_covariance(what, c).ensure()?;
    Ok(())
}

/// dJ/dθ at the plan's own θ against finite differences (the testing kit's check).
fn check_plan_gradient(
    plan: &Plan,
    x0: &Gaussian,
    horizon: usize,
    tol: f64,
) -> Result<(), TestCaseError> {
    check_gradient(plan, plan.params(), x0, horizon, tol)?.ensure()?;
    Ok(())
}

/// The gradient of `f` at `theta` by the kit's Richardson-extrapolated central
/// differences.
fn fd(f: impl Fn(&[f64]) -> f64, theta: &[f64], h: f64) -> Vec<f64> {
    (0..theta.len())
        .map(|k| {
            let shifted = |t: f64| {
                let mut p = theta.to_vec();
                p[k] += t;
                Ok(vec![f(&p)])
            };
            richardson(shifted, h).expect("differences")[0]
        })
        .collect()
}

fn close(what: &str, a: &[f64], b: &[f64], tol: f64) -> Result<(), TestCaseError> {
    let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-8);
    let err = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale;
    prop_assert!(err <= tol, "{what}: relative error {err:.3e}\n{a:?}\n{b:?}");
    Ok(())
}

proptest! {
    #![proptest_config(config(32))]

    #[test]
    fn gaussian_strategies_reproduce_the_kalman_prediction(seed in any::<u64>()) {
        for strategy in [Strategy::Exact, Strategy::Linearize, Strategy::unscented(), Strategy::particles(40, seed)] {
            kalman_case(seed, strategy)?;
        }
    }

    #[test]
    fn linear_gradients_match_finite_differences(seed in any::<u64>()) {
        for strategy in [Strategy::Exact, Strategy::Linearize, Strategy::unscented(), Strategy::particles(40, seed)] {
            let mut rng = StdRng::seed_from_u64(seed);
            let lin = linear_graph(&mut rng, strategy);
            let x0 = gaussian(&mut rng, lin.a.nrows(), 0.5);
            check_plan_gradient(&lin.plan, &x0, 5, 1e-6)?;
        }
    }
}

fn kalman_case(seed: u64, strategy: Strategy) -> Result<(), TestCaseError> {
    let mut rng = StdRng::seed_from_u64(seed);
    let lin = linear_graph(&mut rng, strategy);
    let x0 = gaussian(&mut rng, lin.a.nrows(), 0.5);
    check_kalman(&lin, &x0, 6, 1e-11)?.ensure()?;
    check_rollout(&lin.plan.rollout(&x0, 6).expect("rollout"))?.ensure()?;
    Ok(())
}

proptest! {
    #![proptest_config(config(8))]

    #[test]
    fn pilco_gradients_match_finite_differences(seed in any::<u64>()) {
        for strategy in [Strategy::Exact, Strategy::Linearize, Strategy::unscented(), Strategy::particles(50, seed)] {
            pilco_gradient_case(seed, strategy)?;
        }
    }
}

fn pilco_gradient_case(seed: u64, strategy: Strategy) -> Result<(), TestCaseError> {
    {
        let mut rng = StdRng::seed_from_u64(seed);
        let plan = pilco_plan(&mut rng, strategy);
        let x0 = Gaussian::new(
            DVector::from_vec(vec![
                uniform(&mut rng, -0.5, 0.5),
                uniform(&mut rng, -0.5, 0.5),
            ]),
            DMatrix::identity(2, 2) * 0.02,
        )
        .expect("x0");
        let (r, grad) = plan.rollout_with_gradient(&x0, 5).expect("gradient");
        for (t, b) in r.beliefs.iter().enumerate() {
            check_psd(&format!("step {t}"), b.cov())?;
        }
        check_plan_gradient(&plan, &x0, 5, 1e-5)?;
        // Forward sensitivities and reverse chaining are the same derivative.
        let (fr, fgrad) = plan
            .rollout_with_forward_sensitivities(&x0, 5)
            .expect("forward");
        close(
            &format!("forward vs reverse dJ/dθ ({strategy})"),
            &fgrad,
            &grad,
            1e-10,
        )?;
        prop_assert!((fr.value - r.value).abs() <= 1e-12 * r.value.abs().max(1.0));
        close(
            "forward vs reverse Var[c]",
            &fr.cost_var,
            &r.cost_var,
            1e-10,
        )?;
    }
    Ok(())
}

#[test]
fn malformed_graphs_are_typed_errors() {
    let lin =
        LinearPolicy::new(DMatrix::from_element(1, 2, 0.1), DVector::zeros(1)).expect("policy");
    let cost = || QuadraticCost::new(DVector::zeros(2), DMatrix::identity(2, 2)).expect("cost");
    let dynamics = || {
        Affine::new(
            DMatrix::from_row_slice(2, 3, &[1.0, 0.1, 0.0, 0.0, 1.0, 0.1]),
            DVector::zeros(2),
        )
        .expect("a")
    };

    // Dimension mismatch at the node, named.
    let mut g = GraphBuilder::new(3);
    let x = g.state();
    match g.node("policy", lin.clone(), &x) {
        Err(Error::DimensionMismatch {
            context,
            expected: 2,
            got: 3,
        }) => assert!(context.contains("policy")),
        other => panic!("{other:?}"),
    }

    // Missing next state, missing cost, unused node, foreign port, unknown mark.
    let build = |next: bool, cost_too: bool, unused: bool| {
        let mut g = GraphBuilder::new(2);
        let x = g.state();
        let u = g.node("policy", lin.clone(), &x).expect("node");
        let xu = g.concat(&[&x, &u]);
        let n = g.node("dynamics", dynamics(), &xu).expect("node");
        if unused {
            g.node("spare", lin.clone(), &x).expect("node");
        }
        if next {
            g.set_next_state(&n).expect("next");
        }
        if cost_too {
            g.cost("cost", cost(), &n).expect("cost");
        }
        g.compile(&[Strategy::Exact])
    };
    assert!(build(true, true, false).is_ok());
    assert!(matches!(
        build(false, true, false),
        Err(Error::Graph { .. })
    ));
    assert!(matches!(
        build(true, false, false),
        Err(Error::Graph { .. })
    ));
    match build(true, true, true) {
        Err(Error::Graph { node, .. }) => assert_eq!(node, "spare"),
        other => panic!("{other:?}"),
    }
    let other = GraphBuilder::new(2);
    let foreign = other.state();
    let mut g = GraphBuilder::new(2);
    let x = g.state();
    let u = g.node("policy", lin.clone(), &foreign).expect("node");
    let xu = g.concat(&[&x, &u]);
    let n = g.node("dynamics", dynamics(), &xu).expect("node");
    g.set_next_state(&n).expect("next");
    g.cost("cost", cost(), &n).expect("cost");
    assert!(matches!(
        g.compile(&[Strategy::Exact]),
        Err(Error::Graph { .. })
    ));
    let mut g = GraphBuilder::new(2);
    assert!(matches!(g.mark("nothing"), Err(Error::Graph { .. })));
    // An empty preference list names the node.
    let mut g = GraphBuilder::new(2);
    let x = g.state();
    let u = g.node("policy", lin.clone(), &x).expect("node");
    let xu = g.concat(&[&x, &u]);
    let n = g.node("dynamics", dynamics(), &xu).expect("node");
    g.set_next_state(&n).expect("next");
    g.cost("cost", cost(), &n).expect("cost");
    match g.compile(&[]) {
        Err(Error::UnsupportedStrategy { node, .. }) => assert_eq!(node, "policy"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn explain_names_every_node_and_strategy() {
    let mut rng = StdRng::seed_from_u64(5);
    let plan = pilco_plan(&mut rng, Strategy::Exact);
    let text = plan.explain();
    for name in ["trig", "policy", "dynamics", "next state", "cost"] {
        assert!(text.contains(name), "{text}");
    }
    assert!(text.contains("exact"));
    assert!(text.contains("parameters marked"));
}

#[test]
fn numerical_failures_name_the_node_and_step() {
    let mut rng = StdRng::seed_from_u64(9);
    let lin = linear_graph(&mut rng, Strategy::Exact);
    let d = lin.a.nrows();
    let bad = Gaussian::new_unchecked(DVector::from_element(d, f64::NAN), DMatrix::identity(d, d));
    match lin.plan.rollout(&bad, 3) {
        Err(Error::Rollout { step: 1, node, .. }) => assert_eq!(node, "policy"),
        other => panic!("{other:?}"),
    }
}

/// Bonferroni-corrected 3σ threshold for `k` comparisons.
fn z_crit(k: usize) -> f64 {
    use statrs::distribution::{ContinuousCDF, Normal};
    Normal::standard().inverse_cdf(1.0 - 0.0027 / (2.0 * k as f64))
}

/// Mean and covariance of the particles against a reference Gaussian, entry by entry,
/// in standard errors (mean: √(Σ_ii/N); covariance: √((Σ_ii Σ_jj + Σ_ij²)/N)).
fn check_particles(
    what: &str,
    got: &Gaussian,
    want: &Gaussian,
    n: usize,
) -> Result<(), TestCaseError> {
    let d = want.dim();
    let (m, s) = (want.mean(), want.cov());
    let z = z_crit(d + d * (d + 1) / 2);
    let nn = n as f64;
    for i in 0..d {
        let se = (s[(i, i)] / nn).sqrt();
        let dz = (got.mean()[i] - m[i]).abs() / se.max(1e-300);
        prop_assert!(
            dz <= z,
            "{what}: mean {i}: {} vs {} ({dz:.2} SE > {z:.2})",
            got.mean()[i],
            m[i]
        );
        for j in 0..=i {
            let se = ((s[(i, i)] * s[(j, j)] + s[(i, j)] * s[(i, j)]) / nn).sqrt();
            let dz = (got.cov()[(i, j)] - s[(i, j)]).abs() / se.max(1e-300);
            prop_assert!(
                dz <= z,
                "{what}: cov ({i},{j}): {} vs {} ({dz:.2} SE > {z:.2})",
                got.cov()[(i, j)],
                s[(i, j)]
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(6))]

    #[test]
    fn particles_reproduce_the_kalman_prediction_within_monte_carlo_error(seed in any::<u64>()) {
        let mut rng = StdRng::seed_from_u64(seed);
        let lin = linear_graph(&mut rng, Strategy::Exact);
        let x0 = gaussian(&mut rng, lin.a.nrows(), 0.5);
        let n = 20_000;
        let exact = lin.plan.rollout(&x0, 3).expect("rollout");
        let particles = lin.plan.rollout_particles(&x0, 3, n, seed).expect("particles");
        // Each step's marginal is checked on its own: a 3σ family per step.
        for t in 1..=3 {
            check_particles(&format!("step {t}"), &particles.beliefs[t], &exact.beliefs[t], n)?;
        }
    }

    #[test]
    fn gp_particles_agree_with_exact_moments(seed in any::<u64>()) {
        let mut rng = StdRng::seed_from_u64(seed);
        let d = rng.random_range(1..3);
        let n_train = 12;
        let inputs = random(&mut rng, n_train, d, 1.5);
        let targets = DMatrix::from_fn(n_train, d, |i, a| (inputs[(i, a)] * 1.3).sin());
        let mut hyp = DMatrix::zeros(d + 2, d);
        for a in 0..d {
            for k in 0..d {
                hyp[(k, a)] = uniform(&mut rng, -0.3, 0.3);
            }
            hyp[(d, a)] = uniform(&mut rng, -0.5, 0.0);
            hyp[(d + 1, a)] = -2.5;
        }
        let gp = Gp::new(inputs, targets, hyp).expect("gp");
        let plan = |strategy: Strategy| {
            let mut g = GraphBuilder::new(d);
            let x = g.state();
            let y = g.node("gp", gp.clone(), &x).expect("node");
            g.set_next_state(&y).expect("next");
            g.cost("cost", QuadraticCost::new(DVector::zeros(d), DMatrix::identity(d, d)).expect("cost"), &y).expect("cost");
            g.prefer("cost", &[Strategy::Exact]);
            g.compile(&[strategy]).expect("compile")
        };
        let x0 = gaussian(&mut rng, d, 0.3);
        let n = 1_000_000;
        let exact = plan(Strategy::Exact).rollout(&x0, 1).expect("exact");
        let whole = plan(Strategy::Exact).rollout_particles(&x0, 1, n, seed).expect("particles");
        check_particles("GP step (whole graph on particles)", &whole.beliefs[1], &exact.beliefs[1], n)?;
        // The Particles strategy on the GP node alone, between exact nodes: the
        // Gaussian enters by sampling and leaves moment matched.
        let mixed = plan(Strategy::particles(n, seed)).rollout(&x0, 1).expect("mixed");
        check_particles("GP step (particle node)", &mixed.beliefs[1], &exact.beliefs[1], n)?;
    }
}

#[test]
fn fantasy_draws_are_function_consistent() {
    use propel::models::fantasy::{FunctionSampler, GpFantasySampler};
    let mut rng = StdRng::seed_from_u64(2);
    let inputs = random(&mut rng, 10, 2, 1.5);
    let targets = DMatrix::from_fn(10, 1, |i, _| inputs[(i, 0)].sin());
    let gp = Gp::new(
        inputs,
        targets,
        DMatrix::from_column_slice(4, 1, &[0.0, 0.0, -0.5, -3.0]),
    )
    .expect("gp");
    let mut s = GpFantasySampler::new(gp.summary().clone(), 3).expect("sampler");
    let far = DMatrix::from_row_slice(3, 2, &[4.0, 4.0, 4.0, 4.0, 4.0, 4.0]); // far from data: uncertain
    let z1 = DMatrix::from_row_slice(3, 1, &[1.0, -1.0, 0.5]);
    let first = s.draw(&far, &z1).expect("draw");
    // Revisiting the same point: the same value, whatever the new random numbers.
    let z2 = DMatrix::from_row_slice(3, 1, &[-2.0, 2.0, 0.0]);
    let again = s.draw(&far, &z2).expect("draw");
    assert!((&first - &again).amax() < 1e-3, "{first} vs {again}");
    // Different particles drew different functions.
    assert!((first[(0, 0)] - first[(1, 0)]).abs() > 0.1);
    // A nearby point is strongly correlated with the earlier draw.
    let near = far.map(|v| v + 0.01);
    let close_by = s
        .draw(&near, &DMatrix::from_row_slice(3, 1, &[3.0, 3.0, 3.0]))
        .expect("draw");
    assert!((&close_by - &first).amax() < 0.05, "{close_by} vs {first}");
}

#[test]
fn wrong_parameter_lengths_are_typed_errors() {
    use propel::node::Evaluate;
    let mut rng = StdRng::seed_from_u64(4);
    let rbf = RbfPolicy::new(
        DMatrix::zeros(4, 1),
        random(&mut rng, 3, 2, 1.0),
        random(&mut rng, 3, 1, 1.0),
    )
    .expect("rbf");
    let x = DVector::zeros(2);
    assert!(matches!(
        rbf.evaluate_with(&[0.0; 3], &x),
        Err(Error::DimensionMismatch { .. })
    ));
    let lin = LinearPolicy::new(DMatrix::zeros(1, 2), DVector::zeros(1)).expect("lin");
    assert!(matches!(
        lin.evaluate_with(&[0.0; 2], &x),
        Err(Error::DimensionMismatch { .. })
    ));
    let lin_plan = linear_graph(&mut rng, Strategy::Exact);
    let mut plan = lin_plan.plan;
    let n = plan.params().len();
    assert!(matches!(
        plan.set_params(&vec![0.0; n + 1]),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        plan.set_params(&vec![f64::NAN; n]),
        Err(Error::NonFinite { .. })
    ));
}

#[test]
fn particle_strategy_requirements_are_compile_errors() {
    let mut rng = StdRng::seed_from_u64(5);
    // A marked GP cannot draw function samples at changing parameters.
    let build = |count: usize, mark_gp: bool| {
        let mut rng = StdRng::seed_from_u64(5);
        let gp = Gp::new(
            random(&mut rng, 8, 2, 1.0),
            random(&mut rng, 8, 2, 1.0),
            DMatrix::from_column_slice(4, 2, &[0.0, 0.0, -0.5, -3.0, 0.0, 0.0, -0.5, -3.0]),
        )
        .expect("gp");
        let mut g = GraphBuilder::new(2);
        let x = g.state();
        let y = g.node("gp", gp, &x).expect("node");
        g.set_next_state(&y).expect("next");
        g.cost(
            "cost",
            QuadraticCost::new(DVector::zeros(2), DMatrix::identity(2, 2)).expect("cost"),
            &y,
        )
        .expect("cost");
        if mark_gp {
            g.mark("gp").expect("mark");
        }
        g.compile(&[Strategy::particles(count, 1)])
    };
    match build(50, true) {
        Err(Error::UnsupportedStrategy { node, missing, .. }) => {
            assert_eq!(node, "gp");
            assert!(missing.contains("marked"), "{missing}");
        }
        other => panic!("{other:?}"),
    }
    match build(2, false) {
        Err(Error::UnsupportedStrategy { node, missing, .. }) => {
            assert_eq!(node, "gp");
            assert!(missing.contains("2 particles"), "{missing}");
        }
        other => panic!("{other:?}"),
    }
    let plan = build(50, false).expect("compile");
    assert!(plan.explain().contains("particles(N=50, seed=1)"));
    // The reverse chaining of local Jacobians refuses particle nodes by name.
    let x0 = gaussian(&mut rng, 2, 0.2);
    match plan.step_jacobian(&x0) {
        Err(Error::UnsupportedStrategy { node, missing, .. }) => {
            assert_eq!(node, "gp");
            assert!(missing.contains("forward sensitivities"), "{missing}");
        }
        other => panic!("{other:?}"),
    }
}

/// x' = A x + B uₜ with an open-loop action sequence uₜ (marked per step, or
/// scheduled when `marked` is false), quadratic cost, and chance constraints on x₀
/// (upper) and on x_{D−1} (lower) near the uncontrolled trajectory, so that some are
/// active.
struct OpenLoopCase {
    plan: Plan,
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    actions: Vec<DVector<f64>>,
    x0: Gaussian,
    constraints: Vec<ChanceConstraint>,
}

fn open_loop_case(seed: u64, horizon: usize, marked: bool) -> OpenLoopCase {
    let mut rng = StdRng::seed_from_u64(seed);
    let d = rng.random_range(2..5);
    let u = rng.random_range(1..3);
    let a = random(&mut rng, d, d, 0.6);
    let b = random(&mut rng, d, u, 0.5);
    let actions: Vec<DVector<f64>> = (0..horizon)
        .map(|_| DVector::from_fn(u, |_, _| uniform(&mut rng, -1.0, 1.0)))
        .collect();
    let mut g = GraphBuilder::new(d);
    let x = g.state();
    let act = g
        .node(
            "actions",
            OpenLoop::new(d, actions[0].clone()).expect("u"),
            &x,
        )
        .expect("node");
    let next = linear_step(&mut g, &x, &act, &a, &b);
    let z = DVector::from_fn(d, |_, _| uniform(&mut rng, -1.0, 1.0));
    g.cost(
        "cost",
        QuadraticCost::new(z, spd(&mut rng, d, 1.0)).expect("cost"),
        &next,
    )
    .expect("cost");
    if marked {
        g.mark_per_step("actions", horizon).expect("mark");
    } else {
        g.schedule(
            "actions",
            actions.iter().map(|v| v.as_slice().to_vec()).collect(),
        )
        .expect("schedule");
    }
    let plan = g.compile(&[Strategy::Exact]).expect("compile");
    let x0 = gaussian(&mut rng, d, 0.3);
    let mut plan = plan;
    if marked {
        let theta: Vec<f64> = actions.iter().flat_map(|v| v.iter().copied()).collect();
        plan.set_params(&theta).expect("θ");
    }
    let constraints = vec![
        ChanceConstraint::upper(0, x0.mean()[0] + 0.1, 0.05, 30.0).expect("c"),
        ChanceConstraint::lower(d - 1, x0.mean()[d - 1] - 0.1, 0.05, 30.0).expect("c"),
    ];
    OpenLoopCase {
        plan,
        a,
        b,
        actions,
        x0,
        constraints,
    }
}

proptest! {
    #![proptest_config(config(24))]

    /// Exact on a linear graph with an open-loop action sequence (marked per step or
    /// scheduled) is the Kalman prediction with those actions.
    #[test]
    fn open_loop_actions_give_the_kalman_prediction(seed in any::<u64>(), marked in any::<bool>()) {
        let h = 6;
        let c = open_loop_case(seed, h, marked);
        let r = c.plan.rollout(&c.x0, h).expect("rollout");
        let (mut m, mut s) = (c.x0.mean().clone(), c.x0.cov().clone());
        for t in 1..=h {
            m = &c.a * &m + &c.b * &c.actions[t - 1];
            s = &c.a * &s * c.a.transpose();
            let got = &r.beliefs[t];
            prop_assert!((got.mean() - &m).amax() <= 1e-12 * m.amax().max(1.0), "mean at {t}");
            prop_assert!((got.cov() - &s).amax() <= 1e-12 * s.amax().max(1.0), "cov at {t}");
        }
        // A binding for h steps cannot serve a longer rollout.
        prop_assert!(c.plan.rollout(&c.x0, h + 1).is_err());
    }

    /// d(J + chance-constraint penalty)/dθ over all H action blocks, from one reverse
    /// pass, against finite differences; the penalty terms are the objective's.
    #[test]
    fn open_loop_objective_gradient_matches_finite_differences(seed in any::<u64>()) {
        let h = 6;
        let c = open_loop_case(seed, h, true);
        let obj = c.constraints.as_slice();
        let theta = c.plan.params().to_vec();
        let out = c.plan.rollout_with_objective_at(&theta, &c.x0, h, obj).expect("objective");
        prop_assert_eq!(out.gradient.len(), h * c.actions[0].len());
        let total = |p: &[f64]| {
            c.plan.rollout_with_objective_at(p, &c.x0, h, obj).expect("objective").value
        };
        let fd_grad = fd(total, &theta, 1e-4);
        close("d(J + penalty)/dθ", &out.gradient, &fd_grad, 1e-6)?;
        let penalty: f64 = out.terms.iter().sum();
        prop_assert!((out.value - out.rollout.value - penalty).abs() <= 1e-12 * out.value.abs().max(1.0));
        for (t, term) in out.terms.iter().enumerate() {
            let b = &out.rollout.beliefs[t + 1];
            let want: f64 = c.constraints.iter().map(|k| {
                let p: f64 = k.violation_probability(b.mean(), b.cov()).expect("p");
                k.weight * (p - k.delta).max(0.0).powi(2)
            }).sum();
            prop_assert!((term - want).abs() <= 1e-12 * want.max(1.0), "term {t}");
        }
        // The J part alone is what rollout_with_gradient_at gives.
        let (_, jg) = c.plan.rollout_with_gradient_at(&theta, &c.x0, h).expect("J");
        let none: &[ChanceConstraint] = &[];
        let j_only = c.plan.rollout_with_objective_at(&theta, &c.x0, h, none).expect("J");
        close("J gradient", &j_only.gradient, &jg, 1e-13)?;
    }
}

#[test]
fn some_chance_constraints_are_active_in_the_cases() {
    let active = (0..24u64)
        .filter(|&seed| {
            let c = open_loop_case(seed, 6, true);
            let out = c
                .plan
                .rollout_with_objective_at(c.plan.params(), &c.x0, 6, c.constraints.as_slice())
                .expect("objective");
            out.terms.iter().any(|&t| t > 0.0)
        })
        .count();
    assert!(
        active >= 12,
        "only {active} of 24 cases had an active constraint"
    );
}

#[test]
fn candidate_parameters_evaluate_in_parallel_on_one_plan() {
    use rayon::prelude::*;
    fn shareable<T: Send + Sync>(_: &T) {}
    let c = open_loop_case(3, 5, true);
    shareable(&c.plan);
    let mut rng = StdRng::seed_from_u64(4);
    let candidates: Vec<Vec<f64>> = (0..8)
        .map(|_| {
            (0..c.plan.params().len())
                .map(|_| uniform(&mut rng, -1.0, 1.0))
                .collect()
        })
        .collect();
    let parallel: Vec<f64> = candidates
        .par_iter()
        .map(|th| c.plan.rollout_at(th, &c.x0, 5).expect("rollout").value)
        .collect();
    let mut plan = c.plan;
    for (th, v) in candidates.iter().zip(&parallel) {
        plan.set_params(th).expect("θ");
        assert_eq!(plan.rollout(&c.x0, 5).expect("rollout").value, *v);
    }
    assert!(matches!(
        plan.rollout_at(&[0.0], &c.x0, 5),
        Err(Error::DimensionMismatch { .. })
    ));
}

#[test]
fn a_node_is_replaced_without_rebuilding_the_graph() {
    let c = open_loop_case(5, 4, true);
    let d = c.a.nrows();
    let u = c.b.ncols();
    let mut plan = c.plan;
    let before = plan.rollout(&c.x0, 4).expect("rollout").value;
    // Twice the input matrix: a different model of the same shape.
    let node = Box::new(ExactNode(
        Affine::new(stacked(&c.a, &(&c.b * 2.0)), DVector::zeros(d)).expect("A"),
    ));
    plan.replace_node("dynamics", node).expect("replace");
    let after = plan.rollout(&c.x0, 4).expect("rollout").value;
    assert!((after - before).abs() > 1e-9);
    // A wrong shape is refused and the plan keeps its node.
    let wrong = Box::new(ExactNode(
        Affine::new(DMatrix::zeros(d, d), DVector::zeros(d)).expect("A"),
    ));
    assert!(matches!(
        plan.replace_node("dynamics", wrong),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(
        plan.replace_node(
            "nobody",
            Box::new(ExactNode(OpenLoop::new(d, DVector::zeros(u)).expect("u")))
        )
        .is_err()
    );
    assert_eq!(plan.rollout(&c.x0, 4).expect("rollout").value, after);
}

/// An ensemble of K one-dimensional linear members x' = a_k x (no weight
/// uncertainty), whose particle moments under TS∞ and TS1 have closed forms: with
/// x₀ ~ N(m, s), TS∞ gives E[x_H] = m (1/K) Σ a_kᴴ and E[x_H²] = (s + m²) (1/K) Σ a_k²ᴴ;
/// TS1 gives E[x_H] = m āᴴ and E[x_H²] = (s + m²) (mean of a_k²)ᴴ.
#[test]
fn ensemble_particles_follow_ts1_and_ts_infinity() {
    use propel::models::{Blr, Ensemble, Features, TrajectorySampling};
    let slopes = [0.6, 0.9, 1.2];
    let members: Vec<Blr> = slopes
        .iter()
        .map(|&a| {
            Blr::new(
                Features::linear(1).expect("features"),
                DMatrix::from_column_slice(2, 1, &[a, 0.0]),
                vec![DMatrix::zeros(2, 2)],
                DVector::from_element(1, 0.01),
            )
            .expect("member")
        })
        .collect();
    let (m0, s0, horizon, n) = (1.0, 0.04, 4, 200_000);
    let x0 = Gaussian::new(
        DVector::from_element(1, m0),
        DMatrix::from_element(1, 1, s0),
    )
    .expect("x0");
    let mean_of = |f: &dyn Fn(f64) -> f64| slopes.iter().map(|&a| f(a)).sum::<f64>() / 3.0;
    let h = horizon as i32;
    for (mode, mean, second) in [
        (
            TrajectorySampling::TsInf,
            m0 * mean_of(&|a| a.powi(h)),
            (s0 + m0 * m0) * mean_of(&|a| a.powi(2 * h)),
        ),
        (
            TrajectorySampling::Ts1,
            m0 * mean_of(&|a| a).powi(h),
            (s0 + m0 * m0) * mean_of(&|a| a * a).powi(h),
        ),
    ] {
        let ens = Ensemble::new(members.clone())
            .expect("ensemble")
            .with_sampling(mode);
        let mut g = GraphBuilder::new(1);
        let x = g.state();
        let y = g.node("ensemble", ens, &x).expect("node");
        g.set_next_state(&y).expect("next");
        g.cost(
            "cost",
            QuadraticCost::new(DVector::zeros(1), DMatrix::identity(1, 1)).expect("cost"),
            &y,
        )
        .expect("cost");
        let plan = g.compile(&[Strategy::Exact]).expect("compile");
        let r = plan
            .rollout_particles(&x0, horizon, n, 11)
            .expect("particles");
        let got = &r.beliefs[horizon];
        let var = second - mean * mean;
        let se = (var / n as f64).sqrt();
        assert!(
            (got.mean()[0] - mean).abs() < 5.0 * se,
            "{mode:?}: mean {} vs {mean}",
            got.mean()[0]
        );
        assert!(
            (got.cov()[(0, 0)] - var).abs() < 0.03 * var,
            "{mode:?}: variance {} vs {var}",
            got.cov()[(0, 0)]
        );
    }
}

/// A controlled system whose dynamics are an ensemble of RBF-feature BLRs, on the
/// Particles strategy: TS1 and TS∞ gradients by reparameterisation (members per
/// particle fixed by the seed) against finite differences of J at the same seed.
fn ensemble_gradient_case(seed: u64) -> Result<(), TestCaseError> {
    use propel::models::{Blr, Ensemble, Features, TrajectorySampling};
    let mut rng = StdRng::seed_from_u64(seed);
    let (d, c) = (2, 6);
    let members: Vec<Blr> = (0..3)
        .map(|_| {
            let centres = random(&mut rng, c, d + 1, 1.0);
            let ell = DVector::from_fn(d + 1, |_, _| uniform(&mut rng, 0.0, 0.4));
            let cov = (0..d).map(|_| spd(&mut rng, c, 0.01)).collect();
            Blr::new(
                Features::rbf(centres, ell).expect("features"),
                random(&mut rng, c, d, 0.5),
                cov,
                DVector::from_element(d, 0.01),
            )
            .expect("member")
        })
        .collect();
    let k = random(&mut rng, 1, d, 0.5);
    let offset = DVector::from_element(1, uniform(&mut rng, -0.3, 0.3));
    let x0 = gaussian(&mut rng, d, 0.1);
    for mode in [TrajectorySampling::Ts1, TrajectorySampling::TsInf] {
        let ens = Ensemble::new(members.clone())
            .expect("ensemble")
            .with_sampling(mode);
        let mut g = GraphBuilder::new(d);
        let x = g.state();
        // Squashed, so that the belief over (x, u) is not singular (the particles
        // enter through its Cholesky factor).
        let policy = Squashed::new(
            LinearPolicy::new(k.clone(), offset.clone()).expect("policy"),
            vec![1.0],
        )
        .expect("squash");
        let u = g.node("policy", policy, &x).expect("policy");
        let xu = g.concat(&[&x, &u]);
        let next = g.node("ensemble", ens, &xu).expect("node");
        g.set_next_state(&next).expect("next");
        g.cost(
            "cost",
            QuadraticCost::new(DVector::from_element(d, 0.5), DMatrix::identity(d, d))
                .expect("cost"),
            &next,
        )
        .expect("cost");
        g.mark("policy").expect("mark");
        g.prefer("policy", &[Strategy::Exact]);
        g.prefer("cost", &[Strategy::Exact]);
        let plan = g
            .compile(&[Strategy::particles(60, seed)])
            .expect("compile");
        check_plan_gradient(&plan, &x0, 4, 1e-5)?;
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(6))]

    #[test]
    fn ensemble_particle_gradients_match_finite_differences(seed in any::<u64>()) {
        ensemble_gradient_case(seed)?;
    }
}
