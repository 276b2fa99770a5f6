//! The GP surrogate of Bayesian optimisation: a [`Gp`] over the unit cube, trained
//! on standardised costs.

use super::point_prediction::{PointPrediction, PredictionKernel};
use crate::error::{Error, Result};
use crate::models::moment_matching::VarianceTerm;
use crate::models::training::initial_log_hyp;
use crate::models::{FitReport, Gp, TrainingOptions};
use nalgebra::{DMatrix, DVector};

/// A GP on points u of the unit cube and standardised costs (y − offset) / scale,
/// the SE-ARD kernel with its hyper-parameters trained by maximum likelihood
/// (pilco-matlab's safeguards included, [`TrainingOptions`]).
///
/// Everything the surrogate predicts is in standardised units; [`Surrogate::to_cost`]
/// maps back.
///
/// ```
/// use propel::bayesopt::Surrogate;
/// use propel::models::TrainingOptions;
/// let u: Vec<Vec<f64>> = (0..8).map(|i| vec![i as f64 / 7.0]).collect();
/// let y: Vec<f64> = u.iter().map(|x| 100.0 + 10.0 * (6.0 * x[0]).sin()).collect();
/// let (s, _) = Surrogate::fit(&u, &y, None, &TrainingOptions::default()).unwrap();
/// let p = s.predict(&[3.0 / 7.0]).unwrap();
/// assert!((s.to_cost(p.means[0]) - y[3]).abs() < 0.5);
/// ```
#[derive(Debug, Clone)]
pub struct Surrogate {
    gp: Gp,
    offset: f64,
    scale: f64,
}

impl Surrogate {
    /// Trains a surrogate on unit-cube points `u` and costs `y`, from the log
    /// hyper-parameters `warm` ([log ℓ_1 … log ℓ_D, log σ_f, log σ_n], the last fit's:
    /// [`Surrogate::log_hyp`]) or, without them, from pilco-matlab's starting point.
    /// Costs are standardised by their mean and standard deviation (a scale of 1 when
    /// they do not vary).
    pub fn fit(
        u: &[Vec<f64>],
        y: &[f64],
        warm: Option<&[f64]>,
        options: &TrainingOptions,
    ) -> Result<(Surrogate, FitReport)> {
        let (inputs, targets, offset, scale) = standardise(u, y)?;
        let init = match warm {
            Some(h) => hyp_column(h, inputs.ncols())?,
            None => initial_log_hyp(&inputs, &targets),
        };
        let (gp, report) = Gp::fit_from(inputs, targets, &init, options)?;
        Ok((Surrogate { gp, offset, scale }, report))
    }

    /// Trains from pilco-matlab's starting point and, when given, from the last fit's
    /// log hyper-parameters `last`, and keeps the fit with the lower training
    /// objective (negative log marginal likelihood plus the safeguards' penalty): a
    /// warm start alone can stay in a poor optimum the new data no longer support.
    pub fn refit(
        u: &[Vec<f64>],
        y: &[f64],
        last: Option<&[f64]>,
        options: &TrainingOptions,
    ) -> Result<(Surrogate, FitReport)> {
        let fresh = Surrogate::fit(u, y, None, options)?;
        let Some(last) = last else {
            return Ok(fresh);
        };
        let warm = Surrogate::fit(u, y, Some(last), options)?;
        let objective = |r: &FitReport| {
            r.outputs
                .iter()
                .map(|o| o.neg_log_likelihood + o.penalty)
                .sum::<f64>()
        };
        Ok(if objective(&warm.1) <= objective(&fresh.1) {
            warm
        } else {
            fresh
        })
    }

    /// The surrogate with fixed log hyper-parameters (no training): the posterior of
    /// these observations under them.
    pub fn with_log_hyp(u: &[Vec<f64>], y: &[f64], log_hyp: &[f64]) -> Result<Surrogate> {
        let (inputs, targets, offset, scale) = standardise(u, y)?;
        let hyp = hyp_column(log_hyp, inputs.ncols())?;
        Ok(Surrogate {
            gp: Gp::new(inputs, targets, hyp)?,
            offset,
            scale,
        })
    }

    /// [log ℓ_1 … log ℓ_D, log σ_f, log σ_n] (of the standardised costs).
    pub fn log_hyp(&self) -> Vec<f64> {
        self.gp.data().log_hyp.as_slice().to_vec()
    }

    /// The underlying GP (unit-cube inputs, standardised targets).
    pub fn gp(&self) -> &Gp {
        &self.gp
    }

    /// Dimension of the unit cube.
    pub fn dim(&self) -> usize {
        self.gp.data().inputs.ncols()
    }

    /// A standardised value as a cost: offset + scale·v.
    pub fn to_cost(&self, standardised: f64) -> f64 {
        self.offset + self.scale * standardised
    }

    /// A standardised variance as a cost variance: scale²·v.
    pub fn to_cost_variance(&self, standardised: f64) -> f64 {
        self.scale * self.scale * standardised
    }

    /// The standardised observations.
    pub fn targets(&self) -> &[f64] {
        self.gp.data().targets.as_slice()
    }

    /// The latent posterior mean and variance (standardised, without the noise) at a
    /// unit-cube point, with their gradients.
    pub fn predict(&self, u: &[f64]) -> Result<PointPrediction> {
        self.kernel_with(&self.gp.summary().beta, self.noisy_w()?, u)
    }

    /// The prediction kernel's parts for other weight vectors on the same centres
    /// and another W (noisy expected improvement's noise-free fantasies).
    pub(crate) fn kernel_with(
        &self,
        betas: &[DVector<f64>],
        w: &DMatrix<f64>,
        u: &[f64],
    ) -> Result<PointPrediction> {
        if u.len() != self.dim() {
            return Err(Error::dims(
                "surrogate prediction point",
                self.dim(),
                u.len(),
            ));
        }
        crate::linalg::check_finite("surrogate prediction point", u)?;
        let data = self.gp.data();
        Ok(PredictionKernel {
            centres: &data.inputs,
            log_hyp: data.log_hyp.as_slice(),
            betas,
            w,
        }
        .at(u))
    }

    fn noisy_w(&self) -> Result<&DMatrix<f64>> {
        match &self.gp.summary().variance {
            VarianceTerm::Model(w) => w
                .first()
                .ok_or_else(|| Error::invalid("surrogate", "has no output")),
            _ => Err(Error::invalid("surrogate", "a full GP has a variance term")),
        }
    }

    /// The noise-free Gram matrix K of the observed points (standardised units).
    pub(crate) fn gram(&self) -> DMatrix<f64> {
        let data = self.gp.data();
        crate::models::kernel::se_ard_cross(&data.inputs, &data.inputs, data.log_hyp.column(0))
    }

    /// W = (K + σ_n²I)⁻¹ and β = W y of the fitted posterior.
    pub(crate) fn posterior_parts(&self) -> Result<(&DMatrix<f64>, &DVector<f64>)> {
        let beta = self
            .gp
            .summary()
            .beta
            .first()
            .ok_or_else(|| Error::invalid("surrogate", "has no output"))?;
        Ok((self.noisy_w()?, beta))
    }
}

/// Log hyper-parameters of a D-dimensional surrogate as the GP's (D+2)×1 column.
fn hyp_column(h: &[f64], d: usize) -> Result<DMatrix<f64>> {
    if h.len() != d + 2 {
        return Err(Error::dims(
            "surrogate log hyper-parameters (D + 2)",
            d + 2,
            h.len(),
        ));
    }
    Ok(DMatrix::from_column_slice(h.len(), 1, h))
}

/// Unit-cube points as an n×D matrix, costs standardised into an n×1 one.
fn standardise(u: &[Vec<f64>], y: &[f64]) -> Result<(DMatrix<f64>, DMatrix<f64>, f64, f64)> {
    if u.is_empty() {
        return Err(Error::invalid(
            "surrogate",
            "needs at least one observation",
        ));
    }
    if y.len() != u.len() {
        return Err(Error::dims(
            "surrogate costs (one per point)",
            u.len(),
            y.len(),
        ));
    }
    let d = u[0].len();
    for (i, p) in u.iter().enumerate() {
        if p.len() != d {
            return Err(Error::dims(format!("surrogate point {i}"), d, p.len()));
        }
    }
    crate::linalg::check_finite("surrogate costs", y)?;
    let n = y.len() as f64;
    let offset = y.iter().sum::<f64>() / n;
    let var = y.iter().map(|v| (v - offset).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    let scale = if var.sqrt() > 1e-12 * (1.0 + offset.abs()) {
        var.sqrt()
    } else {
        1.0
    };
    let inputs = DMatrix::from_fn(u.len(), d, |i, k| u[i][k]);
    let targets = DMatrix::from_fn(u.len(), 1, |i, _| (y[i] - offset) / scale);
    Ok((inputs, targets, offset, scale))
}
