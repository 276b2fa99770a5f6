//! Beliefs: what flows between the nodes of a step.
//!
//! A [`Gaussian`] over all live variables of a step (the joint, as in PILCO's
//! `propagate`) and the [`Moments`] a node returns for a Gaussian input. The append
//! rule [`Gaussian::append`] adds a node's outputs to the joint together with their
//! cross-covariance to every variable already there:
//! Cov[z, y] = Cov[z, x] Σx⁻¹ Cov[x, y], where x is the slice the node read.

mod gaussian;
mod moments;

pub use gaussian::Gaussian;
pub use moments::{Moments, append_adjoint, append_moments};
