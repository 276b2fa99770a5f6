//! The affine policy u = W x + b (pilco's conlin).

use crate::belief::Moments;
use crate::error::{Error, Result};
use crate::linalg::check_finite;
use crate::node::{
    Evaluate, ExactMoments, Node, Prediction, check_input, check_params, check_point,
};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// u = W x + b with W U×D. Parameters ([`Node::params`]): `[b; vec(W)]` (pilco order).
/// Moments: M = W m + b, S = W s Wᵀ, C = Wᵀ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinearPolicy {
    /// U×D gain.
    pub w: DMatrix<f64>,
    /// Offset, length U.
    pub b: DVector<f64>,
}

impl LinearPolicy {
    /// Validates and builds the policy.
    pub fn new(w: DMatrix<f64>, b: DVector<f64>) -> Result<Self> {
        if w.nrows() != b.len() {
            return Err(Error::dims(
                "LinearPolicy offset (= rows of W)",
                w.nrows(),
                b.len(),
            ));
        }
        check_finite("LinearPolicy W", w.as_slice())?;
        check_finite("LinearPolicy b", b.as_slice())?;
        Ok(LinearPolicy { w, b })
    }
}

impl Node for LinearPolicy {
    fn name(&self) -> &'static str {
        "LinearPolicy"
    }
    fn input_dim(&self) -> usize {
        self.w.ncols()
    }
    fn output_dim(&self) -> usize {
        self.w.nrows()
    }
    fn params(&self) -> Vec<f64> {
        let mut p = self.b.as_slice().to_vec();
        p.extend_from_slice(self.w.as_slice());
        p
    }
}

impl ExactMoments for LinearPolicy {
    fn moments_with<T: Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(p), m, s)?;
        let (u, d) = self.w.shape();
        let b = DVector::from_column_slice(&p[..u]);
        let w = DMatrix::from_column_slice(u, d, &p[u..u + u * d]);
        Ok(crate::transforms::affine_moments(&w, &b, m, s))
    }
}

impl Evaluate for LinearPolicy {
    fn evaluate_with<T: Scalar>(&self, p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        check_params(self, p)?;
        let (u, d) = self.w.shape();
        let b = DVector::from_column_slice(&p[..u]);
        let w = DMatrix::from_column_slice(u, d, &p[u..u + u * d]);
        Ok(Prediction::point(w * x + b))
    }
}
