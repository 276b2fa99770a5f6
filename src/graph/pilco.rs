//! pilco-matlab's one-step graph, written in the graph language.

use super::{GraphBuilder, Port};
use crate::error::Result;
use crate::node::{Evaluate, ExactMoments};
use crate::transforms::{Affine, Trig};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// The plant layout of a PILCO scenario (pilco-matlab's `plant` fields, 0-based).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PilcoLayout {
    /// Dimension D₀ of the state.
    pub state_dim: usize,
    /// Angles, augmented with their sine and cosine (`angi`).
    pub angles: Vec<usize>,
    /// Indices into [x; sin/cos of the angles] read by the policy (`poli`).
    pub policy_inputs: Vec<usize>,
    /// Indices into the same read by the dynamics model, before the action (`dyni`).
    pub dynamics_inputs: Vec<usize>,
    /// State entries whose model target is the difference xₜ₊₁ − xₜ (`difi`).
    pub differences: Vec<usize>,
}

impl PilcoLayout {
    /// The cart-pole of pilco-matlab: x = [cart position, cart velocity, angular
    /// velocity, angle]; policy and model read [x_c, v, ω, sin θ, cos θ].
    pub fn cart_pole() -> Self {
        PilcoLayout {
            state_dim: 4,
            angles: vec![3],
            policy_inputs: vec![0, 1, 2, 4, 5],
            dynamics_inputs: vec![0, 1, 2, 4, 5],
            differences: vec![0, 1, 2, 3],
        }
    }

    /// Dimension of the augmented state [x; sin θ₁, cos θ₁, …].
    pub fn augmented_dim(&self) -> usize {
        self.state_dim + 2 * self.angles.len()
    }

    /// Checks every index: angles and differences inside the state, the policy's
    /// and the model's inputs inside the augmented state, and no index listed twice
    /// in one list.
    pub fn check(&self) -> Result<()> {
        let aug = self.augmented_dim();
        for (what, list, bound) in [
            ("angles", &self.angles, self.state_dim),
            ("differences", &self.differences, self.state_dim),
            ("policy_inputs", &self.policy_inputs, aug),
            ("dynamics_inputs", &self.dynamics_inputs, aug),
        ] {
            for (k, &i) in list.iter().enumerate() {
                if i >= bound {
                    return Err(crate::Error::invalid(
                        format!("PilcoLayout {what}"),
                        format!("index {i} outside 0..{bound}"),
                    ));
                }
                if list[..k].contains(&i) {
                    return Err(crate::Error::invalid(
                        format!("PilcoLayout {what}"),
                        format!("index {i} listed twice"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// [x; sin θ₁, cos θ₁, …]: the state augmented as the graph's `trig` node does
    /// (an error when x is not of the state's dimension or the layout is invalid).
    pub fn augment(&self, x: &[f64]) -> Result<Vec<f64>> {
        self.check()?;
        if x.len() != self.state_dim {
            return Err(crate::Error::dims(
                "PilcoLayout state",
                self.state_dim,
                x.len(),
            ));
        }
        let mut a = x.to_vec();
        for &i in &self.angles {
            a.push(x[i].sin());
            a.push(x[i].cos());
        }
        Ok(a)
    }

    /// `indices` of the augmented state of x.
    pub fn select(&self, x: &[f64], indices: &[usize]) -> Result<Vec<f64>> {
        let aug = self.augment(x)?;
        indices
            .iter()
            .map(|&i| {
                aug.get(i).copied().ok_or_else(|| {
                    crate::Error::invalid(
                        "augmented state index",
                        format!("{i} outside 0..{}", aug.len()),
                    )
                })
            })
            .collect()
    }

    /// GP training data from transitions (xₜ, uₜ) → xₜ₊₁ (rows of `states`,
    /// `actions`, `next`): inputs [augment(xₜ)\[dynamics_inputs\]; uₜ], targets
    /// xₜ₊₁ − xₜ on `differences` and xₜ₊₁ elsewhere.
    pub fn model_data(
        &self,
        states: &DMatrix<f64>,
        actions: &DMatrix<f64>,
        next: &DMatrix<f64>,
    ) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
        let (n, d0) = states.shape();
        if d0 != self.state_dim || next.ncols() != d0 {
            return Err(crate::Error::dims("transition states", self.state_dim, d0));
        }
        if actions.nrows() != n || next.nrows() != n {
            return Err(crate::Error::dims(
                "transitions (rows)",
                n,
                actions.nrows().min(next.nrows()),
            ));
        }
        let u = actions.ncols();
        let k = self.dynamics_inputs.len();
        let mut inputs = DMatrix::zeros(n, k + u);
        let mut targets = DMatrix::zeros(n, d0);
        for r in 0..n {
            let x: Vec<f64> = states.row(r).iter().copied().collect();
            for (c, v) in self
                .select(&x, &self.dynamics_inputs)?
                .into_iter()
                .enumerate()
            {
                inputs[(r, c)] = v;
            }
            for c in 0..u {
                inputs[(r, k + c)] = actions[(r, c)];
            }
            for c in 0..d0 {
                let base = if self.differences.contains(&c) {
                    x[c]
                } else {
                    0.0
                };
                targets[(r, c)] = next[(r, c)] - base;
            }
        }
        Ok((inputs, targets))
    }

    /// The pendulum: x = [angular velocity, angle]; [ω, sin θ, cos θ] is read.
    pub fn pendulum() -> Self {
        PilcoLayout {
            state_dim: 2,
            angles: vec![1],
            policy_inputs: vec![0, 2, 3],
            dynamics_inputs: vec![0, 2, 3],
            differences: vec![0, 1],
        }
    }

    /// pilco-matlab's double pendulum (settings_dp.m): state [θ̇₁, θ̇₂, θ₁, θ₂]; the
    /// policy and the model read [θ̇₁, θ̇₂, sin θ₁, cos θ₁, sin θ₂, cos θ₂] (poli = dyni
    /// = [1 2 5 6 7 8]), all four predicted as differences.
    pub fn double_pendulum() -> Self {
        PilcoLayout {
            state_dim: 4,
            angles: vec![2, 3],
            policy_inputs: vec![0, 1, 4, 5, 6, 7],
            dynamics_inputs: vec![0, 1, 4, 5, 6, 7],
            differences: vec![0, 1, 2, 3],
        }
    }

    /// pilco-matlab's cart-double-pendulum (settings_cdp.m): state
    /// [x, ẋ, θ̇₂, θ̇₃, θ₂, θ₃]; the policy and the model read [x, ẋ, θ̇₂, θ̇₃, sin θ₂,
    /// cos θ₂, sin θ₃, cos θ₃] (poli = dyni = [1 2 3 4 7 8 9 10]), all six predicted
    /// as differences.
    pub fn cart_double_pendulum() -> Self {
        PilcoLayout {
            state_dim: 6,
            angles: vec![4, 5],
            policy_inputs: vec![0, 1, 2, 3, 6, 7, 8, 9],
            dynamics_inputs: vec![0, 1, 2, 3, 6, 7, 8, 9],
            differences: vec![0, 1, 2, 3, 4, 5],
        }
    }
}

/// The PILCO step as a graph (conformance README §5.8):
///
/// ```text
/// x ──► trig = [sin θ, cos θ] ──► aug = [x; trig]
/// aug[policy_inputs] ──► policy ──► u
/// [aug[dynamics_inputs]; u] ──► dynamics ──► Δ
/// x' = x + Δ on `differences`, Δ elsewhere;   cost(x')
/// ```
///
/// Nodes are named `trig`, `policy`, `dynamics`, `next state` and `cost`; the policy's
/// parameters are marked. Compile the returned builder with the strategies you want.
pub fn pilco_graph<P, G, C>(
    layout: &PilcoLayout,
    policy: P,
    dynamics: G,
    cost: C,
) -> Result<GraphBuilder>
where
    P: ExactMoments + Evaluate + Send + Sync + std::fmt::Debug + 'static,
    G: ExactMoments + Evaluate + Send + Sync + std::fmt::Debug + 'static,
    C: ExactMoments + Evaluate + Send + Sync + std::fmt::Debug + 'static,
{
    pilco_graph_with(layout, policy, cost, |g, input| {
        g.node("dynamics", dynamics, input)
    })
}

/// [`pilco_graph`] with the dynamics node added by `dynamics` (given the builder and
/// the model's input port [aug\[dynamics_inputs\]; u], it returns the node's output
/// port Δ): a model without exact moments goes in as a
/// [`point_node`](GraphBuilder::point_node), for particle rollouts only.
///
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use propel::costs::TrigSaturatingCost;
/// use propel::graph::{PilcoLayout, pilco_graph_with};
/// use propel::policies::OpenLoop;
/// use propel::transforms::Affine;
/// use std::f64::consts::PI;
/// let layout = PilcoLayout::pendulum();
/// let cost = TrigSaturatingCost::pendulum(1.0, DVector::from_vec(vec![0.0, PI]), vec![0.5])?;
/// let policy = OpenLoop::new(layout.policy_inputs.len(), DVector::zeros(1))?;
/// // A "model" that predicts no change, as a point node.
/// let still = Affine::new(DMatrix::zeros(2, 4), DVector::zeros(2))?;
/// let g = pilco_graph_with(&layout, policy, cost, |g, input| {
///     g.point_node("dynamics", still, input)
/// })?;
/// assert!(g.compile(&[propel::graph::Strategy::Linearize]).is_ok());
/// # Ok::<(), propel::Error>(())
/// ```
pub fn pilco_graph_with<P, C>(
    layout: &PilcoLayout,
    policy: P,
    cost: C,
    dynamics: impl FnOnce(&mut GraphBuilder, &Port) -> Result<Port>,
) -> Result<GraphBuilder>
where
    P: ExactMoments + Evaluate + Send + Sync + std::fmt::Debug + 'static,
    C: ExactMoments + Evaluate + Send + Sync + std::fmt::Debug + 'static,
{
    layout.check()?;
    let d0 = layout.state_dim;
    let mut g = GraphBuilder::new(d0);
    let x = g.state();
    let trig = g.node("trig", Trig::unit(d0, layout.angles.clone())?, &x)?;
    let aug = g.concat(&[&x, &trig]);
    let policy_in = g.select(&aug, &layout.policy_inputs)?;
    let u = g.node("policy", policy, &policy_in)?;
    let model_in = g.concat(&[&g.select(&aug, &layout.dynamics_inputs)?, &u]);
    let delta = dynamics(&mut g, &model_in)?;
    let mut p = DMatrix::zeros(d0, 2 * d0);
    for k in 0..d0 {
        p[(k, d0 + k)] = 1.0;
    }
    for &k in &layout.differences {
        p[(k, k)] = 1.0;
    }
    let x_delta = g.concat(&[&x, &delta]);
    let next = g.node("next state", Affine::new(p, DVector::zeros(d0))?, &x_delta)?;
    g.set_next_state(&next)?;
    g.cost("cost", cost, &next)?;
    g.mark("policy")?;
    Ok(g)
}
