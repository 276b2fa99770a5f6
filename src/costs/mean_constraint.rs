//! A state constraint on the predicted mean only, as a differentiable penalty (the
//! constraint of GP-MPC-Mean and of the deterministic Zero-Var ablation).

use super::Side;
use super::chance_constraint::{check_weight, violation_margin};
use crate::error::Result;
use crate::graph::BeliefObjective;
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// The constraint mᵢ ≤ b (or mᵢ ≥ b) on the mean of every step's state belief, as the
/// objective term gₜ = w · max(0, mᵢ − b)² (w · max(0, b − mᵢ)² for a lower bound):
/// the predicted variance plays no part, unlike in
/// [`ChanceConstraint`](super::ChanceConstraint).
///
/// ```
/// use nalgebra::{dmatrix, dvector};
/// use propel::costs::MeanConstraint;
/// use propel::graph::BeliefObjective;
/// let c = MeanConstraint::upper(0, 1.0, 10.0).unwrap();
/// let s = dmatrix![4.0, 0.0; 0.0, 4.0];
/// // Inside the bound: no penalty, however wide the belief.
/// assert_eq!(c.term(1, &dvector![0.9, 0.0], &s).unwrap(), 0.0);
/// // 0.5 beyond it: 10 · 0.5².
/// assert!((c.term(1, &dvector![1.5, 0.0], &s).unwrap() - 2.5).abs() < 1e-15);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeanConstraint {
    /// The constrained state entry i.
    pub index: usize,
    /// The bound b.
    pub bound: f64,
    /// Which side violates.
    pub side: Side,
    /// The penalty weight w.
    pub weight: f64,
}

impl MeanConstraint {
    /// mᵢ ≤ `bound`, penalised with `weight`.
    pub fn upper(index: usize, bound: f64, weight: f64) -> Result<Self> {
        Self::new(index, bound, Side::Upper, weight)
    }

    /// mᵢ ≥ `bound`, penalised with `weight`.
    pub fn lower(index: usize, bound: f64, weight: f64) -> Result<Self> {
        Self::new(index, bound, Side::Lower, weight)
    }

    fn new(index: usize, bound: f64, side: Side, weight: f64) -> Result<Self> {
        crate::linalg::check_finite("mean constraint", &[bound, weight])?;
        check_weight(weight)?;
        Ok(MeanConstraint {
            index,
            bound,
            side,
            weight,
        })
    }
}

impl BeliefObjective for MeanConstraint {
    fn term<T: Scalar>(&self, _t: usize, m: &DVector<T>, s: &DMatrix<T>) -> Result<T> {
        let margin = violation_margin(self.index, self.bound, self.side, m, s)?;
        Ok(if margin.re() > 0.0 {
            margin * margin * T::cst(self.weight)
        } else {
            T::zero()
        })
    }
}
