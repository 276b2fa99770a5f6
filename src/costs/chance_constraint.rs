//! State chance constraints P(xᵢ violates a bound) ≤ δ as a differentiable penalty on
//! the predicted beliefs (GP-MPC's constraints on the state distribution).

use crate::error::{Error, Result};
use crate::graph::BeliefObjective;
use crate::scalar::{Scalar, normal_cdf};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Which side of the bound violates the constraint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Side {
    /// xᵢ > bound violates.
    Upper,
    /// xᵢ < bound violates.
    Lower,
}

/// The chance constraint P(xᵢ violates `bound`) ≤ δ on the state belief of every step,
/// as the objective term gₜ = w · max(0, pₜ − δ)² with pₜ = Φ((mᵢ − b)/√Sᵢᵢ) for an
/// upper bound (Φ((b − mᵢ)/√Sᵢᵢ) for a lower one): zero while the constraint holds,
/// continuously differentiable everywhere, so L-BFGS can follow it.
///
/// ```
/// use nalgebra::{dmatrix, dvector};
/// use propel::costs::ChanceConstraint;
/// let c = ChanceConstraint::upper(0, 1.0, 0.05, 100.0).unwrap();
/// // m = 1 is on the bound: half the mass violates it.
/// let p: f64 = c.violation_probability(&dvector![1.0, 0.0], &dmatrix![0.1, 0.0; 0.0, 0.1]).unwrap();
/// assert!((p - 0.5).abs() < 1e-15);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChanceConstraint {
    /// The constrained state entry i.
    pub index: usize,
    /// The bound b.
    pub bound: f64,
    /// Which side violates.
    pub side: Side,
    /// The allowed violation probability δ.
    pub delta: f64,
    /// The penalty weight w.
    pub weight: f64,
}

impl ChanceConstraint {
    /// P(xᵢ > `bound`) ≤ `delta`, penalised with `weight`.
    pub fn upper(index: usize, bound: f64, delta: f64, weight: f64) -> Result<Self> {
        Self::new(index, bound, Side::Upper, delta, weight)
    }

    /// P(xᵢ < `bound`) ≤ `delta`, penalised with `weight`.
    pub fn lower(index: usize, bound: f64, delta: f64, weight: f64) -> Result<Self> {
        Self::new(index, bound, Side::Lower, delta, weight)
    }

    fn new(index: usize, bound: f64, side: Side, delta: f64, weight: f64) -> Result<Self> {
        crate::linalg::check_finite("chance constraint", &[bound, delta, weight])?;
        if !(0.0..1.0).contains(&delta) {
            return Err(Error::invalid(
                "delta",
                format!("the allowed violation probability must be in [0, 1), got {delta}"),
            ));
        }
        check_weight(weight)?;
        Ok(ChanceConstraint {
            index,
            bound,
            side,
            delta,
            weight,
        })
    }

    /// P(xᵢ violates the bound) for x ~ N(`m`, `s`) (a step function of the mean when
    /// Sᵢᵢ = 0).
    pub fn violation_probability<T: Scalar>(&self, m: &DVector<T>, s: &DMatrix<T>) -> Result<T> {
        violation_probability(self.index, self.bound, self.side, m, s)
    }
}

/// P(xᵢ lies on the violating side of `bound`) for x ~ N(`m`, `s`), a step function
/// of the mean when Sᵢᵢ = 0.
pub(super) fn violation_probability<T: Scalar>(
    index: usize,
    bound: f64,
    side: Side,
    m: &DVector<T>,
    s: &DMatrix<T>,
) -> Result<T> {
    let margin = violation_margin(index, bound, side, m, s)?;
    let var = s[(index, index)];
    if var.re() <= 0.0 {
        return Ok(T::cst(if margin.re() > 0.0 { 1.0 } else { 0.0 }));
    }
    Ok(normal_cdf(margin / var.sqrt()))
}

/// A penalty weight: finite and not negative.
pub(super) fn check_weight(weight: f64) -> Result<()> {
    if !(weight >= 0.0 && weight.is_finite()) {
        return Err(Error::invalid(
            "weight",
            format!("the penalty weight must be finite and not negative, got {weight}"),
        ));
    }
    Ok(())
}

/// How far the mean mᵢ lies on the violating side of `bound` (negative inside), after
/// checking that the belief N(`m`, `s`) has an entry `index`.
pub(super) fn violation_margin<T: Scalar>(
    index: usize,
    bound: f64,
    side: Side,
    m: &DVector<T>,
    s: &DMatrix<T>,
) -> Result<T> {
    if index >= m.len() || s.nrows() != m.len() || s.ncols() != m.len() {
        return Err(Error::dims(
            format!("state belief of the constraint on x[{index}] (needs > {index})"),
            index + 1,
            m.len(),
        ));
    }
    Ok(match side {
        Side::Upper => m[index] - T::cst(bound),
        Side::Lower => T::cst(bound) - m[index],
    })
}

impl BeliefObjective for ChanceConstraint {
    fn term<T: Scalar>(&self, _t: usize, m: &DVector<T>, s: &DMatrix<T>) -> Result<T> {
        let excess = self.violation_probability(m, s)? - T::cst(self.delta);
        Ok(if excess.re() > 0.0 {
            excess * excess * T::cst(self.weight)
        } else {
            T::zero()
        })
    }
}
