//! Jacobians of a node's exact moments in pilco-matlab's flattened layout.

use super::{VectorFn, jacobian};
use crate::belief::{Gaussian, Moments};
use crate::error::{Error, Result};
use crate::node::ExactMoments;
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DMatrixView, DVector};

/// Moments of a node and their derivatives.
///
/// Rows of every Jacobian follow [`Moments::flatten`]: `[M (E); vec(S) (E²);
/// vec(C) (D·E)]`, column-major as pilco-matlab's `vec`. Columns:
/// * `dm`: the input mean, D columns;
/// * `ds`: the input covariance, D² columns with column `a + D b` for s(a, b). Only
///   symmetric perturbations are meaningful, and the derivative is split equally
///   between s(a, b) and s(b, a) (the symmetrised convention of the conformance
///   README, §4.2);
/// * `dp`: the node's parameters in [`Node::params`](crate::node::Node::params)
///   order (zero columns when parameter derivatives were not asked for).
#[derive(Debug, Clone)]
pub struct MomentJacobian {
    /// The moments themselves.
    pub moments: Moments<f64>,
    /// ∂/∂m.
    pub dm: DMatrix<f64>,
    /// ∂/∂s (symmetrised).
    pub ds: DMatrix<f64>,
    /// ∂/∂θ.
    pub dp: DMatrix<f64>,
}

impl MomentJacobian {
    fn e(&self) -> usize {
        self.moments.mean.len()
    }

    /// Rows belonging to the mean M of a Jacobian block (`dm`, `ds` or `dp`).
    pub fn mean_rows<'a>(&self, block: &'a DMatrix<f64>) -> DMatrixView<'a, f64> {
        block.rows(0, self.e())
    }

    /// Rows belonging to vec(S).
    pub fn cov_rows<'a>(&self, block: &'a DMatrix<f64>) -> DMatrixView<'a, f64> {
        let e = self.e();
        block.rows(e, e * e)
    }

    /// Rows belonging to vec(C).
    pub fn io_rows<'a>(&self, block: &'a DMatrix<f64>) -> DMatrixView<'a, f64> {
        let e = self.e();
        block.rows(e + e * e, block.nrows() - e - e * e)
    }
}

/// A map from a Gaussian input (and parameters) to output moments, written over any
/// scalar: a node's exact moments, or a strategy's approximation of them.
pub trait GaussianMap {
    /// Output dimension E.
    fn output_dim(&self) -> usize;
    /// Moments for x ~ N(m, s), at `params` when given (else the map's own).
    fn map<T: Scalar>(
        &self,
        params: Option<&[T]>,
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>>;
}

/// A node's exact moments as a [`GaussianMap`].
struct ExactMap<'a, N>(&'a N);

impl<N: ExactMoments> GaussianMap for ExactMap<'_, N> {
    fn output_dim(&self) -> usize {
        self.0.output_dim()
    }
    fn map<T: Scalar>(
        &self,
        params: Option<&[T]>,
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        match params {
            Some(p) => self.0.moments_with(p, m, s),
            None => self.0.moments(m, s),
        }
    }
}

struct Adapter<'a, F> {
    map: &'a F,
    d: usize,
    params: bool,
}

impl<F: GaussianMap> VectorFn for Adapter<'_, F> {
    fn eval<T: Scalar>(&self, x: &[T]) -> Result<Vec<T>> {
        let d = self.d;
        let m = DVector::from_column_slice(&x[..d]);
        let s = unpack_lower(&x[d..], d)?;
        let k = d + d * (d + 1) / 2;
        let p = if self.params { Some(&x[k..]) } else { None };
        Ok(self.map.map(p, &m, &s)?.flatten())
    }
}

/// Moments of `node` at `input` and their Jacobians with respect to the input mean
/// and covariance, and with respect to the node's parameters when `with_params`.
///
/// ```
/// use nalgebra::{dmatrix, dvector};
/// use propel::belief::Gaussian;
/// use propel::derivatives::moment_jacobian;
/// use propel::transforms::Sin;
/// let sin = Sin::new(1, vec![0], vec![1.0]).unwrap();
/// let g = Gaussian::new(dvector![0.3], dmatrix![0.2]).unwrap();
/// let j = moment_jacobian(&sin, &g, false).unwrap();
/// // dE[sin x]/dm = exp(-s/2) cos m
/// assert!((j.dm[(0, 0)] - (-0.1f64).exp() * 0.3f64.cos()).abs() < 1e-14);
/// ```
pub fn moment_jacobian<N: ExactMoments + Sync>(
    node: &N,
    input: &Gaussian,
    with_params: bool,
) -> Result<MomentJacobian> {
    let p = node.params();
    moment_jacobian_at(
        node,
        input.mean(),
        input.cov(),
        with_params.then_some(p.as_slice()),
    )
}

/// Like [`moment_jacobian`] for x ~ N(m, s) given as matrices; with `params =
/// Some(θ)` the node is evaluated at θ (instead of its own parameters) and `dp` holds
/// the derivatives with respect to θ, otherwise `dp` has no columns.
pub fn moment_jacobian_at<N: ExactMoments + Sync>(
    node: &N,
    m: &DVector<f64>,
    s: &DMatrix<f64>,
    params: Option<&[f64]>,
) -> Result<MomentJacobian> {
    gaussian_map_jacobian(&ExactMap(node), m, s, params)
}

/// Moments of any [`GaussianMap`] for N(m, s) and their Jacobians with respect to m,
/// s and (when given) `params`, by dual numbers, in the layout of [`MomentJacobian`].
pub fn gaussian_map_jacobian<F: GaussianMap + Sync>(
    map: &F,
    m: &DVector<f64>,
    s: &DMatrix<f64>,
    params: Option<&[f64]>,
) -> Result<MomentJacobian> {
    let d = m.len();
    let mut x: Vec<f64> = m.iter().copied().collect();
    x.extend(pack_lower(s));
    let np = match params {
        Some(p) => {
            x.extend_from_slice(p);
            p.len()
        }
        None => 0,
    };
    let adapter = Adapter {
        map,
        d,
        params: params.is_some(),
    };
    let (flat, jac) = jacobian(&adapter, &x)?;
    let moments = Moments::unflatten(&flat, d, map.output_dim())?;
    let dm = jac.columns(0, d).into_owned();
    let ds = packed_to_full_columns(&jac, d, d);
    let k = d + d * (d + 1) / 2;
    let dp = jac.columns(k, np).into_owned();
    Ok(MomentJacobian {
        moments,
        dm,
        ds,
        dp,
    })
}

/// The lower triangle of a symmetric matrix, column by column: the independent
/// entries that dual numbers perturb (one direction moves s(a, b) and s(b, a) at once).
pub fn pack_lower<T: Scalar>(s: &DMatrix<T>) -> Vec<T> {
    let d = s.nrows();
    let mut out = Vec::with_capacity(d * (d + 1) / 2);
    for b in 0..d {
        for a in b..d {
            out.push(s[(a, b)]);
        }
    }
    out
}

/// Inverse of [`pack_lower`]: the symmetric d×d matrix from its packed lower triangle
/// (the first d(d+1)/2 entries of `x`; an error when there are fewer).
pub fn unpack_lower<T: Scalar>(x: &[T], d: usize) -> Result<DMatrix<T>> {
    if x.len() < d * (d + 1) / 2 {
        return Err(Error::dims(
            "packed lower triangle (d(d+1)/2 entries)",
            d * (d + 1) / 2,
            x.len(),
        ));
    }
    let mut s = DMatrix::zeros(d, d);
    let mut k = 0;
    for b in 0..d {
        for a in b..d {
            s[(a, b)] = x[k];
            s[(b, a)] = x[k];
            k += 1;
        }
    }
    Ok(s)
}

/// Converts the d(d+1)/2 Jacobian columns of a packed covariance, starting at column
/// `offset`, to the d² columns of the full matrix (column a + d b for s(a, b)),
/// splitting each off-diagonal derivative equally between s(a, b) and s(b, a).
pub fn packed_to_full_columns(jac: &DMatrix<f64>, offset: usize, d: usize) -> DMatrix<f64> {
    let mut ds = DMatrix::zeros(jac.nrows(), d * d);
    let mut k = offset;
    for b in 0..d {
        for a in b..d {
            if a == b {
                ds.column_mut(a + d * a).copy_from(&jac.column(k));
            } else {
                let half = jac.column(k) * 0.5;
                ds.column_mut(a + d * b).copy_from(&half);
                ds.column_mut(b + d * a).copy_from(&half);
            }
            k += 1;
        }
    }
    ds
}
