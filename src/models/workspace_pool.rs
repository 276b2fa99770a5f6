//! Scratch memory that a model keeps between calls made through `&self`.
//!
//! A plan evaluates its nodes through shared references, possibly from several
//! threads at once (parallel restarts, candidate evaluation). A model with a fast
//! moment-matching path keeps a small pool of [`MomentWorkspace`]s: each call takes
//! one (or makes one the first time), uses it and puts it back, so that after the
//! first step no call allocates its scratch again, and concurrent calls never share
//! one.

use super::fast_moments::MomentWorkspace;
use crate::derivatives::{MomentAdjoint, MomentJacobian};
use crate::error::Result;
use std::sync::Mutex;

/// A pool of [`MomentWorkspace`]s owned by one model. Cloning a model gives the
/// clone an empty pool of its own.
#[derive(Debug, Default)]
pub(crate) struct WorkspacePool(Mutex<Vec<MomentWorkspace>>);

impl Clone for WorkspacePool {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl WorkspacePool {
    /// Runs `f` with a workspace from the pool (a new one when all are in use) and
    /// returns the workspace to the pool afterwards.
    pub(crate) fn with<R>(&self, f: impl FnOnce(&mut MomentWorkspace) -> R) -> R {
        // A poisoned lock (a panic elsewhere while it was held) only costs reuse.
        let mut ws = self
            .0
            .lock()
            .ok()
            .and_then(|mut pool| pool.pop())
            .unwrap_or_default();
        let out = f(&mut ws);
        if let Ok(mut pool) = self.0.lock() {
            pool.push(ws);
        }
        out
    }

    /// The adjoint of a model with a fast path
    /// ([`ExactMoments::moments_with_adjoint`](crate::node::ExactMoments::moments_with_adjoint)):
    /// without parameter derivatives, its hand-derived Jacobian with respect to the
    /// input mean and covariance (one pass over the n×n exponentials, about 1.5× the
    /// moments alone), whose transpose products are the adjoint; with parameters,
    /// none (the plan falls back to dual numbers).
    pub(crate) fn input_adjoint(
        &self,
        params: Option<&[f64]>,
        jacobian: impl FnOnce(&mut MomentWorkspace) -> Result<MomentJacobian>,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        if params.is_some() {
            return None;
        }
        Some(
            self.with(jacobian)
                .map(|j| Box::new(j) as Box<dyn MomentAdjoint>),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    #[test]
    fn workspaces_are_reused_and_never_shared() {
        let pool = WorkspacePool::default();
        pool.with(|_| ());
        pool.with(|_| ());
        assert_eq!(pool.0.lock().map(|p| p.len()).unwrap_or(0), 1);
        // Concurrent users each get their own workspace; all come back.
        (0..64).into_par_iter().for_each(|_| pool.with(|_| ()));
        let kept = pool.0.lock().map(|p| p.len()).unwrap_or(0);
        assert!((1..=rayon::current_num_threads().max(1) + 1).contains(&kept));
        assert_eq!(pool.clone().0.lock().map(|p| p.len()).unwrap_or(9), 0);
    }
}
