//! pilco-matlab's double pendulum (scenarios/doublePendulum): two uniform rods in a
//! chain, a motor at each joint.

use super::Dynamics;
use serde::{Deserialize, Serialize};

/// State [θ̇₁, θ̇₂, θ₁, θ₂] with absolute angles from the upright (θ = π hanging down),
/// actions [u₁, u₂]: the torques on θ₁ and θ₂ (N m). Rods of mass mᵢ and length lᵢ with
/// their centres at lᵢ/2 and moments Iᵢ = mᵢ lᵢ²/12; from the Lagrangian,
/// A(θ) θ̈ = b(θ, θ̇, u) with
/// A = [[l₁²(m₁/4 + m₂) + I₁, ½ m₂ l₁ l₂ cos(θ₁ − θ₂)], [·, m₂ l₂²/4 + I₂]],
/// b₁ = g l₁ sin θ₁ (m₁/2 + m₂) − ½ m₂ l₁ l₂ θ̇₂² sin(θ₁ − θ₂) + u₁ − b₁ θ̇₁,
/// b₂ = ½ m₂ l₂ (l₁ θ̇₁² sin(θ₁ − θ₂) + g sin θ₂) + u₂ − b₂ θ̇₂.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DoublePendulum {
    /// Masses of the inner and outer rod (kg).
    pub masses: [f64; 2],
    /// Lengths (m).
    pub lengths: [f64; 2],
    /// Joint friction coefficients (N m s).
    pub friction: [f64; 2],
    /// Gravity (m/s²).
    pub gravity: f64,
}

impl Default for DoublePendulum {
    /// pilco-matlab's values: m = 0.5 kg, l = 0.5 m each, no friction, g = 9.82.
    fn default() -> Self {
        DoublePendulum {
            masses: [0.5, 0.5],
            lengths: [0.5, 0.5],
            friction: [0.0, 0.0],
            gravity: 9.82,
        }
    }
}

impl DoublePendulum {
    /// Kinetic plus potential energy (zero at the pivot's height).
    pub fn energy(&self, z: &[f64]) -> f64 {
        let ([m1, m2], [l1, l2], g) = (self.masses, self.lengths, self.gravity);
        let (i1, i2) = (m1 * l1 * l1 / 12.0, m2 * l2 * l2 / 12.0);
        let (w1, w2) = (z[0], z[1]);
        let kinetic = 0.5 * (l1 * l1 * (m1 / 4.0 + m2) + i1) * w1 * w1
            + 0.5 * (m2 * l2 * l2 / 4.0 + i2) * w2 * w2
            + 0.5 * m2 * l1 * l2 * (z[2] - z[3]).cos() * w1 * w2;
        let potential =
            g * (m1 * l1 / 2.0 * z[2].cos() + m2 * (l1 * z[2].cos() + l2 / 2.0 * z[3].cos()));
        kinetic + potential
    }
}

impl Dynamics for DoublePendulum {
    fn state_dim(&self) -> usize {
        4
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn derivative(&self, z: &[f64], u: &[f64], dz: &mut [f64]) {
        let ([m1, m2], [l1, l2], [b1, b2], g) =
            (self.masses, self.lengths, self.friction, self.gravity);
        let (i1, i2) = (m1 * l1 * l1 / 12.0, m2 * l2 * l2 / 12.0);
        let d = z[2] - z[3];
        let a11 = l1 * l1 * (0.25 * m1 + m2) + i1;
        let a12 = 0.5 * m2 * l1 * l2 * d.cos();
        let a22 = l2 * l2 * 0.25 * m2 + i2;
        let r1 = g * l1 * z[2].sin() * (0.5 * m1 + m2) - 0.5 * m2 * l1 * l2 * z[1] * z[1] * d.sin()
            + u[0]
            - b1 * z[0];
        let r2 = 0.5 * m2 * l2 * (l1 * z[0] * z[0] * d.sin() + g * z[3].sin()) + u[1] - b2 * z[1];
        let det = a11 * a22 - a12 * a12;
        dz[0] = (a22 * r1 - a12 * r2) / det;
        dz[1] = (a11 * r2 - a12 * r1) / det;
        dz[2] = z[0];
        dz[3] = z[1];
    }
}

impl DoublePendulum {
    /// The system of pilco-matlab's scenario (settings_dp.m): dt 0.1 s (20 RK4
    /// substeps), x₀ ~ N([0, 0, π, π], diag(0.1², 0.1², 0.01², 0.01²)) hanging down at
    /// rest (angular velocities std 0.1, angles std 0.01), measurement noise 0.01.
    pub fn pilco_system() -> crate::Result<super::OdeSystem<Self>> {
        super::OdeSystem::pilco(
            Self::default(),
            0.1,
            20,
            vec![0.0, 0.0, std::f64::consts::PI, std::f64::consts::PI],
            &[0.01, 0.01, 1e-4, 1e-4],
            &[0.01; 4],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energy_is_conserved_without_friction_and_torque() {
        let p = DoublePendulum::default();
        let drift =
            crate::env::energy_drift(&p, |z| p.energy(z), &[1.0, -2.0, 2.5, 0.5], 0.1, 30, 200);
        assert!(drift < 1e-7, "{drift}");
    }
}
