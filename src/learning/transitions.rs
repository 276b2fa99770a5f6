//! The data an algorithm learns its dynamics model from: observed transitions.

use crate::error::{Error, Result};
use crate::graph::PilcoLayout;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Observed transitions (x, u, x'), measurement noise included.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Transitions {
    /// States xₜ.
    pub states: Vec<Vec<f64>>,
    /// Actions uₜ.
    pub actions: Vec<Vec<f64>>,
    /// Successor states xₜ₊₁.
    pub next: Vec<Vec<f64>>,
}

impl Transitions {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Records one transition.
    pub fn push(&mut self, x: Vec<f64>, u: Vec<f64>, next: Vec<f64>) {
        self.states.push(x);
        self.actions.push(u);
        self.next.push(next);
    }

    /// Appends all of `other`'s transitions.
    pub fn append(&mut self, other: Transitions) {
        self.states.extend(other.states);
        self.actions.extend(other.actions);
        self.next.extend(other.next);
    }

    /// GP training data in `layout`'s convention
    /// ([`PilcoLayout::model_data`]): inputs [augmented state; action], targets the
    /// state differences.
    pub fn model_data(&self, layout: &PilcoLayout) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
        layout.model_data(
            &matrix("transition states", &self.states)?,
            &matrix("transition actions", &self.actions)?,
            &matrix("transition successor states", &self.next)?,
        )
    }
}

/// The rows as a matrix; an error naming the first row whose length differs from the
/// first row's (a hand-edited or corrupted checkpoint).
fn matrix(what: &str, rows: &[Vec<f64>]) -> Result<DMatrix<f64>> {
    let c = rows.first().map_or(0, Vec::len);
    if let Some((r, row)) = rows.iter().enumerate().find(|(_, row)| row.len() != c) {
        return Err(Error::dims(format!("{what}: row {r}"), c, row.len()));
    }
    Ok(DMatrix::from_fn(rows.len(), c, |r, k| rows[r][k]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ragged_rows_give_a_typed_error_naming_the_row() {
        let mut t = Transitions::default();
        t.push(vec![0.0; 4], vec![0.0], vec![0.0; 4]);
        t.push(vec![0.0; 4], vec![0.0], vec![0.0; 4]);
        t.states[1].pop();
        let err = t.model_data(&PilcoLayout::cart_pole()).unwrap_err();
        assert!(err.to_string().contains("row 1"), "{err}");
        t.states[1].push(0.0);
        t.next.pop();
        assert!(t.model_data(&PilcoLayout::cart_pole()).is_err());
    }
}
