//! GP posteriors generic over the scalar: the full GP and FITC (conformance README
//! §5.1, §5.3) and the sparse variational GP's (its explicit, whitened q(u)). Used once per fit in f64 (cached by the models) and with dual numbers
//! for derivatives with respect to hyper-parameters, training data or inducing inputs.

use super::kernel::se_ard_cross;
use super::moment_matching::{GpSummary, VarianceTerm};
use crate::error::{Error, Result};
use crate::linalg::{GenericCholesky, cholesky_generic};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};

/// pilco-matlab's ridge on K_mm for FITC (absolute), and the SVGP's default (relative
/// to each output's signal variance σ_f²).
pub const FITC_RIDGE: f64 = 1e-6;

/// A posterior summary plus the largest jitter its factorisations needed.
pub struct Posterior<T: Scalar> {
    /// What moment matching needs.
    pub summary: GpSummary<T>,
    /// Largest diagonal jitter added to any factorised matrix (0 when none).
    pub jitter: f64,
}

pub(crate) fn check_shapes<T: Scalar>(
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

/// FITC with inducing inputs `induce[a]` (n_p×D) for output a and pilco-matlab's
/// ridge on K_mm ([`FITC_RIDGE`]); see [`fitc_posterior_with_ridge`].
pub fn fitc_posterior<T: Scalar>(
    inputs: &DMatrix<T>,
    targets: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    induce: &[DMatrix<T>],
) -> Result<Posterior<T>> {
    fitc_posterior_with_ridge(inputs, targets, log_hyp, induce, FITC_RIDGE)
}

/// FITC with inducing inputs `induce[a]` (n_p×D) for output a:
/// K_mm = k(Z, Z) + ridge·I, Γ = diag(σ_f² − diag(K_nm K_mm⁻¹ K_mn)) + σ_n² I,
/// B = K_mm + K_mn Γ⁻¹ K_nm, β_a = B⁻¹ K_mn Γ⁻¹ y_a and W_a = K_mm⁻¹ − B⁻¹.
///
/// B is never formed (that squares the conditioning of K_mm). As pilco-matlab's
/// `gp1d`, everything goes through L = chol(K_mm): V = L⁻¹K_mn, g_j = (Γ_j/σ_n²)^½,
/// Ṽ = V diag(g)⁻¹ and A = chol(σ_n² I + ṼṼᵀ), so that σ_n² B = (LA)(LA)ᵀ:
/// β = L⁻ᵀ (AAᵀ)⁻¹ Ṽ (y ⊘ g) and B⁻¹ = σ_n² (LA)⁻ᵀ(LA)⁻¹.
pub fn fitc_posterior_with_ridge<T: Scalar>(
    inputs: &DMatrix<T>,
    targets: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    induce: &[DMatrix<T>],
    ridge: f64,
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
        let cmm = inducing_factor(z, log_hyp, a, ridge)?;
        let kmn = se_ard_cross(z, inputs, log_hyp.column(a));
        let sf2 = (log_hyp[(d, a)] * T::cst(2.0)).exp();
        let sn2 = (log_hyp[(d + 1, a)] * T::cst(2.0)).exp();
        jitter = jitter.max(cmm.jitter);
        let l = cmm.factor.l();
        let singular = |what: &str| {
            Error::invalid(
                format!("FITC factor of output {a}"),
                format!("{what} has a zero on its diagonal"),
            )
        };
        let v = l
            .solve_lower_triangular(&kmn)
            .ok_or_else(|| singular("chol(K_mm)"))?;
        // g_j² = Γ_j / σ_n² = 1 + (σ_f² − ‖v_j‖²)/σ_n², positive in exact arithmetic
        // (the Nyström diagonal never exceeds σ_f²).
        let mut g = DVector::zeros(n);
        for j in 0..n {
            let g2 = T::one() + (sf2 - v.column(j).norm_squared()) / sn2;
            if g2.re().is_nan() || g2.re() <= 0.0 {
                return Err(Error::invalid(
                    format!("FITC noise of output {a}"),
                    format!(
                        "Γ_{j}/σ_n² = {} is not positive (the inducing inputs reproduce \
                         training point {j} better than its own prior variance)",
                        g2.re()
                    ),
                ));
            }
            g[j] = g2.sqrt();
        }
        let vt = DMatrix::from_fn(np, n, |i, j| v[(i, j)] / g[j]);
        let mut am = &vt * vt.transpose();
        for i in 0..np {
            am[(i, i)] += sn2;
        }
        let ca = cholesky_generic(&format!("FITC σ_n²I + ṼṼᵀ of output {a}"), am)?;
        jitter = jitter.max(ca.jitter);
        let yg = DVector::from_fn(n, |j, _| targets[(j, a)] / g[j]);
        let r = ca.solve_vec(&(&vt * yg));
        beta.push(
            l.transpose()
                .solve_upper_triangular(&r)
                .ok_or_else(|| singular("chol(K_mm)"))?,
        );
        let at = &l * ca.factor.l();
        let iat = at
            .solve_lower_triangular(&DMatrix::identity(np, np))
            .ok_or_else(|| singular("chol(K_mm)·chol(σ_n²I + ṼṼᵀ)"))?;
        let ib = iat.transpose() * &iat * sn2;
        w.push(cmm.inverse() - ib);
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
                VarianceTerm::Weights(w) => VarianceTerm::Weights(w.iter().map(c).collect()),
            },
        }
    }
}

/// The Cholesky factor of K_mm = k_a(Z, Z) + ridge·I for inducing inputs `z` (M×D)
/// and output a (FITC's absolute ridge, as pilco-matlab's); a negative or non-finite
/// ridge is a typed error.
pub(crate) fn inducing_factor<T: Scalar>(
    z: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    a: usize,
    ridge: f64,
) -> Result<GenericCholesky<T>> {
    check_ridge(ridge)?;
    factor_with_ridge(z, log_hyp, a, T::cst(ridge))
}

/// The Cholesky factor of the SVGP's K_mm = k_a(Z, Z) + r·σ_f,a²·I: the ridge r is
/// relative to the output's signal variance, so that cond(K_mm) ≤ 1 + M/r whatever
/// σ_f² is. An absolute ridge does not bound it: meta-RL seed 7's latent-task
/// training reached an output with length-scales of 35–300 input standard deviations
/// and σ_f² = 70, where K_mm with 1e-6·I had condition number 1e11 and the rounding
/// of Ψ₂ (1e-16 of its 4.8e8), amplified by K_mm⁻¹, gave G = L⁻¹Ψ₂L⁻ᵀ an eigenvalue
/// of −3e-3, below −σ² (1.4e-3): σ²I + G could not be factorised there.
pub(crate) fn svgp_inducing_factor<T: Scalar>(
    z: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    a: usize,
    ridge: f64,
) -> Result<GenericCholesky<T>> {
    check_ridge(ridge)?;
    let log_sf = *log_hyp.get((z.ncols(), a)).ok_or_else(|| {
        Error::dims(
            format!("SVGP log hyper-parameters of output {a} (rows = D + 2)"),
            z.ncols() + 2,
            log_hyp.nrows(),
        )
    })?;
    let sf2 = (log_sf * T::cst(2.0)).exp();
    factor_with_ridge(z, log_hyp, a, sf2 * T::cst(ridge))
}

fn check_ridge(ridge: f64) -> Result<()> {
    if !(ridge >= 0.0 && ridge.is_finite()) {
        return Err(Error::invalid(
            "inducing ridge on K_mm",
            format!("must be finite and non-negative, got {ridge}"),
        ));
    }
    Ok(())
}

fn factor_with_ridge<T: Scalar>(
    z: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    a: usize,
    ridge: T,
) -> Result<GenericCholesky<T>> {
    let mut kmm = se_ard_cross(z, z, log_hyp.column(a));
    for i in 0..z.nrows() {
        kmm[(i, i)] += ridge;
    }
    cholesky_generic(&format!("inducing K_mm of output {a}"), kmm)
}

/// The sparse variational GP with inducing inputs `induce` (M×D, shared), the ridge
/// r on K_mm = k(Z, Z) + rσ_f²I = LLᵀ (relative to each output's signal variance),
/// and q(u_a) in the whitened form u_a = L v_a,
/// q(v_a) = N(m_a, S_a), S_a = R_a R_aᵀ (`v_mean` M×E, column a = m_a; `v_sqrt[a]` =
/// R_a, of which only the lower triangle is read): β_a = L⁻ᵀ m_a and
/// W_a = L⁻ᵀ(I − S_a)L⁻¹, so that the prediction at x is k(x)ᵀβ_a with latent
/// variance σ_f² − k(x)ᵀ W_a k(x) (Hensman et al. 2013, whitened as Hensman et al.
/// 2015).
///
/// W_a is formed by two triangular solves around I − S_a, never as
/// K_mm⁻¹ − K_mm⁻¹ S K_mm⁻¹: the latter subtracts two matrices of size 1/λ_min(K_mm)
/// whose difference is of size 1/σ_n², which with the inducing inputs at the data
/// lost up to all digits of the variance.
pub fn svgp_posterior<T: Scalar>(
    log_hyp: &DMatrix<T>,
    induce: &DMatrix<T>,
    v_mean: &DMatrix<T>,
    v_sqrt: &[DMatrix<T>],
    ridge: f64,
) -> Result<Posterior<T>> {
    let e = log_hyp.ncols();
    check_variational(log_hyp, induce, v_mean, v_sqrt)?;
    let m = induce.nrows();
    let mut beta = Vec::with_capacity(e);
    let mut w = Vec::with_capacity(e);
    let mut jitter = 0.0f64;
    let singular = || Error::invalid("SVGP posterior", "chol(K_mm) has a zero on its diagonal");
    for (a, r) in v_sqrt.iter().enumerate() {
        let chol = svgp_inducing_factor(induce, log_hyp, a, ridge)?;
        jitter = jitter.max(chol.jitter);
        let lt = chol.factor.l().transpose();
        beta.push(
            lt.solve_upper_triangular(&v_mean.column(a).into_owned())
                .ok_or_else(singular)?,
        );
        let r = r.lower_triangle();
        let mut mid = -(&r * r.transpose());
        for i in 0..m {
            mid[(i, i)] += T::one();
        }
        // L⁻ᵀ (I − S) L⁻¹ = (L⁻ᵀ (L⁻ᵀ (I − S))ᵀ)ᵀ, symmetrised.
        let half = lt.solve_upper_triangular(&mid).ok_or_else(singular)?;
        let full = lt
            .solve_upper_triangular(&half.transpose())
            .ok_or_else(singular)?;
        w.push(DMatrix::from_fn(m, m, |i, j| {
            (full[(i, j)] + full[(j, i)]) * T::cst(0.5)
        }));
    }
    Ok(Posterior {
        summary: GpSummary {
            centres: vec![induce.clone(); e],
            beta,
            log_hyp: log_hyp.clone(),
            variance: VarianceTerm::Model(w),
        },
        jitter,
    })
}

/// Shapes and values of a variational posterior: log_hyp (D+2)×E, the means M×E and
/// E lower-triangular M×M factors with non-zero diagonals.
pub(crate) fn check_variational<T: Scalar>(
    log_hyp: &DMatrix<T>,
    induce: &DMatrix<T>,
    v_mean: &DMatrix<T>,
    v_sqrt: &[DMatrix<T>],
) -> Result<()> {
    let (m, d) = induce.shape();
    let e = log_hyp.ncols();
    if log_hyp.nrows() != d + 2 {
        return Err(Error::dims(
            "SVGP log hyper-parameters (rows = D + 2)",
            d + 2,
            log_hyp.nrows(),
        ));
    }
    if m == 0 {
        return Err(Error::invalid(
            "SVGP inducing inputs",
            "a sparse variational GP needs at least one inducing input",
        ));
    }
    if v_mean.shape() != (m, e) {
        return Err(Error::dims(
            "SVGP q(v) means (M×E entries)",
            m * e,
            v_mean.len(),
        ));
    }
    if v_sqrt.len() != e {
        return Err(Error::dims(
            "SVGP q(v) factors (one per output)",
            e,
            v_sqrt.len(),
        ));
    }
    for (a, r) in v_sqrt.iter().enumerate() {
        if r.shape() != (m, m) {
            return Err(Error::dims(
                format!("SVGP q(v) factor of output {a} (M×M entries)"),
                m * m,
                r.len(),
            ));
        }
        if let Some(i) = (0..m)
            .find(|&i| r[(i, i)].re().abs().partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater))
        {
            return Err(Error::invalid(
                format!("SVGP q(v) factor of output {a}"),
                format!(
                    "diagonal entry {i} is {} (S_a = R_a R_aᵀ must be positive definite)",
                    r[(i, i)].re()
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    fn rel(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
        (a - b).amax() / b.amax().max(f64::MIN_POSITIVE)
    }

    /// With the inducing inputs at the training inputs and no ridge, the Nyström
    /// approximation is exact (Γ = σ_n²I) and FITC is the full GP:
    /// β = (K + σ_n²I)⁻¹y and W = K⁻¹ − (K + KK/σ_n²)⁻¹ = (K + σ_n²I)⁻¹.
    #[test]
    fn fitc_at_the_training_inputs_without_ridge_is_the_full_gp() {
        let mut worst = 0.0f64;
        for seed in 0..40 {
            let mut rng = StdRng::seed_from_u64(seed);
            let (d, e, n) = (
                rng.random_range(2..6),
                rng.random_range(1..4),
                rng.random_range(3..20),
            );
            let x = DMatrix::from_fn(n, d, |_, _| rng.random_range(-3.0..3.0));
            let y = DMatrix::from_fn(n, e, |_, _| rng.random_range(-1.0..1.0));
            let hyp = DMatrix::from_fn(d + 2, e, |r, _| {
                if r < d {
                    rng.random_range(-0.7..0.0)
                } else if r == d {
                    rng.random_range(-0.5..0.5)
                } else {
                    rng.random_range(-3.0..-1.5)
                }
            });
            let full = full_posterior(&x, &y, &hyp).unwrap().summary;
            let fitc = fitc_posterior_with_ridge(&x, &y, &hyp, &vec![x.clone(); e], 0.0)
                .unwrap()
                .summary;
            let (VarianceTerm::Model(wf), VarianceTerm::Model(ws)) =
                (&full.variance, &fitc.variance)
            else {
                panic!("both carry a variance term");
            };
            for a in 0..e {
                let b = DMatrix::from_column_slice(n, 1, fitc.beta[a].as_slice());
                let bf = DMatrix::from_column_slice(n, 1, full.beta[a].as_slice());
                worst = worst.max(rel(&b, &bf)).max(rel(&ws[a], &wf[a]));
            }
        }
        assert!(worst < 1e-9, "worst relative difference {worst:.3e}");
    }

    #[test]
    fn a_bad_ridge_is_a_typed_error() {
        let x = DMatrix::from_fn(4, 1, |i, _| i as f64);
        let hyp = DMatrix::from_element(3, 1, 0.0);
        for ridge in [-1.0, f64::NAN, f64::INFINITY] {
            let r = fitc_posterior_with_ridge(&x, &x, &hyp, std::slice::from_ref(&x), ridge);
            assert!(matches!(r, Err(Error::InvalidArgument { .. })));
        }
    }
}
