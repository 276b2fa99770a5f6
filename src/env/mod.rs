//! Simulated systems: continuous-time dynamics ẋ = f(x, u) integrated under a
//! zero-order-hold action.
//!
//! ```
//! use propel::env::{CartPole, Dynamics, rk4_step};
//! let cp = CartPole::default();
//! // Hanging still with no force stays still.
//! let x = rk4_step(&cp, &[0.0; 4], &[0.0], 0.1, 10)?;
//! assert!(x.iter().all(|v| v.abs() < 1e-12));
//! // A state of the wrong length is a typed error.
//! assert!(rk4_step(&cp, &[0.0; 3], &[0.0], 0.1, 10).is_err());
//! # Ok::<(), propel::Error>(())
//! ```

mod cart_double_pendulum;
mod cart_pole;
mod double_pendulum;
mod pendulum;
mod system;

use crate::error::{Error, Result};
use nalgebra::DMatrix;
use rand::{Rng, RngExt};

pub use cart_double_pendulum::CartDoublePendulum;
pub use cart_pole::CartPole;
pub use double_pendulum::DoublePendulum;
pub use pendulum::Pendulum;
pub use system::{OdeSystem, System};

/// Continuous-time dynamics ẋ = f(x, u).
pub trait Dynamics {
    /// Dimension of the state.
    fn state_dim(&self) -> usize;
    /// Dimension of the action.
    fn action_dim(&self) -> usize;
    /// Writes f(x, u) into `dx`.
    fn derivative(&self, x: &[f64], u: &[f64], dx: &mut [f64]);
}

/// One zero-order-hold step of length `dt`: classical fourth-order Runge–Kutta with
/// `substeps` equal substeps (the action is held constant). An error when x or u is
/// not of the system's dimension, or dt is not finite.
pub fn rk4_step<D: Dynamics + ?Sized>(
    sys: &D,
    x: &[f64],
    u: &[f64],
    dt: f64,
    substeps: usize,
) -> Result<Vec<f64>> {
    if x.len() != sys.state_dim() {
        return Err(Error::dims("rk4_step state", sys.state_dim(), x.len()));
    }
    if u.len() != sys.action_dim() {
        return Err(Error::dims("rk4_step action", sys.action_dim(), u.len()));
    }
    if !dt.is_finite() {
        return Err(Error::invalid("rk4_step dt", format!("{dt} is not finite")));
    }
    let n = x.len();
    let h = dt / substeps.max(1) as f64;
    let mut s = x.to_vec();
    let (mut k1, mut k2, mut k3, mut k4, mut tmp) = (
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
    );
    for _ in 0..substeps.max(1) {
        sys.derivative(&s, u, &mut k1);
        for i in 0..n {
            tmp[i] = s[i] + 0.5 * h * k1[i];
        }
        sys.derivative(&tmp, u, &mut k2);
        for i in 0..n {
            tmp[i] = s[i] + 0.5 * h * k2[i];
        }
        sys.derivative(&tmp, u, &mut k3);
        for i in 0..n {
            tmp[i] = s[i] + h * k3[i];
        }
        sys.derivative(&tmp, u, &mut k4);
        for i in 0..n {
            s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    Ok(s)
}

/// `n` transitions from states drawn uniformly from [−h_k, h_k] (`state_half_widths`)
/// and actions uniformly from [−u_max, u_max], one zero-order-hold step of `dt` each
/// (RK4, 10 substeps): the rows of (states, actions, next states). An error when dt
/// is not finite.
pub fn random_transitions<D: Dynamics + ?Sized, R: Rng + ?Sized>(
    sys: &D,
    n: usize,
    state_half_widths: &[f64],
    u_max: f64,
    dt: f64,
    rng: &mut R,
) -> Result<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
    let (d, u) = (sys.state_dim(), sys.action_dim());
    let states = DMatrix::from_fn(n, d, |_, k| {
        let h = state_half_widths.get(k).copied().unwrap_or(1.0).abs();
        if h > 0.0 {
            rng.random_range(-h..h)
        } else {
            0.0
        }
    });
    let actions = DMatrix::from_fn(n, u, |_, _| {
        if u_max > 0.0 {
            rng.random_range(-u_max..u_max)
        } else {
            0.0
        }
    });
    let mut next = DMatrix::zeros(n, d);
    for r in 0..n {
        let x: Vec<f64> = states.row(r).iter().copied().collect();
        let a: Vec<f64> = actions.row(r).iter().copied().collect();
        let x1 = rk4_step(sys, &x, &a, dt, 10)?;
        next.row_mut(r).copy_from_slice(&x1);
    }
    Ok((states, actions, next))
}

/// |E(x_T) − E(x₀)| / max(|E(x₀)|, 1) after `steps` unforced control steps of `dt` with
/// `substeps` RK4 substeps each: the energy-conservation check of the systems' tests.
#[cfg(test)]
pub(crate) fn energy_drift<D: Dynamics>(
    sys: &D,
    energy: impl Fn(&[f64]) -> f64,
    x0: &[f64],
    dt: f64,
    steps: usize,
    substeps: usize,
) -> f64 {
    let u = vec![0.0; sys.action_dim()];
    let e0 = energy(x0);
    let mut x = x0.to_vec();
    for _ in 0..steps {
        x = rk4_step(sys, &x, &u, dt, substeps).expect("a state of the system's size");
    }
    (energy(&x) - e0).abs() / e0.abs().max(1.0)
}
