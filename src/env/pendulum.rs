//! pilco-matlab's pendulum (scenarios/pendulum/dynamics_pendulum.m): a uniform rod on
//! a motor at one end.

use super::Dynamics;
use serde::{Deserialize, Serialize};

/// State [θ̇, θ] (θ = 0 hanging down), action: the torque u (N m).
/// (m l²/3) θ̈ = u − b θ̇ − m g l sin θ / 2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pendulum {
    /// Mass (kg).
    pub mass: f64,
    /// Length (m).
    pub length: f64,
    /// Friction coefficient (N m s).
    pub friction: f64,
    /// Gravity (m/s²).
    pub gravity: f64,
}

impl Default for Pendulum {
    /// pilco-matlab's values: m = 1 kg, l = 1 m, b = 0.01, g = 9.82.
    fn default() -> Self {
        Pendulum {
            mass: 1.0,
            length: 1.0,
            friction: 0.01,
            gravity: 9.82,
        }
    }
}

impl Dynamics for Pendulum {
    fn state_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn derivative(&self, z: &[f64], u: &[f64], dz: &mut [f64]) {
        let (m, l, b, g) = (self.mass, self.length, self.friction, self.gravity);
        dz[0] = (u[0] - b * z[0] - m * g * l * z[1].sin() / 2.0) / (m * l * l / 3.0);
        dz[1] = z[0];
    }
}

impl Pendulum {
    /// The system of pilco-matlab's scenario (settings_pendulum.m of the release):
    /// dt 0.1 s (10 RK4 substeps), x₀ ~ N(0, 0.1² I) hanging down at rest,
    /// measurement noise of standard deviation 0.1 on θ̇ and 0.01 on θ.
    pub fn pilco_system() -> crate::Result<super::OdeSystem<Self>> {
        super::OdeSystem::pilco(
            Self::default(),
            0.1,
            10,
            vec![0.0; 2],
            &[0.01; 2],
            &[0.1, 0.01],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energy_is_conserved_without_friction_and_torque() {
        let p = Pendulum {
            friction: 0.0,
            ..Pendulum::default()
        };
        let energy = |z: &[f64]| {
            let (m, l, g) = (p.mass, p.length, p.gravity);
            m * l * l / 6.0 * z[0] * z[0] - m * g * l / 2.0 * z[1].cos()
        };
        let drift = crate::env::energy_drift(&p, energy, &[0.0, 2.5], 0.1, 50, 100);
        assert!(drift < 1e-8, "{drift}");
    }
}
