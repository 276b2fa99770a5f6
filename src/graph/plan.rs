//! A compiled graph: one strategy per node, ready to roll beliefs forward.

use super::Strategy;
use super::binding::Binding;
use super::particle_node::{ParticleNoise, ParticleStates, particle_moments};
use super::step_node::StepNode;
use crate::belief::{Gaussian, append_moments};
use crate::derivatives::{MomentAdjoint, PreparedMoments};
use crate::error::{Error, Result};
use nalgebra::DMatrix;
use std::fmt::Write;
use std::ops::Range;
use std::sync::Arc;

/// Per node of a plan, what it prepared from θ for every step of a rollout
/// ([`StepNode::prepare`]); `None` for nodes evaluated from their parameters in each
/// step.
pub(crate) type Preparations = Vec<Option<Arc<dyn PreparedMoments>>>;

/// A node of a compiled plan.
#[derive(Debug)]
pub(crate) struct PlanNode {
    pub name: String,
    pub node: Box<dyn StepNode>,
    pub input: Vec<usize>,
    pub output_start: usize,
    pub is_cost: bool,
    pub strategy: Strategy,
    pub reason: String,
    /// Which parameter values it is evaluated at in each step.
    pub binding: Binding,
}

/// What the backward pass needs of one node in one step.
#[derive(Debug)]
pub(crate) struct NodeRecord {
    /// Joint dimension before the node appended its outputs.
    pub d_old: usize,
    /// Σ_old[:, input] (d_old × input dim).
    pub cross: DMatrix<f64>,
    /// The vector–Jacobian product of (M, S, C) with respect to (m_in, s_in, θ_node).
    pub adjoint: Box<dyn MomentAdjoint>,
}

/// The outcome of one step.
#[derive(Debug)]
pub(crate) struct StepRecord {
    pub next: Gaussian,
    pub cost_mean: f64,
    pub cost_var: f64,
    /// Per node, when recorded for gradients.
    pub nodes: Vec<NodeRecord>,
}

/// A compiled one-step graph. Made by [`GraphBuilder::compile`](super::GraphBuilder::compile).
#[derive(Debug)]
pub struct Plan {
    state_dim: usize,
    pub(crate) nodes: Vec<PlanNode>,
    pub(crate) next_state: Vec<usize>,
    discount: f64,
    theta: Vec<f64>,
}

impl Plan {
    pub(crate) fn new(
        state_dim: usize,
        nodes: Vec<PlanNode>,
        next_state: Vec<usize>,
        discount: f64,
        theta: Vec<f64>,
    ) -> Self {
        Plan {
            state_dim,
            nodes,
            next_state,
            discount,
            theta,
        }
    }

    /// Dimension of the state.
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }

    /// The discount γ.
    pub fn discount(&self) -> f64 {
        self.discount
    }

    /// Whether some node is propagated by particles.
    pub fn has_particles(&self) -> bool {
        self.nodes
            .iter()
            .any(|n| matches!(n.strategy, Strategy::Particles(_)))
    }

    /// node → strategy and why, one line per node, in execution order.
    pub fn explain(&self) -> String {
        let mut out = String::new();
        for n in &self.nodes {
            let marked = if n.binding.is_marked() {
                ", parameters marked"
            } else {
                ""
            };
            let role = if n.is_cost { " [cost]" } else { "" };
            let _ = writeln!(
                out,
                "{}{role} ({}, {} → {}): {} — {}{marked}",
                n.name,
                n.node.kind(),
                n.node.input_dim(),
                n.node.output_dim(),
                n.strategy,
                n.reason
            );
        }
        out
    }

    /// The marked parameters θ, node after node in graph order.
    pub fn params(&self) -> &[f64] {
        &self.theta
    }

    /// Where each marked node's parameters sit in θ (all steps of a node marked per
    /// step: step t's block follows step t − 1's).
    pub fn param_blocks(&self) -> Vec<(&str, Range<usize>)> {
        self.nodes
            .iter()
            .filter_map(|n| n.binding.block().map(|r| (n.name.as_str(), r)))
            .collect()
    }

    /// Checks a parameter vector given to an evaluation: θ's length and finiteness.
    pub(crate) fn check_theta(&self, theta: &[f64]) -> Result<()> {
        if theta.len() != self.theta.len() {
            return Err(Error::dims(
                "plan parameters",
                self.theta.len(),
                theta.len(),
            ));
        }
        crate::linalg::check_finite("plan parameters", theta)
    }

    /// Checks that every node's binding covers `horizon` steps.
    pub(crate) fn check_horizon(&self, horizon: usize) -> Result<()> {
        self.nodes
            .iter()
            .try_for_each(|n| n.binding.check_horizon(&n.name, horizon))
    }

    /// Replaces the node `name` by `node` (a refitted model, say) without rebuilding
    /// the graph: same input and output dimensions, the same number of parameters when
    /// the node is marked, and support for the strategy the plan chose for it. On an
    /// error the plan keeps its node.
    pub fn replace_node(&mut self, name: &str, node: Box<dyn StepNode>) -> Result<()> {
        let n = self
            .nodes
            .iter_mut()
            .find(|n| n.name == name)
            .ok_or_else(|| Error::Graph {
                node: name.to_string(),
                reason: "no such node to replace".into(),
            })?;
        if node.input_dim() != n.node.input_dim() {
            return Err(Error::dims(
                format!("inputs of replacement for {name}"),
                n.node.input_dim(),
                node.input_dim(),
            ));
        }
        if node.output_dim() != n.node.output_dim() {
            return Err(Error::dims(
                format!("outputs of replacement for {name}"),
                n.node.output_dim(),
                node.output_dim(),
            ));
        }
        if n.binding.is_marked() && node.params().len() != n.node.params().len() {
            return Err(Error::dims(
                format!("parameters of replacement for {name}"),
                n.node.params().len(),
                node.params().len(),
            ));
        }
        node.supports(n.strategy)
            .map_err(|missing| Error::UnsupportedStrategy {
                node: name.to_string(),
                requested: n.strategy.to_string(),
                missing,
            })?;
        n.node = node;
        Ok(())
    }

    /// Replaces the plan's default θ (same length and layout as
    /// [`params`](Self::params)), the one [`rollout`](Self::rollout) and
    /// [`rollout_with_gradient`](Self::rollout_with_gradient) use. The `_at` methods
    /// take θ as an argument instead.
    pub fn set_params(&mut self, theta: &[f64]) -> Result<()> {
        self.check_theta(theta)?;
        self.theta.copy_from_slice(theta);
        Ok(())
    }

    /// What the nodes whose marked parameters are shared by every step (a feedback
    /// policy) and whose strategy allows it compute from θ once per rollout.
    pub(crate) fn prepare(&self, theta: &[f64]) -> Result<Preparations> {
        self.nodes
            .iter()
            .map(|n| match n.binding {
                Binding::Shared { .. } => {
                    let Some(params) = n.binding.values(theta, 1) else {
                        return Ok(None);
                    };
                    n.node
                        .prepare(n.strategy, &params)
                        .transpose()
                        .map_err(|e| Error::Rollout {
                            node: n.name.clone(),
                            step: 1,
                            source: Box::new(e),
                        })
                }
                _ => Ok(None),
            })
            .collect()
    }

    /// One step from xₜ at parameters θ: the joint is built node by node with the
    /// append rule; with `record` every node's adjoint is kept for the backward pass.
    /// A node with a preparation (`prepared`, per node) is evaluated from it.
    pub(crate) fn step(
        &self,
        theta: &[f64],
        prepared: &[Option<Arc<dyn PreparedMoments>>],
        x: &Gaussian,
        t: usize,
        record: bool,
        particles: &mut ParticleStates<f64>,
    ) -> Result<StepRecord> {
        if x.dim() != self.state_dim {
            return Err(Error::dims("state belief", self.state_dim, x.dim()));
        }
        let mut mean = x.mean().clone();
        let mut cov = x.cov().clone();
        let mut records = Vec::with_capacity(if record { self.nodes.len() } else { 0 });
        let mut cost_idx = Vec::new();
        for (index, n) in self.nodes.iter().enumerate() {
            let d_old = mean.len();
            let idx = &n.input;
            let input = Gaussian::new_unchecked(
                nalgebra::DVector::from_fn(idx.len(), |i, _| mean[idx[i]]),
                DMatrix::from_fn(idx.len(), idx.len(), |i, j| cov[(idx[i], idx[j])]),
            );
            let params = n.binding.values(theta, t);
            let params = params.as_deref();
            let prep = prepared.get(index).and_then(Option::as_ref);
            let wrap = |e: Error| Error::Rollout {
                node: n.name.clone(),
                step: t,
                source: Box::new(e),
            };
            let (moments, adjoint) = if let Strategy::Particles(p) = n.strategy {
                if record {
                    return Err(Error::UnsupportedStrategy {
                        node: n.name.clone(),
                        requested: n.strategy.to_string(),
                        missing: "reverse chaining of local Jacobians (fantasy data couple \
                                  the steps; rollout_with_gradient uses forward sensitivities)"
                            .into(),
                    });
                }
                let noise = ParticleNoise::draw(p, index, t, idx.len(), n.node.output_dim())
                    .map_err(wrap)?;
                let m = particle_moments(
                    n.node.as_ref(),
                    params,
                    input.mean(),
                    input.cov(),
                    &noise,
                    particles.sampler(index),
                )
                .map_err(wrap)?;
                (m, None)
            } else if record {
                let a = match prep {
                    Some(p) => p.adjoint(&input),
                    None => n.node.adjoint(n.strategy, params, &input),
                }
                .map_err(wrap)?;
                (a.moments().clone(), Some(a))
            } else {
                let m = match prep {
                    Some(p) => p.moments(&input),
                    None => n.node.moments(n.strategy, params, &input),
                };
                (m.map_err(wrap)?, None)
            };
            if let Some(i) = moments.flatten().iter().position(|v| !v.is_finite()) {
                return Err(wrap(Error::NonFinite {
                    context: "node moments".into(),
                    index: i,
                    value: moments.flatten()[i],
                }));
            }
            if let Some(adjoint) = adjoint {
                records.push(NodeRecord {
                    d_old,
                    cross: DMatrix::from_fn(d_old, idx.len(), |i, k| cov[(i, idx[k])]),
                    adjoint,
                });
            }
            if n.is_cost {
                cost_idx.push(n.output_start);
            }
            (mean, cov) = append_moments(&mean, &cov, idx, &moments);
        }
        let ns = &self.next_state;
        let next_mean = nalgebra::DVector::from_fn(ns.len(), |i, _| mean[ns[i]]);
        let mut next_cov = DMatrix::from_fn(ns.len(), ns.len(), |i, j| cov[(ns[i], ns[j])]);
        crate::linalg::symmetrise(&mut next_cov);
        let cost_mean = cost_idx.iter().map(|&i| mean[i]).sum();
        let cost_var = cost_idx
            .iter()
            .flat_map(|&i| cost_idx.iter().map(move |&j| (i, j)))
            .map(|(i, j)| cov[(i, j)])
            .sum();
        Ok(StepRecord {
            next: Gaussian::new_unchecked(next_mean, next_cov),
            cost_mean,
            cost_var,
            nodes: records,
        })
    }
}
