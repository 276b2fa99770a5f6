//! # propel
//!
//! Model-based reinforcement learning with uncertainty propagation.
//!
//! propel pushes Gaussian beliefs through learned models, policies and costs with exact
//! moment matching, as PILCO does, and gets every derivative from dual numbers. Each
//! node is written once over a [`Scalar`](scalar::Scalar) and returns the exact mean,
//! covariance and input-output term of its output for a Gaussian input
//! ([`ExactMoments`](node::ExactMoments)); [`moment_jacobian`](derivatives::moment_jacobian)
//! differentiates them with respect to the input mean, the input covariance and the
//! node's parameters. The GP models also have a hand-derived fast path, checked against
//! the dual numbers.
//!
//! The numbers are checked against pilco-matlab (the `conformance` test), against
//! Monte Carlo and against finite differences (the property tests).
//!
//! Nodes are composed into a one-step [graph](mod@graph) that is compiled to a plan (one
//! propagation strategy per node: exact, linearised, unscented or particles) and
//! rolled over a horizon with gradients; [`learning`] runs algorithms such as PILCO on
//! the simulated systems of [`env`](mod@env), trial by trial, with checkpoints.
//!
//! ## The PILCO cart-pole step, as a graph
//!
//! A step of PILCO's cart-pole: augment the state with the sine and cosine of the
//! angle, apply a squashed RBF policy, predict the state difference with a GP, add it,
//! and cost the next state. In the `graph!` macro:
//!
//! ```
//! use nalgebra::{DMatrix, DVector};
//! use propel::belief::Gaussian;
//! use propel::costs::TrigSaturatingCost;
//! use propel::graph::{GraphBuilder, Strategy};
//! use propel::models::{Gp, TrainingOptions};
//! use propel::policies::{RbfPolicy, Squashed};
//! use propel::transforms::Trig;
//! # fn main() -> propel::Result<()> {
//! # let inputs = DMatrix::from_fn(40, 6, |i, j| ((i * 7 + j * 3) as f64 * 0.37).sin());
//! # let targets = DMatrix::from_fn(40, 4, |i, a| 0.1 * inputs[(i, a)] + 0.05 * inputs[(i, 5)]);
//! # let (gp, _) = Gp::fit(inputs, targets, &TrainingOptions::default())?;
//! # let centres = DMatrix::from_fn(10, 5, |i, j| ((i + 3 * j) as f64 * 0.9).sin());
//! let trig = Trig::unit(4, vec![3])?;
//! let policy = Squashed::new(RbfPolicy::new(DMatrix::zeros(7, 1), centres, DMatrix::from_element(10, 1, 0.3))?, vec![10.0])?;
//! let dynamics = gp; // a trained Gp on [x_c, v, ω, sin θ, cos θ, u] → Δx
//! let saturating = TrigSaturatingCost::cart_pole(0.5, DVector::from_vec(vec![0.0, 0.0, 0.0, std::f64::consts::PI]), vec![0.25])?;
//! # let (trig2, policy2, dynamics2, saturating2) = (trig.clone(), policy.clone(), dynamics.clone(), saturating.clone());
//!
//! let macro_plan = propel::graph! {
//!     state x: 4;
//!     angle = trig(x);
//!     aug = [x, angle];
//!     u = policy(aug[0, 1, 2, 4, 5]);
//!     delta = dynamics([aug[0, 1, 2, 4, 5], u]);
//!     x_next = x + delta;
//!     next x_next;
//!     cost saturating(x_next);
//!     mark policy;
//! }?
//! .compile(&[Strategy::Exact])?;
//! # let (trig, policy, dynamics, saturating) = (trig2, policy2, dynamics2, saturating2);
//!
//! // The same graph with the builder.
//! let mut g = GraphBuilder::new(4);
//! let x = g.state();
//! let angle = g.node("trig", trig, &x)?;
//! let aug = g.concat(&[&x, &angle]);
//! let features = g.select(&aug, &[0, 1, 2, 4, 5])?;
//! let u = g.node("policy", policy, &features)?;
//! let model_input = g.concat(&[&features, &u]);
//! let delta = g.node("dynamics", dynamics, &model_input)?;
//! let x_next = g.add("x_next", &x, &delta)?;
//! g.set_next_state(&x_next)?;
//! g.cost("saturating", saturating, &x_next)?;
//! g.mark("policy")?;
//! let builder_plan = g.compile(&[Strategy::Exact])?;
//!
//! let x0 = Gaussian::new(DVector::zeros(4), DMatrix::identity(4, 4) * 0.01)?;
//! let (a, grad) = macro_plan.rollout_with_gradient(&x0, 20)?;
//! let (b, _) = builder_plan.rollout_with_gradient(&x0, 20)?;
//! assert_eq!(a.value, b.value);
//! assert_eq!(grad.len(), 7 + 10 * 5 + 10); // the policy's log length-scales, centres, targets
//! println!("{}", macro_plan.explain());
//! # Ok(())
//! # }
//! ```
//!
//! ## Modules
//!
//! * [`graph`](mod@graph): the graph language, compiler, plans, rollouts and gradients;
//! * [`propagation`]: the Linearize and Unscented strategies;
//! * [`belief`]: the Gaussian belief and the append rule;
//! * [`node`]: node capabilities;
//! * [`models`], [`transforms`], [`policies`], [`costs`]: the nodes;
//! * [`derivatives`]: Jacobians from dual numbers;
//! * [`linalg`], [`optim`], [`scalar`]: the numerical foundations;
//! * `testing` (feature `testing`): checks and proptest strategies for property-testing
//!   a node or graph of your own;
//! * [`guide`]: notation and sharp bits.

#![warn(missing_docs)]

// The graph! macro names `::propel`, also inside this crate.
extern crate self as propel;

pub mod bayesopt;
pub mod belief;
pub mod costs;
pub mod derivatives;
pub mod env;
pub mod error;
pub mod fixtures;
pub mod graph;
pub mod learning;
pub mod linalg;
pub mod models;
pub mod node;
pub mod optim;
pub mod planners;
pub mod policies;
pub mod propagation;
pub mod scalar;
#[cfg(feature = "testing")]
pub mod testing;
pub mod transforms;

/// Guide pages from `docs/`, compiled and run as doctests.
pub mod guide {
    #[doc = include_str!("../docs/notation.md")]
    pub mod notation {}
    #[doc = include_str!("../docs/sharp_bits.md")]
    pub mod sharp_bits {}
    #[doc = include_str!("../docs/gp_mpc.md")]
    pub mod gp_mpc {}
    /// Tutorials from `docs/tutorials/`: each says what the reader has at the end, and
    /// its code runs as doctests.
    pub mod tutorials {
        #[cfg(feature = "testing")]
        #[doc = include_str!("../docs/tutorials/gaussian_through_a_gp.md")]
        pub mod gaussian_through_a_gp {}
        #[doc = include_str!("../docs/tutorials/own_node.md")]
        pub mod own_node {}
        #[cfg(feature = "testing")]
        #[doc = include_str!("../docs/tutorials/property_testing.md")]
        pub mod property_testing {}
        #[doc = include_str!("../docs/tutorials/bayes_opt.md")]
        pub mod bayes_opt {}
        #[doc = include_str!("../docs/tutorials/pilco_from_parts.md")]
        pub mod pilco_from_parts {}
        #[doc = include_str!("../docs/tutorials/choosing_strategies.md")]
        pub mod choosing_strategies {}
        #[doc = include_str!("../docs/tutorials/meta_rl.md")]
        pub mod meta_rl {}
        #[doc = include_str!("../docs/tutorials/sampling_planners.md")]
        pub mod sampling_planners {}
    }
}

pub use error::{Error, Result};
/// A one-step graph in a few lines (see [`propel_macros`] for the grammar).
pub use propel_macros::graph;
