//! A node's preparation ([`ExactMoments::prepare`]) against the dual-number Jacobian:
//! the prepared moments at several inputs, and the pullback of the steps' summed
//! intermediate adjoints against the sum of the per-input parameter adjoints.

use super::adjoint::random_output_adjoint;
use super::finite_differences::moment_row_name;
use super::report::CheckReport;
use crate::belief::Gaussian;
use crate::derivatives::{MomentAdjoint, moment_jacobian_at};
use crate::error::{Error, Result};
use crate::node::ExactMoments;
use nalgebra::DVector;

/// Prepares `node` at `params` and, at each of `inputs` (as the steps of one rollout
/// would), compares the prepared moments with the dual-number ones and the prepared
/// adjoint's m̄ and s̄ with the dual-number products for random output adjoints drawn
/// from `seed`; then compares the pullback of the intermediate adjoints summed over
/// the inputs with the sum of the dual-number θ̄. Each block within `tolerance`
/// relative to its largest entry. An error when the node has nothing to prepare.
pub fn check_prepared<N: ExactMoments + Sync>(
    name: &str,
    node: &N,
    inputs: &[Gaussian],
    params: &[f64],
    seed: u64,
    tolerance: f64,
) -> Result<CheckReport> {
    let prepared = node
        .prepare(params)
        .ok_or_else(|| Error::invalid("node", format!("{name} has nothing to prepare")))??;
    let mut report = CheckReport::new(format!("preparation of {name}"), Some(seed));
    let mut z_bar = DVector::zeros(prepared.intermediate_len());
    let mut want_theta = DVector::zeros(params.len());
    for (t, input) in inputs.iter().enumerate() {
        let dual = moment_jacobian_at(node, input.mean(), input.cov(), Some(params))?;
        let (d, e) = (input.dim(), dual.moments.mean.len());
        for (what, got) in [
            ("moments", prepared.moments(input)?.flatten()),
            (
                "adjoint's moments",
                prepared.adjoint(input)?.moments().flatten(),
            ),
        ] {
            report.compare_all(
                |r| format!("{what} at input {t}: {}", moment_row_name(r, d, e)),
                &got,
                &dual.moments.flatten(),
                tolerance,
                1e-8,
            )?;
        }
        let bar = random_output_adjoint(&dual.moments, seed.wrapping_add(t as u64));
        let (got, want) = (prepared.adjoint(input)?.vjp(&bar)?, dual.vjp(&bar)?);
        for (what, g, w) in [
            ("m̄", got.mean.as_slice(), want.mean.as_slice()),
            ("s̄", got.cov.as_slice(), want.cov.as_slice()),
        ] {
            report.compare_all(
                |k| format!("{what}[{k}] at input {t}"),
                g,
                w,
                tolerance,
                f64::MIN_POSITIVE,
            )?;
        }
        if got.params.len() != z_bar.len() {
            return Err(Error::dims(
                format!("{name}: adjoint of the prepared intermediates"),
                z_bar.len(),
                got.params.len(),
            ));
        }
        z_bar += &got.params;
        want_theta += &want.params;
    }
    let theta_bar = prepared.pullback(&z_bar)?;
    report.compare_all(
        |k| format!("θ̄[{k}] (pulled back once)"),
        theta_bar.as_slice(),
        want_theta.as_slice(),
        tolerance,
        f64::MIN_POSITIVE,
    )?;
    Ok(report)
}
