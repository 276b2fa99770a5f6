//! GP posteriors generic over the scalar: the full GP and FITC (conformance README
//! §5.1, §5.3). Used once per fit in f64 (cached by the models) and with dual numbers
//! for derivatives with respect to hyper-parameters, training data or inducing inputs.

use super::kernel::se_ard_cross;
use super::moment_matching::{GpSummary, VarianceTerm};
use crate::error::{Error, Result};
use crate::linalg::cholesky_generic;
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};

/// pilco-matlab's ridge on K_mm for FITC.
pub const FITC_RIDGE: f64 = 1e-6;

/// A posterior summary plus the largest jitter its factorisations needed.
pub struct Posterior<T: Scalar> {
    /// What moment matching needs.
    pub summary: GpSummary<T>,
    /// Largest diagonal jitter added to any factorised matrix (0 when none).
    pub jitter: f64,
}

fn check_shapes<T: Scalar>(
    inputs: &DMatrix<T>,
    targets: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
) -> Result<()> {
    let (n, d) = inputs.shape();
    if targets.nrows() != n {
        return Err(Error::dims(
            "GP targets (rows = training points)",
            n,
            targets.nrows(),
        ));
    }
    if log_hyp.nrows() != d + 2 {
        return Err(Error::dims(
            "GP log hyper-parameters (rows = D + 2)",
            d + 2,
            log_hyp.nrows(),
        ));
    }
    if log_hyp.ncols() != targets.ncols() {
        return Err(Error::dims(
            "GP log hyper-parameters (columns = outputs)",
            targets.ncols(),
            log_hyp.ncols(),
        ));
    }
    Ok(())
}

/// Cholesky factor of K_a + σ_n,a² I on the training inputs.
pub(crate) fn noisy_gram_factor<T: Scalar>(
    inputs: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    a: usize,
) -> Result<crate::linalg::GenericCholesky<T>> {
    let (n, d) = inputs.shape();
    let mut k = se_ard_cross(inputs, inputs, log_hyp.column(a));
    let sn2 = (log_hyp[(d + 1, a)] * T::cst(2.0)).exp();
    for i in 0..n {
        k[(i, i)] += sn2;
    }
    cholesky_generic(&format!("GP kernel matrix of output {a}"), k)
}

/// The full GP: β_a = (K_a + σ_n²I)⁻¹ y_a and W_a = (K_a + σ_n²I)⁻¹.
pub fn full_posterior<T: Scalar>(
    inputs: &DMatrix<T>,
    targets: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
) -> Result<Posterior<T>> {
    check_shapes(inputs, targets, log_hyp)?;
    let e = targets.ncols();
    let mut beta = Vec::with_capacity(e);
    let mut w = Vec::with_capacity(e);
    let mut jitter = 0.0f64;
    for a in 0..e {
        let chol = noisy_gram_factor(inputs, log_hyp, a)?;
        jitter = jitter.max(chol.jitter);
        beta.push(chol.solve_vec(&targets.column(a).into_owned()));
        w.push(chol.inverse());
    }
    Ok(Posterior {
        summary: GpSummary {
            centres: vec![inputs.clone(); e],
            beta,
            log_hyp: log_hyp.clone(),
            variance: VarianceTerm::Model(w),
        },
        jitter,
    })
}

/// FITC with inducing inputs `induce[a]` (n_p×D) for output a:
/// K_mm = k(Z, Z) + 1e-6 I, Γ = diag(σ_f² − diag(K_nm K_mm⁻¹ K_mn)) + σ_n² I,
/// B = K_mm + K_mn Γ⁻¹ K_nm, β_a = B⁻¹ K_mn Γ⁻¹ y_a and W_a = K_mm⁻¹ − B⁻¹.
pub fn fitc_posterior<T: Scalar>(
    inputs: &DMatrix<T>,
    targets: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    induce: &[DMatrix<T>],
) -> Result<Posterior<T>> {
    check_shapes(inputs, targets, log_hyp)?;
    let (n, d) = inputs.shape();
    let e = targets.ncols();
    if induce.len() != e {
        return Err(Error::dims(
            "FITC inducing sets (one per output)",
            e,
            induce.len(),
        ));
    }
    let mut beta = Vec::with_capacity(e);
    let mut w = Vec::with_capacity(e);
    let mut jitter = 0.0f64;
    for a in 0..e {
        let z = &induce[a];
        if z.ncols() != d {
            return Err(Error::dims(
                "FITC inducing inputs (columns = D)",
                d,
                z.ncols(),
            ));
        }
        let np = z.nrows();
        let mut kmm = se_ard_cross(z, z, log_hyp.column(a));
        for i in 0..np {
            kmm[(i, i)] += T::cst(FITC_RIDGE);
        }
        let kmn = se_ard_cross(z, inputs, log_hyp.column(a));
        let sf2 = (log_hyp[(d, a)] * T::cst(2.0)).exp();
        let sn2 = (log_hyp[(d + 1, a)] * T::cst(2.0)).exp();
        let cmm = cholesky_generic(&format!("FITC K_mm of output {a}"), kmm.clone())?;
        jitter = jitter.max(cmm.jitter);
        let kinv_kmn = cmm.solve(&kmn);
        let gamma = DVector::from_fn(n, |j, _| {
            let q = kmn.column(j).dot(&kinv_kmn.column(j));
            sf2 - q + sn2
        });
        let kmn_g = DMatrix::from_fn(np, n, |i, j| kmn[(i, j)] / gamma[j]);
        let b = &kmm + &kmn_g * kmn.transpose();
        let cb = cholesky_generic(&format!("FITC B of output {a}"), b)?;
        jitter = jitter.max(cb.jitter);
        let rhs = &kmn_g * targets.column(a);
        beta.push(cb.solve_vec(&rhs));
        w.push(cmm.inverse() - cb.inverse());
    }
    Ok(Posterior {
        summary: GpSummary {
            centres: induce.to_vec(),
            beta,
            log_hyp: log_hyp.clone(),
            variance: VarianceTerm::Model(w),
        },
        jitter,
    })
}

/// Posterior weights of the mean-only GP (β_a = (K_a + σ_n²I)⁻¹ y_a, no variance).
pub fn mean_posterior<T: Scalar>(
    inputs: &DMatrix<T>,
    targets: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    jitter_diag: f64,
) -> Result<GpSummary<T>> {
    check_shapes(inputs, targets, log_hyp)?;
    let mut beta = Vec::with_capacity(targets.ncols());
    for a in 0..targets.ncols() {
        let chol = noisy_gram_factor(inputs, log_hyp, a)?;
        beta.push(chol.solve_vec(&targets.column(a).into_owned()));
    }
    Ok(GpSummary {
        centres: vec![inputs.clone(); targets.ncols()],
        beta,
        log_hyp: log_hyp.clone(),
        variance: VarianceTerm::MeanOnly(jitter_diag),
    })
}

impl GpSummary<f64> {
    /// The same summary with every number a constant of scalar type `T`.
    pub fn cast<T: Scalar>(&self) -> GpSummary<T> {
        let c = |m: &DMatrix<f64>| m.map(T::cst);
        GpSummary {
            centres: self.centres.iter().map(c).collect(),
            beta: self.beta.iter().map(|b| b.map(T::cst)).collect(),
            log_hyp: c(&self.log_hyp),
            variance: match &self.variance {
                VarianceTerm::Model(w) => VarianceTerm::Model(w.iter().map(c).collect()),
                VarianceTerm::MeanOnly(j) => VarianceTerm::MeanOnly(*j),
            },
        }
    }
}
