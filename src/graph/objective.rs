//! Objectives over the beliefs of a rollout: J plus Σₜ gₜ(mₜ, Sₜ).
//!
//! A [`BeliefObjective`] adds a term gₜ that depends on the state belief N(mₜ, Sₜ) of
//! every step t = 1 … H — a chance-constraint penalty, a terminal cost, a variance
//! bonus. It is written once over any scalar: the engine gets ∂gₜ/∂mₜ and ∂gₜ/∂Sₜ
//! from dual numbers and adds them to the adjoint of step t, so one reverse pass gives
//! the gradient of the whole objective
//! ([`Plan::rollout_with_objective_at`](super::Plan::rollout_with_objective_at)).

use crate::belief::Gaussian;
use crate::derivatives::{VectorFn, jacobian, pack_lower, packed_to_full_columns, unpack_lower};
use crate::error::{Error, Result};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};

/// A term gₜ(mₜ, Sₜ) of the objective for every step t = 1 … H (the state belief after
/// step t).
///
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use propel::graph::BeliefObjective;
/// use propel::scalar::Scalar;
/// /// A terminal penalty on the variance of x₀ at step 10.
/// struct Terminal;
/// impl BeliefObjective for Terminal {
///     fn term<T: Scalar>(&self, t: usize, _m: &DVector<T>, s: &DMatrix<T>) -> propel::Result<T> {
///         Ok(if t == 10 { s[(0, 0)] } else { T::zero() })
///     }
/// }
/// ```
pub trait BeliefObjective: Sync {
    /// gₜ at the state belief N(`m`, `s`) after step `t`.
    fn term<T: Scalar>(&self, t: usize, m: &DVector<T>, s: &DMatrix<T>) -> Result<T>;
}

/// Two objectives added: g = g¹ + g².
impl<A: BeliefObjective, B: BeliefObjective> BeliefObjective for (A, B) {
    fn term<T: Scalar>(&self, t: usize, m: &DVector<T>, s: &DMatrix<T>) -> Result<T> {
        Ok(self.0.term(t, m, s)? + self.1.term(t, m, s)?)
    }
}

/// Any number of objectives of one type added (several chance constraints).
impl<O: BeliefObjective> BeliefObjective for [O] {
    fn term<T: Scalar>(&self, t: usize, m: &DVector<T>, s: &DMatrix<T>) -> Result<T> {
        self.iter()
            .try_fold(T::zero(), |acc, o| Ok(acc + o.term(t, m, s)?))
    }
}

/// The objective with no terms (J alone).
pub(crate) struct NoObjective;

impl BeliefObjective for NoObjective {
    fn term<T: Scalar>(&self, _t: usize, _m: &DVector<T>, _s: &DMatrix<T>) -> Result<T> {
        Ok(T::zero())
    }
}

struct Term<'a, O: ?Sized> {
    objective: &'a O,
    t: usize,
    d: usize,
}

impl<O: BeliefObjective + ?Sized> VectorFn for Term<'_, O> {
    fn eval<T: Scalar>(&self, x: &[T]) -> Result<Vec<T>> {
        let m = DVector::from_column_slice(&x[..self.d]);
        let s = unpack_lower(&x[self.d..], self.d)?;
        Ok(vec![self.objective.term(self.t, &m, &s)?])
    }
}

/// gₜ at `belief` with its gradient with respect to the mean and the (symmetrised)
/// covariance.
pub(crate) fn objective_term<O: BeliefObjective + ?Sized>(
    objective: &O,
    t: usize,
    belief: &Gaussian,
) -> Result<(f64, DVector<f64>, DMatrix<f64>)> {
    let d = belief.dim();
    let mut x: Vec<f64> = belief.mean().iter().copied().collect();
    x.extend(pack_lower(belief.cov()));
    let (g, j) = jacobian(&Term { objective, t, d }, &x)?;
    let value = g
        .first()
        .copied()
        .ok_or_else(|| Error::invalid("belief objective", "the term returned no value"))?;
    if !value.is_finite() {
        return Err(Error::NonFinite {
            context: format!("belief objective at step {t}"),
            index: 0,
            value,
        });
    }
    let gm = DVector::from_fn(d, |k, _| j[(0, k)]);
    let gs = packed_to_full_columns(&j, d, d);
    Ok((value, gm, DMatrix::from_column_slice(d, d, gs.as_slice())))
}
