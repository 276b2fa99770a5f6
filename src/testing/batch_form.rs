//! A node's batch form ([`Evaluate::evaluate_rows`]: matrix products, vectorised
//! activations) against its point form, row by row.

use super::report::CheckReport;
use crate::error::{Error, Result};
use crate::node::Evaluate;
use nalgebra::DMatrix;

/// [`Evaluate::evaluate_rows`] at the rows of `xs` against one
/// [`Evaluate::evaluate`] per row: every mean and variance within `tolerance`
/// relative to the largest |entry| of its kind (at least 1e-12). A batch form that
/// gives a variance where the point form gives none, or the other way round, is an
/// error.
///
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use propel::testing::check_batch_form;
/// use propel::transforms::Affine;
/// let node = Affine::new(DMatrix::from_row_slice(1, 2, &[2.0, -1.0]), DVector::from_element(1, 0.5))?;
/// let xs = DMatrix::from_fn(5, 2, |i, k| (i + k) as f64 * 0.3);
/// check_batch_form("Affine", &node, &xs, 1e-13)?.ensure()?;
/// # Ok::<(), propel::Error>(())
/// ```
pub fn check_batch_form<N: Evaluate>(
    name: &str,
    node: &N,
    xs: &DMatrix<f64>,
    tolerance: f64,
) -> Result<CheckReport> {
    let (mean, variance) = node.evaluate_rows(xs)?;
    let e = node.output_dim();
    let (mut want_mean, mut want_var) = (Vec::new(), Vec::new());
    let mut point_variance = None;
    for r in 0..xs.nrows() {
        let p = node.evaluate(&xs.row(r).transpose())?;
        want_mean.extend(p.mean.iter());
        point_variance = Some(p.variance.is_some());
        if let Some(v) = p.variance {
            want_var.extend(v.iter());
        }
    }
    let rows = |m: &DMatrix<f64>| -> Vec<f64> {
        (0..m.nrows())
            .flat_map(|r| m.row(r).iter().copied().collect::<Vec<_>>())
            .collect()
    };
    let mut report = CheckReport::new(format!("batch form of {name}"), None);
    let entry = |what: &'static str| move |k: usize| format!("{what}[row {}, {}]", k / e, k % e);
    report.compare_all(entry("mean"), &rows(&mean), &want_mean, tolerance, 1e-12)?;
    match (variance, point_variance) {
        (Some(v), Some(true)) => {
            report.compare_all(entry("variance"), &rows(&v), &want_var, tolerance, 1e-12)?
        }
        (None, Some(false) | None) => {}
        (v, _) => {
            return Err(Error::invalid(
                format!("batch form of {name}"),
                format!(
                    "the batch form {} a variance and the point form {}",
                    if v.is_some() { "gives" } else { "gives no" },
                    if v.is_some() { "none" } else { "one" }
                ),
            ));
        }
    }
    Ok(report)
}
