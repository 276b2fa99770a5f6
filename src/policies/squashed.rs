//! A policy squashed to its bounds by gSat (pilco's conCat(con, gSat)).

use crate::belief::{Moments, append_moments};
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

impl<P: ExactMoments> ExactMoments for Squashed<P> {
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

impl<P: ExactMoments + Evaluate> Evaluate for Squashed<P> {
    fn evaluate_with<T: Scalar>(&self, p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        check_params(self, p)?;
        let v = self.inner.evaluate_with(p, x)?.mean;
        Ok(Prediction::point(DVector::from_fn(v.len(), |j, _| {
            (v[j].sin() * T::cst(9.0) + (v[j] * T::cst(3.0)).sin()) * T::cst(self.max_u[j] / 8.0)
        })))
    }
}
