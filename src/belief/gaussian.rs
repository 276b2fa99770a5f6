//! The Gaussian belief with validating constructors and the joint append rule.

use super::Moments;
use super::moments::append_moments;
use crate::error::{Error, Result};
use crate::linalg::{check_finite, check_psd, check_symmetric};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A multivariate normal N(mean, cov) whose covariance is finite, symmetric and PSD.
///
/// The checked constructor [`Gaussian::new`] is the only way to build one from user
/// numbers; [`Gaussian::new_unchecked`] skips the checks for values propel computed.
///
/// ```
/// use nalgebra::{dmatrix, dvector};
/// use propel::belief::Gaussian;
/// let g = Gaussian::new(dvector![0.0, 1.0], dmatrix![1.0, 0.2; 0.2, 0.5]).unwrap();
/// assert_eq!(g.dim(), 2);
/// assert!(Gaussian::new(dvector![0.0], dmatrix![-1.0]).is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gaussian {
    mean: DVector<f64>,
    cov: DMatrix<f64>,
}

impl Gaussian {
    /// Validates and builds N(mean, cov): matching dimensions, finite entries, a
    /// symmetric and positive semi-definite covariance.
    pub fn new(mean: DVector<f64>, cov: DMatrix<f64>) -> Result<Self> {
        if cov.nrows() != mean.len() {
            return Err(Error::dims(
                "Gaussian covariance rows",
                mean.len(),
                cov.nrows(),
            ));
        }
        if cov.ncols() != mean.len() {
            return Err(Error::dims(
                "Gaussian covariance columns",
                mean.len(),
                cov.ncols(),
            ));
        }
        check_finite("Gaussian mean", mean.as_slice())?;
        check_finite("Gaussian covariance", cov.as_slice())?;
        check_symmetric("Gaussian covariance", &cov)?;
        check_psd("Gaussian covariance", &cov)?;
        Ok(Gaussian { mean, cov })
    }

    /// Builds N(mean, cov) without checks, for moments that propel computed itself.
    pub fn new_unchecked(mean: DVector<f64>, cov: DMatrix<f64>) -> Self {
        Gaussian { mean, cov }
    }

    /// The joint of this Gaussian and an independent `other`: means stacked,
    /// covariances block-diagonal (a state belief with a task belief beside it).
    pub fn with_independent(&self, other: &Gaussian) -> Gaussian {
        let (a, b) = (self.dim(), other.dim());
        let mut cov = DMatrix::zeros(a + b, a + b);
        cov.view_mut((0, 0), (a, a)).copy_from(&self.cov);
        cov.view_mut((a, a), (b, b)).copy_from(&other.cov);
        let mean =
            DVector::from_iterator(a + b, self.mean.iter().chain(other.mean.iter()).copied());
        Gaussian { mean, cov }
    }

    /// The mean.
    pub fn mean(&self) -> &DVector<f64> {
        &self.mean
    }

    /// The covariance.
    pub fn cov(&self) -> &DMatrix<f64> {
        &self.cov
    }

    /// The dimension.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// The marginal over the variables `indices` (in that order).
    pub fn marginal(&self, indices: &[usize]) -> Result<Gaussian> {
        self.check_indices(indices)?;
        let mean = DVector::from_iterator(indices.len(), indices.iter().map(|&i| self.mean[i]));
        let cov = DMatrix::from_fn(indices.len(), indices.len(), |a, b| {
            self.cov[(indices[a], indices[b])]
        });
        Ok(Gaussian { mean, cov })
    }

    /// The append rule: the joint of the current variables z and a node's outputs y,
    /// where the node read the variables `indices` (x = z\[indices\]) and returned
    /// `moments` for N(x).
    ///
    /// Cov[z, y] = Cov[z, x] C with C = Σx⁻¹ Cov[x, y] the node's input-output term.
    ///
    /// ```
    /// use nalgebra::{dmatrix, dvector};
    /// use propel::belief::{Gaussian, Moments};
    /// // y = 2 x1 appended to (x0, x1): Cov[x0, y] = 2 Cov[x0, x1].
    /// let g = Gaussian::new(dvector![0.0, 1.0], dmatrix![1.0, 0.3; 0.3, 2.0]).unwrap();
    /// let m = Moments { mean: dvector![2.0], cov: dmatrix![8.0], io: dmatrix![2.0] };
    /// let j = g.append(&[1], &m).unwrap();
    /// assert_eq!(j.dim(), 3);
    /// assert!((j.cov()[(0, 2)] - 0.6).abs() < 1e-15);
    /// ```
    pub fn append(&self, indices: &[usize], moments: &Moments<f64>) -> Result<Gaussian> {
        self.check_indices(indices)?;
        let e = moments.mean.len();
        if moments.io.nrows() != indices.len() {
            return Err(Error::dims(
                "append: rows of the input-output term",
                indices.len(),
                moments.io.nrows(),
            ));
        }
        if moments.io.ncols() != e || moments.cov.nrows() != e || moments.cov.ncols() != e {
            return Err(Error::dims(
                "append: output moments",
                e,
                moments.cov.nrows(),
            ));
        }
        let (mean, cov) = append_moments(&self.mean, &self.cov, indices, moments);
        Ok(Gaussian { mean, cov })
    }

    fn check_indices(&self, indices: &[usize]) -> Result<()> {
        match indices.iter().find(|&&i| i >= self.dim()) {
            Some(&i) => Err(Error::invalid(
                "indices",
                format!("index {i} outside a Gaussian of dimension {}", self.dim()),
            )),
            None => Ok(()),
        }
    }
}
