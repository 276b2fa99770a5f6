//! The sparse GP (FITC with inducing inputs), pilco-matlab's `gp1`/`gp1d` model.

use super::fast_moments::{MomentMatcher, MomentWorkspace};
use super::fitc_training::train_fitc;
use super::gp::{GpData, predict_point};
use super::moment_matching::{GpSummary, gp_moments, predict_summary};
use super::posterior::fitc_posterior;
use super::training::{FitReport, TrainingOptions};
use super::workspace_pool::WorkspacePool;
use crate::belief::{Gaussian, Moments};
use crate::derivatives::{MomentAdjoint, MomentJacobian};
use crate::error::{Error, Result};
use crate::linalg::check_finite;
use crate::node::{
    Evaluate, ExactMoments, Node, Prediction, check_input, check_params, check_point,
};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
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
        gp_moments(&self.summary_at(p)?, m, s)
    }

    fn moments<T: Scalar>(&self, m: &DVector<T>, s: &DMatrix<T>) -> Result<Moments<T>> {
        check_input::<_, T>(self, None, m, s)?;
        gp_moments(&self.summary.cast(), m, s)
    }

    fn propagate(&self, input: &Gaussian) -> Result<Moments<f64>> {
        self.pool.with(|ws| self.moments_fast(input, ws))
    }

    fn input_jacobian(&self, input: &Gaussian) -> Option<Result<MomentJacobian>> {
        Some(self.pool.with(|ws| self.moment_jacobian(input, ws)))
    }

    /// The fast Jacobian without parameters, none with them
    /// (the pool's `input_adjoint`).
    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        self.pool
            .input_adjoint(params, |ws| self.moment_jacobian(input, ws))
    }
}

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

impl Evaluate for SparseGp {
    fn evaluate_with<T: Scalar>(&self, p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        check_params(self, p)?;
        Ok(predict_summary(&self.summary_at(p)?, x))
    }

    fn evaluate<T: Scalar>(&self, x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        Ok(predict_summary(&self.summary, x))
    }

    fn function_sampler<T: Scalar>(
        &self,
        particles: usize,
        _seed: u64,
    ) -> Option<Result<Box<dyn super::fantasy::FunctionSampler<T>>>> {
        Some(
            super::fantasy::GpFantasySampler::<T>::new(self.summary.clone(), particles)
                .map(|s| Box::new(s) as Box<dyn super::fantasy::FunctionSampler<T>>),
        )
    }
}
