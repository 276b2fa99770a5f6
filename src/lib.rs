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
//! ## One PILCO step, by hand
//!
//! The engine that compiles such steps from a graph comes next; the pieces already
//! compose through the joint-belief append rule:
//!
//! ```
//! use nalgebra::{DMatrix, dmatrix, dvector};
//! use propel::belief::Gaussian;
//! use propel::costs::TrigSaturatingCost;
//! use propel::models::{Gp, TrainingOptions};
//! use propel::node::ExactMoments;
//! use propel::policies::{RbfPolicy, Squashed};
//! use propel::transforms::Trig;
//!
//! // State x = [angular velocity, angle] of a pendulum.
//! let x = Gaussian::new(dvector![0.0, 0.1], dmatrix![0.01, 0.0; 0.0, 0.01]).unwrap();
//! // 1. Augment with [sin θ, cos θ].
//! let trig = Trig::unit(2, vec![1]).unwrap();
//! let joint = x.append(&[0, 1], &trig.propagate(&x).unwrap()).unwrap();
//! // 2. A squashed RBF policy on [ω, sin θ, cos θ].
//! let centres = DMatrix::from_fn(5, 3, |i, j| ((i + 2 * j) as f64 * 0.7).sin());
//! let rbf = RbfPolicy::new(DMatrix::zeros(5, 1), centres, DMatrix::from_element(5, 1, 0.5)).unwrap();
//! let policy = Squashed::new(rbf, vec![2.5]).unwrap();
//! let idx = [0, 2, 3];
//! let joint = joint.append(&idx, &policy.propagate(&joint.marginal(&idx).unwrap()).unwrap()).unwrap();
//! // 3. A GP dynamics model on [ω, sin θ, cos θ, u], trained on a few transitions.
//! let inputs = DMatrix::from_fn(30, 4, |i, j| ((i * 3 + j * 7) as f64 * 0.37).sin());
//! let targets = DMatrix::from_fn(30, 2, |i, a| 0.1 * inputs[(i, a + 1)] + 0.05 * inputs[(i, 3)]);
//! let (gp, _) = Gp::fit(inputs, targets, &TrainingOptions::default()).unwrap();
//! let ii = [0, 2, 3, 4];
//! let delta = gp.propagate(&joint.marginal(&ii).unwrap()).unwrap();
//! let joint = joint.append(&ii, &delta).unwrap();
//! // 4. The next state x + Δ and its expected cost.
//! let p = DMatrix::from_fn(2, 7, |r, c| if c == r || c == 5 + r { 1.0 } else { 0.0 });
//! let next = Gaussian::new_unchecked(&p * joint.mean(), &p * joint.cov() * p.transpose());
//! let cost = TrigSaturatingCost::pendulum(1.0, dvector![0.0, std::f64::consts::PI], vec![0.5]).unwrap();
//! let c = cost.propagate(&next).unwrap();
//! assert!(c.mean[0] > 0.0 && c.mean[0] < 1.0);
//! ```
//!
//! ## Modules
//!
//! * [`belief`]: the Gaussian belief and the append rule;
//! * [`node`]: node capabilities;
//! * [`models`], [`transforms`], [`policies`], [`costs`]: the nodes;
//! * [`derivatives`]: Jacobians from dual numbers;
//! * [`linalg`], [`optim`], [`scalar`]: the numerical foundations;
//! * [`guide`]: notation and sharp bits.

#![warn(missing_docs)]

pub mod belief;
pub mod costs;
pub mod derivatives;
pub mod error;
pub mod fixtures;
pub mod graph;
pub mod linalg;
pub mod models;
pub mod node;
pub mod optim;
pub mod policies;
pub mod propagation;
pub mod scalar;
pub mod transforms;

/// Guide pages from `docs/`, compiled and run as doctests.
pub mod guide {
    #[doc = include_str!("../docs/notation.md")]
    pub mod notation {}
    #[doc = include_str!("../docs/sharp_bits.md")]
    pub mod sharp_bits {}
}

pub use error::{Error, Result};
