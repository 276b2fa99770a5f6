//! Fixed transforms with exact moments: [`Affine`] maps, and the trigonometric ones: [`Sin`] (pilco's gSin),
//! [`Trig`] (gTrig: interleaved sin/cos augmentation of angles) and [`SinSat`] (gSat:
//! the smooth saturation e(9 sin x + sin 3x)/8 that squashes a policy to its bounds).
//!
//! All three are sums of amplitude-weighted sines of affine "phases" a·x_i + b, so
//! they share one kernel (`phase_moments`, over [`Phase`]s), whose core
//! (`sine_moments`) also serves the random Fourier features of
//! [`Features`](crate::models::Features).
//!
//! ```
//! use nalgebra::{dmatrix, dvector};
//! use propel::node::ExactMoments;
//! use propel::transforms::Trig;
//! // Augment the angle x1 of a 2-d state with [sin x1, cos x1].
//! let trig = Trig::new(2, vec![1], vec![1.0]).unwrap();
//! let m = trig.moments(&dvector![0.0, 0.5], &dmatrix![0.1, 0.0; 0.0, 0.2]).unwrap();
//! assert!((m.mean[1] - (-0.1f64).exp() * 0.5f64.cos()).abs() < 1e-15);
//! ```

mod affine;
mod phase_adjoint;
mod phases;
mod sin;
mod sin_sat;
mod trig;

pub use affine::Affine;
pub(crate) use affine::affine_moments;
pub(crate) use phase_adjoint::PhaseAdjoint;
pub use phases::Phase;
pub(crate) use phases::{LANES, SineColumn, SineColumns, SineKernel, padded, sine_moments};
pub use sin::Sin;
pub use sin_sat::SinSat;
pub(crate) use sin_sat::SinSatAdjoint;
pub use trig::Trig;

use crate::error::{Error, Result};

/// Validates index and amplitude lists shared by the transforms.
fn check_indices(name: &str, d: usize, indices: &[usize], amplitudes: &[f64]) -> Result<()> {
    if indices.len() != amplitudes.len() {
        return Err(Error::dims(
            format!("{name} amplitudes"),
            indices.len(),
            amplitudes.len(),
        ));
    }
    if let Some(&i) = indices.iter().find(|&&i| i >= d) {
        return Err(Error::invalid(
            "indices",
            format!("{name}: index {i} outside an input of dimension {d}"),
        ));
    }
    crate::linalg::check_finite(&format!("{name} amplitudes"), amplitudes)
}
