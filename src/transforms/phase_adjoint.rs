//! The reverse of [`phase_moments`]: the vector–Jacobian product of the moments of
//! amplitude-weighted sines of affine phases, so that [`Trig`](super::Trig),
//! [`Sin`](super::Sin) and the costs built on them need no dual-number Jacobian.
//!
//! With u ~ N(μ, σ) the phases, q_j = e^{−σ_jj/2}, M_j = e_j q_j sin μ_j and the slope
//! g_j = e_j q_j cos μ_j (C's entry), and for a pair l ≤ j, with h = (σ_jj + σ_ll)/2,
//! v = σ_jl, q = q_j q_l, e^∓ = e^{±v − h} and A = e_j e_l/2 (the forward kernel's
//! safe form),
//!
//! S_jl = A[(e^∓ − q) cos(μ_j − μ_l) − (e^± − q) cos(μ_j + μ_l)],
//!
//! ∂S_jl/∂v = A[e^∓ cos(μ_j − μ_l) + e^± cos(μ_j + μ_l)], ∂S_jl/∂h = −S_jl,
//! ∂S_jl/∂μ_j = A[−(e^∓ − q) sin(μ_j − μ_l) + (e^± − q) sin(μ_j + μ_l)] and
//! ∂S_jl/∂μ_l = A[(e^∓ − q) sin(μ_j − μ_l) + (e^± − q) sin(μ_j + μ_l)];
//! ∂M_j/∂μ_j = g_j, ∂g_j/∂μ_j = −M_j, and both scale by −½ with σ_jj. The phases are
//! u_j = a_j x_{i_j} + b_j: m̄_{i_j} gathers a_j μ̄_j and s̄_{i_j i_l} gathers
//! a_j a_l σ̄_jl.

use super::phases::{Phase, phase_moments};
use crate::belief::{Gaussian, Moments};
use crate::derivatives::{InputAdjoint, MomentAdjoint, check_adjoint_shape};
use crate::error::Result;
use crate::linalg::symmetrise;
use crate::node::{Node, check_input};
use nalgebra::{DMatrix, DVector};

/// The adjoint of [`phase_moments`] at one input, kept from the forward pass.
#[derive(Debug, Clone)]
pub(crate) struct PhaseAdjoint {
    moments: Moments<f64>,
    phases: Vec<Phase>,
    /// The phases' means μ.
    mu: Vec<f64>,
    /// The phases' covariance σ.
    sig: DMatrix<f64>,
}

impl PhaseAdjoint {
    /// The moments of the phases' sines at x ~ N(`m`, `s`) and what their adjoint
    /// needs; the caller has checked the input's shape.
    pub(crate) fn new(phases: Vec<Phase>, m: &DVector<f64>, s: &DMatrix<f64>) -> Self {
        let moments = phase_moments(&phases, m, s);
        let mu = phases
            .iter()
            .map(|p| m[p.index] * p.scale + p.shift)
            .collect();
        let sig = DMatrix::from_fn(phases.len(), phases.len(), |a, b| {
            s[(phases[a].index, phases[b].index)] * phases[a].scale * phases[b].scale
        });
        PhaseAdjoint {
            moments,
            phases,
            mu,
            sig,
        }
    }

    /// [`new`](Self::new) for the sine kernel of `node` over `phases`, after checking
    /// `input` (and `params`, when given) against the node.
    pub(crate) fn checked<N: Node + ?Sized>(
        node: &N,
        phases: Vec<Phase>,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<Self> {
        check_input(node, params, input.mean(), input.cov())?;
        Ok(Self::new(phases, input.mean(), input.cov()))
    }

    /// [`checked`](Self::checked) as a node's
    /// [`moments_with_adjoint`](crate::node::ExactMoments::moments_with_adjoint)
    /// returns it.
    pub(crate) fn for_node<N: Node + ?Sized>(
        node: &N,
        phases: Vec<Phase>,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        Some(
            Self::checked(node, phases, params, input)
                .map(|a| Box::new(a) as Box<dyn MomentAdjoint>),
        )
    }

    /// μ̄ and the gradient σ̄ with respect to the entries of σ the kernel reads (l ≤ j),
    /// for the adjoints of the mean, the covariance and the slopes.
    fn phase_adjoint(
        &self,
        mean_bar: &DVector<f64>,
        cov_bar: &DMatrix<f64>,
        slope_bar: &[f64],
    ) -> (Vec<f64>, DMatrix<f64>) {
        let k = self.phases.len();
        let (mu, sig) = (&self.mu, &self.sig);
        let amp: Vec<f64> = self.phases.iter().map(|p| p.amplitude).collect();
        let damp: Vec<f64> = (0..k).map(|j| (-0.5 * sig[(j, j)]).exp()).collect();
        let (sin, cos): (Vec<f64>, Vec<f64>) = mu.iter().map(|u| (u.sin(), u.cos())).unzip();
        let mut mu_bar = vec![0.0; k];
        let mut sig_bar = DMatrix::zeros(k, k);
        for j in 0..k {
            let mean = amp[j] * damp[j] * sin[j];
            let slope = amp[j] * damp[j] * cos[j];
            mu_bar[j] += mean_bar[j] * slope - slope_bar[j] * mean;
            sig_bar[(j, j)] -= 0.5 * (mean_bar[j] * mean + slope_bar[j] * slope);
            for l in 0..=j {
                let w = if l == j {
                    cov_bar[(j, j)]
                } else {
                    cov_bar[(j, l)] + cov_bar[(l, j)]
                };
                let h = 0.5 * (sig[(j, j)] + sig[(l, l)]);
                let q = damp[j] * damp[l];
                let v = sig[(j, l)];
                let (cc, ss) = (cos[j] * cos[l], sin[j] * sin[l]);
                let (sc, cs) = (sin[j] * cos[l], cos[j] * sin[l]);
                let (em, ep) = ((v - h).exp(), (-v - h).exp());
                let a = 0.5 * amp[j] * amp[l] * w;
                let c = a * ((em - q) * (cc + ss) - (ep - q) * (cc - ss));
                sig_bar[(j, l)] += a * (em * (cc + ss) + ep * (cc - ss));
                sig_bar[(j, j)] -= 0.5 * c;
                sig_bar[(l, l)] -= 0.5 * c;
                let (sm, sp) = (sc - cs, sc + cs);
                mu_bar[j] += a * (-(em - q) * sm + (ep - q) * sp);
                mu_bar[l] += a * ((em - q) * sm + (ep - q) * sp);
            }
        }
        (mu_bar, sig_bar)
    }
}

impl MomentAdjoint for PhaseAdjoint {
    fn moments(&self) -> &Moments<f64> {
        &self.moments
    }

    fn vjp(&self, bar: &Moments<f64>) -> Result<InputAdjoint> {
        check_adjoint_shape(&self.moments, bar)?;
        let d = self.moments.io.nrows();
        // C's only entries: C[i_j, j] = a_j g_j.
        let slope_bar: Vec<f64> = self
            .phases
            .iter()
            .enumerate()
            .map(|(j, p)| bar.io[(p.index, j)] * p.scale)
            .collect();
        let (mu_bar, sig_bar) = self.phase_adjoint(&bar.mean, &bar.cov, &slope_bar);
        let mut mean = DVector::zeros(d);
        let mut cov = DMatrix::zeros(d, d);
        for (j, pj) in self.phases.iter().enumerate() {
            mean[pj.index] += pj.scale * mu_bar[j];
            for (l, pl) in self.phases.iter().enumerate().take(j + 1) {
                cov[(pj.index, pl.index)] += pj.scale * pl.scale * sig_bar[(j, l)];
            }
        }
        symmetrise(&mut cov);
        Ok(InputAdjoint {
            mean,
            cov,
            params: DVector::zeros(0),
        })
    }
}
