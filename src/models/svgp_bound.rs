//! The evidence lower bounds of the sparse variational GP with a Gaussian likelihood,
//! generic over the scalar (dual numbers give their gradients), and the q(u) that
//! maximises them, for exact training inputs or Gaussian ones ([`Inputs`]).
//!
//! For output a with targets y (n), inducing inputs Z (M×D), K = k(Z, Z) + rσ_f²I = LLᵀ
//! (the ridge r: [`FITC_RIDGE`](super::posterior::FITC_RIDGE) or 0 for the exact
//! identities) and noise σ², every
//! bound needs of the data only Ψ₁ᵀy, Ψ₂ and ψ₀, with
//! Ψ₁ = E k(X, Z) (n×M), Ψ₂ = Σ_i E k(Z, x_i)k(x_i, Z) (M×M), ψ₀ = Σ_i E k(x_i, x_i):
//! the kernel matrices themselves for exact inputs, and for x_i ~ N(μ_i, diag v_i) the
//! Ψ-statistics — the same Gaussian integrals as moment matching's q and Q
//! ([`se_expectations`](super::se_expectations)). With G = L⁻¹Ψ₂L⁻ᵀ, g = L⁻¹Ψ₁ᵀy:
//!
//! * the uncollapsed bound of Hensman, Fusi & Lawrence (2013) for any whitened
//!   q(u): u = Lv, q(v) = N(m, S), S = RRᵀ: Σ_i E[log N(y_i | f(x_i), σ²)] −
//!   KL(q(v) ‖ N(0, I)) = −½σ⁻²(yᵀy − 2gᵀm + mᵀGm + ψ₀ − tr G + tr(RᵀGR)) − … − KL
//!   ([`svgp_elbo`]);
//! * Titsias's (2009) collapsed bound, its maximum over q(u), with B = σ²I + G:
//!   −½[n log 2π + (n − M) log σ² + log|B| + σ⁻²(yᵀy − gᵀB⁻¹g) + σ⁻²(ψ₀ − tr G)]
//!   ([`collapsed_bound`]; for Gaussian inputs Titsias & Lawrence's 2010 bound),
//!   attained at m = B⁻¹g, S = σ²B⁻¹ ([`optimal_q`]; in u, L B⁻¹ g and σ² L B⁻¹ Lᵀ).
//!
//! The n×n matrix Ψ₁K⁻¹Ψ₁ᵀ + σ²I is never formed: its inverse and determinant go
//! through the M×M matrix B (Woodbury), so a bound costs O(nM²) (O(nM²D) with
//! Gaussian inputs). G is formed as VVᵀ + L⁻¹ΔL⁻ᵀ with V = L⁻¹Ψ₁ᵀ and
//! Δ = Ψ₂ − Ψ₁ᵀΨ₁ = Σ_i Cov[k(Z, x_i)] taken in closed form ([`se_excess`]), never as
//! L⁻¹Ψ₂L⁻ᵀ: with long length-scales K is of low numerical rank, and Ψ₂'s rounding
//! amplified by K⁻¹ made that G indefinite.
//!
//! ```
//! use nalgebra::DMatrix;
//! use propel::models::svgp_bound::{Inputs, collapsed_bound, optimal_q, svgp_elbo};
//! let x = DMatrix::from_fn(30, 1, |i, _| i as f64 / 5.0 - 3.0);
//! let y = x.map(f64::sin);
//! let hyp = DMatrix::from_column_slice(3, 1, &[0.0, 0.0, (0.1f64).ln()]);
//! let z = DMatrix::from_fn(6, 1, |i, _| i as f64 - 2.5);
//! use propel::models::posterior::FITC_RIDGE as R;
//! let (m, l) = optimal_q(Inputs::Points(&x), &y, &hyp, &z, R)?;
//! let best = collapsed_bound(Inputs::Points(&x), &y, &hyp, &z, R)?;
//! let at = svgp_elbo(Inputs::Points(&x), &y, &hyp, &z, &m, &l, R)?;
//! assert!((at - best).abs() < 1e-8 * best.abs());
//! // Any other q(u) is worse; so are uncertain inputs.
//! assert!(svgp_elbo(Inputs::Points(&x), &y, &hyp, &z, &m.map(|v| v + 0.1), &l, R)? < best);
//! let var = DMatrix::from_element(30, 1, 0.05);
//! let gaussian = Inputs::Gaussian { mean: &x, var: &var };
//! assert!(collapsed_bound(gaussian, &y, &hyp, &z, R)? < best);
//! # Ok::<(), propel::Error>(())
//! ```

use super::kernel::se_ard_cross;
use super::posterior::{check_shapes, check_variational, svgp_inducing_factor};
use super::se_expectations::{se_excess, se_first};
use crate::error::{Error, Result};
use crate::linalg::{GenericCholesky, cholesky_generic};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};

/// The training inputs of a bound.
#[derive(Debug, Clone, Copy)]
pub enum Inputs<'a, T: Scalar> {
    /// Exact points, one per row (n×D).
    Points(&'a DMatrix<T>),
    /// Gaussian inputs x_i ~ N(mean_i, diag(var_i)) (n×D each; a variance of 0 where a
    /// coordinate is known): the latent task inputs of a meta-learning model, whose
    /// bounds take the kernel's expectations under q(x) (the Ψ-statistics).
    Gaussian {
        /// The means, one per row.
        mean: &'a DMatrix<T>,
        /// The variances of the coordinates, one row per input.
        var: &'a DMatrix<T>,
    },
}

impl<'a, T: Scalar> Inputs<'a, T> {
    /// The means (the points themselves for exact inputs).
    pub fn mean(&self) -> &'a DMatrix<T> {
        match *self {
            Inputs::Points(x) => x,
            Inputs::Gaussian { mean, .. } => mean,
        }
    }
}

/// What every bound of output a needs of the data, with L = chol(K_mm):
/// G = L⁻¹Ψ₂L⁻ᵀ, g = L⁻¹Ψ₁ᵀy, ψ₀ = Σ_i E k(x_i, x_i) = nσ_f², yᵀy and σ² — for exact
/// inputs Ψ₁ = k(X, Z) and Ψ₂ = Ψ₁ᵀΨ₁, so G = AAᵀ and g = Ay with A = L⁻¹k(Z, X).
pub(crate) struct DataStats<T: Scalar> {
    pub(crate) l: GenericCholesky<T>,
    pub(crate) g: DMatrix<T>,
    pub(crate) gy: DVector<T>,
    pub(crate) psi0: T,
    pub(crate) yy: T,
    pub(crate) sn2: T,
    /// The number of data points n.
    pub(crate) n: usize,
}

impl<T: Scalar> DataStats<T> {
    /// The statistics from Ψ₁ᵀ (M×n), Δ = Ψ₂ − Ψ₁ᵀΨ₁ (the inputs' share of Ψ₂, a sum
    /// of covariances of kernel values) and y (and L = chol(K_mm)):
    /// G = VVᵀ + L⁻¹ΔL⁻ᵀ, V = L⁻¹Ψ₁ᵀ, g = Vy. VVᵀ is positive semi-definite by
    /// construction, as G = AAᵀ is for exact inputs, and the rounding of Δ, which
    /// K_mm⁻¹ amplifies, is of Δ's size, not Ψ₂'s: with length-scales much longer
    /// than the inputs' spread k(Z, Z) is of low numerical rank, and L⁻¹Ψ₂L⁻ᵀ
    /// formed from Ψ₂ itself loses definiteness (and the bound its digits).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn from_split(
        l: GenericCholesky<T>,
        psi1t: &DMatrix<T>,
        excess: &DMatrix<T>,
        y: &DVector<T>,
        psi0: T,
        yy: T,
        sn2: T,
    ) -> Result<Self> {
        let lf = l.factor.l_dirty();
        let solve = |b: &DMatrix<T>| T::solve_lower(lf, b).ok_or_else(|| singular("K_mm"));
        let v = solve(psi1t)?;
        let g = solve(&solve(excess)?.transpose())? + T::gram_rows(&v);
        let gy = &v * y;
        Ok(DataStats {
            l,
            g,
            gy,
            psi0,
            yy,
            sn2,
            n: psi1t.ncols(),
        })
    }

    /// Titsias's collapsed bound of this output.
    pub(crate) fn collapsed(&self, a: usize) -> Result<T> {
        let (n, m) = (self.n, self.g.nrows());
        let b = b_factor(self, a)?;
        // r = C⁻¹g with B = CCᵀ: yᵀ(AᵀA + σ²I)⁻¹y = σ⁻²(yᵀy − ‖r‖²).
        let r = b
            .factor
            .l_dirty()
            .solve_lower_triangular(&self.gy)
            .ok_or_else(|| singular("B"))?;
        let log_det = self.sn2.ln() * T::cst(n as f64 - m as f64) + b.log_det();
        let quad = (self.yy - r.norm_squared()) / self.sn2;
        let trace = (self.psi0 - self.g.trace()) / self.sn2;
        Ok(-(T::cst(n as f64 * LOG_2PI) + log_det + quad + trace) * T::cst(0.5))
    }

    /// The optimal whitened q(v) of this output: m = B⁻¹g and the factor of
    /// S = σ²B⁻¹ (eigenvalues σ²/(σ² + λ(G)), well conditioned whatever K_mm is).
    pub(crate) fn optimal_q(&self, a: usize) -> Result<(DVector<T>, DMatrix<T>)> {
        let m = self.g.nrows();
        let b = b_factor(self, a)?;
        let mean = b.solve_vec(&self.gy);
        let s = b.inverse() * self.sn2;
        let s = DMatrix::from_fn(m, m, |i, j| (s[(i, j)] + s[(j, i)]) * T::cst(0.5));
        let sqrt = cholesky_generic(&format!("SVGP optimal S of output {a}"), s)?
            .factor
            .l();
        Ok((mean, sqrt))
    }
}

fn data_stats<T: Scalar>(
    inputs: Inputs<'_, T>,
    targets: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    induce: &DMatrix<T>,
    a: usize,
    ridge: f64,
) -> Result<DataStats<T>> {
    let (n, d) = inputs.mean().shape();
    let m = induce.nrows();
    let l = svgp_inducing_factor(induce, log_hyp, a, ridge)?;
    let lf = l.factor.l_dirty();
    let y = targets.column(a).into_owned();
    let psi0 = (log_hyp[(d, a)] * T::cst(2.0)).exp() * T::cst(n as f64);
    let yy = y.norm_squared();
    let sn2 = (log_hyp[(d + 1, a)] * T::cst(2.0)).exp();
    let (g, gy) = match inputs {
        Inputs::Points(x) => {
            let kmn = se_ard_cross(induce, x, log_hyp.column(a));
            // nalgebra's solve and product for every scalar: at K_mm's condition
            // numbers of 1e12 (no ridge, inducing inputs at the data) faer's rounding
            // moved the full-GP identity of tests/properties.rs past its 1e-8.
            let am = lf
                .solve_lower_triangular(&kmn)
                .ok_or_else(|| singular("K_mm"))?;
            (&am * am.transpose(), &am * &y)
        }
        Inputs::Gaussian { mean, var } => {
            let log_ell: Vec<T> = (0..d).map(|k| log_hyp[(k, a)]).collect();
            let ell2: Vec<T> = log_ell.iter().map(|l| (*l * T::cst(2.0)).exp()).collect();
            let mut psi1t = DMatrix::zeros(m, n);
            let mut excess = DMatrix::zeros(m, m);
            for i in 0..n {
                let (mu, v) = (mean.row(i).transpose(), var.row(i).transpose());
                let s = DMatrix::from_diagonal(&v);
                let f = se_first(induce, &log_ell, log_hyp[(d, a)], &mu, &s)?;
                psi1t.set_column(i, &f.q);
                excess += se_excess(
                    induce,
                    0,
                    &ell2,
                    mu.as_slice(),
                    v.as_slice(),
                    f.q.as_slice(),
                )?;
            }
            return DataStats::from_split(l, &psi1t, &excess, &y, psi0, yy, sn2);
        }
    };
    Ok(DataStats {
        l,
        g,
        gy,
        psi0,
        yy,
        sn2,
        n,
    })
}

fn check_data<T: Scalar>(
    inputs: Inputs<'_, T>,
    targets: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    induce: &DMatrix<T>,
) -> Result<()> {
    let x = inputs.mean();
    check_shapes(x, targets, log_hyp)?;
    if let Inputs::Gaussian { var, .. } = inputs {
        if var.shape() != x.shape() {
            return Err(Error::dims(
                "SVGP input variances (n×D entries)",
                x.len(),
                var.len(),
            ));
        }
        if let Some(v) = var.iter().find(|v| v.re() < 0.0 || v.re().is_nan()) {
            return Err(Error::invalid(
                "SVGP input variances",
                format!("must be non-negative, got {}", v.re()),
            ));
        }
    }
    if induce.ncols() != x.ncols() {
        return Err(Error::dims(
            "SVGP inducing inputs (columns = D)",
            x.ncols(),
            induce.ncols(),
        ));
    }
    Ok(())
}

/// B = σ²I + G, factorised.
pub(crate) fn b_factor<T: Scalar>(t: &DataStats<T>, a: usize) -> Result<GenericCholesky<T>> {
    let mut b = t.g.clone();
    for i in 0..b.nrows() {
        b[(i, i)] += t.sn2;
    }
    cholesky_generic(&format!("SVGP σ²I + G of output {a}"), b)
}

/// The error of a triangular solve with the Cholesky factor of `what`.
fn singular(what: &str) -> Error {
    Error::invalid(
        "SVGP bound",
        format!("chol({what}) has a zero on its diagonal"),
    )
}

const LOG_2PI: f64 = 1.837_877_066_409_345_5;

/// Titsias's collapsed bound Σ_a [log N(y_a | 0, Q_a + σ_a²I) − ½σ_a⁻² tr(K_a − Q_a)]
/// (Q = K_nm K_mm⁻¹ K_mn): the largest [`svgp_elbo`] over q(u), and a lower bound of
/// the log marginal likelihood that FITC and the full GP maximise. For Gaussian
/// inputs it is Titsias & Lawrence's (2010) bound with the Ψ-statistics in place of
/// the kernel matrices (without the inputs' own KL term, which the caller adds for
/// the latent inputs it infers). `ridge` is the r of K_mm = k(Z, Z) + rσ_f²I.
pub fn collapsed_bound<T: Scalar>(
    inputs: Inputs<'_, T>,
    targets: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    induce: &DMatrix<T>,
    ridge: f64,
) -> Result<T> {
    check_data(inputs, targets, log_hyp, induce)?;
    let mut total = T::zero();
    for a in 0..targets.ncols() {
        total += data_stats(inputs, targets, log_hyp, induce, a, ridge)?.collapsed(a)?;
    }
    Ok(total)
}

/// The whitened q(v) (u = Lv) that maximises [`svgp_elbo`] for fixed
/// hyper-parameters, inducing inputs and ridge: means (M×E) and lower-triangular
/// factors of the covariances (one M×M per output), m_a = B⁻¹g and S_a = σ²B⁻¹.
pub fn optimal_q<T: Scalar>(
    inputs: Inputs<'_, T>,
    targets: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    induce: &DMatrix<T>,
    ridge: f64,
) -> Result<(DMatrix<T>, Vec<DMatrix<T>>)> {
    check_data(inputs, targets, log_hyp, induce)?;
    let (e, m) = (targets.ncols(), induce.nrows());
    let mut v_mean = DMatrix::zeros(m, e);
    let mut v_sqrt = Vec::with_capacity(e);
    for a in 0..e {
        let stats = data_stats(inputs, targets, log_hyp, induce, a, ridge)?;
        let (mean, sqrt) = stats.optimal_q(a)?;
        v_mean.set_column(a, &mean);
        v_sqrt.push(sqrt);
    }
    Ok((v_mean, v_sqrt))
}

/// The uncollapsed evidence lower bound Σ_a Σ_i E_q[log N(y_ia | f_a(x_i), σ_a²)] −
/// KL(q(v_a) ‖ N(0, I)) for the whitened q(v_a) = N(m_a, R_a R_aᵀ), u_a = L v_a
/// (`v_mean` column a, the lower triangle of `v_sqrt[a]`): the objective of
/// stochastic variational training, exact here over all n points (and over q(x) for
/// Gaussian inputs). `ridge` is the r of K_mm = k(Z, Z) + rσ_f²I = LLᵀ.
pub fn svgp_elbo<T: Scalar>(
    inputs: Inputs<'_, T>,
    targets: &DMatrix<T>,
    log_hyp: &DMatrix<T>,
    induce: &DMatrix<T>,
    v_mean: &DMatrix<T>,
    v_sqrt: &[DMatrix<T>],
    ridge: f64,
) -> Result<T> {
    check_data(inputs, targets, log_hyp, induce)?;
    check_variational(log_hyp, induce, v_mean, v_sqrt)?;
    let (n, m) = (inputs.mean().nrows(), induce.nrows());
    let mut total = T::zero();
    for (a, r) in v_sqrt.iter().enumerate() {
        let t = data_stats(inputs, targets, log_hyp, induce, a, ridge)?;
        let r = r.lower_triangle();
        let mv = v_mean.column(a).into_owned();
        // Σ_i E(y_i − E_q f_i)² = yᵀy − 2gᵀm + mᵀGm and
        // Σ_i Var_q f_i = ψ₀ − tr G + tr(Rᵀ G R).
        let resid = t.yy - t.gy.dot(&mv) * T::cst(2.0) + mv.dot(&(&t.g * &mv));
        let var = t.psi0 - t.g.trace() + (r.transpose() * &t.g * &r).trace();
        let expected =
            -(T::cst(n as f64 * LOG_2PI) + t.sn2.ln() * T::cst(n as f64) + (resid + var) / t.sn2)
                * T::cst(0.5);
        let mut log_det_s = T::zero();
        for i in 0..m {
            log_det_s += r[(i, i)].abs().ln();
        }
        let kl =
            (r.norm_squared() + mv.norm_squared() - T::cst(m as f64) - log_det_s * T::cst(2.0))
                * T::cst(0.5);
        total += expected - kl;
    }
    Ok(total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::posterior::FITC_RIDGE;
    use crate::models::training::neg_log_likelihood_generic;
    use num_dual::Dual64;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    fn data(
        rng: &mut StdRng,
        n: usize,
        d: usize,
        e: usize,
    ) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let x = DMatrix::from_fn(n, d, |_, _| rng.random_range(-2.0..2.0));
        let y = DMatrix::from_fn(n, e, |i, a| {
            (x[(i, 0)] * (1.0 + a as f64)).sin()
                + 0.3 * x[(i, d - 1)]
                + 0.05 * rng.random_range(-1.0..1.0)
        });
        let hyp = DMatrix::from_fn(d + 2, e, |k, _| match k {
            k if k < d => rng.random_range(-0.3..0.5),
            k if k == d => rng.random_range(-0.3..0.3),
            _ => rng.random_range(-2.5..-1.5),
        });
        (x, y, hyp)
    }

    /// With the training inputs as inducing inputs and no ridge on K_mm the collapsed
    /// bound is the exact log marginal likelihood, computed here by the full GP's own
    /// code (with the default ridge r the trace term ½σ⁻² r·tr(K(K + rI)⁻¹) would be a
    /// few 1e-5 relative at these noise levels).
    #[test]
    fn inducing_at_the_data_gives_the_marginal_likelihood() {
        let mut rng = StdRng::seed_from_u64(11);
        for case in 0..4 {
            let (x, y, hyp) = data(&mut rng, 12 + 3 * case, 2, 2);
            let bound = collapsed_bound(Inputs::Points(&x), &y, &hyp, &x, 0.0).expect("bound");
            let exact: f64 = (0..2)
                .map(|a| {
                    let theta: Vec<f64> = hyp.column(a).iter().copied().collect();
                    -neg_log_likelihood_generic(&x, &y.column(a).into_owned(), &theta).expect("nll")
                })
                .sum();
            assert!(
                (bound - exact).abs() <= 1e-9 * exact.abs().max(1.0),
                "case {case}: {bound} vs {exact}"
            );
        }
    }

    /// Input variances for the Gaussian-input cases: the last coordinate uncertain (a
    /// latent task variable), the others known.
    fn latent_var(rng: &mut StdRng, n: usize, d: usize) -> DMatrix<f64> {
        DMatrix::from_fn(n, d, |_, k| {
            if k == d - 1 {
                rng.random_range(0.01..0.3)
            } else {
                0.0
            }
        })
    }

    /// The uncollapsed bound at the optimal q(u) equals the collapsed bound (two
    /// different formulas), is stationary there in every entry of m and L (dual
    /// numbers), and lies below it for another q(u): for exact and Gaussian inputs.
    #[test]
    fn the_optimal_q_attains_the_collapsed_bound() {
        let mut rng = StdRng::seed_from_u64(5);
        let lift = |v: &DMatrix<f64>| v.map(Dual64::from_re);
        for case in 0..6 {
            let (x, y, hyp) = data(&mut rng, 40, 3, 2);
            let var = latent_var(&mut rng, 40, 3);
            let (xd, vd) = (lift(&x), lift(&var));
            let (inputs, dual) = if case % 2 == 0 {
                (Inputs::Points(&x), Inputs::Points(&xd))
            } else {
                (
                    Inputs::Gaussian {
                        mean: &x,
                        var: &var,
                    },
                    Inputs::Gaussian {
                        mean: &xd,
                        var: &vd,
                    },
                )
            };
            let z = DMatrix::from_fn(5 + case, 3, |_, _| rng.random_range(-2.0..2.0));
            let best = collapsed_bound(inputs, &y, &hyp, &z, FITC_RIDGE).expect("bound");
            let (m, l) = optimal_q(inputs, &y, &hyp, &z, FITC_RIDGE).expect("q");
            let at = svgp_elbo(inputs, &y, &hyp, &z, &m, &l, FITC_RIDGE).expect("elbo");
            assert!(
                (at - best).abs() <= 1e-9 * best.abs(),
                "case {case}: {at} vs {best}"
            );
            let elbo = |md: &DMatrix<Dual64>, ld: &[DMatrix<Dual64>]| {
                svgp_elbo(dual, &lift(&y), &lift(&hyp), &lift(&z), md, ld, FITC_RIDGE)
                    .expect("elbo")
            };
            let ld: Vec<DMatrix<Dual64>> = l.iter().map(lift).collect();
            for k in 0..m.len() {
                let mut md = lift(&m);
                md[k] += Dual64::new(0.0, 1.0);
                let g = elbo(&md, &ld);
                assert!(
                    g.eps.abs() <= 1e-6 * best.abs(),
                    "case {case}: dL/dm_{k} = {}",
                    g.eps
                );
            }
            for a in 0..2 {
                for j in 0..z.nrows() {
                    for i in j..z.nrows() {
                        let mut ld = ld.clone();
                        ld[a][(i, j)] += Dual64::new(0.0, 1.0);
                        let g = elbo(&lift(&m), &ld);
                        assert!(
                            g.eps.abs() <= 1e-6 * best.abs(),
                            "case {case}: dL/dL_{a}[{i},{j}] = {}",
                            g.eps
                        );
                    }
                }
            }
            let noisy_m = m.map(|v| v + rng.random_range(-0.2..0.2));
            let worse = svgp_elbo(inputs, &y, &hyp, &z, &noisy_m, &l, FITC_RIDGE).expect("elbo");
            assert!(worse < best, "case {case}");
        }
    }

    /// Gaussian inputs of zero variance are exact inputs: every bound and the optimal
    /// q(u) agree with the exact-input code path (the kernel matrices, no
    /// Ψ-statistics).
    #[test]
    fn zero_input_variance_is_the_exact_input_path() {
        let mut rng = StdRng::seed_from_u64(9);
        for case in 0..4 {
            let (x, y, hyp) = data(&mut rng, 25, 2 + case % 2, 2);
            let d = x.ncols();
            let zero = DMatrix::zeros(25, d);
            let z = DMatrix::from_fn(6, d, |_, _| rng.random_range(-2.0..2.0));
            let (p, g) = (
                Inputs::Points(&x),
                Inputs::Gaussian {
                    mean: &x,
                    var: &zero,
                },
            );
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-10 * a.abs().max(1.0);
            let (bp, bg) = (
                collapsed_bound(p, &y, &hyp, &z, FITC_RIDGE).expect("bound"),
                collapsed_bound(g, &y, &hyp, &z, FITC_RIDGE).expect("bound"),
            );
            assert!(close(bp, bg), "case {case}: {bp} vs {bg}");
            let (mp, lp) = optimal_q(p, &y, &hyp, &z, FITC_RIDGE).expect("q");
            let (mg, lg) = optimal_q(g, &y, &hyp, &z, FITC_RIDGE).expect("q");
            assert!((&mp - &mg).amax() <= 1e-8 * mp.amax(), "case {case}");
            assert!(
                (&lp[1] - &lg[1]).amax() <= 1e-8 * lp[1].amax(),
                "case {case}"
            );
            let m = mp.map(|v| v * 0.7);
            let (ep, eg) = (
                svgp_elbo(p, &y, &hyp, &z, &m, &lp, FITC_RIDGE).expect("elbo"),
                svgp_elbo(g, &y, &hyp, &z, &m, &lp, FITC_RIDGE).expect("elbo"),
            );
            assert!(close(ep, eg), "case {case}: {ep} vs {eg}");
        }
    }

    /// An output in the near-linear regime (length-scales hundreds of times the
    /// inputs' spread, σ_f² = 70–230, σ_n² = 1.4e-3: meta-RL seed 7's training went
    /// there), where k(Z, Z) is numerically of low rank. The Ψ-statistics path agrees
    /// with the exact-input path (G = AAᵀ) at zero input variance to 1e-9, and stays
    /// there at variances of 1e-14 (which move the bound, linearly, by 1e-8; at 1e-6
    /// by 1.1, 0.07 %: σ_n² is small and the slopes are not). When G was
    /// formed as L⁻¹Ψ₂L⁻ᵀ, Ψ₂'s rounding amplified by K_mm⁻¹ put the Ψ path 0.07, 1.1
    /// and 2.6 % away in these three cases (and, with an absolute ridge of 1e-6 on
    /// K_mm, σ²I + G was not positive definite at all).
    #[test]
    fn a_near_linear_output_with_a_large_signal_variance_keeps_its_bound() {
        let mut rng = StdRng::seed_from_u64(17);
        for case in 0..3 {
            let (n, d, m) = (600, 4, 80);
            let x = DMatrix::from_fn(n, d, |_, _| rng.random_range(-2.0..2.0));
            let y = DMatrix::from_fn(n, 1, |i, _| {
                (0..d).map(|k| (k as f64 - 1.5) * x[(i, k)]).sum::<f64>()
                    + 0.03 * rng.random_range(-1.0..1.0)
            });
            let mut hyp = DMatrix::from_fn(d + 2, 1, |k, _| {
                if k < d {
                    rng.random_range(5.0..6.0)
                } else {
                    0.0
                }
            });
            hyp[(d, 0)] = 2.13 + 0.3 * case as f64;
            hyp[(d + 1, 0)] = -3.29;
            let z = DMatrix::from_fn(m, d, |i, k| x[(3 * i, k)]);
            let exact = collapsed_bound(Inputs::Points(&x), &y, &hyp, &z, FITC_RIDGE)
                .expect("exact-input bound");
            for v in [0.0, 1e-14] {
                let var = DMatrix::from_element(n, d, v);
                let gaussian = Inputs::Gaussian {
                    mean: &x,
                    var: &var,
                };
                let psi = collapsed_bound(gaussian, &y, &hyp, &z, FITC_RIDGE).expect("Ψ bound");
                assert!(
                    (psi - exact).abs() <= 1e-9 * exact.abs(),
                    "case {case}, variance {v}: Ψ path {psi} against exact inputs {exact}"
                );
            }
        }
    }

    /// The uncollapsed bound for Gaussian inputs is the expectation over q(X) of the
    /// bound at sampled exact inputs (the KL term does not depend on X): the
    /// Ψ-statistics against 4000 samples, within four standard errors.
    #[test]
    fn gaussian_inputs_average_the_bound_over_sampled_inputs() {
        use rand_distr::StandardNormal;
        let mut rng = StdRng::seed_from_u64(21);
        for case in 0..3 {
            let (x, y, hyp) = data(&mut rng, 15, 2, 2);
            let var = latent_var(&mut rng, 15, 2).map(|v| v * (1.0 + case as f64));
            let z = DMatrix::from_fn(5, 2, |_, _| rng.random_range(-2.0..2.0));
            let (m, l) = optimal_q(Inputs::Points(&x), &y, &hyp, &z, FITC_RIDGE).expect("q");
            let exact = svgp_elbo(
                Inputs::Gaussian {
                    mean: &x,
                    var: &var,
                },
                &y,
                &hyp,
                &z,
                &m,
                &l,
                FITC_RIDGE,
            )
            .expect("elbo");
            let samples: Vec<f64> = (0..4000)
                .map(|_| {
                    let xs = DMatrix::from_fn(15, 2, |i, k| {
                        x[(i, k)] + var[(i, k)].sqrt() * rng.sample::<f64, _>(StandardNormal)
                    });
                    svgp_elbo(Inputs::Points(&xs), &y, &hyp, &z, &m, &l, FITC_RIDGE).expect("elbo")
                })
                .collect();
            let n = samples.len() as f64;
            let mean = samples.iter().sum::<f64>() / n;
            let sd = (samples.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            assert!(
                (mean - exact).abs() <= 4.0 * sd / n.sqrt() + 1e-9 * exact.abs(),
                "case {case}: Monte Carlo {mean} ± {} vs {exact}",
                sd / n.sqrt()
            );
        }
    }

    #[test]
    fn bad_shapes_are_typed_errors() {
        let mut rng = StdRng::seed_from_u64(1);
        let (x, y, hyp) = data(&mut rng, 10, 2, 1);
        let z = DMatrix::from_fn(3, 1, |i, _| i as f64);
        assert!(matches!(
            collapsed_bound(Inputs::Points(&x), &y, &hyp, &z, FITC_RIDGE),
            Err(Error::DimensionMismatch { .. })
        ));
        let z = DMatrix::from_fn(3, 2, |i, k| (i + k) as f64);
        let (m, mut l) = optimal_q(Inputs::Points(&x), &y, &hyp, &z, FITC_RIDGE).expect("q");
        let negative = DMatrix::from_element(10, 2, -0.1);
        let bad = Inputs::Gaussian {
            mean: &x,
            var: &negative,
        };
        assert!(matches!(
            collapsed_bound(bad, &y, &hyp, &z, FITC_RIDGE),
            Err(Error::InvalidArgument { .. })
        ));
        l[0][(1, 1)] = 0.0;
        assert!(matches!(
            svgp_elbo(Inputs::Points(&x), &y, &hyp, &z, &m, &l, FITC_RIDGE),
            Err(Error::InvalidArgument { .. })
        ));
    }
}
