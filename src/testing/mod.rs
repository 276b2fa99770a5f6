//! Property-testing your own nodes and graphs (feature `testing`): the checks that
//! make propel's own nodes trustworthy, as functions a user's tests call.
//!
//! Each check returns a [`CheckReport`] (entries compared, the worst one against its
//! tolerance, the seed that reproduces it); [`CheckReport::ensure`] turns a failed
//! report into [`Error::CheckFailed`](crate::Error::CheckFailed), so a test writes
//! `check(...)?.ensure()?`, and inside `proptest!` the `?` fails the case.
//!
//! * [`check_monte_carlo`]: predicted moments of y = f(x) against N samples, each entry
//!   within a Bonferroni-corrected 3σ bound;
//! * [`check_derivatives`]: a node's dual-number derivatives (input mean, input
//!   covariance, parameters) against Richardson finite differences;
//!   [`check_strategy_derivatives`] the same under any strategy (a point node's
//!   linearisation or sigma points);
//! * [`check_adjoint`]: a hand-derived adjoint against the dual-number Jacobian;
//!   [`check_prepared`] a node's once-per-rollout preparation (moments at several
//!   inputs, the pullback of the summed intermediate adjoints) against it;
//! * [`check_batch_form`]: a node's batch form (`Evaluate::evaluate_rows`) against
//!   its point form, row by row;
//! * [`check_gradient`]: a plan's dJ/dθ against finite differences of J (particle
//!   plans included: their random numbers are fixed);
//! * [`check_covariance`], [`check_rollout`]: symmetry and PSD of every belief;
//! * [`check_kalman`]: a strategy against the Kalman prediction on a random
//!   linear-Gaussian graph ([`LinearGaussian`]), where every Gaussian strategy is
//!   exact;
//! * [`strategies`]: proptest strategies for SPD covariances of a chosen condition
//!   number, Gaussians, input batches and linear-Gaussian graphs.
//!
//! A node of your own, checked against Monte Carlo and finite differences:
//!
//! ```
//! use nalgebra::{DVector, dmatrix, dvector};
//! use propel::belief::Gaussian;
//! use propel::node::ExactMoments;
//! use propel::testing::{MonteCarlo, check_derivatives, check_monte_carlo};
//! use propel::transforms::Trig;
//! let node = Trig::new(2, vec![1], vec![1.0])?; // [sin x₁, cos x₁]
//! let g = Gaussian::new(dvector![0.1, 0.7], dmatrix![0.3, 0.1; 0.1, 0.2])?;
//! let f = |x: &DVector<f64>, _: &mut _| Ok(dvector![x[1].sin(), x[1].cos()]);
//! check_monte_carlo("Trig", &node.propagate(&g)?, &g, f, &MonteCarlo::default())?.ensure()?;
//! check_derivatives("Trig", &node, &g, false, 1e-6)?.ensure()?;
//! # Ok::<(), propel::Error>(())
//! ```

mod adjoint;
mod batch_form;
mod beliefs;
mod finite_differences;
mod linear_gaussian;
mod monte_carlo;
mod prepared;
mod report;
pub mod strategies;

pub use adjoint::{check_adjoint, random_output_adjoint};
pub use batch_form::check_batch_form;
pub use beliefs::{check_covariance, check_rollout};
pub use finite_differences::{
    check_derivatives, check_gradient, check_strategy_derivatives, moment_differences,
    moment_row_name, richardson,
};
pub use linear_gaussian::{KalmanPrediction, LinearGaussian, check_kalman};
pub use monte_carlo::{MonteCarlo, check_monte_carlo};
pub use prepared::check_prepared;
pub use report::{CheckReport, Entry};
