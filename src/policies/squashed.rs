//! A policy squashed to its bounds by gSat (pilco's conCat(con, gSat)).

use crate::belief::{Gaussian, Moments, append_moments};
use crate::derivatives::{
    InputAdjoint, MomentAdjoint, VectorFn, check_adjoint_shape, jacobian, moment_jacobian_at,
    pack_lower, unpack_lower,
};
use crate::error::{Error, Result};
use crate::node::{
    Evaluate, ExactMoments, Node, Prediction, check_input, check_params, check_point,
};
use crate::scalar::Scalar;
use crate::transforms::SinSat;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// u = u_max ∘ (9 sin v + sin 3v)/8 with v = inner(x).
///
/// The moments pass a Gaussian approximation between the two parts, exactly as
/// pilco-matlab: the joint of [x; v] is moment matched, then [`SinSat`] is applied to
/// the v block, and C = [I, C_v] C_sat. Parameters are the inner policy's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Squashed<P> {
    inner: P,
    max_u: Vec<f64>,
}

impl<P: ExactMoments> Squashed<P> {
    /// Squashes `inner` to ±`max_u` (one bound per output).
    pub fn new(inner: P, max_u: Vec<f64>) -> Result<Self> {
        if max_u.len() != inner.output_dim() {
            return Err(Error::dims(
                "Squashed bounds (one per output)",
                inner.output_dim(),
                max_u.len(),
            ));
        }
        crate::linalg::check_finite("Squashed bounds", &max_u)?;
        Ok(Squashed { inner, max_u })
    }

    /// The inner, unsquashed policy.
    pub fn inner(&self) -> &P {
        &self.inner
    }

    /// The bounds u_max.
    pub fn max_u(&self) -> &[f64] {
        &self.max_u
    }
}

impl<P: ExactMoments> Node for Squashed<P> {
    fn name(&self) -> &'static str {
        "Squashed"
    }
    fn input_dim(&self) -> usize {
        self.inner.input_dim()
    }
    fn output_dim(&self) -> usize {
        self.inner.output_dim()
    }
    fn params(&self) -> Vec<f64> {
        self.inner.params()
    }
}

impl<P: ExactMoments + Sync> ExactMoments for Squashed<P> {
    fn moments_with<T: Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(p), m, s)?;
        let v = self.inner.moments_with(p, m, s)?;
        squash(&self.max_u, &v, m, s)
    }

    fn moments<T: Scalar>(&self, m: &DVector<T>, s: &DMatrix<T>) -> Result<Moments<T>> {
        check_input::<_, T>(self, None, m, s)?;
        let v = self.inner.moments(m, s)?;
        squash(&self.max_u, &v, m, s)
    }

    /// The inner policy's adjoint (hand-derived where it has one, dense otherwise)
    /// composed with the dual-number Jacobian of the squashing step, whose inputs are
    /// few: the inner moments and the input belief.
    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        Some(self.squashed_adjoint(params, input))
    }
}

impl<P: ExactMoments + Sync> Squashed<P> {
    fn squashed_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Result<Box<dyn MomentAdjoint>> {
        check_input(self, params, input.mean(), input.cov())?;
        let inner: Box<dyn MomentAdjoint> = match self.inner.moments_with_adjoint(params, input) {
            Some(a) => a?,
            None => Box::new(moment_jacobian_at(
                &self.inner,
                input.mean(),
                input.cov(),
                params,
            )?),
        };
        let d = input.dim();
        let mut x = inner.moments().flatten();
        let nv = x.len();
        x.extend(input.mean().iter());
        x.extend(pack_lower(input.cov()));
        let step = SquashStep {
            max_u: &self.max_u,
            d,
            nv,
        };
        let (flat, jac) = jacobian(&step, &x)?;
        Ok(Box::new(SquashedAdjoint {
            moments: Moments::unflatten(&flat, d, self.max_u.len()),
            jac,
            inner,
            d,
        }))
    }
}

/// The squashing step as a function of [flatten(inner moments); m; packed s].
struct SquashStep<'a> {
    max_u: &'a [f64],
    d: usize,
    nv: usize,
}

impl VectorFn for SquashStep<'_> {
    fn eval<T: Scalar>(&self, x: &[T]) -> Result<Vec<T>> {
        let (d, nv) = (self.d, self.nv);
        let v = Moments::unflatten(&x[..nv], d, self.max_u.len());
        let m = DVector::from_column_slice(&x[nv..nv + d]);
        let s = unpack_lower(&x[nv + d..], d);
        Ok(squash(self.max_u, &v, &m, &s)?.flatten())
    }
}

/// The adjoint of [`Squashed`]: the squashing step's Jacobian, then the inner adjoint.
#[derive(Debug)]
struct SquashedAdjoint {
    moments: Moments<f64>,
    /// ∂ flatten(u moments) / ∂[flatten(v moments); m; packed s].
    jac: DMatrix<f64>,
    inner: Box<dyn MomentAdjoint>,
    d: usize,
}

impl MomentAdjoint for SquashedAdjoint {
    fn moments(&self) -> &Moments<f64> {
        &self.moments
    }

    fn vjp(&self, bar: &Moments<f64>) -> Result<InputAdjoint> {
        check_adjoint_shape(&self.moments, bar)?;
        let d = self.d;
        let w = self.jac.tr_mul(&DVector::from_vec(bar.flatten()));
        let inner_moments = self.inner.moments();
        let nv = inner_moments.flatten().len();
        let v_bar = Moments::unflatten(&w.as_slice()[..nv], d, inner_moments.mean.len());
        let mut adj = self.inner.vjp(&v_bar)?;
        adj.mean += w.rows(nv, d);
        let mut k = nv + d;
        for b in 0..d {
            for a in b..d {
                if a == b {
                    adj.cov[(a, a)] += w[k];
                } else {
                    adj.cov[(a, b)] += 0.5 * w[k];
                    adj.cov[(b, a)] += 0.5 * w[k];
                }
                k += 1;
            }
        }
        Ok(adj)
    }
}

fn squash<T: Scalar>(
    max_u: &[f64],
    v: &Moments<T>,
    m: &DVector<T>,
    s: &DMatrix<T>,
) -> Result<Moments<T>> {
    let d = m.len();
    let u = max_u.len();
    let idx: Vec<usize> = (0..d).collect();
    let (jm, js) = append_moments(m, s, &idx, v);
    let sat = SinSat::new(d + u, (d..d + u).collect(), max_u.to_vec())?;
    let r = sat.moments_with(&[], &jm, &js)?;
    // C = [I, C_v] R
    let mut io = r.io.rows(0, d).into_owned();
    io += &v.io * r.io.rows(d, u);
    Ok(Moments {
        mean: r.mean,
        cov: r.cov,
        io,
    })
}

impl<P: ExactMoments + Evaluate + Sync> Evaluate for Squashed<P> {
    fn evaluate_with<T: Scalar>(&self, p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        check_params(self, p)?;
        let v = self.inner.evaluate_with(p, x)?.mean;
        Ok(Prediction::point(DVector::from_fn(v.len(), |j, _| {
            (v[j].sin() * T::cst(9.0) + (v[j] * T::cst(3.0)).sin()) * T::cst(self.max_u[j] / 8.0)
        })))
    }
}
