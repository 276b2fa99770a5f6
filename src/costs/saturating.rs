//! The saturating cost c(x) = 1 − exp(−½ (x − z)ᵀ W (x − z)) (pilco's lossSat).

use crate::belief::{Gaussian, Moments};
use crate::derivatives::{InputAdjoint, MomentAdjoint, check_adjoint_shape};
use crate::error::{Error, Result};
use crate::linalg::symmetrise;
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

/// The pieces of the saturating-cost moments for target z and weight W at N(m, s):
/// r = m − z, A = W (I + sW)⁻¹, A₂ = W (I + 2sW)⁻¹, L = 1 − E\[c\] and
/// R₂ = E\[(1 − c)²\].
struct Parts<T: Scalar> {
    r: DVector<T>,
    a: DMatrix<T>,
    a2: DMatrix<T>,
    l: T,
    r2: T,
}

impl<T: Scalar> Parts<T> {
    fn new(z: &DVector<T>, w: &DMatrix<T>, m: &DVector<T>, s: &DMatrix<T>) -> Result<Self> {
        let d = m.len();
        let eye = DMatrix::<T>::identity(d, d);
        let r = m - z;
        let singular = || Error::invalid("input covariance", "I + sW is singular");
        // A = W (I + sW)⁻¹, computed as ((I + Ws)⁻¹ W)ᵀ.
        let lu1 = (&eye + w * s).lu();
        let a = lu1.solve(w).ok_or_else(singular)?.transpose();
        let det1 = (&eye + s * w).determinant();
        let lu2 = (&eye + w * s * T::cst(2.0)).lu();
        let a2 = lu2.solve(w).ok_or_else(singular)?.transpose();
        let det2 = (&eye + s * w * T::cst(2.0)).determinant();
        if det1.re() <= 0.0 || det2.re() <= 0.0 {
            return Err(singular());
        }
        let l = (-(r.dot(&(&a * &r))) * T::cst(0.5)).exp() / det1.sqrt();
        let r2 = (-(r.dot(&(&a2 * &r)))).exp() / det2.sqrt();
        Ok(Parts { r, a, a2, l, r2 })
    }

    fn moments(&self) -> Moments<T> {
        let mut var = self.r2 - self.l * self.l;
        if var.re() < VARIANCE_FLOOR {
            var -= T::cst(var.re());
        }
        let d = self.r.len();
        let io = DMatrix::from_column_slice(d, 1, ((&self.a * &self.r) * self.l).as_slice());
        Moments {
            mean: DVector::from_element(1, T::one() - self.l),
            cov: DMatrix::from_element(1, 1, var),
            io,
        }
    }
}

/// The saturating-cost moments for target `z` and weight `w` (any scalar).
pub(crate) fn saturating_moments<T: Scalar>(
    z: &DVector<T>,
    w: &DMatrix<T>,
    m: &DVector<T>,
    s: &DMatrix<T>,
) -> Result<Moments<T>> {
    Ok(Parts::new(z, w, m, s)?.moments())
}

/// The saturating cost's moments with what their reverse-mode derivative needs
/// (pilco-matlab's lossSat derivatives, applied to an output adjoint).
#[derive(Debug)]
pub(crate) struct SaturatingAdjoint {
    moments: Moments<f64>,
    /// L = 1 − E\[c\], R₂ and a = A r, a₂ = A₂ r, with A and A₂.
    l: f64,
    r2: f64,
    a: DMatrix<f64>,
    a2: DMatrix<f64>,
    ar: DVector<f64>,
    a2r: DVector<f64>,
}

impl SaturatingAdjoint {
    /// The moments and the adjoint's data at N(m, s).
    pub(crate) fn new(
        z: &DVector<f64>,
        w: &DMatrix<f64>,
        m: &DVector<f64>,
        s: &DMatrix<f64>,
    ) -> Result<Self> {
        let p = Parts::new(z, w, m, s)?;
        Ok(SaturatingAdjoint {
            moments: p.moments(),
            l: p.l,
            r2: p.r2,
            ar: &p.a * &p.r,
            a2r: &p.a2 * &p.r,
            a: p.a,
            a2: p.a2,
        })
    }

    /// (m̄, s̄) for the output adjoint (M̄, V̄, C̄), s̄ not yet symmetrised:
    ///
    /// * ∂L/∂m = −L a, ∂L/∂s = ½L (a aᵀ − A);
    /// * ∂log R₂/∂m = −2a₂, ∂log R₂/∂s = 2a₂a₂ᵀ − A₂ (Var = R₂ − L², the formula's
    ///   derivatives below the variance floor too, as pilco-matlab);
    /// * C = L a: ∂C/∂m = L(A − a aᵀ), and ∂A/∂s_kl = −A e_k e_lᵀ A.
    pub(crate) fn apply(
        &self,
        mean_bar: f64,
        var_bar: f64,
        io_bar: &DVector<f64>,
    ) -> (DVector<f64>, DMatrix<f64>) {
        let (l, a) = (self.l, &self.ar);
        let aat = a * a.transpose();
        let dl_ds = (&aat - &self.a) * (0.5 * l);
        let ca = io_bar.dot(a);
        let a_c = &self.a * io_bar;
        // E[c] = 1 − L.
        let mut m_bar = a * (mean_bar * l);
        let mut s_bar = &dl_ds * (-mean_bar);
        // Var = R₂ − L².
        m_bar += (&self.a2r * (-2.0 * self.r2) + a * (2.0 * l * l)) * var_bar;
        s_bar += ((&self.a2r * self.a2r.transpose() * 2.0 - &self.a2) * self.r2
            - &dl_ds * (2.0 * l))
            * var_bar;
        // C = L a.
        m_bar += (&a_c - a * ca) * l;
        s_bar += &dl_ds * ca - &a_c * a.transpose() * l;
        (m_bar, s_bar)
    }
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

    /// The hand-derived adjoint (pilco-matlab's lossSat derivatives applied to the
    /// output adjoint).
    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        Some(
            check_input(self, params, input.mean(), input.cov())
                .and_then(|()| {
                    SaturatingAdjoint::new(&self.target, &self.weight, input.mean(), input.cov())
                })
                .map(|a| Box::new(a) as Box<dyn MomentAdjoint>),
        )
    }
}

impl MomentAdjoint for SaturatingAdjoint {
    fn moments(&self) -> &Moments<f64> {
        &self.moments
    }

    fn vjp(&self, bar: &Moments<f64>) -> Result<InputAdjoint> {
        check_adjoint_shape(&self.moments, bar)?;
        let (mean, mut cov) =
            self.apply(bar.mean[0], bar.cov[(0, 0)], &bar.io.column(0).into_owned());
        symmetrise(&mut cov);
        Ok(InputAdjoint {
            mean,
            cov,
            params: DVector::zeros(0),
        })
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
