//! Strategies that approximate a node's output moments from point evaluations
//! ([`Evaluate`](crate::node::Evaluate)): [`linearize`] (first-order Taylor at the mean
//! plus the node's predictive variance there) and [`unscented`] (sigma points). Exact
//! moment matching is the nodes' own [`ExactMoments`](crate::node::ExactMoments).
//!
//! Every strategy returns the same [`Moments`](crate::belief::Moments) (mean,
//! covariance, Σ⁻¹Cov[x, y]) and local Jacobian, so the engine chains them alike.

pub mod linearize;
pub mod unscented;

pub use linearize::{linearized_jacobian, linearized_moments};
pub use unscented::{UnscentedParams, unscented_jacobian, unscented_moments};
