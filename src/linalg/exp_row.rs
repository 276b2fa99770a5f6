//! One row of weighted exponentials, the inner loop of exact GP moment matching:
//!
//! r_j = s · w_j · exp(min(c + γ_j + Σ_k y_k z_kj, b)),  j < len,
//!
//! summed, and for a derivative pass also added into column sums c_j and weighted by
//! the columns' coordinates: Σ_j r_j z_kj for every k.
//!
//! [`exp_row`] (or a [`RowKernel`] chosen once for many rows) runs one of two
//! implementations of the same arithmetic. The portable one
//! is plain slice loops generic over [`Arith`] (the exponents by D multiply-add passes
//! over the row, then one pass of exponentials), which the compiler vectorises at the
//! caller's instruction set. Inside an AVX-512 task ([`Arith::AVX512`]) on a processor
//! that has it, an intrinsics kernel keeps each eight entries' exponent in a register
//! from γ_j to the sum: D loads and fused multiply-adds per eight entries and no pass
//! through memory, the tail by masked loads. Both evaluate every entry with the same
//! operations in the same order (the exponential is [`exp_approx`]'s), so they agree
//! entry by entry; only the order of the final sum differs. The tests run both.
//!
//! ```
//! use propel::linalg::exp_row::{ExpRow, RowOut, exp_row};
//! use propel::linalg::vexp::Unfused;
//! // One input dimension: r_j = exp(0.5 + γ_j + 2 z_j).
//! let (gamma, z, w) = ([0.0, -1.0], [0.0, 0.25], [1.0, 1.0]);
//! let row = ExpRow { c: 0.5, gamma: &gamma, d: 1, y: &[2.0], y_stride: 1, z: &z, z_stride: 2,
//!                    weights: &w, scale: 1.0, bound: f64::INFINITY };
//! let mut scratch = [0.0; 2];
//! let total = exp_row::<Unfused>(&row, RowOut::Sum(&mut scratch)).unwrap();
//! assert!((total - (0.5f64.exp() + 0.0f64.exp())).abs() < 1e-15);
//! ```

use super::vexp::{Arith, dot, exp_approx, sum};
use crate::error::{Error, Result};

/// The terms of one row; its length is `gamma.len()`.
#[derive(Debug, Clone, Copy)]
pub struct ExpRow<'a> {
    /// The row's offset c (α_i in moment matching).
    pub c: f64,
    /// The column offsets γ_j.
    pub gamma: &'a [f64],
    /// D, the number of coordinates.
    pub d: usize,
    /// The row's coordinates: y_k = `y[k * y_stride]`, k < D.
    pub y: &'a [f64],
    /// Stride between consecutive y_k.
    pub y_stride: usize,
    /// The columns' coordinates: z_kj = `z[k * z_stride + j]`.
    pub z: &'a [f64],
    /// Stride between consecutive rows z_k of the columns' coordinates.
    pub z_stride: usize,
    /// The weights w_j.
    pub weights: &'a [f64],
    /// The common factor s.
    pub scale: f64,
    /// The largest exponent b allowed.
    pub bound: f64,
}

impl ExpRow<'_> {
    /// The number of entries.
    pub fn len(&self) -> usize {
        self.gamma.len()
    }

    /// Whether the row is empty.
    pub fn is_empty(&self) -> bool {
        self.gamma.is_empty()
    }

    /// Checks that every slice holds what the row reads.
    fn check(&self) -> Result<()> {
        let (len, d) = (self.len(), self.d);
        let (y_needed, z_needed) = match d {
            0 => (0, 0),
            _ => ((d - 1) * self.y_stride + 1, (d - 1) * self.z_stride + len),
        };
        for (what, needed, got) in [
            ("exponential row: weights", len, self.weights.len()),
            ("exponential row: row coordinates", y_needed, self.y.len()),
            (
                "exponential row: column coordinates",
                z_needed,
                self.z.len(),
            ),
        ] {
            if got < needed {
                return Err(Error::dims(what, needed, got));
            }
        }
        Ok(())
    }
}

/// What [`exp_row`] does with the entries besides summing them.
#[derive(Debug)]
pub enum RowOut<'o> {
    /// Only the sum; the slice (at least the row's length) is scratch for the portable
    /// path.
    Sum(&'o mut [f64]),
    /// Also r_j added into `csum[j]` and Σ_j r_j z_kj written to `zdot[k]`, k < D.
    Sums {
        /// Scratch, at least the row's length and 8·D.
        scratch: &'o mut [f64],
        /// Column sums the entries are added into (at least the row's length).
        csum: &'o mut [f64],
        /// The D coordinate-weighted sums.
        zdot: &'o mut [f64],
    },
}

impl RowOut<'_> {
    /// The first buffer shorter than the row of `len` entries in `d` coordinates
    /// needs: (what, needed, got).
    fn short(&self, len: usize, d: usize) -> Option<(&'static str, usize, usize)> {
        let checks = match self {
            RowOut::Sum(s) => [("scratch", len, s.len()), ("", 0, 0), ("", 0, 0)],
            RowOut::Sums {
                scratch,
                csum,
                zdot,
            } => [
                ("scratch", len.max(8 * d), scratch.len()),
                ("column sums", len, csum.len()),
                ("coordinate sums", d, zdot.len()),
            ],
        };
        checks.into_iter().find(|(_, needed, got)| got < needed)
    }
}

/// Which implementation [`RowKernel::run`] uses, decided once (the processor check is
/// not free) for the rows of one pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RowKernel {
    /// The intrinsics kernel: only ever true where the processor has AVX-512.
    avx512: bool,
}

impl RowKernel {
    /// The kernel for the caller's [`SimdTask`](super::SimdTask) arithmetic `A`: the
    /// intrinsics kernel where `A` is AVX-512 arithmetic and the processor has it, the
    /// portable loops otherwise.
    #[inline(always)]
    pub fn new<A: Arith>() -> Self {
        #[cfg(target_arch = "x86_64")]
        let avx512 = A::AVX512 && super::SimdLevel::Avx512.is_supported();
        #[cfg(not(target_arch = "x86_64"))]
        let avx512 = false;
        RowKernel { avx512 }
    }

    /// Whether this is the AVX-512 intrinsics kernel.
    pub fn is_avx512(self) -> bool {
        self.avx512
    }

    /// Σ_j r_j over the row (see the module docs); `A` is the arithmetic of the
    /// portable loops.
    #[inline(always)]
    pub fn run<A: Arith>(self, row: &ExpRow<'_>, out: RowOut<'_>) -> Result<f64> {
        row.check()?;
        if let Some((what, needed, got)) = out.short(row.len(), row.d) {
            return Err(Error::dims(format!("exponential row: {what}"), needed, got));
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx512 {
            let sums = match out {
                RowOut::Sum(_) => None,
                RowOut::Sums {
                    scratch,
                    csum,
                    zdot,
                } => Some((scratch, csum, zdot)),
            };
            // SAFETY: `avx512` is only set where the processor supports AVX-512
            // F/DQ/VL (`new`), and `check` and the length test above keep every read
            // and write in bounds.
            return Ok(unsafe { avx512::exp_row(row, sums) });
        }
        Ok(portable::<A>(row, out))
    }
}

/// Σ_j r_j over the row with [`RowKernel::new::<A>()`](RowKernel::new).
#[inline(always)]
pub fn exp_row<A: Arith>(row: &ExpRow<'_>, out: RowOut<'_>) -> Result<f64> {
    RowKernel::new::<A>().run::<A>(row, out)
}

/// The portable loops: exponents by D contiguous multiply-adds over the row, then one
/// pass of exponentials and weights, then the sums.
#[inline(always)]
fn portable<A: Arith>(row: &ExpRow<'_>, out: RowOut<'_>) -> f64 {
    let len = row.len();
    let (buf, sums) = match out {
        RowOut::Sum(s) => (s, None),
        RowOut::Sums {
            scratch,
            csum,
            zdot,
        } => (scratch, Some((csum, zdot))),
    };
    let buf = &mut buf[..len];
    for (o, g) in buf.iter_mut().zip(row.gamma) {
        *o = row.c + g;
    }
    let z_k = |k: usize| &row.z[k * row.z_stride..k * row.z_stride + len];
    for k in 0..row.d {
        let y = row.y[k * row.y_stride];
        for (o, z) in buf.iter_mut().zip(z_k(k)) {
            *o = A::mul_add(y, *z, *o);
        }
    }
    let (bound, scale) = (row.bound, row.scale);
    for (o, w) in buf.iter_mut().zip(&row.weights[..len]) {
        let x = if *o > bound { bound } else { *o };
        *o = scale * w * exp_approx::<A>(x);
    }
    if let Some((csum, zdot)) = sums {
        for (c, v) in csum[..len].iter_mut().zip(buf.iter()) {
            *c += v;
        }
        for (k, zd) in zdot[..row.d].iter_mut().enumerate() {
            *zd = dot::<A>(buf, z_k(k));
        }
    }
    sum(buf)
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    //! The AVX-512 kernel of [`exp_row`](super::exp_row).
    //!
    //! One entry's exponent and exponential are a chain of some 25 dependent
    //! operations, longer than the processor's scheduler can overlap across loop
    //! iterations, so the kernel works on [`U`] vectors at once, each step for all of
    //! them before the next step: the independent work is adjacent in the instruction
    //! stream.

    use super::ExpRow;
    use crate::linalg::vexp::{C, LN2_HI, LN2_LO, LOG2_E, SHIFTER};
    use core::arch::x86_64::*;
    use std::array::from_fn;

    /// Vectors of eight entries evaluated side by side.
    const U: usize = 4;

    /// [`exp_approx`](crate::linalg::vexp::exp_approx) on `U` vectors of eight
    /// lanes, operation for operation.
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
    fn exp_lanes(x: [__m512d; U]) -> [__m512d; U] {
        let splat = _mm512_set1_pd;
        // max/min return their second operand when one is NaN: NaN stays NaN, as
        // f64::clamp keeps it.
        let xc: [_; U] =
            from_fn(|u| _mm512_min_pd(splat(709.0), _mm512_max_pd(splat(-708.0), x[u])));
        let t: [_; U] = from_fn(|u| _mm512_fmadd_pd(xc[u], splat(LOG2_E), splat(SHIFTER)));
        let r: [_; U] = from_fn(|u| _mm512_sub_pd(t[u], splat(SHIFTER)));
        let f: [_; U] = from_fn(|u| {
            _mm512_fnmadd_pd(
                r[u],
                splat(LN2_LO),
                _mm512_fnmadd_pd(r[u], splat(LN2_HI), xc[u]),
            )
        });
        let f2: [_; U] = from_fn(|u| _mm512_mul_pd(f[u], f[u]));
        let pair = |u: usize, hi: usize| _mm512_fmadd_pd(f[u], splat(C[hi]), splat(C[hi - 1]));
        let p03: [_; U] =
            from_fn(|u| _mm512_fmadd_pd(f2[u], pair(u, 3), _mm512_add_pd(f[u], splat(1.0))));
        let p47: [_; U] = from_fn(|u| _mm512_fmadd_pd(f2[u], pair(u, 7), pair(u, 5)));
        let p811: [_; U] = from_fn(|u| _mm512_fmadd_pd(f2[u], pair(u, 11), pair(u, 9)));
        let f4: [_; U] = from_fn(|u| _mm512_mul_pd(f2[u], f2[u]));
        let p07: [_; U] = from_fn(|u| _mm512_fmadd_pd(f4[u], p47[u], p03[u]));
        let p: [_; U] = from_fn(|u| {
            let f8 = _mm512_mul_pd(f4[u], f4[u]);
            _mm512_fmadd_pd(f8, p811[u], p07[u])
        });
        from_fn(|u| {
            let bits = _mm512_slli_epi64::<52>(_mm512_add_epi64(
                _mm512_castpd_si512(t[u]),
                _mm512_set1_epi64(1023),
            ));
            let y = _mm512_mul_pd(p[u], _mm512_castsi512_pd(bits));
            let tiny = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(x[u], splat(-708.0));
            _mm512_mask_blend_pd(tiny, y, _mm512_setzero_pd())
        })
    }

    /// The entries r_j of `U` consecutive vectors from j0, of the lanes in
    /// `mask[u]` for vector u (zero elsewhere).
    ///
    /// # Safety
    /// Every lane in the masks must be in bounds of γ, w and each z_k.
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
    unsafe fn lanes(row: &ExpRow<'_>, j0: usize, mask: [__mmask8; U]) -> [__m512d; U] {
        // SAFETY (all loads): masked lanes are in bounds by the caller's contract;
        // masked-out lanes are neither read nor able to fault. Addresses are formed
        // with wrapping_add: a wholly masked vector of the tail block may lie past
        // the end of its slice, where `add` would be undefined behaviour.
        let load = |p: *const f64, u: usize| unsafe {
            _mm512_maskz_loadu_pd(mask[u], p.wrapping_add(j0 + 8 * u))
        };
        let c = _mm512_set1_pd(row.c);
        let mut e: [_; U] = from_fn(|u| _mm512_add_pd(c, load(row.gamma.as_ptr(), u)));
        for k in 0..row.d {
            // SAFETY: k < D, so k·stride is in bounds of y (row.check).
            let y = _mm512_set1_pd(unsafe { *row.y.as_ptr().add(k * row.y_stride) });
            let zk = unsafe { row.z.as_ptr().add(k * row.z_stride) };
            for (u, e) in e.iter_mut().enumerate() {
                *e = _mm512_fmadd_pd(y, load(zk, u), *e);
            }
        }
        let bound = _mm512_set1_pd(row.bound);
        let x = exp_lanes(e.map(|e| _mm512_min_pd(bound, e)));
        let scale = _mm512_set1_pd(row.scale);
        from_fn(|u| {
            let w = _mm512_mul_pd(scale, load(row.weights.as_ptr(), u));
            _mm512_maskz_mul_pd(mask[u], w, x[u])
        })
    }

    /// Adds `v` (the vectors from j0, lanes in `mask[u]` of vector u) into the column
    /// sums, and v·z_k into the eight lane partials `lanes[8k..8k + 8]` of every k
    /// (which the `first` block of a row starts instead of adding into).
    ///
    /// # Safety
    /// Every lane in the masks must be in bounds of `csum` and each z_k, and `lanes`
    /// must hold 8·D entries.
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
    unsafe fn add_sums(
        row: &ExpRow<'_>,
        v: &[__m512d; U],
        j0: usize,
        mask: &[__mmask8; U],
        csum: &mut [f64],
        lanes: &mut [f64],
        first: bool,
    ) {
        // SAFETY (all accesses): in bounds by the caller's contract; masked-out lanes
        // are neither read nor written (addresses by wrapping_add, as in `lanes`).
        for (u, (v, &mask)) in v.iter().zip(mask).enumerate() {
            unsafe {
                let cp = csum.as_mut_ptr().wrapping_add(j0 + 8 * u);
                let old = _mm512_maskz_loadu_pd(mask, cp);
                _mm512_mask_storeu_pd(cp, mask, _mm512_add_pd(old, *v));
            }
        }
        for k in 0..row.d {
            unsafe {
                let zk = row.z.as_ptr().wrapping_add(k * row.z_stride + j0);
                let lp = lanes.as_mut_ptr().add(8 * k);
                let mut acc = if first {
                    _mm512_setzero_pd()
                } else {
                    _mm512_loadu_pd(lp)
                };
                for (u, (v, &mask)) in v.iter().zip(mask).enumerate() {
                    acc = _mm512_fmadd_pd(
                        *v,
                        _mm512_maskz_loadu_pd(mask, zk.wrapping_add(8 * u)),
                        acc,
                    );
                }
                _mm512_storeu_pd(lp, acc);
            }
        }
    }

    /// The row's sum; with `sums` = (scratch, csum, zdot), the entries added into the
    /// column sums and Σ_j r_j z_kj into `zdot[k]`.
    ///
    /// # Safety
    /// The processor must support AVX-512 F/DQ/VL, and the row must pass its `check`
    /// with `sums` as long as [`RowOut::Sums`](super::RowOut::Sums) asks.
    #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
    pub(super) unsafe fn exp_row(
        row: &ExpRow<'_>,
        mut sums: Option<(&mut [f64], &mut [f64], &mut [f64])>,
    ) -> f64 {
        let len = row.len();
        let mut acc = [_mm512_setzero_pd(); U];
        if len == 0
            && let Some((_, _, zdot)) = sums.as_mut()
        {
            zdot[..row.d].fill(0.0);
            return 0.0;
        }
        let mut j0 = 0;
        // SAFETY (every call below): the lanes touched are below len, in bounds of
        // γ, w, each z_k (row.check) and csum; the lane partials hold 8·D entries
        // (the caller's contract).
        // Whole blocks of U vectors, then one block with masked lanes.
        while j0 < len {
            let mask: [__mmask8; U] = if j0 + 8 * U <= len {
                [0xff; U]
            } else {
                from_fn(|u| {
                    let rest = len.saturating_sub(j0 + 8 * u);
                    if rest >= 8 { 0xff } else { (1u8 << rest) - 1 }
                })
            };
            let v = unsafe { lanes(row, j0, mask) };
            for (a, v) in acc.iter_mut().zip(&v) {
                *a = _mm512_add_pd(*a, *v);
            }
            if let Some((lanes, csum, _)) = sums.as_mut() {
                unsafe { add_sums(row, &v, j0, &mask, csum, lanes, j0 == 0) };
            }
            j0 += 8 * U;
        }
        if let Some((lanes, _, zdot)) = sums {
            for (k, zd) in zdot[..row.d].iter_mut().enumerate() {
                // SAFETY: lanes holds 8·D entries.
                *zd = _mm512_reduce_add_pd(unsafe { _mm512_loadu_pd(lanes.as_ptr().add(8 * k)) });
            }
        }
        let total = acc
            .iter()
            .fold(_mm512_setzero_pd(), |s, a| _mm512_add_pd(s, *a));
        _mm512_reduce_add_pd(total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::vexp::{Fused, Fused512, Unfused};
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    /// Every implementation gives the same entries (bit for bit between the fused
    /// ones: same operations in the same order, seen through the column sums) and the
    /// same sums, over lengths with and without a tail, D = 0..6, strides larger than
    /// the row and a bound that binds on some entries.
    #[test]
    fn implementations_agree_entry_by_entry() {
        let mut rng = StdRng::seed_from_u64(3);
        for case in 0..300 {
            let len = rng.random_range(0..75);
            let d = case % 7;
            let (ys, zs) = (len + rng.random_range(1..4), len + rng.random_range(0..5));
            let u = |rng: &mut StdRng, k: usize, s: f64| -> Vec<f64> {
                (0..k).map(|_| s * rng.random_range(-1.0..1.0)).collect()
            };
            let (gamma, y, z, w) = (
                u(&mut rng, len, 3.0),
                u(&mut rng, d * ys + 1, 2.0),
                u(&mut rng, d * zs + len, 2.0),
                u(&mut rng, len + 3, 1.0),
            );
            let row = ExpRow {
                c: rng.random_range(-2.0..2.0),
                gamma: &gamma,
                d,
                y: &y,
                y_stride: ys,
                z: &z,
                z_stride: zs,
                weights: &w,
                scale: rng.random_range(0.5..2.0),
                bound: if case % 3 == 0 { 0.5 } else { f64::INFINITY },
            };
            let want: Vec<f64> = (0..len)
                .map(|j| {
                    let mut e = row.c + gamma[j];
                    for k in 0..d {
                        e += y[k * ys] * z[k * zs + j];
                    }
                    row.scale * w[j] * e.min(row.bound).exp()
                })
                .collect();
            let total: f64 = want.iter().sum();
            let want_zdot: Vec<f64> = (0..d)
                .map(|k| (0..len).map(|j| want[j] * z[k * zs + j]).sum())
                .collect();
            let zscale: f64 = (0..len).map(|j| want[j].abs()).sum::<f64>() * 2.0;
            let close = |a: f64, b: f64, scale: f64| (a - b).abs() <= 1e-13 * scale.max(1e-300);
            let mut fused: Option<Vec<f64>> = None;
            // Fused is a correctly rounded fma on any processor, and Fused512 runs the
            // portable loops where AVX-512 is missing: all three run everywhere.
            for level in 0..3u8 {
                // Dirty scratch: no kernel may rely on its lane partials starting at 0.
                let mut scratch = vec![3.0; len.max(8 * d)];
                let mut csum = vec![0.25; len + 2];
                let mut zdot = vec![7.0; d + 1];
                let sum_only = {
                    let out = RowOut::Sum(&mut scratch);
                    match level {
                        0 => exp_row::<Unfused>(&row, out),
                        1 => exp_row::<Fused>(&row, out),
                        _ => exp_row::<Fused512>(&row, out),
                    }
                };
                let out = RowOut::Sums {
                    scratch: &mut scratch,
                    csum: &mut csum,
                    zdot: &mut zdot,
                };
                let with_sums = match level {
                    0 => exp_row::<Unfused>(&row, out),
                    1 => exp_row::<Fused>(&row, out),
                    _ => exp_row::<Fused512>(&row, out),
                };
                let (s, t) = (sum_only.expect("sum"), with_sums.expect("sums"));
                for j in 0..len {
                    let tol = 1e-14 * want[j].abs() + 1e-16;
                    assert!(
                        (csum[j] - 0.25 - want[j]).abs() <= tol,
                        "case {case} level {level} j {j}"
                    );
                }
                assert_eq!(&csum[len..], &[0.25, 0.25], "wrote past the row");
                assert_eq!(zdot[d], 7.0, "wrote past the coordinates");
                assert!(close(s, total, zscale), "case {case} level {level}");
                assert!(close(t, total, zscale), "case {case} level {level}");
                for k in 0..d {
                    assert!(
                        close(zdot[k], want_zdot[k], zscale),
                        "case {case} level {level} k {k}"
                    );
                }
                if level >= 1 {
                    match &fused {
                        None => fused = Some(csum.clone()),
                        Some(f) => assert_eq!(f, &csum, "case {case}: fused kernels differ"),
                    }
                }
            }
        }
    }

    #[test]
    fn the_intrinsics_kernel_runs_only_in_avx512_tasks_on_avx512_processors() {
        let has = crate::linalg::SimdLevel::Avx512.is_supported();
        assert_eq!(RowKernel::new::<Fused512>().is_avx512(), has);
        assert!(!RowKernel::new::<Fused>().is_avx512());
        assert!(!RowKernel::new::<Unfused>().is_avx512());
    }

    #[test]
    fn short_slices_are_typed_errors() {
        let (gamma, w) = ([0.0; 4], [1.0; 3]);
        let row = ExpRow {
            c: 0.0,
            gamma: &gamma,
            d: 0,
            y: &[],
            y_stride: 1,
            z: &[],
            z_stride: 4,
            weights: &w,
            scale: 1.0,
            bound: 0.0,
        };
        let mut scratch = [0.0; 4];
        assert!(matches!(
            exp_row::<Fused512>(&row, RowOut::Sum(&mut scratch)),
            Err(Error::DimensionMismatch {
                expected: 4,
                got: 3,
                ..
            })
        ));
        let row = ExpRow {
            weights: &[1.0; 4],
            ..row
        };
        let mut short = [0.0; 2];
        assert!(matches!(
            exp_row::<Unfused>(&row, RowOut::Sum(&mut short)),
            Err(Error::DimensionMismatch {
                expected: 4,
                got: 2,
                ..
            })
        ));
    }
}
