//! Validation of the matrices that users hand to propel.

use crate::error::{Error, Result};
use nalgebra::DMatrix;

/// Fails with [`Error::NonFinite`] at the first NaN or infinite entry (column-major).
pub fn check_finite(context: &str, data: &[f64]) -> Result<()> {
    match data.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(index) => Err(Error::NonFinite {
            context: context.to_string(),
            index,
            value: data[index],
        }),
    }
}

/// Fails with [`Error::NotSymmetric`] when mirrored entries differ by more than a
/// relative 1e-9 of the largest entry (absolute 1e-12 for a zero matrix).
pub fn check_symmetric(context: &str, a: &DMatrix<f64>) -> Result<()> {
    if a.nrows() != a.ncols() {
        return Err(Error::dims(
            format!("{context} (square)"),
            a.nrows(),
            a.ncols(),
        ));
    }
    let scale = a.amax().max(1e-3);
    let mut worst = 0.0f64;
    for j in 0..a.ncols() {
        for i in 0..j {
            worst = worst.max((a[(i, j)] - a[(j, i)]).abs());
        }
    }
    if worst > 1e-9 * scale {
        return Err(Error::NotSymmetric {
            context: context.to_string(),
            max_asymmetry: worst,
        });
    }
    Ok(())
}

/// Fails with [`Error::NotPositiveSemiDefinite`] when the smallest eigenvalue is below
/// −1e-9 times the largest magnitude (rounding is tolerated, real negativity is not).
/// The matrix must already be symmetric.
pub fn check_psd(context: &str, a: &DMatrix<f64>) -> Result<()> {
    if a.nrows() == 0 {
        return Ok(());
    }
    let eig = a.clone().symmetric_eigenvalues();
    let min = eig.min();
    let scale = eig.amax().max(1e-300);
    if min < -1e-9 * scale {
        return Err(Error::NotPositiveSemiDefinite {
            context: context.to_string(),
            min_eigenvalue: min,
        });
    }
    Ok(())
}

/// (A + Aᵀ)/2, in place.
pub fn symmetrise(a: &mut DMatrix<f64>) {
    let n = a.nrows().min(a.ncols());
    for j in 0..n {
        for i in 0..j {
            let v = 0.5 * (a[(i, j)] + a[(j, i)]);
            a[(i, j)] = v;
            a[(j, i)] = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_matrices() {
        let nan = DMatrix::from_row_slice(2, 2, &[1.0, f64::NAN, 0.0, 1.0]);
        assert!(matches!(
            check_finite("m", nan.as_slice()),
            Err(Error::NonFinite { index: 2, .. })
        ));
        let asym = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]);
        assert!(matches!(
            check_symmetric("m", &asym),
            Err(Error::NotSymmetric { .. })
        ));
        let indef = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        match check_psd("m", &indef) {
            Err(Error::NotPositiveSemiDefinite { min_eigenvalue, .. }) => {
                assert!((min_eigenvalue + 1.0).abs() < 1e-12)
            }
            other => panic!("{other:?}"),
        }
        let singular = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert!(check_psd("m", &singular).is_ok());
    }
}
