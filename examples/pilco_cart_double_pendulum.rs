//! PILCO learns pilco-matlab's cart-double-pendulum swing-up (two links on a cart pushed by a force) from scratch: one trial of random actions,
//! then per trial a GP dynamics model, a policy of pilco-matlab's size optimised on
//! the model's predicted cost, and a 5 s trial on the simulated system with it;
//! 40 learning trials by default, pilco-matlab's number of policy searches.
//!
//! Prints a table per trial, shows a progress bar while the policy is optimised and
//! writes, per trial, the predicted state (mean ± 2σ) against the real trajectory,
//! plus the learning curve, into `pilco_out/cart-double-pendulum-seed<seed>/` (or `--out`),
//! with a checkpoint from which `--resume DIR` continues.
//!
//! Run: `cargo run --release --example pilco_cart_double_pendulum [-- --seed 2 --report run.json]`.

mod common;
#[path = "common/pilco_settings.rs"]
mod pilco_settings;

use propel::learning::{Pilco, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut args, settings) = common::parse_args::<common::Args>("pilco_cart_double_pendulum")?;
    args.settings = settings;
    args.trials.get_or_insert(40);
    let scenario = Scenario::cart_double_pendulum()?;
    let plots = common::Plots::of(&scenario, None);
    let mut pilco = Pilco::new(scenario, pilco_settings::config(&args)?);
    common::run(&args, "cart-double-pendulum", &mut pilco, plots)?;
    Ok(())
}
