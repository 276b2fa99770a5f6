//! Derivatives against Richardson-extrapolated central finite differences: a node's
//! dual-number Jacobian (input mean, input covariance, parameters), a node's Jacobian
//! under any strategy, and a plan's dJ/dθ (particles included: their random numbers
//! are fixed, so J is a smooth function of θ).

use super::report::CheckReport;
use crate::belief::Gaussian;
use crate::derivatives::{MomentJacobian, moment_jacobian};
use crate::error::Result;
use crate::graph::{Plan, StepNode, Strategy};
use crate::node::ExactMoments;
use nalgebra::{DMatrix, DVector};

/// The derivative of `f` at 0 by central differences with steps `h` and `h/2`,
/// extrapolated: (4·D(h/2) − D(h)) / 3, error O(h⁴).
pub fn richardson(f: impl Fn(f64) -> Result<Vec<f64>>, h: f64) -> Result<Vec<f64>> {
    let central = |h: f64| -> Result<Vec<f64>> {
        let (up, down) = (f(h)?, f(-h)?);
        Ok(up
            .iter()
            .zip(&down)
            .map(|(u, d)| (u - d) / (2.0 * h))
            .collect())
    };
    let (d1, d2) = (central(h)?, central(0.5 * h)?);
    Ok(d1
        .iter()
        .zip(&d2)
        .map(|(a, b)| (4.0 * b - a) / 3.0)
        .collect())
}

/// The name of row r of flattened moments [M (E); vec(S) (E²); vec(C) (D·E)].
pub fn moment_row_name(r: usize, d: usize, e: usize) -> String {
    if r < e {
        format!("M[{r}]")
    } else if r < e + e * e {
        let k = r - e;
        format!("S[{},{}]", k % e, k / e)
    } else {
        let k = r - e - e * e;
        format!("C[{},{}]", k % d.max(1), k / d.max(1))
    }
}

/// The Jacobian of the flattened moments `eval(m, s, θ)` by [`richardson`] with step
/// `h`, at `input` and `theta`, in [`MomentJacobian`]'s layout (covariance columns in
/// the symmetric-split convention; parameter columns only `with_params`).
pub fn moment_differences(
    eval: impl Fn(&DVector<f64>, &DMatrix<f64>, &[f64]) -> Result<Vec<f64>>,
    input: &Gaussian,
    theta: &[f64],
    with_params: bool,
    h: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
    let (m0, s0) = (input.mean(), input.cov());
    let d = m0.len();
    let rows = eval(m0, s0, theta)?.len();
    let column = |shift: &dyn Fn(f64) -> (DVector<f64>, DMatrix<f64>, Vec<f64>)| {
        richardson(
            |t| {
                let (m, s, p) = shift(t);
                eval(&m, &s, &p)
            },
            h,
        )
        .map(DVector::from_vec)
    };
    let mut dm = DMatrix::zeros(rows, d);
    for k in 0..d {
        let col = column(&|t| {
            let mut m = m0.clone();
            m[k] += t;
            (m, s0.clone(), theta.to_vec())
        })?;
        dm.set_column(k, &col);
    }
    let mut ds = DMatrix::zeros(rows, d * d);
    for i in 0..d {
        for j in 0..=i {
            let col = column(&|t| {
                let mut s = s0.clone();
                s[(i, j)] += t;
                if i != j {
                    s[(j, i)] += t;
                }
                (m0.clone(), s, theta.to_vec())
            })?;
            if i == j {
                ds.set_column(i + d * i, &col);
            } else {
                ds.set_column(i + d * j, &(&col * 0.5));
                ds.set_column(j + d * i, &(&col * 0.5));
            }
        }
    }
    let np = if with_params { theta.len() } else { 0 };
    let mut dp = DMatrix::zeros(rows, np);
    for k in 0..np {
        let col = column(&|t| {
            let mut p = theta.to_vec();
            p[k] += t;
            (m0.clone(), s0.clone(), p)
        })?;
        dp.set_column(k, &col);
    }
    Ok((dm, ds, dp))
}

/// Adds the comparison of `jac` with finite differences to `report`, block by block
/// (each relative to the block's largest entry, at least 1e-8).
fn compare_jacobians(
    report: &mut CheckReport,
    jac: &MomentJacobian,
    fd: &(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>),
    d: usize,
    tolerance: f64,
) -> Result<()> {
    let e = jac.moments.mean.len();
    let rows = jac.dm.nrows();
    let blocks = [
        ("m", &jac.dm, &fd.0),
        ("vec(s)", &jac.ds, &fd.1),
        ("θ", &jac.dp, &fd.2),
    ];
    for (wrt, got, want) in blocks {
        report.compare_all(
            |k| {
                format!(
                    "∂{}/∂{wrt}[{}]",
                    moment_row_name(k % rows.max(1), d, e),
                    k / rows.max(1)
                )
            },
            got.as_slice(),
            want.as_slice(),
            tolerance,
            1e-8,
        )?;
    }
    Ok(())
}

/// A node's dual-number Jacobian (with respect to the input mean and covariance, and
/// its parameters `with_params`) against finite differences of its f64 moments, each
/// block within `tolerance` relative to its largest entry (1e-5 suits smooth nodes
/// at unit scale).
///
/// ```
/// use nalgebra::{dmatrix, dvector};
/// use propel::belief::Gaussian;
/// use propel::testing::check_derivatives;
/// use propel::transforms::Sin;
/// let sin = Sin::new(2, vec![0, 1], vec![1.0, 2.0])?;
/// let g = Gaussian::new(dvector![0.3, -0.2], dmatrix![0.2, 0.05; 0.05, 0.1])?;
/// check_derivatives("Sin", &sin, &g, false, 1e-5)?.ensure()?;
/// # Ok::<(), propel::Error>(())
/// ```
pub fn check_derivatives<N: ExactMoments + Sync>(
    name: &str,
    node: &N,
    input: &Gaussian,
    with_params: bool,
    tolerance: f64,
) -> Result<CheckReport> {
    let jac = moment_jacobian(node, input, with_params)?;
    let fd = moment_differences(
        |m, s, p| Ok(node.moments_with(p, m, s)?.flatten()),
        input,
        &node.params(),
        with_params,
        1e-3,
    )?;
    let mut report = CheckReport::new(format!("dual derivatives of {name}"), None);
    compare_jacobians(&mut report, &jac, &fd, input.dim(), tolerance)?;
    Ok(report)
}

/// A graph node's Jacobian under `strategy` (what the plan's reverse pass uses: a
/// point node's derivatives through linearisation or sigma points) against finite
/// differences of its moments under the same strategy.
pub fn check_strategy_derivatives(
    name: &str,
    node: &dyn StepNode,
    strategy: Strategy,
    input: &Gaussian,
    with_params: bool,
    tolerance: f64,
) -> Result<CheckReport> {
    let theta = node.params();
    let params = with_params.then_some(theta.as_slice());
    let jac = node.jacobian(strategy, params, input)?;
    let fd = moment_differences(
        |m, s, p| {
            let g = Gaussian::new_unchecked(m.clone(), s.clone());
            Ok(node.moments(strategy, Some(p), &g)?.flatten())
        },
        input,
        &theta,
        with_params,
        1e-3,
    )?;
    let mut report = CheckReport::new(format!("{strategy} derivatives of {name}"), None);
    compare_jacobians(&mut report, &jac, &fd, input.dim(), tolerance)?;
    Ok(report)
}

/// A plan's dJ/dθ at `theta` (reverse chaining, or forward sensitivities for
/// particles) against finite differences of J, within `tolerance` relative to the
/// largest |dJ/dθ_k| (at least 1e-8). The steps are 1e-4·max(1, |θ_k|).
pub fn check_gradient(
    plan: &Plan,
    theta: &[f64],
    x0: &Gaussian,
    horizon: usize,
    tolerance: f64,
) -> Result<CheckReport> {
    let (_, grad) = plan.rollout_with_gradient_at(theta, x0, horizon)?;
    let mut fd = Vec::with_capacity(theta.len());
    for k in 0..theta.len() {
        let h = 1e-4 * theta[k].abs().max(1.0);
        let col = richardson(
            |t| {
                let mut p = theta.to_vec();
                p[k] += t;
                Ok(vec![plan.rollout_at(&p, x0, horizon)?.value])
            },
            h,
        )?;
        fd.push(col.first().copied().unwrap_or(f64::NAN));
    }
    let mut report = CheckReport::new(format!("dJ/dθ over {horizon} steps"), None);
    report.compare_all(|k| format!("dJ/dθ[{k}]"), &grad, &fd, tolerance, 1e-8)?;
    Ok(report)
}
