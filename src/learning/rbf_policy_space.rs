//! The squashed RBF policy as a point in parameter space: its layout, pilco-matlab's
//! random initialisation, and the policy acting on an observed state.

use super::Scenario;
use crate::env::System;
use crate::error::{Error, Result};
use crate::graph::PilcoLayout;
use crate::node::Evaluate;
use crate::policies::{RbfPolicy, Squashed};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;

/// θ ↔ the squashed RBF policy of a scenario: N basis functions over the layout's
/// policy inputs, U actions bounded by ±max_u, θ in [`RbfPolicy`]'s order
/// `[vec(log_hyp) ((D+2)×U); vec(centres) (N×D); vec(targets) (N×U)]`.
#[derive(Debug, Clone, PartialEq)]
pub struct RbfPolicySpace {
    /// Basis functions N.
    pub basis: usize,
    /// Which state variables (augmented with sin/cos) the policy reads.
    pub layout: PilcoLayout,
    /// The action bounds (U of them).
    pub max_u: Vec<f64>,
}

impl RbfPolicySpace {
    /// The space of `basis`-function policies for `scenario`.
    pub fn new<D, C>(scenario: &Scenario<D, C>, basis: usize) -> Self {
        RbfPolicySpace {
            basis,
            layout: scenario.layout.clone(),
            max_u: scenario.max_u.clone(),
        }
    }

    /// (N, D, U).
    fn shape(&self) -> (usize, usize, usize) {
        (
            self.basis,
            self.layout.policy_inputs.len(),
            self.max_u.len(),
        )
    }

    /// The length of θ.
    pub fn len(&self) -> usize {
        let (n, d, u) = self.shape();
        (d + 2) * u + n * d + n * u
    }

    /// Whether θ is empty (never for a policy with a basis function).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The policy at θ.
    pub fn policy(&self, theta: &[f64]) -> Result<Squashed<RbfPolicy>> {
        let (n, d, u) = self.shape();
        let (h, c) = ((d + 2) * u, n * d);
        if theta.len() != self.len() {
            return Err(Error::dims("policy parameters", self.len(), theta.len()));
        }
        let rbf = RbfPolicy::new(
            DMatrix::from_column_slice(d + 2, u, &theta[..h]),
            DMatrix::from_column_slice(n, d, &theta[h..h + c]),
            DMatrix::from_column_slice(n, u, &theta[h + c..]),
        )?;
        Squashed::new(rbf, self.max_u.clone())
    }

    /// pilco's initialisation: centres drawn from the policy input's distribution at
    /// x₀ (resets of `system`), targets 0.1·N(0, 1), length-scales 1 (0.7 for sin/cos
    /// inputs).
    pub fn random<S: System, R: Rng + ?Sized>(&self, system: &S, rng: &mut R) -> Result<Vec<f64>> {
        let (n, d, u) = self.shape();
        let layout = &self.layout;
        let d0 = layout.state_dim;
        let mut log_hyp = DMatrix::zeros(d + 2, u);
        for a in 0..u {
            for (k, &i) in layout.policy_inputs.iter().enumerate() {
                log_hyp[(k, a)] = if i >= d0 { 0.7f64.ln() } else { 0.0 };
            }
            log_hyp[(d + 1, a)] = 0.01f64.ln();
        }
        let mut centres = DMatrix::zeros(n, d);
        for r in 0..n {
            let x = layout.select(&system.reset(rng)?, &layout.policy_inputs)?;
            for (k, v) in x.into_iter().enumerate() {
                centres[(r, k)] = v;
            }
        }
        let targets = DMatrix::from_fn(n, u, |_, _| 0.1 * rng.sample::<f64, _>(StandardNormal));
        Ok(log_hyp
            .iter()
            .chain(centres.iter())
            .chain(targets.iter())
            .copied()
            .collect())
    }

    /// The action of `policy` at the observed state `obs`.
    pub fn act(&self, policy: &Squashed<RbfPolicy>, obs: &[f64]) -> Result<Vec<f64>> {
        let x = DVector::from_vec(self.layout.select(obs, &self.layout.policy_inputs)?);
        Ok(policy.evaluate(&x)?.mean.iter().copied().collect())
    }
}
