//! The two tasks: their parameter boxes, their controllers and their episodes.

use super::{Args, TaskName};
use propel::bayesopt::ParamBox;
use propel::learning::{
    Experiment, Incumbent, Pilco, PilcoConfig, RbfPolicySpace, RunReport, Runner, Scenario, Silent,
};
use rand::rngs::StdRng;
use std::error::Error;

/// A box and the experiment that scores a point of it.
pub struct Task<E> {
    pub name: String,
    pub space: ParamBox,
    pub experiment: E,
}

/// u = b + wᵀ(x − x*) clipped to ±10 N, θ = [b, w_x, w_ẋ, w_θ̇, w_θ], on the cart-pole
/// started near upright. The box holds every sign of every gain, with widths of the
/// order of the gains that balance it (a tilt of 0.1 rad asks for ≈ 10 N).
pub fn cart_pole_balance() -> propel::Result<Task<impl Experiment + Clone>> {
    let scenario = Scenario::cart_pole_balance()?;
    let name = scenario.name.clone();
    let target = scenario.cost.target().clone();
    let space = ParamBox::symmetric(&[2.0, 10.0, 20.0, 20.0, 100.0])?;
    let experiment = move |theta: &[f64], rng: &mut StdRng| {
        scenario.experiment(rng, |obs, _| {
            let u: f64 = theta[0]
                + obs
                    .iter()
                    .zip(target.iter())
                    .zip(&theta[1..])
                    .map(|((x, t), w)| w * (x - t))
                    .sum::<f64>();
            Ok(vec![u.clamp(-10.0, 10.0)])
        })
    };
    Ok(Task {
        name,
        space,
        experiment,
    })
}

/// The squashed RBF policy with 4 basis functions over (ω, sin θ, cos θ): θ = their
/// centres (4×3, in the box of the inputs the swing-up visits) and targets (4, in
/// ±3 before the squashing to ±2.5 N m); pilco's length-scales stay fixed (1 for ω,
/// 0.7 for sin and cos).
pub fn pendulum_swing_up() -> propel::Result<Task<impl Experiment + Clone>> {
    let scenario = Scenario::pendulum()?;
    let name = scenario.name.clone();
    let basis = 4;
    let policies = RbfPolicySpace::new(&scenario, basis);
    let fixed = [0.0, 0.7f64.ln(), 0.7f64.ln(), 0.0, 0.01f64.ln()];
    let mut half = vec![];
    for w in [8.0, 1.0, 1.0] {
        half.extend(std::iter::repeat_n(w, basis));
    }
    half.extend(std::iter::repeat_n(3.0, basis));
    let space = ParamBox::symmetric(&half)?;
    let experiment = move |theta: &[f64], rng: &mut StdRng| {
        let full: Vec<f64> = fixed.iter().chain(theta).copied().collect();
        let policy = policies.policy(&full)?;
        scenario.experiment(rng, |obs, _| policies.act(&policy, obs))
    };
    Ok(Task {
        name,
        space,
        experiment,
    })
}

/// PILCO on the same task: the experiments (trials, the random one included) it
/// needs to solve it.
pub fn pilco(args: &Args, task: TaskName) -> Result<serde_json::Value, Box<dyn Error>> {
    let mut runner = Runner::new(args.seed, if args.smoke { 1 } else { 15 });
    runner.stop_when_solved = true;
    let config = PilcoConfig::default();
    let report: RunReport = match task {
        TaskName::CartpoleBalance => runner.run(
            &mut Pilco::new(Scenario::cart_pole_balance()?, config),
            &mut Silent,
        )?,
        TaskName::PendulumSwingup => {
            runner.run(&mut Pilco::new(Scenario::pendulum()?, config), &mut Silent)?
        }
    };
    let to_solve = report.solved_at_trial.map(|k| k + 1);
    println!(
        "PILCO: solved after {} experiments ({:.0} s)",
        to_solve.map_or("no".into(), |k| k.to_string()),
        report.wall_seconds
    );
    Ok(serde_json::json!({ "experiments_to_solve": to_solve, "wall_seconds": report.wall_seconds }))
}

/// What a smoke run must show: finite costs, a finite incumbent after every
/// experiment, and iterations that take seconds, not minutes.
pub fn smoke_checks(report: &RunReport, incumbents: &[Incumbent]) -> Result<(), Box<dyn Error>> {
    if report
        .trials
        .iter()
        .any(|t| !t.summary.real_cost.is_finite())
    {
        return Err("an experiment's cost is not finite".into());
    }
    if incumbents.len() != report.trials.len() || incumbents.iter().any(|i| !i.cost.is_finite()) {
        return Err("an incumbent is missing or not finite".into());
    }
    let slowest = report
        .trials
        .iter()
        .map(|t| t.summary.gp_seconds + t.summary.policy_seconds)
        .fold(0.0, f64::max);
    if slowest > 10.0 {
        return Err(format!("an iteration took {slowest:.1} s").into());
    }
    Ok(())
}
