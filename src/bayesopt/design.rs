//! Space-filling initial designs in the unit cube.

use crate::error::{Error, Result};
use rand::seq::SliceRandom;
use rand::{Rng, RngExt};

/// A Latin-hypercube design of `n` points in the unit cube [0, 1]^`dim`: every one of
/// the n equal slices of every axis holds exactly one point (at a random place inside
/// it). Of `candidates` such designs the one whose closest pair of points is farthest
/// apart is returned (maximin), which avoids the near-diagonal designs a single draw
/// sometimes gives.
///
/// ```
/// use propel::bayesopt::latin_hypercube;
/// use rand::SeedableRng;
/// let d = latin_hypercube(8, 3, 10, &mut rand::rngs::StdRng::seed_from_u64(1)).unwrap();
/// for k in 0..3 {
///     let mut slices: Vec<usize> = d.iter().map(|x| (x[k] * 8.0) as usize).collect();
///     slices.sort();
///     assert_eq!(slices, (0..8).collect::<Vec<_>>());
/// }
/// ```
pub fn latin_hypercube<R: Rng + ?Sized>(
    n: usize,
    dim: usize,
    candidates: usize,
    rng: &mut R,
) -> Result<Vec<Vec<f64>>> {
    if n == 0 || dim == 0 || candidates == 0 {
        return Err(Error::invalid(
            "Latin hypercube",
            format!(
                "needs at least one point, dimension and candidate, got {n}, {dim}, {candidates}"
            ),
        ));
    }
    let mut best: Option<(f64, Vec<Vec<f64>>)> = None;
    for _ in 0..candidates {
        let design = one_design(n, dim, rng);
        let spread = min_distance2(&design);
        if best.as_ref().is_none_or(|(s, _)| spread > *s) {
            best = Some((spread, design));
        }
    }
    Ok(best.map(|(_, d)| d).unwrap_or_default())
}

fn one_design<R: Rng + ?Sized>(n: usize, dim: usize, rng: &mut R) -> Vec<Vec<f64>> {
    let mut points = vec![vec![0.0; dim]; n];
    let mut slices: Vec<usize> = (0..n).collect();
    for k in 0..dim {
        slices.shuffle(rng);
        for (p, &s) in points.iter_mut().zip(&slices) {
            p[k] = (s as f64 + rng.random::<f64>()) / n as f64;
        }
    }
    points
}

/// The smallest squared distance between two points (infinite for one point).
fn min_distance2(points: &[Vec<f64>]) -> f64 {
    let mut best = f64::INFINITY;
    for (i, a) in points.iter().enumerate() {
        for b in &points[i + 1..] {
            let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
            best = best.min(d);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn maximin_spreads_points_at_least_as_well_as_one_draw() {
        let single = latin_hypercube(10, 2, 1, &mut rand::rngs::StdRng::seed_from_u64(3)).unwrap();
        let chosen = latin_hypercube(10, 2, 50, &mut rand::rngs::StdRng::seed_from_u64(3)).unwrap();
        assert!(min_distance2(&chosen) >= min_distance2(&single));
        assert!(chosen.iter().flatten().all(|&x| (0.0..1.0).contains(&x)));
    }

    #[test]
    fn empty_requests_are_errors() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        assert!(latin_hypercube(0, 2, 1, &mut rng).is_err());
        assert!(latin_hypercube(3, 0, 1, &mut rng).is_err());
        assert!(latin_hypercube(3, 2, 0, &mut rng).is_err());
    }
}
