//! The batch forward pass of a [`Pnn`](super::Pnn) (its `Evaluate::evaluate_rows`):
//! every row at once, each layer one matrix product on faer, in f64 or in f32.
//!
//! The sampling planners evaluate a network hundreds of thousands of times a
//! re-plan, and there the products are most of the time. In f32 a product carries
//! twice the lanes of f64 (a 205×200 by 200×200 product took 0.61–0.67 ms against
//! 1.23–1.29 ms in f64 on a 2-core AMD EPYC with AVX2), and planning does not need
//! more: PETS's own code, mbrl-lib and JAX run their networks in float32.
//! [`BatchPrecision::Single`] runs the products and the swish activations in f32 (with an
//! f32 exponential that vectorises, eight lanes where f64 has four); the head's bias,
//! its soft bounds and the output scaling stay f64. Its outputs are the double pass's to float32 rounding accumulated over
//! the layers (about 1e-6 relative at 3×200 units; a test holds them to it).
//!
//! ```
//! use nalgebra::{DMatrix, DVector};
//! use propel::models::{Dense, Pnn, PnnData, BatchPrecision};
//! use propel::node::Evaluate;
//! let layer = |i: usize, o: usize| Dense {
//!     weights: DMatrix::from_fn(i, o, |r, c| ((r * o + c) as f64 * 0.7).sin()),
//!     bias: DVector::from_element(o, 0.1),
//! };
//! let data = PnnData {
//!     layers: vec![layer(2, 30), layer(30, 30), layer(30, 2)],
//!     max_log_var: DVector::from_element(1, 0.5),
//!     min_log_var: DVector::from_element(1, -10.0),
//!     input_mean: DVector::zeros(2),
//!     input_scale: DVector::from_element(2, 1.0),
//!     output_mean: DVector::zeros(1),
//!     output_scale: DVector::from_element(1, 1.0),
//! };
//! let double = Pnn::new(data).unwrap();
//! let single = double.clone().with_batch_precision(BatchPrecision::Single);
//! let xs = DMatrix::from_fn(50, 2, |i, k| (i as f64 * 0.1 - 2.5) * (k as f64 + 1.0));
//! let (m64, _) = double.evaluate_rows(&xs).unwrap();
//! let (m32, _) = single.evaluate_rows(&xs).unwrap();
//! assert!((m64 - m32).amax() < 1e-4);
//! ```

use crate::error::Result;
use crate::linalg::vexp::{Arith, exp_approx, exp_approx_f32};
use crate::linalg::{SimdLevel, SimdTask, dense_mul, run_at};
use crate::models::pnn::Dense;
use faer::traits::ComplexField;
use nalgebra::{DMatrix, RealField};
use serde::{Deserialize, Serialize};

/// The arithmetic of a network's batch forward pass
/// ([`Pnn::with_batch_precision`](super::Pnn::with_batch_precision)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum BatchPrecision {
    /// f64 products: the point forward pass's numbers, up to rounding.
    #[default]
    Double,
    /// f32 products and activations (see the [module docs](self)): about twice as
    /// fast, outputs within about 1e-6 relative of [`BatchPrecision::Double`]'s.
    Single,
}

/// The scalar a batch's activations are computed in: f64 or f32.
pub(crate) trait Activation: RealField + ComplexField + Copy {
    /// v rounded to this scalar.
    fn from_double(v: f64) -> Self;
    /// This value in f64 (exact).
    fn to_double(self) -> f64;
    /// eˣ with the exponential that vectorises in this scalar.
    fn exp_lanes<A: Arith>(x: Self) -> Self;
}

impl Activation for f64 {
    fn from_double(v: f64) -> Self {
        v
    }
    fn to_double(self) -> f64 {
        self
    }
    #[inline(always)]
    fn exp_lanes<A: Arith>(x: Self) -> Self {
        exp_approx::<A>(x)
    }
}

impl Activation for f32 {
    fn from_double(v: f64) -> Self {
        v as f32
    }
    fn to_double(self) -> f64 {
        f64::from(self)
    }
    #[inline(always)]
    fn exp_lanes<A: Arith>(x: Self) -> Self {
        exp_approx_f32::<A>(x)
    }
}

/// The raw head outputs (rows × 2E, f64) of the network of `layers` on standardised
/// inputs `xn` (rows × D), with each layer's weights taken from `weights` in the
/// activations' scalar (the layers' own for f64, their f32 copies for f32) and its
/// biases from `layers`: swish after every layer but the last.
pub(crate) fn forward_rows<'w, T: Activation>(
    weights: impl Iterator<Item = &'w DMatrix<T>>,
    layers: &[Dense],
    xn: DMatrix<T>,
) -> Result<DMatrix<f64>> {
    let simd = SimdLevel::detected();
    let head = layers.len().saturating_sub(1);
    let mut h = xn;
    for (l, (w, layer)) in weights.zip(layers).enumerate() {
        let mut z = dense_mul(&h, w)?;
        if l == head {
            let mut out = z.map(T::to_double);
            for (mut column, &bias) in out.column_iter_mut().zip(layer.bias.iter()) {
                column.add_scalar_mut(bias);
            }
            return Ok(out);
        }
        for (mut column, &bias) in z.column_iter_mut().zip(layer.bias.iter()) {
            run_at(
                simd,
                SwishColumn {
                    z: column.as_mut_slice(),
                    bias: T::from_double(bias),
                },
            );
        }
        h = z;
    }
    Ok(h.map(T::to_double))
}

/// The variances σ²_a of a column of raw head outputs r (in place): s²·exp(l +
/// softplus(v − l)), v = u − softplus(u − r), the soft-bounded log-variance of
/// [`soft_bounded`](super::pnn::soft_bounded) exponentiated and scaled by the output
/// scale s. Since exp(softplus(z)) = 1 + eᶻ it equals s²(eˡ + 1/(e⁻ᵘ + e⁻ʳ)): one
/// exponential a row (vectorised) where the log-variance's form takes three and two
/// logarithms, and no overflow (a huge r gives eᵘ, a huge u gives eʳ).
pub(crate) fn bounded_variances(raw: &mut [f64], upper: f64, lower: f64, scale: f64) {
    run_at(
        SimdLevel::detected(),
        BoundedVariances {
            raw,
            exp_lower: lower.exp(),
            exp_minus_upper: (-upper).exp(),
            scale2: scale * scale,
        },
    );
}

/// The task of [`bounded_variances`].
struct BoundedVariances<'a> {
    raw: &'a mut [f64],
    exp_lower: f64,
    exp_minus_upper: f64,
    scale2: f64,
}

impl SimdTask for BoundedVariances<'_> {
    type Output = ();
    #[inline(always)]
    fn run<A: Arith>(self) {
        for r in self.raw.iter_mut() {
            let bounded = self.exp_lower + 1.0 / (self.exp_minus_upper + exp_approx::<A>(-*r));
            *r = self.scale2 * bounded;
        }
    }
}

/// z ← swish(z + b) over a column of pre-activations, with the exponential that
/// vectorises ([`exp_approx`], [`exp_approx_f32`]: a few ulp from the library's, so
/// the same function as [`swish`](super::pnn::swish)), where libm's scalar exp took a
/// third of a CEM iteration.
struct SwishColumn<'a, T> {
    z: &'a mut [T],
    bias: T,
}

impl<T: Activation> SimdTask for SwishColumn<'_, T> {
    type Output = ();
    #[inline(always)]
    fn run<A: Arith>(self) {
        for v in self.z.iter_mut() {
            let x = *v + self.bias;
            *v = x / (T::one() + T::exp_lanes::<A>(-x));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::bounded_variances;
    use crate::models::pnn::soft_bounded;

    /// The one-exponential form equals exp of the soft-bounded log-variance (to
    /// 1e-13 relative) over raw outputs far outside and inside the bounds, bounds of
    /// either sign and width, and raw values where e⁻ʳ overflows.
    #[test]
    fn one_exponential_variance_is_the_soft_bounded_one() {
        let raws: Vec<f64> = (0..=400).map(|i| -800.0 + 4.0 * i as f64).collect();
        for (upper, lower, scale) in [(0.5, -10.0, 0.1), (3.0, 1.0, 2.0), (-2.0, -2.5, 1.0)] {
            let mut got = raws.clone();
            bounded_variances(&mut got, upper, lower, scale);
            for (r, v) in raws.iter().zip(&got) {
                let want = soft_bounded(*r, upper, lower).exp() * scale * scale;
                assert!(
                    (v - want).abs() <= 1e-13 * want,
                    "r {r}, bounds [{lower}, {upper}]: {v} against {want}"
                );
            }
        }
    }
}
