//! The PILCO step with a latent task variable in the state (ML-GP's planning:
//! Sæmundsson, Hofmann & Deisenroth 2018): the state is [x, h], the model reads
//! [aug(x)\[dynamics_inputs\], u, h] and predicts x's change, and h has identity
//! dynamics, so the propagated belief carries h's correlation with the state exactly
//! — a plan sees how what it does depends on which system it is on.

use super::{GraphBuilder, PilcoLayout, pilco_graph_with};
use crate::error::Result;
use crate::node::{Evaluate, ExactMoments};

impl PilcoLayout {
    /// The layout of the state [x, h] with `latent` coordinates h appended: the same
    /// policy and model inputs and differences (indices into the trig augmentation
    /// move past h); h itself is not among the differences, so its next value is what
    /// the model's output carries for it (itself, in [`latent_task_graph`]).
    pub fn with_latent(&self, latent: usize) -> PilcoLayout {
        let d0 = self.state_dim;
        let shift = |list: &[usize]| -> Vec<usize> {
            list.iter()
                .map(|&i| if i < d0 { i } else { i + latent })
                .collect()
        };
        PilcoLayout {
            state_dim: d0 + latent,
            angles: self.angles.clone(),
            policy_inputs: shift(&self.policy_inputs),
            dynamics_inputs: shift(&self.dynamics_inputs),
            differences: self.differences.clone(),
        }
    }
}

/// The PILCO step ([`pilco_graph`](super::pilco_graph)) for `layout`'s state x
/// extended by `latent` task coordinates h:
///
/// ```text
/// [aug(x)[dynamics_inputs]; u; h] ──► dynamics ──► Δx,   x' = x + Δx,   h' = h
/// ```
///
/// `dynamics` is a model over those inputs with one output per state entry of x (a
/// latent-task [`Svgp`](crate::models::Svgp), trained with h last); `cost` reads
/// [x, h] (for instance [`TrigSaturatingCost::with_unscored_states`]). The policy
/// reads `layout.policy_inputs` of x, not h.
///
/// [`TrigSaturatingCost::with_unscored_states`]: crate::costs::TrigSaturatingCost::with_unscored_states
///
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use propel::belief::Gaussian;
/// use propel::costs::TrigSaturatingCost;
/// use propel::graph::{PilcoLayout, Strategy, latent_task_graph};
/// use propel::models::Svgp;
/// use propel::policies::OpenLoop;
/// use std::f64::consts::PI;
/// // A pendulum model over [ω, sin θ, cos θ, u, h] with a random (whitened) q(u).
/// let (d, m) = (5, 6);
/// let hyp = DMatrix::from_fn(d + 2, 2, |k, _| if k == d + 1 { -3.0 } else { 0.0 });
/// let z = DMatrix::from_fn(m, d, |i, k| ((i * d + k) as f64).sin());
/// let v_mean = DMatrix::from_fn(m, 2, |i, a| 0.1 * (i + a) as f64);
/// let v_sqrt = vec![DMatrix::identity(m, m) * 0.1; 2];
/// let model = Svgp::new(hyp, z, v_mean, v_sqrt)?;
/// let layout = PilcoLayout::pendulum();
/// let cost = TrigSaturatingCost::pendulum(1.0, DVector::from_vec(vec![0.0, PI]), vec![0.5])?;
/// let policy = OpenLoop::new(layout.policy_inputs.len(), DVector::zeros(1))?;
/// let g = latent_task_graph(&layout, 1, policy, model, cost.with_unscored_states(1)?)?;
/// let plan = g.compile(&[Strategy::Exact])?;
/// // h keeps its belief through the step, and becomes correlated with the state.
/// let x0 = Gaussian::new(DVector::from_vec(vec![0.0, 0.0, 0.3]), DMatrix::from_diagonal(&DVector::from_vec(vec![0.01, 0.01, 0.5])))?;
/// let r = plan.rollout(&x0, 3)?;
/// let last = r.beliefs.last().unwrap();
/// assert!((last.mean()[2] - 0.3).abs() < 1e-12 && (last.cov()[(2, 2)] - 0.5).abs() < 1e-12);
/// assert!(last.cov()[(0, 2)].abs() > 1e-6);
/// # Ok::<(), propel::Error>(())
/// ```
pub fn latent_task_graph<P, G, C>(
    layout: &PilcoLayout,
    latent: usize,
    policy: P,
    dynamics: G,
    cost: C,
) -> Result<GraphBuilder>
where
    P: ExactMoments + Evaluate + Send + Sync + std::fmt::Debug + 'static,
    G: ExactMoments + Evaluate + Send + Sync + std::fmt::Debug + 'static,
    C: ExactMoments + Evaluate + Send + Sync + std::fmt::Debug + 'static,
{
    let d0 = layout.state_dim;
    pilco_graph_with(&layout.with_latent(latent), policy, cost, |g, input| {
        let state = g.state();
        let h = g.select(&state, &(d0..d0 + latent).collect::<Vec<_>>())?;
        let model_in = g.concat(&[input, &h]);
        let dx = g.node("dynamics", dynamics, &model_in)?;
        Ok(g.concat(&[&dx, &h]))
    })
}
