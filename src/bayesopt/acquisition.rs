//! Acquisition functions: how much a next experiment at a point is worth, from the
//! surrogate's prediction there. Costs are minimised, acquisitions maximised.
//!
//! The closed forms are written once over the scalar ([`expected_improvement`],
//! [`upper_confidence_bound`]); dual numbers seeded on the prediction's mean and
//! variance give their derivatives, which the chain rule joins to the surrogate's
//! hand-derived gradient in the point.

use super::Surrogate;
use super::noisy_ei::NoisyImprovement;
use crate::error::{Error, Result};
use crate::scalar::{Scalar, normal_cdf};
use num_dual::DualSVec64;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Below this latent variance (standardised units) a prediction counts as exact:
/// expected improvement is then max(best − μ, 0) and the bound is −μ.
pub const EXACT_VARIANCE: f64 = 1e-14;

/// Which acquisition function chooses the next point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Acquisition {
    /// E[max(y* − f(x), 0)] with y* the lowest cost observed (Jones et al. 1998): for
    /// noise-free costs.
    ExpectedImprovement,
    /// −μ(x) + κσ(x), the upper confidence bound of the negated cost (Srinivas et al.
    /// 2010), with the exploration weight κ.
    UpperConfidenceBound {
        /// κ (2 is a common choice).
        kappa: f64,
    },
    /// Noisy expected improvement (Letham et al. 2019): E[max(min_i f(x_i) − f(x), 0)]
    /// over the joint posterior of f at x and at the observed points x_i, so that a
    /// lucky noisy observation does not set the bar. Estimated with `samples` draws of
    /// f(x_1 … x_n), each followed by the exact expected improvement of the
    /// noise-free GP conditioned on that draw.
    NoisyExpectedImprovement {
        /// Draws of f at the observed points (fixed within one maximisation).
        samples: usize,
    },
}

impl Default for Acquisition {
    /// Noisy expected improvement with 64 draws: episode costs are noisy.
    fn default() -> Self {
        Acquisition::NoisyExpectedImprovement { samples: 64 }
    }
}

/// φ(z), the standard normal density, over any scalar.
fn normal_pdf<T: Scalar>(z: T) -> T {
    (-(z * z) * T::cst(0.5)).exp() * T::cst(1.0 / (2.0 * std::f64::consts::PI).sqrt())
}

/// Expected improvement below `best` of a Gaussian N(mean, variance):
/// (best − μ)Φ(z) + σφ(z), z = (best − μ)/σ; max(best − μ, 0) when the variance is
/// below [`EXACT_VARIANCE`].
///
/// ```
/// use propel::bayesopt::expected_improvement;
/// // At the incumbent, EI = σ φ(0).
/// let ei = expected_improvement(1.0, 0.25, 1.0);
/// assert!((ei - 0.5 / (2.0 * std::f64::consts::PI).sqrt()).abs() < 1e-15);
/// ```
pub fn expected_improvement<T: Scalar>(mean: T, variance: T, best: f64) -> T {
    let gap = T::cst(best) - mean;
    if variance.re() < EXACT_VARIANCE {
        return if gap.re() > 0.0 { gap } else { T::zero() };
    }
    let sigma = variance.sqrt();
    let z = gap / sigma;
    gap * normal_cdf(z) + sigma * normal_pdf(z)
}

/// The upper confidence bound of the negated cost, −μ + κσ (σ = 0 below
/// [`EXACT_VARIANCE`]).
pub fn upper_confidence_bound<T: Scalar>(mean: T, variance: T, kappa: f64) -> T {
    if variance.re() < EXACT_VARIANCE {
        return -mean;
    }
    -mean + variance.sqrt() * T::cst(kappa)
}

/// f(μ, v) and its two partial derivatives, from dual numbers.
fn with_partials(
    mean: f64,
    variance: f64,
    f: impl Fn(DualSVec64<2>, DualSVec64<2>) -> DualSVec64<2>,
) -> (f64, f64, f64) {
    let m = DualSVec64::<2>::from_re(mean).derivative(0);
    let v = DualSVec64::<2>::from_re(variance).derivative(1);
    let r = f(m, v);
    let (fm, fv) = r.eps.0.map_or((0.0, 0.0), |d| (d[0], d[1]));
    (r.re, fm, fv)
}

/// An acquisition function ready to be maximised over the unit cube: the surrogate,
/// the incumbent's standardised value and, for noisy expected improvement, its draws.
#[derive(Debug, Clone)]
pub struct AcquisitionFunction<'a> {
    surrogate: &'a Surrogate,
    kind: Kind,
}

#[derive(Debug, Clone)]
enum Kind {
    Improvement { best: f64 },
    Bound { kappa: f64 },
    Noisy(NoisyImprovement),
}

impl<'a> AcquisitionFunction<'a> {
    /// Prepares `acquisition` on `surrogate`; noisy expected improvement draws its
    /// samples from `rng`.
    pub fn new<R: Rng + ?Sized>(
        acquisition: Acquisition,
        surrogate: &'a Surrogate,
        rng: &mut R,
    ) -> Result<Self> {
        let kind = match acquisition {
            Acquisition::ExpectedImprovement => Kind::Improvement {
                best: surrogate
                    .targets()
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min),
            },
            Acquisition::UpperConfidenceBound { kappa } => {
                if !(kappa.is_finite() && kappa >= 0.0) {
                    return Err(Error::invalid(
                        "upper confidence bound",
                        format!("κ must be finite and ≥ 0, got {kappa}"),
                    ));
                }
                Kind::Bound { kappa }
            }
            Acquisition::NoisyExpectedImprovement { samples } => {
                Kind::Noisy(NoisyImprovement::draw(surrogate, samples, rng)?)
            }
        };
        Ok(AcquisitionFunction { surrogate, kind })
    }

    /// The acquisition's value at the unit-cube point `u` and its gradient there.
    pub fn value_and_gradient(&self, u: &[f64]) -> Result<(f64, Vec<f64>)> {
        match &self.kind {
            Kind::Improvement { best } => {
                self.at_prediction(u, |m, v| expected_improvement(m, v, *best))
            }
            Kind::Bound { kappa } => {
                self.at_prediction(u, |m, v| upper_confidence_bound(m, v, *kappa))
            }
            Kind::Noisy(noisy) => {
                let p = noisy.predict(self.surrogate, u)?;
                let s = noisy.best().len() as f64;
                let mut value = 0.0;
                let mut gradient = vec![0.0; u.len()];
                for ((mean, dmean), best) in p.means.iter().zip(&p.mean_gradients).zip(noisy.best())
                {
                    let (f, g) = chain(
                        dmean,
                        &p.variance_gradient,
                        with_partials(*mean, p.variance, |m, v| expected_improvement(m, v, *best)),
                    );
                    value += f / s;
                    for (a, b) in gradient.iter_mut().zip(g) {
                        *a += b / s;
                    }
                }
                Ok((value, gradient))
            }
        }
    }

    /// f(μ(u), σ²(u)) and its gradient in u, for a closed form f of the surrogate's
    /// prediction.
    fn at_prediction(
        &self,
        u: &[f64],
        f: impl Fn(DualSVec64<2>, DualSVec64<2>) -> DualSVec64<2>,
    ) -> Result<(f64, Vec<f64>)> {
        let p = self.surrogate.predict(u)?;
        Ok(chain(
            &p.mean_gradients[0],
            &p.variance_gradient,
            with_partials(p.means[0], p.variance, f),
        ))
    }

    /// The acquisition's value alone.
    pub fn value(&self, u: &[f64]) -> Result<f64> {
        Ok(self.value_and_gradient(u)?.0)
    }
}

/// f and ∇f = f_μ ∇μ + f_v ∇v.
fn chain(dmean: &[f64], dvar: &[f64], (f, fm, fv): (f64, f64, f64)) -> (f64, Vec<f64>) {
    (
        f,
        dmean
            .iter()
            .zip(dvar)
            .map(|(a, b)| fm * a + fv * b)
            .collect(),
    )
}
