//! Policies with exact moments: [`LinearPolicy`] (pilco's conlin), [`RbfPolicy`]
//! (congp: a GP posterior mean with σ_f = 1, σ_n = 0.01) and [`Squashed`] (conCat with
//! gSat: any inner policy squashed smoothly to ±u_max) and [`OpenLoop`] (u = θ: one
//! step of an open-loop action sequence, marked per step for model-predictive control).
//!
//! ```
//! use nalgebra::{dmatrix, dvector};
//! use propel::node::ExactMoments;
//! use propel::policies::{LinearPolicy, Squashed};
//! let lin = LinearPolicy::new(dmatrix![1.0, -0.5], dvector![0.1]).unwrap();
//! let pol = Squashed::new(lin, vec![2.0]).unwrap();
//! let u = pol.moments(&dvector![0.2, 0.1], &dmatrix![0.1, 0.0; 0.0, 0.1]).unwrap();
//! assert!(u.mean[0].abs() < 2.0);
//! ```

mod linear;
mod open_loop;
mod rbf;
mod squashed;

pub use linear::LinearPolicy;
pub use open_loop::OpenLoop;
pub use rbf::RbfPolicy;
pub use squashed::Squashed;
