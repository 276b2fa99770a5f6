//! Cholesky factorisation of Gram matrices with faer, escalating jitter on failure.

use super::JITTER_SCHEDULE;
use crate::error::{Error, Result};
use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{Mat, Side};
use nalgebra::DMatrix;

/// The lower Cholesky factor of `A + jitter·I`, where `jitter` is the smallest value of
/// the schedule (0, then 1e-12 … 1e-6 times the mean diagonal) that made the
/// factorisation succeed.
///
/// ```
/// use nalgebra::DMatrix;
/// use propel::linalg::JitteredCholesky;
/// let a = DMatrix::from_row_slice(2, 2, &[4.0, 2.0, 2.0, 3.0]);
/// let chol = JitteredCholesky::factor("example", &a).unwrap();
/// assert_eq!(chol.jitter(), 0.0);
/// let x = chol.solve(&DMatrix::from_column_slice(2, 1, &[2.0, 1.0]));
/// assert!(((&a * x)[(0, 0)] - 2.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone)]
pub struct JitteredCholesky {
    llt: faer::linalg::solvers::Llt<f64>,
    jitter: f64,
    n: usize,
}

fn to_faer(a: &DMatrix<f64>) -> Mat<f64> {
    Mat::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)])
}

fn to_nalgebra(a: faer::MatRef<'_, f64>) -> DMatrix<f64> {
    DMatrix::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)])
}

impl JitteredCholesky {
    /// Factorises the symmetric matrix `a`; `context` names it in errors.
    ///
    /// Fails with [`Error::NonFinite`] for NaN/inf entries, and with
    /// [`Error::NotPositiveDefinite`] (carrying the failing pivot and the largest
    /// jitter tried) when even the largest jitter does not help.
    pub fn factor(context: &str, a: &DMatrix<f64>) -> Result<Self> {
        let n = a.nrows();
        if a.ncols() != n {
            return Err(Error::dims(format!("{context} (square)"), n, a.ncols()));
        }
        super::check_finite(context, a.as_slice())?;
        let scale = if n == 0 {
            1.0
        } else {
            (a.diagonal().iter().map(|d| d.abs()).sum::<f64>() / n as f64).max(1e-300)
        };
        let mut work = to_faer(a);
        let mut pivot = 0;
        let mut tried = 0.0;
        for jitter in std::iter::once(0.0).chain(JITTER_SCHEDULE.iter().map(|r| r * scale)) {
            for i in 0..n {
                work[(i, i)] = a[(i, i)] + jitter;
            }
            tried = jitter;
            match work.llt(Side::Lower) {
                Ok(llt) => return Ok(Self { llt, jitter, n }),
                Err(faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index }) => {
                    pivot = index
                }
            }
        }
        Err(Error::NotPositiveDefinite {
            context: context.to_string(),
            pivot,
            jitter_tried: tried,
        })
    }

    /// The diagonal jitter that was added (0 when none was needed).
    pub fn jitter(&self) -> f64 {
        self.jitter
    }

    /// Size of the factorised matrix.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Solves (A + jitter·I) X = B.
    pub fn solve(&self, b: &DMatrix<f64>) -> DMatrix<f64> {
        let x = self.llt.solve(to_faer(b).as_ref());
        to_nalgebra(x.as_ref())
    }

    /// (A + jitter·I)⁻¹, symmetric by construction.
    pub fn inverse(&self) -> DMatrix<f64> {
        let mut inv = to_nalgebra(self.llt.inverse().as_ref());
        super::symmetrise(&mut inv);
        inv
    }

    /// The lower factor L with L Lᵀ = A + jitter·I.
    pub fn factor_l(&self) -> DMatrix<f64> {
        to_nalgebra(self.llt.L())
    }

    /// log |A + jitter·I|.
    pub fn log_det(&self) -> f64 {
        let l = self.llt.L();
        2.0 * (0..self.n).map(|i| l[(i, i)].ln()).sum::<f64>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escalates_jitter_for_a_singular_matrix() {
        let v = DMatrix::from_column_slice(3, 1, &[1.0, 2.0, 3.0]);
        let a = &v * v.transpose(); // rank one
        let chol = JitteredCholesky::factor("rank one", &a).unwrap();
        assert!(chol.jitter() > 0.0);
        let l = chol.factor_l();
        let back = &l * l.transpose();
        assert!((back - &a).amax() < 1e-4);
    }

    #[test]
    fn reports_indefinite_matrices() {
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 3.0, 3.0, 1.0]);
        match JitteredCholesky::factor("indefinite", &a) {
            Err(Error::NotPositiveDefinite {
                pivot,
                jitter_tried,
                ..
            }) => {
                assert_eq!(pivot, 1);
                assert!(jitter_tried > 0.0);
            }
            other => panic!("{other:?}"),
        }
    }
}
