//! PETS over the runner: every planner and both models re-plan at every step with
//! finite costs, and a resumed run continues exactly.

use propel::learning::{Pets, PetsConfig, PetsModel, PlannerChoice, Runner, Scenario, Silent};
use propel::models::TrajectorySampling;
use propel::planners::{CemConfig, MppiConfig};
use std::path::PathBuf;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("propel-pets-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A budget small enough for a test: two networks of 8 × 8 units, 60 Adam steps,
/// H = 4, 4 particles, 12 candidates.
fn tiny(planner: PlannerChoice) -> PetsConfig {
    let mut model = PetsModel::pnn_ensemble(vec![8, 8]);
    if let PetsModel::PnnEnsemble {
        members,
        network,
        min_gradient_steps,
        sampling,
        ..
    } = &mut model
    {
        (*members, *min_gradient_steps, *sampling) = (2, 60, TrajectorySampling::Ts1);
        network.epochs = 2;
    }
    PetsConfig {
        model,
        planner,
        horizon: 4,
        particles: 4,
    }
}

fn cem() -> PlannerChoice {
    PlannerChoice::Cem(CemConfig {
        population: 12,
        elites: 3,
        iterations: 2,
        ..CemConfig::default()
    })
}

#[test]
fn a_resumed_pets_run_continues_exactly() {
    let dir = temp_dir("resume");
    let pets = || Pets::new(Scenario::pendulum().expect("scenario"), tiny(cem()));
    let mut whole = Runner::new(3, 2);
    whole.checkpoint_dir = Some(dir.join("whole"));
    let full = whole.run(&mut pets(), &mut Silent).expect("run");
    assert_eq!(full.trials.len(), 3);

    let mut first = Runner::new(3, 1);
    first.checkpoint_dir = Some(dir.join("part"));
    first.run(&mut pets(), &mut Silent).expect("run");
    let checkpoint = Runner::load(&dir.join("part")).expect("checkpoint");
    let mut rest = checkpoint.runner.clone();
    rest.trials = 2;
    let resumed = rest
        .resume(&mut pets(), &mut Silent, checkpoint)
        .expect("resume");
    for (a, b) in full.trials.iter().zip(&resumed.trials) {
        assert_eq!(a.states, b.states);
        assert_eq!(a.actions, b.actions);
        assert_eq!(a.summary.predicted_cost, b.summary.predicted_cost);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_planner_and_model_replans_at_every_step_within_the_bounds() {
    let gp = {
        let mut c = tiny(cem());
        c.model = PetsModel::gp();
        if let PetsModel::Gp { training, .. } = &mut c.model {
            training.optimizer.max_iterations = 20;
        }
        c
    };
    let configs = [
        tiny(PlannerChoice::Mppi(MppiConfig {
            samples: 12,
            ..MppiConfig::default()
        })),
        tiny(PlannerChoice::RandomShooting { candidates: 12 }),
        gp,
    ];
    for config in configs {
        let what = format!("{:?}", config.planner);
        let scenario = Scenario::pendulum().expect("scenario");
        let max_u = scenario.max_u[0];
        let mut pets = Pets::new(scenario, config);
        let report = Runner::new(5, 1).run(&mut pets, &mut Silent).expect("run");
        let t = &report.trials[1];
        assert_eq!(t.replan_seconds.len(), t.actions.len(), "{what}");
        assert!(
            t.actions.iter().flatten().all(|u| u.abs() <= max_u),
            "{what}: {:?}",
            t.actions
        );
        let predicted = t.summary.predicted_cost.expect("a prediction");
        assert!(
            predicted.is_finite() && t.summary.real_cost.is_finite(),
            "{what}"
        );
        assert_eq!(t.predicted.len(), 5, "{what}: x₀ … x_H of the first plan");
    }
}
