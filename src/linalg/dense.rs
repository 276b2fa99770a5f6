//! Products of large dense matrices (hundreds of rows and columns), Gram matrices and
//! triangular solves with many right sides, on faer.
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
use faer::linalg::matmul::triangular::BlockStructure;
use faer::traits::ComplexField;
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::{DMatrix, RealField};

/// a·b for conforming dense matrices, in f64 or f32 (the networks' single-precision
/// batch forward pass, [`BatchPrecision::Single`](crate::models::BatchPrecision)).
pub fn dense_mul<T>(a: &DMatrix<T>, b: &DMatrix<T>) -> Result<DMatrix<T>>
where
    T: RealField + ComplexField + Copy,
{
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
    faer::linalg::matmul::matmul(
        out,
        Accum::Replace,
        lhs,
        rhs,
        nalgebra::one::<T>(),
        Par::Seq,
    );
    Ok(c)
}

/// V Vᵀ, the Gram matrix of the rows of `v`.
pub fn gram_rows(v: &DMatrix<f64>) -> DMatrix<f64> {
    let (m, n) = v.shape();
    gram(MatRef::from_column_major_slice(v.as_slice(), m, n))
}

/// AᵀA, the Gram matrix of the columns of `a`.
pub fn gram_cols(a: &DMatrix<f64>) -> DMatrix<f64> {
    let (n, m) = a.shape();
    gram(MatRef::from_column_major_slice(a.as_slice(), n, m).transpose())
}

/// X Xᵀ: its lower triangle formed, then mirrored.
fn gram(x: MatRef<'_, f64>) -> DMatrix<f64> {
    let (m, n) = (x.nrows(), x.ncols());
    let mut c = DMatrix::zeros(m, m);
    if m == 0 || n == 0 {
        return c;
    }
    let out = MatMut::from_column_major_slice_mut(c.as_mut_slice(), m, m);
    faer::linalg::matmul::triangular::matmul(
        out,
        BlockStructure::TriangularLower,
        Accum::Replace,
        x,
        BlockStructure::Rectangular,
        x.transpose(),
        BlockStructure::Rectangular,
        1.0,
        Par::Seq,
    );
    for j in 0..m {
        for i in 0..j {
            c[(i, j)] = c[(j, i)];
        }
    }
    c
}

/// L⁻¹B for the lower triangle of a square `l` (its upper triangle is not read), or
/// `None` when L has a zero on its diagonal.
pub fn solve_lower(l: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<Option<DMatrix<f64>>> {
    let m = l.nrows();
    if l.ncols() != m {
        return Err(Error::dims("columns of a triangular factor", m, l.ncols()));
    }
    if b.nrows() != m {
        return Err(Error::dims(
            "rows of a triangular solve's right side",
            m,
            b.nrows(),
        ));
    }
    if (0..m).any(|i| l[(i, i)] == 0.0) {
        return Ok(None);
    }
    let mut x = b.clone();
    if m == 0 || b.ncols() == 0 {
        return Ok(Some(x));
    }
    let tri = MatRef::from_column_major_slice(l.as_slice(), m, m);
    let rhs = MatMut::from_column_major_slice_mut(x.as_mut_slice(), m, b.ncols());
    faer::linalg::triangular_solve::solve_lower_triangular_in_place(tri, rhs, Par::Seq);
    Ok(Some(x))
}

#[cfg(test)]
mod tests {
    use super::{dense_mul, gram_cols, gram_rows, solve_lower};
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
        assert!(dense_mul(&DMatrix::<f64>::zeros(2, 3), &DMatrix::zeros(2, 3)).is_err());
    }

    /// In f32 the product is the f64 product's to float32 rounding (a few ulp of
    /// the inner dimension's sum), at the networks' sizes.
    #[test]
    fn single_precision_product_is_the_double_products_rounded() {
        for (n, k, m) in [(0, 3, 2), (1, 1, 1), (7, 9, 8), (205, 200, 200)] {
            let a = DMatrix::from_fn(n, k, |i, j| ((3 * i + 7 * j) as f64 * 0.37).sin());
            let b = DMatrix::from_fn(k, m, |i, j| ((5 * i + j) as f64 * 0.11).cos());
            let want = &a * &b;
            let got = dense_mul(&a.map(|v| v as f32), &b.map(|v| v as f32)).expect("product");
            assert_eq!(got.shape(), want.shape());
            let tol = 1e-6 * (k.max(1) as f64) * (a.amax() * b.amax()).max(1.0);
            assert!((got.map(f64::from) - want).amax() <= tol, "{n}×{k}×{m}");
        }
    }

    /// The Gram matrix and the triangular solve against nalgebra's, over empty, thin
    /// and blocked shapes; a zero pivot is `None`, a non-square factor an error.
    #[test]
    fn gram_and_triangular_solve_equal_nalgebras() {
        for (m, n) in [(0, 3), (3, 0), (1, 1), (7, 9), (100, 1440)] {
            let v = DMatrix::from_fn(m, n, |i, j| ((3 * i + 7 * j) as f64 * 0.37).sin());
            let want = &v * v.transpose();
            let scale = want.amax().max(1.0);
            let tol = 1e-13 * scale * (n.max(1) as f64);
            assert!((gram_rows(&v) - &want).amax() <= tol, "{m}×{n}");
            assert!((gram_cols(&v.transpose()) - want).amax() <= tol, "{n}×{m}");
            let l = DMatrix::from_fn(m, m, |i, j| match i.cmp(&j) {
                std::cmp::Ordering::Less => 99.0, // not read
                std::cmp::Ordering::Equal => 1.0 + (i as f64 * 0.3).cos().abs(),
                std::cmp::Ordering::Greater => 0.1 * ((i + 2 * j) as f64).sin(),
            });
            let got = solve_lower(&l, &v).expect("shapes").expect("non-singular");
            let want = l.solve_lower_triangular(&v).expect("non-singular");
            assert!(
                (got - &want).amax() <= 1e-12 * want.amax().max(1.0),
                "{m}×{n}"
            );
        }
        let mut l = DMatrix::<f64>::identity(3, 3);
        l[(1, 1)] = 0.0;
        assert!(
            solve_lower(&l, &DMatrix::zeros(3, 2))
                .expect("shapes")
                .is_none()
        );
        assert!(solve_lower(&DMatrix::zeros(3, 2), &DMatrix::zeros(3, 2)).is_err());
        assert!(solve_lower(&l, &DMatrix::zeros(2, 2)).is_err());
    }
}
