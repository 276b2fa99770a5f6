//! Symmetry and positive semi-definiteness of covariances, one or every belief of a
//! rollout.

use super::report::CheckReport;
use crate::error::Result;
use crate::graph::Rollout;
use nalgebra::DMatrix;

/// Adds the checks of one covariance to `report`: |C − Cᵀ| ≤ 1e-12·max(1, max|C|) and
/// the smallest eigenvalue ≥ −1e-10·max(1e-12, max|λ|); non-finite entries fail.
fn covariance_entries(report: &mut CheckReport, name: &str, c: &DMatrix<f64>) {
    if let Some(bad) = c.iter().find(|v| !v.is_finite()) {
        report.compare(|| format!("{name}: entries finite"), *bad, 0.0, 0.0);
        return;
    }
    let asym = (c - c.transpose()).amax();
    report.compare(
        || format!("{name}: max |C − Cᵀ|"),
        asym,
        0.0,
        1e-12 * c.amax().max(1.0),
    );
    if c.nrows() == 0 {
        return;
    }
    let eig = ((c + c.transpose()) * 0.5).symmetric_eigenvalues();
    let lowest = eig.min().min(0.0);
    report.compare(
        || format!("{name}: smallest eigenvalue (negative part)"),
        lowest,
        0.0,
        1e-10 * eig.amax().max(1e-12),
    );
}

/// A covariance is symmetric and PSD (up to rounding).
///
/// ```
/// use nalgebra::dmatrix;
/// use propel::testing::check_covariance;
/// assert!(check_covariance("S", &dmatrix![1.0, 0.5; 0.5, 1.0]).passed());
/// assert!(!check_covariance("S", &dmatrix![1.0, 2.0; 2.0, 1.0]).passed());
/// ```
pub fn check_covariance(name: &str, c: &DMatrix<f64>) -> CheckReport {
    let mut report = CheckReport::new(format!("covariance {name}"), None);
    covariance_entries(&mut report, name, c);
    report
}

/// Every belief of a rollout has a finite mean and a symmetric PSD covariance, and
/// every cost variance is non-negative.
pub fn check_rollout(rollout: &Rollout) -> Result<CheckReport> {
    let mut report = CheckReport::new(
        format!("beliefs of a {}-step rollout", rollout.cost_mean.len()),
        None,
    );
    for (t, b) in rollout.beliefs.iter().enumerate() {
        if let Some(bad) = b.mean().iter().find(|v| !v.is_finite()) {
            report.compare(|| format!("x{t}: mean finite"), *bad, 0.0, 0.0);
        }
        covariance_entries(&mut report, &format!("x{t}"), b.cov());
    }
    for (t, v) in rollout.cost_var.iter().enumerate() {
        report.compare(
            || format!("Var[c{}] (negative part)", t + 1),
            v.min(0.0),
            0.0,
            1e-12 * v.abs().max(1.0),
        );
    }
    Ok(report)
}
