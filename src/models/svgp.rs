//! The sparse variational GP (Titsias 2009; Hensman, Fusi & Lawrence 2013): E SE-ARD
//! GPs summarised by M shared inducing inputs Z and an explicit Gaussian over each
//! output's inducing values, whitened: u_a = L v_a with K_mm = k(Z, Z) + rσ_f²I = LLᵀ and
//! q(v_a) = N(m_a, R_a R_aᵀ) (Hensman et al. 2015; the whitened form keeps the
//! posterior's numbers well conditioned when K_mm is not, e.g. with inducing inputs
//! at the data). Its prediction is a posterior summary of the same form as the full
//! GP's and FITC's (β_a = L⁻ᵀ m_a, W_a = L⁻ᵀ(I − R_a R_aᵀ)L⁻¹: [`svgp_posterior`]), so
//! exact moment matching, its fast path and its derivatives are theirs. With Z the
//! training inputs, no ridge and Titsias's optimal q it is the full GP. Unlike them it needs no training data
//! to predict: q(u) is its own parameter (the meta-RL model's, trained by the ELBO of
//! [`svgp_bound`](super::svgp_bound)).
//!
//! ```
//! use nalgebra::{DMatrix, dvector};
//! use propel::models::Svgp;
//! use propel::models::posterior::FITC_RIDGE;
//! use propel::models::svgp_bound::Inputs;
//! let x = DMatrix::from_fn(40, 1, |i, _| i as f64 / 6.0 - 3.0);
//! let y = x.map(f64::sin);
//! let hyp = DMatrix::from_column_slice(3, 1, &[0.0, 0.0, (0.05f64).ln()]);
//! let z = DMatrix::from_fn(8, 1, |i, _| i as f64 * 6.0 / 7.0 - 3.0);
//! let gp = Svgp::optimal(Inputs::Points(&x), &y, hyp.clone(), z, FITC_RIDGE)?;
//! let (mean, var) = gp.predict(&dvector![0.5])?;
//! assert!((mean[0] - 0.5f64.sin()).abs() < 0.02 && var[0] < 0.01);
//! // The ELBO bounds the full GP's log marginal likelihood from below.
//! let theta: Vec<f64> = hyp.column(0).iter().copied().collect();
//! let y0 = y.column(0).into_owned();
//! let exact = -propel::models::training::neg_log_likelihood_generic(&x, &y0, &theta)?;
//! assert!(gp.elbo(Inputs::Points(&x), &y)? <= exact);
//! # Ok::<(), propel::Error>(())
//! ```

use super::fast_moments::MomentMatcher;
use super::moment_matching::GpSummary;
use super::posterior::{FITC_RIDGE, svgp_posterior};
use super::posterior_model::posterior_model;
use super::svgp_bound::{Inputs, optimal_q, svgp_elbo};
use super::workspace_pool::WorkspacePool;
use crate::error::{Error, Result};
use crate::linalg::check_finite;
use crate::node::Node;
use crate::scalar::Scalar;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// What an [`Svgp`] is rebuilt from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SvgpData {
    /// (D+2)×E log hyper-parameters (pilco-matlab's layout; σ_n is the likelihood's
    /// noise, used by the bounds only).
    pub log_hyp: DMatrix<f64>,
    /// The M×D inducing inputs Z, shared by the outputs.
    pub induce: DMatrix<f64>,
    /// The M×E means of the whitened q(v) (u = Lv): column a is m_a.
    pub v_mean: DMatrix<f64>,
    /// Per output, the M×M lower-triangular factor R_a of q(v_a)'s covariance
    /// (entries above the diagonal are ignored).
    pub v_sqrt: Vec<DMatrix<f64>>,
    /// The ridge r of K_mm = k(Z, Z) + rσ_f²I, relative to each output's signal
    /// variance: [`FITC_RIDGE`] unless set (0 gives the exact identities, with a
    /// jitter only where K_mm is numerically singular).
    #[serde(default = "default_ridge")]
    pub ridge: f64,
}

fn default_ridge() -> f64 {
    FITC_RIDGE
}

/// A sparse variational GP (see the module docs).
///
/// Parameters ([`Node::params`]): `[vec(log_hyp); vec(Z); vec(v_mean); R_1; …; R_E]`,
/// each R_a as its lower triangle column by column (M(M+1)/2 entries); the ridge is a
/// setting, not a parameter.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "SvgpData", into = "SvgpData")]
pub struct Svgp {
    data: SvgpData,
    summary: GpSummary<f64>,
    matcher: MomentMatcher,
    /// Scratch for the fast path, reused across calls through `&self`.
    pool: WorkspacePool,
    jitter: f64,
}

impl TryFrom<SvgpData> for Svgp {
    type Error = Error;
    fn try_from(data: SvgpData) -> Result<Self> {
        check_finite("SVGP log hyper-parameters", data.log_hyp.as_slice())?;
        check_finite("SVGP inducing inputs", data.induce.as_slice())?;
        check_finite("SVGP q(v) means", data.v_mean.as_slice())?;
        for r in &data.v_sqrt {
            check_finite("SVGP q(v) factors", r.as_slice())?;
        }
        let post = svgp_posterior(
            &data.log_hyp,
            &data.induce,
            &data.v_mean,
            &data.v_sqrt,
            data.ridge,
        )?;
        Ok(Svgp {
            data,
            matcher: MomentMatcher::new(&post.summary),
            pool: WorkspacePool::default(),
            summary: post.summary,
            jitter: post.jitter,
        })
    }
}

impl From<Svgp> for SvgpData {
    fn from(gp: Svgp) -> Self {
        gp.data
    }
}

impl Svgp {
    /// The SVGP with log hyper-parameters ((D+2)×E), inducing inputs (M×D), the
    /// whitened q(v) = N(m_a, R_a R_aᵀ) per output (`v_mean` M×E, `v_sqrt` E
    /// lower-triangular M×M factors) and the default ridge ([`FITC_RIDGE`]).
    pub fn new(
        log_hyp: DMatrix<f64>,
        induce: DMatrix<f64>,
        v_mean: DMatrix<f64>,
        v_sqrt: Vec<DMatrix<f64>>,
    ) -> Result<Self> {
        Svgp::try_from(SvgpData {
            log_hyp,
            induce,
            v_mean,
            v_sqrt,
            ridge: FITC_RIDGE,
        })
    }

    /// The SVGP whose q(v) maximises the evidence lower bound on (`inputs`,
    /// `targets`) for the given hyper-parameters, inducing inputs and ridge
    /// (Titsias's optimum, [`optimal_q`]); the inputs may be Gaussian (latent task
    /// inputs).
    pub fn optimal(
        inputs: Inputs<'_, f64>,
        targets: &DMatrix<f64>,
        log_hyp: DMatrix<f64>,
        induce: DMatrix<f64>,
        ridge: f64,
    ) -> Result<Self> {
        let (v_mean, v_sqrt) = optimal_q(inputs, targets, &log_hyp, &induce, ridge)?;
        Svgp::try_from(SvgpData {
            log_hyp,
            induce,
            v_mean,
            v_sqrt,
            ridge,
        })
    }

    /// The data the model was built from.
    pub fn data(&self) -> &SvgpData {
        &self.data
    }

    /// The evidence lower bound of (`inputs`, `targets`) under this q(v)
    /// ([`svgp_elbo`]).
    pub fn elbo(&self, inputs: Inputs<'_, f64>, targets: &DMatrix<f64>) -> Result<f64> {
        let d = &self.data;
        svgp_elbo(
            inputs, targets, &d.log_hyp, &d.induce, &d.v_mean, &d.v_sqrt, d.ridge,
        )
    }

    /// The posterior at parameters `p` ([`Node::params`] layout) over any scalar.
    fn summary_at<T: Scalar>(&self, p: &[T]) -> Result<GpSummary<T>> {
        let d = &self.data;
        let (m, e) = d.v_mean.shape();
        let take = |from: &mut usize, rows: usize, cols: usize| {
            let block = DMatrix::from_column_slice(rows, cols, &p[*from..*from + rows * cols]);
            *from += rows * cols;
            block
        };
        let mut k = 0;
        let log_hyp = take(&mut k, d.log_hyp.nrows(), e);
        let induce = take(&mut k, m, d.induce.ncols());
        let v_mean = take(&mut k, m, e);
        let mut v_sqrt = Vec::with_capacity(e);
        for _ in 0..e {
            let mut l = DMatrix::zeros(m, m);
            for j in 0..m {
                for i in j..m {
                    l[(i, j)] = p[k];
                    k += 1;
                }
            }
            v_sqrt.push(l);
        }
        Ok(svgp_posterior(&log_hyp, &induce, &v_mean, &v_sqrt, d.ridge)?.summary)
    }
}

posterior_model!(Svgp);

impl Node for Svgp {
    fn name(&self) -> &'static str {
        "Svgp"
    }
    fn input_dim(&self) -> usize {
        self.data.induce.ncols()
    }
    fn output_dim(&self) -> usize {
        self.data.v_mean.ncols()
    }
    fn params(&self) -> Vec<f64> {
        let d = &self.data;
        let mut p = d.log_hyp.as_slice().to_vec();
        p.extend_from_slice(d.induce.as_slice());
        p.extend_from_slice(d.v_mean.as_slice());
        let m = d.induce.nrows();
        for l in &d.v_sqrt {
            for j in 0..m {
                p.extend((j..m).map(|i| l[(i, j)]));
            }
        }
        p
    }
}
