//! A bound on one state entry (the cart's track, |x| ≤ x_max) and the penalties a
//! planner sees it through: chance constraints on the predicted marginals (GP-MPC-Var),
//! constraints on the predicted means (GP-MPC-Mean, Zero-Var) or the expected cost of
//! a step outside (PILCO).
//!
//! ```
//! use propel::learning::{BoundPenalty, StateBound};
//! let track = BoundPenalty::new(StateBound { index: 0, bound: 0.75 });
//! assert_eq!(track.bound.violation(&[0.8, 0.0, 0.0, 0.0]).unwrap(), 0.8 - 0.75);
//! // Both sides of the track as chance constraints P(x violates) ≤ δ.
//! let constraints = track.chance().unwrap();
//! # Ok::<(), propel::Error>(())
//! ```

use crate::costs::{ChanceConstraint, MeanConstraint, ViolationCost};
use crate::error::{Error, Result};
use crate::graph::BeliefObjective;
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A state bound |xᵢ| ≤ b (the cart's track).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StateBound {
    /// The bounded state entry i.
    pub index: usize,
    /// The bound b ≥ 0.
    pub bound: f64,
}

impl StateBound {
    /// How far the real state `x` lies outside the bound (0 inside).
    pub fn violation(&self, x: &[f64]) -> Result<f64> {
        let v = x.get(self.index).ok_or_else(|| {
            Error::dims(
                format!("state of the bound on x[{}]", self.index),
                self.index + 1,
                x.len(),
            )
        })?;
        Ok((v.abs() - self.bound).max(0.0))
    }

    /// The expected cost w · P(violation) of every step for both sides of the bound,
    /// w = `cost`: a cost of the task rather than a constraint (no probability is
    /// allowed for free, and it never outweighs the task by more than w a step).
    pub fn expected_cost(&self, cost: f64) -> Result<StateConstraints> {
        let (i, b) = (self.index, self.checked()?);
        Ok(StateConstraints::Expected(vec![
            ViolationCost::upper(i, b, cost)?,
            ViolationCost::lower(i, -b, cost)?,
        ]))
    }

    /// The bound itself, checked: a finite b ≥ 0.
    fn checked(&self) -> Result<f64> {
        let b = self.bound;
        if !(b >= 0.0 && b.is_finite()) {
            return Err(Error::invalid(
                "state bound",
                format!("|x[{}]| ≤ b needs a finite b ≥ 0, got {b}", self.index),
            ));
        }
        Ok(b)
    }
}

/// A state bound with the settings of its penalty.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoundPenalty {
    /// The bound.
    pub bound: StateBound,
    /// The allowed violation probability δ of the chance constraints.
    pub delta: f64,
    /// The penalty weight: on the squared excess probability (chance constraints) or
    /// on the squared distance beyond the bound in state units (mean constraints).
    pub weight: f64,
}

impl BoundPenalty {
    /// `bound` with δ = 0.05 and weight 100: a plan that puts 10 % of the mass over
    /// the track at one step pays 0.25, a quarter of a step at the saturating cost's
    /// maximum.
    pub fn new(bound: StateBound) -> Self {
        BoundPenalty {
            bound,
            delta: 0.05,
            weight: 100.0,
        }
    }

    /// Both sides of the bound as chance constraints on every predicted marginal.
    pub fn chance(&self) -> Result<StateConstraints> {
        let (i, b) = (self.bound.index, self.bound.checked()?);
        Ok(StateConstraints::Chance(vec![
            ChanceConstraint::upper(i, b, self.delta, self.weight)?,
            ChanceConstraint::lower(i, -b, self.delta, self.weight)?,
        ]))
    }

    /// Both sides of the bound as constraints on every predicted mean.
    pub fn mean(&self) -> Result<StateConstraints> {
        let (i, b) = (self.bound.index, self.bound.checked()?);
        Ok(StateConstraints::Mean(vec![
            MeanConstraint::upper(i, b, self.weight)?,
            MeanConstraint::lower(i, -b, self.weight)?,
        ]))
    }
}

/// State constraints as one belief objective.
#[derive(Debug, Clone, PartialEq)]
pub enum StateConstraints {
    /// No bound.
    None,
    /// Chance constraints on the predicted marginals.
    Chance(Vec<ChanceConstraint>),
    /// Constraints on the predicted means.
    Mean(Vec<MeanConstraint>),
    /// Expected costs of the steps outside.
    Expected(Vec<ViolationCost>),
}

impl BeliefObjective for StateConstraints {
    fn term<T: Scalar>(&self, t: usize, m: &DVector<T>, s: &DMatrix<T>) -> Result<T> {
        match self {
            StateConstraints::None => Ok(T::zero()),
            StateConstraints::Chance(c) => c.term(t, m, s),
            StateConstraints::Mean(c) => c.term(t, m, s),
            StateConstraints::Expected(c) => c.term(t, m, s),
        }
    }
}
