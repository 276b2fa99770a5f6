//! Bayesian optimisation of a black-box cost over a box of parameters: the parts
//! that [`learning::BayesOpt`](crate::learning::BayesOpt) runs trial by trial, for
//! controllers whose cost is known only by running them.
//!
//! * [`ParamBox`]: the box θ lives in; everything else works in its unit cube.
//! * [`latin_hypercube`]: the space-filling initial design.
//! * [`Surrogate`]: a [`Gp`](crate::models::Gp) on the unit cube trained on
//!   standardised costs, with its prediction's gradient in the point.
//! * [`Acquisition`] and [`AcquisitionFunction`]: expected improvement, the upper
//!   confidence bound and noisy expected improvement, from closed forms written over
//!   the scalar.
//! * [`maximise`]: multi-start L-BFGS of an acquisition inside the cube.
//!
//! A whole loop on a one-dimensional cost:
//!
//! ```
//! use propel::bayesopt::{Acquisition, AcquisitionFunction, AcquisitionSearch, ParamBox, Surrogate, latin_hypercube, maximise};
//! use propel::models::TrainingOptions;
//! use rand::SeedableRng;
//! let cost = |theta: f64| (theta - 1.3).powi(2);
//! let space = ParamBox::new(vec![-2.0], vec![3.0])?;
//! let mut rng = rand::rngs::StdRng::seed_from_u64(7);
//! let mut u = latin_hypercube(3, 1, 5, &mut rng)?;
//! let mut y: Vec<f64> = u.iter().map(|p| cost(space.from_unit(p).unwrap()[0])).collect();
//! let mut hyp = None;
//! for _ in 0..8 {
//!     let (s, _) = Surrogate::fit(&u, &y, hyp.as_deref(), &TrainingOptions::default())?;
//!     hyp = Some(s.log_hyp());
//!     let a = AcquisitionFunction::new(Acquisition::ExpectedImprovement, &s, &mut rng)?;
//!     let next = maximise(&|p: &[f64]| a.value_and_gradient(p), 1, &[], &AcquisitionSearch::default(), &mut rng)?;
//!     y.push(cost(space.from_unit(&next.u)?[0]));
//!     u.push(next.u);
//! }
//! assert!(y.iter().copied().fold(f64::INFINITY, f64::min) < 1e-3);
//! # Ok::<(), propel::Error>(())
//! ```

mod acquisition;
mod design;
mod maximise;
mod noisy_ei;
mod param_box;
mod point_prediction;
mod surrogate;

pub use acquisition::{
    Acquisition, AcquisitionFunction, EXACT_VARIANCE, expected_improvement, upper_confidence_bound,
};
pub use design::latin_hypercube;
pub use maximise::{AcquisitionSearch, Maximum, maximise};
pub use noisy_ei::NOISE_FREE_RIDGE;
pub use param_box::ParamBox;
pub use point_prediction::PointPrediction;
pub use surrogate::Surrogate;
