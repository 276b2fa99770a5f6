//! Costs with exact expectation, variance and input-output term: [`SaturatingCost`]
//! (pilco's lossSat), [`QuadraticCost`] (lossQuad, with pilco's dS derivatives bug
//! fixed) and [`TrigSaturatingCost`], the scenario costs loss_cp (cart-pole) and
//! loss_pendulum: a saturating cost on the distance of the pendulum tip to its target.
//! [`ChanceConstraint`] is a term of a belief objective instead of a node: a penalty
//! on the probability that a predicted state violates a bound; [`MeanConstraint`] is
//! the same bound on the predicted mean alone; [`ViolationCost`] is the expected cost
//! w · P(violation) of a cost that charges w for every step outside the bound.
//!
//! A cost is a node with one output: `mean[0]` = E\[c\], `cov[(0, 0)]` = Var\[c\],
//! `io` = Σ⁻¹Cov[x, c].
//!
//! ```
//! use nalgebra::{dmatrix, dvector};
//! use propel::costs::SaturatingCost;
//! use propel::node::ExactMoments;
//! let c = SaturatingCost::new(dvector![0.0], dmatrix![1.0]).unwrap();
//! let m = c.moments(&dvector![0.0], &dmatrix![0.0]).unwrap();
//! assert!(m.mean[0].abs() < 1e-15); // at the target with certainty: no cost
//! ```

mod chance_constraint;
mod mean_constraint;
mod quadratic;
mod saturating;
mod trig_saturating;
mod violation_cost;

pub use chance_constraint::{ChanceConstraint, Side};
pub use mean_constraint::MeanConstraint;
pub use quadratic::QuadraticCost;
pub use saturating::SaturatingCost;
pub use trig_saturating::TrigSaturatingCost;
pub use violation_cost::ViolationCost;

use crate::error::{Error, Result};
use crate::linalg::{check_finite, check_symmetric};
use nalgebra::{DMatrix, DVector};

/// Validates a target z and a symmetric weight W of matching size.
fn check_target_weight(name: &str, z: &DVector<f64>, w: &DMatrix<f64>) -> Result<()> {
    if w.nrows() != z.len() || w.ncols() != z.len() {
        return Err(Error::dims(
            format!("{name} weight W (= target length)"),
            z.len(),
            w.nrows(),
        ));
    }
    check_finite(&format!("{name} target"), z.as_slice())?;
    check_finite(&format!("{name} weight"), w.as_slice())?;
    check_symmetric(&format!("{name} weight"), w)
}
