//! A node's hand-derived adjoint against the dual-number Jacobian's vector–Jacobian
//! product.

use super::finite_differences::moment_row_name;
use super::report::CheckReport;
use crate::belief::{Gaussian, Moments};
use crate::derivatives::{MomentAdjoint, moment_jacobian_at};
use crate::error::{Error, Result};
use crate::node::ExactMoments;
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// A random output adjoint (M̄, S̄ symmetric, C̄) in the shapes of `moments`, entries
/// in (−1, 1), from `seed`.
pub fn random_output_adjoint(moments: &Moments<f64>, seed: u64) -> Moments<f64> {
    let mut rng = StdRng::seed_from_u64(seed);
    let e = moments.mean.len();
    let (d, _) = moments.io.shape();
    let mut u = || rng.random_range(-1.0..1.0);
    let mean = DVector::from_fn(e, |_, _| u());
    let a = DMatrix::from_fn(e, e, |_, _| u());
    let io = DMatrix::from_fn(d, e, |_, _| u());
    Moments {
        mean,
        cov: &a + a.transpose(),
        io,
    }
}

/// The node's hand adjoint ([`ExactMoments::moments_with_adjoint`]) at `params` (the
/// node's own parameters when `None`) against the dual-number Jacobian: its moments
/// and its product with a random output adjoint drawn from `seed`, each block (m̄, s̄,
/// θ̄) within `tolerance` relative to the block's largest entry. An error when the
/// node has no hand adjoint there.
pub fn check_adjoint<N: ExactMoments + Sync>(
    name: &str,
    node: &N,
    input: &Gaussian,
    params: Option<&[f64]>,
    seed: u64,
    tolerance: f64,
) -> Result<CheckReport> {
    let hand = node.moments_with_adjoint(params, input).ok_or_else(|| {
        Error::invalid(
            "node",
            format!(
                "{name} has no hand-derived adjoint {} parameters",
                if params.is_some() { "with" } else { "without" }
            ),
        )
    })??;
    let dual = moment_jacobian_at(node, input.mean(), input.cov(), params)?;
    let bar = random_output_adjoint(&dual.moments, seed);
    let with = if params.is_some() {
        "with θ"
    } else {
        "at its own θ"
    };
    let mut report = CheckReport::new(format!("hand adjoint of {name} ({with})"), Some(seed));
    let (d, e) = (input.dim(), dual.moments.mean.len());
    report.compare_all(
        |r| moment_row_name(r, d, e),
        &hand.moments().flatten(),
        &dual.moments.flatten(),
        tolerance,
        1e-8,
    )?;
    let (got, want) = (hand.vjp(&bar)?, dual.vjp(&bar)?);
    let blocks = [
        ("m̄", got.mean.as_slice(), want.mean.as_slice()),
        ("s̄", got.cov.as_slice(), want.cov.as_slice()),
        ("θ̄", got.params.as_slice(), want.params.as_slice()),
    ];
    for (what, g, w) in blocks {
        report.compare_all(
            |k| format!("{what}[{k}]"),
            g,
            w,
            tolerance,
            f64::MIN_POSITIVE,
        )?;
    }
    Ok(report)
}
