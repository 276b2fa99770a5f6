//! Gradient-based minimisation with argmin's L-BFGS and More–Thuente line search,
//! wrapped so that the traps listed in DEPENDENCIES.md cannot bite:
//!
//! * cost and gradient are computed together and memoised per parameter vector;
//! * a failed or non-finite evaluation never reaches argmin as NaN: it becomes an
//!   error for that trial point, and the best finite point seen is kept;
//! * a line-search failure (which argmin reports as `Ok` with a `SolverExit`
//!   termination) is reported in [`Minimum::termination`] with the best point seen.

mod lbfgs;

pub use lbfgs::{MinimizeOptions, Minimum, Objective, minimize};
