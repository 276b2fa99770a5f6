//! Hyper-parameter training by maximising the log marginal likelihood (L-BFGS), with
//! pilco-matlab's safeguards against runaway length-scales and signal-to-noise ratios
//! (its `hypCurb`): the negative log marginal likelihood of each output is penalised by
//!
//! Σ_k ((log ℓ_k − log std(x_k)) / log r_ℓ)^p + ((log σ_f − log σ_n) / log r_snr)^p,
//!
//! which is negligible while every ℓ_k stays within a factor r_ℓ of the spread of its
//! input and σ_f/σ_n below r_snr, and grows steeply beyond.
//!
//! Each output is an independent GP with its own hyper-parameters, so each is trained
//! on its own (outputs are trained in parallel with rayon).

use super::kernel::se_ard_cross;
use crate::error::{Error, Result};
use crate::linalg::{JitteredCholesky, check_finite, cholesky_generic};
use crate::optim::{MinimizeOptions, Objective, minimize};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The hyper-parameter safeguards (pilco-matlab's `hypCurb`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Curb {
    /// Largest signal-to-noise ratio σ_f/σ_n before the penalty bites (default 500).
    pub snr: f64,
    /// Largest length-scale in units of the input's standard deviation (default 100).
    pub length_scale: f64,
    /// Even power of the penalty (default 30).
    pub power: i32,
}

impl Default for Curb {
    fn default() -> Self {
        Curb {
            snr: 500.0,
            length_scale: 100.0,
            power: 30,
        }
    }
}

/// Settings for GP training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingOptions {
    /// The L-BFGS settings (default 300 iterations, stopping when an iteration lowers
    /// the negative log marginal likelihood by less than 1e-6).
    pub optimizer: MinimizeOptions,
    /// The hyper-parameter safeguards.
    pub curb: Curb,
}

impl Default for TrainingOptions {
    /// Without a cost tolerance L-BFGS only stops on ‖∇f‖ < 1e-6, which the NLML of a
    /// few hundred points (|f| ≈ 10³–10⁴) does not reach before rounding dominates:
    /// the line searches then fail one after another at 8–14 evaluations per
    /// iteration. Measured on 300 and 600 cart-pole transitions: 7.4 s → 0.9 s and
    /// 87 s → 4.2 s per fit, 213–1936 → 24–37 evaluations per output, with the same
    /// NLML (−2881.9874 without the tolerance, −2881.9878 with it, at 300 points).
    fn default() -> Self {
        TrainingOptions {
            optimizer: MinimizeOptions {
                tolerance_cost: 1e-6,
                ..MinimizeOptions::default()
            },
            curb: Curb::default(),
        }
    }
}

/// How the training of one output went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutputFit {
    /// L-BFGS iterations.
    pub iterations: u64,
    /// Objective evaluations.
    pub evaluations: usize,
    /// Final negative log marginal likelihood (without the penalty).
    pub neg_log_likelihood: f64,
    /// Final penalty of the safeguards.
    pub penalty: f64,
    /// Why the optimiser stopped.
    pub termination: String,
}

/// The report of a fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// One entry per output.
    pub outputs: Vec<OutputFit>,
    /// Largest diagonal jitter the final model needed (0 when none).
    pub jitter: f64,
}

impl FitReport {
    /// Total iterations over all outputs.
    pub fn iterations(&self) -> u64 {
        self.outputs.iter().map(|o| o.iterations).sum()
    }

    /// Sum of the final negative log marginal likelihoods.
    pub fn neg_log_likelihood(&self) -> f64 {
        self.outputs.iter().map(|o| o.neg_log_likelihood).sum()
    }
}

/// Checks training data: at least one point, input dimension and output, matching
/// rows, finite entries.
pub(crate) fn check_data(inputs: &DMatrix<f64>, targets: &DMatrix<f64>) -> Result<()> {
    if inputs.nrows() == 0 {
        return Err(Error::invalid(
            "inputs",
            "a GP needs at least one training point",
        ));
    }
    if inputs.ncols() == 0 || targets.ncols() == 0 {
        return Err(Error::invalid(
            "inputs",
            format!(
                "a GP needs at least one input dimension and one output, got {} and {}",
                inputs.ncols(),
                targets.ncols()
            ),
        ));
    }
    if targets.nrows() != inputs.nrows() {
        return Err(Error::dims(
            "GP targets (rows = training points)",
            inputs.nrows(),
            targets.nrows(),
        ));
    }
    check_finite("GP training inputs", inputs.as_slice())?;
    check_finite("GP training targets", targets.as_slice())
}

fn std_dev(v: impl Iterator<Item = f64> + Clone) -> f64 {
    let n = v.clone().count().max(1) as f64;
    let mean = v.clone().sum::<f64>() / n;
    let var = v.map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0).max(1.0);
    var.sqrt().max(1e-6)
}

/// Per-input standard deviations (floored at 1e-6).
pub(crate) fn input_std(inputs: &DMatrix<f64>) -> Vec<f64> {
    (0..inputs.ncols())
        .map(|k| std_dev(inputs.column(k).iter().copied()))
        .collect()
}

/// pilco-matlab's starting point: ℓ_k = std(x_k), σ_f = std(y), σ_n = std(y)/10.
///
/// A target that does not vary (std(y) at its 1e-6 floor: a state that never moved
/// in a short trial) starts from its root mean square instead, as a GP without a
/// mean function fits a constant with the signal: σ_f = 1e-6 against y = 1 would put
/// the likelihood at 10¹³ with a gradient no line search can step along.
pub fn initial_log_hyp(inputs: &DMatrix<f64>, targets: &DMatrix<f64>) -> DMatrix<f64> {
    let d = inputs.ncols();
    let sx = input_std(inputs);
    DMatrix::from_fn(d + 2, targets.ncols(), |r, a| {
        let y = targets.column(a);
        let sy = std_dev(y.iter().copied());
        let rms = (y.iter().map(|v| v * v).sum::<f64>() / y.len().max(1) as f64).sqrt();
        let sy = if sy <= 1e-6 { rms.max(1e-6) } else { sy };
        match r {
            r if r < d => sx[r].ln(),
            r if r == d => sy.ln(),
            _ => (sy / 10.0).ln(),
        }
    })
}

/// The safeguard penalty and its gradient for θ = [log ℓ (D); log σ_f; log σ_n].
pub(crate) fn curb_penalty(theta: &[f64], std_x: &[f64], curb: &Curb) -> (f64, Vec<f64>) {
    let d = std_x.len();
    let p = curb.power;
    let mut g = vec![0.0; d + 2];
    let mut f = 0.0;
    let lls = curb.length_scale.ln();
    for k in 0..d {
        let u = (theta[k] - std_x[k].ln()) / lls;
        f += u.powi(p);
        g[k] = p as f64 * u.powi(p - 1) / lls;
    }
    let lsnr = curb.snr.ln();
    let u = (theta[d] - theta[d + 1]) / lsnr;
    f += u.powi(p);
    g[d] = p as f64 * u.powi(p - 1) / lsnr;
    g[d + 1] = -g[d];
    (f, g)
}

/// The negative log marginal likelihood of one output, over any scalar (for tests of
/// the hand-derived gradient): ½ yᵀK⁻¹y + ½ log|K| + n/2 log 2π, K = K_se + σ_n²I.
pub fn neg_log_likelihood_generic<T: Scalar>(
    inputs: &DMatrix<T>,
    y: &DVector<T>,
    theta: &[T],
) -> Result<T> {
    let (n, d) = inputs.shape();
    let hyp = DVector::from_column_slice(theta);
    let mut k = se_ard_cross(inputs, inputs, hyp.rows(0, d + 2));
    let sn2 = (theta[d + 1] * T::cst(2.0)).exp();
    for i in 0..n {
        k[(i, i)] += sn2;
    }
    let chol = cholesky_generic("GP kernel matrix", k)?;
    let alpha = chol.solve_vec(y);
    Ok(y.dot(&alpha) * T::cst(0.5)
        + chol.log_det() * T::cst(0.5)
        + T::cst(0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln()))
}

/// The full GP objective of one output with its hand-derived gradient.
struct FullGpObjective<'a> {
    inputs: &'a DMatrix<f64>,
    y: DVector<f64>,
    std_x: Vec<f64>,
    curb: &'a Curb,
}

/// The negative log marginal likelihood of one output and its hand-derived gradient
/// with respect to θ = [log ℓ (D); log σ_f; log σ_n]:
/// ∂/∂θ = −½ Σ_ij (ααᵀ − K⁻¹)_ij ∂K_ij/∂θ with α = K⁻¹y.
pub fn likelihood_and_gradient(
    x: &DMatrix<f64>,
    y: &DVector<f64>,
    theta: &[f64],
) -> Result<(f64, Vec<f64>)> {
    let (n, d) = x.shape();
    if theta.len() != d + 2 {
        return Err(Error::dims(
            "GP log hyper-parameters of one output",
            d + 2,
            theta.len(),
        ));
    }
    if let Some(i) = theta.iter().position(|t| !t.is_finite()) {
        return Err(Error::NonFinite {
            context: "GP log hyper-parameters".into(),
            index: i,
            value: theta[i],
        });
    }
    let hyp = DVector::from_column_slice(theta);
    let kse = se_ard_cross(x, x, hyp.rows(0, d + 2));
    let sn2 = (2.0 * theta[d + 1]).exp();
    let mut k = kse.clone();
    for i in 0..n {
        k[(i, i)] += sn2;
    }
    let chol = JitteredCholesky::factor("GP kernel matrix", &k)?;
    let alpha = chol.solve(&DMatrix::from_column_slice(n, 1, y.as_slice()));
    let alpha = DVector::from_column_slice(alpha.as_slice());
    let kinv = chol.inverse();
    let nlml = 0.5 * y.dot(&alpha)
        + 0.5 * chol.log_det()
        + 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
    let mut g = vec![0.0; d + 2];
    let inv_ell2: Vec<f64> = (0..d).map(|k| (-2.0 * theta[k]).exp()).collect();
    let mut tr = 0.0;
    for j in 0..n {
        for i in 0..n {
            let w = alpha[i] * alpha[j] - kinv[(i, j)];
            let wk = w * kse[(i, j)];
            for kk in 0..d {
                let dx = x[(i, kk)] - x[(j, kk)];
                g[kk] -= 0.5 * wk * dx * dx * inv_ell2[kk];
            }
            g[d] -= wk;
            if i == j {
                tr += w;
            }
        }
    }
    g[d + 1] = -sn2 * tr;
    Ok((nlml, g))
}

impl Objective for FullGpObjective<'_> {
    fn value_and_gradient(&self, theta: &[f64]) -> Result<(f64, Vec<f64>)> {
        let (f, mut g) = likelihood_and_gradient(self.inputs, &self.y, theta)?;
        let (pf, pg) = curb_penalty(theta, &self.std_x, self.curb);
        for (gi, pi) in g.iter_mut().zip(pg) {
            *gi += pi;
        }
        Ok((f + pf, g))
    }
}

/// Trains the log hyper-parameters of a full GP from `init` ((D+2)×E), each output on
/// its own. Returns the trained hyper-parameters and a report per output.
pub fn train_full_gp(
    inputs: &DMatrix<f64>,
    targets: &DMatrix<f64>,
    init: &DMatrix<f64>,
    options: &TrainingOptions,
) -> Result<(DMatrix<f64>, Vec<OutputFit>)> {
    check_data(inputs, targets)?;
    let d = inputs.ncols();
    if init.nrows() != d + 2 || init.ncols() != targets.ncols() {
        return Err(Error::dims(
            "initial log hyper-parameters (rows = D + 2)",
            d + 2,
            init.nrows(),
        ));
    }
    check_finite("initial log hyper-parameters", init.as_slice())?;
    let std_x = input_std(inputs);
    let fits: Vec<(Vec<f64>, OutputFit)> = (0..targets.ncols())
        .into_par_iter()
        .map(|a| {
            let objective = FullGpObjective {
                inputs,
                y: targets.column(a).into_owned(),
                std_x: std_x.clone(),
                curb: &options.curb,
            };
            let min = minimize(
                &objective,
                init.column(a).iter().copied().collect(),
                &options.optimizer,
            )?;
            let (nlml, _) = likelihood_and_gradient(inputs, &objective.y, &min.x)?;
            let (penalty, _) = curb_penalty(&min.x, &std_x, &options.curb);
            Ok((
                min.x,
                OutputFit {
                    iterations: min.iterations,
                    evaluations: min.evaluations,
                    neg_log_likelihood: nlml,
                    penalty,
                    termination: min.termination,
                },
            ))
        })
        .collect::<Result<_>>()?;
    let mut hyp = init.clone();
    let mut reports = Vec::with_capacity(fits.len());
    for (a, (theta, report)) in fits.into_iter().enumerate() {
        hyp.column_mut(a).copy_from_slice(&theta);
        reports.push(report);
    }
    Ok((hyp, reports))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::Gp;

    /// A target column that never moves (y = 1 on all 30 points) used to send the
    /// fit into a line search without end from σ_f = 1e-6; it now starts from the
    /// column's root mean square and converges, beside a varying column.
    #[test]
    fn a_constant_target_column_fits_and_converges() {
        let x = DMatrix::from_fn(30, 2, |i, k| ((i * 7 + k * 3) % 11) as f64 / 5.0 - 1.0);
        let y = DMatrix::from_fn(30, 2, |i, a| if a == 0 { 1.0 } else { x[(i, 0)].sin() });
        let init = initial_log_hyp(&x, &y);
        assert!(init[(2, 0)].abs() < 1e-12, "σ_f = rms = 1: {init}");
        let (gp, report) = Gp::fit(x.clone(), y, &TrainingOptions::default()).expect("fit");
        for out in &report.outputs {
            assert!(out.neg_log_likelihood.is_finite(), "{out:?}");
            assert_eq!(out.termination, "Solver converged", "{out:?}");
        }
        let p = gp.predict(&x.row(3).transpose()).expect("predict");
        assert!((p.0[0] - 1.0).abs() < 1e-3, "{p:?}");
    }

    /// No input dimension or no output: an error, not a panic in the moment kernels
    /// (found by the bad-input campaign).
    #[test]
    fn a_gp_without_inputs_or_outputs_is_an_error() {
        use crate::models::Gp;
        let empty_inputs = Gp::new(
            DMatrix::zeros(3, 0),
            DMatrix::zeros(3, 1),
            DMatrix::zeros(2, 1),
        );
        let no_outputs = Gp::new(
            DMatrix::zeros(3, 1),
            DMatrix::zeros(3, 0),
            DMatrix::zeros(3, 0),
        );
        for e in [empty_inputs.unwrap_err(), no_outputs.unwrap_err()] {
            assert!(matches!(e, Error::InvalidArgument { .. }), "{e}");
        }
    }
}
