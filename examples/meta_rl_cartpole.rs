//! Meta-RL with a latent-variable GP (ML-GP: Sæmundsson, Hofmann & Deisenroth, UAI
//! 2018) on a family of cart-poles of different pole lengths and masses.
//!
//! Meta-training: on each of six training tasks, GP-MPC collects `--train-trials`
//! trials of data (one random, then re-planned on its own GP); one sparse variational
//! GP over [x, u, h] is then trained on all of it, with a latent task variable h_p per
//! task (`train_latent_tasks`). On each of four held-out tasks the meta-model is kept
//! and only q(h) is inferred (`infer_task`), after every control step from all the
//! task's transitions so far, and GP-MPC plans on the state [x, h] (`latent_task_graph`:
//! h has identity dynamics, so the plan sees its correlation with the state) from the
//! very first trial — no random trial. Beside it, GP-MPC learns each held-out task
//! from scratch (a random trial, then its own GP), the per-task baseline.
//!
//! The task grid: pole length ∈ {0.4, 0.5, 0.6, 0.7} m × pole mass ∈ {0.4, 0.5,
//! 0.6} kg. Training: (0.4, 0.4), (0.4, 0.6), (0.5, 0.5), (0.6, 0.4), (0.7, 0.4),
//! (0.7, 0.6); held out: (0.4, 0.5), (0.5, 0.6), (0.6, 0.5), (0.7, 0.5) — inside the
//! training tasks' hull, none at a corner of the grid.
//!
//! Prints per held-out task the trials and interaction seconds to solve with the
//! meta-model and with the baseline, and first-trial success; `--report FILE` writes
//! the JSON summary. Every stage is kept in `--out` (training data per task, the
//! meta-model, each held-out result) and `--resume DIR` continues from what is there.
//!
//! Run: `cargo run --release --example meta_rl_cartpole [-- --seed 2 --report meta.json]`.

use clap::Parser;
use propel::costs::TrigSaturatingCost;
use propel::env::CartPole;
use propel::graph::{PilcoLayout, Strategy, latent_task_graph};
use propel::learning::{
    Algorithm, GpMpc, GpMpcConfig, Runner, Scenario, Silent, StateConstraints, Transitions,
    first_action, shift_blocks,
};
use propel::models::Svgp;
use propel::models::latent_training::{LatentTaskFit, LatentTaskOptions, train_latent_tasks};
use propel::models::task_inference::{TaskBelief, infer_task};
use propel::optim::MinimizeOptions;
use rand::SeedableRng;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::error::Error;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// (pole length m, pole mass kg) of the training tasks.
const TRAINING: [(f64, f64); 6] = [
    (0.4, 0.4),
    (0.4, 0.6),
    (0.5, 0.5),
    (0.6, 0.4),
    (0.7, 0.4),
    (0.7, 0.6),
];
/// … and of the held-out tasks.
const HELD_OUT: [(f64, f64); 4] = [(0.4, 0.5), (0.5, 0.6), (0.6, 0.5), (0.7, 0.5)];

type Task = Scenario<CartPole, TrigSaturatingCost>;
type Res<T> = Result<T, Box<dyn Error>>;

/// Options.
#[derive(Parser, Debug, Clone)]
struct Args {
    /// Seed of the run.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Folder for the stages' results (default `pilco_out/meta-rl-seed<seed>`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run whose stages are in this folder.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Write the run's summary as JSON to this file.
    #[arg(long)]
    report: Option<PathBuf>,
    /// A small budget for CI: two training tasks, one held out, short plans.
    #[arg(long)]
    smoke: bool,
    /// GP-MPC learning trials per training task after its random one (default 5:
    /// GP-MPC alone needs 3–6 trials to solve a pole of the family, so that most
    /// training tasks' data hold a swing-up; with 3 and 300 training iterations,
    /// seeds 1–3 solved 3, 2 and 4 of the 4 held-out poles in their first trial, with
    /// 5: 4, 4 and 3, and with 5 and 1 000 iterations: 3, 4 and 4).
    #[arg(long, default_value_t = 5)]
    train_trials: usize,
    /// The most trials per held-out task (meta-model and baseline alike).
    #[arg(long, default_value_t = 6)]
    max_trials: usize,
    /// Latent dimension H.
    #[arg(long, default_value_t = 2)]
    latent: usize,
    /// L-BFGS iterations of a re-plan with the meta-model (GP-MPC's 20 unless set;
    /// 40 solved 19 of the 24 held-out poles of seeds 1–6 in the first trial, as 20
    /// did in one run and 17 in another).
    #[arg(long)]
    meta_replan_iterations: Option<u64>,
    /// Random starts of a meta-model re-plan that neither the shifted plan nor zero
    /// actions move (GP-MPC alone uses none). Seeds 1–6 solved 18 of 24 held-out
    /// poles in the first trial with 4 and every pole within two trials; with none,
    /// seed 5's pole (0.7 m, 0.5 kg) stayed at rest for three trials.
    #[arg(long, default_value_t = 4)]
    meta_random_starts: usize,
    /// Inducing inputs M of the meta-model.
    #[arg(long, default_value_t = 100)]
    inducing: usize,
    /// The most L-BFGS iterations of the meta-model's training (default the
    /// library's, 1 000).
    #[arg(long)]
    model_iterations: Option<u64>,
}

/// The settings of one run.
struct Settings {
    train_trials: usize,
    max_trials: usize,
    model: LatentTaskOptions,
    mpc: GpMpcConfig,
    /// GP-MPC's settings as the meta-model's planner uses them.
    meta_mpc: GpMpcConfig,
    inference: MinimizeOptions,
}

/// The meta-model and how its training went.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct MetaModel {
    fit: LatentTaskFit,
    transitions: usize,
    training_seconds: f64,
}

/// One held-out task with the meta-model: the trials' episodes and q(h) update times.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct MetaRun {
    trial_costs: Vec<f64>,
    solved_at: Option<usize>,
    inference_seconds: Vec<f64>,
    replan_seconds: Vec<f64>,
    latent: Vec<TaskBelief>,
    /// Re-plans that failed (the shifted plan applied instead).
    #[serde(default)]
    failed_replans: usize,
    /// q(h) updates that failed (the belief kept).
    #[serde(default)]
    failed_inferences: usize,
}

// ---- the user program: meta-training and the held-out loop ----------------------

/// Data from GP-MPC on each training task, then the latent-task SVGP on all of it.
fn meta_train(tasks: &[(f64, f64)], s: &Settings, seed: u64, out: &Path) -> Res<MetaModel> {
    let (mut all, mut task) = (Transitions::default(), Vec::new());
    for (p, &(length, mass)) in tasks.iter().enumerate() {
        let data: Transitions = cached(&out.join(format!("train-{p}.json")), || {
            let mut mpc = GpMpc::new(Scenario::cart_pole_with(length, mass)?, s.mpc.clone());
            Runner::new(seed + 100 * p as u64, s.train_trials).run(&mut mpc, &mut Silent)?;
            Ok(mpc.state().data)
        })?;
        task.extend(std::iter::repeat_n(p, data.len()));
        all.append(data);
    }
    let (x, y) = all.model_data(&PilcoLayout::cart_pole())?;
    let clock = Instant::now();
    let fit = train_latent_tasks(&x, &task, &y, tasks.len(), &s.model)?;
    let (transitions, training_seconds) = (task.len(), clock.elapsed().as_secs_f64());
    Ok(MetaModel {
        fit,
        transitions,
        training_seconds,
    })
}

/// Trials on a new task with the meta-model until one is solved: q(h) inferred after
/// every step from all the task's transitions, the action sequence re-planned on
/// [x, h] from the belief N(obs, noise²) × q(h).
fn meta_task(model: &Svgp, scenario: &Task, s: &Settings, rng: &mut StdRng) -> Res<MetaRun> {
    let h = s.model.latent_dim;
    let actions = scenario.open_loop_actions()?;
    let cost = scenario.cost.with_unscored_states(h)?;
    let mut g = latent_task_graph(&scenario.layout, h, actions.clone(), model.clone(), cost)?;
    g.mark_per_step("policy", s.meta_mpc.horizon)?;
    let plan = g.compile(&[Strategy::Exact])?;
    let first_options = s.meta_mpc.first_options();
    let (mut seen, mut belief, mut run) = (
        Transitions::default(),
        TaskBelief::prior(h),
        MetaRun::default(),
    );
    for trial in 0..s.max_trials {
        let (mut warm, mut last) = (plan.params().to_vec(), None::<(Vec<f64>, Vec<f64>)>);
        let episode = scenario.run_episode(rng, &mut Transitions::default(), |obs, _| {
            let options = if last.is_none() {
                &first_options
            } else {
                &s.meta_mpc.replan
            };
            if let Some((x, u)) = last.take() {
                seen.push(x, u, obs.to_vec());
                let (inputs, targets) = seen.model_data(&scenario.layout)?;
                let clock = Instant::now();
                match infer_task(model, &inputs, &targets, Some(&belief), &s.inference) {
                    Ok(b) => belief = b,
                    Err(_) => run.failed_inferences += 1, // q(h) stays as it was
                }
                run.inference_seconds.push(clock.elapsed().as_secs_f64());
            }
            let x = scenario
                .measured_belief(obs)?
                .with_independent(&belief.gaussian()?);
            let planner = s.meta_mpc.planner(&plan, &StateConstraints::None, options);
            let clock = Instant::now();
            // A re-plan that fails (a belief the model cannot propagate) keeps the
            // shifted plan, as GP-MPC does.
            let found = planner.replan(&x, warm.clone());
            run.failed_replans += usize::from(found.is_err());
            let theta = found.map_or_else(|_| warm.clone(), |m| m.x);
            run.replan_seconds.push(clock.elapsed().as_secs_f64());
            warm = shift_blocks(&theta, 1)?;
            let u = first_action(&actions, &theta)?;
            last = Some((obs.to_vec(), u.clone()));
            Ok(u)
        })?;
        run.trial_costs.push(episode.real_cost());
        run.latent.push(belief.clone());
        if scenario.solved(&episode.costs) {
            run.solved_at = Some(trial);
            break;
        }
    }
    Ok(run)
}

/// The per-task baseline: GP-MPC from scratch until solved.
fn baseline_task(scenario: &Task, s: &Settings, seed: u64) -> Res<Option<usize>> {
    let mut mpc = GpMpc::new(scenario.clone(), s.mpc.clone());
    let mut runner = Runner::new(seed, s.max_trials - 1);
    runner.stop_when_solved = true;
    Ok(runner.run(&mut mpc, &mut Silent)?.solved_at_trial)
}

// ---- arguments, stages and printing -------------------------------------------

/// `make()`'s value, kept as JSON in `path` (read from there when it is).
fn cached<T: Serialize + for<'de> Deserialize<'de>>(
    path: &Path,
    make: impl FnOnce() -> Res<T>,
) -> Res<T> {
    if let Ok(text) = std::fs::read_to_string(path) {
        return Ok(serde_json::from_str(&text)?);
    }
    let value = make()?;
    std::fs::write(path, serde_json::to_string(&value)?)?;
    Ok(value)
}

fn main() -> Res<()> {
    let args = Args::parse();
    let clock = Instant::now();
    let out = args
        .resume
        .clone()
        .or(args.out.clone())
        .unwrap_or_else(|| format!("pilco_out/meta-rl-seed{}", args.seed).into());
    std::fs::create_dir_all(&out)?;
    let mut s = Settings {
        train_trials: args.train_trials,
        max_trials: args.max_trials.max(1),
        model: LatentTaskOptions {
            latent_dim: args.latent,
            inducing: args.inducing,
            seed: args.seed,
            ..Default::default()
        },
        mpc: GpMpcConfig::default(),
        meta_mpc: GpMpcConfig::default(),
        // The task ELBO is of order 10²: a gain below 1e-4 moves μ_h in its fourth
        // digit, and a tolerance of 1e-6 tripled the line searches (seed 1's model,
        // 1–80 transitions: 8–24 ms per update against 8–113 ms).
        inference: MinimizeOptions {
            max_iterations: 30,
            tolerance_cost: 1e-4,
            ..MinimizeOptions::default()
        },
    };
    if let Some(iterations) = args.model_iterations {
        s.model.training.optimizer.max_iterations = iterations;
    }
    let (training, held_out) = match args.smoke {
        true => {
            s.train_trials = 1;
            s.max_trials = 1;
            s.model.inducing = 20;
            s.model.training.optimizer.max_iterations = 30;
            s.mpc.horizon = 5;
            s.mpc.replan.max_iterations = 3;
            s.mpc.first_iterations = 5;
            s.mpc.model_training.optimizer.max_iterations = 30;
            (&TRAINING[..2], &HELD_OUT[..1])
        }
        false => (&TRAINING[..], &HELD_OUT[..]),
    };
    s.meta_mpc = GpMpcConfig {
        random_starts: args.meta_random_starts,
        ..s.mpc.clone()
    };
    if let Some(iterations) = args.meta_replan_iterations {
        s.meta_mpc.replan.max_iterations = iterations;
    }
    let meta: MetaModel = cached(&out.join("meta-model.json"), || {
        meta_train(training, &s, args.seed, &out)
    })?;
    let meta_training_seconds = clock.elapsed().as_secs_f64();
    println!(
        "meta-model: {} inducing inputs over [x, u, h] from {} transitions of {} tasks; \
         data and training {meta_training_seconds:.0} s, of which the SVGP's training {:.1} s \
         ({} L-BFGS iterations, bound {:.1})",
        meta.fit.model.data().induce.nrows(),
        meta.transitions,
        training.len(),
        meta.training_seconds,
        meta.fit.iterations,
        meta.fit.bound
    );
    let model = meta.fit.model.clone();
    let trial_seconds = 4.0;
    let mut rows = Vec::new();
    println!(
        "{:>16} {:>12} {:>14} {:>14} {:>16}",
        "task (l, m)", "meta trials", "meta exp. s", "GP-MPC trials", "GP-MPC exp. s"
    );
    for (k, &(length, mass)) in held_out.iter().enumerate() {
        let scenario = Scenario::cart_pole_with(length, mass)?;
        let seed = args.seed * 1000 + k as u64;
        let meta: MetaRun = cached(&out.join(format!("meta-{k}.json")), || {
            meta_task(&model, &scenario, &s, &mut StdRng::seed_from_u64(seed))
        })?;
        let baseline: Option<usize> = cached(&out.join(format!("baseline-{k}.json")), || {
            baseline_task(&scenario, &s, seed)
        })?;
        let meta_trials = meta.solved_at.map(|t| t + 1);
        let base_trials = baseline.map(|t| t + 1);
        let show = |t: Option<usize>| t.map_or("—".to_string(), |t| t.to_string());
        let secs = |t: Option<usize>| {
            t.map_or("—".to_string(), |t| {
                format!("{}", t as f64 * trial_seconds)
            })
        };
        println!(
            "{:>16} {:>12} {:>14} {:>14} {:>16}",
            format!("({length}, {mass})"),
            show(meta_trials),
            secs(meta_trials),
            show(base_trials),
            secs(base_trials)
        );
        let median = |v: &[f64]| {
            let mut v = v.to_vec();
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied()
        };
        rows.push(json!({
            "task": k,
            "length": length,
            "mass": mass,
            "meta_first_trial_solved": meta.solved_at == Some(0),
            "meta_trials_to_solve": meta_trials,
            "meta_experience_seconds": meta_trials.map(|t| t as f64 * trial_seconds),
            "meta_real_cost": meta.trial_costs,
            "meta_inference_seconds_median": median(&meta.inference_seconds),
            "meta_replan_seconds_median": median(&meta.replan_seconds),
            "meta_failed_replans": meta.failed_replans,
            "meta_failed_inferences": meta.failed_inferences,
            "meta_latent_mean": meta.latent.last().map(|b| b.mu.as_slice().to_vec()),
            "baseline_trials_to_solve": base_trials,
            "baseline_experience_seconds": base_trials.map(|t| t as f64 * trial_seconds),
        }));
        if args.smoke && !meta.trial_costs.iter().all(|c| c.is_finite()) {
            return Err("smoke: a meta trial's cost is not finite".into());
        }
    }
    let first = rows
        .iter()
        .filter(|r| r["meta_first_trial_solved"] == json!(true))
        .count();
    println!(
        "first-trial successes with the meta-model: {first} of {}",
        rows.len()
    );
    let report = json!({
        "seed": args.seed,
        "wall_seconds": clock.elapsed().as_secs_f64(),
        "meta_training_seconds": meta_training_seconds,
        "svgp_training_seconds": meta.training_seconds,
        "training_transitions": meta.transitions,
        "first_trial_successes": first,
        "held_out": rows,
    });
    if let Some(path) = &args.report {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)?;
        println!("report: {}", path.display());
    }
    Ok(())
}
