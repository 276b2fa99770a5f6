//! The box θ lives in, and the map between it and the unit cube the surrogate sees.

use crate::error::{Error, Result};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

/// A box lower_k ≤ θ_k ≤ upper_k. Bayesian optimisation works in the unit cube
/// u = (θ − lower) / (upper − lower), so that one length-scale prior and one set of
/// starting points serve every box.
///
/// ```
/// use propel::bayesopt::ParamBox;
/// let b = ParamBox::new(vec![-1.0, 0.0], vec![1.0, 10.0]).unwrap();
/// assert_eq!(b.to_unit(&[0.0, 2.5]).unwrap(), vec![0.5, 0.25]);
/// assert_eq!(b.from_unit(&[0.5, 0.25]).unwrap(), vec![0.0, 2.5]);
/// assert!(ParamBox::new(vec![1.0], vec![1.0]).is_err()); // an empty side
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamBox {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl ParamBox {
    /// A box with these corners: at least one dimension, finite, lower < upper.
    pub fn new(lower: Vec<f64>, upper: Vec<f64>) -> Result<Self> {
        if lower.is_empty() {
            return Err(Error::invalid("box", "needs at least one dimension"));
        }
        if upper.len() != lower.len() {
            return Err(Error::dims("box upper corner", lower.len(), upper.len()));
        }
        for (k, (&l, &u)) in lower.iter().zip(&upper).enumerate() {
            if !(l.is_finite() && u.is_finite() && l < u) {
                return Err(Error::invalid(
                    "box",
                    format!("side {k} must be finite with lower < upper, got [{l}, {u}]"),
                ));
            }
        }
        Ok(ParamBox { lower, upper })
    }

    /// The symmetric box |θ_k| ≤ half_width_k.
    pub fn symmetric(half_width: &[f64]) -> Result<Self> {
        ParamBox::new(half_width.iter().map(|w| -w).collect(), half_width.to_vec())
    }

    /// Number of parameters.
    pub fn dim(&self) -> usize {
        self.lower.len()
    }

    /// The lower corner.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// The upper corner.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    fn check_len(&self, what: &str, x: &[f64]) -> Result<()> {
        if x.len() != self.dim() {
            return Err(Error::dims(what, self.dim(), x.len()));
        }
        crate::linalg::check_finite(what, x)
    }

    /// θ in unit-cube coordinates (outside [0, 1] where θ is outside the box).
    pub fn to_unit(&self, theta: &[f64]) -> Result<Vec<f64>> {
        self.check_len("parameters in the box", theta)?;
        Ok(theta
            .iter()
            .zip(self.lower.iter().zip(&self.upper))
            .map(|(t, (l, u))| (t - l) / (u - l))
            .collect())
    }

    /// The point of the box at unit-cube coordinates `unit`.
    pub fn from_unit(&self, unit: &[f64]) -> Result<Vec<f64>> {
        self.check_len("unit-cube coordinates", unit)?;
        Ok(unit
            .iter()
            .zip(self.lower.iter().zip(&self.upper))
            .map(|(x, (l, u))| l + x * (u - l))
            .collect())
    }

    /// A uniformly random point of the unit cube of this box's dimension.
    pub fn random_unit<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        (0..self.dim()).map(|_| rng.random::<f64>()).collect()
    }
}
