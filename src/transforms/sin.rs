//! gSin: y_j = e_j sin(x_{i_j}).

use super::phase_adjoint::PhaseAdjoint;
use super::phases::{Phase, phase_moments, phase_values};
use crate::belief::{Gaussian, Moments};
use crate::derivatives::MomentAdjoint;
use crate::error::Result;
use crate::node::{Evaluate, ExactMoments, Node, Prediction, check_input, check_point};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Amplitude-weighted sines of selected inputs, y_j = e_j sin(x_{i_j}) (pilco's gSin).
/// No parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sin {
    input_dim: usize,
    indices: Vec<usize>,
    amplitudes: Vec<f64>,
}

impl Sin {
    /// Sines of `x[indices]` with `amplitudes`, for inputs of dimension `input_dim`.
    pub fn new(input_dim: usize, indices: Vec<usize>, amplitudes: Vec<f64>) -> Result<Self> {
        super::check_indices("Sin", input_dim, &indices, &amplitudes)?;
        Ok(Sin {
            input_dim,
            indices,
            amplitudes,
        })
    }

    /// One phase per output: sin(x_i) scaled by its amplitude.
    fn phases(&self) -> Vec<Phase> {
        self.indices
            .iter()
            .zip(&self.amplitudes)
            .map(|(&index, &amplitude)| Phase {
                index,
                scale: 1.0,
                shift: 0.0,
                amplitude,
            })
            .collect()
    }
}

impl Node for Sin {
    fn name(&self) -> &'static str {
        "Sin"
    }
    fn input_dim(&self) -> usize {
        self.input_dim
    }
    fn output_dim(&self) -> usize {
        self.indices.len()
    }
    fn params(&self) -> Vec<f64> {
        Vec::new()
    }
}

impl ExactMoments for Sin {
    fn moments_with<T: Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(p), m, s)?;
        Ok(phase_moments(&self.phases(), m, s))
    }

    /// The hand-derived adjoint of the sine kernel (see `PhaseAdjoint`).
    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        PhaseAdjoint::for_node(self, self.phases(), params, input)
    }
}

impl Evaluate for Sin {
    fn evaluate_with<T: Scalar>(&self, _p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        Ok(Prediction::point(phase_values(&self.phases(), x)))
    }
}
