//! Training Bayesian linear regression: the conjugate weight posterior and evidence
//! maximisation of the hyper-parameters.
//!
//! Per output a, with design matrix Φ (n×F), prior w_a ~ N(0, σ²_p,a I) and noise
//! σ²_n,a (β_a = 1/σ²_n,a):
//!
//! * posterior A_a = β_aΦᵀΦ + I/σ²_p,a, Σ_a = A_a⁻¹, μ_a = β_aΣ_aΦᵀy_a;
//! * log evidence L_a = −n/2 log 2π − n log σ_n,a − F log σ_p,a − ½ log|A_a|
//!   − ½(β_a‖r_a‖² + ‖μ_a‖²/σ²_p,a), r_a = y_a − Φμ_a.
//!
//! The hyper-parameters θ = [log ℓ (D, shared by the outputs' features; none for
//! linear features); log σ_p (E); log σ_n (E)] maximise Σ_a L_a with the crate's
//! L-BFGS. The gradient is the hand-derived adjoint (a test checks it against dual
//! numbers through [`log_evidence_generic`]):
//!
//! * ∂L/∂Φ = Σ_a β_a(r_a μ_aᵀ − ΦΣ_a), chained to log ℓ by
//!   the feature map's design adjoint (`Features::design_adjoint`);
//! * ∂L_a/∂log σ_p,a = ‖μ_a‖²/σ²_p,a − F + tr(Σ_a)/σ²_p,a;
//! * ∂L_a/∂log σ_n,a = β_a‖r_a‖² − n + F − tr(Σ_a)/σ²_p,a.

use super::blr::Blr;
use super::features::Features;
use crate::error::{Error, Result};
use crate::linalg::{JitteredCholesky, check_finite, cholesky_generic};
use crate::optim::{MinimizeOptions, Minimum, Objective, minimize};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Settings of [`Blr::fit`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlrFitOptions {
    /// The L-BFGS settings (default: 200 iterations, gradient tolerance 1e-5).
    pub minimize: MinimizeOptions,
    /// Train the feature length-scales (default true); false keeps the features as
    /// given and trains the prior and noise variances only.
    pub train_lengthscales: bool,
}

impl Default for BlrFitOptions {
    fn default() -> Self {
        BlrFitOptions {
            minimize: MinimizeOptions {
                max_iterations: 200,
                tolerance_grad: 1e-5,
                ..MinimizeOptions::default()
            },
            train_lengthscales: true,
        }
    }
}

/// What [`Blr::fit`] did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlrFitReport {
    /// The optimiser's outcome (x = the trained θ, value = −Σ_a L_a).
    pub minimum: Minimum,
    /// Σ_a L_a at the trained hyper-parameters.
    pub log_evidence: f64,
}

/// The log hyper-parameters of a BLR fit: log ℓ (D, empty for linear features), log
/// σ_p and log σ_n per output.
#[derive(Debug, Clone, PartialEq)]
struct Hyper<'a, T> {
    log_ell: &'a [T],
    log_sp: &'a [T],
    log_sn: &'a [T],
}

fn split<'a, T>(theta: &'a [T], ell: usize, e: usize) -> Result<Hyper<'a, T>> {
    if theta.len() != ell + 2 * e {
        return Err(Error::dims(
            "BLR hyper-parameters (log ℓ, log σ_p, log σ_n)",
            ell + 2 * e,
            theta.len(),
        ));
    }
    Ok(Hyper {
        log_ell: &theta[..ell],
        log_sp: &theta[ell..ell + e],
        log_sn: &theta[ell + e..],
    })
}

fn check_data(features: &Features, inputs: &DMatrix<f64>, targets: &DMatrix<f64>) -> Result<()> {
    let (n, d) = inputs.shape();
    if n == 0 {
        return Err(Error::invalid("BLR training inputs", "no training points"));
    }
    if d != features.input_dim() {
        return Err(Error::dims(
            "BLR training inputs (columns = feature input dimension)",
            features.input_dim(),
            d,
        ));
    }
    if targets.nrows() != n {
        return Err(Error::dims(
            "BLR training targets (rows = training points)",
            n,
            targets.nrows(),
        ));
    }
    if targets.ncols() == 0 {
        return Err(Error::invalid("BLR training targets", "no outputs"));
    }
    check_finite("BLR training inputs", inputs.as_slice())?;
    check_finite("BLR training targets", targets.as_slice())
}

/// Σ_a L_a over any scalar, written from the formulas of the [module docs](self) with
/// a generic Cholesky: the reference the hand-derived gradient is tested against.
pub fn log_evidence_generic<T: Scalar>(
    features: &Features,
    inputs: &DMatrix<f64>,
    targets: &DMatrix<f64>,
    theta: &[T],
) -> Result<T> {
    check_data(features, inputs, targets)?;
    let ell = own_ell(features);
    let h = split(theta, ell, targets.ncols())?;
    let phi = features.design(h.log_ell, inputs);
    let (n, f) = phi.shape();
    let gram = phi.tr_mul(&phi);
    let mut total = T::zero();
    for a in 0..targets.ncols() {
        let y = targets.column(a).map(T::cst);
        let sp2 = (h.log_sp[a] * T::cst(2.0)).exp();
        let beta = (h.log_sn[a] * T::cst(-2.0)).exp();
        let mut prec = &gram * beta;
        for i in 0..f {
            prec[(i, i)] += T::one() / sp2;
        }
        let chol = cholesky_generic("BLR posterior precision", prec)?;
        let mu = chol.solve_vec(&(phi.tr_mul(&y) * beta));
        let r = &y - &phi * &mu;
        total += T::cst(-0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln())
            - h.log_sn[a] * T::cst(n as f64)
            - h.log_sp[a] * T::cst(f as f64)
            - chol.log_det() * T::cst(0.5)
            - (r.dot(&r) * beta + mu.dot(&mu) / sp2) * T::cst(0.5);
    }
    Ok(total)
}

fn own_ell(features: &Features) -> usize {
    features.log_lengthscales().map_or(0, |l| l.len())
}

/// The conjugate posterior of every output at θ, and Σ_a L_a with its gradient.
struct Evidence {
    value: f64,
    gradient: Vec<f64>,
    weight_mean: DMatrix<f64>,
    weight_cov: Vec<DMatrix<f64>>,
    noise_var: DVector<f64>,
}

fn evidence(
    features: &Features,
    inputs: &DMatrix<f64>,
    targets: &DMatrix<f64>,
    theta: &[f64],
    train_lengthscales: bool,
) -> Result<Evidence> {
    let e = targets.ncols();
    let ell = own_ell(features);
    let h = split(theta, ell, e)?;
    check_finite("BLR hyper-parameters", theta)?;
    let features = features.with_log_lengthscales(h.log_ell)?;
    let phi: DMatrix<f64> = features.design(h.log_ell, inputs);
    let (n, f) = phi.shape();
    let gram = phi.tr_mul(&phi);
    let mut value = 0.0;
    let mut gradient = vec![0.0; theta.len()];
    let mut weight_mean = DMatrix::zeros(f, e);
    let mut weight_cov = Vec::with_capacity(e);
    // ∂L/∂Φ = R·diag(β)·Mᵀ − Φ·Σ_a β_aΣ_a, gathered over the outputs.
    let mut residual_beta = DMatrix::zeros(n, e);
    let mut sigma_beta = DMatrix::zeros(f, f);
    for a in 0..e {
        let y = targets.column(a).into_owned();
        let sp2 = (2.0 * h.log_sp[a]).exp();
        let beta = (-2.0 * h.log_sn[a]).exp();
        let mut prec = &gram * beta;
        for i in 0..f {
            prec[(i, i)] += 1.0 / sp2;
        }
        let chol = JitteredCholesky::factor("BLR posterior precision", &prec)?;
        let sigma = chol.inverse();
        let mu = &sigma * (phi.tr_mul(&y) * beta);
        let r = &y - &phi * &mu;
        let (rr, mm, tr) = (r.norm_squared(), mu.norm_squared(), sigma.trace());
        value += -0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln()
            - n as f64 * h.log_sn[a]
            - f as f64 * h.log_sp[a]
            - 0.5 * chol.log_det()
            - 0.5 * (beta * rr + mm / sp2);
        gradient[ell + a] = mm / sp2 - f as f64 + tr / sp2;
        gradient[ell + e + a] = beta * rr - n as f64 + f as f64 - tr / sp2;
        if ell > 0 && train_lengthscales {
            residual_beta.set_column(a, &(&r * beta));
            sigma_beta += &sigma * beta;
        }
        weight_mean.set_column(a, &mu);
        weight_cov.push(sigma);
    }
    if ell > 0 && train_lengthscales {
        let g_phi = &residual_beta * weight_mean.transpose() - &phi * &sigma_beta;
        let g = features.design_adjoint(inputs, &g_phi);
        gradient[..ell].copy_from_slice(&g);
    }
    let noise_var = DVector::from_fn(e, |a, _| (2.0 * h.log_sn[a]).exp());
    Ok(Evidence {
        value,
        gradient,
        weight_mean,
        weight_cov,
        noise_var,
    })
}

struct NegEvidence<'a> {
    features: &'a Features,
    inputs: &'a DMatrix<f64>,
    targets: &'a DMatrix<f64>,
    train_lengthscales: bool,
}

impl Objective for NegEvidence<'_> {
    fn value_and_gradient(&self, theta: &[f64]) -> Result<(f64, Vec<f64>)> {
        let ev = evidence(
            self.features,
            self.inputs,
            self.targets,
            theta,
            self.train_lengthscales,
        )?;
        Ok((-ev.value, ev.gradient.iter().map(|g| -g).collect()))
    }
}

/// Σ_a L_a and its hand-derived gradient at θ (see the [module docs](self)).
pub fn log_evidence_and_gradient(
    features: &Features,
    inputs: &DMatrix<f64>,
    targets: &DMatrix<f64>,
    theta: &[f64],
) -> Result<(f64, Vec<f64>)> {
    check_data(features, inputs, targets)?;
    let ev = evidence(features, inputs, targets, theta, true)?;
    Ok((ev.value, ev.gradient))
}

impl Blr {
    /// The conjugate posterior for `inputs` (n×D) and `targets` (n×E) at fixed
    /// hyper-parameters: the features as given, prior std exp(`log_sp[a]`) and noise
    /// std exp(`log_sn[a]`) per output.
    pub fn posterior(
        features: Features,
        inputs: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        log_sp: &[f64],
        log_sn: &[f64],
    ) -> Result<Blr> {
        check_data(&features, inputs, targets)?;
        let mut theta: Vec<f64> = features
            .log_lengthscales()
            .map(|l| l.iter().copied().collect())
            .unwrap_or_default();
        theta.extend_from_slice(log_sp);
        theta.extend_from_slice(log_sn);
        let ev = evidence(&features, inputs, targets, &theta, false)?;
        Blr::new(features, ev.weight_mean, ev.weight_cov, ev.noise_var)
    }

    /// Fits a BLR to `inputs` (n×D) and `targets` (n×E) by evidence maximisation,
    /// starting from the features' own length-scales, prior std = std(y_a) and noise
    /// std = std(y_a)/10 (see [`blr_training`](crate::models::blr_training)).
    ///
    /// ```
    /// use nalgebra::{DMatrix, dvector};
    /// use propel::models::{Blr, BlrFitOptions, Features};
    /// use propel::node::Evaluate;
    /// use rand::SeedableRng;
    /// let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    /// let x = DMatrix::from_fn(80, 1, |i, _| i as f64 / 10.0 - 4.0);
    /// let y = x.map(f64::sin);
    /// let phi = Features::rff_sampled(60, dvector![0.0], &mut rng).unwrap();
    /// let (blr, report) = Blr::fit(phi, &x, &y, &BlrFitOptions::default()).unwrap();
    /// let p = blr.evaluate(&dvector![0.5]).unwrap();
    /// assert!((p.mean[0] - 0.5f64.sin()).abs() < 0.02, "{}", p.mean[0]);
    /// assert!(report.log_evidence > 100.0);
    /// ```
    pub fn fit(
        features: Features,
        inputs: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        options: &BlrFitOptions,
    ) -> Result<(Blr, BlrFitReport)> {
        check_data(&features, inputs, targets)?;
        let e = targets.ncols();
        let mut theta: Vec<f64> = features
            .log_lengthscales()
            .map(|l| l.iter().copied().collect())
            .unwrap_or_default();
        let ell = theta.len();
        let std: Vec<f64> = (0..e)
            .map(|a| {
                let y = targets.column(a);
                let v = y.variance();
                if v > 0.0 { v.sqrt() } else { 1.0 }
            })
            .collect();
        theta.extend(std.iter().map(|s| s.ln()));
        theta.extend(std.iter().map(|s| (s / 10.0).ln()));
        let objective = NegEvidence {
            features: &features,
            inputs,
            targets,
            train_lengthscales: options.train_lengthscales,
        };
        let minimum = minimize(&objective, theta, &options.minimize)?;
        let best = &minimum.x;
        let ev = evidence(&features, inputs, targets, best, false)?;
        let features = features.with_log_lengthscales(&best[..ell])?;
        let blr = Blr::new(features, ev.weight_mean, ev.weight_cov, ev.noise_var)?;
        Ok((
            blr,
            BlrFitReport {
                minimum,
                log_evidence: ev.value,
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::derivatives::{VectorFn, jacobian};
    use crate::node::Evaluate;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    struct Generic<'a> {
        features: &'a Features,
        x: &'a DMatrix<f64>,
        y: &'a DMatrix<f64>,
    }

    impl VectorFn for Generic<'_> {
        fn eval<T: Scalar>(&self, theta: &[T]) -> Result<Vec<T>> {
            Ok(vec![log_evidence_generic(
                self.features,
                self.x,
                self.y,
                theta,
            )?])
        }
    }

    fn problem(rng: &mut StdRng, n: usize, d: usize, e: usize) -> (DMatrix<f64>, DMatrix<f64>) {
        let x = DMatrix::from_fn(n, d, |_, _| rng.random_range(-2.0..2.0));
        let y = DMatrix::from_fn(n, e, |i, a| {
            (x.row(i).sum() * (a + 1) as f64 * 0.7).sin() + 0.05 * rng.random_range(-1.0..1.0)
        });
        (x, y)
    }

    /// The hand-derived value and gradient against the generic formula in dual numbers,
    /// for every feature kind, at random hyper-parameters.
    #[test]
    fn hand_gradient_matches_dual_numbers() {
        let mut rng = StdRng::seed_from_u64(11);
        for case in 0..12 {
            let (d, e) = (1 + case % 3, 1 + case % 2);
            let (x, y) = problem(&mut rng, 15 + case, d, e);
            let log_ell = DVector::from_fn(d, |_, _| rng.random_range(-0.5..0.5));
            let centres = DMatrix::from_fn(6, d, |_, _| rng.random_range(-2.0..2.0));
            let phi = match case % 3 {
                0 => Features::linear(d).expect("linear"),
                1 => Features::rbf(centres, log_ell).expect("rbf"),
                _ => Features::rff_sampled(8, log_ell, &mut rng).expect("rff"),
            };
            let ell = own_ell(&phi);
            let mut theta: Vec<f64> = phi
                .log_lengthscales()
                .map(|l| l.iter().copied().collect())
                .unwrap_or_default();
            theta.extend((0..2 * e).map(|k| {
                if k < e {
                    rng.random_range(-0.5..0.5)
                } else {
                    rng.random_range(-3.0..-1.0)
                }
            }));
            let (value, grad) = log_evidence_and_gradient(&phi, &x, &y, &theta).expect("hand");
            let generic = Generic {
                features: &phi,
                x: &x,
                y: &y,
            };
            let (v, jac) = jacobian(&generic, &theta).expect("dual");
            assert!(
                (value - v[0]).abs() <= 1e-10 * v[0].abs().max(1.0),
                "{case}: {value} vs {}",
                v[0]
            );
            let scale = jac.amax().max(1.0);
            for k in 0..theta.len() {
                let diff = (grad[k] - jac[(0, k)]).abs() / scale;
                assert!(
                    diff < 1e-9,
                    "case {case} (ℓ: {ell}) θ_{k}: hand {} dual {}",
                    grad[k],
                    jac[(0, k)]
                );
            }
        }
    }

    /// Evidence maximisation learns a sine from 200 noisy points with RFF and RBF
    /// features and gets the noise level right.
    #[test]
    fn a_fit_recovers_the_function_and_the_noise() {
        let mut rng = StdRng::seed_from_u64(5);
        let x = DMatrix::from_fn(200, 1, |_, _| rng.random_range(-3.0..3.0));
        let y = x.map(|v: f64| v.sin() + 0.1 * rng.sample::<f64, _>(rand_distr::StandardNormal));
        let centres = DMatrix::from_fn(20, 1, |i, _| -3.0 + 0.3 * i as f64);
        for phi in [
            Features::rff_sampled(50, DVector::from_element(1, 1.0), &mut rng).expect("rff"),
            Features::rbf(centres, DVector::from_element(1, -1.0)).expect("rbf"),
        ] {
            let (blr, report) = Blr::fit(phi, &x, &y, &BlrFitOptions::default()).expect("fit");
            let sn = blr.noise_var()[0].sqrt();
            assert!((sn - 0.1).abs() < 0.02, "noise std {sn}, {report:?}");
            for t in [-2.0, -0.5, 1.0, 2.5] {
                let p = blr.evaluate(&DVector::from_element(1, t)).expect("predict");
                assert!((p.mean[0] - f64::sin(t)).abs() < 0.05, "{t}: {}", p.mean[0]);
            }
        }
    }

    #[test]
    fn bad_data_gives_typed_errors_and_rank_deficiency_is_fine() {
        let phi = Features::linear(2).expect("linear");
        let x = DMatrix::from_fn(10, 2, |i, k| (i + k) as f64);
        let y = DMatrix::from_fn(10, 1, |i, _| i as f64);
        let options = BlrFitOptions::default();
        let mut nan = x.clone();
        nan[(3, 1)] = f64::NAN;
        assert!(matches!(
            Blr::fit(phi.clone(), &nan, &y, &options),
            Err(Error::NonFinite { .. })
        ));
        assert!(matches!(
            Blr::fit(
                phi.clone(),
                &DMatrix::zeros(0, 2),
                &DMatrix::zeros(0, 1),
                &options
            ),
            Err(Error::InvalidArgument { .. })
        ));
        assert!(matches!(
            Blr::fit(phi.clone(), &x, &DMatrix::zeros(9, 1), &options),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            Blr::fit(Features::linear(3).expect("linear"), &x, &y, &options),
            Err(Error::DimensionMismatch { .. })
        ));
        // The two input columns differ by a constant: Φ = [x, x + 1, 1] has rank 2.
        let (blr, _) =
            Blr::fit(phi, &x, &y, &options).expect("the prior keeps A positive definite");
        let p = blr
            .evaluate(&DVector::from_vec(vec![4.0, 5.0]))
            .expect("predict");
        assert!((p.mean[0] - 4.0).abs() < 0.05, "{}", p.mean[0]);
    }
}
