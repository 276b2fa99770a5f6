//! Products of the small dense blocks of moment matching (D×D, D ≈ 4–10), as plain
//! loops.
//!
//! nalgebra hands every product of dynamic matrices larger than 5×5 to a general
//! matrix multiplication whose packing and dispatch cost more than the product itself
//! at these sizes (it showed in the profile of every GP moment-matching step).
//!
//! ```
//! use nalgebra::DMatrix;
//! use propel::linalg::small_mul;
//!
//! let a = DMatrix::from_fn(6, 6, |i, j| (i + 2 * j) as f64);
//! let b = DMatrix::from_fn(6, 3, |i, j| (i * j) as f64 - 1.0);
//! assert_eq!(small_mul(&a, &b), &a * &b);
//! ```

use nalgebra::DMatrix;

/// a·b, with a's columns paired with b's rows (the product of conforming
/// matrices; of non-conforming ones, the product over the common inner dimension).
pub fn small_mul(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    let (n, inner) = (a.nrows(), b.nrows());
    let mut c = DMatrix::zeros(n, b.ncols());
    if n == 0 || inner == 0 {
        return c;
    }
    // Column j of c is Σ_l b_lj · (column l of a), over contiguous column slices
    // (nalgebra's own iterators do not vectorise here).
    for (cj, bj) in c
        .as_mut_slice()
        .chunks_exact_mut(n)
        .zip(b.as_slice().chunks_exact(inner))
    {
        for (al, blj) in a.as_slice().chunks_exact(n).zip(bj) {
            for (x, y) in cj.iter_mut().zip(al) {
                *x += y * blj;
            }
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::small_mul;
    use nalgebra::DMatrix;

    /// The product nalgebra computes, to rounding, over shapes on both sides of its
    /// switch to the general multiplication.
    #[test]
    fn equals_the_general_product() {
        for (n, m, p) in [
            (0, 3, 2),
            (2, 0, 3),
            (1, 1, 1),
            (3, 5, 2),
            (6, 6, 6),
            (7, 9, 8),
            (12, 4, 12),
        ] {
            let a = DMatrix::from_fn(n, m, |i, j| ((i * 7 + j * 3) % 11) as f64 / 3.0 - 1.5);
            let b = DMatrix::from_fn(m, p, |i, j| ((i * 5 + j * 2) % 13) as f64 / 4.0 - 1.0);
            let diff = (small_mul(&a, &b) - &a * &b).abs().max();
            assert!(diff < 1e-13, "{n}×{m}·{m}×{p}: {diff}");
        }
    }
}
