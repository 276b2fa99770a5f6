//! The sparse GP (FITC with inducing inputs), pilco-matlab's `gp1`/`gp1d` model.

use super::fast_moments::{MomentMatcher, MomentWorkspace};
use super::gp::{GpData, predict_point};
use super::moment_matching::{GpSummary, gp_moments};
use super::posterior::fitc_posterior;
use crate::belief::{Gaussian, Moments};
use crate::derivatives::MomentJacobian;
use crate::error::{Error, Result};
use crate::linalg::check_finite;
use crate::node::{ExactMoments, Node, check_input};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// What a [`SparseGp`] is rebuilt from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SparseGpData {
    /// Training data and log hyper-parameters.
    pub gp: GpData,
    /// Inducing inputs: one n_p×D matrix shared by all outputs, or one per output.
    pub induce: Vec<DMatrix<f64>>,
}

/// A FITC sparse GP: E independent SE-ARD GPs, each summarised by n_p inducing inputs
/// (shared, or one set per output). Moment matching uses the inducing inputs as
/// centres, the FITC weights β and W = K_mm⁻¹ − B⁻¹ in the variance term.
///
/// Parameters ([`Node::params`]): `[vec(log_hyp); vec(Z_1); …]`, one block per stored
/// inducing set.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "SparseGpData", into = "SparseGpData")]
pub struct SparseGp {
    data: SparseGpData,
    summary: GpSummary<f64>,
    matcher: MomentMatcher,
    jitter: f64,
}

impl TryFrom<SparseGpData> for SparseGp {
    type Error = Error;
    fn try_from(data: SparseGpData) -> Result<Self> {
        data.gp.validate()?;
        let e = data.gp.targets.ncols();
        if data.induce.len() != 1 && data.induce.len() != e {
            return Err(Error::dims(
                "FITC inducing sets (1 or one per output)",
                e,
                data.induce.len(),
            ));
        }
        for z in &data.induce {
            check_finite("FITC inducing inputs", z.as_slice())?;
        }
        let post = fitc_posterior(
            &data.gp.inputs,
            &data.gp.targets,
            &data.gp.log_hyp,
            &expand(&data.induce, e),
        )?;
        Ok(SparseGp {
            data,
            matcher: MomentMatcher::new(&post.summary),
            summary: post.summary,
            jitter: post.jitter,
        })
    }
}

impl From<SparseGp> for SparseGpData {
    fn from(gp: SparseGp) -> Self {
        gp.data
    }
}

fn expand<T: Clone>(induce: &[T], e: usize) -> Vec<T> {
    if induce.len() == 1 {
        vec![induce[0].clone(); e]
    } else {
        induce.to_vec()
    }
}

impl SparseGp {
    /// Builds the FITC posterior for training data, log hyper-parameters and inducing
    /// inputs (`induce` holds one shared n_p×D matrix or one per output).
    pub fn new(
        inputs: DMatrix<f64>,
        targets: DMatrix<f64>,
        log_hyp: DMatrix<f64>,
        induce: Vec<DMatrix<f64>>,
    ) -> Result<Self> {
        SparseGp::try_from(SparseGpData {
            gp: GpData {
                inputs,
                targets,
                log_hyp,
            },
            induce,
        })
    }

    /// The data the model was built from.
    pub fn data(&self) -> &SparseGpData {
        &self.data
    }

    /// Largest diagonal jitter the factorisations needed beyond pilco's 1e-6 ridge.
    pub fn jitter(&self) -> f64 {
        self.jitter
    }

    /// The posterior summary used by moment matching.
    pub fn summary(&self) -> &GpSummary<f64> {
        &self.summary
    }

    /// Exact moments by the hand-derived fast path ([`MomentMatcher`]), reusing the
    /// scratch memory in `ws`.
    pub fn moments_fast(&self, input: &Gaussian, ws: &mut MomentWorkspace) -> Result<Moments<f64>> {
        self.matcher.moments(input.mean(), input.cov(), ws)
    }

    /// Exact moments and their Jacobians with respect to the input mean and
    /// covariance by the hand-derived fast path (the dual-number path,
    /// [`moment_jacobian`](crate::derivatives::moment_jacobian), gives the same
    /// numbers and also parameter derivatives).
    pub fn moment_jacobian(
        &self,
        input: &Gaussian,
        ws: &mut MomentWorkspace,
    ) -> Result<MomentJacobian> {
        self.matcher.jacobian(input.mean(), input.cov(), ws)
    }

    /// Latent predictive mean and variance at the point `x`.
    pub fn predict(&self, x: &DVector<f64>) -> Result<(DVector<f64>, DVector<f64>)> {
        predict_point(&self.summary, x)
    }
}

impl Node for SparseGp {
    fn name(&self) -> &'static str {
        "SparseGp"
    }
    fn input_dim(&self) -> usize {
        self.data.gp.inputs.ncols()
    }
    fn output_dim(&self) -> usize {
        self.data.gp.targets.ncols()
    }
    fn params(&self) -> Vec<f64> {
        let mut p = self.data.gp.log_hyp.as_slice().to_vec();
        for z in &self.data.induce {
            p.extend_from_slice(z.as_slice());
        }
        p
    }
}

impl ExactMoments for SparseGp {
    fn moments_with<T: Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(p), m, s)?;
        let (h, e) = self.data.gp.log_hyp.shape();
        let hyp = DMatrix::from_column_slice(h, e, &p[..h * e]);
        let mut k = h * e;
        let mut induce = Vec::with_capacity(self.data.induce.len());
        for z in &self.data.induce {
            let len = z.len();
            induce.push(DMatrix::from_column_slice(
                z.nrows(),
                z.ncols(),
                &p[k..k + len],
            ));
            k += len;
        }
        let g = &self.data.gp;
        let post = fitc_posterior(
            &g.inputs.map(T::cst),
            &g.targets.map(T::cst),
            &hyp,
            &expand(&induce, e),
        )?;
        gp_moments(&post.summary, m, s)
    }

    fn moments<T: Scalar>(&self, m: &DVector<T>, s: &DMatrix<T>) -> Result<Moments<T>> {
        check_input::<_, T>(self, None, m, s)?;
        gp_moments(&self.summary.cast(), m, s)
    }

    fn propagate(&self, input: &Gaussian) -> Result<Moments<f64>> {
        self.moments_fast(input, &mut MomentWorkspace::new())
    }
}
