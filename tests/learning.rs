//! The learning loop: checkpoints keep every finished trial, a resumed run continues
//! exactly, and PILCO's pipeline gives finite, improving predictions.

use nalgebra::{DMatrix, DVector};
use propel::Error;
use propel::costs::TrigSaturatingCost;
use propel::env::CartPole;
use propel::graph::{Strategy, pilco_graph};
use propel::learning::{
    BoundPenalty, DynamicsModel, GpMpc, GpMpcConfig, MpcVariant, Observer, Pilco, PilcoConfig,
    PolicySearch, RANDOM_RESTARTED, RESTARTED, RecedingHorizon, Runner, Scenario, Silent,
    StateBound, StateConstraints, Transitions, Trial,
};
use propel::models::Gp;
use propel::optim::MinimizeOptions;
use propel::policies::{OpenLoop, Squashed};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::path::PathBuf;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("propel-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn tiny() -> PilcoConfig {
    let mut c = PilcoConfig {
        basis_functions: Some(4),
        restarts: 0,
        ..PilcoConfig::default()
    };
    c.policy_optimizer.max_iterations = 4;
    c.model_training.optimizer.max_iterations = 20;
    c
}

/// Without timings, which differ between runs.
fn trajectory(t: &Trial) -> (Vec<Vec<f64>>, Vec<f64>, Option<f64>) {
    (t.states.clone(), t.costs.clone(), t.summary.predicted_cost)
}

/// With a restart whose 4-iteration budget always runs out, the checkpoint must carry
/// the unfinished runner-up into the resumed trial.
#[test]
fn a_resumed_run_continues_exactly() {
    let scenario = || Scenario::pendulum().expect("scenario");
    let tiny = || PilcoConfig {
        restarts: 1,
        ..tiny()
    };
    let dir = temp_dir("resume");
    let mut whole = Runner::new(4, 2);
    whole.checkpoint_dir = Some(dir.join("whole"));
    let full = whole
        .run(&mut Pilco::new(scenario(), tiny()), &mut Silent)
        .expect("run");
    assert_eq!(full.trials.len(), 3);

    let mut first = Runner::new(4, 1);
    first.checkpoint_dir = Some(dir.join("part"));
    first
        .run(&mut Pilco::new(scenario(), tiny()), &mut Silent)
        .expect("run");
    let checkpoint = Runner::load(&dir.join("part")).expect("checkpoint");
    let mut rest = checkpoint.runner.clone();
    rest.trials = 2;
    let resumed = rest
        .resume(&mut Pilco::new(scenario(), tiny()), &mut Silent, checkpoint)
        .expect("resume");
    assert_eq!(resumed.trials.len(), 3);
    for (a, b) in full.trials.iter().zip(&resumed.trials) {
        assert_eq!(trajectory(a), trajectory(b));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn pilco_predictions_are_finite_and_the_policy_search_improves_j() {
    struct Watch(Vec<(f64, f64)>);
    impl Observer for Watch {
        fn evaluation(&mut self, value: f64, best: f64) {
            self.0.push((value, best));
        }
    }
    let mut watch = Watch(Vec::new());
    let mut config = tiny();
    config.policy_optimizer.max_iterations = 10;
    let report = Runner::new(2, 1)
        .run(
            &mut Pilco::new(Scenario::cart_pole().expect("scenario"), config),
            &mut watch,
        )
        .expect("run");
    let t = &report.trials[1];
    let (predicted, sd) = (
        t.summary.predicted_cost.expect("prediction"),
        t.summary.predicted_cost_std.expect("prediction"),
    );
    assert!(predicted.is_finite() && sd >= 0.0);
    assert_eq!(t.predicted.len(), 41);
    assert_eq!(t.states.len(), 41);
    assert_eq!(t.summary.data_points, 40);
    let (first, last) = (watch.0[0].0, watch.0.last().expect("evaluations").1);
    assert!(last < first, "J did not improve: {first} → {last}");
    // The predicted J is that of the applied (best) policy.
    assert!((predicted - last).abs() < 1e-9 * last);
}

#[allow(dead_code)]
#[path = "../examples/pilco_from_parts/user_pilco.rs"]
mod user_pilco;

/// The user's PILCO of `examples/pilco_from_parts` (graph!, model fitting, the
/// optimiser and the runner) gives the same trials as `learning::Pilco`.
#[test]
fn pilco_from_parts_gives_the_same_trials_as_learning_pilco() {
    use propel::learning::{PilcoState, RbfPolicySpace};
    let config = tiny();
    let scenario = Scenario::cart_pole().expect("scenario");
    let mut user = user_pilco::UserPilco {
        space: RbfPolicySpace::new(&scenario, config.basis(&scenario)),
        scenario,
        config: config.clone(),
        state: PilcoState::default(),
    };
    let mine = Runner::new(7, 2)
        .run(&mut user, &mut Silent)
        .expect("user run");
    let mut pilco = Pilco::new(Scenario::cart_pole().expect("scenario"), config);
    let theirs = Runner::new(7, 2)
        .run(&mut pilco, &mut Silent)
        .expect("pilco run");
    assert_eq!(mine.trials.len(), 3);
    for (a, b) in mine.trials.iter().zip(&theirs.trials) {
        assert_eq!(trajectory(a), trajectory(b));
        assert_eq!(a.predicted, b.predicted);
        assert_eq!(a.summary.policy_iterations, b.summary.policy_iterations);
    }
    assert!(
        mine.trials[2]
            .summary
            .predicted_cost
            .is_some_and(f64::is_finite)
    );
}

/// The cart-pole step with a GP fitted on one trial of random actions, and a squashed
/// open-loop action sequence of `horizon` steps marked per step (GP-MPC's plan).
fn mpc_plan(horizon: usize) -> (propel::graph::Plan, Scenario<CartPole, TrigSaturatingCost>) {
    let scenario = Scenario::cart_pole().expect("scenario");
    let mut rng = StdRng::seed_from_u64(3);
    let mut data = Transitions::default();
    scenario
        .run_episode(&mut rng, &mut data, |_, rng| {
            Ok(scenario.random_actions(rng))
        })
        .expect("episode");
    // Fixed hyper-parameters with a noise level of 0.1: a trained, nearly noise-free
    // GP has weights β so large that the moments carry rounding noise of ~1e-10
    // relative (the cancellation in S = Σ βQβ − MMᵀ), too much for finite differences
    // at 1e-6.
    let (inputs, targets) = data.model_data(&scenario.layout).expect("data");
    let (d, e) = (inputs.ncols(), targets.ncols());
    let log_hyp = DMatrix::from_fn(d + 2, e, |r, _| match r {
        r if r < d => 1.0f64.ln(),
        r if r == d => 0.0,
        _ => 0.1f64.ln(),
    });
    let model = DynamicsModel::Full(Gp::new(inputs, targets, log_hyp).expect("gp"));
    let actions = Squashed::new(
        OpenLoop::new(scenario.layout.policy_inputs.len(), DVector::zeros(1)).expect("u"),
        scenario.max_u.clone(),
    )
    .expect("squashed");
    let mut g =
        pilco_graph(&scenario.layout, actions, model, scenario.cost.clone()).expect("graph");
    g.mark_per_step("policy", horizon).expect("mark");
    (g.compile(&[Strategy::Exact]).expect("compile"), scenario)
}

/// A bound on the cart position at half its largest predicted excursion under θ:
/// active at some steps.
fn half_excursion(
    plan: &propel::graph::Plan,
    theta: &[f64],
    x0: &propel::belief::Gaussian,
    h: usize,
) -> StateBound {
    let excursion = plan
        .rollout_at(theta, x0, h)
        .expect("rollout")
        .beliefs
        .iter()
        .fold(0.0f64, |a, b| a.max(b.mean()[0].abs()));
    StateBound {
        index: 0,
        bound: 0.5 * excursion,
    }
}

/// The MPC objective J + Σₜ gₜ, with active chance constraints, mean constraints or
/// expected violation costs on the cart position, has the gradient of central finite
/// differences.
#[test]
fn gp_mpc_objective_gradient_matches_finite_differences() {
    let h = 4;
    let (plan, scenario) = mpc_plan(h);
    let x0 = scenario.system.initial.clone();
    let mut rng = StdRng::seed_from_u64(11);
    let theta: Vec<f64> = (0..h).map(|_| rng.random_range(-1.5..1.5)).collect();
    let options = MinimizeOptions::default();
    let bound = half_excursion(&plan, &theta, &x0, h);
    let objectives = [MpcVariant::Var, MpcVariant::Mean]
        .map(|variant| {
            let config = GpMpcConfig {
                variant,
                constraint: Some(BoundPenalty::new(bound)),
                ..GpMpcConfig::default()
            };
            (
                format!("{variant:?}"),
                config.constraints().expect("constraints"),
            )
        })
        .into_iter()
        .chain([(
            "PILCO's expected violation cost".to_string(),
            bound.expected_cost(1.0).expect("constraints"),
        )]);
    for (variant, objective) in objectives {
        let planner = RecedingHorizon {
            plan: &plan,
            horizon: h,
            objective: &objective,
            options: &options,
            random_starts: 0,
        };
        let r = planner.predict(&theta, &x0).expect("rollout");
        assert!(
            r.terms.iter().any(|&g| g > 0.0),
            "{variant}: the constraint is inactive ({:?})",
            r.terms
        );
        let scale = r.gradient.iter().fold(0.0f64, |a, g| a.max(g.abs()));
        for k in 0..theta.len() {
            let step = 1e-5;
            let at = |d: f64| {
                let mut t = theta.clone();
                t[k] += d;
                planner.predict(&t, &x0).expect("rollout").value
            };
            let fd = (at(step) - at(-step)) / (2.0 * step);
            let err = (fd - r.gradient[k]).abs() / scale;
            assert!(
                err < 1e-6,
                "{variant} θ[{k}]: reverse {} against finite differences {fd} (rel {err:.2e})",
                r.gradient[k]
            );
        }
    }
}

/// A bound no trajectory can keep (x_max = 0) still gives a finite run that reports
/// the violation, for every variant, with the model conditioned within the trial and
/// without.
#[test]
fn an_infeasible_bound_runs_and_reports_violations() {
    let variants = [MpcVariant::Var, MpcVariant::Mean, MpcVariant::ZeroVar];
    for (variant, condition) in variants.into_iter().flat_map(|v| [(v, false), (v, true)]) {
        let bound = StateBound {
            index: 0,
            bound: 0.0,
        };
        let mut config = GpMpcConfig {
            variant,
            horizon: 3,
            first_iterations: 4,
            constraint: Some(BoundPenalty::new(bound)),
            condition_within_trial: condition,
            ..GpMpcConfig::default()
        };
        config.replan.max_iterations = 2;
        config.model_training.optimizer.max_iterations = 20;
        let mut mpc = GpMpc::new(Scenario::pendulum().expect("scenario"), config);
        let report = Runner::new(5, 1).run(&mut mpc, &mut Silent).expect("run");
        let t = &report.trials[1];
        assert!(
            t.summary.predicted_cost.is_some_and(f64::is_finite),
            "{variant:?}"
        );
        assert!(t.summary.real_cost.is_finite());
        assert_eq!(t.replan_seconds.len(), t.actions.len());
        assert!(
            t.notes.iter().all(|n| !n.contains("not conditioned")),
            "{:?}",
            t.notes
        );
        // The pendulum's bound on its angular velocity x[0] = 0 is violated.
        let worst = t
            .states
            .iter()
            .map(|x| bound.violation(x).expect("state"))
            .fold(0.0, f64::max);
        assert!(worst > 0.0 && worst.is_finite(), "{variant:?}: {worst}");
    }
}

/// PILCO under a bound it cannot keep (the pendulum's angular velocity at 0) still
/// learns a finite policy, and a bad bound is a typed error before any trial.
#[test]
fn pilco_under_an_infeasible_bound_runs() {
    let bound = StateBound {
        index: 0,
        bound: 0.0,
    };
    let config = PilcoConfig {
        bound: Some(bound),
        ..tiny()
    };
    let mut pilco = Pilco::new(Scenario::pendulum().expect("scenario"), config);
    let report = Runner::new(5, 1).run(&mut pilco, &mut Silent).expect("run");
    let t = &report.trials[1];
    assert!(t.summary.predicted_cost.is_some_and(f64::is_finite));
    assert!(t.summary.real_cost.is_finite());
    let bad = PilcoConfig {
        bound: Some(StateBound {
            index: 0,
            bound: f64::NAN,
        }),
        ..tiny()
    };
    let mut pilco = Pilco::new(Scenario::pendulum().expect("scenario"), bad);
    assert!(matches!(
        Runner::new(5, 1).run(&mut pilco, &mut Silent),
        Err(Error::InvalidArgument { .. })
    ));
}

/// A negative or non-finite track bound is a typed error, not a silently empty set.
#[test]
fn a_bad_state_bound_is_a_typed_error() {
    for bound in [-0.5, f64::NAN, f64::INFINITY] {
        let config = GpMpcConfig {
            constraint: Some(BoundPenalty::new(StateBound { index: 0, bound })),
            ..GpMpcConfig::default()
        };
        assert!(
            matches!(config.constraints(), Err(Error::InvalidArgument { .. })),
            "bound {bound}"
        );
    }
}

/// A policy search given state constraints minimises J plus their penalty (what
/// PILCO does with a track bound), and without them J alone.
#[test]
fn policy_search_adds_the_constraint_penalty_to_j() {
    let h = 4;
    let (plan, scenario) = mpc_plan(h);
    let x0 = scenario.system.initial.clone();
    let theta: Vec<f64> = vec![1.0, -1.0, 1.0, -1.0];
    let bound = half_excursion(&plan, &theta, &x0, h);
    let constraints = BoundPenalty::new(bound).chance().expect("constraints");
    let options = MinimizeOptions {
        max_iterations: 5,
        ..MinimizeOptions::default()
    };
    for penalised in [false, true] {
        let none = StateConstraints::None;
        let search = PolicySearch {
            plan: &plan,
            x0: &x0,
            horizon: h,
            options: &options,
            constraints: if penalised { &constraints } else { &none },
        };
        let found = search
            .run(vec![theta.clone()], 1, &mut Silent, || Ok(theta.clone()))
            .expect("search");
        let planner = RecedingHorizon {
            plan: &plan,
            horizon: h,
            objective: &constraints,
            options: &options,
            random_starts: 0,
        };
        let r = planner.predict(&found.best.x, &x0).expect("rollout");
        let want = if penalised { r.value } else { r.rollout.value };
        assert!(
            (found.best.value - want).abs() < 1e-12 * want.abs().max(1.0),
            "penalised {penalised}: search value {} against {want}",
            found.best.value
        );
        assert!((found.prediction.value - r.rollout.value).abs() < 1e-12);
    }
}

/// A warm start with every action saturated is a stationary point of the squash
/// (zero gradient): the re-plan then also starts from zero actions and keeps the
/// better plan, instead of keeping the saturated one.
#[test]
fn a_saturated_warm_start_is_replanned_from_zero_actions() {
    let h = 4;
    let (plan, scenario) = mpc_plan(h);
    let x0 = scenario.system.initial.clone();
    let options = MinimizeOptions {
        max_iterations: 30,
        ..MinimizeOptions::default()
    };
    let planner = RecedingHorizon {
        plan: &plan,
        horizon: h,
        objective: &StateConstraints::None,
        options: &options,
        random_starts: 0,
    };
    let saturated = vec![std::f64::consts::FRAC_PI_2; h];
    let at_warm = planner.predict(&saturated, &x0).expect("rollout").value;
    let found = planner.replan(&x0, saturated).expect("re-plan");
    assert_replanned(&found, RESTARTED, at_warm);
}

/// A re-plan that says it came from the start `how` and lowered J below `at_warm`.
fn assert_replanned(found: &propel::optim::Minimum, how: &str, at_warm: f64) {
    assert!(found.termination.ends_with(how), "{}", found.termination);
    assert!(
        found.value < at_warm - 1e-3,
        "{} against {at_warm}",
        found.value
    );
}

/// Where the plan's own θ is as flat as the warm start (here both saturated), the
/// re-plan tries its random starts and keeps the better plan they find; without
/// random starts it stays where it started.
#[test]
fn a_replan_flat_from_every_start_tries_random_starts() {
    let h = 4;
    let (mut plan, scenario) = mpc_plan(h);
    let x0 = scenario.system.initial.clone();
    let saturated = vec![std::f64::consts::FRAC_PI_2; h];
    plan.set_params(&saturated).expect("params");
    let options = MinimizeOptions {
        max_iterations: 30,
        ..MinimizeOptions::default()
    };
    let planner = |random_starts| RecedingHorizon {
        plan: &plan,
        horizon: h,
        objective: &StateConstraints::None,
        options: &options,
        random_starts,
    };
    let at_warm = planner(0).predict(&saturated, &x0).expect("rollout").value;
    let stuck = planner(0).replan(&x0, saturated.clone()).expect("re-plan");
    assert!(
        (stuck.value - at_warm).abs() < 1e-9 && !stuck.termination.ends_with(RANDOM_RESTARTED),
        "{} against {at_warm}: {}",
        stuck.value,
        stuck.termination
    );
    let found = planner(4).replan(&x0, saturated).expect("re-plan");
    assert_replanned(&found, RANDOM_RESTARTED, at_warm);
}
