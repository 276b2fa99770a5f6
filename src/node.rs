//! Nodes and their capabilities.
//!
//! A node is a typed map with a fixed input and output dimension and a flat parameter
//! vector (its order is documented on each node; it follows pilco-matlab wherever
//! pilco-matlab has one). Capabilities are separate traits: [`ExactMoments`] is the
//! one every node of this crate implements so far — the exact E\[y\], Cov\[y\] and
//! Σ⁻¹Cov[x, y] of y = f(x) for a Gaussian x, written once over any
//! [`Scalar`], so that [`moment_jacobian`](crate::derivatives::moment_jacobian) gets
//! every derivative from dual numbers.

use crate::belief::{Gaussian, Moments};
use crate::derivatives::{MomentAdjoint, MomentJacobian, PreparedMoments};
use crate::error::{Error, Result};
use crate::models::fantasy::FunctionSampler;
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use std::sync::Arc;

/// Shape and parameters of a node.
pub trait Node {
    /// A short name for messages (`"Gp"`, `"Trig"`, …).
    fn name(&self) -> &'static str;
    /// Dimension D of the input the node reads.
    fn input_dim(&self) -> usize;
    /// Dimension E of the output it produces.
    fn output_dim(&self) -> usize;
    /// The flat parameter vector (possibly empty).
    fn params(&self) -> Vec<f64>;
}

/// Exact moments under a Gaussian input.
pub trait ExactMoments: Node {
    /// Moments for x ~ N(m, s) with the parameter vector `params` (same layout as
    /// [`Node::params`]), generic over the scalar so that dual numbers differentiate
    /// with respect to the input and the parameters alike.
    fn moments_with<T: Scalar>(
        &self,
        params: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>>;

    /// Moments with the node's own parameters. Nodes with cached state (a GP's
    /// factorised Gram matrix) override this to avoid recomputing it.
    fn moments<T: Scalar>(&self, m: &DVector<T>, s: &DMatrix<T>) -> Result<Moments<T>> {
        let p: Vec<T> = self.params().into_iter().map(T::cst).collect();
        self.moments_with(&p, m, s)
    }

    /// Moments for a validated [`Gaussian`] in f64.
    fn propagate(&self, input: &Gaussian) -> Result<Moments<f64>> {
        self.moments(input.mean(), input.cov())
    }

    /// A hand-derived Jacobian of the moments with respect to the input mean and
    /// covariance at the node's own parameters (`dp` without columns), for nodes that
    /// have one; `None` means "use dual numbers". A property test checks every such
    /// Jacobian against the dual-number one.
    fn input_jacobian(&self, _input: &Gaussian) -> Option<Result<MomentJacobian>> {
        None
    }

    /// Moments and a hand-derived [`MomentAdjoint`] (the vector–Jacobian product with
    /// respect to the input mean, covariance and — when `params` is given — the
    /// parameters, evaluated at them), for nodes that have one; `None` means "use the
    /// dense Jacobian". A property test checks every such adjoint against the
    /// dual-number Jacobian.
    fn moments_with_adjoint(
        &self,
        _params: Option<&[f64]>,
        _input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        None
    }

    /// What depends on `params` alone, computed once for the steps of a rollout that
    /// all use these parameters (an RBF policy's Gram factor and weights β), with the
    /// moments and adjoints read from it, for nodes that have such a part; `None`
    /// means "evaluate every step from the parameters". A property test checks the
    /// prepared moments and adjoints against the per-step ones.
    fn prepare(&self, _params: &[f64]) -> Option<Result<Arc<dyn PreparedMoments>>> {
        None
    }
}

/// Checks that (m, s) and `params` have the sizes `node` expects.
pub fn check_input<N: Node + ?Sized, T: Scalar>(
    node: &N,
    params: Option<&[T]>,
    m: &DVector<T>,
    s: &DMatrix<T>,
) -> Result<()> {
    let d = node.input_dim();
    if m.len() != d {
        return Err(Error::dims(
            format!("{} input mean", node.name()),
            d,
            m.len(),
        ));
    }
    if s.nrows() != d || s.ncols() != d {
        return Err(Error::dims(
            format!("{} input covariance", node.name()),
            d,
            if s.nrows() != d { s.nrows() } else { s.ncols() },
        ));
    }
    if let Some(p) = params {
        let want = node.params().len();
        if p.len() != want {
            return Err(Error::dims(
                format!("{} parameters", node.name()),
                want,
                p.len(),
            ));
        }
    }
    Ok(())
}

/// A node's prediction at a point: its output (the predictive mean for stochastic
/// nodes) and, for stochastic nodes, the predictive variance of each output (outputs
/// independent given the input).
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction<T: Scalar> {
    /// y = f(x), or E[f(x)] for a stochastic node.
    pub mean: DVector<T>,
    /// Var[f_e(x)] per output for a stochastic node; `None` for a deterministic one.
    pub variance: Option<DVector<T>>,
}

impl<T: Scalar> Prediction<T> {
    /// A deterministic output.
    pub fn point(mean: DVector<T>) -> Self {
        Prediction {
            mean,
            variance: None,
        }
    }
}

/// Point evaluation, written once over any scalar: what Linearize, Unscented and
/// Particles need of a node, and all they need (derivatives come from dual numbers).
pub trait Evaluate: Node {
    /// The prediction at `x` with the parameter vector `params`.
    fn evaluate_with<T: Scalar>(&self, params: &[T], x: &DVector<T>) -> Result<Prediction<T>>;

    /// The prediction at `x` with the node's own parameters. Nodes with cached state
    /// (a GP's factorised Gram matrix) override this.
    fn evaluate<T: Scalar>(&self, x: &DVector<T>) -> Result<Prediction<T>> {
        let p: Vec<T> = self.params().into_iter().map(T::cst).collect();
        self.evaluate_with(&p, x)
    }

    /// The predictions at the rows of `xs` (n × input dim) with the node's own
    /// parameters, in f64: the means and, for a stochastic node, the variances, each
    /// n × output dim. One [`evaluate`](Self::evaluate) per row unless the node has a
    /// faster batch form (a network's layers as matrix products), which must give the
    /// same numbers up to rounding.
    fn evaluate_rows(&self, xs: &DMatrix<f64>) -> Result<(DMatrix<f64>, Option<DMatrix<f64>>)> {
        let (n, e) = (xs.nrows(), self.output_dim());
        let mut mean = DMatrix::zeros(n, e);
        let mut variance: Option<DMatrix<f64>> = None;
        for i in 0..n {
            let p = self.evaluate(&xs.row(i).transpose())?;
            mean.row_mut(i).copy_from(&p.mean.transpose());
            if let Some(v) = p.variance {
                variance
                    .get_or_insert_with(|| DMatrix::zeros(n, e))
                    .row_mut(i)
                    .copy_from(&v.transpose());
            }
        }
        Ok((mean, variance))
    }

    /// For stochastic nodes that can draw function-consistent samples (a GP with
    /// fantasy data): a sampler for `particles` particles at the node's own
    /// parameters, its own random choices (an ensemble's member per particle) fixed by
    /// `seed`. `None`: draws at different points are independent given the
    /// predictive mean and variance. Over any scalar, so that draws carry
    /// derivatives with respect to their inputs.
    fn function_sampler<T: Scalar>(
        &self,
        _particles: usize,
        _seed: u64,
    ) -> Option<Result<Box<dyn FunctionSampler<T>>>> {
        None
    }
}

/// Checks the length of a parameter vector against the node's.
pub fn check_params<N: Node + ?Sized, T>(node: &N, params: &[T]) -> Result<()> {
    let want = node.params().len();
    if params.len() != want {
        return Err(Error::dims(
            format!("{} parameters", node.name()),
            want,
            params.len(),
        ));
    }
    Ok(())
}

/// Checks that the rows of `xs` are points of the node's input dimension (what a
/// node's [`Evaluate::evaluate_rows`] checks first).
pub fn check_rows<N: Node + ?Sized>(node: &N, xs: &DMatrix<f64>) -> Result<()> {
    if xs.ncols() != node.input_dim() {
        return Err(Error::dims(
            format!("{} input rows (columns)", node.name()),
            node.input_dim(),
            xs.ncols(),
        ));
    }
    Ok(())
}

/// Checks that `x` is a point of the node's input dimension.
pub fn check_point<N: Node + ?Sized, T: Scalar>(node: &N, x: &DVector<T>) -> Result<()> {
    if x.len() != node.input_dim() {
        return Err(Error::dims(
            format!("{} input point", node.name()),
            node.input_dim(),
            x.len(),
        ));
    }
    Ok(())
}
