//! Moments at parameters that stay fixed over a whole rollout, with what depends on
//! the parameters alone computed once.
//!
//! A feedback policy's parameters θ are the same in every step of a rollout, and much
//! of its moments depends on θ alone: an RBF policy's Gram factor and weights
//! β = (K + σ_n²I)⁻¹y cost O(N³) and do not depend on the state. A node that can
//! *prepare* computes them once per rollout
//! ([`ExactMoments::prepare`](crate::node::ExactMoments::prepare)); every step then
//! reads them.
//!
//! Its gradient splits the same way. Each step's adjoint stops at the prepared
//! intermediates z(θ) (for the RBF policy: the length-scales, the centres and β):
//! z̄ₜ. The reverse pass sums them over the steps, and [`PreparedMoments::pullback`]
//! maps the sum to θ̄ = (∂z/∂θ)ᵀ Σₜ z̄ₜ once — the chain rule read from the other end,
//! exact because the pullback is linear. [`PulledBack`] is the per-step form (pull
//! back every step's z̄ₜ at once), for callers that evaluate one step alone; a
//! property test checks it against the dual-number Jacobian.

use super::{InputAdjoint, MomentAdjoint};
use crate::belief::{Gaussian, Moments};
use crate::error::{Error, Result};
use nalgebra::DVector;
use std::sync::Arc;

/// A node's moments at prepared parameters
/// ([`ExactMoments::prepare`](crate::node::ExactMoments::prepare)).
pub trait PreparedMoments: Send + Sync + std::fmt::Debug {
    /// The moments at `input`.
    fn moments(&self, input: &Gaussian) -> Result<Moments<f64>>;
    /// The moments and their adjoint at `input`; the adjoint's parameter part is with
    /// respect to the prepared intermediates
    /// ([`intermediate_len`](Self::intermediate_len) entries).
    fn adjoint(&self, input: &Gaussian) -> Result<Box<dyn MomentAdjoint>>;
    /// The number of intermediates z the steps' adjoints are taken with respect to.
    fn intermediate_len(&self) -> usize;
    /// θ̄ = (∂z/∂θ)ᵀ z̄ for the intermediates' adjoint `z_bar` (summed over the steps
    /// that used this preparation).
    fn pullback(&self, z_bar: &DVector<f64>) -> Result<DVector<f64>>;
}

/// One step's adjoint of a prepared node with its parameter part pulled back to θ on
/// every product: what [`MomentAdjoint`] callers that see one step get.
#[derive(Debug)]
pub struct PulledBack {
    prepared: Arc<dyn PreparedMoments>,
    inner: Box<dyn MomentAdjoint>,
}

impl PulledBack {
    /// The adjoint of `prepared` at `input`.
    pub fn new(prepared: Arc<dyn PreparedMoments>, input: &Gaussian) -> Result<Self> {
        let inner = prepared.adjoint(input)?;
        Ok(PulledBack { prepared, inner })
    }
}

impl MomentAdjoint for PulledBack {
    fn moments(&self) -> &Moments<f64> {
        self.inner.moments()
    }

    fn vjp(&self, bar: &Moments<f64>) -> Result<InputAdjoint> {
        let adj = self.inner.vjp(bar)?;
        check_intermediates(self.prepared.as_ref(), &adj.params)?;
        Ok(InputAdjoint {
            params: self.prepared.pullback(&adj.params)?,
            ..adj
        })
    }
}

/// Checks that an adjoint's parameter part has `prepared`'s intermediates' length.
pub fn check_intermediates(prepared: &dyn PreparedMoments, z_bar: &DVector<f64>) -> Result<()> {
    if z_bar.len() != prepared.intermediate_len() {
        return Err(Error::dims(
            "adjoint of the prepared intermediates",
            prepared.intermediate_len(),
            z_bar.len(),
        ));
    }
    Ok(())
}
