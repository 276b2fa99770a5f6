//! The RBF-network policy (pilco's congp): a GP posterior mean with fixed σ_f, σ_n.

use crate::belief::{Gaussian, Moments};
use crate::derivatives::{MomentAdjoint, PreparedMoments};
use crate::error::Result;
use crate::models::mean_gp_prepared::MeanGpPrepared;
use crate::models::{GpMean, MEAN_ONLY_JITTER};
use crate::node::{
    Evaluate, ExactMoments, Node, Prediction, check_input, check_params, check_point,
};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// u = Σ_i β_i k(x, c_i): a [`GpMean`] over N centres c_i ("pseudo inputs") and
/// targets, with the signal std forced to 1 and the noise std to 0.01 (pilco's congp),
/// so that only the length-scales, centres and targets matter.
///
/// Parameters ([`Node::params`]): `[vec(log_hyp); vec(centres); vec(targets)]` with
/// log_hyp (D+2)×U as pilco stores it; rows D and D+1 are ignored (their derivatives
/// are zero).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RbfPolicy {
    gp: GpMean,
}

/// log σ_f and log σ_n forced by congp.
const FORCED: [f64; 2] = [0.0, -4.605_170_185_988_091]; // log 1, log 0.01

impl RbfPolicy {
    /// Builds the policy from log hyper-parameters ((D+2)×U; the last two rows are
    /// overwritten on use), N×D centres and N×U targets.
    pub fn new(
        log_hyp: DMatrix<f64>,
        centres: DMatrix<f64>,
        targets: DMatrix<f64>,
    ) -> Result<Self> {
        Ok(RbfPolicy {
            gp: GpMean::new(log_hyp, centres, targets)?,
        })
    }

    /// The underlying mean-only GP (as stored, before forcing σ_f and σ_n).
    pub fn gp(&self) -> &GpMean {
        &self.gp
    }
}

impl Node for RbfPolicy {
    fn name(&self) -> &'static str {
        "RbfPolicy"
    }
    fn input_dim(&self) -> usize {
        self.gp.input_dim()
    }
    fn output_dim(&self) -> usize {
        self.gp.output_dim()
    }
    fn params(&self) -> Vec<f64> {
        self.gp.params()
    }
}

impl ExactMoments for RbfPolicy {
    fn moments_with<T: Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(p), m, s)?;
        let (hyp, inputs, targets) = self.forced(p);
        crate::models::gp_mean::mean_gp_moments(&hyp, &inputs, &targets, m, s)
    }

    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        let own;
        let p = match params {
            Some(p) => p,
            None => {
                own = self.params();
                &own
            }
        };
        Some(
            check_input(self, params, input.mean(), input.cov()).and_then(|_| {
                crate::models::gp_mean::mean_gp_adjoint(self.prepared(p)?, params.is_some(), input)
            }),
        )
    }

    /// The Gram factors and β once for every step that uses `params`.
    fn prepare(&self, params: &[f64]) -> Option<Result<Arc<dyn PreparedMoments>>> {
        Some(
            self.prepared(params)
                .map(|p| Arc::new(p) as Arc<dyn PreparedMoments>),
        )
    }
}

impl RbfPolicy {
    /// The policy prepared at `p` (σ_f and σ_n forced, their derivatives zero).
    fn prepared(&self, p: &[f64]) -> Result<MeanGpPrepared> {
        check_params(self, p)?;
        let d = self.input_dim();
        let (hyp, inputs, targets) = self.forced(p);
        MeanGpPrepared::new(&inputs, &targets, &hyp, MEAN_ONLY_JITTER, vec![d, d + 1])
    }

    /// Splits θ and forces σ_f = 1, σ_n = 0.01.
    fn forced<T: Scalar>(&self, p: &[T]) -> (DMatrix<T>, DMatrix<T>, DMatrix<T>) {
        let (n, d) = self.gp.inputs().shape();
        let u = self.gp.targets().ncols();
        let (mut hyp, inputs, targets) = crate::models::gp_mean::split_params(p, d, n, u);
        for a in 0..u {
            hyp[(d, a)] = T::cst(FORCED[0]);
            hyp[(d + 1, a)] = T::cst(FORCED[1]);
        }
        (hyp, inputs, targets)
    }
}

impl Evaluate for RbfPolicy {
    fn evaluate_with<T: Scalar>(&self, p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        check_params(self, p)?;
        let (hyp, inputs, targets) = self.forced(p);
        crate::models::gp_mean::mean_gp_value(&hyp, &inputs, &targets, x)
    }
}
