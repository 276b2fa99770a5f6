//! Property tests of the exact-moment nodes, against oracles nobody here wrote:
//!
//! * every covariance a node returns is symmetric PSD;
//! * nodes whose moments are exact agree with 10⁶-sample Monte Carlo within 3 standard
//!   errors (Bonferroni-corrected over the entries compared in one case, so that the
//!   whole case keeps the 3σ false-alarm rate of 0.27%);
//! * dual-number derivatives agree with central finite differences;
//! * the hand-derived GP Jacobians agree with the dual-number ones, and the
//!   hand-derived likelihood gradient with the dual one.
//!
//! Instances are generated from a seed that proptest draws (fixed RNG seed, so runs
//! are reproducible).

use nalgebra::{DMatrix, DVector};
use propel::belief::Gaussian;
use propel::belief::Moments;
use propel::costs::{QuadraticCost, SaturatingCost, TrigSaturatingCost};
use propel::derivatives::moment_jacobian;
use propel::linalg::SimdLevel;
use propel::models::posterior::FITC_RIDGE;
use propel::models::training::neg_log_likelihood_generic;
use propel::models::{Blr, Ensemble, Features, Gp, GpMean, MomentWorkspace, SparseGp, Svgp};
use propel::node::{Evaluate, ExactMoments, Node};
use propel::policies::{LinearPolicy, RbfPolicy, Squashed};
use propel::testing::{
    MonteCarlo, check_adjoint as adjoint_against_duals, check_covariance, check_derivatives,
    check_monte_carlo, check_prepared,
};
use propel::transforms::{Sin, SinSat, Trig};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(20261214),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

// ------------------------------------------------------------------ instances

fn uniform(rng: &mut StdRng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo..hi)
}

fn spd(rng: &mut StdRng, d: usize, scale: f64) -> DMatrix<f64> {
    let a = DMatrix::from_fn(d, d, |_, _| uniform(rng, -1.0, 1.0));
    (&a * a.transpose()) * (scale / d as f64) + DMatrix::identity(d, d) * (0.05 * scale)
}

fn gaussian(rng: &mut StdRng, d: usize, scale: f64) -> Gaussian {
    let m = DVector::from_fn(d, |_, _| uniform(rng, -1.0, 1.0));
    Gaussian::new(m, spd(rng, d, scale)).expect("valid Gaussian")
}

fn data(
    rng: &mut StdRng,
    n: usize,
    d: usize,
    e: usize,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let x = DMatrix::from_fn(n, d, |_, _| uniform(rng, -2.0, 2.0));
    let w = DMatrix::from_fn(d, e, |_, _| uniform(rng, -1.0, 1.0));
    let y =
        (&x * &w).map(|v| v.sin()) + DMatrix::from_fn(n, e, |_, _| 0.05 * uniform(rng, -1.0, 1.0));
    let hyp = DMatrix::from_fn(d + 2, e, |r, _| {
        if r < d {
            uniform(rng, 0.0, 0.8)
        } else if r == d {
            uniform(rng, -0.3, 0.3)
        } else {
            uniform(rng, -3.0, -1.5)
        }
    });
    (x, y, hyp)
}

fn gp(rng: &mut StdRng, d: usize, e: usize) -> Gp {
    let n = rng.random_range(5..16);
    let (x, y, h) = data(rng, n, d, e);
    Gp::new(x, y, h).expect("gp")
}

fn sparse_gp(rng: &mut StdRng, d: usize, e: usize) -> SparseGp {
    let n = rng.random_range(10..25);
    let np = rng.random_range(3..8);
    let (x, y, h) = data(rng, n, d, e);
    let sets = if rng.random_bool(0.5) { 1 } else { e };
    let z = (0..sets)
        .map(|_| DMatrix::from_fn(np, d, |_, _| uniform(rng, -2.0, 2.0)))
        .collect();
    SparseGp::new(x, y, h, z).expect("sparse gp")
}

/// A sparse variational GP with q(u) as trained models have it: Titsias's optimum on
/// random data, its (whitened) covariance factors scaled by random factors in
/// [0.5, 2] (random means, unrelated to the kernel, make β = L⁻ᵀm blow up with M).
fn svgp(rng: &mut StdRng, d: usize, e: usize) -> Svgp {
    let n = rng.random_range(10..25);
    let m = rng.random_range(3..8);
    let (x, y, h) = data(rng, n, d, e);
    let z = DMatrix::from_fn(m, d, |_, _| uniform(rng, -2.0, 2.0));
    let opt = Svgp::optimal(
        propel::models::svgp_bound::Inputs::Points(&x),
        &y,
        h,
        z,
        FITC_RIDGE,
    )
    .expect("svgp");
    let mut data = opt.data().clone();
    for l in &mut data.v_sqrt {
        *l *= uniform(rng, 0.5, 2.0);
    }
    Svgp::try_from(data).expect("svgp")
}

fn gp_mean(rng: &mut StdRng, d: usize, e: usize) -> GpMean {
    let n = rng.random_range(3..10);
    let (x, y, h) = data(rng, n, d, e);
    GpMean::new(h, x, y).expect("gp mean")
}

fn rbf(rng: &mut StdRng, d: usize, u: usize) -> RbfPolicy {
    let n = rng.random_range(3..8);
    let (x, y, h) = data(rng, n, d, u);
    RbfPolicy::new(h, x, y).expect("rbf")
}

/// The three BLR feature kinds with random hyper-parameters.
fn features(rng: &mut StdRng, d: usize) -> [Features; 3] {
    let f = rng.random_range(2..12);
    let log_ell = DVector::from_fn(d, |_, _| uniform(rng, -0.5, 0.8));
    let centres = DMatrix::from_fn(f, d, |_, _| uniform(rng, -2.0, 2.0));
    [
        Features::linear(d).expect("linear"),
        Features::rbf(centres, log_ell.clone()).expect("rbf"),
        Features::rff_sampled(f, log_ell, rng).expect("rff"),
    ]
}

/// A BLR over `phi` with a random weight posterior.
fn blr(rng: &mut StdRng, phi: Features, e: usize) -> Blr {
    let f = phi.len();
    let mean = DMatrix::from_fn(f, e, |_, _| uniform(rng, -1.0, 1.0));
    let cov = (0..e).map(|_| spd(rng, f, 0.1)).collect();
    let noise = DVector::from_fn(e, |_, _| uniform(rng, 0.01, 0.1));
    Blr::new(phi, mean, cov, noise).expect("blr")
}

/// An ensemble of 2–4 BLRs with RFF features (members that disagree).
fn ensemble(rng: &mut StdRng, d: usize, e: usize) -> Ensemble<Blr> {
    let k = rng.random_range(2..5);
    let members = (0..k)
        .map(|_| {
            let phi = Features::rff_sampled(6, DVector::from_element(d, 0.3), rng).expect("rff");
            blr(rng, phi, e)
        })
        .collect();
    Ensemble::new(members).expect("ensemble")
}

fn indices(rng: &mut StdRng, d: usize) -> Vec<usize> {
    let k = rng.random_range(1..=d.min(3));
    (0..k).map(|_| rng.random_range(0..d)).collect()
}

fn amplitudes(rng: &mut StdRng, k: usize) -> Vec<f64> {
    (0..k).map(|_| uniform(rng, 0.5, 2.0)).collect()
}

// ------------------------------------------------------------------ checks

fn check_psd(name: &str, c: &DMatrix<f64>) -> Result<(), TestCaseError> {
    check_covariance(name, c).ensure()?;
    Ok(())
}

fn rel_close(
    name: &str,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    tol: f64,
) -> Result<(), TestCaseError> {
    prop_assert_eq!(a.shape(), b.shape(), "{}: shapes", name);
    let scale = b.amax().max(1e-8);
    let err = (a - b).amax() / scale;
    prop_assert!(
        err <= tol,
        "{name}: relative error {err:.3e} > {tol:.1e}\n{a}\n{b}"
    );
    Ok(())
}

/// The largest condition number of the mean-only GP's K_a + σ_n²I (σ_n forced when
/// given, as the RBF policy does).
fn gram_condition(gp: &GpMean, forced_sn: Option<f64>) -> f64 {
    let (n, d) = gp.inputs().shape();
    (0..gp.targets().ncols())
        .map(|a| {
            let sf2 = (2.0 * gp.log_hyp()[(d, a)]).exp();
            let sf2 = if forced_sn.is_some() { 1.0 } else { sf2 };
            let sn2 = forced_sn
                .unwrap_or((gp.log_hyp()[(d + 1, a)]).exp())
                .powi(2);
            let k = DMatrix::from_fn(n, n, |i, j| {
                let r2: f64 = (0..d)
                    .map(|k| {
                        ((gp.inputs()[(i, k)] - gp.inputs()[(j, k)]) / gp.log_hyp()[(k, a)].exp())
                            .powi(2)
                    })
                    .sum();
                sf2 * (-0.5 * r2).exp() + if i == j { sn2 } else { 0.0 }
            });
            let eig = k.symmetric_eigenvalues();
            eig.max() / eig.min()
        })
        .fold(1.0, f64::max)
}

/// A node's hand adjoint against the dual-number Jacobian's vector–Jacobian product,
/// at its own parameters (input adjoint only) and at perturbed parameters (with θ̄).
///
/// The two sum in different orders (nalgebra's f64 products against the generic
/// loops the duals run), and β = (K + σ_n²I)⁻¹y amplifies such rounding by the Gram
/// matrix's condition number κ (the RBF policy's forced σ_n = 0.01 makes κ reach
/// 10⁵–10⁶ on random centres): the tolerance is 1e-9, widened by κ/10³ past κ = 10³.
fn check_adjoint<N: ExactMoments + Sync>(
    name: &str,
    node: &N,
    g: &Gaussian,
    kappa: f64,
    rng: &mut StdRng,
) -> Result<(), TestCaseError> {
    check_adjoint_cases(name, node, g, kappa, rng, true)
}

/// [`check_adjoint`], optionally without the case with parameters (for nodes whose
/// hand adjoint covers the input only and says so by returning `None` there).
fn check_adjoint_cases<N: ExactMoments + Sync>(
    name: &str,
    node: &N,
    g: &Gaussian,
    kappa: f64,
    rng: &mut StdRng,
    params_too: bool,
) -> Result<(), TestCaseError> {
    let (tol, theta) = (adjoint_tolerance(kappa), perturbed(node, rng));
    let cases = if params_too {
        vec![None, Some(theta.as_slice())]
    } else {
        vec![None]
    };
    for params in cases {
        adjoint_against_duals(name, node, g, params, rng.random::<u64>(), tol)?.ensure()?;
    }
    Ok(())
}

/// A node prepared once at perturbed parameters for several inputs (the testing kit's
/// [`check_prepared`]), at the tolerance of [`check_adjoint`].
fn check_preparation<N: ExactMoments + Sync>(
    name: &str,
    node: &N,
    inputs: &[Gaussian],
    kappa: f64,
    rng: &mut StdRng,
) -> Result<(), TestCaseError> {
    let (tol, theta) = (adjoint_tolerance(kappa), perturbed(node, rng));
    check_prepared(name, node, inputs, &theta, rng.random::<u64>(), tol)?.ensure()?;
    Ok(())
}

/// The hand adjoints' tolerance: 1e-9, widened by κ/10³ past a Gram condition number
/// κ = 10³ ([`check_adjoint`] says why).
fn adjoint_tolerance(kappa: f64) -> f64 {
    1e-9 * (kappa / 1e3).max(1.0)
}

/// The node's parameters, each moved by up to ±0.1.
fn perturbed<N: Node>(node: &N, rng: &mut StdRng) -> Vec<f64> {
    node.params()
        .iter()
        .map(|p| p + uniform(rng, -0.1, 0.1))
        .collect()
}

fn check_fd<N: ExactMoments + Sync>(
    name: &str,
    node: &N,
    g: &Gaussian,
    with_params: bool,
) -> Result<(), TestCaseError> {
    check_derivatives(name, node, g, with_params, 1e-5)?.ensure()?;
    Ok(())
}

/// The exact moments of `node` against 10⁶-sample Monte Carlo of y = f(x) (f may draw
/// noise from the RNG it is handed).
fn check_mc<N, F>(
    name: &str,
    node: &N,
    g: &Gaussian,
    seed: u64,
    f: F,
    jitter: f64,
) -> Result<(), TestCaseError>
where
    N: ExactMoments,
    F: Fn(&DVector<f64>, &mut StdRng) -> DVector<f64> + Sync,
{
    let exact = node.moments(g.mean(), g.cov())?;
    let mc = MonteCarlo {
        samples: 1_000_000,
        seed,
        variance_offset: jitter,
        ..MonteCarlo::default()
    };
    check_monte_carlo(name, &exact, g, |x, r| Ok(f(x, r)), &mc)?.ensure()?;
    Ok(())
}

fn se_kernel_mean(
    centres: &DMatrix<f64>,
    beta: &DVector<f64>,
    hyp: &DMatrix<f64>,
    a: usize,
    x: &DVector<f64>,
) -> f64 {
    let d = centres.ncols();
    let sf2 = (2.0 * hyp[(d, a)]).exp();
    (0..centres.nrows())
        .map(|i| {
            let r2: f64 = (0..d)
                .map(|k| ((centres[(i, k)] - x[k]) / hyp[(k, a)].exp()).powi(2))
                .sum();
            beta[i] * sf2 * (-0.5 * r2).exp()
        })
        .sum()
}

/// f(x) ~ N(μ(x), diag σ²(x)): one draw of the GP at a point.
fn draw((mu, var): (DVector<f64>, DVector<f64>), r: &mut StdRng) -> DVector<f64> {
    DVector::from_fn(mu.len(), |a, _| {
        mu[a] + var[a].sqrt() * r.sample::<f64, _>(StandardNormal)
    })
}

/// Point function of a mean-only GP: its posterior mean, from its own β.
fn mean_fn(
    node: &GpMean,
    forced: bool,
) -> impl Fn(&DVector<f64>, &mut StdRng) -> DVector<f64> + Sync {
    let d = node.inputs().ncols();
    let e = node.targets().ncols();
    let mut hyp = node.log_hyp().clone();
    if forced {
        for a in 0..e {
            hyp[(d, a)] = 0.0;
            hyp[(d + 1, a)] = 0.01f64.ln();
        }
    }
    let x = node.inputs().clone();
    let betas: Vec<DVector<f64>> = (0..e)
        .map(|a| {
            let mut k = DMatrix::from_fn(x.nrows(), x.nrows(), |i, j| {
                let r2: f64 = (0..d)
                    .map(|c| ((x[(i, c)] - x[(j, c)]) / hyp[(c, a)].exp()).powi(2))
                    .sum();
                (2.0 * hyp[(d, a)]).exp() * (-0.5 * r2).exp()
            });
            for i in 0..x.nrows() {
                k[(i, i)] += (2.0 * hyp[(d + 1, a)]).exp();
            }
            k.cholesky()
                .expect("kernel")
                .solve(&node.targets().column(a).into_owned())
        })
        .collect();
    move |p: &DVector<f64>, _: &mut StdRng| {
        DVector::from_fn(e, |a, _| se_kernel_mean(&x, &betas[a], &hyp, a, p))
    }
}

// ------------------------------------------------------------------ properties

proptest! {
    #![proptest_config(config(24))]

    #[test]
    fn covariances_are_symmetric_psd(seed in any::<u64>()) {
        let mut rng = StdRng::seed_from_u64(seed);
        let d = rng.random_range(1..5);
        let e = rng.random_range(1..4);
        let g = gaussian(&mut rng, d, 0.5);
        check_psd("Gp", &gp(&mut rng, d, e).propagate(&g).expect("gp").cov)?;
        check_psd("Gp (generic)", &gp(&mut rng, d, e).moments(g.mean(), g.cov()).expect("gp").cov)?;
        check_psd("SparseGp", &sparse_gp(&mut rng, d, e).propagate(&g).expect("fitc").cov)?;
        check_psd("Svgp", &svgp(&mut rng, d, e).propagate(&g).expect("svgp").cov)?;
        check_psd("GpMean", &gp_mean(&mut rng, d, e).propagate(&g).expect("mean").cov)?;
        check_psd("RbfPolicy", &rbf(&mut rng, d, e).propagate(&g).expect("rbf").cov)?;
        let i = indices(&mut rng, d);
        let amp = amplitudes(&mut rng, i.len());
        check_psd("Sin", &Sin::new(d, i.clone(), amp.clone()).expect("sin").propagate(&g).expect("sin").cov)?;
        check_psd("Trig", &Trig::new(d, i.clone(), amp.clone()).expect("trig").propagate(&g).expect("trig").cov)?;
        check_psd("SinSat", &SinSat::new(d, i, amp).expect("sat").propagate(&g).expect("sat").cov)?;
        let sq = Squashed::new(rbf(&mut rng, d, e), amplitudes(&mut rng, e)).expect("squash");
        check_psd("Squashed", &sq.propagate(&g).expect("squash").cov)?;
        let lin = LinearPolicy::new(DMatrix::from_fn(e, d, |_, _| uniform(&mut rng, -1.0, 1.0)), DVector::zeros(e)).expect("lin");
        check_psd("LinearPolicy", &lin.propagate(&g).expect("lin").cov)?;
        let z = DVector::from_fn(d, |_, _| uniform(&mut rng, -1.0, 1.0));
        check_psd("SaturatingCost", &SaturatingCost::new(z.clone(), spd(&mut rng, d, 1.0)).expect("sat").propagate(&g).expect("c").cov)?;
        check_psd("QuadraticCost", &QuadraticCost::new(z, spd(&mut rng, d, 1.0)).expect("quad").propagate(&g).expect("c").cov)?;
        for phi in features(&mut rng, d) {
            check_psd("Blr", &blr(&mut rng, phi, e).propagate(&g).expect("blr").cov)?;
        }
        check_psd("Ensemble", &ensemble(&mut rng, d, e).propagate(&g).expect("ensemble").cov)?;
    }

    /// The line search of the policy optimisation visits extreme parameters: log
    /// length-scales of ±60 (ℓ from e⁻⁶⁰ to e⁶⁰) must still give finite moments and a
    /// non-negative action variance, not the NaN of ∞·0 (determinants overflowing,
    /// log Q cancelling to +∞) or the negative variance of βᵀQβ − M² with huge β.
    #[test]
    fn policy_moments_stay_finite_at_extreme_length_scales(seed in any::<u64>()) {
        let mut rng = StdRng::seed_from_u64(seed);
        let (d, n) = (rng.random_range(1..6), rng.random_range(3..20));
        let h = DMatrix::from_fn(d + 2, 1, |_, _| uniform(&mut rng, -60.0, 60.0));
        let x = DMatrix::from_fn(n, d, |_, _| 3.0 * uniform(&mut rng, -1.0, 1.0));
        let y = DMatrix::from_fn(n, 1, |_, _| 3.0 * uniform(&mut rng, -1.0, 1.0));
        let scale = uniform(&mut rng, 1e-4, 2.0);
        let g = gaussian(&mut rng, d, scale);
        let rbf = RbfPolicy::new(h.clone(), x, y).expect("rbf");
        let inner = rbf.propagate(&g).expect("rbf moments");
        prop_assert!(inner.flatten().iter().all(|v| v.is_finite()), "log ℓ {h}: {inner:?}");
        prop_assert!(inner.cov[(0, 0)] >= 0.0, "log ℓ {h}: variance {}", inner.cov[(0, 0)]);
        let squashed = Squashed::new(rbf, vec![10.0]).expect("squash");
        let sq = squashed.propagate(&g).expect("squashed");
        prop_assert!(sq.flatten().iter().all(|v| v.is_finite()), "log ℓ {h}: {sq:?}");
        prop_assert!(sq.cov[(0, 0)] >= 0.0, "log ℓ {h}: variance {}", sq.cov[(0, 0)]);
        // The hand adjoint the policy search uses stays finite there too.
        let theta = squashed.params();
        let adj = squashed
            .moments_with_adjoint(Some(&theta), &g)
            .expect("hand adjoint")
            .expect("adjoint");
        let bar = Moments { mean: DVector::from_element(1, 1.0), cov: DMatrix::from_element(1, 1, 1.0), io: DMatrix::from_element(d, 1, 1.0) };
        let a = adj.vjp(&bar).expect("vjp");
        prop_assert!(
            a.mean.iter().chain(a.cov.iter()).chain(a.params.iter()).all(|v| v.is_finite()),
            "log ℓ {h}: adjoint {a:?}"
        );
    }

    /// The fast path (every step's dynamics GP) has the generic path's safeguards:
    /// log-determinants, the bound on log Q and variances clamped at 0, so that
    /// extreme hyper-parameters and input variances give finite moments, with
    /// derivatives, and non-negative variances (or a typed error, never NaN).
    #[test]
    fn fast_gp_moments_stay_finite_at_extreme_parameters(seed in any::<u64>()) {
        let mut rng = StdRng::seed_from_u64(seed);
        let (d, e, n) = (rng.random_range(1..6), rng.random_range(1..4), rng.random_range(3..20));
        let x = DMatrix::from_fn(n, d, |_, _| 3.0 * uniform(&mut rng, -1.0, 1.0));
        let y = DMatrix::from_fn(n, e, |_, _| 3.0 * uniform(&mut rng, -1.0, 1.0));
        let h = DMatrix::from_fn(d + 2, e, |r, _| {
            if r <= d { uniform(&mut rng, -30.0, 30.0) } else { uniform(&mut rng, -3.0, 0.0) }
        });
        let scale = 10f64.powf(uniform(&mut rng, -4.0, 4.0));
        let g = gaussian(&mut rng, d, scale);
        let Ok(model) = Gp::new(x, y, h.clone()) else { return Ok(()) };
        for level in SimdLevel::supported() {
            let mut ws = MomentWorkspace::with_simd(level).expect("supported level");
            match model.moment_jacobian(&g, &mut ws) {
                Ok(j) => {
                    let all = j.moments.flatten().into_iter().chain(j.dm.iter().copied()).chain(j.ds.iter().copied());
                    prop_assert!(all.into_iter().all(f64::is_finite), "{level:?}, log hyp {h}: {j:?}");
                    for a in 0..e {
                        prop_assert!(j.moments.cov[(a, a)] >= 0.0, "{level:?}, log hyp {h}: variance {}", j.moments.cov[(a, a)]);
                    }
                }
                Err(err) => prop_assert!(matches!(err, propel::Error::InvalidArgument { .. }), "{level:?}: {err}"),
            }
        }
    }

    #[test]
    fn fast_gp_jacobians_match_dual_numbers(seed in any::<u64>()) {
        let mut rng = StdRng::seed_from_u64(seed);
        let d = rng.random_range(1..7);
        let e = rng.random_range(1..5);
        let g = gaussian(&mut rng, d, 0.5);
        let full = gp(&mut rng, d, e);
        let sparse = sparse_gp(&mut rng, d, e);
        let dual_full = moment_jacobian(&full, &g, false).expect("dual");
        let dual_sparse = moment_jacobian(&sparse, &g, false).expect("dual");
        let variational = svgp(&mut rng, d, e);
        let dual_variational = moment_jacobian(&variational, &g, false).expect("dual");
        // Every instruction set this processor has runs the same kernel.
        for level in SimdLevel::supported() {
            let mut ws = MomentWorkspace::with_simd(level).expect("supported level");
            let fast = full.moment_jacobian(&g, &mut ws).expect("fast");
            rel_close(&format!("Gp dm ({level:?})"), &fast.dm, &dual_full.dm, 1e-9)?;
            rel_close(&format!("Gp ds ({level:?})"), &fast.ds, &dual_full.ds, 1e-9)?;
            rel_close(&format!("Gp cov ({level:?})"), &fast.moments.cov, &dual_full.moments.cov, 1e-10)?;
            let forward = full.moments_fast(&g, &mut ws).expect("forward");
            rel_close(&format!("Gp forward cov ({level:?})"), &forward.cov, &dual_full.moments.cov, 1e-10)?;
            let fast = sparse.moment_jacobian(&g, &mut ws).expect("fast");
            rel_close(&format!("SparseGp dm ({level:?})"), &fast.dm, &dual_sparse.dm, 1e-9)?;
            rel_close(&format!("SparseGp ds ({level:?})"), &fast.ds, &dual_sparse.ds, 1e-9)?;
            let fast = variational.moment_jacobian(&g, &mut ws).expect("fast");
            rel_close(&format!("Svgp dm ({level:?})"), &fast.dm, &dual_variational.dm, 1e-9)?;
            rel_close(&format!("Svgp ds ({level:?})"), &fast.ds, &dual_variational.ds, 1e-9)?;
            // The variance σ_f² − tr(WQ) + … cancels terms of size σ_f² times
            // cond(K_mm) (W holds K_mm⁻¹; cond ≤ Mσ_f²/ridge ≈ 1e7 with clustered
            // inducing inputs): two summation orders agree to ε·cond·σ_f².
            let sf2 = variational.data().log_hyp.row(d).map(|l| (2.0 * l).exp()).max();
            let err = (&fast.moments.cov - &dual_variational.moments.cov).amax();
            prop_assert!(err <= 1e-8 * sf2.max(dual_variational.moments.cov.amax()), "Svgp cov ({level:?}): {err:.3e}");
        }
        // The adjoint the plan uses: input derivatives by the fast pass; with
        // parameters the plan falls back to dual numbers. (SparseGp's adjoint is the
        // same fast Jacobian, checked above row by row.)
        check_adjoint_cases("Gp", &full, &g, 1.0, &mut rng, false)?;
        let theta = full.params();
        prop_assert!(full.moments_with_adjoint(Some(&theta), &g).is_none());
    }

    /// Every hand adjoint equals the dual-number Jacobian's product with a random
    /// output adjoint, with and without parameters: the mean-only GP, the RBF policy
    /// (σ_f and σ_n forced) and the squashed RBF policy.
    #[test]
    fn hand_adjoints_match_dual_numbers(seed in any::<u64>()) {
        let mut rng = StdRng::seed_from_u64(seed);
        let d = rng.random_range(1..6);
        let e = rng.random_range(1..4);
        let g = gaussian(&mut rng, d, 0.5);
        let mean_gp = gp_mean(&mut rng, d, e);
        let policy = rbf(&mut rng, d, e);
        let squashed = Squashed::new(rbf(&mut rng, d, e), amplitudes(&mut rng, e)).expect("squash");
        let k_pol = gram_condition(policy.gp(), Some(0.01));
        let k_sq = gram_condition(squashed.inner().gp(), Some(0.01));
        check_adjoint("GpMean", &mean_gp, &g, gram_condition(&mean_gp, None), &mut rng)?;
        check_adjoint("RbfPolicy", &policy, &g, k_pol, &mut rng)?;
        check_adjoint("Squashed<RbfPolicy>", &squashed, &g, k_sq, &mut rng)?;
        // Prepared once for three inputs (three steps of a rollout), at perturbed θ.
        let inputs: Vec<Gaussian> = (0..3).map(|_| gaussian(&mut rng, d, 0.5)).collect();
        let k_gp = gram_condition(&mean_gp, None);
        check_preparation("GpMean", &mean_gp, &inputs, k_gp, &mut rng)?;
        check_preparation("RbfPolicy", &policy, &inputs, k_pol, &mut rng)?;
        check_preparation("Squashed<RbfPolicy>", &squashed, &inputs, k_sq, &mut rng)?;
    }

    /// The hand adjoints of the fixed transforms and the costs equal the dual-number
    /// products: Affine, Trig, Sin and SinSat (random indices, repeated ones too, and
    /// amplitudes), SaturatingCost (target and weight random, the weight PSD) and
    /// TrigSaturatingCost on the cart-pole (target and one to three widths random).
    #[test]
    fn transform_and_cost_adjoints_match_dual_numbers(seed in any::<u64>()) {
        let mut rng = StdRng::seed_from_u64(seed);
        let d = rng.random_range(1..7);
        let g = gaussian(&mut rng, d, 0.5);
        let e = rng.random_range(1..5);
        let a = DMatrix::from_fn(e, d, |_, _| uniform(&mut rng, -1.0, 1.0));
        let b = DVector::from_fn(e, |_, _| uniform(&mut rng, -1.0, 1.0));
        let affine = propel::transforms::Affine::new(a, b).expect("affine");
        check_adjoint("Affine", &affine, &g, 1.0, &mut rng)?;
        let k = rng.random_range(1..4);
        let indices: Vec<usize> = (0..k).map(|_| rng.random_range(0..d)).collect();
        let amplitudes: Vec<f64> = (0..k).map(|_| uniform(&mut rng, -2.0, 2.0)).collect();
        let trig = propel::transforms::Trig::new(d, indices.clone(), amplitudes.clone()).expect("trig");
        check_adjoint("Trig", &trig, &g, 1.0, &mut rng)?;
        let sin = propel::transforms::Sin::new(d, indices.clone(), amplitudes.clone()).expect("sin");
        check_adjoint("Sin", &sin, &g, 1.0, &mut rng)?;
        let sat = propel::transforms::SinSat::new(d, indices, amplitudes).expect("gSat");
        check_adjoint("SinSat", &sat, &g, 1.0, &mut rng)?;
        let z = DVector::from_fn(d, |_, _| uniform(&mut rng, -1.0, 1.0));
        let sat = SaturatingCost::new(z, spd(&mut rng, d, 1.0)).expect("sat");
        check_adjoint("SaturatingCost", &sat, &g, 1.0, &mut rng)?;
        let target = DVector::from_fn(4, |_, _| uniform(&mut rng, -3.0, 3.0));
        let widths = (0..rng.random_range(1..4)).map(|_| uniform(&mut rng, 0.2, 1.5)).collect();
        let cp = TrigSaturatingCost::cart_pole(uniform(&mut rng, 0.3, 1.0), target, widths).expect("cp");
        let g4 = gaussian(&mut rng, 4, 0.5);
        check_adjoint("TrigSaturatingCost", &cp, &g4, 1.0, &mut rng)?;
    }

    #[test]
    fn likelihood_gradient_matches_dual_numbers(seed in any::<u64>()) {
        let mut rng = StdRng::seed_from_u64(seed);
        let d = rng.random_range(1..4);
        let n = rng.random_range(4..20);
        let (x, y, h) = data(&mut rng, n, d, 1);
        let theta: Vec<f64> = h.column(0).iter().copied().collect();
        let objective = propel::models::training::likelihood_and_gradient(&x, &y.column(0).into_owned(), &theta).expect("nlml");
        struct F<'a>(&'a DMatrix<f64>, DVector<f64>);
        impl propel::derivatives::VectorFn for F<'_> {
            fn eval<T: propel::scalar::Scalar>(&self, t: &[T]) -> propel::Result<Vec<T>> {
                Ok(vec![neg_log_likelihood_generic(&self.0.map(T::cst), &self.1.map(T::cst), t)?])
            }
        }
        let (v, j) = propel::derivatives::jacobian(&F(&x, y.column(0).into_owned()), &theta).expect("dual");
        prop_assert!((v[0] - objective.0).abs() <= 1e-10 * v[0].abs().max(1.0));
        rel_close("nlml gradient", &DMatrix::from_row_slice(1, theta.len(), &objective.1), &j, 1e-8)?;
    }
}

proptest! {
    #![proptest_config(config(16))]

    #[test]
    fn fitc_likelihood_gradient_matches_dual_numbers(seed in any::<u64>()) {
        use propel::models::fitc_training::{fitc_likelihood_and_gradient, fitc_neg_log_likelihood_dense};
        let mut rng = StdRng::seed_from_u64(seed);
        let d = rng.random_range(1..4);
        let n = rng.random_range(5..20);
        let np = rng.random_range(2..6);
        let (x, y, h) = data(&mut rng, n, d, 1);
        let z = DMatrix::from_fn(np, d, |_, _| uniform(&mut rng, -2.0, 2.0));
        let theta: Vec<f64> = h.column(0).iter().copied().collect();
        let y0 = y.column(0).into_owned();
        let (f, g, gz) = fitc_likelihood_and_gradient(&x, &y0, &theta, &z).expect("fitc nlml");
        struct F<'a>(&'a DMatrix<f64>, &'a DVector<f64>, usize);
        impl propel::derivatives::VectorFn for F<'_> {
            fn eval<T: propel::scalar::Scalar>(&self, p: &[T]) -> propel::Result<Vec<T>> {
                let d = self.0.ncols();
                let z = DMatrix::from_column_slice(self.2, d, &p[d + 2..]);
                Ok(vec![fitc_neg_log_likelihood_dense(&self.0.map(T::cst), &self.1.map(T::cst), &p[..d + 2], &z)?])
            }
        }
        let mut p = theta.clone();
        p.extend_from_slice(z.as_slice());
        let (v, j) = propel::derivatives::jacobian(&F(&x, &y0, np), &p).expect("dual");
        prop_assert!((v[0] - f).abs() <= 1e-8 * f.abs().max(1.0), "nlml {f} vs dense {}", v[0]);
        let mut ours = g.clone();
        ours.extend_from_slice(gz.as_slice());
        rel_close("FITC gradient", &DMatrix::from_row_slice(1, p.len(), &ours), &j, 1e-6)?;
    }
}

proptest! {
    #![proptest_config(config(64))]

    /// A sparse variational GP whose inducing inputs are the training inputs, with no
    /// ridge on K_mm and Titsias's optimal q(u) (then the exact posterior p(u | y)),
    /// is the full GP: the same moments under a Gaussian input by the fast path, the
    /// generic path and the parameter path, and the same point predictions, to 1e-8
    /// relative (the point variance relative to σ_f²).
    /// Signal-to-noise ratios σ_f/σ_n from e to e⁵ (K_mm's condition numbers up to
    /// ~1e12).
    #[test]
    fn svgp_at_the_data_with_exact_q_is_the_full_gp(seed in any::<u64>()) {
        use propel::models::svgp_bound::Inputs;
        let mut rng = StdRng::seed_from_u64(seed);
        let d = rng.random_range(1..4);
        let e = rng.random_range(1..3);
        let n = rng.random_range(4..12);
        let (x, y, mut h) = data(&mut rng, n, d, e);
        for a in 0..e {
            h[(d, a)] = uniform(&mut rng, 0.0, 2.0);
            h[(d + 1, a)] = uniform(&mut rng, -3.0, -1.0);
        }
        let full = Gp::new(x.clone(), y.clone(), h.clone()).expect("gp");
        let sparse = Svgp::optimal(Inputs::Points(&x), &y, h, x.clone(), 0.0).expect("svgp");
        let g = gaussian(&mut rng, d, 0.3);
        let col = |v: &DVector<f64>| DMatrix::from_column_slice(v.len(), 1, v.as_slice());
        let own = sparse.params();
        let paths = [
            ("fast", sparse.propagate(&g).expect("fast")),
            ("generic", sparse.moments::<f64>(g.mean(), g.cov()).expect("generic")),
            ("parameters", sparse.moments_with(&own, g.mean(), g.cov()).expect("parameters")),
        ];
        let want = full.propagate(&g).expect("full");
        for (path, got) in &paths {
            rel_close(&format!("{path} mean"), &col(&got.mean), &col(&want.mean), 1e-8)?;
            rel_close(&format!("{path} covariance"), &got.cov, &want.cov, 1e-8)?;
            rel_close(&format!("{path} input-output"), &got.io, &want.io, 1e-8)?;
        }
        let point = g.mean().map(|v| v + 0.2);
        let (ours, theirs) = (sparse.predict(&point).expect("svgp"), full.predict(&point).expect("gp"));
        rel_close("point mean", &col(&ours.0), &col(&theirs.0), 1e-8)?;
        // The latent variance σ_f² − kᵀWk cancels: its error is measured against σ_f².
        for a in 0..e {
            let sf2 = (2.0 * full.data().log_hyp[(d, a)]).exp();
            let err = (ours.1[a] - theirs.1[a]).abs() / sf2;
            prop_assert!(err <= 1e-8, "point variance {a}: {} vs {} (σ_f² = {sf2})", ours.1[a], theirs.1[a]);
        }
    }
}

proptest! {
    #![proptest_config(config(16))]

    /// Conditioning a GP on new points one at a time (the O(n²) extension) gives the
    /// GP built afresh on all the points: the same posterior weights, variance term
    /// and moments.
    #[test]
    fn conditioning_on_new_points_equals_a_fresh_gp(seed in any::<u64>()) {
        let mut rng = StdRng::seed_from_u64(seed);
        let d = rng.random_range(1..5);
        let e = rng.random_range(1..4);
        let n = rng.random_range(3..12);
        let more = rng.random_range(1..6);
        let (x, y, h) = data(&mut rng, n + more, d, e);
        let mut gp = Gp::new(x.rows(0, n).into_owned(), y.rows(0, n).into_owned(), h.clone()).expect("gp");
        for i in n..n + more {
            let (xi, yi): (Vec<f64>, Vec<f64>) = (x.row(i).iter().copied().collect(), y.row(i).iter().copied().collect());
            gp = gp.condition(&xi, &yi).expect("condition");
        }
        let fresh = Gp::new(x, y, h).expect("fresh gp");
        prop_assert_eq!(&gp.data().inputs, &fresh.data().inputs);
        for a in 0..e {
            rel_close("β", &DMatrix::from_column_slice(n + more, 1, gp.summary().beta[a].as_slice()), &DMatrix::from_column_slice(n + more, 1, fresh.summary().beta[a].as_slice()), 1e-8)?;
        }
        let g = gaussian(&mut rng, d, 0.3);
        let (ours, theirs) = (gp.propagate(&g).expect("moments"), fresh.propagate(&g).expect("moments"));
        rel_close("mean", &DMatrix::from_column_slice(e, 1, ours.mean.as_slice()), &DMatrix::from_column_slice(e, 1, theirs.mean.as_slice()), 1e-9)?;
        rel_close("covariance", &ours.cov, &theirs.cov, 1e-8)?;
        rel_close("input-output", &ours.io, &theirs.io, 1e-8)?;
    }

    /// A mean-only GP at its own parameters (weights solved once and kept) gives the
    /// moments and point values of the path that solves at parameters handed in.
    #[test]
    fn gp_mean_at_its_own_parameters_equals_the_parameter_path(seed in any::<u64>()) {
        use propel::node::Evaluate;
        let mut rng = StdRng::seed_from_u64(seed);
        let d = rng.random_range(1..5);
        let e = rng.random_range(1..4);
        let node = gp_mean(&mut rng, d, e);
        let g = gaussian(&mut rng, d, 0.3);
        let own = node.params();
        let (kept, solved) = (node.propagate(&g).expect("kept"), node.moments_with(&own, g.mean(), g.cov()).expect("solved"));
        rel_close("mean", &DMatrix::from_column_slice(e, 1, kept.mean.as_slice()), &DMatrix::from_column_slice(e, 1, solved.mean.as_slice()), 1e-12)?;
        // The covariance Σ β_iβ_jQ_ij − M_aM_b cancels (the weights of a small, nearly
        // singular Gram matrix are large), and the two paths sum it in different
        // orders: rounding reaches ~2e-12 of the largest entry on some cases.
        rel_close("covariance", &kept.cov, &solved.cov, 1e-11)?;
        rel_close("input-output", &kept.io, &solved.io, 1e-12)?;
        let x = g.mean().clone();
        let (kept, solved) = (node.evaluate(&x).expect("kept"), node.evaluate_with(&own, &x).expect("solved"));
        rel_close("point", &DMatrix::from_column_slice(e, 1, kept.mean.as_slice()), &DMatrix::from_column_slice(e, 1, solved.mean.as_slice()), 1e-12)?;
    }

    #[test]
    fn conditioning_rejects_bad_points(seed in any::<u64>()) {
        let mut rng = StdRng::seed_from_u64(seed);
        let d = rng.random_range(1..4);
        let e = rng.random_range(1..3);
        let g = gp(&mut rng, d, e);
        let x: Vec<f64> = g.data().inputs.row(0).iter().copied().collect();
        prop_assert!(g.condition(&x[..d - 1], &vec![0.0; e]).is_err());
        prop_assert!(g.condition(&x, &vec![0.0; e + 1]).is_err());
        prop_assert!(g.condition(&x, &vec![f64::NAN; e]).is_err());
    }
}

proptest! {
    #![proptest_config(config(12))]

    #[test]
    fn dual_derivatives_match_finite_differences(seed in any::<u64>()) {
        let mut rng = StdRng::seed_from_u64(seed);
        let d = rng.random_range(1..4);
        let e = rng.random_range(1..3);
        let g = gaussian(&mut rng, d, 0.3);
        check_fd("Gp", &gp(&mut rng, d, e), &g, true)?;
        check_fd("SparseGp", &sparse_gp(&mut rng, d, e), &g, true)?;
        check_fd("Svgp", &svgp(&mut rng, d, e), &g, true)?;
        check_fd("GpMean", &gp_mean(&mut rng, d, e), &g, true)?;
        check_fd("RbfPolicy", &rbf(&mut rng, d, e), &g, true)?;
        let sq = Squashed::new(rbf(&mut rng, d, e), amplitudes(&mut rng, e)).expect("squash");
        check_fd("Squashed", &sq, &g, true)?;
        let lin = LinearPolicy::new(DMatrix::from_fn(e, d, |_, _| uniform(&mut rng, -1.0, 1.0)), DVector::from_fn(e, |_, _| uniform(&mut rng, -1.0, 1.0))).expect("lin");
        check_fd("LinearPolicy", &lin, &g, true)?;
        let i = indices(&mut rng, d);
        let amp = amplitudes(&mut rng, i.len());
        check_fd("Sin", &Sin::new(d, i.clone(), amp.clone()).expect("sin"), &g, false)?;
        check_fd("Trig", &Trig::new(d, i.clone(), amp.clone()).expect("trig"), &g, false)?;
        check_fd("SinSat", &SinSat::new(d, i, amp).expect("sat"), &g, false)?;
        let z = DVector::from_fn(d, |_, _| uniform(&mut rng, -1.0, 1.0));
        check_fd("SaturatingCost", &SaturatingCost::new(z.clone(), spd(&mut rng, d, 1.0)).expect("c"), &g, false)?;
        check_fd("QuadraticCost", &QuadraticCost::new(z, spd(&mut rng, d, 1.0)).expect("c"), &g, false)?;
        let g4 = gaussian(&mut rng, 4, 0.3);
        let cp = TrigSaturatingCost::cart_pole(0.5, DVector::from_vec(vec![0.0, 0.0, 0.0, std::f64::consts::PI]), vec![0.25, 0.5]).expect("cp");
        check_fd("cart-pole cost", &cp, &g4, false)?;
        for phi in features(&mut rng, d) {
            check_fd("Blr", &blr(&mut rng, phi, e), &g, false)?;
        }
        check_fd("Ensemble", &ensemble(&mut rng, d, e), &g, false)?;
    }
}

proptest! {
    #![proptest_config(config(4))]

    #[test]
    fn exact_moments_match_monte_carlo(seed in any::<u64>()) {
        let mut rng = StdRng::seed_from_u64(seed);
        let d = rng.random_range(1..4);
        let e = rng.random_range(1..3);
        let g = gaussian(&mut rng, d, 0.3);
        let mc_seed = rng.random::<u64>();
        let full = gp(&mut rng, d, e);
        check_mc("Gp", &full, &g, mc_seed, |x, r| draw(full.predict(x).expect("predict"), r), 0.0)?;
        let sparse = sparse_gp(&mut rng, d, e);
        check_mc("SparseGp", &sparse, &g, mc_seed, |x, r| draw(sparse.predict(x).expect("predict"), r), 0.0)?;
        let variational = svgp(&mut rng, d, e);
        check_mc("Svgp", &variational, &g, mc_seed, |x, r| draw(variational.predict(x).expect("predict"), r), 0.0)?;
        let mean = gp_mean(&mut rng, d, e);
        let f = mean_fn(&mean, false);
        check_mc("GpMean", &mean, &g, mc_seed, f, propel::models::MEAN_ONLY_JITTER)?;
        let pol = rbf(&mut rng, d, e);
        let f = mean_fn(pol.gp(), true);
        check_mc("RbfPolicy", &pol, &g, mc_seed, f, propel::models::MEAN_ONLY_JITTER)?;
        let i = indices(&mut rng, d);
        let amp = amplitudes(&mut rng, i.len());
        let (ii, aa) = (i.clone(), amp.clone());
        check_mc("Sin", &Sin::new(d, i.clone(), amp.clone()).expect("sin"), &g, mc_seed,
            move |x, _| DVector::from_fn(ii.len(), |j, _| aa[j] * x[ii[j]].sin()), 0.0)?;
        let (ii, aa) = (i.clone(), amp.clone());
        check_mc("Trig", &Trig::new(d, i.clone(), amp.clone()).expect("trig"), &g, mc_seed,
            move |x, _| DVector::from_fn(2 * ii.len(), |j, _| {
                let v = x[ii[j / 2]];
                aa[j / 2] * if j % 2 == 0 { v.sin() } else { v.cos() }
            }), 0.0)?;
        let sat = SinSat::new(d, i, amp).expect("sat");
        let sat2 = sat.clone();
        check_mc("SinSat", &sat, &g, mc_seed, move |x, _| DVector::from_vec(sat2.eval(x.as_slice())), 0.0)?;
        let z = DVector::from_fn(d, |_, _| uniform(&mut rng, -1.0, 1.0));
        let c = SaturatingCost::new(z.clone(), spd(&mut rng, d, 1.0)).expect("c");
        let c2 = c.clone();
        check_mc("SaturatingCost", &c, &g, mc_seed, move |x, _| DVector::from_element(1, c2.eval(x)), 0.0)?;
        let q = QuadraticCost::new(z, spd(&mut rng, d, 1.0)).expect("q");
        let q2 = q.clone();
        check_mc("QuadraticCost", &q, &g, mc_seed, move |x, _| {
            let r = x - &q2.target;
            DVector::from_element(1, r.dot(&(&q2.weight * &r)))
        }, 0.0)?;
        // Given x the outputs are independent N(μ_aᵀφ, φᵀΣ_aφ): the weight uncertainty.
        for phi in features(&mut rng, d) {
            let model = blr(&mut rng, phi, e);
            check_mc("Blr", &model, &g, mc_seed, |x, r| {
                let p = model.evaluate(x).expect("evaluate");
                draw((p.mean, p.variance.expect("variance")), r)
            }, 0.0)?;
        }
        // The mixture: a member drawn per sample, then its output.
        let ens = ensemble(&mut rng, d, e);
        check_mc("Ensemble", &ens, &g, mc_seed, |x, r| {
            let k = r.random_range(0..ens.members().len());
            let p = ens.members()[k].evaluate(x).expect("evaluate");
            draw((p.mean, p.variance.expect("variance")), r)
        }, 0.0)?;
    }
}

#[test]
fn bad_inputs_give_typed_errors() {
    use propel::Error;
    let mut rng = StdRng::seed_from_u64(1);
    let model = gp(&mut rng, 2, 1);
    let g3 = gaussian(&mut rng, 3, 0.5);
    assert!(matches!(
        model.propagate(&g3),
        Err(Error::DimensionMismatch { .. })
    ));
    let (x, y, h) = data(&mut rng, 5, 2, 1);
    let mut bad = x.clone();
    bad[(1, 1)] = f64::NAN;
    assert!(matches!(
        Gp::new(bad, y.clone(), h.clone()),
        Err(Error::NonFinite { .. })
    ));
    let mut inf = y.clone();
    inf[(0, 0)] = f64::INFINITY;
    assert!(matches!(
        Gp::fit(x.clone(), inf, &Default::default()),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        Gp::new(x.clone(), y.clone(), DMatrix::zeros(3, 1)),
        Err(Error::DimensionMismatch { .. })
    ));
    let nan_cov = DMatrix::from_row_slice(2, 2, &[1.0, f64::NAN, f64::NAN, 1.0]);
    assert!(matches!(
        Gaussian::new(DVector::zeros(2), nan_cov),
        Err(Error::NonFinite { .. })
    ));
    let indefinite = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
    assert!(matches!(
        Gaussian::new(DVector::zeros(2), indefinite),
        Err(Error::NotPositiveSemiDefinite { .. })
    ));
    // Duplicate training inputs with zero noise: singular kernel matrix, jitter escalation.
    let xd = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
    let yd = DMatrix::from_row_slice(3, 1, &[1.0, 1.0, 0.0]);
    let hd = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, -40.0]);
    let model = Gp::new(xd, yd, hd).expect("jitter rescues a duplicated input");
    assert!(model.jitter() > 0.0);
    // Inducing inputs of the wrong dimension.
    let z = vec![DMatrix::zeros(2, 3)];
    assert!(matches!(
        SparseGp::new(x, y, h, z),
        Err(Error::DimensionMismatch { .. })
    ));
}

/// JSON round trip of a value.
/// y = k·x with k a parameter, whose hand adjoint (wrongly) never covers k: a plan
/// that marks it must refuse to return a gradient rather than a zero.
#[derive(Debug)]
struct ForgetfulScale;

impl Node for ForgetfulScale {
    fn name(&self) -> &'static str {
        "ForgetfulScale"
    }
    fn input_dim(&self) -> usize {
        1
    }
    fn output_dim(&self) -> usize {
        1
    }
    fn params(&self) -> Vec<f64> {
        vec![0.9]
    }
}

impl ExactMoments for ForgetfulScale {
    fn moments_with<T: propel::scalar::Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> propel::Result<Moments<T>> {
        propel::node::check_input(self, Some(p), m, s)?;
        Ok(Moments {
            mean: m * p[0],
            cov: s * (p[0] * p[0]),
            io: DMatrix::from_element(1, 1, p[0]),
        })
    }

    fn moments_with_adjoint(
        &self,
        _params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<propel::Result<Box<dyn propel::derivatives::MomentAdjoint>>> {
        let dense = propel::derivatives::moment_jacobian_at(self, input.mean(), input.cov(), None);
        Some(dense.map(|j| Box::new(j) as Box<dyn propel::derivatives::MomentAdjoint>))
    }
}

impl Evaluate for ForgetfulScale {
    fn evaluate_with<T: propel::scalar::Scalar>(
        &self,
        p: &[T],
        x: &DVector<T>,
    ) -> propel::Result<propel::node::Prediction<T>> {
        Ok(propel::node::Prediction::point(x * p[0]))
    }
}

/// The places issue 14 found by reading the code, each now a typed error: layout
/// indices, ragged checkpoint rows (unit test in `transitions.rs`), the integrator's
/// state length, the fantasy sampler's input width, flattened moments and packed
/// triangles of the wrong length, and a marked node whose adjoint lacks its
/// parameters.
#[test]
fn unchecked_places_found_by_reading_give_typed_errors() {
    use propel::Error;
    use propel::graph::{GraphBuilder, PilcoLayout, Strategy, pilco_graph};
    let mut layout = PilcoLayout::cart_pole();
    layout.angles = vec![7];
    assert!(matches!(
        layout.augment(&[0.0; 4]),
        Err(Error::InvalidArgument { .. })
    ));
    let layout = PilcoLayout::cart_pole();
    assert!(matches!(
        layout.augment(&[0.0; 3]),
        Err(Error::DimensionMismatch { .. })
    ));
    let mut far = PilcoLayout::cart_pole();
    far.differences.push(4);
    let mut rng = StdRng::seed_from_u64(3);
    let policy = rbf(&mut rng, 5, 1);
    let dynamics = gp(&mut rng, 6, 4);
    let cost = SaturatingCost::new(DVector::zeros(4), DMatrix::identity(4, 4)).expect("cost");
    assert!(matches!(
        pilco_graph(&far, policy, dynamics.clone(), cost),
        Err(Error::InvalidArgument { .. })
    ));
    let cp = propel::env::CartPole::default();
    assert!(matches!(
        propel::env::rk4_step(&cp, &[0.0; 3], &[0.0], 0.1, 10),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(propel::env::rk4_step(&cp, &[0.0; 4], &[0.0], f64::NAN, 10).is_err());
    use propel::models::fantasy::{FunctionSampler, GpFantasySampler};
    let mut sampler = GpFantasySampler::<f64>::new(dynamics.summary().clone(), 2).expect("sampler");
    assert!(matches!(
        sampler.draw(&DMatrix::zeros(2, 5), &DMatrix::zeros(2, 4)),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(
        sampler
            .draw(&DMatrix::zeros(2, 6), &DMatrix::zeros(2, 4))
            .is_ok()
    );
    assert!(Moments::<f64>::unflatten(&[0.0; 5], 2, 1).is_err());
    assert!(Moments::<f64>::unflatten(&[0.0; 4], 2, 1).is_ok());
    assert!(propel::derivatives::unpack_lower(&[0.0; 2], 2).is_err());
    let (cols, io) = (DMatrix::<f64>::zeros(2, 1), DMatrix::<f64>::zeros(1, 1));
    let joint = (DVector::<f64>::zeros(3), DMatrix::<f64>::zeros(3, 3));
    assert!(propel::belief::append_adjoint(&cols, &io, &[1], &joint.0, &joint.1).is_ok());
    assert!(propel::belief::append_adjoint(&cols, &io, &[2], &joint.0, &joint.1).is_err());
    assert!(
        propel::belief::append_adjoint(&cols, &io, &[1], &joint.0, &DMatrix::zeros(2, 2)).is_err()
    );
    // A marked node whose adjoint has no parameter entries.
    let mut g = GraphBuilder::new(1);
    let x = g.state();
    let y = g.node("scale", ForgetfulScale, &x).expect("node");
    g.set_next_state(&y).expect("next");
    g.cost(
        "cost",
        SaturatingCost::new(DVector::zeros(1), DMatrix::identity(1, 1)).expect("c"),
        &y,
    )
    .expect("cost");
    g.mark("scale").expect("mark");
    let plan = g.compile(&[Strategy::Exact]).expect("plan");
    let x0 =
        Gaussian::new(DVector::from_element(1, 1.0), DMatrix::identity(1, 1) * 0.1).expect("x0");
    let err = plan.rollout_with_gradient(&x0, 3).unwrap_err();
    assert!(err.to_string().contains("scale"), "{err}");
}

fn round_trip<T: serde::Serialize + serde::de::DeserializeOwned>(v: &T) -> T {
    serde_json::from_str(&serde_json::to_string(v).expect("serialise")).expect("deserialise")
}

#[test]
fn models_policies_and_configs_round_trip_through_serde() {
    let mut rng = StdRng::seed_from_u64(3);
    let g = gaussian(&mut rng, 2, 0.5);
    assert_eq!(round_trip(&g), g);
    let full = gp(&mut rng, 2, 2);
    let back = round_trip(&full);
    assert_eq!(back.data(), full.data());
    assert_eq!(
        back.propagate(&g).expect("moments"),
        full.propagate(&g).expect("moments")
    );
    let sparse = sparse_gp(&mut rng, 2, 2);
    let back = round_trip(&sparse);
    assert_eq!(back.data(), sparse.data());
    assert_eq!(
        back.propagate(&g).expect("moments"),
        sparse.propagate(&g).expect("moments")
    );
    let variational = svgp(&mut rng, 2, 2);
    let back = round_trip(&variational);
    assert_eq!(back.data(), variational.data());
    assert_eq!(
        back.propagate(&g).expect("moments"),
        variational.propagate(&g).expect("moments")
    );
    let mean = gp_mean(&mut rng, 2, 1);
    assert_eq!(round_trip(&mean), mean);
    let pol = Squashed::new(rbf(&mut rng, 2, 1), vec![3.0]).expect("policy");
    assert_eq!(round_trip(&pol), pol);
    let lin = LinearPolicy::new(
        DMatrix::from_element(1, 2, 0.3),
        DVector::from_element(1, 0.1),
    )
    .expect("lin");
    assert_eq!(round_trip(&lin), lin);
    let trig = Trig::new(2, vec![1], vec![1.0]).expect("trig");
    assert_eq!(round_trip(&trig), trig);
    let sin = Sin::new(2, vec![0], vec![2.0]).expect("sin");
    assert_eq!(round_trip(&sin), sin);
    let sat = SinSat::new(2, vec![1], vec![2.0]).expect("sat");
    assert_eq!(round_trip(&sat), sat);
    let c = SaturatingCost::new(DVector::zeros(2), DMatrix::identity(2, 2)).expect("cost");
    assert_eq!(round_trip(&c), c);
    let q = QuadraticCost::new(DVector::zeros(2), DMatrix::identity(2, 2)).expect("cost");
    assert_eq!(round_trip(&q), q);
    let cp = TrigSaturatingCost::cart_pole(0.5, DVector::zeros(4), vec![0.25]).expect("cost");
    assert_eq!(round_trip(&cp), cp);
    let opts = propel::models::TrainingOptions::default();
    assert_eq!(round_trip(&opts), opts);
    // A corrupted model is rejected on load, not accepted.
    let mut text = serde_json::to_string(&full).expect("serialise");
    text = text.replacen("\"log_hyp\":[", "\"log_hyp\":[1e999,", 1);
    assert!(serde_json::from_str::<Gp>(&text).is_err());
}
