//! gSat: y_j = e_j (9 sin x_{i_j} + sin 3x_{i_j}) / 8.

use super::phase_adjoint::PhaseAdjoint;
use super::phases::{Phase, phase_moments};
use crate::belief::{Gaussian, Moments};
use crate::derivatives::{InputAdjoint, MomentAdjoint, check_adjoint_shape};
use crate::error::Result;
use crate::node::{Evaluate, ExactMoments, Node, Prediction, check_input, check_point};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Smooth saturation to [−e_j, e_j] (pilco's gSat): y_j = e_j (9 sin x + sin 3x)/8 of
/// x = x_{i_j}, the third-order Fourier approximation of a hard clip. No parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SinSat {
    input_dim: usize,
    indices: Vec<usize>,
    amplitudes: Vec<f64>,
}

impl SinSat {
    /// Saturation of `x[indices]` to `±amplitudes`, inputs of dimension `input_dim`.
    pub fn new(input_dim: usize, indices: Vec<usize>, amplitudes: Vec<f64>) -> Result<Self> {
        super::check_indices("SinSat", input_dim, &indices, &amplitudes)?;
        Ok(SinSat {
            input_dim,
            indices,
            amplitudes,
        })
    }

    /// The bounds e_j.
    pub fn amplitudes(&self) -> &[f64] {
        &self.amplitudes
    }

    /// The point function, for tests and simulation.
    pub fn eval(&self, x: &[f64]) -> Vec<f64> {
        self.indices
            .iter()
            .zip(&self.amplitudes)
            .map(|(&i, &e)| e * (9.0 * x[i].sin() + (3.0 * x[i]).sin()) / 8.0)
            .collect()
    }
}

impl Node for SinSat {
    fn name(&self) -> &'static str {
        "SinSat"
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

impl SinSat {
    /// The two harmonics of every output: phases 2j and 2j + 1 belong to output j.
    fn phases(&self) -> Vec<Phase> {
        self.indices
            .iter()
            .zip(&self.amplitudes)
            .flat_map(|(&index, &e)| {
                [(1.0, 9.0 * e / 8.0), (3.0, e / 8.0)].map(|(scale, amplitude)| Phase {
                    index,
                    scale,
                    shift: 0.0,
                    amplitude,
                })
            })
            .collect()
    }

    /// The map A (k×2k) that sums each output's two harmonics.
    fn sum<T: Scalar>(&self) -> DMatrix<T> {
        let k = self.indices.len();
        DMatrix::from_fn(
            k,
            2 * k,
            |j, c| if c / 2 == j { T::one() } else { T::zero() },
        )
    }
}

/// The moments of A y from those of the harmonics y: A M, A S Aᵀ, C Aᵀ.
fn summed<T: Scalar>(sum: &DMatrix<T>, h: &Moments<T>) -> Moments<T> {
    Moments {
        mean: sum * &h.mean,
        cov: sum * &h.cov * sum.transpose(),
        io: &h.io * sum.transpose(),
    }
}

impl ExactMoments for SinSat {
    fn moments_with<T: Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(p), m, s)?;
        Ok(summed(&self.sum(), &phase_moments(&self.phases(), m, s)))
    }

    /// The sine kernel's hand adjoint behind the adjoint of the harmonics' sum.
    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        Some(
            check_input(self, params, input.mean(), input.cov())
                .and_then(|()| self.adjoint_at(input.mean(), input.cov()))
                .map(|a| Box::new(a) as Box<dyn MomentAdjoint>),
        )
    }
}

impl SinSat {
    /// The moments at N(`m`, `s`) with their adjoint (`s` need only be the covariance
    /// of some belief: positive semi-definite, as an inner policy's output can be).
    pub(crate) fn adjoint_at(&self, m: &DVector<f64>, s: &DMatrix<f64>) -> Result<SinSatAdjoint> {
        check_input::<_, f64>(self, None, m, s)?;
        let harmonics = PhaseAdjoint::new(self.phases(), m, s);
        let sum = self.sum();
        Ok(SinSatAdjoint {
            moments: summed(&sum, harmonics.moments()),
            harmonics,
            sum,
        })
    }
}

/// [`SinSat`]'s adjoint: the harmonics' and the sum A that combines them.
#[derive(Debug)]
pub(crate) struct SinSatAdjoint {
    moments: Moments<f64>,
    harmonics: PhaseAdjoint,
    sum: DMatrix<f64>,
}

impl MomentAdjoint for SinSatAdjoint {
    fn moments(&self) -> &Moments<f64> {
        &self.moments
    }

    fn vjp(&self, bar: &Moments<f64>) -> Result<InputAdjoint> {
        check_adjoint_shape(&self.moments, bar)?;
        let a = &self.sum;
        self.harmonics.vjp(&Moments {
            mean: a.tr_mul(&bar.mean),
            cov: a.tr_mul(&(&bar.cov * a)),
            io: &bar.io * a,
        })
    }
}

impl Evaluate for SinSat {
    fn evaluate_with<T: Scalar>(&self, _p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        Ok(Prediction::point(DVector::from_fn(
            self.indices.len(),
            |j, _| {
                let v = x[self.indices[j]];
                (v.sin() * T::cst(9.0) + (v * T::cst(3.0)).sin()) * T::cst(self.amplitudes[j] / 8.0)
            },
        )))
    }
}
