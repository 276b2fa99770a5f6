//! The node interface the engine works with.

use super::Strategy;
use crate::belief::{Gaussian, Moments};
use crate::derivatives::{MomentJacobian, moment_jacobian_at};
use crate::error::{Error, Result};
use crate::node::ExactMoments;

/// A node as the engine sees it: shape, parameters, capabilities, and its moments and
/// local Jacobian under a strategy. Object safe, so that a graph holds nodes of any
/// type; [`ExactNode`] implements it for every [`ExactMoments`] node.
pub trait StepNode: Send + Sync + std::fmt::Debug {
    /// The node's type name.
    fn kind(&self) -> &'static str;
    /// Input dimension.
    fn input_dim(&self) -> usize;
    /// Output dimension.
    fn output_dim(&self) -> usize;
    /// The node's own parameters.
    fn params(&self) -> Vec<f64>;
    /// `Ok` when the node supports `strategy`, otherwise what it lacks.
    fn supports(&self, strategy: Strategy) -> std::result::Result<(), String>;
    /// Moments under `strategy`, at `params` when given (else the node's own).
    fn moments(
        &self,
        strategy: Strategy,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<Moments<f64>>;
    /// Moments and their Jacobian with respect to the input mean and covariance, and to
    /// `params` when given (then evaluated at them).
    fn jacobian(
        &self,
        strategy: Strategy,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<MomentJacobian>;
}

/// Any [`ExactMoments`] node, for the engine. Uses the node's hand-derived input
/// Jacobian where it has one ([`ExactMoments::input_jacobian`]) and dual numbers
/// otherwise.
#[derive(Debug, Clone)]
pub struct ExactNode<N>(pub N);

impl<N> StepNode for ExactNode<N>
where
    N: ExactMoments + Send + Sync + std::fmt::Debug,
{
    fn kind(&self) -> &'static str {
        self.0.name()
    }
    fn input_dim(&self) -> usize {
        self.0.input_dim()
    }
    fn output_dim(&self) -> usize {
        self.0.output_dim()
    }
    fn params(&self) -> Vec<f64> {
        self.0.params()
    }
    fn supports(&self, strategy: Strategy) -> std::result::Result<(), String> {
        match strategy {
            Strategy::Exact => Ok(()),
        }
    }
    fn moments(
        &self,
        strategy: Strategy,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<Moments<f64>> {
        self.supports(strategy)
            .map_err(|missing| unsupported(self.kind(), strategy, missing))?;
        match params {
            None => self.0.propagate(input),
            Some(p) => self.0.moments_with(p, input.mean(), input.cov()),
        }
    }
    fn jacobian(
        &self,
        strategy: Strategy,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<MomentJacobian> {
        self.supports(strategy)
            .map_err(|missing| unsupported(self.kind(), strategy, missing))?;
        if params.is_none()
            && let Some(j) = self.0.input_jacobian(input)
        {
            return j;
        }
        moment_jacobian_at(&self.0, input.mean(), input.cov(), params)
    }
}

fn unsupported(node: &str, strategy: Strategy, missing: String) -> Error {
    Error::UnsupportedStrategy {
        node: node.to_string(),
        requested: strategy.to_string(),
        missing,
    }
}
