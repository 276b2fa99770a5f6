//! proptest strategies for the inputs of propagation tests: SPD covariances with a
//! chosen condition number, Gaussians, batches of input points and linear-Gaussian
//! graphs; and the plain generators behind them, for tests that draw from their own
//! RNG.

use super::LinearGaussian;
use crate::belief::Gaussian;
use crate::graph::Strategy as Propagation;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

/// A random D×D SPD matrix with largest eigenvalue `scale` and condition number
/// exactly `condition` (≥ 1; eigenvalues log-uniform between, the extremes always
/// present for D ≥ 2) in a random orthonormal basis.
pub fn random_spd(rng: &mut StdRng, d: usize, scale: f64, condition: f64) -> DMatrix<f64> {
    let condition = condition.max(1.0);
    let a = DMatrix::from_fn(d, d, |_, _| -> f64 { StandardNormal.sample(rng) });
    let q = a.qr().q();
    let eig = DVector::from_fn(d, |i, _| {
        let u = match (i, d) {
            (0, _) => 0.0,
            (1, _) => 1.0,
            _ => rng.random_range(0.0..1.0),
        };
        scale * condition.powf(-u)
    });
    let mut s = &q * DMatrix::from_diagonal(&eig) * q.transpose();
    crate::linalg::symmetrise(&mut s);
    s
}

/// A Gaussian with mean entries uniform in (−1, 1) and a [`random_spd`] covariance.
pub fn random_gaussian(rng: &mut StdRng, d: usize, scale: f64, condition: f64) -> Gaussian {
    let m = DVector::from_fn(d, |_, _| rng.random_range(-1.0..1.0));
    Gaussian::new_unchecked(m, random_spd(rng, d, scale, condition))
}

/// Strategy: [`random_spd`] from a drawn seed.
pub fn spd(d: usize, scale: f64, condition: f64) -> impl Strategy<Value = DMatrix<f64>> {
    any::<u64>()
        .prop_map(move |seed| random_spd(&mut StdRng::seed_from_u64(seed), d, scale, condition))
}

/// Strategy: [`random_gaussian`] from a drawn seed.
pub fn gaussian(d: usize, scale: f64, condition: f64) -> impl Strategy<Value = Gaussian> {
    any::<u64>().prop_map(move |seed| {
        random_gaussian(&mut StdRng::seed_from_u64(seed), d, scale, condition)
    })
}

/// Strategy: n×d input points with entries uniform in [lo, hi).
pub fn input_batch(n: usize, d: usize, lo: f64, hi: f64) -> impl Strategy<Value = DMatrix<f64>> {
    proptest::collection::vec(lo..hi, n * d).prop_map(move |v| DMatrix::from_vec(n, d, v))
}

/// Strategy: a [`LinearGaussian::random`] graph under `propagation`, with a
/// [`random_gaussian`] initial state (scale 0.5, condition number up to 100).
pub fn linear_gaussian(
    propagation: Propagation,
) -> impl Strategy<Value = (LinearGaussian, Gaussian)> {
    any::<u64>().prop_filter_map("the graph compiles", move |seed| {
        let mut rng = StdRng::seed_from_u64(seed);
        let graph = LinearGaussian::random(&mut rng, propagation).ok()?;
        let x0 = random_gaussian(&mut rng, graph.a.nrows(), 0.5, 100.0);
        Some((graph, x0))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_condition_number_is_the_one_asked_for() {
        let mut rng = StdRng::seed_from_u64(5);
        for d in 2..6 {
            let s = random_spd(&mut rng, d, 2.0, 1e4);
            let eig = s.symmetric_eigenvalues();
            let kappa = eig.max() / eig.min();
            assert!((kappa / 1e4 - 1.0).abs() < 1e-6, "d {d}: κ {kappa}");
            assert!((eig.max() - 2.0).abs() < 1e-9);
        }
    }
}
