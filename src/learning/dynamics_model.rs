//! The learned dynamics model of a trial: a full GP on small data sets, FITC past a
//! size, warm-started from the previous trial's fit; usable as a node of any graph.

use super::Transitions;
use crate::belief::{Gaussian, Moments};
use crate::derivatives::MomentJacobian;
use crate::error::Result;
use crate::graph::PilcoLayout;
use crate::models::fantasy::FunctionSampler;
use crate::models::{Gp, SparseGp, TrainingOptions};
use crate::node::{Evaluate, ExactMoments, Node, Prediction};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, RngExt};

/// A full GP or a sparse one (FITC), with the node capabilities of both.
#[derive(Debug, Clone)]
pub enum DynamicsModel {
    /// The full GP.
    Full(Gp),
    /// FITC.
    Sparse(SparseGp),
}

/// Which model to fit and how.
#[derive(Debug, Clone, Copy)]
pub struct ModelChoice<'a> {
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
        *log_hyp = Some(model.log_hyp().clone());
        if let Some(z) = model.inducing() {
            *inducing = Some(z.clone());
        }
        Ok(model)
    }

    /// The model conditioned on more transitions (`inputs` n×D, `targets` n×E, in
    /// the model's convention) with its hyper-parameters fixed: the full GP extended
    /// point by point in O(n²) each ([`Gp::condition`]). `None` for FITC, which is
    /// kept as fitted (its inducing inputs would have to move with the data).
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

    /// The training data (inputs n×D, targets n×E).
    pub fn training_data(&self) -> (&DMatrix<f64>, &DMatrix<f64>) {
        let data = match self {
            DynamicsModel::Full(gp) => gp.data(),
            DynamicsModel::Sparse(gp) => &gp.data().gp,
        };
        (&data.inputs, &data.targets)
    }

    /// The fitted log hyper-parameters ((D+2)×E).
    pub fn log_hyp(&self) -> &DMatrix<f64> {
        match self {
            DynamicsModel::Full(gp) => &gp.data().log_hyp,
            DynamicsModel::Sparse(gp) => &gp.data().gp.log_hyp,
        }
    }

    /// FITC's inducing inputs (of the first output), `None` for the full GP.
    pub fn inducing(&self) -> Option<&DMatrix<f64>> {
        match self {
            DynamicsModel::Full(_) => None,
            DynamicsModel::Sparse(gp) => gp.data().induce.first(),
        }
    }
}

macro_rules! delegate {
    ($self:ident, $gp:ident => $e:expr) => {
        match $self {
            DynamicsModel::Full($gp) => $e,
            DynamicsModel::Sparse($gp) => $e,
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
