//! The unscented transform: 2D + 1 sigma points.

use crate::belief::Moments;
use crate::derivatives::{GaussianMap, MomentJacobian, gaussian_map_jacobian};
use crate::error::{Error, Result};
use crate::linalg::cholesky_generic;
use crate::node::Evaluate;
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Sigma-point spread α, prior-knowledge weight β and secondary scaling κ, with
/// λ = α²(D + κ) − D. The default α = 1, β = 0, κ = 0 gives the symmetric 2D-point rule
/// with equal positive weights (the cubature rule), whose covariance is always PSD;
/// the classic α = 1e-3, β = 2 can make it indefinite for nonlinear nodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UnscentedParams {
    /// α.
    pub alpha: f64,
    /// β.
    pub beta: f64,
    /// κ.
    pub kappa: f64,
}

impl Default for UnscentedParams {
    fn default() -> Self {
        UnscentedParams {
            alpha: 1.0,
            beta: 0.0,
            kappa: 0.0,
        }
    }
}

/// Unscented moments of `node` for x ~ N(m, s), at `params` when given. For
/// stochastic nodes the weighted mean of the predictive variances is added to the
/// covariance. C = s⁻¹Cov[x, y] = L⁻ᵀ G from the sigma-point differences (L the
/// Cholesky factor of s, with jitter where s is singular).
pub fn unscented_moments<N: Evaluate, T: Scalar>(
    node: &N,
    params: Option<&[T]>,
    m: &DVector<T>,
    s: &DMatrix<T>,
    up: &UnscentedParams,
) -> Result<Moments<T>> {
    let n = m.len();
    let lambda = up.alpha * up.alpha * (n as f64 + up.kappa) - n as f64;
    let c = n as f64 + lambda;
    if c.is_nan() || c <= 0.0 {
        return Err(Error::invalid(
            "unscented parameters",
            format!("D + λ = {c} must be positive"),
        ));
    }
    let l = cholesky_generic("unscented input covariance", s.clone())?
        .factor
        .l();
    let eval = |x: &DVector<T>| match params {
        Some(p) => node.evaluate_with(p, x),
        None => node.evaluate(x),
    };
    let root = T::cst(c.sqrt());
    let (wm0, wc0, wi) = (
        lambda / c,
        lambda / c + 1.0 - up.alpha * up.alpha + up.beta,
        0.5 / c,
    );
    let y0 = eval(m)?;
    let e = y0.mean.len();
    let mut plus = Vec::with_capacity(n);
    let mut minus = Vec::with_capacity(n);
    for i in 0..n {
        let delta = l.column(i) * root;
        plus.push(eval(&(m + &delta))?);
        minus.push(eval(&(m - &delta))?);
    }
    let mut mean = &y0.mean * T::cst(wm0);
    for p in plus.iter().chain(&minus) {
        mean += &p.mean * T::cst(wi);
    }
    let mut cov = DMatrix::zeros(e, e);
    let outer = |y: &DVector<T>, w: f64, cov: &mut DMatrix<T>| {
        let r = y - &mean;
        *cov += &r * r.transpose() * T::cst(w);
    };
    outer(&y0.mean, wc0, &mut cov);
    for p in plus.iter().chain(&minus) {
        outer(&p.mean, wi, &mut cov);
    }
    let mut add_var = |pred: &crate::node::Prediction<T>, w: f64| {
        if let Some(v) = &pred.variance {
            for a in 0..e {
                cov[(a, a)] += v[a] * T::cst(w);
            }
        }
    };
    add_var(&y0, wm0);
    for p in plus.iter().chain(&minus) {
        add_var(p, wi);
    }
    let g = DMatrix::from_fn(n, e, |i, a| {
        (plus[i].mean[a] - minus[i].mean[a]) * root * T::cst(wi)
    });
    let io = l
        .transpose()
        .solve_upper_triangular(&g)
        .ok_or_else(|| Error::invalid("unscented input covariance", "singular Cholesky factor"))?;
    Ok(Moments { mean, cov, io })
}

struct Unscented<'a, N> {
    node: &'a N,
    up: UnscentedParams,
}

impl<N: Evaluate> GaussianMap for Unscented<'_, N> {
    fn output_dim(&self) -> usize {
        self.node.output_dim()
    }
    fn map<T: Scalar>(
        &self,
        params: Option<&[T]>,
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        unscented_moments(self.node, params, m, s, &self.up)
    }
}

/// Unscented moments and their Jacobian with respect to m, s and (when given)
/// `params`, by dual numbers through the whole transform.
pub fn unscented_jacobian<N: Evaluate + Sync>(
    node: &N,
    params: Option<&[f64]>,
    m: &DVector<f64>,
    s: &DMatrix<f64>,
    up: &UnscentedParams,
) -> Result<MomentJacobian> {
    gaussian_map_jacobian(&Unscented { node, up: *up }, m, s, params)
}
