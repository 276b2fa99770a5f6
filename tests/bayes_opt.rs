//! Bayesian optimisation against numbers it did not compute itself: the acquisition
//! functions against their closed forms on a one-dimensional GP written out here,
//! noisy expected improvement against plain Monte Carlo of its definition, and the
//! whole loop on the Branin function.

use nalgebra::{DMatrix, DVector};
use propel::bayesopt::{Acquisition, AcquisitionFunction, ParamBox, Surrogate};
use propel::learning::{BayesOpt, BayesOptConfig, Outcome, Runner, Silent};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::PI;

const X: [f64; 6] = [0.05, 0.2, 0.35, 0.6, 0.7, 0.95];
const Y: [f64; 6] = [1.3, 0.2, -0.4, 0.9, 0.1, 2.0];

fn phi(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * PI).sqrt()
}

fn cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

/// The 1-D GP written out: k(a, b) = σ_f² exp(−(a − b)²/2ℓ²).
struct Gp1 {
    ell: f64,
    sf2: f64,
    sn2: f64,
    y: DVector<f64>,
}

impl Gp1 {
    fn k(&self, a: f64, b: f64) -> f64 {
        self.sf2 * (-(a - b).powi(2) / (2.0 * self.ell * self.ell)).exp()
    }
    fn noisy_gram_inverse(&self) -> DMatrix<f64> {
        let k = DMatrix::from_fn(6, 6, |i, j| {
            self.k(X[i], X[j]) + if i == j { self.sn2 } else { 0.0 }
        });
        k.try_inverse().unwrap()
    }
    /// μ, μ′, v, v′ at x.
    fn at(&self, x: f64) -> (f64, f64, f64, f64) {
        let inv = self.noisy_gram_inverse();
        let kx = DVector::from_fn(6, |i, _| self.k(x, X[i]));
        let dk = DVector::from_fn(6, |i, _| -(x - X[i]) / (self.ell * self.ell) * kx[i]);
        let alpha = &inv * &self.y;
        let ik = &inv * &kx;
        (
            kx.dot(&alpha),
            dk.dot(&alpha),
            self.sf2 - kx.dot(&ik),
            -2.0 * dk.dot(&ik),
        )
    }
}

fn setup(log_sn: f64) -> (Surrogate, Gp1) {
    let u: Vec<Vec<f64>> = X.iter().map(|&x| vec![x]).collect();
    let hyp = [(0.15f64).ln(), (1.2f64).ln(), log_sn];
    let s = Surrogate::with_log_hyp(&u, &Y, &hyp).unwrap();
    let gp = Gp1 {
        ell: 0.15,
        sf2: 1.44,
        sn2: (2.0 * log_sn).exp(),
        y: DVector::from_column_slice(s.targets()),
    };
    (s, gp)
}

#[test]
fn expected_improvement_and_the_confidence_bound_equal_their_closed_forms() {
    let (s, gp) = setup((0.05f64).ln());
    let best = s.targets().iter().copied().fold(f64::INFINITY, f64::min);
    let mut rng = StdRng::seed_from_u64(0);
    let ei = AcquisitionFunction::new(Acquisition::ExpectedImprovement, &s, &mut rng).unwrap();
    let kappa = 1.7;
    let ucb = AcquisitionFunction::new(Acquisition::UpperConfidenceBound { kappa }, &s, &mut rng)
        .unwrap();
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-10 * (1.0 + b.abs());
    for x in [0.0, 0.12, 0.3, 0.35, 0.47, 0.81, 1.0] {
        let (m, dm, v, dv) = gp.at(x);
        let sd = v.sqrt();
        let dsd = dv / (2.0 * sd);
        let z = (best - m) / sd;
        let ei_ref = (best - m) * cdf(z) + sd * phi(z);
        let dei_ref = -cdf(z) * dm + phi(z) * dsd;
        let (a, g) = ei.value_and_gradient(&[x]).unwrap();
        assert!(
            close(a, ei_ref) && close(g[0], dei_ref),
            "EI at {x}: {a} {} vs {ei_ref} {dei_ref}",
            g[0]
        );
        let (a, g) = ucb.value_and_gradient(&[x]).unwrap();
        assert!(
            close(a, -m + kappa * sd) && close(g[0], -dm + kappa * dsd),
            "UCB at {x}"
        );
    }
}

#[test]
fn noisy_expected_improvement_agrees_with_monte_carlo_of_its_definition() {
    let (s, gp) = setup((0.4f64).ln());
    let draws = 400_000;
    let mut rng = StdRng::seed_from_u64(11);
    let nei = AcquisitionFunction::new(
        Acquisition::NoisyExpectedImprovement { samples: draws },
        &s,
        &mut rng,
    )
    .unwrap();
    let inv = gp.noisy_gram_inverse();
    for x in [0.25, 0.3, 0.45] {
        // the joint posterior of (f(X), f(x))
        let pts: Vec<f64> = X.iter().copied().chain([x]).collect();
        let prior = DMatrix::from_fn(7, 7, |i, j| gp.k(pts[i], pts[j]));
        let cross = DMatrix::from_fn(7, 6, |i, j| gp.k(pts[i], X[j]));
        let mean = &cross * (&inv * &gp.y);
        let cov = &prior - &cross * &inv * cross.transpose();
        let l = (cov + DMatrix::identity(7, 7) * 1e-12)
            .cholesky()
            .unwrap()
            .l();
        let n = 1_000_000;
        let (mut sum, mut sum2) = (0.0, 0.0);
        for _ in 0..n {
            let z = DVector::from_fn(7, |_, _| StandardNormal.sample(&mut rng));
            let f = &mean + &l * z;
            let best = f.rows(0, 6).min();
            let i = (best - f[6]).max(0.0);
            sum += i;
            sum2 += i * i;
        }
        let mc = sum / n as f64;
        let sd = (sum2 / n as f64 - mc * mc).sqrt();
        let tol = 4.0 * sd * (1.0 / n as f64 + 1.0 / draws as f64).sqrt();
        let value = nei.value(&[x]).unwrap();
        assert!(
            (value - mc).abs() < tol,
            "NEI at {x}: {value} vs Monte Carlo {mc} ± {tol}"
        );
    }
}

/// Branin on [−5, 10] × [0, 15]: minimum 0.397887 (three of them), range ≈ 308.
fn branin(t: &[f64]) -> f64 {
    let (a, b, c) = (1.0, 5.1 / (4.0 * PI * PI), 5.0 / PI);
    let (r, s, tt) = (6.0, 10.0, 1.0 / (8.0 * PI));
    a * (t[1] - b * t[0] * t[0] + c * t[0] - r).powi(2) + s * (1.0 - tt) * t[0].cos() + s
}

#[test]
fn the_loop_finds_the_branin_minimum_within_one_percent_of_its_range() {
    let space = ParamBox::new(vec![-5.0, 0.0], vec![10.0, 15.0]).unwrap();
    // the range over the box, from a fine grid
    let mut top = f64::NEG_INFINITY;
    for i in 0..=300 {
        for j in 0..=300 {
            top = top.max(branin(&[-5.0 + 0.05 * i as f64, 0.05 * j as f64]));
        }
    }
    let minimum = 0.397_887;
    let target = minimum + 0.01 * (top - minimum);
    let mut needed = Vec::new();
    for seed in 1..=10 {
        let experiment = |t: &[f64], _: &mut StdRng| {
            let cost = branin(t);
            Ok(Outcome {
                cost,
                solved: cost <= target,
                episode: None,
            })
        };
        let config = BayesOptConfig {
            acquisition: Acquisition::ExpectedImprovement,
            ..BayesOptConfig::default()
        };
        let mut bo = BayesOpt::new(space.clone(), experiment, config);
        let mut runner = Runner::new(seed, 59);
        runner.stop_when_solved = true;
        runner.run(&mut bo, &mut Silent).unwrap();
        needed.push(
            bo.observations()
                .iter()
                .position(|o| o.solved)
                .map_or(usize::MAX, |k| k + 1),
        );
    }
    needed.sort();
    let median = needed[4].max(needed[5]);
    assert!(
        median <= 60,
        "evaluations to within 1 % of the range, seeds 1–10: {needed:?}"
    );
    eprintln!("Branin: evaluations to within 1 % of the range, seeds 1–10 (sorted): {needed:?}");
}

#[test]
fn bad_settings_and_data_are_errors_not_panics() {
    let (s, _) = setup((0.05f64).ln());
    let mut rng = StdRng::seed_from_u64(0);
    for bad in [
        Acquisition::UpperConfidenceBound { kappa: -1.0 },
        Acquisition::UpperConfidenceBound { kappa: f64::NAN },
        Acquisition::NoisyExpectedImprovement { samples: 0 },
    ] {
        assert!(
            AcquisitionFunction::new(bad, &s, &mut rng).is_err(),
            "{bad:?}"
        );
    }
    let ei = AcquisitionFunction::new(Acquisition::ExpectedImprovement, &s, &mut rng).unwrap();
    assert!(ei.value_and_gradient(&[0.1, 0.2]).is_err());
    assert!(ei.value_and_gradient(&[f64::NAN]).is_err());
    let opts = propel::models::TrainingOptions::default();
    assert!(Surrogate::fit(&[], &[], None, &opts).is_err());
    assert!(Surrogate::fit(&[vec![0.1], vec![0.2]], &[1.0], None, &opts).is_err());
    assert!(Surrogate::fit(&[vec![0.1], vec![0.2, 0.3]], &[1.0, 2.0], None, &opts).is_err());
    assert!(Surrogate::fit(&[vec![0.1], vec![0.2]], &[1.0, f64::INFINITY], None, &opts).is_err());
    assert!(Surrogate::fit(&[vec![0.1], vec![0.2]], &[1.0, 2.0], Some(&[0.0]), &opts).is_err());
    assert!(ParamBox::new(vec![0.0, 1.0], vec![1.0, f64::NAN]).is_err());
    assert!(ParamBox::new(vec![], vec![]).is_err());
}

#[test]
fn a_resumed_run_continues_exactly() {
    let space = ParamBox::new(vec![-5.0, 0.0], vec![10.0, 15.0]).unwrap();
    let noisy = |t: &[f64], rng: &mut StdRng| {
        let e: f64 = StandardNormal.sample(rng);
        Ok(Outcome {
            cost: branin(t) + e,
            solved: false,
            episode: None,
        })
    };
    let dir = std::env::temp_dir().join(format!("propel-bo-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut whole = BayesOpt::new(space.clone(), noisy, BayesOptConfig::default());
    Runner::new(3, 11).run(&mut whole, &mut Silent).unwrap();
    let mut first = BayesOpt::new(space.clone(), noisy, BayesOptConfig::default());
    let mut runner = Runner::new(3, 6);
    runner.checkpoint_dir = Some(dir.clone());
    runner.run(&mut first, &mut Silent).unwrap();
    let saved = Runner::load(&dir).unwrap();
    let mut rest = BayesOpt::new(space, noisy, BayesOptConfig::default());
    Runner {
        trials: 11,
        ..runner
    }
    .resume(&mut rest, &mut Silent, saved)
    .unwrap();
    assert_eq!(rest.observations(), whole.observations());
    assert_eq!(rest.incumbents(), whole.incumbents());
    let _ = std::fs::remove_dir_all(&dir);
}
