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
use nalgebra::{DMatrix, DVector};

/// Draws of a stochastic node's function for a batch of particles, each consistent
/// with that particle's earlier draws.
pub trait FunctionSampler: Send {
    /// Draws f(xs\[k\]) for every particle k (rows of `xs`, N×D) from standard normals
    /// `z` (N×E), conditioned on and then added to each particle's history.
    fn draw(&mut self, xs: &DMatrix<f64>, z: &DMatrix<f64>) -> Result<DMatrix<f64>>;
}

/// Conditional variances below this (relative to σ_f²) mean the value is determined
/// by the particle's fantasy data already: the point is not appended.
const FANTASY_JITTER: f64 = 1e-8;

/// One particle's fantasy data for one output.
#[derive(Debug, Clone, Default)]
struct Fantasy {
    /// The fantasy inputs, one per draw.
    xs: Vec<DVector<f64>>,
    /// W k(X, x_s) per fantasy point.
    v: Vec<DVector<f64>>,
    /// Rows of the lower Cholesky factor of K̃_FF.
    l: Vec<Vec<f64>>,
    /// L⁻¹ (f_F − μ_F).
    r: Vec<f64>,
}

/// The fantasy sampler of a GP summary with a variance term (full GP or FITC).
#[derive(Debug, Clone)]
pub struct GpFantasySampler {
    summary: GpSummary<f64>,
    fantasies: Vec<Vec<Fantasy>>, // [particle][output]
}

impl GpFantasySampler {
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

impl FunctionSampler for GpFantasySampler {
    fn draw(&mut self, xs: &DMatrix<f64>, z: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        let (n_p, d) = xs.shape();
        let e = self.summary.beta.len();
        if n_p != self.fantasies.len() {
            return Err(Error::dims(
                "fantasy sampler particles",
                self.fantasies.len(),
                n_p,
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
            let inv_ell: Vec<f64> = (0..d).map(|k| (-h[(k, a)]).exp()).collect();
            // Batched: K* (N×n), means, V = K* W, prior variances.
            let kstar = DMatrix::from_fn(n_p, c.nrows(), |p, i| {
                let r2: f64 = (0..d)
                    .map(|k| ((xs[(p, k)] - c[(i, k)]) * inv_ell[k]).powi(2))
                    .sum();
                sf2 * (-0.5 * r2).exp()
            });
            let mean = &kstar * &self.summary.beta[a];
            let v = &kstar * &w[a];
            for p in 0..n_p {
                let x = xs.row(p).transpose();
                let vp = v.row(p).transpose();
                let prior_var = sf2 - kstar.row(p).dot(&v.row(p));
                let f = &mut self.fantasies[p][a];
                let t = f.xs.len();
                // w = L⁻¹ k̃(F, x) by forward substitution.
                let mut wv = vec![0.0; t];
                for s in 0..t {
                    let ks = {
                        let r2: f64 = (0..d)
                            .map(|k| ((x[k] - f.xs[s][k]) * inv_ell[k]).powi(2))
                            .sum();
                        sf2 * (-0.5 * r2).exp()
                    } - kstar.row(p).dot(&f.v[s].transpose());
                    let acc = ks
                        - f.l[s][..s]
                            .iter()
                            .zip(&wv[..s])
                            .map(|(l, w)| l * w)
                            .sum::<f64>();
                    wv[s] = acc / f.l[s][s];
                }
                let cond_mean = mean[p] + wv.iter().zip(&f.r).map(|(a, b)| a * b).sum::<f64>();
                let cond_var = (prior_var - wv.iter().map(|x| x * x).sum::<f64>()).max(0.0);
                let value = cond_mean + cond_var.sqrt() * z[(p, a)];
                // A point whose value the fantasy data already determine adds no
                // information; appending it would make K̃_FF singular.
                if cond_var > FANTASY_JITTER * sf2 {
                    let diag = cond_var.sqrt();
                    let mut row = wv;
                    row.push(diag);
                    f.l.push(row);
                    f.r.push((value - cond_mean) / diag);
                    f.xs.push(x);
                    f.v.push(vp);
                }
                out[(p, a)] = value;
            }
        }
        Ok(out)
    }
}
