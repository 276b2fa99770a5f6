//! The shared kernel: moments of amplitude-weighted sines of affine phases.
//!
//! For u_k = a_k x_{i_k} + b_k (a Gaussian vector when x is) and y_k = e_k sin u_k:
//!
//! * E[y_k] = e_k exp(−σ_kk/2) sin μ_k
//! * Cov[y_j, y_k] = e_j e_k/2 · [q(e^{σ_jk} − 1) cos(μ_j − μ_k) − q(e^{−σ_jk} − 1) cos(μ_j + μ_k)],
//!   q = exp(−(σ_jj + σ_kk)/2)
//! * Σx⁻¹Cov[x, y_k] = a_k e_k exp(−σ_kk/2) cos μ_k · unit(i_k)   (Stein's lemma)
//!
//! [`sine_moments`] is the kernel for any Gaussian phase vector: the sine transforms
//! use it with one input variable per phase, random Fourier features with dense
//! directions u_j = ω_jᵀx + b_j.

use crate::belief::Moments;
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};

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
pub struct SineMoments<T: Scalar> {
    /// E[y].
    pub mean: DVector<T>,
    /// Cov[y].
    pub cov: DMatrix<T>,
    /// g_k = e_k E[cos u_k] = e_k exp(−σ_kk/2) cos μ_k: by Stein's lemma
    /// Cov[x, y_k] = s ω_k g_k when u_k = ω_kᵀx + b_k.
    pub slope: DVector<T>,
}

/// The kernel shared by the sine transforms and random Fourier features: moments of
/// e_k sin u_k for u ~ N(`mu`, `sig`) with amplitudes `amplitude`.
pub fn sine_moments<T: Scalar>(mu: &[T], sig: &DMatrix<T>, amplitude: &[f64]) -> SineMoments<T> {
    let k = mu.len();
    let half = T::cst(0.5);
    let damp: Vec<T> = (0..k).map(|j| (-sig[(j, j)] * half).exp()).collect();
    let mean = DVector::from_fn(k, |j, _| damp[j] * mu[j].sin() * T::cst(amplitude[j]));
    let slope = DVector::from_fn(k, |j, _| damp[j] * mu[j].cos() * T::cst(amplitude[j]));
    let mut cov = DMatrix::zeros(k, k);
    for j in 0..k {
        for l in 0..=j {
            // q (e^{±v} − 1) with q = e^{−h}, h = (σ_jj + σ_ll)/2, written as
            // e^{±v − h} − q: for large variances q underflows and e^v overflows, and
            // their product would be 0·∞.
            let h = (sig[(j, j)] + sig[(l, l)]) * half;
            let q = damp[j] * damp[l];
            let v = sig[(j, l)];
            let c = (((v - h).exp() - q) * (mu[j] - mu[l]).cos()
                - ((-v - h).exp() - q) * (mu[j] + mu[l]).cos())
                * T::cst(0.5 * amplitude[j] * amplitude[l]);
            cov[(j, l)] = c;
            cov[(l, j)] = c;
        }
    }
    SineMoments { mean, cov, slope }
}

/// The values (e_k sin u_k)_k at a point x.
pub fn phase_values<T: Scalar>(phases: &[Phase], x: &DVector<T>) -> DVector<T> {
    DVector::from_fn(phases.len(), |k, _| {
        let p = &phases[k];
        (x[p.index] * T::cst(p.scale) + T::cst(p.shift)).sin() * T::cst(p.amplitude)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node::ExactMoments;
    use crate::transforms::Trig;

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
