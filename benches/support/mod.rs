//! What the benchmarks share: a cart-pole GP trained on random transitions.

use nalgebra::DMatrix;
use propel::env::{CartPole, random_transitions};
use propel::graph::PilcoLayout;
use propel::models::{Gp, TrainingOptions};
use propel::optim::MinimizeOptions;
use rand::RngExt;
use rand::rngs::StdRng;
use std::f64::consts::PI;

/// `n` model inputs and targets of the cart-pole ODE from random states and actions,
/// with uniform measurement noise of ±0.01 on the successors.
pub fn cart_pole_data(n: usize, rng: &mut StdRng) -> (DMatrix<f64>, DMatrix<f64>) {
    let (states, actions, mut next) = random_transitions(
        &CartPole::default(),
        n,
        &[1.0, 2.0, 6.0, PI],
        10.0,
        0.1,
        rng,
    )
    .expect("cart-pole transitions");
    next.iter_mut()
        .for_each(|v| *v += 0.01 * rng.random_range(-1.0..1.0));
    PilcoLayout::cart_pole()
        .model_data(&states, &actions, &next)
        .expect("data")
}

/// A GP (100 L-BFGS iterations of hyper-parameter training) on
/// [`cart_pole_data`].
pub fn cart_pole_gp(n: usize, rng: &mut StdRng) -> Gp {
    let (inputs, targets) = cart_pole_data(n, rng);
    let options = TrainingOptions {
        optimizer: MinimizeOptions {
            max_iterations: 100,
            ..MinimizeOptions::default()
        },
        ..TrainingOptions::default()
    };
    Gp::fit(inputs, targets, &options).expect("GP").0
}
