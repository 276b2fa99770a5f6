//! One row of weighted exponentials, the inner loop of exact GP moment matching:
//!
//! r_j = s · w_j · exp(min(c + γ_j + Σ_k y_k z_kj, b)),  j < len,
//!
//! summed, and for a derivative pass also added into column sums c_j and weighted by
//! the columns' coordinates: Σ_j r_j z_kj for every k.
//!
//! [`exp_row`] (or a [`RowKernel`] chosen once for many rows) runs one of two
//! implementations of the same arithmetic. The portable one is plain slice loops
//! generic over [`Arith`] (the exponents by D multiply-add passes over the row, then
//! one pass of exponentials), which the compiler vectorises at the caller's
//! instruction set. Inside an AVX2 or AVX-512 task ([`Arith::LEVEL`]) on a processor
//! that has it, an intrinsics kernel keeps each vector's exponents in a register from
//! γ_j to the sum: D loads and fused multiply-adds per four (AVX2) or eight (AVX-512)
//! entries and no pass through memory, the tail by masked loads; it is written once
//! over the vector registers of either. Every implementation evaluates every entry
//! with the same operations in the same order (the exponential is [`exp_approx`]'s),
//! so the fused ones agree bit for bit and the plain one to rounding, entry by entry;
//! only the order of the final sum differs. The tests run all of them.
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

use super::SimdLevel;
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
    /// The intrinsics kernel's instruction set ([`SimdLevel::Scalar`]: the portable
    /// loops). Only ever a level the processor has.
    level: SimdLevel,
}

impl RowKernel {
    /// The kernel for the caller's [`SimdTask`](super::SimdTask) arithmetic `A`: the
    /// intrinsics kernel at `A`'s instruction set where the processor has it (at AVX2
    /// where an AVX-512 task runs on a processor without AVX-512), the portable loops
    /// for plain arithmetic.
    #[inline(always)]
    pub fn new<A: Arith>() -> Self {
        let level = SimdLevel::ALL
            .into_iter()
            .rev()
            .find(|l| *l <= A::LEVEL && l.is_supported())
            .unwrap_or(SimdLevel::Scalar);
        RowKernel { level }
    }

    /// The instruction set of the intrinsics kernel it runs ([`SimdLevel::Scalar`]:
    /// the portable loops).
    pub fn level(self) -> SimdLevel {
        self.level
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
        if self.level > SimdLevel::Scalar {
            let sums = match out {
                RowOut::Sum(_) => None,
                RowOut::Sums {
                    scratch,
                    csum,
                    zdot,
                } => Some((scratch, csum, zdot)),
            };
            // SAFETY: `level` is only ever a level the processor supports (`new`),
            // and `check` and the length test above keep every read and write in
            // bounds.
            return Ok(unsafe {
                if self.level == SimdLevel::Avx512 {
                    intrinsics::exp_row_avx512(row, sums)
                } else {
                    intrinsics::exp_row_avx2(row, sums)
                }
            });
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
mod intrinsics {
    //! The intrinsics kernels of [`exp_row`](super::exp_row), written once over
    //! [`Lanes`] and compiled for AVX2 and for AVX-512.
    //!
    //! One entry's exponent and exponential are a chain of some 25 dependent
    //! operations, longer than the processor's scheduler can overlap across loop
    //! iterations, so the kernel works on [`U`] vectors at once, each step for all of
    //! them before the next step: the independent work is adjacent in the instruction
    //! stream.

    use super::ExpRow;
    use crate::linalg::lanes::{Avx2, Avx512, Lanes};
    use crate::linalg::vexp::{C, LN2_HI, LN2_LO, LOG2_E, SHIFTER};

    /// Vectors evaluated side by side.
    const U: usize = 4;

    /// [`exp_approx`](crate::linalg::vexp::exp_approx) on `U` vectors, operation for
    /// operation.
    ///
    /// # Safety
    /// The processor must have `L`'s instruction set.
    #[inline(always)]
    unsafe fn exp_lanes<L: Lanes>(x: [L::V; U]) -> [L::V; U] {
        // Plain loops over the U vectors, not closures: a closure is compiled without
        // the entry point's instruction set, and the intrinsics in it stay calls.
        // SAFETY: the caller's contract; no memory is touched.
        unsafe {
            let (mut t, mut f, mut f2, mut p) = (x, x, x, x);
            for u in 0..U {
                // max/min return their second operand when one is NaN: NaN stays
                // NaN, as f64::clamp keeps it.
                f[u] = L::min(L::splat(709.0), L::max(L::splat(-708.0), x[u]));
            }
            for u in 0..U {
                t[u] = L::fmadd(f[u], L::splat(LOG2_E), L::splat(SHIFTER));
            }
            for u in 0..U {
                let r = L::sub(t[u], L::splat(SHIFTER));
                f[u] = L::fnmadd(r, L::splat(LN2_LO), L::fnmadd(r, L::splat(LN2_HI), f[u]));
            }
            for u in 0..U {
                f2[u] = L::mul(f[u], f[u]);
            }
            let (mut p03, mut p47, mut p811) = (x, x, x);
            for u in 0..U {
                p03[u] = L::fmadd(
                    f2[u],
                    L::fmadd(f[u], L::splat(C[3]), L::splat(C[2])),
                    L::add(f[u], L::splat(C[0])),
                );
                p47[u] = L::fmadd(
                    f2[u],
                    L::fmadd(f[u], L::splat(C[7]), L::splat(C[6])),
                    L::fmadd(f[u], L::splat(C[5]), L::splat(C[4])),
                );
                p811[u] = L::fmadd(
                    f2[u],
                    L::fmadd(f[u], L::splat(C[11]), L::splat(C[10])),
                    L::fmadd(f[u], L::splat(C[9]), L::splat(C[8])),
                );
            }
            for u in 0..U {
                let f4 = L::mul(f2[u], f2[u]);
                let p07 = L::fmadd(f4, p47[u], p03[u]);
                p[u] = L::fmadd(L::mul(f4, f4), p811[u], p07);
            }
            for u in 0..U {
                p[u] = L::zero_where_below(x[u], -708.0, L::mul(p[u], L::pow2(t[u])));
            }
            p
        }
    }

    /// Vector u of a block from `p`: every lane of a whole block (`mask` None), the
    /// lanes of `mask[u]` of the tail block. Masked loads are slow on some
    /// processors (AVX2 on AMD Zen), so only the tail uses them.
    ///
    /// # Safety
    /// The processor must have `L`'s instruction set, and the lanes loaded must be
    /// valid to read.
    #[inline(always)]
    unsafe fn load<L: Lanes>(mask: &Option<[L::M; U]>, u: usize, p: *const f64) -> L::V {
        // SAFETY: the caller's contract.
        unsafe {
            match mask {
                None => L::load_all(p),
                Some(m) => L::load(m[u], p),
            }
        }
    }

    /// The entries r_j of `U` consecutive vectors from j0, of every lane (`mask`
    /// None) or of the lanes in `mask[u]` for vector u (zero elsewhere).
    ///
    /// # Safety
    /// The processor must have `L`'s instruction set, and every lane loaded must be in
    /// bounds of γ, w and each z_k.
    #[inline(always)]
    unsafe fn lanes<L: Lanes>(row: &ExpRow<'_>, j0: usize, mask: &Option<[L::M; U]>) -> [L::V; U] {
        // SAFETY (all loads): masked lanes are in bounds by the caller's contract;
        // masked-out lanes are neither read nor able to fault. Addresses are formed
        // with wrapping_add: a wholly masked vector of the tail block may lie past
        // the end of its slice, where `add` would be undefined behaviour.
        unsafe {
            let c = L::splat(row.c);
            let mut e = [c; U];
            for (u, e) in e.iter_mut().enumerate() {
                *e = L::add(
                    c,
                    load::<L>(mask, u, row.gamma.as_ptr().wrapping_add(j0 + L::N * u)),
                );
            }
            for k in 0..row.d {
                // k < D, so k·stride is in bounds of y (row.check).
                let y = L::splat(*row.y.as_ptr().add(k * row.y_stride));
                let zk = row.z.as_ptr().add(k * row.z_stride);
                for (u, e) in e.iter_mut().enumerate() {
                    *e = L::fmadd(y, load::<L>(mask, u, zk.wrapping_add(j0 + L::N * u)), *e);
                }
            }
            let bound = L::splat(row.bound);
            for e in e.iter_mut() {
                *e = L::min(bound, *e);
            }
            let mut x = exp_lanes::<L>(e);
            let scale = L::splat(row.scale);
            for (u, x) in x.iter_mut().enumerate() {
                let w = L::mul(
                    scale,
                    load::<L>(mask, u, row.weights.as_ptr().wrapping_add(j0 + L::N * u)),
                );
                *x = L::mul(w, *x);
                if let Some(m) = mask {
                    *x = L::keep(m[u], *x);
                }
            }
            x
        }
    }

    /// Adds `v` (the vectors from j0, of a whole block or the lanes in `mask[u]` of
    /// vector u) into the column
    /// sums, and v·z_k into the lane partials `lanes[N·k..N·k + N]` of every k
    /// (which the `first` block of a row starts instead of adding into).
    ///
    /// # Safety
    /// The processor must have `L`'s instruction set, every lane in the masks must be
    /// in bounds of `csum` and each z_k, and `lanes` must hold N·D entries.
    #[inline(always)]
    unsafe fn add_sums<L: Lanes>(
        row: &ExpRow<'_>,
        v: &[L::V; U],
        j0: usize,
        mask: &Option<[L::M; U]>,
        csum: &mut [f64],
        lanes: &mut [f64],
        first: bool,
    ) {
        // SAFETY (all accesses): in bounds by the caller's contract; masked-out lanes
        // are neither read nor written (addresses by wrapping_add, as in `lanes`).
        unsafe {
            for (u, v) in v.iter().enumerate() {
                let cp = csum.as_mut_ptr().wrapping_add(j0 + L::N * u);
                let new = L::add(load::<L>(mask, u, cp), *v);
                match mask {
                    None => L::store_all(cp, new),
                    Some(m) => L::store(m[u], cp, new),
                }
            }
            for k in 0..row.d {
                let zk = row.z.as_ptr().wrapping_add(k * row.z_stride + j0);
                let lp = lanes.as_mut_ptr().add(L::N * k);
                let mut acc = if first {
                    L::splat(0.0)
                } else {
                    L::load_all(lp)
                };
                for (u, v) in v.iter().enumerate() {
                    acc = L::fmadd(*v, load::<L>(mask, u, zk.wrapping_add(L::N * u)), acc);
                }
                L::store_all(lp, acc);
            }
        }
    }

    /// The row's sum; with `sums` = (scratch, csum, zdot), the entries added into the
    /// column sums and Σ_j r_j z_kj into `zdot[k]`.
    ///
    /// # Safety
    /// The processor must have `L`'s instruction set, and the row must pass its
    /// `check` with `sums` as long as [`RowOut::Sums`](super::RowOut::Sums) asks.
    #[inline(always)]
    unsafe fn exp_row<L: Lanes>(
        row: &ExpRow<'_>,
        mut sums: Option<(&mut [f64], &mut [f64], &mut [f64])>,
    ) -> f64 {
        let len = row.len();
        // SAFETY (every call below): the processor has the instruction set (the
        // caller's contract); the lanes touched are below len, in bounds of γ, w,
        // each z_k (row.check) and csum; the lane partials hold 8·D ≥ N·D entries
        // (the caller's contract).
        unsafe {
            let mut acc = [L::splat(0.0); U];
            if len == 0
                && let Some((_, _, zdot)) = sums.as_mut()
            {
                zdot[..row.d].fill(0.0);
                return 0.0;
            }
            let mut j0 = 0;
            // Whole blocks of U vectors, then one block with masked lanes.
            while j0 < len {
                let mask = if j0 + L::N * U <= len {
                    None
                } else {
                    let mut mask = [L::first(0); U];
                    for (u, m) in mask.iter_mut().enumerate() {
                        *m = L::first(len.saturating_sub(j0 + L::N * u));
                    }
                    Some(mask)
                };
                let v = lanes::<L>(row, j0, &mask);
                for (a, v) in acc.iter_mut().zip(&v) {
                    *a = L::add(*a, *v);
                }
                if let Some((lanes, csum, _)) = sums.as_mut() {
                    add_sums::<L>(row, &v, j0, &mask, csum, lanes, j0 == 0);
                }
                j0 += L::N * U;
            }
            if let Some((lanes, _, zdot)) = sums {
                for (k, zd) in zdot[..row.d].iter_mut().enumerate() {
                    *zd = L::reduce_add(L::load_all(lanes.as_ptr().add(L::N * k)));
                }
            }
            let mut total = acc[0];
            for a in &acc[1..] {
                total = L::add(total, *a);
            }
            L::reduce_add(total)
        }
    }

    /// [`exp_row`] compiled for AVX2 and FMA.
    ///
    /// # Safety
    /// The processor must support AVX2 and FMA, and the row must pass its `check` with
    /// `sums` as long as [`RowOut::Sums`](super::RowOut::Sums) asks.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn exp_row_avx2(
        row: &ExpRow<'_>,
        sums: Option<(&mut [f64], &mut [f64], &mut [f64])>,
    ) -> f64 {
        // SAFETY: the caller's contract.
        unsafe { exp_row::<Avx2>(row, sums) }
    }

    /// [`exp_row`] compiled for AVX-512.
    ///
    /// # Safety
    /// The processor must support AVX-512 F/DQ/VL, and the row must pass its `check`
    /// with `sums` as long as [`RowOut::Sums`](super::RowOut::Sums) asks.
    #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
    pub(super) unsafe fn exp_row_avx512(
        row: &ExpRow<'_>,
        sums: Option<(&mut [f64], &mut [f64], &mut [f64])>,
    ) -> f64 {
        // SAFETY: the caller's contract.
        unsafe { exp_row::<Avx512>(row, sums) }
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
            // 0: the plain portable loops; 1: the portable loops with fused
            // multiply-adds (correctly rounded on any processor); 2 and 3: AVX2 and
            // AVX-512 tasks, which run the intrinsics kernel at the widest level up to
            // theirs that the processor has, the portable loops otherwise: all four
            // run everywhere.
            let run = |level: u8, out: RowOut<'_>| match level {
                0 => exp_row::<Unfused>(&row, out),
                1 => Ok(portable::<Fused>(&row, out)),
                2 => exp_row::<Fused>(&row, out),
                _ => exp_row::<Fused512>(&row, out),
            };
            for level in 0..4u8 {
                // Dirty scratch: no kernel may rely on its lane partials starting at 0.
                let mut scratch = vec![3.0; len.max(8 * d)];
                let mut csum = vec![0.25; len + 2];
                let mut zdot = vec![7.0; d + 1];
                let sum_only = run(level, RowOut::Sum(&mut scratch));
                let out = RowOut::Sums {
                    scratch: &mut scratch,
                    csum: &mut csum,
                    zdot: &mut zdot,
                };
                let with_sums = run(level, out);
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
    fn the_intrinsics_kernels_run_only_at_their_tasks_level_on_processors_that_have_it() {
        let best = SimdLevel::detected();
        assert_eq!(RowKernel::new::<Fused512>().level(), best);
        assert_eq!(RowKernel::new::<Fused>().level(), best.min(SimdLevel::Avx2));
        assert_eq!(RowKernel::new::<Unfused>().level(), SimdLevel::Scalar);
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
