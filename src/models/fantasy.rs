//! Function-consistent sampling from a GP by fantasy data: each particle's draws are
//! conditioned on that particle's own earlier draws, so a particle that revisits a
//! point sees the same function value.
//!
//! For output a, with the posterior covariance k̃(x, x') = k(x, x') − k(x, X) W k(X, x')
//! (W = (K + σ_n²I)⁻¹, or K_mm⁻¹ − B⁻¹ for FITC), the draw at xₜ given the particle's
//! fantasy points F = {x₁ … xₜ₋₁} with values f_F is
//! N(μ(xₜ) + k̃(xₜ, F) K̃_FF⁻¹ (f_F − μ_F), k̃(xₜ, xₜ) − k̃(xₜ, F) K̃_FF⁻¹ k̃(F, xₜ)).
//! K̃_FF's Cholesky factor grows by one row per draw (a rank-one extension), and
//! L⁻¹(f_F − μ_F) is kept alongside, so a draw costs O(n) per fantasy point plus the
//! O(n²) of the posterior variance, batched over the particles.

use super::moment_matching::{GpSummary, VarianceTerm};
use crate::error::{Error, Result};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};

/// Draws of a stochastic node's function for a batch of particles, each consistent
/// with that particle's earlier draws. Generic over the scalar: with dual numbers the
/// draws (and the fantasy data they are conditioned on) carry derivatives with
/// respect to the inputs, for reparameterised gradients.
pub trait FunctionSampler<T: Scalar>: Send {
    /// Draws f(xs\[k\]) for every particle k (rows of `xs`, N×D) from standard normals
    /// `z` (N×E), conditioned on and then added to each particle's history.
    fn draw(&mut self, xs: &DMatrix<T>, z: &DMatrix<f64>) -> Result<DMatrix<T>>;
}

/// Conditional variances below this (relative to σ_f²) mean the value is determined
/// by the particle's fantasy data already: the point is not appended.
const FANTASY_JITTER: f64 = 1e-8;

/// One particle's fantasy data for one output.
#[derive(Debug, Clone)]
struct Fantasy<T: Scalar> {
    /// The fantasy inputs, one per draw.
    xs: Vec<DVector<T>>,
    /// k(X, x_s) per fantasy point.
    k: Vec<Vec<T>>,
    /// W k(X, x_s) per fantasy point, values only (see [`bilinear`]).
    v: Vec<Vec<f64>>,
    /// Rows of the lower Cholesky factor of K̃_FF.
    l: Vec<Vec<T>>,
    /// L⁻¹ (f_F − μ_F).
    r: Vec<T>,
}

impl<T: Scalar> Default for Fantasy<T> {
    fn default() -> Self {
        Fantasy {
            xs: Vec::new(),
            k: Vec::new(),
            v: Vec::new(),
            l: Vec::new(),
            r: Vec::new(),
        }
    }
}

/// The fantasy sampler of a GP summary with a variance term (full GP or FITC). With
/// dual numbers its draws carry exact first derivatives (not second: the quadratic
/// forms in W are evaluated by a bilinear identity that is exact to first order).
#[derive(Debug, Clone)]
pub struct GpFantasySampler<T: Scalar> {
    summary: GpSummary<f64>,
    fantasies: Vec<Vec<Fantasy<T>>>, // [particle][output]
}

impl<T: Scalar> GpFantasySampler<T> {
    /// A sampler for `particles` particles with empty histories.
    pub fn new(summary: GpSummary<f64>, particles: usize) -> Result<Self> {
        if !matches!(summary.variance, VarianceTerm::Model(_)) {
            return Err(Error::invalid(
                "summary",
                "fantasy sampling needs a GP with a variance term",
            ));
        }
        let e = summary.beta.len();
        Ok(GpFantasySampler {
            summary,
            fantasies: vec![vec![Fantasy::default(); e]; particles],
        })
    }
}

impl<T: Scalar> FunctionSampler<T> for GpFantasySampler<T> {
    fn draw(&mut self, xs: &DMatrix<T>, z: &DMatrix<f64>) -> Result<DMatrix<T>> {
        let (n_p, d) = xs.shape();
        let e = self.summary.beta.len();
        if n_p != self.fantasies.len() {
            return Err(Error::dims(
                "fantasy sampler particles",
                self.fantasies.len(),
                n_p,
            ));
        }
        let want_d = self.summary.log_hyp.nrows().saturating_sub(2);
        if d != want_d {
            return Err(Error::dims(
                "fantasy sampler inputs (columns = the GP's input dimension)",
                want_d,
                d,
            ));
        }
        if z.nrows() != n_p || z.ncols() != e {
            return Err(Error::dims(
                "fantasy sampler normals (columns = outputs)",
                e,
                z.ncols(),
            ));
        }
        let VarianceTerm::Model(w) = &self.summary.variance else {
            return Err(Error::invalid(
                "summary",
                "fantasy sampling needs a GP with a variance term",
            ));
        };
        let mut out = DMatrix::zeros(n_p, e);
        for a in 0..e {
            let c = &self.summary.centres[a];
            let h = &self.summary.log_hyp;
            let sf2 = (2.0 * h[(d, a)]).exp();
            let inv_ell: Vec<T> = (0..d).map(|k| T::cst((-h[(k, a)]).exp())).collect();
            let se = |x: &dyn Fn(usize) -> T| {
                let r2 = (0..d).fold(T::zero(), |acc, k| {
                    let u = x(k) * inv_ell[k];
                    acc + u * u
                });
                (r2 * T::cst(-0.5)).exp() * T::cst(sf2)
            };
            // Batched: K* (N×n, row-major per particle), means, V = K* W on the values
            // (one f64 product), prior variances.
            let n = c.nrows();
            let kstar = DMatrix::from_fn(n, n_p, |i, p| se(&|k| xs[(p, k)] - T::cst(c[(i, k)])));
            let v = kstar.map(|x| x.re()).transpose() * &w[a];
            let beta = self.summary.beta[a].as_slice();
            for p in 0..n_p {
                let x = xs.row(p).transpose();
                let kp = kstar.column(p);
                let kp = kp.as_slice();
                let vp: Vec<f64> = v.row(p).iter().copied().collect();
                let mean = T::dot_real(kp, beta);
                let prior_var = T::cst(sf2) - bilinear(kp, &vp, kp, &vp);
                let f = &mut self.fantasies[p][a];
                let t = f.xs.len();
                // w = L⁻¹ k̃(F, x) by forward substitution.
                let mut wv = vec![T::zero(); t];
                for s in 0..t {
                    let ks = se(&|k| x[k] - f.xs[s][k]) - bilinear(kp, &vp, &f.k[s], &f.v[s]);
                    let acc = f.l[s][..s]
                        .iter()
                        .zip(&wv[..s])
                        .fold(ks, |acc, (l, w)| acc - *l * *w);
                    wv[s] = acc / f.l[s][s];
                }
                let cond_mean = wv.iter().zip(&f.r).fold(mean, |acc, (a, b)| acc + *a * *b);
                let cond_var = wv.iter().fold(prior_var, |acc, x| acc - *x * *x);
                // A point whose value the fantasy data already determine adds no
                // information; appending it would make K̃_FF singular.
                let informative = cond_var.re() > FANTASY_JITTER * sf2;
                let sd = if informative {
                    cond_var.sqrt()
                } else {
                    T::zero()
                };
                let value = cond_mean + sd * T::cst(z[(p, a)]);
                if informative {
                    let mut row = wv;
                    row.push(sd);
                    f.l.push(row);
                    f.r.push(T::cst(z[(p, a)]));
                    f.xs.push(x);
                    f.k.push(kp.to_vec());
                    f.v.push(vp);
                }
                out[(p, a)] = value;
            }
        }
        Ok(out)
    }
}

/// aᵀ W b for the constant symmetric W, from a, b and the values of W a (`wa`) and
/// W b (`wb`): a·(W b) + b·(W a) − a₀ᵀ W b₀. Its value and first derivatives are exact
/// (the form is bilinear), and it costs O(n) where aᵀ (W b) with b carrying
/// derivatives would cost O(n²) per direction.
fn bilinear<T: Scalar>(a: &[T], wa: &[f64], b: &[T], wb: &[f64]) -> T {
    let values: f64 = a.iter().zip(wb).map(|(x, y)| x.re() * y).sum();
    T::dot_real(a, wb) + T::dot_real(b, wa) - T::cst(values)
}
