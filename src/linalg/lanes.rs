//! Vector registers of f64 lanes for the intrinsics kernels: one small trait,
//! [`Lanes`], implemented for AVX2 ([`Avx2`], four lanes) and AVX-512 ([`Avx512`],
//! eight), so that a kernel is written once, generic over it, and compiled inside a
//! `#[target_feature]` entry point per instruction set (as
//! [`exp_row`](super::exp_row)'s is). Every operation is `#[inline(always)]` and
//! `unsafe`: it may only run on a processor with the instruction set, and the memory
//! operations read and write through raw pointers.
//!
//! Only the operations the kernels use are here; each is one or two instructions, and
//! the two implementations compute the same values lane for lane (NaN included: `min`
//! and `max` return their second operand when one is NaN on both).

use core::arch::x86_64::*;

/// A register of [`N`](Lanes::N) f64 lanes and its lane mask.
///
/// # Safety
/// Every method needs a processor with the implementation's instruction set, and the
/// memory methods need every lane in their mask to be valid to read (or write) at
/// `p + lane`; lanes outside the mask are neither read nor written and cannot fault.
pub(crate) trait Lanes: Copy {
    /// The register.
    type V: Copy;
    /// A set of lanes.
    type M: Copy;
    /// Lanes per register.
    const N: usize;
    /// The first `min(rest, N)` lanes.
    unsafe fn first(rest: usize) -> Self::M;
    /// Every lane x.
    unsafe fn splat(x: f64) -> Self::V;
    /// a + b.
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V;
    /// a − b.
    unsafe fn sub(a: Self::V, b: Self::V) -> Self::V;
    /// a·b.
    unsafe fn mul(a: Self::V, b: Self::V) -> Self::V;
    /// a·b + c, fused.
    unsafe fn fmadd(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// c − a·b, fused.
    unsafe fn fnmadd(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// min(a, b), b where either is NaN.
    unsafe fn min(a: Self::V, b: Self::V) -> Self::V;
    /// max(a, b), b where either is NaN.
    unsafe fn max(a: Self::V, b: Self::V) -> Self::V;
    /// v in the lanes of `m`, 0 elsewhere.
    unsafe fn keep(m: Self::M, v: Self::V) -> Self::V;
    /// y where x < `below` is false (NaN included), 0 where it is true.
    unsafe fn zero_where_below(x: Self::V, below: f64, y: Self::V) -> Self::V;
    /// 2^r for the integers r held in the low mantissa bits of `t` (t = r + 1.5·2⁵²):
    /// the bits (t + 1023) << 52.
    unsafe fn pow2(t: Self::V) -> Self::V;
    /// The lanes of `m` from `p`, 0 elsewhere.
    unsafe fn load(m: Self::M, p: *const f64) -> Self::V;
    /// Every lane from `p`.
    unsafe fn load_all(p: *const f64) -> Self::V;
    /// The lanes of `m` of `v` to `p`.
    unsafe fn store(m: Self::M, p: *mut f64, v: Self::V);
    /// Every lane of `v` to `p`.
    unsafe fn store_all(p: *mut f64, v: Self::V);
    /// The sum of the lanes.
    unsafe fn reduce_add(v: Self::V) -> f64;
}

/// 256-bit AVX2 with FMA: four lanes, a mask as all-ones lanes of an integer register.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx2;

/// 512-bit AVX-512 F/DQ/VL: eight lanes, a mask register.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx512;

// SAFETY (every body below): the trait's contract, which the callers uphold.
impl Lanes for Avx2 {
    type V = __m256d;
    type M = __m256i;
    const N: usize = 4;
    #[inline(always)]
    unsafe fn first(rest: usize) -> __m256i {
        let rest = rest.min(4) as i64;
        unsafe { _mm256_cmpgt_epi64(_mm256_set1_epi64x(rest), _mm256_setr_epi64x(0, 1, 2, 3)) }
    }
    #[inline(always)]
    unsafe fn splat(x: f64) -> __m256d {
        unsafe { _mm256_set1_pd(x) }
    }
    #[inline(always)]
    unsafe fn add(a: __m256d, b: __m256d) -> __m256d {
        unsafe { _mm256_add_pd(a, b) }
    }
    #[inline(always)]
    unsafe fn sub(a: __m256d, b: __m256d) -> __m256d {
        unsafe { _mm256_sub_pd(a, b) }
    }
    #[inline(always)]
    unsafe fn mul(a: __m256d, b: __m256d) -> __m256d {
        unsafe { _mm256_mul_pd(a, b) }
    }
    #[inline(always)]
    unsafe fn fmadd(a: __m256d, b: __m256d, c: __m256d) -> __m256d {
        unsafe { _mm256_fmadd_pd(a, b, c) }
    }
    #[inline(always)]
    unsafe fn fnmadd(a: __m256d, b: __m256d, c: __m256d) -> __m256d {
        unsafe { _mm256_fnmadd_pd(a, b, c) }
    }
    #[inline(always)]
    unsafe fn min(a: __m256d, b: __m256d) -> __m256d {
        unsafe { _mm256_min_pd(a, b) }
    }
    #[inline(always)]
    unsafe fn max(a: __m256d, b: __m256d) -> __m256d {
        unsafe { _mm256_max_pd(a, b) }
    }
    #[inline(always)]
    unsafe fn keep(m: __m256i, v: __m256d) -> __m256d {
        unsafe { _mm256_and_pd(_mm256_castsi256_pd(m), v) }
    }
    #[inline(always)]
    unsafe fn zero_where_below(x: __m256d, below: f64, y: __m256d) -> __m256d {
        unsafe { _mm256_andnot_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(x, _mm256_set1_pd(below)), y) }
    }
    #[inline(always)]
    unsafe fn pow2(t: __m256d) -> __m256d {
        unsafe {
            let bits = _mm256_add_epi64(_mm256_castpd_si256(t), _mm256_set1_epi64x(1023));
            _mm256_castsi256_pd(_mm256_slli_epi64::<52>(bits))
        }
    }
    #[inline(always)]
    unsafe fn load(m: __m256i, p: *const f64) -> __m256d {
        unsafe { _mm256_maskload_pd(p, m) }
    }
    #[inline(always)]
    unsafe fn load_all(p: *const f64) -> __m256d {
        unsafe { _mm256_loadu_pd(p) }
    }
    #[inline(always)]
    unsafe fn store(m: __m256i, p: *mut f64, v: __m256d) {
        unsafe { _mm256_maskstore_pd(p, m, v) }
    }
    #[inline(always)]
    unsafe fn store_all(p: *mut f64, v: __m256d) {
        unsafe { _mm256_storeu_pd(p, v) }
    }
    #[inline(always)]
    unsafe fn reduce_add(v: __m256d) -> f64 {
        unsafe {
            let pair = _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd::<1>(v));
            _mm_cvtsd_f64(_mm_add_sd(pair, _mm_unpackhi_pd(pair, pair)))
        }
    }
}

impl Lanes for Avx512 {
    type V = __m512d;
    type M = __mmask8;
    const N: usize = 8;
    #[inline(always)]
    unsafe fn first(rest: usize) -> __mmask8 {
        if rest >= 8 { 0xff } else { (1u8 << rest) - 1 }
    }
    #[inline(always)]
    unsafe fn splat(x: f64) -> __m512d {
        unsafe { _mm512_set1_pd(x) }
    }
    #[inline(always)]
    unsafe fn add(a: __m512d, b: __m512d) -> __m512d {
        unsafe { _mm512_add_pd(a, b) }
    }
    #[inline(always)]
    unsafe fn sub(a: __m512d, b: __m512d) -> __m512d {
        unsafe { _mm512_sub_pd(a, b) }
    }
    #[inline(always)]
    unsafe fn mul(a: __m512d, b: __m512d) -> __m512d {
        unsafe { _mm512_mul_pd(a, b) }
    }
    #[inline(always)]
    unsafe fn fmadd(a: __m512d, b: __m512d, c: __m512d) -> __m512d {
        unsafe { _mm512_fmadd_pd(a, b, c) }
    }
    #[inline(always)]
    unsafe fn fnmadd(a: __m512d, b: __m512d, c: __m512d) -> __m512d {
        unsafe { _mm512_fnmadd_pd(a, b, c) }
    }
    #[inline(always)]
    unsafe fn min(a: __m512d, b: __m512d) -> __m512d {
        unsafe { _mm512_min_pd(a, b) }
    }
    #[inline(always)]
    unsafe fn max(a: __m512d, b: __m512d) -> __m512d {
        unsafe { _mm512_max_pd(a, b) }
    }
    #[inline(always)]
    unsafe fn keep(m: __mmask8, v: __m512d) -> __m512d {
        unsafe { _mm512_maskz_mov_pd(m, v) }
    }
    #[inline(always)]
    unsafe fn zero_where_below(x: __m512d, below: f64, y: __m512d) -> __m512d {
        unsafe {
            let tiny = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(x, _mm512_set1_pd(below));
            _mm512_mask_blend_pd(tiny, y, _mm512_setzero_pd())
        }
    }
    #[inline(always)]
    unsafe fn pow2(t: __m512d) -> __m512d {
        unsafe {
            let bits = _mm512_add_epi64(_mm512_castpd_si512(t), _mm512_set1_epi64(1023));
            _mm512_castsi512_pd(_mm512_slli_epi64::<52>(bits))
        }
    }
    #[inline(always)]
    unsafe fn load(m: __mmask8, p: *const f64) -> __m512d {
        unsafe { _mm512_maskz_loadu_pd(m, p) }
    }
    #[inline(always)]
    unsafe fn load_all(p: *const f64) -> __m512d {
        unsafe { _mm512_loadu_pd(p) }
    }
    #[inline(always)]
    unsafe fn store(m: __mmask8, p: *mut f64, v: __m512d) {
        unsafe { _mm512_mask_storeu_pd(p, m, v) }
    }
    #[inline(always)]
    unsafe fn store_all(p: *mut f64, v: __m512d) {
        unsafe { _mm512_storeu_pd(p, v) }
    }
    #[inline(always)]
    unsafe fn reduce_add(v: __m512d) -> f64 {
        unsafe { _mm512_reduce_add_pd(v) }
    }
}
