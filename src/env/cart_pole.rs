//! The cart-pole of pilco-matlab (`scenarios/cartPole/dynamics_cp.m`).

use super::Dynamics;
use serde::{Deserialize, Serialize};

/// A pendulum on a cart: x = [cart position, cart velocity, angular velocity, angle]
/// (θ = 0 hanging down, π upright), action = horizontal force on the cart.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CartPole {
    /// Cart mass M (kg).
    pub cart_mass: f64,
    /// Pendulum mass m (kg).
    pub pole_mass: f64,
    /// Pendulum length l (m).
    pub length: f64,
    /// Cart friction coefficient b (N s/m).
    pub friction: f64,
    /// Gravity g (m/s²).
    pub gravity: f64,
}

impl Default for CartPole {
    /// pilco-matlab's parameters: M = m = 0.5 kg, l = 0.5 m, b = 0.1 N s/m, g = 9.82.
    fn default() -> Self {
        CartPole {
            cart_mass: 0.5,
            pole_mass: 0.5,
            length: 0.5,
            friction: 0.1,
            gravity: 9.82,
        }
    }
}

impl Dynamics for CartPole {
    fn state_dim(&self) -> usize {
        4
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn derivative(&self, z: &[f64], u: &[f64], dz: &mut [f64]) {
        let (mc, m, l, b, g) = (
            self.cart_mass,
            self.pole_mass,
            self.length,
            self.friction,
            self.gravity,
        );
        let f = u[0];
        let (s, c) = (z[3].sin(), z[3].cos());
        dz[0] = z[1];
        dz[1] = (2.0 * m * l * z[2] * z[2] * s + 3.0 * m * g * s * c + 4.0 * f - 4.0 * b * z[1])
            / (4.0 * (mc + m) - 3.0 * m * c * c);
        dz[2] = (-3.0 * m * l * z[2] * z[2] * s * c
            - 6.0 * (mc + m) * g * s
            - 6.0 * (f - b * z[1]) * c)
            / (4.0 * l * (m + mc) - 3.0 * m * l * c * c);
        dz[3] = z[2];
    }
}

impl CartPole {
    /// The system of pilco-matlab's scenario (settings_cp.m): dt 0.1 s (20 RK4
    /// substeps), x₀ ~ N(0, 0.1² I) hanging down at rest, measurement noise 0.01 per
    /// state.
    pub fn pilco_system() -> crate::Result<super::OdeSystem<Self>> {
        super::OdeSystem::pilco(
            Self::default(),
            0.1,
            20,
            vec![0.0; 4],
            &[0.01; 4],
            &[0.01; 4],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::rk4_step;

    #[test]
    fn substeps_converge_to_1e_6_over_a_control_step() {
        let cp = CartPole::default();
        let x = [0.1, -0.5, 2.0, 1.0];
        let fine = rk4_step(&cp, &x, &[5.0], 0.1, 1000).unwrap();
        let used = rk4_step(&cp, &x, &[5.0], 0.1, 10).unwrap();
        let err = fine
            .iter()
            .zip(&used)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-6, "{err}");
    }

    #[test]
    fn energy_is_conserved_without_friction_and_force() {
        let cp = CartPole {
            friction: 0.0,
            ..CartPole::default()
        };
        let energy = |z: &[f64]| {
            // Cart + uniform rod about its centre (centre of mass at l/2).
            let (mc, m, l, g) = (cp.cart_mass, cp.pole_mass, cp.length, cp.gravity);
            let (s, c) = (z[3].sin(), z[3].cos());
            let vx = z[1] + 0.5 * l * z[2] * c;
            let vy = 0.5 * l * z[2] * s;
            0.5 * mc * z[1] * z[1] + 0.5 * m * (vx * vx + vy * vy) + m * l * l * z[2] * z[2] / 24.0
                - 0.5 * m * g * l * c
        };
        let drift = crate::env::energy_drift(&cp, energy, &[0.0, 0.0, 0.0, 2.0], 0.1, 50, 100);
        assert!(drift < 1e-8, "{drift}");
    }
}
