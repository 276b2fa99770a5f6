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
}

impl Strategy {
    /// The unscented transform with default parameters.
    pub fn unscented() -> Self {
        Strategy::Unscented(UnscentedParams::default())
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
        }
    }
}
