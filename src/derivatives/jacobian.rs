//! Forward-mode Jacobians in chunks of eight dual directions.

use crate::error::{Error, Result};
use crate::scalar::Scalar;
use nalgebra::{Const, DMatrix, U1};
use num_dual::DualSVec64;
use rayon::prelude::*;

/// Directions per forward pass.
pub const CHUNK: usize = 8;

/// The dual number of one forward pass: a value and [`CHUNK`] directional derivatives.
pub type Chunk = DualSVec64<CHUNK>;

/// A function ℝⁿ → ℝᵐ written once over any scalar.
pub trait VectorFn {
    /// Evaluates the function at `x`.
    fn eval<T: Scalar>(&self, x: &[T]) -> Result<Vec<T>>;
}

/// Value and Jacobian (m×n, row = output, column = input) of `f` at `x`.
///
/// ```
/// use propel::derivatives::{jacobian, VectorFn};
/// use propel::scalar::Scalar;
/// struct Polar;
/// impl VectorFn for Polar {
///     fn eval<T: Scalar>(&self, x: &[T]) -> propel::Result<Vec<T>> {
///         Ok(vec![x[0] * x[1].cos(), x[0] * x[1].sin()])
///     }
/// }
/// let (y, j) = jacobian(&Polar, &[2.0, 0.0]).unwrap();
/// assert_eq!(y, vec![2.0, 0.0]);
/// assert!((j[(1, 1)] - 2.0).abs() < 1e-15);
/// ```
pub fn jacobian<F: VectorFn + Sync>(f: &F, x: &[f64]) -> Result<(Vec<f64>, DMatrix<f64>)> {
    let n = x.len();
    if n == 0 {
        let y = f.eval::<f64>(x)?;
        return Ok((y.clone(), DMatrix::zeros(y.len(), 0)));
    }
    // The passes are independent: run them in parallel.
    let starts: Vec<usize> = (0..n).step_by(CHUNK).collect();
    let passes = starts
        .par_iter()
        .map(|&start| {
            let width = CHUNK.min(n - start);
            let xd: Vec<DualSVec64<CHUNK>> = x
                .iter()
                .enumerate()
                .map(|(i, &v)| {
                    let d = DualSVec64::<CHUNK>::from_re(v);
                    if i >= start && i < start + width {
                        d.derivative(i - start)
                    } else {
                        d
                    }
                })
                .collect();
            f.eval(&xd)
        })
        .collect::<Result<Vec<_>>>()?;
    let value: Vec<f64> = passes[0].iter().map(|v| v.re).collect();
    let mut jac = DMatrix::zeros(value.len(), n);
    for (&start, y) in starts.iter().zip(passes) {
        if y.len() != value.len() {
            return Err(Error::dims("jacobian: output length", value.len(), y.len()));
        }
        let width = CHUNK.min(n - start);
        for (r, yr) in y.into_iter().enumerate() {
            let eps = yr.eps.unwrap_generic(Const::<CHUNK>, U1);
            for k in 0..width {
                jac[(r, start + k)] = eps[k];
            }
        }
    }
    Ok((value, jac))
}
