//! The data an algorithm learns its dynamics model from: observed transitions.

use crate::error::Result;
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

    /// GP training data in `layout`'s convention
    /// ([`PilcoLayout::model_data`]): inputs [augmented state; action], targets the
    /// state differences.
    pub fn model_data(&self, layout: &PilcoLayout) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
        layout.model_data(
            &matrix(&self.states),
            &matrix(&self.actions),
            &matrix(&self.next),
        )
    }
}

fn matrix(rows: &[Vec<f64>]) -> DMatrix<f64> {
    let c = rows.first().map_or(0, Vec::len);
    DMatrix::from_fn(rows.len(), c, |r, k| rows[r][k])
}
