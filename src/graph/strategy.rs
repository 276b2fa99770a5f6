//! Propagation strategies.

use serde::{Deserialize, Serialize};
use std::fmt;

/// How a node is interpreted on a Gaussian belief.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Strategy {
    /// Exact moment matching: needs [`ExactMoments`](crate::node::ExactMoments).
    Exact,
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Strategy::Exact => write!(f, "exact"),
        }
    }
}
