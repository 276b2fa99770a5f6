//! gTrig: [e_j sin x_{i_j}, e_j cos x_{i_j}] interleaved per index.

use super::phase_adjoint::PhaseAdjoint;
use super::phases::{Phase, phase_moments, phase_rows, phase_values};
use crate::belief::{Gaussian, Moments};
use crate::derivatives::MomentAdjoint;
use crate::error::Result;
use crate::node::{Evaluate, ExactMoments, Node, Prediction, check_input, check_point, check_rows};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

/// Trigonometric augmentation of angles (pilco's gTrig): the output is
/// `[e_1 sin x_{i_1}, e_1 cos x_{i_1}, e_2 sin x_{i_2}, …]` (sin and cos interleaved),
/// of dimension 2·len(indices). No parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trig {
    input_dim: usize,
    indices: Vec<usize>,
    amplitudes: Vec<f64>,
}

impl Trig {
    /// Sin/cos of `x[indices]` with `amplitudes`, for inputs of dimension `input_dim`.
    pub fn new(input_dim: usize, indices: Vec<usize>, amplitudes: Vec<f64>) -> Result<Self> {
        super::check_indices("Trig", input_dim, &indices, &amplitudes)?;
        Ok(Trig {
            input_dim,
            indices,
            amplitudes,
        })
    }

    /// Unit amplitudes, as pilco's default.
    pub fn unit(input_dim: usize, indices: Vec<usize>) -> Result<Self> {
        let e = vec![1.0; indices.len()];
        Self::new(input_dim, indices, e)
    }

    /// The moments at `input` with their adjoint.
    pub(crate) fn phase_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<PhaseAdjoint> {
        PhaseAdjoint::checked(self, self.phases(), params, input)
    }

    fn phases(&self) -> Vec<Phase> {
        let mut out = Vec::with_capacity(2 * self.indices.len());
        for (&index, &amplitude) in self.indices.iter().zip(&self.amplitudes) {
            for shift in [0.0, FRAC_PI_2] {
                out.push(Phase {
                    index,
                    scale: 1.0,
                    shift,
                    amplitude,
                });
            }
        }
        out
    }
}

impl Node for Trig {
    fn name(&self) -> &'static str {
        "Trig"
    }
    fn input_dim(&self) -> usize {
        self.input_dim
    }
    fn output_dim(&self) -> usize {
        2 * self.indices.len()
    }
    fn params(&self) -> Vec<f64> {
        Vec::new()
    }
}

impl ExactMoments for Trig {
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

impl Evaluate for Trig {
    fn evaluate_with<T: Scalar>(&self, _p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        Ok(Prediction::point(phase_values(&self.phases(), x)))
    }

    fn evaluate_rows(&self, xs: &DMatrix<f64>) -> Result<(DMatrix<f64>, Option<DMatrix<f64>>)> {
        check_rows(self, xs)?;
        Ok((phase_rows(&self.phases(), xs), None))
    }
}
