//! Gradient-based minimisation with argmin's L-BFGS and More–Thuente line search,
//! wrapped so that the traps listed in DEPENDENCIES.md cannot bite:
//!
//! * cost and gradient are computed together and memoised per parameter vector;
//! * a failed or non-finite evaluation never reaches argmin as NaN: the trial point
//!   is reported as worse than the best point seen, so the line search backtracks
//!   into the region where the objective is defined (pilco-matlab's line search
//!   does the same), and it is counted in [`Minimum::termination`];
//! * a line-search failure (which argmin reports as `Ok` with a `SolverExit`
//!   termination) is reported in [`Minimum::termination`] with the best point seen.
//!
//! For stochastic (minibatch) gradients, [`Adam`].

mod adam;
mod lbfgs;

pub use adam::{Adam, AdamOptions};
pub use lbfgs::{MinimizeOptions, Minimum, Objective, minimize};
