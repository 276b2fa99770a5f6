//! PILCO learns the cart-pole swing-up from scratch: one trial of random actions,
//! then per trial a GP dynamics model, a policy optimised on the model's predicted
//! cost, and a 4 s trial on the simulated system with it.
//!
//! Prints a table per trial, shows a progress bar while the policy is optimised and
//! writes, per trial, the predicted state (mean ± 2σ) against the real trajectory,
//! plus the learning curve, into `pilco_out/cart-pole-seed<seed>/` (or `--out`), with
//! a checkpoint from which `--resume DIR` continues.
//!
//! Run: `cargo run --release --example pilco_cartpole [-- --seed 2 --report run.json]`.

mod common;

use clap::Parser;
use common::{Args, Screen, smoke_config};
use propel::learning::{Pilco, PilcoConfig, Runner, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let config = PilcoConfig::default();
    let config = if args.smoke {
        smoke_config(config)
    } else {
        config
    };
    let mut pilco = Pilco::new(Scenario::cart_pole()?, config);

    let out = args.out_dir("cart-pole");
    let mut runner = Runner::new(args.seed, if args.smoke { 2 } else { args.trials });
    runner.checkpoint_dir = Some(out.clone());
    let mut screen = Screen::new(
        &out,
        vec![
            "cart position x (m)",
            "cart velocity (m/s)",
            "angular velocity (rad/s)",
            "angle θ (rad)",
        ],
    );
    let report = match &args.resume {
        Some(dir) => {
            let checkpoint = Runner::load(dir)?;
            runner.seed = checkpoint.runner.seed;
            runner.resume(&mut pilco, &mut screen, checkpoint)?
        }
        None => runner.run(&mut pilco, &mut screen)?,
    };
    screen.finish(&report, args.report.as_deref())?;
    if args.smoke {
        screen.check_smoke(&report)?;
    }
    Ok(())
}
