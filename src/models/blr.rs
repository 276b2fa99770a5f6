//! Bayesian linear regression over a feature map: f_a(x) = w_aᵀφ(x) with a Gaussian
//! weight posterior w_a ~ N(μ_a, Σ_a) per output (independent across outputs), and
//! observations y_a = f_a(x) + ε, ε ~ N(0, σ²_n,a).
//!
//! Exact moments for x ~ N(m, s), from the feature moments E[φ], Cov[φ] and
//! s⁻¹Cov[x, φ] ([`Features::moments`]):
//!
//! * M_a = μ_aᵀE[φ];
//! * S_ab = μ_aᵀCov[φ]μ_b + [a = b] tr(Σ_a E[φφᵀ]), with tr(Σ_a E[φφᵀ]) =
//!   tr(Σ_a Cov[φ]) + E[φ]ᵀΣ_a E[φ] (the weight uncertainty; no observation noise, as
//!   the GP's moments);
//! * s⁻¹Cov[x, f_a] = s⁻¹Cov[x, φ] μ_a.
//!
//! Written over any scalar: dual numbers give every derivative. With linear features
//! on linear-Gaussian data the moments are the Kalman prediction.

use super::features::Features;
use crate::belief::Moments;
use crate::error::{Error, Result};
use crate::linalg::{check_finite, check_psd};
use crate::node::{Evaluate, ExactMoments, Node, Prediction, check_input, check_point};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Everything a [`Blr`] is rebuilt from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlrData {
    /// The feature map φ.
    pub features: Features,
    /// F×E posterior weight means (column a = μ_a).
    pub weight_mean: DMatrix<f64>,
    /// E posterior weight covariances Σ_a (F×F each).
    pub weight_cov: Vec<DMatrix<f64>>,
    /// Observation noise variances σ²_n,a (E), not part of the moments.
    pub noise_var: DVector<f64>,
}

impl BlrData {
    /// Checks sizes, finiteness, symmetric PSD weight covariances and positive noise.
    pub fn validate(&self) -> Result<()> {
        let f = self.features.len();
        let (rows, e) = self.weight_mean.shape();
        if rows != f {
            return Err(Error::dims("BLR weight means (rows = features)", f, rows));
        }
        if e == 0 {
            return Err(Error::invalid("BLR weight means", "no outputs"));
        }
        if self.weight_cov.len() != e {
            return Err(Error::dims(
                "BLR weight covariances (one per output)",
                e,
                self.weight_cov.len(),
            ));
        }
        if self.noise_var.len() != e {
            return Err(Error::dims(
                "BLR noise variances (one per output)",
                e,
                self.noise_var.len(),
            ));
        }
        check_finite("BLR weight means", self.weight_mean.as_slice())?;
        for (a, c) in self.weight_cov.iter().enumerate() {
            if c.nrows() != f || c.ncols() != f {
                return Err(Error::dims(
                    format!("BLR weight covariance of output {a}"),
                    f,
                    if c.nrows() != f { c.nrows() } else { c.ncols() },
                ));
            }
            check_psd(&format!("BLR weight covariance of output {a}"), c)?;
        }
        check_finite("BLR noise variances", self.noise_var.as_slice())?;
        if let Some((a, v)) = self.noise_var.iter().enumerate().find(|(_, v)| **v <= 0.0) {
            return Err(Error::invalid(
                "BLR noise variances",
                format!("output {a} has σ² = {v}, must be > 0"),
            ));
        }
        Ok(())
    }
}

/// A Bayesian linear regression node with E outputs (see the [module docs](self)).
///
/// Parameters ([`Node::params`]): none; the posterior is fixed once built (fitted by
/// evidence maximisation with [`Blr::fit`](crate::models::Blr::fit)).
///
/// ```
/// use nalgebra::{DMatrix, dmatrix, dvector};
/// use propel::models::{Blr, Features};
/// use propel::node::ExactMoments;
/// // f(x) = 2x + 1 with weight covariance 0.01 I
/// let blr = Blr::new(
///     Features::linear(1).unwrap(),
///     dmatrix![2.0; 1.0],
///     vec![DMatrix::identity(2, 2) * 0.01],
///     dvector![0.1],
/// )
/// .unwrap();
/// let mo = blr.moments(&dvector![0.5], &dmatrix![0.04]).unwrap();
/// assert!((mo.mean[0] - 2.0).abs() < 1e-12);
/// // 4·0.04 + 0.01·(0.5² + 0.04 + 1)
/// assert!((mo.cov[(0, 0)] - (0.16 + 0.01 * 1.29)).abs() < 1e-12);
/// assert!((mo.io[(0, 0)] - 2.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "BlrData", into = "BlrData")]
pub struct Blr {
    data: BlrData,
}

impl TryFrom<BlrData> for Blr {
    type Error = Error;
    fn try_from(data: BlrData) -> Result<Self> {
        data.validate()?;
        Ok(Blr { data })
    }
}

impl From<Blr> for BlrData {
    fn from(b: Blr) -> BlrData {
        b.data
    }
}

impl Blr {
    /// A BLR node from its feature map and weight posterior.
    pub fn new(
        features: Features,
        weight_mean: DMatrix<f64>,
        weight_cov: Vec<DMatrix<f64>>,
        noise_var: DVector<f64>,
    ) -> Result<Blr> {
        Blr::try_from(BlrData {
            features,
            weight_mean,
            weight_cov,
            noise_var,
        })
    }

    /// The stored form.
    pub fn data(&self) -> &BlrData {
        &self.data
    }

    /// The feature map.
    pub fn features(&self) -> &Features {
        &self.data.features
    }

    /// The observation noise variances σ²_n,a.
    pub fn noise_var(&self) -> &DVector<f64> {
        &self.data.noise_var
    }
}

impl Node for Blr {
    fn name(&self) -> &'static str {
        "Blr"
    }
    fn input_dim(&self) -> usize {
        self.data.features.input_dim()
    }
    fn output_dim(&self) -> usize {
        self.data.weight_mean.ncols()
    }
    fn params(&self) -> Vec<f64> {
        Vec::new()
    }
}

impl ExactMoments for Blr {
    fn moments_with<T: Scalar>(
        &self,
        params: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(params), m, s)?;
        self.moments(m, s)
    }

    fn moments<T: Scalar>(&self, m: &DVector<T>, s: &DMatrix<T>) -> Result<Moments<T>> {
        check_input::<_, T>(self, None, m, s)?;
        let fm = self.data.features.moments(m, s)?;
        let mu = self.data.weight_mean.map(T::cst);
        let mean = mu.tr_mul(&fm.mean);
        let mut cov = mu.tr_mul(&(&fm.cov * &mu));
        for (a, sigma) in self.data.weight_cov.iter().enumerate() {
            // tr(Σ_a Cov[φ]) + E[φ]ᵀΣ_a E[φ], both symmetric
            let tr = T::dot_real(fm.cov.as_slice(), sigma.as_slice());
            let sm = sigma.map(T::cst) * &fm.mean;
            let v = cov[(a, a)] + tr + fm.mean.dot(&sm);
            // A variance is never negative; rounding of the quadratic forms may be.
            cov[(a, a)] = if v.re() < 0.0 { T::zero() } else { v };
        }
        let io = &fm.io * &mu;
        Ok(Moments { mean, cov, io })
    }
}

impl Evaluate for Blr {
    fn evaluate_with<T: Scalar>(&self, params: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        crate::node::check_params(self, params)?;
        self.evaluate(x)
    }

    /// Mean μ_aᵀφ(x) and latent variance φ(x)ᵀΣ_aφ(x) (no observation noise).
    fn evaluate<T: Scalar>(&self, x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        let phi = self.data.features.values(x);
        let mean = self.data.weight_mean.map(T::cst).tr_mul(&phi);
        let variance = DVector::from_fn(self.output_dim(), |a, _| {
            let sp = self.data.weight_cov[a].map(T::cst) * &phi;
            phi.dot(&sp)
        });
        Ok(Prediction {
            mean,
            variance: Some(variance),
        })
    }
}
