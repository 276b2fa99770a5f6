//! The scalar trait that every numerical kernel is generic over.
//!
//! Kernels in propel are written once, for any `T: Scalar`. Evaluated with `f64` they
//! give values; evaluated with the dual numbers of [`num_dual`] they give exact
//! derivatives in the same pass. [`Scalar`] is deliberately small: it is nalgebra's
//! `RealField` (so nalgebra's matrices, products and factorisations work on it) plus
//! a constructor from `f64` and access to the real part, and a few hot operations
//! with a generic default that `f64` runs faster (dot products with constants, the
//! sparse GPs' Gram matrices and triangular solves).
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

use nalgebra::{DMatrix, RealField};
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

    /// f(x) for a function f known only in f64 (erf, the normal CDF): `f0`, `f1` and
    /// `f2` are f(x), f′(x) and f″(x) at the real part x; dual numbers carry the
    /// derivatives by the chain rule (second order for hyper-duals).
    fn lift(self, f0: f64, f1: f64, f2: f64) -> Self;

    /// Σᵢ aᵢ bᵢ for constants b: the inner loop of kernels that multiply by a fixed
    /// (data) vector. Dual numbers accumulate their derivative vector directly.
    #[inline]
    fn dot_real(a: &[Self], b: &[f64]) -> Self {
        a.iter()
            .zip(b)
            .fold(Self::zero(), |acc, (x, y)| acc + *x * Self::cst(*y))
    }

    /// L⁻¹B for the lower triangle of `l` (the upper is not read), or `None` when L
    /// has a zero on its diagonal or the shapes do not conform: the triangular solves
    /// with many right sides of the sparse GPs' statistics. `f64` runs them on faer
    /// ([`solve_lower`](crate::linalg::solve_lower)).
    fn solve_lower(l: &DMatrix<Self>, b: &DMatrix<Self>) -> Option<DMatrix<Self>> {
        (l.is_square() && l.nrows() == b.nrows())
            .then(|| l.solve_lower_triangular(b))
            .flatten()
    }

    /// V Vᵀ, the Gram matrix of the rows of `v`. `f64` runs it on faer
    /// ([`gram_rows`](crate::linalg::gram_rows)).
    fn gram_rows(v: &DMatrix<Self>) -> DMatrix<Self> {
        v * v.transpose()
    }
}

impl Scalar for f64 {
    #[inline]
    fn re(&self) -> f64 {
        *self
    }

    #[inline]
    fn lift(self, f0: f64, _f1: f64, _f2: f64) -> Self {
        f0
    }

    /// With independent accumulators ([`dot`](crate::linalg::vexp::dot)), so that
    /// the additions vectorise instead of waiting on each other.
    #[inline]
    fn dot_real(a: &[Self], b: &[f64]) -> Self {
        crate::linalg::vexp::dot::<crate::linalg::vexp::Unfused>(a, b)
    }

    fn solve_lower(l: &DMatrix<Self>, b: &DMatrix<Self>) -> Option<DMatrix<Self>> {
        crate::linalg::solve_lower(l, b).ok().flatten()
    }

    fn gram_rows(v: &DMatrix<Self>) -> DMatrix<Self> {
        crate::linalg::gram_rows(v)
    }
}

impl Scalar for Dual64 {
    #[inline]
    fn re(&self) -> f64 {
        self.re
    }

    #[inline]
    fn lift(self, f0: f64, f1: f64, _f2: f64) -> Self {
        Dual64::new(f0, self.eps * f1)
    }
}

impl<const N: usize> Scalar for DualSVec64<N> {
    #[inline]
    fn re(&self) -> f64 {
        self.re
    }

    #[inline]
    fn lift(self, f0: f64, f1: f64, _f2: f64) -> Self {
        DualSVec64::new(f0, self.eps * f1)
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

    #[inline]
    fn lift(self, f0: f64, f1: f64, f2: f64) -> Self {
        HyperDualSVec64::new(
            f0,
            self.eps1 * f1,
            self.eps2 * f1,
            self.eps1eps2 * f1 + (&self.eps1 * &self.eps2) * f2,
        )
    }
}

/// Φ(x), the standard normal CDF, over any scalar.
pub fn normal_cdf<T: Scalar>(x: T) -> T {
    let v = x.re();
    let pdf = (-0.5 * v * v).exp() / (2.0 * std::f64::consts::PI).sqrt();
    x.lift(
        0.5 * libm::erfc(-v / std::f64::consts::SQRT_2),
        pdf,
        -v * pdf,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::HyperDualSVec64;

    #[test]
    fn normal_cdf_carries_first_and_second_derivatives() {
        let x: f64 = 0.7;
        let pdf = (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let d = normal_cdf(Dual64::from_re(x).derivative());
        assert!((d.re - 0.758_036_347_776_926_9).abs() < 1e-12);
        assert!((d.eps - pdf).abs() < 1e-15);
        let h = HyperDualSVec64::<1, 1>::new(
            x,
            num_dual::Derivative::some(nalgebra::SVector::from([1.0])),
            num_dual::Derivative::some(nalgebra::SMatrix::from([[1.0]])),
            num_dual::Derivative::none(),
        );
        let y = normal_cdf(h);
        let second = y
            .eps1eps2
            .unwrap_generic(nalgebra::Const::<1>, nalgebra::Const::<1>)[(0, 0)];
        assert!((second + x * pdf).abs() < 1e-15);
    }
}
