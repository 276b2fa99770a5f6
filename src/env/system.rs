//! A simulated system: dynamics integrated under a zero-order-hold action, an initial
//! state distribution and measurement noise.

use super::{Dynamics, rk4_step};
use crate::belief::Gaussian;
use crate::error::{Error, Result};
use crate::linalg::JitteredCholesky;
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// A system an agent interacts with, one control step at a time.
pub trait System {
    /// Dimension of the state.
    fn state_dim(&self) -> usize;
    /// Dimension of the action.
    fn action_dim(&self) -> usize;
    /// Length of one control step in seconds.
    fn dt(&self) -> f64;
    /// The initial state distribution.
    fn initial(&self) -> &Gaussian;
    /// A state drawn from the initial distribution.
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Vec<f64>>;
    /// The state one control step after `x` with the action `u` held constant.
    fn step(&self, x: &[f64], u: &[f64]) -> Result<Vec<f64>>;
    /// A noisy measurement of the state `x`.
    fn observe<R: Rng + ?Sized>(&self, x: &[f64], rng: &mut R) -> Vec<f64>;
}

/// An ODE system ẋ = f(x, u) under zero-order hold, integrated by RK4 with fixed
/// substeps (10 substeps of a 0.1 s step agree with 1000 to < 1e-6 for the systems of
/// this module), with an initial Gaussian and independent Gaussian measurement noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OdeSystem<D> {
    /// The continuous-time dynamics.
    pub dynamics: D,
    /// Control step (s).
    pub dt: f64,
    /// RK4 substeps per control step.
    pub substeps: usize,
    /// Initial state distribution.
    pub initial: Gaussian,
    /// Standard deviation of the measurement noise, per state.
    pub noise_std: Vec<f64>,
}

impl<D: Dynamics> OdeSystem<D> {
    /// Checks dimensions and builds the system.
    pub fn new(
        dynamics: D,
        dt: f64,
        substeps: usize,
        initial: Gaussian,
        noise_std: Vec<f64>,
    ) -> Result<Self> {
        let d = dynamics.state_dim();
        if initial.dim() != d {
            return Err(Error::dims("initial state distribution", d, initial.dim()));
        }
        if noise_std.len() != d {
            return Err(Error::dims("measurement noise", d, noise_std.len()));
        }
        if !(dt > 0.0 && dt.is_finite()) || substeps == 0 {
            return Err(Error::invalid(
                "dt",
                format!("need a positive step and substeps (got {dt} s, {substeps})"),
            ));
        }
        Ok(OdeSystem {
            dynamics,
            dt,
            substeps,
            initial,
            noise_std,
        })
    }
}

impl<D: Dynamics> OdeSystem<D> {
    /// A system as pilco-matlab's settings files describe it: x₀ ~ N(`mean`,
    /// diag(`initial_var`)) (their S0) and independent measurement noise of standard
    /// deviation `noise_std` per state.
    pub fn pilco(
        dynamics: D,
        dt: f64,
        substeps: usize,
        mean: Vec<f64>,
        initial_var: &[f64],
        noise_std: &[f64],
    ) -> Result<Self> {
        if initial_var.len() != mean.len() {
            return Err(Error::dims(
                "initial state variances",
                mean.len(),
                initial_var.len(),
            ));
        }
        let var = nalgebra::DVector::from_column_slice(initial_var);
        let initial = Gaussian::new(
            nalgebra::DVector::from_vec(mean),
            nalgebra::DMatrix::from_diagonal(&var),
        )?;
        Self::new(dynamics, dt, substeps, initial, noise_std.to_vec())
    }
}

impl<D: Dynamics> System for OdeSystem<D> {
    fn state_dim(&self) -> usize {
        self.dynamics.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.dynamics.action_dim()
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn initial(&self) -> &Gaussian {
        &self.initial
    }
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Vec<f64>> {
        let l =
            JitteredCholesky::factor("initial state covariance", self.initial.cov())?.factor_l();
        let z = nalgebra::DVector::from_fn(self.state_dim(), |_, _| {
            rng.sample::<f64, _>(StandardNormal)
        });
        Ok((self.initial.mean() + l * z).iter().copied().collect())
    }
    fn step(&self, x: &[f64], u: &[f64]) -> Result<Vec<f64>> {
        if x.len() != self.state_dim() {
            return Err(Error::dims("state", self.state_dim(), x.len()));
        }
        if u.len() != self.action_dim() {
            return Err(Error::dims("action", self.action_dim(), u.len()));
        }
        let next = rk4_step(&self.dynamics, x, u, self.dt, self.substeps)?;
        if let Some(i) = next.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                context: "simulated state".into(),
                index: i,
                value: next[i],
            });
        }
        Ok(next)
    }
    fn observe<R: Rng + ?Sized>(&self, x: &[f64], rng: &mut R) -> Vec<f64> {
        x.iter()
            .zip(&self.noise_std)
            .map(|(v, s)| v + s * rng.sample::<f64, _>(StandardNormal))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{CartDoublePendulum, CartPole, DoublePendulum, Pendulum};
    use rand::SeedableRng;

    /// The substeps used are accurate to 1e-6 over one control step from a lively
    /// state (fast swinging, the largest action).
    fn accurate<D: Dynamics>(sys: &OdeSystem<D>, x: &[f64], u: &[f64]) {
        let fine = rk4_step(&sys.dynamics, x, u, sys.dt, 2000).expect("step");
        let used = sys.step(x, u).expect("step");
        let err = fine
            .iter()
            .zip(&used)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-6, "{}: {err}", std::any::type_name::<D>());
    }

    #[test]
    fn every_system_is_accurate_to_1e_6_over_a_control_step() {
        accurate(
            &CartPole::pilco_system().expect("sys"),
            &[0.3, -1.0, 6.0, 2.0],
            &[10.0],
        );
        accurate(&Pendulum::pilco_system().expect("sys"), &[4.0, 2.0], &[2.5]);
        accurate(
            &DoublePendulum::pilco_system().expect("sys"),
            &[3.0, -4.0, 2.0, 0.5],
            &[3.0, -3.0],
        );
        accurate(
            &CartDoublePendulum::pilco_system().expect("sys"),
            &[0.0, 1.0, 3.0, -4.0, 2.5, 0.5],
            &[20.0],
        );
    }

    #[test]
    fn reset_draws_from_the_initial_distribution_and_bad_input_is_an_error() {
        let sys = CartPole::pilco_system().expect("sys");
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let n = 20_000;
        let mean: f64 = (0..n)
            .map(|_| sys.reset(&mut rng).expect("reset")[3])
            .sum::<f64>()
            / n as f64;
        assert!(mean.abs() < 4.0 * 0.1 / (n as f64).sqrt(), "{mean}");
        assert!(matches!(
            sys.step(&[0.0; 3], &[0.0]),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            sys.step(&[0.0; 4], &[f64::NAN]),
            Err(Error::NonFinite { .. })
        ));
        let noisy = sys.observe(&[0.0; 4], &mut rng);
        assert!(noisy.iter().all(|v| v.abs() < 0.1) && noisy.iter().any(|v| *v != 0.0));
    }

    #[test]
    fn pilco_settings_give_per_state_standard_deviations() {
        // settings_dp.m: S0 = diag([0.1 0.1 0.01 0.01].^2).
        let sys = DoublePendulum::pilco_system().expect("sys");
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        let n = 20_000;
        let draws: Vec<Vec<f64>> = (0..n)
            .map(|_| sys.reset(&mut rng).expect("reset"))
            .collect();
        for (k, want) in [0.1, 0.1, 0.01, 0.01].into_iter().enumerate() {
            let mean = draws.iter().map(|x| x[k]).sum::<f64>() / n as f64;
            let var = draws.iter().map(|x| (x[k] - mean).powi(2)).sum::<f64>() / n as f64;
            // The sample standard deviation's relative error is ≈ 1/√(2n) = 0.5 %.
            assert!(
                (var.sqrt() / want - 1.0).abs() < 0.03,
                "state {k}: std {}",
                var.sqrt()
            );
        }
        let bad = OdeSystem::pilco(
            CartPole::default(),
            0.1,
            20,
            vec![0.0; 4],
            &[0.01; 3],
            &[0.01; 4],
        );
        assert!(
            matches!(bad, Err(Error::DimensionMismatch { .. })),
            "{bad:?}"
        );
    }
}
