//! Cholesky factorisation generic over the scalar type (for dual-number paths).

use super::JITTER_SCHEDULE;
use crate::error::{Error, Result};
use crate::scalar::Scalar;
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

/// A Cholesky factor over any [`Scalar`], with the jitter that was needed.
#[derive(Debug)]
pub struct GenericCholesky<T: Scalar> {
    /// nalgebra's factorisation of `A + jitter·I`.
    pub factor: Cholesky<T, Dyn>,
    /// The diagonal jitter added (0 when none was needed).
    pub jitter: f64,
}

impl<T: Scalar> GenericCholesky<T> {
    /// Solves (A + jitter·I) X = B.
    pub fn solve(&self, b: &DMatrix<T>) -> DMatrix<T> {
        self.factor.solve(b)
    }

    /// Solves (A + jitter·I) x = b for a vector.
    pub fn solve_vec(&self, b: &DVector<T>) -> DVector<T> {
        self.factor.solve(b)
    }

    /// (A + jitter·I)⁻¹.
    pub fn inverse(&self) -> DMatrix<T> {
        self.factor.inverse()
    }

    /// log |A + jitter·I|.
    pub fn log_det(&self) -> T {
        let l = self.factor.l_dirty();
        let mut s = T::zero();
        for i in 0..l.nrows() {
            s += l[(i, i)].ln();
        }
        s * T::cst(2.0)
    }
}

/// Factorises the symmetric matrix `a` with the same jitter schedule as
/// [`JitteredCholesky`](super::JitteredCholesky): the jitter is chosen on the real
/// parts and added as a constant, so derivatives flow through unchanged.
///
/// ```
/// use nalgebra::DMatrix;
/// use propel::linalg::cholesky_generic;
/// let a = DMatrix::from_row_slice(2, 2, &[4.0, 2.0, 2.0, 3.0]);
/// let c = cholesky_generic("example", a).unwrap();
/// assert!((c.log_det() - 8f64.ln()).abs() < 1e-12);
/// ```
pub fn cholesky_generic<T: Scalar>(context: &str, a: DMatrix<T>) -> Result<GenericCholesky<T>> {
    let n = a.nrows();
    if a.ncols() != n {
        return Err(Error::dims(format!("{context} (square)"), n, a.ncols()));
    }
    if let Some(index) = a.iter().position(|x| !x.re().is_finite()) {
        return Err(Error::NonFinite {
            context: context.to_string(),
            index,
            value: a[index].re(),
        });
    }
    if let Some(factor) = Cholesky::new(a.clone()) {
        return Ok(GenericCholesky {
            factor,
            jitter: 0.0,
        });
    }
    let scale = if n == 0 {
        1.0
    } else {
        (a.diagonal().iter().map(|d| d.re().abs()).sum::<f64>() / n as f64).max(1e-300)
    };
    let mut tried = 0.0;
    for rel in JITTER_SCHEDULE {
        let jitter = rel * scale;
        tried = jitter;
        let mut b = a.clone();
        for i in 0..n {
            b[(i, i)] += T::cst(jitter);
        }
        if let Some(factor) = Cholesky::new(b) {
            return Ok(GenericCholesky { factor, jitter });
        }
    }
    // Report the failing pivot of the real parts, as the f64 factorisation sees it.
    let pivot = match super::JitteredCholesky::factor(context, &a.map(|x| x.re())) {
        Err(Error::NotPositiveDefinite { pivot, .. }) => pivot,
        _ => 0,
    };
    Err(Error::NotPositiveDefinite {
        context: context.to_string(),
        pivot,
        jitter_tried: tried,
    })
}
