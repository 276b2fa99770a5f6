//! Products of large dense matrices (hundreds of rows and columns), on faer's matrix
//! multiplication.
//!
//! nalgebra's product of dynamic matrices runs on matrixmultiply, whose kernels reach
//! about two thirds of faer's at the networks' sizes: a 205×200 by 200×200 product took
//! 1.86–1.98 ms against faer's 1.23–1.29 ms (single-threaded, a 2-core AMD EPYC with
//! AVX2, 2026-12-22). The product runs on the calling thread: its callers already
//! split their work between threads.
//!
//! ```
//! use nalgebra::DMatrix;
//! use propel::linalg::dense_mul;
//!
//! let a = DMatrix::from_fn(40, 30, |i, j| (i as f64 - 2.0 * j as f64).sin());
//! let b = DMatrix::from_fn(30, 20, |i, j| (i * j) as f64 * 0.01);
//! let c = dense_mul(&a, &b).unwrap();
//! assert!((c - &a * &b).amax() < 1e-12);
//! ```

use crate::error::{Error, Result};
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::DMatrix;

/// a·b for conforming dense matrices.
pub fn dense_mul(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    if a.ncols() != b.nrows() {
        return Err(Error::dims(
            "rows of the right factor of a product",
            a.ncols(),
            b.nrows(),
        ));
    }
    let (n, inner, m) = (a.nrows(), a.ncols(), b.ncols());
    let mut c = DMatrix::zeros(n, m);
    if n == 0 || m == 0 {
        return Ok(c);
    }
    let lhs = MatRef::from_column_major_slice(a.as_slice(), n, inner);
    let rhs = MatRef::from_column_major_slice(b.as_slice(), inner, m);
    let out = MatMut::from_column_major_slice_mut(c.as_mut_slice(), n, m);
    faer::linalg::matmul::matmul(out, Accum::Replace, lhs, rhs, 1.0, Par::Seq);
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::dense_mul;
    use nalgebra::DMatrix;

    /// nalgebra's product to rounding, over empty, thin and blocked shapes, and a
    /// typed error for non-conforming factors.
    #[test]
    fn equals_nalgebras_product() {
        for (n, k, m) in [
            (0, 3, 2),
            (2, 0, 3),
            (3, 4, 0),
            (1, 1, 1),
            (7, 9, 8),
            (205, 200, 13),
        ] {
            let a = DMatrix::from_fn(n, k, |i, j| ((3 * i + 7 * j) as f64 * 0.37).sin());
            let b = DMatrix::from_fn(k, m, |i, j| ((5 * i + j) as f64 * 0.11).cos());
            let c = dense_mul(&a, &b).expect("product");
            let want = &a * &b;
            assert_eq!(c.shape(), want.shape());
            let scale = want.amax().max(1.0);
            assert!(
                (c - want).amax() <= 1e-13 * scale * (k.max(1) as f64),
                "{n}×{k}×{m}"
            );
        }
        assert!(dense_mul(&DMatrix::zeros(2, 3), &DMatrix::zeros(2, 3)).is_err());
    }
}
