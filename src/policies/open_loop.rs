//! The open-loop action: u = θ, whatever the state (a step of an action sequence).

use crate::belief::Moments;
use crate::error::{Error, Result};
use crate::linalg::check_finite;
use crate::node::{
    Evaluate, ExactMoments, Node, Prediction, check_input, check_params, check_point,
};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// u = θ: an action that does not depend on the state (it reads the state port only to
/// be placed in the step). Marked per step with
/// [`GraphBuilder::mark_per_step`](crate::graph::GraphBuilder::mark_per_step) it is an
/// open-loop action sequence u₀ … u_{H−1}, the parameterisation of model-predictive
/// control; wrapped in [`Squashed`](super::Squashed) it respects action bounds.
///
/// Parameters ([`Node::params`]): u (length U). Moments: M = u, S = 0, C = 0.
///
/// ```
/// use nalgebra::{dmatrix, dvector};
/// use propel::node::ExactMoments;
/// use propel::policies::OpenLoop;
/// let u = OpenLoop::new(2, dvector![0.5]).unwrap();
/// let m = u.moments(&dvector![1.0, 2.0], &dmatrix![1.0, 0.0; 0.0, 1.0]).unwrap();
/// assert_eq!(m.mean[0], 0.5);
/// assert_eq!(m.cov[(0, 0)], 0.0);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OpenLoop {
    input_dim: usize,
    /// The action u.
    pub u: DVector<f64>,
}

impl OpenLoop {
    /// An action of length U placed after a state port of dimension `input_dim`.
    pub fn new(input_dim: usize, u: DVector<f64>) -> Result<Self> {
        if u.is_empty() {
            return Err(Error::invalid(
                "OpenLoop action",
                "needs at least one entry",
            ));
        }
        check_finite("OpenLoop action", u.as_slice())?;
        Ok(OpenLoop { input_dim, u })
    }
}

impl Node for OpenLoop {
    fn name(&self) -> &'static str {
        "OpenLoop"
    }
    fn input_dim(&self) -> usize {
        self.input_dim
    }
    fn output_dim(&self) -> usize {
        self.u.len()
    }
    fn params(&self) -> Vec<f64> {
        self.u.as_slice().to_vec()
    }
}

impl ExactMoments for OpenLoop {
    fn moments_with<T: Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(p), m, s)?;
        let e = self.u.len();
        Ok(Moments {
            mean: DVector::from_column_slice(p),
            cov: DMatrix::zeros(e, e),
            io: DMatrix::zeros(self.input_dim, e),
        })
    }
}

impl Evaluate for OpenLoop {
    fn evaluate_with<T: Scalar>(&self, p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        check_params(self, p)?;
        Ok(Prediction::point(DVector::from_column_slice(p)))
    }
}
