//! The shared kernel: moments of amplitude-weighted sines of affine phases.
//!
//! For u_k = a_k x_{i_k} + b_k (a Gaussian vector when x is) and y_k = e_k sin u_k:
//!
//! * E\[y_k\] = e_k exp(−σ_kk/2) sin μ_k
//! * Cov\[y_j, y_k\] = e_j e_k/2 · [q(e^{σ_jk} − 1) cos(μ_j − μ_k) − q(e^{−σ_jk} − 1) cos(μ_j + μ_k)],
//!   q = exp(−(σ_jj + σ_kk)/2)
//! * Σx⁻¹Cov\[x, y_k\] = a_k e_k exp(−σ_kk/2) cos μ_k · unit(i_k)   (Stein's lemma)
//!
//! [`sine_moments`] is the kernel for any Gaussian phase vector: the sine transforms
//! use it with one input variable per phase, random Fourier features with dense
//! directions u_j = ω_jᵀx + b_j.

use crate::belief::Moments;
use crate::linalg::vexp::{Arith, exp_approx};
use crate::linalg::{SimdLevel, SimdTask, run_at};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector, DVectorView};
use std::ops::Range;

/// One phase u = scale·x\[index\] + shift with amplitude e: the term e·sin(u).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phase {
    /// Index of the input variable.
    pub index: usize,
    /// Multiplier a of the variable.
    pub scale: f64,
    /// Offset b (π/2 turns a sine into a cosine).
    pub shift: f64,
    /// Amplitude e.
    pub amplitude: f64,
}

/// Moments of y = (e_k sin u_k)_k for x ~ N(m, s), with input dimension `m.len()`.
pub fn phase_moments<T: Scalar>(phases: &[Phase], m: &DVector<T>, s: &DMatrix<T>) -> Moments<T> {
    let k = phases.len();
    let d = m.len();
    let mu: Vec<T> = phases
        .iter()
        .map(|p| m[p.index] * T::cst(p.scale) + T::cst(p.shift))
        .collect();
    let sig = DMatrix::from_fn(k, k, |a, b| {
        s[(phases[a].index, phases[b].index)] * T::cst(phases[a].scale * phases[b].scale)
    });
    let amplitude: Vec<f64> = phases.iter().map(|p| p.amplitude).collect();
    let sines = sine_moments(&mu, &sig, &amplitude);
    let mut io = DMatrix::zeros(d, k);
    for (j, p) in phases.iter().enumerate() {
        io[(p.index, j)] = sines.slope[j] * T::cst(p.scale);
    }
    Moments {
        mean: sines.mean,
        cov: sines.cov,
        io,
    }
}

/// Moments of y_k = e_k sin u_k for a Gaussian phase vector u ~ N(μ, Σ_u).
#[derive(Debug, Clone)]
pub(crate) struct SineMoments<T: Scalar> {
    /// E\[y\].
    pub(crate) mean: DVector<T>,
    /// Cov\[y\].
    pub(crate) cov: DMatrix<T>,
    /// g_k = e_k E\[cos u_k\] = e_k exp(−σ_kk/2) cos μ_k: by Stein's lemma
    /// Cov\[x, y_k\] = s ω_k g_k when u_k = ω_kᵀx + b_k.
    pub(crate) slope: DVector<T>,
}

/// The kernel shared by the sine transforms and random Fourier features: moments of
/// e_k sin u_k for u ~ N(`mu`, `sig`) with amplitudes `amplitude`. The cosines of
/// μ_j ∓ μ_l come from the sines and cosines of μ by angle addition (one sin and one cos
/// per phase, none per pair).
pub(crate) fn sine_moments<T: Scalar>(
    mu: &[T],
    sig: &DMatrix<T>,
    amplitude: &[f64],
) -> SineMoments<T> {
    let k = mu.len();
    let half = T::cst(0.5);
    let damp: Vec<T> = (0..k).map(|j| (-sig[(j, j)] * half).exp()).collect();
    let (sin, cos): (Vec<T>, Vec<T>) = mu.iter().map(|u| (u.sin(), u.cos())).unzip();
    let mean = DVector::from_fn(k, |j, _| damp[j] * sin[j] * T::cst(amplitude[j]));
    let slope = DVector::from_fn(k, |j, _| damp[j] * cos[j] * T::cst(amplitude[j]));
    let mut cov = DMatrix::zeros(k, k);
    for j in 0..k {
        for l in 0..=j {
            // q (e^{±v} − 1) with q = e^{−h}, h = (σ_jj + σ_ll)/2, written as
            // e^{±v − h} − q: for large variances q underflows and e^v overflows, and
            // their product would be 0·∞.
            let h = (sig[(j, j)] + sig[(l, l)]) * half;
            let q = damp[j] * damp[l];
            let v = sig[(j, l)];
            let (cc, ss) = (cos[j] * cos[l], sin[j] * sin[l]);
            let c = (((v - h).exp() - q) * (cc + ss) - ((-v - h).exp() - q) * (cc - ss))
                * T::cst(0.5 * amplitude[j] * amplitude[l]);
            cov[(j, l)] = c;
            cov[(l, j)] = c;
        }
    }
    SineMoments { mean, cov, slope }
}

/// Column j of the upper triangle as [`SineKernel`] makes it. The slices that
/// consumers loop over are padded with zeros to whole vectors of [`LANES`] entries,
/// so that those loops need no scalar remainders.
pub(crate) struct SineColumn<'a> {
    /// Cov\[y_l, y_j\] for l < j, then zeros up to a multiple of [`LANES`].
    pub upper: &'a [f64],
    /// Var\[y_j\].
    pub diag: f64,
    /// The whole of E\[y\], then zeros up to a multiple of [`LANES`].
    pub mean: &'a [f64],
    /// exp(σ_jl − (σ_jj + σ_ll)/2) for l = 0..=j, the factor of cos(u_j − u_l).
    pub minus: &'a [f64],
    /// exp(−σ_jl − (σ_jj + σ_ll)/2) for l = 0..=j, the factor of cos(u_j + u_l).
    pub plus: &'a [f64],
}

/// The vector width the kernel's loops are padded to (eight f64 lanes: AVX-512).
pub(crate) const LANES: usize = 8;

/// `n` rounded up to a multiple of [`LANES`].
pub(crate) fn padded(n: usize) -> usize {
    n.div_ceil(LANES) * LANES
}

/// What receives the covariance of a [`SineKernel`] column by column, compiled
/// with the kernel's arithmetic `A`.
pub(crate) trait SineColumns {
    /// Column j of the upper triangle.
    fn column<A: Arith>(&mut self, j: usize, col: SineColumn<'_>);
}

/// [`sine_moments`] in f64 with the pair loop vectorised (the exponentials of
/// [`exp_approx`]), without the covariance matrices: E\[y\] and the slopes are
/// computed at once, and [`SineKernel::columns`] hands the upper triangle of Cov\[y\]
/// column by column to a [`SineColumns`], so that a caller can contract it without
/// storing it (Bayesian linear regression with random Fourier features), over any
/// range of columns (to split the work between threads). The phases' covariance comes
/// as factors, σ = `left`·`right`ᵀ (k×D each, D small: ΩsΩᵀ = (Ωs)Ωᵀ for phases
/// u = Ωx + b), and its columns are formed in the pair loop, never stored.
pub(crate) struct SineKernel<'a> {
    left: &'a DMatrix<f64>,
    /// `right` column by column, each padded with zeros to `padded(k)` rows.
    right: Vec<f64>,
    /// Per phase (each padded with zeros to `padded(k)`): the amplitudes, σ_kk,
    /// exp(−σ_kk/2), sin μ_k, cos μ_k and E\[y_k\] (see [`SineKernel::mean`]).
    amplitude: Vec<f64>,
    diag: Vec<f64>,
    damp: Vec<f64>,
    sin: Vec<f64>,
    cos: Vec<f64>,
    mean: Vec<f64>,
    /// The slopes g_k (see [`SineMoments::slope`]).
    pub slope: DVector<f64>,
}

impl<'a> SineKernel<'a> {
    /// The kernel for phases u ~ N(`mu`, `left`·`right`ᵀ) and amplitudes `amplitude`.
    pub fn new(
        mu: &[f64],
        left: &'a DMatrix<f64>,
        right: &'a DMatrix<f64>,
        amplitude: &[f64],
    ) -> Self {
        let (k, kp) = (mu.len(), padded(mu.len()));
        let pad = |v: Vec<f64>| {
            let mut v = v;
            v.resize(kp, 0.0);
            v
        };
        let diag: Vec<f64> = (0..k).map(|j| left.row(j).dot(&right.row(j))).collect();
        let damp: Vec<f64> = diag.iter().map(|v| (-0.5 * v).exp()).collect();
        let (sin, cos): (Vec<f64>, Vec<f64>) = mu.iter().map(|u| (u.sin(), u.cos())).unzip();
        let mean = DVector::from_fn(k, |j, _| damp[j] * sin[j] * amplitude[j]);
        let slope = DVector::from_fn(k, |j, _| damp[j] * cos[j] * amplitude[j]);
        let mut right_padded = vec![0.0; kp * right.ncols()];
        for (d, col) in right.column_iter().enumerate() {
            right_padded[d * kp..d * kp + k].copy_from_slice(col.as_slice());
        }
        SineKernel {
            left,
            right: right_padded,
            amplitude: pad(amplitude.to_vec()),
            diag: pad(diag),
            damp: pad(damp),
            sin: pad(sin),
            cos: pad(cos),
            mean: pad(mean.as_slice().to_vec()),
            slope,
        }
    }

    /// E\[y\].
    pub fn mean(&self) -> DVectorView<'_, f64> {
        let k = self.slope.len();
        DVectorView::from_slice(&self.mean[..k], k)
    }

    /// Columns `cols` of the upper triangle of Cov\[y\], in order, to `out`, with the
    /// pair loop at `simd`.
    pub fn columns<C: SineColumns>(&self, cols: Range<usize>, simd: SimdLevel, out: &mut C) {
        run_at(
            simd,
            SineCov {
                kernel: self,
                cols,
                out,
            },
        );
    }
}

/// Columns of the upper triangle of the covariance.
struct SineCov<'a, 'k, C> {
    kernel: &'a SineKernel<'k>,
    cols: Range<usize>,
    out: &'a mut C,
}

impl<C: SineColumns> SimdTask for SineCov<'_, '_, C> {
    type Output = ();
    #[inline(always)]
    fn run<A: Arith>(self) {
        let kernel = self.kernel;
        let (k, kp) = (kernel.slope.len(), kernel.diag.len());
        let (mut col, mut minus, mut plus) = (vec![0.0; kp], vec![0.0; kp], vec![0.0; kp]);
        let mut sig = vec![0.0; kp];
        let (left, right) = (kernel.left.as_slice(), kernel.right.as_slice());
        for j in self.cols.start..self.cols.end.min(k) {
            // rows 0..=j, computed over whole vectors (the rows past j are other pairs
            // or padding, finite either way, and dropped below)
            let (n, np) = (j + 1, padded(j + 1));
            let (dj, qj, sj, cj, aj) = (
                kernel.diag[j],
                kernel.damp[j],
                kernel.sin[j],
                kernel.cos[j],
                0.5 * kernel.amplitude[j],
            );
            // σ_lj = Σ_d left_jd right_ld
            let v = &mut sig[..np];
            v.fill(0.0);
            for d in 0..kernel.left.ncols() {
                let ljd = left[d * k + j];
                for (x, r) in v.iter_mut().zip(&right[d * kp..d * kp + np]) {
                    *x = A::mul_add(ljd, *r, *x);
                }
            }
            // the diagonal as E[y] and the slopes have it
            v[j] = dj;
            let v = &sig[..np];
            let (diag, damp) = (&kernel.diag[..np], &kernel.damp[..np]);
            let (sin, cos, amp) = (
                &kernel.sin[..np],
                &kernel.cos[..np],
                &kernel.amplitude[..np],
            );
            let (c, em, ep) = (&mut col[..np], &mut minus[..np], &mut plus[..np]);
            for l in 0..np {
                let h = 0.5 * (dj + diag[l]);
                let q = qj * damp[l];
                let (cc, ss) = (cj * cos[l], sj * sin[l]);
                em[l] = exp_approx::<A>(v[l] - h);
                ep[l] = exp_approx::<A>(-v[l] - h);
                c[l] = ((em[l] - q) * (cc + ss) - (ep[l] - q) * (cc - ss)) * (aj * amp[l]);
            }
            let cjj = c[j];
            c[j..].fill(0.0);
            let col = SineColumn {
                upper: &c[..padded(j)],
                diag: cjj,
                mean: &kernel.mean,
                minus: &em[..n],
                plus: &ep[..n],
            };
            self.out.column::<A>(j, col);
        }
    }
}

/// The values (e_k sin u_k)_k at a point x.
pub fn phase_values<T: Scalar>(phases: &[Phase], x: &DVector<T>) -> DVector<T> {
    DVector::from_fn(phases.len(), |k, _| phases[k].value(x[phases[k].index]))
}

/// The values of [`phase_values`] at every row of `xs`, one row each.
pub fn phase_rows(phases: &[Phase], xs: &DMatrix<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(xs.nrows(), phases.len(), |r, k| {
        phases[k].value(xs[(r, phases[k].index)])
    })
}

impl Phase {
    /// e sin(s x + φ) at the phase's input value x.
    #[inline]
    fn value<T: Scalar>(&self, x: T) -> T {
        (x * T::cst(self.scale) + T::cst(self.shift)).sin() * T::cst(self.amplitude)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vectorised kernel's columns collected into a matrix.
    struct WriteColumns<'a>(&'a mut DMatrix<f64>);

    impl SineColumns for WriteColumns<'_> {
        fn column<A: Arith>(&mut self, j: usize, col: SineColumn<'_>) {
            self.0
                .view_mut((0, j), (j, 1))
                .copy_from_slice(&col.upper[..j]);
            self.0[(j, j)] = col.diag;
        }
    }

    fn sine_moments_fast(
        mu: &[f64],
        left: &DMatrix<f64>,
        right: &DMatrix<f64>,
        amplitude: &[f64],
        simd: SimdLevel,
    ) -> SineMoments<f64> {
        let k = mu.len();
        let mut cov = DMatrix::zeros(k, k);
        let kernel = SineKernel::new(mu, left, right, amplitude);
        kernel.columns(0..k, simd, &mut WriteColumns(&mut cov));
        let (mean, slope) = (kernel.mean().into_owned(), kernel.slope);
        cov.fill_lower_triangle_with_upper_triangle();
        SineMoments { mean, cov, slope }
    }
    use crate::node::ExactMoments;
    use crate::transforms::Trig;

    /// The vectorised kernel against the generic one at every level this processor
    /// has, over phases with small and huge variances and strong correlations.
    #[test]
    fn the_fast_sine_kernel_equals_the_generic_one() {
        let k = 37;
        let omega = DMatrix::from_fn(k, 3, |j, c| ((j * 7 + c * 3) % 11) as f64 / 3.0 - 1.5);
        let s = DMatrix::from_row_slice(3, 3, &[0.5, 0.2, 0.0, 0.2, 0.3, 0.1, 0.0, 0.1, 0.4]);
        for scale in [1e-3, 1.0, 30.0, 900.0] {
            let left = &omega * (&s * scale);
            let sig = &left * omega.transpose();
            let mu: Vec<f64> = (0..k).map(|j| 0.37 * j as f64 - 2.0).collect();
            let amp: Vec<f64> = (0..k).map(|j| 0.5 + (j % 3) as f64).collect();
            let want = sine_moments(&mu, &sig, &amp);
            for simd in SimdLevel::supported() {
                let got = sine_moments_fast(&mu, &left, &omega, &amp, simd);
                let err = (&got.cov - &want.cov).amax() / want.cov.amax();
                assert!(err < 1e-13, "{simd:?} scale {scale}: {err:e}");
                assert_eq!(got.mean, want.mean);
                assert_eq!(got.slope, want.slope);
            }
        }
    }

    /// For a huge angle variance sin and cos become independent with variance ½; the
    /// factors e^{−σ} and e^{σ} of the covariance must not be formed separately.
    #[test]
    fn huge_variances_give_the_uniform_limit() {
        let trig = Trig::unit(1, vec![0]).expect("trig");
        for s in [700.0, 800.0, 1e5] {
            let g = crate::belief::Gaussian::new(
                DVector::from_vec(vec![0.3]),
                DMatrix::from_element(1, 1, s),
            )
            .expect("belief");
            let m = trig.propagate(&g).expect("moments");
            assert!(m.mean.amax() < 1e-100, "{s}: {}", m.mean);
            assert!(
                (&m.cov - DMatrix::identity(2, 2) * 0.5).amax() < 1e-12,
                "{s}: {}",
                m.cov
            );
        }
    }
}
