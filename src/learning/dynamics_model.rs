//! The learned dynamics model of a trial: a full GP on small data sets, FITC past a
//! size, warm-started from the previous trial's fit; or Bayesian linear regression on
//! random Fourier features, alone or as a bootstrap ensemble ([`ModelFamily`]). Every
//! one has exact moments, so any of them is a node of any graph.

use super::Transitions;
use crate::belief::{Gaussian, Moments};
use crate::derivatives::{MomentAdjoint, MomentJacobian};
use crate::error::Result;
use crate::graph::PilcoLayout;
use crate::models::fantasy::FunctionSampler;
use crate::models::{Blr, BlrFitOptions, Ensemble, Features, Gp, SparseGp, TrainingOptions};
use crate::node::{Evaluate, ExactMoments, Node, Prediction};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// A learned dynamics model, with the node capabilities of each kind.
#[derive(Debug, Clone)]
pub enum DynamicsModel {
    /// The full GP.
    Full(Gp),
    /// FITC.
    Sparse(SparseGp),
    /// Bayesian linear regression.
    Blr(Blr),
    /// A bootstrap ensemble of BLRs.
    BlrEnsemble(Ensemble<Blr>),
}

/// The model family to learn.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ModelFamily {
    /// A full GP up to [`ModelChoice::sparse_above`] transitions, FITC beyond.
    #[default]
    Gp,
    /// BLR on `features` random Fourier features of the SE kernel, its length-scales
    /// (started at each input's standard deviation), prior and noise variances by
    /// evidence maximisation; fresh feature draws at every fit.
    BlrRff {
        /// F, the number of features.
        features: usize,
    },
    /// `members` BLR-RFF models, each on a bootstrap resample of the transitions with
    /// its own feature draws, fitted in parallel; planned on by exact mixture moments.
    BlrEnsemble {
        /// K, the ensemble size.
        members: usize,
        /// F per member.
        features: usize,
    },
}

/// Which model to fit and how.
#[derive(Debug, Clone, Copy)]
pub struct ModelChoice<'a> {
    /// The family (a GP unless chosen otherwise).
    pub family: ModelFamily,
    /// Past this many transitions the model is FITC …
    pub sparse_above: usize,
    /// … with this many inducing inputs.
    pub inducing: usize,
    /// Hyper-parameter training.
    pub training: &'a TrainingOptions,
}

impl DynamicsModel {
    /// Fits the model to (`inputs`, `targets`): the full GP up to
    /// `choice.sparse_above` points, FITC beyond. `warm_log_hyp` and
    /// `warm_inducing` (the previous fit's) are the starting point when their shapes
    /// fit; otherwise pilco-matlab's initialisation (FITC: inducing inputs drawn from
    /// the data with a seed from `rng`).
    pub fn fit<R: Rng + ?Sized>(
        inputs: DMatrix<f64>,
        targets: DMatrix<f64>,
        choice: ModelChoice<'_>,
        warm_log_hyp: Option<&DMatrix<f64>>,
        warm_inducing: Option<&DMatrix<f64>>,
        rng: &mut R,
    ) -> Result<Self> {
        match choice.family {
            ModelFamily::Gp => {}
            ModelFamily::BlrRff { features } => {
                return Ok(DynamicsModel::Blr(fit_blr_rff(
                    &inputs, &targets, features, rng,
                )?));
            }
            ModelFamily::BlrEnsemble { members, features } => {
                let mut seeded = StdRng::seed_from_u64(rng.random());
                let ens =
                    Ensemble::fit_bootstrap(members, &inputs, &targets, &mut seeded, |x, y, r| {
                        fit_blr_rff(x, y, features, r)
                    })?;
                return Ok(DynamicsModel::BlrEnsemble(ens));
            }
        }
        let warm = warm_log_hyp.filter(|h| h.shape() == (inputs.ncols() + 2, targets.ncols()));
        let options = choice.training;
        if inputs.nrows() > choice.sparse_above {
            let inducing = warm_inducing.filter(|z| z.shape() == (choice.inducing, inputs.ncols()));
            let (gp, _) = match (warm, inducing) {
                (Some(h), Some(z)) => SparseGp::fit_from(inputs, targets, h, z, options)?,
                _ => SparseGp::fit(inputs, targets, choice.inducing, options, rng.random())?,
            };
            Ok(DynamicsModel::Sparse(gp))
        } else {
            let (gp, _) = match warm {
                Some(h) => Gp::fit_from(inputs, targets, h, options)?,
                None => Gp::fit(inputs, targets, options)?,
            };
            Ok(DynamicsModel::Full(gp))
        }
    }

    /// Fits the model on all of `data` (in `layout`'s convention), warm-started from
    /// `warm` (the last fit's log hyper-parameters and inducing inputs, as in
    /// [`fit`](Self::fit)), and keeps this fit in `warm` as the next warm start.
    pub fn refit<R: Rng + ?Sized>(
        data: &Transitions,
        layout: &PilcoLayout,
        choice: ModelChoice<'_>,
        warm: (&mut Option<DMatrix<f64>>, &mut Option<DMatrix<f64>>),
        rng: &mut R,
    ) -> Result<Self> {
        let (log_hyp, inducing) = warm;
        let (inputs, targets) = data.model_data(layout)?;
        let model = Self::fit(
            inputs,
            targets,
            choice,
            log_hyp.as_ref(),
            inducing.as_ref(),
            rng,
        )?;
        if let Some(h) = model.log_hyp() {
            *log_hyp = Some(h.clone());
        }
        if let Some(z) = model.inducing() {
            *inducing = Some(z.clone());
        }
        Ok(model)
    }

    /// The model conditioned on more transitions (`inputs` n×D, `targets` n×E, in
    /// the model's convention) with its hyper-parameters fixed: the full GP extended
    /// point by point in O(n²) each ([`Gp::condition`]). `None` for FITC, which is
    /// kept as fitted (its inducing inputs would have to move with the data), and for
    /// the BLR families (refitted instead).
    pub fn condition(&self, inputs: &DMatrix<f64>, targets: &DMatrix<f64>) -> Result<Option<Self>> {
        let DynamicsModel::Full(gp) = self else {
            return Ok(None);
        };
        if targets.nrows() != inputs.nrows() {
            return Err(crate::Error::dims(
                "new GP targets (rows = new points)",
                inputs.nrows(),
                targets.nrows(),
            ));
        }
        let mut gp = gp.clone();
        for r in 0..inputs.nrows() {
            let x: Vec<f64> = inputs.row(r).iter().copied().collect();
            let y: Vec<f64> = targets.row(r).iter().copied().collect();
            gp = gp.condition(&x, &y)?;
        }
        Ok(Some(DynamicsModel::Full(gp)))
    }

    /// A GP's training data (inputs n×D, targets n×E); `None` for the BLR families,
    /// which keep only their posterior.
    pub fn training_data(&self) -> Option<(&DMatrix<f64>, &DMatrix<f64>)> {
        let data = match self {
            DynamicsModel::Full(gp) => gp.data(),
            DynamicsModel::Sparse(gp) => &gp.data().gp,
            DynamicsModel::Blr(_) | DynamicsModel::BlrEnsemble(_) => return None,
        };
        Some((&data.inputs, &data.targets))
    }

    /// A GP's fitted log hyper-parameters ((D+2)×E); `None` for the BLR families.
    pub fn log_hyp(&self) -> Option<&DMatrix<f64>> {
        match self {
            DynamicsModel::Full(gp) => Some(&gp.data().log_hyp),
            DynamicsModel::Sparse(gp) => Some(&gp.data().gp.log_hyp),
            DynamicsModel::Blr(_) | DynamicsModel::BlrEnsemble(_) => None,
        }
    }

    /// FITC's inducing inputs (of the first output), `None` for the other models.
    pub fn inducing(&self) -> Option<&DMatrix<f64>> {
        match self {
            DynamicsModel::Sparse(gp) => gp.data().induce.first(),
            _ => None,
        }
    }

    /// The GP's posterior mean alone ([`GpMean`](crate::models::GpMean) on the
    /// training data with the fitted hyper-parameters): the deterministic-model
    /// ablation. An error for the BLR families.
    pub fn posterior_mean(&self) -> Result<crate::models::GpMean> {
        match (self.log_hyp(), self.training_data()) {
            (Some(h), Some((x, y))) => crate::models::GpMean::new(h.clone(), x.clone(), y.clone()),
            _ => Err(crate::Error::invalid(
                "mean-only dynamics",
                "needs a GP model (the BLR families have no GP posterior mean)",
            )),
        }
    }
}

/// BLR on `f` random Fourier features drawn from `rng`, length-scales started at the
/// inputs' standard deviations, evidence-maximised.
fn fit_blr_rff<R: Rng + ?Sized>(
    inputs: &DMatrix<f64>,
    targets: &DMatrix<f64>,
    f: usize,
    rng: &mut R,
) -> Result<Blr> {
    let n = inputs.nrows().max(1) as f64;
    let log_ell = DVector::from_fn(inputs.ncols(), |k, _| {
        let col = inputs.column(k);
        let mean = col.sum() / n;
        let var = col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        0.5 * var.max(1e-12).ln()
    });
    let mut seeded = StdRng::seed_from_u64(rng.random());
    let features = Features::rff_sampled(f, log_ell, &mut seeded)?;
    Ok(Blr::fit(features, inputs, targets, &BlrFitOptions::default())?.0)
}

macro_rules! delegate {
    ($self:ident, $gp:ident => $e:expr) => {
        match $self {
            DynamicsModel::Full($gp) => $e,
            DynamicsModel::Sparse($gp) => $e,
            DynamicsModel::Blr($gp) => $e,
            DynamicsModel::BlrEnsemble($gp) => $e,
        }
    };
}

impl Node for DynamicsModel {
    fn name(&self) -> &'static str {
        delegate!(self, gp => gp.name())
    }
    fn input_dim(&self) -> usize {
        delegate!(self, gp => gp.input_dim())
    }
    fn output_dim(&self) -> usize {
        delegate!(self, gp => gp.output_dim())
    }
    fn params(&self) -> Vec<f64> {
        delegate!(self, gp => gp.params())
    }
}

impl ExactMoments for DynamicsModel {
    fn moments_with<T: Scalar>(
        &self,
        params: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        delegate!(self, gp => gp.moments_with(params, m, s))
    }
    fn moments<T: Scalar>(&self, m: &DVector<T>, s: &DMatrix<T>) -> Result<Moments<T>> {
        delegate!(self, gp => gp.moments(m, s))
    }
    fn propagate(&self, input: &Gaussian) -> Result<Moments<f64>> {
        delegate!(self, gp => gp.propagate(input))
    }
    fn input_jacobian(&self, input: &Gaussian) -> Option<Result<MomentJacobian>> {
        delegate!(self, gp => gp.input_jacobian(input))
    }
    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        delegate!(self, gp => gp.moments_with_adjoint(params, input))
    }
}

impl Evaluate for DynamicsModel {
    fn evaluate_with<T: Scalar>(&self, params: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        delegate!(self, gp => gp.evaluate_with(params, x))
    }
    fn evaluate<T: Scalar>(&self, x: &DVector<T>) -> Result<Prediction<T>> {
        delegate!(self, gp => gp.evaluate(x))
    }
    fn function_sampler<T: Scalar>(
        &self,
        particles: usize,
        seed: u64,
    ) -> Option<Result<Box<dyn FunctionSampler<T>>>> {
        delegate!(self, gp => gp.function_sampler(particles, seed))
    }
}
