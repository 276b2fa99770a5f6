//! The space of open-loop action sequences a planner searches.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Sequences of `horizon` actions, each of `lower.len()` values within
/// [lower, upper], flattened step by step: index t·A + k is action k at step t.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionBox {
    horizon: usize,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl ActionBox {
    /// A horizon of at least one step and finite bounds with lower < upper for every
    /// action.
    pub fn new(horizon: usize, lower: Vec<f64>, upper: Vec<f64>) -> Result<Self> {
        if horizon == 0 {
            return Err(Error::invalid("action box", "the horizon must be ≥ 1"));
        }
        if lower.is_empty() {
            return Err(Error::invalid("action box", "needs at least one action"));
        }
        if upper.len() != lower.len() {
            return Err(Error::dims(
                "action box upper bounds",
                lower.len(),
                upper.len(),
            ));
        }
        for (k, (l, u)) in lower.iter().zip(&upper).enumerate() {
            if !(l.is_finite() && u.is_finite() && l < u) {
                return Err(Error::invalid(
                    "action box",
                    format!("action {k} needs finite bounds lower < upper, got [{l}, {u}]"),
                ));
            }
        }
        Ok(ActionBox {
            horizon,
            lower,
            upper,
        })
    }

    /// Symmetric bounds ±`max` per action.
    pub fn symmetric(horizon: usize, max: &[f64]) -> Result<Self> {
        ActionBox::new(horizon, max.iter().map(|m| -m).collect(), max.to_vec())
    }

    /// The horizon H.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Actions per step, A.
    pub fn action_dim(&self) -> usize {
        self.lower.len()
    }

    /// H·A, the length of a sequence.
    pub fn len(&self) -> usize {
        self.horizon * self.lower.len()
    }

    /// Never empty (H ≥ 1, A ≥ 1).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The lower bound of entry i of a sequence.
    pub fn lower_at(&self, i: usize) -> f64 {
        self.lower[i % self.lower.len()]
    }

    /// The upper bound of entry i of a sequence.
    pub fn upper_at(&self, i: usize) -> f64 {
        self.upper[i % self.upper.len()]
    }

    /// The middle of the box at entry i.
    pub fn centre_at(&self, i: usize) -> f64 {
        0.5 * (self.lower_at(i) + self.upper_at(i))
    }

    /// The width of the box at entry i.
    pub fn width_at(&self, i: usize) -> f64 {
        self.upper_at(i) - self.lower_at(i)
    }

    /// Entry i clipped into its bounds.
    pub fn clip_at(&self, i: usize, v: f64) -> f64 {
        v.clamp(self.lower_at(i), self.upper_at(i))
    }

    /// The sequence of the box's centres.
    pub fn centre(&self) -> Vec<f64> {
        (0..self.len()).map(|i| self.centre_at(i)).collect()
    }

    /// Checks that `seq` is a sequence of this box (length and finiteness).
    pub fn check(&self, what: &str, seq: &[f64]) -> Result<()> {
        if seq.len() != self.len() {
            return Err(Error::dims(
                format!("{what} (horizon × actions)"),
                self.len(),
                seq.len(),
            ));
        }
        crate::linalg::check_finite(what, seq)
    }

    /// `seq` moved one step earlier: its first step dropped, `fill` appended.
    pub fn shifted(&self, seq: &[f64], fill: impl Fn(usize) -> f64) -> Vec<f64> {
        let a = self.action_dim();
        let mut out: Vec<f64> = seq.iter().skip(a).copied().collect();
        let start = out.len();
        out.extend((start..self.len()).map(fill));
        out
    }
}
