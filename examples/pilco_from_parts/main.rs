//! PILCO written by a user from propel's parts (`user_pilco.rs`, ≈ 60 lines): the
//! same trials as `learning::Pilco` for the same seed, with the same table, progress
//! bar, plots and checkpoints as the `pilco_cartpole` example.
//!
//! Run: `cargo run --release --example pilco_from_parts [-- --seed 2 --smoke]`.

#[path = "../common/mod.rs"]
mod common;
#[path = "../common/pilco_settings.rs"]
mod pilco_settings;
mod user_pilco;

use propel::learning::{PilcoState, RbfPolicySpace, Scenario};
use user_pilco::UserPilco;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut args, settings) = common::parse_args::<common::Args>("pilco_from_parts")?;
    args.settings = settings;
    let scenario = Scenario::cart_pole()?;
    let plots = common::Plots::of(&scenario, None);
    let config = pilco_settings::config(&args)?;
    let mut pilco = UserPilco {
        space: RbfPolicySpace::new(&scenario, config.basis(&scenario)),
        scenario,
        config,
        state: PilcoState::default(),
    };
    common::run(&args, "cart-pole-from-parts", &mut pilco, plots)?;
    Ok(())
}
