//! Building a one-step graph.

use super::binding::Binding;
use super::plan::{Plan, PlanNode};
use super::step_node::{ExactNode, FullNode, PointNode, StepNode};
use super::{Port, Strategy};
use crate::error::{Error, Result};
use crate::node::{Evaluate, ExactMoments};
use crate::transforms::Affine;
use std::collections::{HashMap, HashSet};

/// A node added to the graph, before compilation.
#[derive(Debug)]
pub(crate) struct BuiltNode {
    pub name: String,
    pub node: Box<dyn StepNode>,
    pub input: Vec<usize>,
    pub output_start: usize,
    pub is_cost: bool,
}

/// Builds a one-step graph on the joint belief of a step.
///
/// The joint starts with the state xₜ ([`state`](Self::state)); every node reads a
/// [`Port`] (its input variables) and appends its outputs to the joint, returning a
/// port to them. Ports only ever refer to variables that already exist, so a step has
/// no cycles by construction; the feedback edge xₜ → xₜ₊₁ is declared with
/// [`set_next_state`](Self::set_next_state). Dimensions are checked as nodes are
/// added; dangling and unused ports, a missing next state or cost and unknown names
/// are errors of [`compile`](Self::compile).
#[derive(Debug)]
pub struct GraphBuilder {
    id: u64,
    state_dim: usize,
    joint_dim: usize,
    nodes: Vec<BuiltNode>,
    next_state: Option<Port>,
    marked: Vec<String>,
    per_step: HashMap<String, usize>,
    schedules: HashMap<String, Vec<Vec<f64>>>,
    preferences: HashMap<String, Vec<Strategy>>,
    discount: f64,
    dangling: Vec<String>,
}

impl GraphBuilder {
    /// A graph whose state has `state_dim` variables.
    pub fn new(state_dim: usize) -> Self {
        GraphBuilder {
            id: rand::random(),
            state_dim,
            joint_dim: state_dim,
            nodes: Vec::new(),
            next_state: None,
            marked: Vec::new(),
            per_step: HashMap::new(),
            schedules: HashMap::new(),
            preferences: HashMap::new(),
            discount: 1.0,
            dangling: Vec::new(),
        }
    }

    /// The state xₜ.
    pub fn state(&self) -> Port {
        Port {
            graph: self.id,
            indices: (0..self.state_dim).collect(),
        }
    }

    fn check_port(&mut self, what: &str, port: &Port) -> bool {
        if port.graph != self.id || port.indices.iter().any(|&i| i >= self.joint_dim) {
            self.dangling.push(what.to_string());
            return false;
        }
        true
    }

    /// Adds a node with exact moments and point evaluation (every node of this crate)
    /// reading `input`; returns its output port.
    pub fn node<N>(&mut self, name: &str, node: N, input: &Port) -> Result<Port>
    where
        N: ExactMoments + Evaluate + Send + Sync + std::fmt::Debug + 'static,
    {
        self.step_node(name, Box::new(FullNode(node)), input)
    }

    /// Adds a node that only has exact moments (Exact only).
    pub fn exact_node<N>(&mut self, name: &str, node: N, input: &Port) -> Result<Port>
    where
        N: ExactMoments + Send + Sync + std::fmt::Debug + 'static,
    {
        self.step_node(name, Box::new(ExactNode(node)), input)
    }

    /// Adds a node written only as a point function (Linearize and Unscented).
    pub fn point_node<N>(&mut self, name: &str, node: N, input: &Port) -> Result<Port>
    where
        N: Evaluate + Send + Sync + std::fmt::Debug + 'static,
    {
        self.step_node(name, Box::new(PointNode(node)), input)
    }

    /// Adds any [`StepNode`] reading `input`; returns its output port.
    pub fn step_node(&mut self, name: &str, node: Box<dyn StepNode>, input: &Port) -> Result<Port> {
        self.push(name, node, input, false)
    }

    fn push(
        &mut self,
        name: &str,
        node: Box<dyn StepNode>,
        input: &Port,
        is_cost: bool,
    ) -> Result<Port> {
        if self.nodes.iter().any(|n| n.name == name) {
            return Err(Error::Graph {
                node: name.to_string(),
                reason: "a node of this name exists already".into(),
            });
        }
        if node.input_dim() != input.dim() {
            return Err(Error::dims(
                format!("input of node {name}"),
                node.input_dim(),
                input.dim(),
            ));
        }
        self.check_port(&format!("input of node {name}"), input);
        let start = self.joint_dim;
        let e = node.output_dim();
        self.joint_dim += e;
        self.nodes.push(BuiltNode {
            name: name.to_string(),
            node,
            input: input.indices.clone(),
            output_start: start,
            is_cost,
        });
        Ok(Port {
            graph: self.id,
            indices: (start..start + e).collect(),
        })
    }

    /// The variables `indices` (positions within `port`) of a port.
    pub fn select(&self, port: &Port, indices: &[usize]) -> Result<Port> {
        let picked = indices
            .iter()
            .map(|&i| {
                port.indices.get(i).copied().ok_or_else(|| Error::Graph {
                    node: "select".into(),
                    reason: format!("index {i} outside a port of dimension {}", port.dim()),
                })
            })
            .collect::<Result<_>>()?;
        Ok(Port {
            graph: port.graph,
            indices: picked,
        })
    }

    /// The ports one after the other.
    pub fn concat(&self, ports: &[&Port]) -> Port {
        Port {
            graph: ports.first().map(|p| p.graph).unwrap_or(self.id),
            indices: ports
                .iter()
                .flat_map(|p| p.indices.iter().copied())
                .collect(),
        }
    }

    /// a + b, as a new variable block (an exact [`Affine`] node named `name`).
    pub fn add(&mut self, name: &str, a: &Port, b: &Port) -> Result<Port> {
        if a.dim() != b.dim() {
            return Err(Error::dims(
                format!("second operand of {name}"),
                a.dim(),
                b.dim(),
            ));
        }
        let input = self.concat(&[a, b]);
        self.node(name, Affine::sum_of_halves(a.dim()), &input)
    }

    /// Declares xₜ₊₁ (the feedback edge).
    pub fn set_next_state(&mut self, port: &Port) -> Result<()> {
        if port.dim() != self.state_dim {
            return Err(Error::dims("next state", self.state_dim, port.dim()));
        }
        self.check_port("next state", port);
        self.next_state = Some(port.clone());
        Ok(())
    }

    /// Adds a cost node (one output) reading `input`: J sums γᵗ E\[c\] over the steps.
    pub fn cost<N>(&mut self, name: &str, node: N, input: &Port) -> Result<()>
    where
        N: ExactMoments + Evaluate + Send + Sync + std::fmt::Debug + 'static,
    {
        self.cost_node(name, Box::new(FullNode(node)), input)
    }

    /// Adds any one-output [`StepNode`] as a cost.
    pub fn cost_node(&mut self, name: &str, node: Box<dyn StepNode>, input: &Port) -> Result<()> {
        if node.output_dim() != 1 {
            return Err(Error::dims(
                format!("outputs of cost {name}"),
                1,
                node.output_dim(),
            ));
        }
        self.push(name, node, input, true).map(|_| ())
    }

    /// Marks the parameters of node `name` for gradients (and for
    /// [`Plan::set_params`]).
    pub fn mark(&mut self, name: &str) -> Result<()> {
        if !self.nodes.iter().any(|n| n.name == name) {
            return Err(Error::Graph {
                node: name.to_string(),
                reason: "no such node to mark".into(),
            });
        }
        if !self.marked.iter().any(|m| m == name) {
            self.marked.push(name.to_string());
        }
        self.schedules.remove(name);
        Ok(())
    }

    /// Marks the parameters of node `name` per step: θ holds one block of the node's
    /// parameters for each of the `steps` steps (all starting at the node's own
    /// values), step t reads block t − 1, and dJ/dθ has one block per step. An
    /// open-loop action sequence u₀ … u_{H−1} is an
    /// [`OpenLoop`](crate::policies::OpenLoop) node marked per step; rollouts may be at
    /// most `steps` long.
    pub fn mark_per_step(&mut self, name: &str, steps: usize) -> Result<()> {
        if steps == 0 {
            return Err(Error::invalid(
                "steps",
                "a per-step marking needs at least one step",
            ));
        }
        self.mark(name)?;
        self.schedules.remove(name);
        self.per_step.insert(name.to_string(), steps);
        Ok(())
    }

    /// Fixes the parameters of the unmarked node `name` per step: step t (1-based) uses
    /// `values[t − 1]` (each as long as the node's parameter vector), so that a node —
    /// a cost with a moving target, a time-varying constraint — changes with the step
    /// index. Rollouts may be at most `values.len()` steps long.
    pub fn schedule(&mut self, name: &str, values: Vec<Vec<f64>>) -> Result<()> {
        let node = self
            .nodes
            .iter()
            .find(|n| n.name == name)
            .ok_or_else(|| Error::Graph {
                node: name.to_string(),
                reason: "no such node to schedule".into(),
            })?;
        if self.marked.iter().any(|m| m == name) {
            return Err(Error::Graph {
                node: name.to_string(),
                reason: "a marked node takes its parameters from θ, not from a schedule".into(),
            });
        }
        let want = node.node.params().len();
        if values.is_empty() {
            return Err(Error::invalid(
                "schedule",
                "needs values for at least one step",
            ));
        }
        for v in &values {
            if v.len() != want {
                return Err(Error::dims(
                    format!("scheduled parameters of {name}"),
                    want,
                    v.len(),
                ));
            }
            crate::linalg::check_finite("scheduled parameters", v)?;
        }
        self.schedules.insert(name.to_string(), values);
        Ok(())
    }

    /// Strategy preferences for one node, overriding those given to `compile`.
    pub fn prefer(&mut self, name: &str, strategies: &[Strategy]) {
        self.preferences
            .insert(name.to_string(), strategies.to_vec());
    }

    /// The discount γ of J = Σₜ γᵗ E[c(xₜ)] (default 1).
    pub fn discount(&mut self, gamma: f64) {
        self.discount = gamma;
    }

    /// Checks the graph and chooses, for every node, the first strategy of its
    /// preference list (its own from [`prefer`](Self::prefer), else `preferences`)
    /// that it supports.
    pub fn compile(self, preferences: &[Strategy]) -> Result<Plan> {
        if let Some(what) = self.dangling.first() {
            return Err(Error::Graph {
                node: what.clone(),
                reason: "the port belongs to another graph or to no variable of this one".into(),
            });
        }
        let next = self.next_state.clone().ok_or_else(|| Error::Graph {
            node: "graph".into(),
            reason: "no next state: call set_next_state".into(),
        })?;
        if !self.nodes.iter().any(|n| n.is_cost) {
            return Err(Error::Graph {
                node: "graph".into(),
                reason: "no cost: add one with cost()".into(),
            });
        }
        let mut used: HashSet<usize> = next.indices.iter().copied().collect();
        for n in &self.nodes {
            used.extend(n.input.iter().copied());
        }
        for n in &self.nodes {
            let out = n.output_start..n.output_start + n.node.output_dim();
            if !n.is_cost && !out.clone().any(|i| used.contains(&i)) {
                return Err(Error::Graph {
                    node: n.name.clone(),
                    reason: "its output is used by no node, cost or next state".into(),
                });
            }
        }
        let mut nodes = Vec::with_capacity(self.nodes.len());
        let mut offset = 0;
        let mut theta = Vec::new();
        for n in self.nodes {
            let prefs = self
                .preferences
                .get(&n.name)
                .map(Vec::as_slice)
                .unwrap_or(preferences);
            let mut missing = Vec::new();
            let mut chosen = None;
            let marked = self.marked.contains(&n.name);
            for &s in prefs {
                match n
                    .node
                    .supports(s)
                    .and_then(|()| particle_check(&n, s, marked))
                {
                    Ok(()) => {
                        chosen = Some(s);
                        break;
                    }
                    Err(why) => missing.push(format!("{s}: {why}")),
                }
            }
            let strategy = chosen.ok_or_else(|| Error::UnsupportedStrategy {
                node: n.name.clone(),
                requested: prefs
                    .iter()
                    .map(|s| s.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                missing: if missing.is_empty() {
                    "no strategy was requested".into()
                } else {
                    missing.join("; ")
                },
            })?;
            let reason = if missing.is_empty() {
                format!("first preference ({strategy})")
            } else {
                format!("{strategy}; skipped {}", missing.join("; "))
            };
            let binding = if marked {
                let p = n.node.params();
                let len = p.len();
                match self.per_step.get(&n.name) {
                    Some(&steps) => {
                        let b = Binding::PerStep { offset, len, steps };
                        offset += len * steps;
                        for _ in 0..steps {
                            theta.extend_from_slice(&p);
                        }
                        b
                    }
                    None => {
                        let b = Binding::Shared { offset, len };
                        offset += len;
                        theta.extend(p);
                        b
                    }
                }
            } else if let Some(values) = self.schedules.get(&n.name) {
                Binding::Scheduled(values.clone())
            } else {
                Binding::Own
            };
            nodes.push(PlanNode {
                name: n.name,
                node: n.node,
                input: n.input,
                output_start: n.output_start,
                is_cost: n.is_cost,
                strategy,
                reason,
                binding,
            });
        }
        Ok(Plan::new(
            self.state_dim,
            nodes,
            next.indices,
            self.discount,
            theta,
        ))
    }
}

/// What the Particles strategy needs beyond point evaluation: more particles than
/// input dimensions, and function samples (GP nodes) only at fixed parameters.
fn particle_check(n: &BuiltNode, s: Strategy, marked: bool) -> std::result::Result<(), String> {
    let Strategy::Particles(p) = s else {
        return Ok(());
    };
    let d = n.node.input_dim();
    if p.count <= d {
        return Err(format!(
            "{} particles cannot represent its {d}-dimensional input (use more than {d})",
            p.count
        ));
    }
    if marked && n.node.sampler(2, 0).is_some() {
        return Err("function-consistent samples at marked (changing) parameters".into());
    }
    Ok(())
}
