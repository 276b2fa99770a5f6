//! Moments against Monte Carlo: the mean, covariance and input–output covariance a
//! node (or any strategy) predicts for y = f(x), x ~ N(m, S), against N samples, each
//! within a Bonferroni-corrected 3σ bound.

use super::report::CheckReport;
use crate::belief::{Gaussian, Moments};
use crate::error::{Error, Result};
use nalgebra::DVector;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use statrs::distribution::{ContinuousCDF, Normal};

/// Settings of [`check_monte_carlo`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonteCarlo {
    /// Samples drawn (split over 16 batches that run in parallel).
    pub samples: usize,
    /// Seed of the samples (and of the RNG `f` is handed).
    pub seed: u64,
    /// The chance that a correct node fails the whole check: split over the entries
    /// compared (Bonferroni), 0.0027 = the 3σ rate.
    pub false_alarm: f64,
    /// Added to every sampled variance: a deterministic jitter the node adds to its
    /// predicted variances (the mean-only GP's), which samples of f cannot show.
    pub variance_offset: f64,
}

impl Default for MonteCarlo {
    /// 100 000 samples, seed 0, the 3σ false-alarm rate, no offset.
    fn default() -> Self {
        MonteCarlo {
            samples: 100_000,
            seed: 0,
            false_alarm: 0.0027,
            variance_offset: 0.0,
        }
    }
}

const BATCHES: usize = 16;

/// `exact` (E\[y\], Cov\[y\] and C with Cov\[x, y\] = S·C) against the sample moments of
/// y = f(x) for x ~ `input`; f may draw its own noise from the RNG it is handed (a
/// GP's predictive noise, a member of an ensemble). Every entry's tolerance is its
/// standard error times the two-sided normal quantile of false_alarm / (2·entries).
///
/// ```
/// use nalgebra::{DVector, dmatrix, dvector};
/// use propel::belief::Gaussian;
/// use propel::node::ExactMoments;
/// use propel::testing::{MonteCarlo, check_monte_carlo};
/// use propel::transforms::Sin;
/// let sin = Sin::new(2, vec![1], vec![2.0])?;
/// let g = Gaussian::new(dvector![0.3, -0.2], dmatrix![0.2, 0.05; 0.05, 0.1])?;
/// let f = |x: &DVector<f64>, _: &mut _| Ok(DVector::from_element(1, 2.0 * x[1].sin()));
/// check_monte_carlo("Sin", &sin.propagate(&g)?, &g, f, &MonteCarlo::default())?.ensure()?;
/// # Ok::<(), propel::Error>(())
/// ```
pub fn check_monte_carlo<F>(
    name: &str,
    exact: &Moments<f64>,
    input: &Gaussian,
    f: F,
    mc: &MonteCarlo,
) -> Result<CheckReport>
where
    F: Fn(&DVector<f64>, &mut StdRng) -> Result<DVector<f64>> + Sync,
{
    let d = input.dim();
    let e = exact.mean.len();
    if exact.io.shape() != (d, e) || exact.cov.shape() != (e, e) {
        return Err(Error::dims(
            format!("{name}: moments against the input (entries of C)"),
            d * e,
            exact.io.len(),
        ));
    }
    if mc.samples < 2 * BATCHES {
        return Err(Error::invalid(
            "samples",
            format!("{} is too few for standard errors", mc.samples),
        ));
    }
    let l = crate::linalg::JitteredCholesky::factor("Monte Carlo input", input.cov())?.factor_l();
    let w = d + e;
    let per = mc.samples / BATCHES;
    let batches: Vec<Vec<f64>> = (0..BATCHES)
        .into_par_iter()
        .map(|b| {
            let mut rng = StdRng::seed_from_u64(mc.seed ^ ((b as u64 + 1) * 0x9E37_79B9_7F4A_7C15));
            let mut out = Vec::with_capacity(per * w);
            for _ in 0..per {
                let z = DVector::from_fn(d, |_, _| StandardNormal.sample(&mut rng));
                let x = input.mean() + &l * z;
                let y = f(&x, &mut rng)?;
                if y.len() != e {
                    return Err(Error::dims(format!("{name}: f(x)"), e, y.len()));
                }
                out.extend(x.iter().chain(y.iter()));
            }
            Ok(out)
        })
        .collect::<Result<_>>()?;
    let all: Vec<&[f64]> = batches.iter().flat_map(|s| s.chunks(w)).collect();
    let n = all.len() as f64;
    let mean: Vec<f64> = (0..w)
        .map(|k| all.iter().map(|z| z[k]).sum::<f64>() / n)
        .collect();
    // The centred product of z_k and z_l: its mean and standard error.
    let moment = |k: usize, l: usize| -> (f64, f64) {
        let v: Vec<f64> = all
            .iter()
            .map(|z| (z[k] - mean[k]) * (z[l] - mean[l]))
            .collect();
        let mu = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mu) * (x - mu)).sum::<f64>() / (n - 1.0);
        (mu, (var / n).sqrt())
    };
    // (name, Monte Carlo, predicted, standard error)
    let mut entries: Vec<(String, f64, f64, f64)> = Vec::new();
    let cross = input.cov() * &exact.io;
    for a in 0..e {
        let (var, _) = moment(d + a, d + a);
        entries.push((
            format!("E[y{a}]"),
            mean[d + a],
            exact.mean[a],
            (var / n).sqrt(),
        ));
        for b in 0..=a {
            let (c, se) = moment(d + a, d + b);
            let offset = if a == b { mc.variance_offset } else { 0.0 };
            entries.push((format!("Cov[y{a},y{b}]"), c + offset, exact.cov[(a, b)], se));
        }
        for k in 0..d {
            let (c, se) = moment(k, d + a);
            entries.push((format!("Cov[x{k},y{a}]"), c, cross[(k, a)], se));
        }
    }
    let normal = Normal::standard();
    let z = normal.inverse_cdf(1.0 - mc.false_alarm / (2.0 * entries.len() as f64));
    let mut report = CheckReport::new(
        format!("Monte Carlo moments of {name} ({} samples)", per * BATCHES),
        Some(mc.seed),
    );
    for (what, sampled, predicted, se) in entries {
        report.compare(|| what, predicted, sampled, (z * se).max(1e-12));
    }
    Ok(report)
}
