//! The full GP dynamics model: SE-ARD kernel, E independent outputs on shared inputs.

use super::conditioning::{extend_full_posterior, with_row};
use super::fast_moments::MomentMatcher;
use super::moment_matching::GpSummary;
use super::posterior::full_posterior;
use super::posterior_model::posterior_model;
use super::training::{FitReport, TrainingOptions};
use super::workspace_pool::WorkspacePool;
use crate::error::{Error, Result};
use crate::linalg::check_finite;
use crate::node::Node;
use crate::scalar::Scalar;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Training data and log hyper-parameters: everything a [`Gp`] is rebuilt from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GpData {
    /// n×D training inputs (row i = x_i).
    pub inputs: DMatrix<f64>,
    /// n×E training targets.
    pub targets: DMatrix<f64>,
    /// (D+2)×E log hyper-parameters (see [`kernel`](super::kernel)).
    pub log_hyp: DMatrix<f64>,
}

impl GpData {
    /// Checks sizes and finiteness.
    pub fn validate(&self) -> Result<()> {
        super::training::check_data(&self.inputs, &self.targets)?;
        let d = self.inputs.ncols();
        if self.log_hyp.nrows() != d + 2 {
            return Err(Error::dims(
                "GP log hyper-parameters (rows = D + 2)",
                d + 2,
                self.log_hyp.nrows(),
            ));
        }
        if self.log_hyp.ncols() != self.targets.ncols() {
            return Err(Error::dims(
                "GP log hyper-parameters (columns = outputs)",
                self.targets.ncols(),
                self.log_hyp.ncols(),
            ));
        }
        check_finite("GP log hyper-parameters", self.log_hyp.as_slice())
    }
}

/// A full Gaussian process with the SE-ARD kernel and one independent GP per output,
/// all on the same training inputs (pilco-matlab's `gp0`/`gp0d` model).
///
/// Parameters ([`Node::params`]): vec(log_hyp), column-major ((D+2)·E entries).
/// Moments include the model uncertainty but not the noise σ_n².
///
/// ```
/// use nalgebra::{DMatrix, dmatrix, dvector};
/// use propel::models::Gp;
/// use propel::node::ExactMoments;
/// let x = DMatrix::from_fn(20, 1, |i, _| i as f64 / 4.0 - 2.5);
/// let y = x.map(f64::sin);
/// let gp = Gp::new(x, y, dmatrix![0.0; 0.0; -3.0]).unwrap();
/// let m = gp.moments(&dvector![0.5], &dmatrix![0.01]).unwrap();
/// assert!((m.mean[0] - 0.5f64.sin()).abs() < 0.05);
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "GpData", into = "GpData")]
pub struct Gp {
    data: GpData,
    summary: GpSummary<f64>,
    matcher: MomentMatcher,
    /// Scratch for the fast path, reused across calls through `&self`.
    pool: WorkspacePool,
    jitter: f64,
}

impl TryFrom<GpData> for Gp {
    type Error = Error;
    fn try_from(data: GpData) -> Result<Self> {
        data.validate()?;
        let post = full_posterior(&data.inputs, &data.targets, &data.log_hyp)?;
        Ok(Gp {
            data,
            matcher: MomentMatcher::new(&post.summary),
            pool: WorkspacePool::default(),
            summary: post.summary,
            jitter: post.jitter,
        })
    }
}

impl From<Gp> for GpData {
    fn from(gp: Gp) -> GpData {
        gp.data
    }
}

impl Gp {
    /// Builds the posterior for training `inputs` (n×D), `targets` (n×E) and log
    /// hyper-parameters `log_hyp` ((D+2)×E).
    pub fn new(inputs: DMatrix<f64>, targets: DMatrix<f64>, log_hyp: DMatrix<f64>) -> Result<Self> {
        Gp::try_from(GpData {
            inputs,
            targets,
            log_hyp,
        })
    }

    /// The training data and hyper-parameters.
    pub fn data(&self) -> &GpData {
        &self.data
    }

    /// The posterior at log hyper-parameters `p` (vec of a (D+2)×E matrix) over any
    /// scalar, recomputed from the training data: the path for derivatives with
    /// respect to the hyper-parameters.
    fn summary_at<T: Scalar>(&self, p: &[T]) -> Result<GpSummary<T>> {
        let hyp =
            DMatrix::from_column_slice(self.data.log_hyp.nrows(), self.data.log_hyp.ncols(), p);
        Ok(full_posterior(
            &self.data.inputs.map(T::cst),
            &self.data.targets.map(T::cst),
            &hyp,
        )?
        .summary)
    }

    /// The GP conditioned on one more training point, input `x` (D) and targets `y`
    /// (E), with the hyper-parameters fixed, in O(n²) per output
    /// ([`extend_full_posterior`]); the same GP as [`Gp::new`] on the extended data.
    ///
    /// ```
    /// use nalgebra::{DMatrix, dmatrix, dvector};
    /// use propel::models::Gp;
    /// let hyp = dmatrix![0.0; 0.0; -3.0];
    /// let x = DMatrix::from_fn(10, 1, |i, _| i as f64 / 2.0 - 2.5);
    /// let gp = Gp::new(x.clone(), x.map(f64::sin), hyp.clone()).unwrap();
    /// let more = gp.condition(&[3.0], &[3.0f64.sin()]).unwrap();
    /// let all = x.insert_row(10, 3.0);
    /// let fresh = Gp::new(all.clone(), all.map(f64::sin), hyp).unwrap();
    /// let at = dvector![3.0];
    /// let ((m, v), (mf, vf)) = (more.predict(&at).unwrap(), fresh.predict(&at).unwrap());
    /// assert!((m[0] - mf[0]).abs() < 1e-10 && (v[0] - vf[0]).abs() < 1e-10);
    /// assert!(v[0] < gp.predict(&at).unwrap().1[0]);
    /// ```
    pub fn condition(&self, x: &[f64], y: &[f64]) -> Result<Gp> {
        let summary = extend_full_posterior(&self.summary, &self.data.targets, x, y)?;
        Ok(Gp {
            data: GpData {
                inputs: with_row(&self.data.inputs, x),
                targets: with_row(&self.data.targets, y),
                log_hyp: self.data.log_hyp.clone(),
            },
            matcher: MomentMatcher::new(&summary),
            pool: WorkspacePool::default(),
            summary,
            jitter: self.jitter,
        })
    }
}

impl Node for Gp {
    fn name(&self) -> &'static str {
        "Gp"
    }
    fn input_dim(&self) -> usize {
        self.data.inputs.ncols()
    }
    fn output_dim(&self) -> usize {
        self.data.targets.ncols()
    }
    fn params(&self) -> Vec<f64> {
        self.data.log_hyp.as_slice().to_vec()
    }
}

posterior_model!(Gp);

impl Gp {
    /// Trains the hyper-parameters on (`inputs`, `targets`) from pilco-matlab's
    /// starting point ([`initial_log_hyp`](super::training::initial_log_hyp)) and
    /// builds the posterior.
    ///
    /// ```
    /// use nalgebra::DMatrix;
    /// use propel::models::{Gp, TrainingOptions};
    /// let x = DMatrix::from_fn(30, 1, |i, _| i as f64 / 5.0 - 3.0);
    /// let y = x.map(|v| v.sin());
    /// let (gp, report) = Gp::fit(x, y, &TrainingOptions::default()).unwrap();
    /// assert!(report.outputs[0].iterations > 0);
    /// assert!(gp.data().log_hyp[(2, 0)] < -3.0); // learnt that the data are nearly noise-free
    /// ```
    pub fn fit(
        inputs: DMatrix<f64>,
        targets: DMatrix<f64>,
        options: &TrainingOptions,
    ) -> Result<(Gp, FitReport)> {
        super::training::check_data(&inputs, &targets)?;
        let init = super::training::initial_log_hyp(&inputs, &targets);
        Self::fit_from(inputs, targets, &init, options)
    }

    /// Trains from the given initial log hyper-parameters ((D+2)×E).
    pub fn fit_from(
        inputs: DMatrix<f64>,
        targets: DMatrix<f64>,
        init: &DMatrix<f64>,
        options: &TrainingOptions,
    ) -> Result<(Gp, FitReport)> {
        let (log_hyp, outputs) = super::training::train_full_gp(&inputs, &targets, init, options)?;
        let gp = Gp::new(inputs, targets, log_hyp)?;
        let jitter = gp.jitter();
        Ok((gp, FitReport { outputs, jitter }))
    }
}
