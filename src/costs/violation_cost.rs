//! The expected cost of leaving a state bound: a cost of w for every step outside it,
//! in expectation w · P(violation) (PILCO's form of a state constraint: a penalty in
//! its cost, traded off against the task cost).

use super::Side;
use super::chance_constraint::{check_weight, violation_probability};
use crate::error::Result;
use crate::graph::BeliefObjective;
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// The objective term gₜ = w · P(xᵢ violates `bound`) of every step's state belief:
/// the expectation of a cost w · 1\[xᵢ violates\]. Unlike a
/// [`ChanceConstraint`](super::ChanceConstraint) it allows no probability for free,
/// and it grows linearly, so it never outweighs the task cost by more than w a step.
///
/// ```
/// use nalgebra::{dmatrix, dvector};
/// use propel::costs::ViolationCost;
/// use propel::graph::BeliefObjective;
/// let c = ViolationCost::upper(0, 1.0, 2.0).unwrap();
/// // The mean on the bound: half the mass outside, 2 · 0.5.
/// let g: f64 = c.term(1, &dvector![1.0, 0.0], &dmatrix![0.1, 0.0; 0.0, 0.1]).unwrap();
/// assert!((g - 1.0).abs() < 1e-15);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViolationCost {
    /// The constrained state entry i.
    pub index: usize,
    /// The bound b.
    pub bound: f64,
    /// Which side violates.
    pub side: Side,
    /// The cost w of a step outside.
    pub weight: f64,
}

impl ViolationCost {
    /// w for a step with xᵢ > `bound`.
    pub fn upper(index: usize, bound: f64, weight: f64) -> Result<Self> {
        Self::new(index, bound, Side::Upper, weight)
    }

    /// w for a step with xᵢ < `bound`.
    pub fn lower(index: usize, bound: f64, weight: f64) -> Result<Self> {
        Self::new(index, bound, Side::Lower, weight)
    }

    fn new(index: usize, bound: f64, side: Side, weight: f64) -> Result<Self> {
        crate::linalg::check_finite("violation cost", &[bound, weight])?;
        check_weight(weight)?;
        Ok(ViolationCost {
            index,
            bound,
            side,
            weight,
        })
    }
}

impl BeliefObjective for ViolationCost {
    fn term<T: Scalar>(&self, _t: usize, m: &DVector<T>, s: &DMatrix<T>) -> Result<T> {
        Ok(violation_probability(self.index, self.bound, self.side, m, s)? * T::cst(self.weight))
    }
}
