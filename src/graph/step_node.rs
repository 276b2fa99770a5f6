//! The node interface the engine works with, and its implementations for nodes with
//! exact moments, point evaluation, or both.

use super::Strategy;
use crate::belief::{Gaussian, Moments};
use crate::derivatives::{
    Chunk, MomentAdjoint, MomentJacobian, PreparedMoments, moment_jacobian_at,
};
use crate::error::{Error, Result};
use crate::models::fantasy::FunctionSampler;
use crate::node::{Evaluate, ExactMoments};
use crate::propagation::{
    linearized_jacobian, linearized_moments, unscented_jacobian, unscented_moments,
};
use crate::scalar::Scalar;
use nalgebra::DMatrix;
use std::sync::Arc;

/// A node as the engine sees it: shape, parameters, capabilities, and its moments and
/// local Jacobian under a strategy. Object safe, so that a graph holds nodes of any
/// type. [`ExactNode`] wraps nodes with exact moments only, [`PointNode`] nodes with
/// point evaluation only (a user's own function), [`FullNode`] nodes with both.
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
    /// Moments and their [`MomentAdjoint`] (the vector–Jacobian product the reverse
    /// pass applies) with respect to the input mean and covariance, and to `params`
    /// when given (then evaluated at them): the node's hand-derived adjoint where it
    /// has one, the dense dual-number Jacobian otherwise.
    fn adjoint(
        &self,
        strategy: Strategy,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<Box<dyn MomentAdjoint>> {
        Ok(Box::new(self.jacobian(strategy, params, input)?))
    }
    /// What depends on `params` alone under `strategy`, computed once for every step
    /// of a rollout that uses them ([`ExactMoments::prepare`]); `None` when the node
    /// has nothing to prepare (then every step evaluates from the parameters).
    fn prepare(
        &self,
        _strategy: Strategy,
        _params: &[f64],
    ) -> Option<Result<Arc<dyn PreparedMoments>>> {
        None
    }
    /// Point predictions for the rows of `xs` (N×D): means (N×E) and, for stochastic
    /// nodes, predictive variances (N×E). Needs point evaluation.
    fn evaluate_batch(&self, params: Option<&[f64]>, xs: &DMatrix<f64>) -> Result<Batch<f64>>;
    /// [`evaluate_batch`](Self::evaluate_batch) on dual numbers (one forward pass of
    /// [`CHUNK`](crate::derivatives::CHUNK) directions).
    fn evaluate_batch_dual(
        &self,
        params: Option<&[Chunk]>,
        xs: &DMatrix<Chunk>,
    ) -> Result<Batch<Chunk>>;
    /// A function-consistent sampler for `particles` particles, for stochastic nodes
    /// that have one (at the node's own parameters); `seed` fixes any random choices
    /// the sampler makes itself (an ensemble's members per particle).
    fn sampler(&self, particles: usize, seed: u64)
    -> Option<Result<Box<dyn FunctionSampler<f64>>>>;
    /// [`sampler`](Self::sampler) on dual numbers.
    fn sampler_dual(
        &self,
        particles: usize,
        seed: u64,
    ) -> Option<Result<Box<dyn FunctionSampler<Chunk>>>>;
}

/// Means (N×E) and, for stochastic nodes, variances (N×E) of a batch of predictions.
pub type Batch<T> = (DMatrix<T>, Option<DMatrix<T>>);

fn batch<N: Evaluate, T: Scalar>(n: &N, params: Option<&[T]>, xs: &DMatrix<T>) -> Result<Batch<T>> {
    let e = n.output_dim();
    let mut mean = DMatrix::zeros(xs.nrows(), e);
    let mut var: Option<DMatrix<T>> = None;
    for r in 0..xs.nrows() {
        let x = xs.row(r).transpose();
        let p = match params {
            Some(p) => n.evaluate_with(p, &x)?,
            None => n.evaluate(&x)?,
        };
        mean.row_mut(r).copy_from(&p.mean.transpose());
        if let Some(v) = p.variance {
            var.get_or_insert_with(|| DMatrix::zeros(xs.nrows(), e))
                .row_mut(r)
                .copy_from(&v.transpose());
        }
    }
    Ok((mean, var))
}

const NO_EXACT: &str = "no exact moments (the node does not implement ExactMoments)";
const NO_POINT: &str = "no point evaluation (the node does not implement Evaluate)";

/// Particle nodes keep sampler state over the horizon: the plan propagates them.
fn plan_only() -> Error {
    Error::invalid(
        "strategy",
        "particles are propagated by a compiled plan (they keep fantasy state over the horizon)",
    )
}

fn unsupported(node: &str, strategy: Strategy, missing: &str) -> Error {
    Error::UnsupportedStrategy {
        node: node.to_string(),
        requested: strategy.to_string(),
        missing: missing.to_string(),
    }
}

fn exact_moments<N: ExactMoments>(
    n: &N,
    params: Option<&[f64]>,
    input: &Gaussian,
) -> Result<Moments<f64>> {
    match params {
        None => n.propagate(input),
        Some(p) => n.moments_with(p, input.mean(), input.cov()),
    }
}

fn exact_jacobian<N: ExactMoments + Sync>(
    n: &N,
    params: Option<&[f64]>,
    input: &Gaussian,
) -> Result<MomentJacobian> {
    if params.is_none()
        && let Some(j) = n.input_jacobian(input)
    {
        return j;
    }
    moment_jacobian_at(n, input.mean(), input.cov(), params)
}

fn exact_adjoint<N: ExactMoments + Sync>(
    n: &N,
    params: Option<&[f64]>,
    input: &Gaussian,
) -> Result<Box<dyn MomentAdjoint>> {
    match n.moments_with_adjoint(params, input) {
        Some(a) => a,
        None => Ok(Box::new(exact_jacobian(n, params, input)?)),
    }
}

fn point_moments<N: Evaluate + Sync>(
    n: &N,
    strategy: Strategy,
    params: Option<&[f64]>,
    input: &Gaussian,
) -> Result<Moments<f64>> {
    match strategy {
        Strategy::Linearize => linearized_moments(n, params, input.mean(), input.cov()),
        Strategy::Unscented(up) => unscented_moments(n, params, input.mean(), input.cov(), &up),
        Strategy::Exact => Err(unsupported(n.name(), strategy, NO_EXACT)),
        Strategy::Particles(_) => Err(plan_only()),
    }
}

fn point_jacobian<N: Evaluate + Sync>(
    n: &N,
    strategy: Strategy,
    params: Option<&[f64]>,
    input: &Gaussian,
) -> Result<MomentJacobian> {
    match strategy {
        Strategy::Linearize => linearized_jacobian(n, params, input.mean(), input.cov()),
        Strategy::Unscented(up) => unscented_jacobian(n, params, input.mean(), input.cov(), &up),
        Strategy::Exact => Err(unsupported(n.name(), strategy, NO_EXACT)),
        Strategy::Particles(_) => Err(plan_only()),
    }
}

macro_rules! shape_methods {
    () => {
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
    };
}

/// A node with exact moments prepares under [`Strategy::Exact`] (the other strategies
/// evaluate the node at points, every step).
macro_rules! exact_prepare {
    () => {
        fn prepare(
            &self,
            strategy: Strategy,
            params: &[f64],
        ) -> Option<Result<Arc<dyn PreparedMoments>>> {
            match strategy {
                Strategy::Exact => self.0.prepare(params),
                _ => None,
            }
        }
    };
}

/// Batch evaluation and samplers of nodes with point evaluation.
macro_rules! point_methods {
    () => {
        fn evaluate_batch(&self, params: Option<&[f64]>, xs: &DMatrix<f64>) -> Result<Batch<f64>> {
            match params {
                // The node's own batch form where it has one (matrix products).
                None => self.0.evaluate_rows(xs),
                Some(_) => batch(&self.0, params, xs),
            }
        }
        fn evaluate_batch_dual(
            &self,
            params: Option<&[Chunk]>,
            xs: &DMatrix<Chunk>,
        ) -> Result<Batch<Chunk>> {
            batch(&self.0, params, xs)
        }
        fn sampler(
            &self,
            particles: usize,
            seed: u64,
        ) -> Option<Result<Box<dyn FunctionSampler<f64>>>> {
            self.0.function_sampler(particles, seed)
        }
        fn sampler_dual(
            &self,
            particles: usize,
            seed: u64,
        ) -> Option<Result<Box<dyn FunctionSampler<Chunk>>>> {
            self.0.function_sampler(particles, seed)
        }
    };
}

/// A node with exact moments only. Uses the node's hand-derived input Jacobian where
/// it has one ([`ExactMoments::input_jacobian`]) and dual numbers otherwise.
#[derive(Debug, Clone)]
pub struct ExactNode<N>(pub N);

impl<N: ExactMoments + Send + Sync + std::fmt::Debug> StepNode for ExactNode<N> {
    shape_methods!();
    fn supports(&self, strategy: Strategy) -> std::result::Result<(), String> {
        match strategy {
            Strategy::Exact => Ok(()),
            _ => Err(NO_POINT.into()),
        }
    }
    fn moments(
        &self,
        strategy: Strategy,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<Moments<f64>> {
        self.supports(strategy)
            .map_err(|m| unsupported(self.kind(), strategy, &m))?;
        exact_moments(&self.0, params, input)
    }
    fn jacobian(
        &self,
        strategy: Strategy,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<MomentJacobian> {
        self.supports(strategy)
            .map_err(|m| unsupported(self.kind(), strategy, &m))?;
        exact_jacobian(&self.0, params, input)
    }
    fn adjoint(
        &self,
        strategy: Strategy,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<Box<dyn MomentAdjoint>> {
        self.supports(strategy)
            .map_err(|m| unsupported(self.kind(), strategy, &m))?;
        exact_adjoint(&self.0, params, input)
    }
    exact_prepare!();
    fn evaluate_batch(&self, _params: Option<&[f64]>, _xs: &DMatrix<f64>) -> Result<Batch<f64>> {
        Err(unsupported(
            self.kind(),
            Strategy::particles(0, 0),
            NO_POINT,
        ))
    }
    fn evaluate_batch_dual(
        &self,
        _params: Option<&[Chunk]>,
        _xs: &DMatrix<Chunk>,
    ) -> Result<Batch<Chunk>> {
        Err(unsupported(
            self.kind(),
            Strategy::particles(0, 0),
            NO_POINT,
        ))
    }
    fn sampler(
        &self,
        _particles: usize,
        _seed: u64,
    ) -> Option<Result<Box<dyn FunctionSampler<f64>>>> {
        None
    }
    fn sampler_dual(
        &self,
        _particles: usize,
        _seed: u64,
    ) -> Option<Result<Box<dyn FunctionSampler<Chunk>>>> {
        None
    }
}

/// A node written only as a point function ([`Evaluate`]): Linearize and Unscented,
/// with derivatives, come for free.
#[derive(Debug, Clone)]
pub struct PointNode<N>(pub N);

impl<N: Evaluate + Send + Sync + std::fmt::Debug> StepNode for PointNode<N> {
    shape_methods!();
    fn supports(&self, strategy: Strategy) -> std::result::Result<(), String> {
        match strategy {
            Strategy::Exact => Err(NO_EXACT.into()),
            _ => Ok(()),
        }
    }
    fn moments(
        &self,
        strategy: Strategy,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<Moments<f64>> {
        point_moments(&self.0, strategy, params, input)
    }
    fn jacobian(
        &self,
        strategy: Strategy,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<MomentJacobian> {
        point_jacobian(&self.0, strategy, params, input)
    }
    point_methods!();
}

/// A node with exact moments and point evaluation: every strategy.
#[derive(Debug, Clone)]
pub struct FullNode<N>(pub N);

impl<N: ExactMoments + Evaluate + Send + Sync + std::fmt::Debug> StepNode for FullNode<N> {
    shape_methods!();
    fn supports(&self, _strategy: Strategy) -> std::result::Result<(), String> {
        Ok(())
    }
    fn moments(
        &self,
        strategy: Strategy,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<Moments<f64>> {
        match strategy {
            Strategy::Exact => exact_moments(&self.0, params, input),
            _ => point_moments(&self.0, strategy, params, input),
        }
    }
    fn jacobian(
        &self,
        strategy: Strategy,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<MomentJacobian> {
        match strategy {
            Strategy::Exact => exact_jacobian(&self.0, params, input),
            _ => point_jacobian(&self.0, strategy, params, input),
        }
    }
    fn adjoint(
        &self,
        strategy: Strategy,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<Box<dyn MomentAdjoint>> {
        match strategy {
            Strategy::Exact => exact_adjoint(&self.0, params, input),
            _ => Ok(Box::new(point_jacobian(&self.0, strategy, params, input)?)),
        }
    }
    exact_prepare!();
    point_methods!();
}
