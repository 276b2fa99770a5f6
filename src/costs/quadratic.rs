//! The quadratic cost c(x) = (x − z)ᵀ W (x − z) (pilco's lossQuad).

use crate::belief::Moments;
use crate::error::Result;
use crate::node::{Evaluate, ExactMoments, Node, Prediction, check_input, check_point};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// c(x) = (x − z)ᵀ W (x − z) with W symmetric; under x ~ N(m, s):
/// E\[c\] = tr(Ws) + (m − z)ᵀW(m − z), Var\[c\] = 2 tr(WsWs) + 4 (m − z)ᵀ WsW (m − z),
/// Σ⁻¹Cov[x, c] = 2W(m − z). Derivatives come from dual numbers, so they do not share
/// pilco-matlab's bug in dS/dm and dS/ds (see the conformance README, §5.7).
/// No parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuadraticCost {
    /// Target z.
    pub target: DVector<f64>,
    /// Symmetric weight W.
    pub weight: DMatrix<f64>,
}

impl QuadraticCost {
    /// Validates sizes, finiteness and symmetry of W.
    pub fn new(target: DVector<f64>, weight: DMatrix<f64>) -> Result<Self> {
        super::check_target_weight("QuadraticCost", &target, &weight)?;
        Ok(QuadraticCost { target, weight })
    }
}

impl Node for QuadraticCost {
    fn name(&self) -> &'static str {
        "QuadraticCost"
    }
    fn input_dim(&self) -> usize {
        self.target.len()
    }
    fn output_dim(&self) -> usize {
        1
    }
    fn params(&self) -> Vec<f64> {
        Vec::new()
    }
}

impl ExactMoments for QuadraticCost {
    fn moments_with<T: Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(p), m, s)?;
        let w = self.weight.map(T::cst);
        let r = m - self.target.map(T::cst);
        let ws = &w * s;
        let wr = &w * &r;
        let mean = ws.trace() + r.dot(&wr);
        let var = (&ws * &ws).trace() * T::cst(2.0) + wr.dot(&(s * &wr)) * T::cst(4.0);
        Ok(Moments {
            mean: DVector::from_element(1, mean),
            cov: DMatrix::from_element(1, 1, var),
            io: DMatrix::from_column_slice(r.len(), 1, (wr * T::cst(2.0)).as_slice()),
        })
    }
}

impl Evaluate for QuadraticCost {
    fn evaluate_with<T: Scalar>(&self, _p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        let r = x - self.target.map(T::cst);
        Ok(Prediction::point(DVector::from_element(
            1,
            r.dot(&(self.weight.map(T::cst) * &r)),
        )))
    }
}
