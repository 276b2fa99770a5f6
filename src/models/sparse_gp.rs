//! The sparse GP (FITC with inducing inputs), pilco-matlab's `gp1`/`gp1d` model.

use super::fast_moments::MomentMatcher;
use super::fitc_training::train_fitc;
use super::gp::GpData;
use super::moment_matching::GpSummary;
use super::posterior::fitc_posterior;
use super::posterior_model::posterior_model;
use super::training::{FitReport, TrainingOptions};
use super::workspace_pool::WorkspacePool;
use crate::error::{Error, Result};
use crate::linalg::check_finite;
use crate::node::Node;
use crate::scalar::Scalar;
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand::rngs::StdRng;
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
    /// Scratch for the fast path, reused across calls through `&self`.
    pool: WorkspacePool,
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
            pool: WorkspacePool::default(),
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

    /// The FITC posterior at parameters `p` ([`Node::params`] layout) over any scalar,
    /// recomputed from the data: the path for derivatives with respect to the
    /// hyper-parameters and inducing inputs.
    fn summary_at<T: Scalar>(&self, p: &[T]) -> Result<GpSummary<T>> {
        let (h, e) = self.data.gp.log_hyp.shape();
        let hyp = DMatrix::from_column_slice(h, e, &p[..h * e]);
        let mut k = h * e;
        let mut induce = Vec::with_capacity(self.data.induce.len());
        for z in &self.data.induce {
            induce.push(DMatrix::from_column_slice(
                z.nrows(),
                z.ncols(),
                &p[k..k + z.len()],
            ));
            k += z.len();
        }
        let g = &self.data.gp;
        Ok(fitc_posterior(
            &g.inputs.map(T::cst),
            &g.targets.map(T::cst),
            &hyp,
            &expand(&induce, e),
        )?
        .summary)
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

posterior_model!(SparseGp);

impl SparseGp {
    /// Trains a FITC model with `n_inducing` shared inducing inputs: the inducing
    /// inputs start at a random subset of the training inputs (drawn with `seed`), the
    /// hyper-parameters at those of a full GP trained on that subset; then both are
    /// optimised jointly on the FITC likelihood
    /// ([`train_fitc`](super::fitc_training::train_fitc)).
    ///
    /// ```
    /// use nalgebra::DMatrix;
    /// use propel::models::{SparseGp, TrainingOptions};
    /// let x = DMatrix::from_fn(60, 1, |i, _| i as f64 / 10.0 - 3.0);
    /// let y = x.map(|v| v.sin());
    /// let (gp, report) = SparseGp::fit(x, y, 8, &TrainingOptions::default(), 1).unwrap();
    /// assert_eq!(gp.data().induce[0].nrows(), 8);
    /// let (mean, _) = gp.predict(&nalgebra::dvector![0.5]).unwrap();
    /// assert!((mean[0] - 0.5f64.sin()).abs() < 0.05, "{report:?}");
    /// ```
    pub fn fit(
        inputs: DMatrix<f64>,
        targets: DMatrix<f64>,
        n_inducing: usize,
        options: &TrainingOptions,
        seed: u64,
    ) -> Result<(SparseGp, FitReport)> {
        super::training::check_data(&inputs, &targets)?;
        let n = inputs.nrows();
        let np = n_inducing.min(n);
        if np == 0 {
            return Err(Error::invalid(
                "n_inducing",
                "a sparse GP needs at least one inducing input",
            ));
        }
        let mut rng = StdRng::seed_from_u64(seed);
        let subset = rand::seq::index::sample(&mut rng, n, np).into_vec();
        let z0 = DMatrix::from_fn(np, inputs.ncols(), |i, k| inputs[(subset[i], k)]);
        let y0 = DMatrix::from_fn(np, targets.ncols(), |i, a| targets[(subset[i], a)]);
        let (sub, _) = super::Gp::fit(z0.clone(), y0, options)?;
        let (log_hyp, z, outputs) =
            train_fitc(&inputs, &targets, &sub.data().log_hyp, &z0, options)?;
        let gp = SparseGp::new(inputs, targets, log_hyp, vec![z])?;
        let jitter = gp.jitter();
        Ok((gp, FitReport { outputs, jitter }))
    }

    /// Trains from given log hyper-parameters ((D+2)×E) and shared inducing inputs
    /// (n_p×D) — the previous fit's, when the data have grown: much cheaper than a
    /// fresh [`fit`](Self::fit).
    pub fn fit_from(
        inputs: DMatrix<f64>,
        targets: DMatrix<f64>,
        init_hyp: &DMatrix<f64>,
        init_induce: &DMatrix<f64>,
        options: &TrainingOptions,
    ) -> Result<(SparseGp, FitReport)> {
        let (log_hyp, z, outputs) = train_fitc(&inputs, &targets, init_hyp, init_induce, options)?;
        let gp = SparseGp::new(inputs, targets, log_hyp, vec![z])?;
        let jitter = gp.jitter();
        Ok((gp, FitReport { outputs, jitter }))
    }
}
