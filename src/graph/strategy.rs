//! Propagation strategies.

use crate::propagation::UnscentedParams;
use serde::{Deserialize, Serialize};
use std::fmt;

/// How a node is interpreted on a Gaussian belief.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Strategy {
    /// Exact moment matching: needs [`ExactMoments`](crate::node::ExactMoments).
    Exact,
    /// First-order Taylor expansion at the mean plus the node's predictive variance
    /// there: needs [`Evaluate`](crate::node::Evaluate).
    Linearize,
    /// Sigma points: needs [`Evaluate`](crate::node::Evaluate).
    Unscented(UnscentedParams),
    /// Monte Carlo: the node's Gaussian input is sampled with fixed (common) random
    /// numbers, the node is evaluated on every particle — a GP node by
    /// function-consistent draws conditioned on the particle's own earlier draws over
    /// the horizon (fantasy data) — and its output leaves moment matched. Needs
    /// [`Evaluate`](crate::node::Evaluate); a GP node's parameters must not be marked.
    Particles(ParticleParams),
}

impl Strategy {
    /// The unscented transform with default parameters.
    pub fn unscented() -> Self {
        Strategy::Unscented(UnscentedParams::default())
    }

    /// Particles with the given count and seed.
    pub fn particles(count: usize, seed: u64) -> Self {
        Strategy::Particles(ParticleParams { count, seed })
    }
}

/// Settings of [`Strategy::Particles`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ParticleParams {
    /// Number of particles; more than the node's input dimension.
    pub count: usize,
    /// Seed of the node's common random numbers (mixed with the node's position and
    /// the step, so that nodes and steps draw independent numbers).
    pub seed: u64,
}

impl Default for ParticleParams {
    fn default() -> Self {
        ParticleParams {
            count: 100,
            seed: 0,
        }
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Strategy::Exact => write!(f, "exact"),
            Strategy::Linearize => write!(f, "linearize"),
            Strategy::Unscented(p) => {
                write!(f, "unscented(α={}, β={}, κ={})", p.alpha, p.beta, p.kappa)
            }
            Strategy::Particles(p) => write!(f, "particles(N={}, seed={})", p.count, p.seed),
        }
    }
}
