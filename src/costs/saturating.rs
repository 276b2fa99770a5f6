//! The saturating cost c(x) = 1 − exp(−½ (x − z)ᵀ W (x − z)) (pilco's lossSat).

use crate::belief::Moments;
use crate::error::{Error, Result};
use crate::node::{Evaluate, ExactMoments, Node, Prediction, check_input, check_point};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Variances below this are reported as exactly 0 (pilco-matlab's clamp).
pub const VARIANCE_FLOOR: f64 = 1e-12;

/// c(x) = 1 − exp(−½ (x − z)ᵀ W (x − z)), with exact moments under x ~ N(m, s):
///
/// * A = W (I + sW)⁻¹, E\[c\] = 1 − |I + sW|^{-½} exp(−½ (m − z)ᵀ A (m − z))
/// * Var\[c\] = |I + 2sW|^{-½} exp(−(m − z)ᵀ W (I + 2sW)⁻¹ (m − z)) − (1 − E\[c\])²,
///   set to 0 below 1e-12 (the value only: derivatives are those of the formula, as
///   pilco-matlab's)
/// * Σ⁻¹Cov\[x, c\] = (1 − E\[c\]) A (m − z).
///
/// No parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SaturatingCost {
    /// Target z.
    pub target: DVector<f64>,
    /// Symmetric PSD weight W.
    pub weight: DMatrix<f64>,
}

impl SaturatingCost {
    /// Validates sizes, finiteness and symmetry of W.
    pub fn new(target: DVector<f64>, weight: DMatrix<f64>) -> Result<Self> {
        super::check_target_weight("SaturatingCost", &target, &weight)?;
        Ok(SaturatingCost { target, weight })
    }

    /// The point cost c(x).
    pub fn eval(&self, x: &DVector<f64>) -> f64 {
        let r = x - &self.target;
        1.0 - (-0.5 * r.dot(&(&self.weight * &r))).exp()
    }
}

/// The saturating-cost moments for target `z` and weight `w` (any scalar).
pub(crate) fn saturating_moments<T: Scalar>(
    z: &DVector<T>,
    w: &DMatrix<T>,
    m: &DVector<T>,
    s: &DMatrix<T>,
) -> Result<Moments<T>> {
    let d = m.len();
    let eye = DMatrix::<T>::identity(d, d);
    let r = m - z;
    let singular = || Error::invalid("input covariance", "I + sW is singular");
    // A = W (I + sW)⁻¹, computed as ((I + Ws)⁻¹ W)ᵀ.
    let lu1 = (&eye + w * s).lu();
    let a = lu1.solve(w).ok_or_else(singular)?.transpose();
    let det1 = (&eye + s * w).determinant();
    let lu2 = (&eye + w * s * T::cst(2.0)).lu();
    let b = lu2.solve(w).ok_or_else(singular)?.transpose(); // W (I + 2sW)⁻¹
    let det2 = (&eye + s * w * T::cst(2.0)).determinant();
    if det1.re() <= 0.0 || det2.re() <= 0.0 {
        return Err(singular());
    }
    let one_minus_l = (-(r.dot(&(&a * &r))) * T::cst(0.5)).exp() / det1.sqrt();
    let mean = T::one() - one_minus_l;
    let r2 = (-(r.dot(&(&b * &r)))).exp() / det2.sqrt();
    let mut var = r2 - one_minus_l * one_minus_l;
    if var.re() < VARIANCE_FLOOR {
        var -= T::cst(var.re());
    }
    let io = DMatrix::from_column_slice(d, 1, ((&a * &r) * one_minus_l).as_slice());
    Ok(Moments {
        mean: DVector::from_element(1, mean),
        cov: DMatrix::from_element(1, 1, var),
        io,
    })
}

impl Node for SaturatingCost {
    fn name(&self) -> &'static str {
        "SaturatingCost"
    }
    fn input_dim(&self) -> usize {
        self.target.len()
    }
    fn output_dim(&self) -> usize {
        1
    }
    fn params(&self) -> Vec<f64> {
        Vec::new()
    }
}

impl ExactMoments for SaturatingCost {
    fn moments_with<T: Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(p), m, s)?;
        saturating_moments(&self.target.map(T::cst), &self.weight.map(T::cst), m, s)
    }
}

impl Evaluate for SaturatingCost {
    fn evaluate_with<T: Scalar>(&self, _p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        let r = x - self.target.map(T::cst);
        let q = r.dot(&(self.weight.map(T::cst) * &r));
        Ok(Prediction::point(DVector::from_element(
            1,
            T::one() - (-q * T::cst(0.5)).exp(),
        )))
    }
}
