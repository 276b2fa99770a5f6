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
#[path = "common/pilco_settings.rs"]
mod pilco_settings;

use propel::learning::{Pilco, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut args, settings) = common::parse_args::<common::Args>("pilco_cartpole")?;
    args.settings = settings;
    let scenario = Scenario::cart_pole()?;
    let plots = common::Plots::of(&scenario, None);
    let mut pilco = Pilco::new(scenario, pilco_settings::config(&args)?);
    common::run(&args, "cart-pole", &mut pilco, plots)?;
    Ok(())
}
