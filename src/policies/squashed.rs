//! A policy squashed to its bounds by gSat (pilco's conCat(con, gSat)).

use crate::belief::{Gaussian, Moments};
use crate::derivatives::{
    InputAdjoint, MomentAdjoint, PreparedMoments, check_adjoint_shape, moment_jacobian_at,
};
use crate::error::{Error, Result};
use crate::node::{
    Evaluate, ExactMoments, Node, Prediction, check_input, check_params, check_point,
};
use crate::scalar::Scalar;
use crate::transforms::{SinSat, SinSatAdjoint};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// u = u_max ∘ (9 sin v + sin 3v)/8 with v = inner(x).
///
/// The moments pass a Gaussian approximation between the two parts, exactly as
/// pilco-matlab: v is moment matched, [`SinSat`] is applied to N(M_v, S_v), and
/// C = C_v C_sat (pilco-matlab's [I, C_v] C̃ on the joint of [x; v], whose x rows are
/// zero). Parameters are the inner policy's.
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
        squash(&self.max_u, &v)
    }

    fn moments<T: Scalar>(&self, m: &DVector<T>, s: &DMatrix<T>) -> Result<Moments<T>> {
        check_input::<_, T>(self, None, m, s)?;
        let v = self.inner.moments(m, s)?;
        squash(&self.max_u, &v)
    }

    /// The inner policy's adjoint (hand-derived where it has one, dense otherwise)
    /// composed with the squashing step's hand adjoint, which reads the inner moments
    /// only.
    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        Some(self.squashed_adjoint(params, input))
    }

    /// The inner policy's preparation, squashed on every step.
    fn prepare(&self, params: &[f64]) -> Option<Result<Arc<dyn PreparedMoments>>> {
        let inner = self.inner.prepare(params)?;
        Some(inner.map(|inner| {
            Arc::new(SquashedPrepared {
                inner,
                max_u: self.max_u.clone(),
            }) as Arc<dyn PreparedMoments>
        }))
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
        squash_adjoint(&self.max_u, inner)
    }
}

/// The squashing step's hand adjoint composed with the `inner` adjoint.
fn squash_adjoint(max_u: &[f64], inner: Box<dyn MomentAdjoint>) -> Result<Box<dyn MomentAdjoint>> {
    let v = inner.moments();
    let sat = saturation(max_u)?.adjoint_at(&v.mean, &v.cov)?;
    Ok(Box::new(SquashedAdjoint {
        moments: combine(sat.moments().clone(), &v.io),
        sat,
        inner,
    }))
}

/// A prepared inner policy, squashed: the squashing step has no parameters, so the
/// intermediates and their pullback are the inner policy's.
#[derive(Debug)]
struct SquashedPrepared {
    inner: Arc<dyn PreparedMoments>,
    max_u: Vec<f64>,
}

impl PreparedMoments for SquashedPrepared {
    fn moments(&self, input: &Gaussian) -> Result<Moments<f64>> {
        squash(&self.max_u, &self.inner.moments(input)?)
    }
    fn adjoint(&self, input: &Gaussian) -> Result<Box<dyn MomentAdjoint>> {
        squash_adjoint(&self.max_u, self.inner.adjoint(input)?)
    }
    fn intermediate_len(&self) -> usize {
        self.inner.intermediate_len()
    }
    fn pullback(&self, z_bar: &DVector<f64>) -> Result<DVector<f64>> {
        self.inner.pullback(z_bar)
    }
}

/// gSat on the inner output alone: the squashed moments depend on the input only
/// through the inner moments.
fn saturation(max_u: &[f64]) -> Result<SinSat> {
    let u = max_u.len();
    SinSat::new(u, (0..u).collect(), max_u.to_vec())
}

/// The adjoint of [`Squashed`]: gSat's hand adjoint on the inner output, then the
/// inner adjoint.
#[derive(Debug)]
struct SquashedAdjoint {
    moments: Moments<f64>,
    /// gSat's moments and adjoint at N(M_v, S_v).
    sat: SinSatAdjoint,
    inner: Box<dyn MomentAdjoint>,
}

impl MomentAdjoint for SquashedAdjoint {
    fn moments(&self) -> &Moments<f64> {
        &self.moments
    }

    fn vjp(&self, bar: &Moments<f64>) -> Result<InputAdjoint> {
        check_adjoint_shape(&self.moments, bar)?;
        // C = C_v C_sat.
        let c_v = &self.inner.moments().io;
        let sat_bar = Moments {
            mean: bar.mean.clone(),
            cov: bar.cov.clone(),
            io: c_v.tr_mul(&bar.io),
        };
        let sat = self.sat.vjp(&sat_bar)?;
        let v_bar = Moments {
            mean: sat.mean,
            cov: sat.cov,
            io: &bar.io * self.sat.moments().io.transpose(),
        };
        self.inner.vjp(&v_bar)
    }
}

/// The squashed moments from gSat's moments on N(M_v, S_v) and the inner C_v: the
/// mean and covariance are gSat's, and C = C_v C_sat (pilco-matlab's C = [I, C_v] C̃
/// on the joint of [x; v], whose x rows are zero because gSat reads v alone).
fn combine<T: Scalar>(sat: Moments<T>, c_v: &DMatrix<T>) -> Moments<T> {
    Moments {
        io: c_v * &sat.io,
        ..sat
    }
}

fn squash<T: Scalar>(max_u: &[f64], v: &Moments<T>) -> Result<Moments<T>> {
    Ok(combine(
        saturation(max_u)?.moments_with(&[], &v.mean, &v.cov)?,
        &v.io,
    ))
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
