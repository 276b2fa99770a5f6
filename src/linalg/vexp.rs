//! A branch-free exp that compilers vectorise, for the n×n exponentials of GP moment
//! matching.
//!
//! `f64::exp` is a library call that no compiler vectorises. [`exp_slice`] evaluates
//! exp over a slice with Cody–Waite range reduction (x = r ln 2 + f, |f| ≤ ln 2 / 2)
//! and a degree-13 Taylor polynomial (truncation error < 1e-17 relative), assembling
//! 2^r from the bits, so that the loop compiles to SIMD. The kernel is
//! `#[inline(always)]`, so it takes the instruction set of its caller: callers compile
//! their loops once plainly and once under `#[target_feature(enable = "avx2")]`,
//! chosen at run time.
//! Results agree with `f64::exp` to a few ulp on [−708, 709]; below −708 they are 0.

const LOG2_E: f64 = std::f64::consts::LOG2_E;
const LN2_HI: f64 = 0.693_145_751_953_125;
const LN2_LO: f64 = 1.428_606_820_309_417_2e-6;
/// 1.5·2⁵²: adding it rounds to an integer held in the low mantissa bits.
const SHIFTER: f64 = 6_755_399_441_055_744.0;

/// exp(x) for one value, written to vectorise when inlined into a loop.
#[inline(always)]
pub fn exp_approx(x: f64) -> f64 {
    let xc = x.clamp(-708.0, 709.0);
    let t = xc * LOG2_E + SHIFTER;
    let r = t - SHIFTER;
    let f = xc - r * LN2_HI - r * LN2_LO;
    let mut p = 1.0 / 6_227_020_800.0;
    p = p * f + 1.0 / 479_001_600.0;
    p = p * f + 1.0 / 39_916_800.0;
    p = p * f + 1.0 / 3_628_800.0;
    p = p * f + 1.0 / 362_880.0;
    p = p * f + 1.0 / 40_320.0;
    p = p * f + 1.0 / 5_040.0;
    p = p * f + 1.0 / 720.0;
    p = p * f + 1.0 / 120.0;
    p = p * f + 1.0 / 24.0;
    p = p * f + 1.0 / 6.0;
    p = p * f + 0.5;
    p = p * f + 1.0;
    p = p * f + 1.0;
    let scale = f64::from_bits(t.to_bits().wrapping_add(1023) << 52);
    let y = p * scale;
    if x < -708.0 { 0.0 } else { y }
}

/// Replaces every entry of `xs` by its exponential.
#[inline(always)]
pub fn exp_slice(xs: &mut [f64]) {
    for x in xs.iter_mut() {
        *x = exp_approx(*x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_std_exp() {
        let mut worst = 0.0f64;
        let mut x = -707.9;
        while x < 708.0 {
            let rel = (exp_approx(x) - x.exp()).abs() / x.exp();
            worst = worst.max(rel);
            x += 0.0137;
        }
        assert!(worst < 4e-16, "worst relative error {worst}");
        assert_eq!(exp_approx(-1000.0), 0.0);
        assert_eq!(exp_approx(0.0), 1.0);
    }
}
