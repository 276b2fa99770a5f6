//! Vectorisable kernels for the n×n exponentials of GP moment matching: a branch-free
//! exp and reductions with independent accumulators.
//!
//! `f64::exp` is a library call that no compiler vectorises. [`exp_approx`] uses
//! Cody–Waite range reduction (x = r ln 2 + f, |f| ≤ ln 2 / 2), a degree-11 polynomial
//! fitted to exp on that interval, evaluated by Estrin's scheme (approximation error
//! 4e-18 relative; short dependency chains) and assembles 2^r from the bits, so that loops over it compile to
//! SIMD. Results agree with `f64::exp` to a few ulp on [−708, 709]; below −708 they
//! are 0. Every kernel is `#[inline(always)]` and generic over [`Arith`], so it takes the
//! instruction set of its caller: a [`SimdTask`](super::SimdTask) built from them runs
//! plainly ([`Unfused`]) or compiled for AVX2 or AVX-512 ([`Fused`]), chosen at run
//! time by [`run_at`](super::run_at).

use super::SimdLevel;

pub(crate) const LOG2_E: f64 = std::f64::consts::LOG2_E;
pub(crate) const LN2_HI: f64 = 0.693_145_751_953_125;
pub(crate) const LN2_LO: f64 = 1.428_606_820_309_417_2e-6;
/// Coefficients c_k of the degree-11 polynomial (c_0 = c_1 = 1), a Chebyshev fit of
/// exp on [−ln 2/2, ln 2/2] computed with 40-digit arithmetic (mpmath `chebyfit`).
pub(crate) const C: [f64; 12] = [
    1.0,
    1.0,
    0.5000000000000019,
    0.1666666666666668,
    0.04166666666648795,
    0.008333333333319589,
    0.0013888888952352863,
    0.00019841269890076403,
    2.4801485441561313e-05,
    2.755724088722987e-06,
    2.763265472252779e-07,
    2.5110049204818658e-08,
];
/// 1.5·2⁵²: adding it rounds to an integer held in the low mantissa bits.
pub(crate) const SHIFTER: f64 = 6_755_399_441_055_744.0;

/// How a·b + c is evaluated.
pub trait Arith: Copy {
    /// The instruction set the caller runs compiled for, so that kernels with an
    /// intrinsics version of their own (see [`exp_row`](super::exp_row)) may use it.
    const LEVEL: SimdLevel;
    /// a·b + c.
    fn mul_add(a: f64, b: f64, c: f64) -> f64;
    /// a·b + c in f32.
    fn mul_add_f32(a: f32, b: f32, c: f32) -> f32;
}

/// Fused multiply-add (only for code compiled with the `fma` target feature).
#[derive(Debug, Clone, Copy)]
pub struct Fused;

/// Fused multiply-add in code compiled for AVX-512: [`Fused`] arithmetic, and kernels
/// with an AVX-512 intrinsics version run it (where the processor has AVX-512).
#[derive(Debug, Clone, Copy)]
pub struct Fused512;

/// Separate multiply and add (any processor).
#[derive(Debug, Clone, Copy)]
pub struct Unfused;

impl Arith for Fused {
    const LEVEL: SimdLevel = SimdLevel::Avx2;
    #[inline(always)]
    fn mul_add(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }
    #[inline(always)]
    fn mul_add_f32(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

impl Arith for Fused512 {
    const LEVEL: SimdLevel = SimdLevel::Avx512;
    #[inline(always)]
    fn mul_add(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }
    #[inline(always)]
    fn mul_add_f32(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

impl Arith for Unfused {
    const LEVEL: SimdLevel = SimdLevel::Scalar;
    #[inline(always)]
    fn mul_add(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
    #[inline(always)]
    fn mul_add_f32(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}

/// exp(x) for one value, written to vectorise when inlined into a loop.
#[inline(always)]
pub fn exp_approx<A: Arith>(x: f64) -> f64 {
    let xc = x.clamp(-708.0, 709.0);
    let t = A::mul_add(xc, LOG2_E, SHIFTER);
    let r = t - SHIFTER;
    let f = A::mul_add(-r, LN2_LO, A::mul_add(-r, LN2_HI, xc));
    // Estrin on a degree-11 Chebyshev fit of exp on [−ln 2/2, ln 2/2] (relative error
    // 4e-18 before rounding), in pairs.
    let f2 = f * f;
    let f4 = f2 * f2;
    let f8 = f4 * f4;
    let p01 = f + 1.0;
    let p23 = A::mul_add(f, C[3], C[2]);
    let p45 = A::mul_add(f, C[5], C[4]);
    let p67 = A::mul_add(f, C[7], C[6]);
    let p89 = A::mul_add(f, C[9], C[8]);
    let p1011 = A::mul_add(f, C[11], C[10]);
    let p03 = A::mul_add(f2, p23, p01);
    let p47 = A::mul_add(f2, p67, p45);
    let p811 = A::mul_add(f2, p1011, p89);
    let p07 = A::mul_add(f4, p47, p03);
    let p = A::mul_add(f8, p811, p07);
    let scale = f64::from_bits(t.to_bits().wrapping_add(1023) << 52);
    let y = p * scale;
    if x < -708.0 { 0.0 } else { y }
}

/// 1.5·2²³: adding it to an f32 rounds to an integer held in the low mantissa bits.
const SHIFTER_F32: f32 = 12_582_912.0;

/// exp(x) in f32 for one value, written to vectorise when inlined into a loop: the
/// same range reduction as [`exp_approx`] in f32 (ln 2 split as 0.693359375 −
/// 2.12194440e-4, exact products with r), then the degree-7 Taylor polynomial on
/// |f| ≤ ln 2/2 (truncation error 7e-9 relative, below float32's half ulp) by
/// Estrin's scheme. Agrees
/// with `f32::exp` to a few ulp on [−87.3, 88.3]; below −87.3 it is 0, above 88.3 it
/// is e^88.3 (x is clamped there, as [`exp_approx`] clamps at 709).
#[inline(always)]
pub fn exp_approx_f32<A: Arith>(x: f32) -> f32 {
    const LN2_HI_F32: f32 = 0.693_359_4;
    const LN2_LO_F32: f32 = -2.121_944_4e-4;
    let xc = x.clamp(-87.3, 88.3);
    let t = A::mul_add_f32(xc, std::f32::consts::LOG2_E, SHIFTER_F32);
    let r = t - SHIFTER_F32;
    let f = A::mul_add_f32(-r, LN2_LO_F32, A::mul_add_f32(-r, LN2_HI_F32, xc));
    // Estrin in pairs (short dependency chains: the loops that call it are bound by
    // its latency, not by its arithmetic).
    let f2 = f * f;
    let f4 = f2 * f2;
    let p01 = f + 1.0;
    let p23 = A::mul_add_f32(f, 1.0 / 6.0, 0.5);
    let p45 = A::mul_add_f32(f, 1.0 / 120.0, 1.0 / 24.0);
    let p67 = A::mul_add_f32(f, 1.0 / 5040.0, 1.0 / 720.0);
    let p03 = A::mul_add_f32(f2, p23, p01);
    let p47 = A::mul_add_f32(f2, p67, p45);
    let p = A::mul_add_f32(f4, p47, p03);
    let scale = f32::from_bits(t.to_bits().wrapping_add(127) << 23);
    let y = p * scale;
    if x < -87.3 { 0.0 } else { y }
}

/// Replaces every entry of `xs` by its exponential.
#[inline(always)]
pub fn exp_slice<A: Arith>(xs: &mut [f64]) {
    for x in xs.iter_mut() {
        *x = exp_approx::<A>(*x);
    }
}

/// Σ xs: 32 independent accumulators (four vectors of eight, so that the additions
/// overlap instead of waiting on each other's latency), then eight, then the rest.
#[inline(always)]
pub fn sum(xs: &[f64]) -> f64 {
    let mut wide = [0.0; 32];
    let chunks = xs.chunks_exact(32);
    let rest = chunks.remainder();
    for c in chunks {
        for k in 0..32 {
            wide[k] += c[k];
        }
    }
    let mut acc = [0.0; 8];
    for q in wide.chunks_exact(8) {
        for k in 0..8 {
            acc[k] += q[k];
        }
    }
    let chunks = rest.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for k in 0..8 {
            acc[k] += c[k];
        }
    }
    let mut s = acc.iter().sum::<f64>();
    for x in rest {
        s += x;
    }
    s
}

/// Σ xs·ys over the common length: 32 independent accumulators (four vectors of
/// eight, so that the fused multiply-adds of one dot overlap instead of waiting on
/// each other's latency), then eight, then the rest.
#[inline(always)]
pub fn dot<A: Arith>(xs: &[f64], ys: &[f64]) -> f64 {
    let n = xs.len().min(ys.len());
    let (xs, ys) = (&xs[..n], &ys[..n]);
    let mut wide = [0.0; 32];
    let (xc, yc) = (xs.chunks_exact(32), ys.chunks_exact(32));
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (a, b) in xc.zip(yc) {
        for k in 0..32 {
            wide[k] = A::mul_add(a[k], b[k], wide[k]);
        }
    }
    let mut acc = [0.0; 8];
    for q in wide.chunks_exact(8) {
        for k in 0..8 {
            acc[k] += q[k];
        }
    }
    let (xc, yc) = (xr.chunks_exact(8), yr.chunks_exact(8));
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (a, b) in xc.zip(yc) {
        for k in 0..8 {
            acc[k] = A::mul_add(a[k], b[k], acc[k]);
        }
    }
    let mut s = acc.iter().sum::<f64>();
    for (a, b) in xr.iter().zip(yr) {
        s += a * b;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Within 3 float32 ulp (4e-7 relative) of the exponential computed in f64, on
    /// the whole range and on both arithmetics; 0 below the range.
    #[test]
    fn single_precision_exp_matches_the_double_exp() {
        let mut worst = 0.0f64;
        let mut x = -87.29f32;
        while x < 88.3 {
            let want = f64::from(x).exp();
            for got in [exp_approx_f32::<Unfused>(x), exp_approx_f32::<Fused>(x)] {
                worst = worst.max((f64::from(got) - want).abs() / want);
            }
            x += 0.0137;
        }
        assert!(worst < 4e-7, "worst relative error {worst}");
        assert_eq!(exp_approx_f32::<Unfused>(-90.0), 0.0);
        assert_eq!(exp_approx_f32::<Unfused>(0.0), 1.0);
        assert!(exp_approx_f32::<Unfused>(1e6).is_finite());
    }

    #[test]
    fn matches_std_exp() {
        let mut worst = 0.0f64;
        let mut x = -707.9;
        while x < 708.0 {
            let rel = (exp_approx::<Unfused>(x) - x.exp()).abs() / x.exp();
            worst = worst.max(rel);
            x += 0.0137;
        }
        assert!(worst < 1e-15, "worst relative error {worst}");
        assert_eq!(exp_approx::<Unfused>(-1000.0), 0.0);
        assert_eq!(exp_approx::<Unfused>(0.0), 1.0);
    }

    #[test]
    fn reductions() {
        let x: Vec<f64> = (0..29).map(|i| i as f64).collect();
        assert_eq!(sum(&x), 406.0);
        let long: Vec<f64> = (0..75).map(|i| i as f64).collect();
        assert_eq!(sum(&long), 2775.0);
        for n in [0, 7, 29, 32, 75] {
            let y: Vec<f64> = (0..n).map(|i| i as f64).collect();
            assert_eq!(
                dot::<Unfused>(&y, &y),
                (0..n).map(|i| (i * i) as f64).sum::<f64>()
            );
        }
    }
}
