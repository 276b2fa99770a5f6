//! Derivatives from dual numbers.
//!
//! [`jacobian`] differentiates any [`VectorFn`] (a function written over
//! [`Scalar`](crate::scalar::Scalar)) in forward mode, eight directions per pass with
//! num-dual's stack-allocated `DualSVec64<8>` (DEPENDENCIES.md: ≈ 1× an f64
//! evaluation per direction at that width; heap duals are 100–300×).
//! [`moment_jacobian`] applies it to a node's exact moments and returns the Jacobians
//! with respect to the input mean, the input covariance and the node's parameters in
//! pilco-matlab's flattened layout. [`MomentAdjoint`] is what the reverse pass asks of
//! a node instead: the vector–Jacobian product of its moments, which a dense
//! [`MomentJacobian`] provides for every node and hand-derived adjoints provide faster.
//! [`PreparedMoments`] splits it for a node whose parameters stay fixed over a rollout:
//! what depends on them alone is computed, and differentiated, once.

mod adjoint;
mod jacobian;
mod moment_jacobian;
mod prepared;

pub use adjoint::{InputAdjoint, MomentAdjoint, adjoint_rel_diff, check_adjoint_shape};
pub use jacobian::{CHUNK, Chunk, VectorFn, jacobian};
pub use moment_jacobian::{
    GaussianMap, MomentJacobian, gaussian_map_jacobian, moment_jacobian, moment_jacobian_at,
    pack_lower, packed_to_full_columns, unpack_lower,
};
pub use prepared::{PreparedMoments, PulledBack, check_intermediates};
