//! pilco-matlab's cart with a double pendulum (scenarios/cartDoublePendulum): two
//! uniform rods in a chain on a cart pushed by a force.

use super::Dynamics;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// State [x, ẋ, θ̇₂, θ̇₃, θ₂, θ₃] (cart position, absolute rod angles from the upright,
/// θ = π hanging down), action: the force on the cart (N). Cart mass m₁, rods of mass
/// m₂, m₃ and length l₂, l₃ with centres at half length and I = m l²/12, cart friction
/// b. The equations are the Lagrangian ones, M(q) q̈ = f(q, q̇, u) for q = [x, θ₂, θ₃]
/// with a₂ = l₂/2, a₃ = l₃/2:
/// M = [[m₁+m₂+m₃, −(m₂a₂+m₃l₂) cos θ₂, −m₃a₃ cos θ₃],
///      [·, m₂a₂² + I₂ + m₃l₂², m₃l₂a₃ cos(θ₂−θ₃)], [·, ·, m₃a₃² + I₃]],
/// f = [u − bẋ − (m₂a₂+m₃l₂) sin θ₂ θ̇₂² − m₃a₃ sin θ₃ θ̇₃²,
///      (m₂a₂+m₃l₂) g sin θ₂ − m₃l₂a₃ sin(θ₂−θ₃) θ̇₃²,
///      m₃ a₃ g sin θ₃ + m₃l₂a₃ sin(θ₂−θ₃) θ̇₂²]
/// (pilco-matlab's rows are these, scaled by 2, 6/l₂ and 6/(m₃l₃)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CartDoublePendulum {
    /// Cart, inner rod and outer rod masses (kg).
    pub masses: [f64; 3],
    /// Inner and outer rod lengths (m).
    pub lengths: [f64; 2],
    /// Cart friction coefficient (N s/m).
    pub friction: f64,
    /// Gravity (m/s²).
    pub gravity: f64,
}

impl Default for CartDoublePendulum {
    /// pilco-matlab's values: masses 0.5 kg, rods 0.6 m, friction 0.1, g = 9.82.
    fn default() -> Self {
        CartDoublePendulum {
            masses: [0.5, 0.5, 0.5],
            lengths: [0.6, 0.6],
            friction: 0.1,
            gravity: 9.82,
        }
    }
}

impl CartDoublePendulum {
    fn mass_matrix(&self, z: &[f64]) -> Matrix3<f64> {
        let ([m1, m2, m3], [l2, l3]) = (self.masses, self.lengths);
        let (a2, a3) = (l2 / 2.0, l3 / 2.0);
        let (i2, i3) = (m2 * l2 * l2 / 12.0, m3 * l3 * l3 / 12.0);
        let m12 = -(m2 * a2 + m3 * l2) * z[4].cos();
        let m13 = -m3 * a3 * z[5].cos();
        let m23 = m3 * l2 * a3 * (z[4] - z[5]).cos();
        Matrix3::new(
            m1 + m2 + m3,
            m12,
            m13,
            m12,
            m2 * a2 * a2 + i2 + m3 * l2 * l2,
            m23,
            m13,
            m23,
            m3 * a3 * a3 + i3,
        )
    }

    /// Kinetic plus potential energy (zero at the cart's height).
    pub fn energy(&self, z: &[f64]) -> f64 {
        let q = Vector3::new(z[1], z[2], z[3]);
        let ([_, m2, m3], [l2, l3], g) = (self.masses, self.lengths, self.gravity);
        let potential =
            g * (m2 * l2 / 2.0 * z[4].cos() + m3 * (l2 * z[4].cos() + l3 / 2.0 * z[5].cos()));
        0.5 * q.dot(&(self.mass_matrix(z) * q)) + potential
    }
}

impl Dynamics for CartDoublePendulum {
    fn state_dim(&self) -> usize {
        6
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn derivative(&self, z: &[f64], u: &[f64], dz: &mut [f64]) {
        let ([_, m2, m3], [l2, l3], b, g) =
            (self.masses, self.lengths, self.friction, self.gravity);
        let (a2, a3) = (l2 / 2.0, l3 / 2.0);
        let (s2, s3, s23) = (z[4].sin(), z[5].sin(), (z[4] - z[5]).sin());
        let f = Vector3::new(
            u[0] - b * z[1] - (m2 * a2 + m3 * l2) * s2 * z[2] * z[2] - m3 * a3 * s3 * z[3] * z[3],
            (m2 * a2 + m3 * l2) * g * s2 - m3 * l2 * a3 * s23 * z[3] * z[3],
            m3 * a3 * g * s3 + m3 * l2 * a3 * s23 * z[2] * z[2],
        );
        // M is symmetric positive definite for every configuration.
        let acc = self
            .mass_matrix(z)
            .cholesky()
            .map(|c| c.solve(&f))
            .unwrap_or_else(|| Vector3::repeat(f64::NAN));
        dz[0] = z[1];
        dz[1] = acc[0];
        dz[2] = acc[1];
        dz[3] = acc[2];
        dz[4] = z[2];
        dz[5] = z[3];
    }
}

impl CartDoublePendulum {
    /// The system of pilco-matlab's scenario (settings_cdp.m): dt 0.05 s (10 RK4
    /// substeps), x₀ ~ N([0, 0, 0, 0, π, π], diag(0.1², 0.1², 0.1², 0.1², 0.01², 0.01²))
    /// hanging down at rest (cart and velocities std 0.1, angles std 0.01),
    /// measurement noise 0.01.
    pub fn pilco_system() -> crate::Result<super::OdeSystem<Self>> {
        super::OdeSystem::pilco(
            Self::default(),
            0.05,
            10,
            vec![
                0.0,
                0.0,
                0.0,
                0.0,
                std::f64::consts::PI,
                std::f64::consts::PI,
            ],
            &[0.01, 0.01, 0.01, 0.01, 1e-4, 1e-4],
            &[0.01; 6],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energy_is_conserved_without_friction_and_force() {
        let p = CartDoublePendulum {
            friction: 0.0,
            ..CartDoublePendulum::default()
        };
        let z = [0.0, 0.3, 1.0, -2.0, 2.5, 0.5];
        let drift = crate::env::energy_drift(&p, |z| p.energy(z), &z, 0.05, 30, 200);
        assert!(drift < 1e-7, "{drift}");
    }
}
