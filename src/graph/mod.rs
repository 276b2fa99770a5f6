//! The engine: a one-step graph of nodes on the joint belief, compiled to a [`Plan`]
//! that rolls a belief forward and returns the expected long-term cost
//! J = Σₜ γᵗ E[c(xₜ)] and its gradient with respect to every marked parameter.
//!
//! * [`GraphBuilder`] creates typed [`Port`]s (handles to variables of the step's joint
//!   belief, of fixed dimension), adds nodes, `select`s, `concat`s and `add`s ports,
//!   closes the feedback edge xₜ → xₜ₊₁ and declares costs;
//! * [`GraphBuilder::compile`] checks the graph and chooses a [`Strategy`] for every
//!   node from a preference list; [`Plan::explain`] says which and why;
//! * [`Plan::rollout`] returns per-step beliefs, expected costs and their variances and
//!   J; [`Plan::rollout_with_gradient`] also dJ/dθ, chaining the nodes' local Jacobians
//!   in reverse (adjoint) order over the horizon — or, when a node uses
//!   [`Strategy::Particles`] (whose fantasy data couple the steps), by forward
//!   sensitivities ([`Plan::rollout_with_forward_sensitivities`]): reparameterised
//!   gradients with the same random numbers;
//! * [`Plan::rollout_particles`] keeps the whole graph on samples instead (no moment
//!   matching between nodes), with function-consistent GP draws (fantasy data).
//!
//! Strategies mix in one graph: a Gaussian belief enters a particle node by sampling
//! and leaves it moment matched, so a GP node may use particles between exact nodes.
//!
//! Parameters are an argument of evaluation ([`Plan::rollout_at`],
//! [`Plan::rollout_with_gradient_at`]: `&self`, so candidates run in parallel on one
//! plan); a node may own one parameter block per step
//! ([`GraphBuilder::mark_per_step`]: an open-loop action sequence) or follow a fixed
//! schedule ([`GraphBuilder::schedule`]); and an objective may add a term per step's
//! belief ([`BeliefObjective`], e.g. a chance constraint), differentiated by the same
//! reverse pass. Model-predictive control in a few lines:
//!
//! ```
//! use nalgebra::{dmatrix, dvector, DMatrix, DVector};
//! use propel::belief::Gaussian;
//! use propel::costs::{ChanceConstraint, QuadraticCost};
//! use propel::graph::{GraphBuilder, Strategy};
//! use propel::policies::OpenLoop;
//! use propel::transforms::Affine;
//!
//! // x' = A x + B uₜ with u₀ … u₉ to optimise, cost xᵀx, and P(x₀ > 0.8) ≤ 5 %.
//! let mut g = GraphBuilder::new(2);
//! let x = g.state();
//! let u = g.node("u", OpenLoop::new(2, dvector![0.0]).unwrap(), &x).unwrap();
//! let xu = g.concat(&[&x, &u]);
//! let ab = dmatrix![1.0, 0.1, 0.0; 0.0, 1.0, 0.1];
//! let next = g.node("dynamics", Affine::new(ab, DVector::zeros(2)).unwrap(), &xu).unwrap();
//! g.set_next_state(&next).unwrap();
//! g.cost("cost", QuadraticCost::new(DVector::zeros(2), DMatrix::identity(2, 2)).unwrap(), &next).unwrap();
//! g.mark_per_step("u", 10).unwrap();
//! let plan = g.compile(&[Strategy::Exact]).unwrap();
//! let x0 = Gaussian::new(dvector![1.0, 0.0], dmatrix![0.01, 0.0; 0.0, 0.01]).unwrap();
//! let keep_left = ChanceConstraint::upper(0, 0.8, 0.05, 100.0).unwrap();
//! let theta = vec![-0.5; 10]; // one action per step
//! let out = plan.rollout_with_objective_at(&theta, &x0, 10, &keep_left).unwrap();
//! assert_eq!(out.gradient.len(), 10); // d(J + penalty)/duₜ for every step
//! assert!(out.value >= out.rollout.value);
//! ```
//!
//! ```
//! use nalgebra::{dmatrix, dvector, DMatrix, DVector};
//! use propel::belief::Gaussian;
//! use propel::costs::QuadraticCost;
//! use propel::graph::{GraphBuilder, Strategy};
//! use propel::policies::LinearPolicy;
//! use propel::transforms::Affine;
//!
//! // x' = A x + B u with u = K x, cost xᵀx.
//! let mut g = GraphBuilder::new(2);
//! let x = g.state();
//! let u = g.node("policy", LinearPolicy::new(dmatrix![-0.5, -0.2], dvector![0.0]).unwrap(), &x).unwrap();
//! let xu = g.concat(&[&x, &u]);
//! let dyn_ = Affine::new(dmatrix![1.0, 0.1, 0.0; 0.0, 1.0, 0.1], DVector::zeros(2)).unwrap();
//! let next = g.node("dynamics", dyn_, &xu).unwrap();
//! g.set_next_state(&next).unwrap();
//! g.cost("cost", QuadraticCost::new(DVector::zeros(2), DMatrix::identity(2, 2)).unwrap(), &next).unwrap();
//! g.mark("policy").unwrap();
//! let plan = g.compile(&[Strategy::Exact]).unwrap();
//! let x0 = Gaussian::new(dvector![1.0, 0.0], dmatrix![0.1, 0.0; 0.0, 0.1]).unwrap();
//! let (rollout, grad) = plan.rollout_with_gradient(&x0, 10).unwrap();
//! assert_eq!(rollout.beliefs.len(), 11);
//! assert_eq!(grad.len(), 3); // [b; vec(W)] of the policy
//! ```

mod binding;
mod builder;
mod latent_task;
mod objective;
mod particle_node;
mod particles;
mod pilco;
mod plan;
mod port;
mod rollout;
mod sensitivities;
mod step_node;
mod strategy;

pub use builder::GraphBuilder;
pub use latent_task::latent_task_graph;
pub use objective::BeliefObjective;
pub use particles::ParticleRollout;
pub use pilco::{PilcoLayout, pilco_graph, pilco_graph_with};
pub use plan::Plan;
pub use port::Port;
pub use rollout::{ObjectiveRollout, Rollout, StepJacobian};
pub use step_node::{ExactNode, FullNode, PointNode, StepNode};
pub use strategy::{ParticleParams, Strategy};
