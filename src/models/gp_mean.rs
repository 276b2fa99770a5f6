//! The posterior mean of a GP as a deterministic function (pilco-matlab's gp2): the
//! core of the RBF-network policy.

use super::fast_moments::MomentMatcher;
use super::mean_gp_prepared::MeanGpPrepared;
use super::moment_matching::{GpSummary, gp_moments, predict_summary};
use super::posterior::mean_posterior;
use super::workspace_pool::WorkspacePool;
use crate::belief::{Gaussian, Moments};
use crate::derivatives::{MomentAdjoint, PreparedMoments, PulledBack};
use crate::error::{Error, Result};
use crate::linalg::check_finite;
use crate::node::{
    Evaluate, ExactMoments, Node, Prediction, check_input, check_params, check_point,
};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::sync::{Arc, OnceLock};

/// pilco's fixed diagonal jitter on the covariance of the mean-only GP.
pub const MEAN_ONLY_JITTER: f64 = 1e-6;

/// y = μ(x) = Σ_i β_i k(x, x_i), the posterior mean of an SE-ARD GP treated as a
/// deterministic regularised RBF network (no model uncertainty; Cov\[y\] gets a fixed
/// 1e-6 on the diagonal, as pilco-matlab's gp2).
///
/// Parameters ([`Node::params`]): `[vec(log_hyp); vec(inputs); vec(targets)]`
/// (pilco's alphabetical field order), so that training inputs and targets can be
/// optimised like any parameter.
///
/// At its own parameters (a plan that does not optimise them, as Zero-Var's dynamics)
/// the f64 moments and their input adjoint run on the full GP's fast path
/// ([`MomentMatcher`]) over the weights β, computed once on first use; at parameters handed in (an RBF policy being optimised) every evaluation
/// solves with the Gram matrix at those parameters.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "GpMeanData", into = "GpMeanData")]
pub struct GpMean {
    log_hyp: DMatrix<f64>,
    inputs: DMatrix<f64>,
    targets: DMatrix<f64>,
    /// The posterior at the node's own parameters and its fast moment matcher, once
    /// computed.
    own: OnceLock<(GpSummary<f64>, MomentMatcher)>,
    /// Scratch for the fast path, reused across calls through `&self`.
    pool: WorkspacePool,
}

/// A [`GpMean`]'s stored form.
#[derive(Serialize, Deserialize)]
struct GpMeanData {
    log_hyp: DMatrix<f64>,
    inputs: DMatrix<f64>,
    targets: DMatrix<f64>,
}

impl TryFrom<GpMeanData> for GpMean {
    type Error = Error;
    fn try_from(d: GpMeanData) -> Result<Self> {
        GpMean::new(d.log_hyp, d.inputs, d.targets)
    }
}

impl From<GpMean> for GpMeanData {
    fn from(g: GpMean) -> Self {
        GpMeanData {
            log_hyp: g.log_hyp,
            inputs: g.inputs,
            targets: g.targets,
        }
    }
}

impl PartialEq for GpMean {
    fn eq(&self, other: &Self) -> bool {
        self.log_hyp == other.log_hyp
            && self.inputs == other.inputs
            && self.targets == other.targets
    }
}

impl GpMean {
    /// Validates shapes and finiteness.
    pub fn new(log_hyp: DMatrix<f64>, inputs: DMatrix<f64>, targets: DMatrix<f64>) -> Result<Self> {
        let (n, d) = inputs.shape();
        if targets.nrows() != n {
            return Err(Error::dims("GpMean targets (rows)", n, targets.nrows()));
        }
        if log_hyp.nrows() != d + 2 || log_hyp.ncols() != targets.ncols() {
            return Err(Error::dims(
                "GpMean log hyper-parameters (rows = D + 2)",
                d + 2,
                log_hyp.nrows(),
            ));
        }
        check_finite("GpMean log hyper-parameters", log_hyp.as_slice())?;
        check_finite("GpMean inputs", inputs.as_slice())?;
        check_finite("GpMean targets", targets.as_slice())?;
        Ok(GpMean {
            log_hyp,
            inputs,
            targets,
            own: OnceLock::new(),
            pool: WorkspacePool::default(),
        })
    }

    /// (D+2)×E log hyper-parameters.
    pub fn log_hyp(&self) -> &DMatrix<f64> {
        &self.log_hyp
    }

    /// n×D centres.
    pub fn inputs(&self) -> &DMatrix<f64> {
        &self.inputs
    }

    /// n×E targets.
    pub fn targets(&self) -> &DMatrix<f64> {
        &self.targets
    }

    /// The posterior at the node's own parameters and its moment matcher (computed on
    /// first use).
    fn own(&self) -> Result<&(GpSummary<f64>, MomentMatcher)> {
        if let Some(p) = self.own.get() {
            return Ok(p);
        }
        let p = mean_posterior(&self.inputs, &self.targets, &self.log_hyp, MEAN_ONLY_JITTER)?;
        let matcher = MomentMatcher::new(&p);
        Ok(self.own.get_or_init(|| (p, matcher)))
    }

    /// The posterior at the node's own parameters.
    fn posterior(&self) -> Result<&GpSummary<f64>> {
        Ok(&self.own()?.0)
    }
}

/// Splits `[vec(hyp); vec(inputs); vec(targets)]` into matrices of the given shapes.
pub(crate) fn split_params<T: Scalar>(
    p: &[T],
    d: usize,
    n: usize,
    e: usize,
) -> (DMatrix<T>, DMatrix<T>, DMatrix<T>) {
    let h = (d + 2) * e;
    let hyp = DMatrix::from_column_slice(d + 2, e, &p[..h]);
    let inputs = DMatrix::from_column_slice(n, d, &p[h..h + n * d]);
    let targets = DMatrix::from_column_slice(n, e, &p[h + n * d..h + n * d + n * e]);
    (hyp, inputs, targets)
}

/// Moments of the mean-only GP given its parameters as matrices.
pub(crate) fn mean_gp_moments<T: Scalar>(
    hyp: &DMatrix<T>,
    inputs: &DMatrix<T>,
    targets: &DMatrix<T>,
    m: &DVector<T>,
    s: &DMatrix<T>,
) -> Result<Moments<T>> {
    let summary = mean_posterior(inputs, targets, hyp, MEAN_ONLY_JITTER)?;
    gp_moments(&summary, m, s)
}

impl Node for GpMean {
    fn name(&self) -> &'static str {
        "GpMean"
    }
    fn input_dim(&self) -> usize {
        self.inputs.ncols()
    }
    fn output_dim(&self) -> usize {
        self.targets.ncols()
    }
    fn params(&self) -> Vec<f64> {
        let mut p = self.log_hyp.as_slice().to_vec();
        p.extend_from_slice(self.inputs.as_slice());
        p.extend_from_slice(self.targets.as_slice());
        p
    }
}

impl ExactMoments for GpMean {
    fn moments_with<T: Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(p), m, s)?;
        let (n, d) = self.inputs.shape();
        let (hyp, inputs, targets) = split_params(p, d, n, self.targets.ncols());
        mean_gp_moments(&hyp, &inputs, &targets, m, s)
    }

    fn moments<T: Scalar>(&self, m: &DVector<T>, s: &DMatrix<T>) -> Result<Moments<T>> {
        check_input(self, None, m, s)?;
        gp_moments(&self.posterior()?.cast(), m, s)
    }

    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        if let Some(p) = params {
            return Some(
                check_input(self, params, input.mean(), input.cov())
                    .and_then(|_| mean_gp_adjoint(self.prepared(p)?, true, input)),
            );
        }
        // At its own parameters: the fast path's hand-derived input Jacobian, as the
        // full GP's.
        let matcher = match self.own() {
            Ok(own) => &own.1,
            Err(e) => return Some(Err(e)),
        };
        if let Err(e) = check_input(self, None, input.mean(), input.cov()) {
            return Some(Err(e));
        }
        self.pool
            .input_adjoint(None, |ws| matcher.jacobian(input.mean(), input.cov(), ws))
    }

    fn prepare(&self, params: &[f64]) -> Option<Result<Arc<dyn PreparedMoments>>> {
        Some(
            self.prepared(params)
                .map(|p| Arc::new(p) as Arc<dyn PreparedMoments>),
        )
    }

    /// At its own parameters by the fast path ([`MomentMatcher`]).
    fn propagate(&self, input: &Gaussian) -> Result<Moments<f64>> {
        check_input(self, None, input.mean(), input.cov())?;
        let matcher = &self.own()?.1;
        self.pool
            .with(|ws| matcher.moments(input.mean(), input.cov(), ws))
    }
}

/// The hand adjoint of a mean-only GP at `prepared` parameters: with respect to them
/// (pulled back through β on the spot) when `with_params`, else to the input alone.
pub(crate) fn mean_gp_adjoint(
    prepared: MeanGpPrepared,
    with_params: bool,
    input: &Gaussian,
) -> Result<Box<dyn MomentAdjoint>> {
    if with_params {
        Ok(Box::new(PulledBack::new(Arc::new(prepared), input)?))
    } else {
        prepared.input_adjoint(input)
    }
}

impl GpMean {
    /// The node prepared at `params` ([`Node::params`] layout).
    fn prepared(&self, params: &[f64]) -> Result<MeanGpPrepared> {
        check_params(self, params)?;
        let (n, d) = self.inputs.shape();
        let (hyp, inputs, targets) = split_params(params, d, n, self.targets.ncols());
        MeanGpPrepared::new(&inputs, &targets, &hyp, MEAN_ONLY_JITTER, Vec::new())
    }
}

impl Evaluate for GpMean {
    fn evaluate_with<T: Scalar>(&self, p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        check_params(self, p)?;
        let (n, d) = self.inputs.shape();
        let (hyp, inputs, targets) = split_params(p, d, n, self.targets.ncols());
        mean_gp_value(&hyp, &inputs, &targets, x)
    }

    fn evaluate<T: Scalar>(&self, x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        Ok(predict_summary(&self.posterior()?.cast(), x))
    }
}

/// The posterior mean at a point, given the parameters as matrices.
pub(crate) fn mean_gp_value<T: Scalar>(
    hyp: &DMatrix<T>,
    inputs: &DMatrix<T>,
    targets: &DMatrix<T>,
    x: &DVector<T>,
) -> Result<Prediction<T>> {
    let summary = mean_posterior(inputs, targets, hyp, MEAN_ONLY_JITTER)?;
    Ok(predict_summary(&summary, x))
}
