//! The scalar trait that every numerical kernel is generic over.
//!
//! Kernels in propel are written once, for any `T: Scalar`. Evaluated with `f64` they
//! give values; evaluated with the dual numbers of [`num_dual`] they give exact
//! derivatives in the same pass. [`Scalar`] is deliberately small: it is nalgebra's
//! `RealField` (so nalgebra's matrices, products and factorisations work on it) plus
//! a constructor from `f64` and access to the real part.
//!
//! ```
//! use propel::scalar::Scalar;
//! use num_dual::Dual64;
//!
//! fn bump<T: Scalar>(x: T) -> T {
//!     (-(x * x) * T::cst(0.5)).exp()
//! }
//! let y = bump(Dual64::from_re(1.0).derivative());
//! assert!((y.re - (-0.5f64).exp()).abs() < 1e-15);
//! assert!((y.eps + (-0.5f64).exp()).abs() < 1e-15); // d/dx = -x exp(-x^2/2)
//! ```

use nalgebra::RealField;
use num_dual::{Dual64, DualSVec64, HyperDualSVec64};

/// A real number type that kernels are written over: `f64` or a dual number.
pub trait Scalar: RealField + Copy + From<f64> {
    /// The real (value) part.
    fn re(&self) -> f64;

    /// A constant: `T::cst(x)` has value `x` and zero derivative.
    #[inline]
    fn cst(x: f64) -> Self {
        Self::from(x)
    }

    /// Σᵢ aᵢ bᵢ for constants b: the inner loop of kernels that multiply by a fixed
    /// (data) vector. Dual numbers accumulate their derivative vector directly.
    #[inline]
    fn dot_real(a: &[Self], b: &[f64]) -> Self {
        a.iter()
            .zip(b)
            .fold(Self::zero(), |acc, (x, y)| acc + *x * Self::cst(*y))
    }
}

impl Scalar for f64 {
    #[inline]
    fn re(&self) -> f64 {
        *self
    }
}

impl Scalar for Dual64 {
    #[inline]
    fn re(&self) -> f64 {
        self.re
    }
}

impl<const N: usize> Scalar for DualSVec64<N> {
    #[inline]
    fn re(&self) -> f64 {
        self.re
    }

    fn dot_real(a: &[Self], b: &[f64]) -> Self {
        let mut re = 0.0;
        let mut eps = nalgebra::SVector::<f64, N>::zeros();
        let mut any = false;
        for (x, &y) in a.iter().zip(b) {
            re += x.re * y;
            if let Some(e) = &x.eps.0 {
                eps.axpy(y, e, 1.0);
                any = true;
            }
        }
        let eps = if any { Some(eps) } else { None };
        DualSVec64::new(re, num_dual::Derivative::new(eps))
    }
}

impl<const M: usize, const N: usize> Scalar for HyperDualSVec64<M, N> {
    #[inline]
    fn re(&self) -> f64 {
        self.re
    }
}
