//! Trajectory sampling of an [`Ensemble`](super::Ensemble) on particles (Chua et al.
//! 2018, PETS): every particle is propagated by one member at a time.
//!
//! * [`TrajectorySampling::TsInf`] (TS∞): each particle keeps one member for the
//!   whole rollout, so a particle's trajectory is a trajectory of one model, and the
//!   spread between particles shows the members' disagreement (epistemic) apart from
//!   their own noise (aleatoric).
//! * [`TrajectorySampling::Ts1`]: each particle draws its member afresh at every
//!   step.
//!
//! Members are assigned in balanced groups: a random permutation of
//! 0, 1, …, K−1, 0, 1, … over the N particles, so every member serves ⌊N/K⌋ or
//! ⌈N/K⌉ of them (stratified sampling of the uniform mixture weight). The
//! permutations come from the sampler's seed alone, so the same seed gives the same
//! members per particle and step whatever the inputs: common random numbers, and
//! reparameterised gradients through the members' outputs.
//!
//! Given its member, a particle's draw is the member's own: function-consistent
//! where the member has a sampler (a GP's fantasy data, kept per particle and member),
//! its predictive mean plus its predictive standard deviation times the particle's
//! normal otherwise.

use super::fantasy::FunctionSampler;
use crate::error::{Error, Result};
use crate::node::Evaluate;
use crate::scalar::Scalar;
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// How the particles of an ensemble choose their members (see the
/// [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum TrajectorySampling {
    /// TS1: a fresh member per particle at every step.
    Ts1,
    /// TS∞: one member per particle for the whole rollout.
    #[default]
    TsInf,
}

/// The sampler of an ensemble for a batch of particles.
pub(crate) struct EnsembleSampler<M, T: Scalar> {
    members: Arc<[M]>,
    mode: TrajectorySampling,
    rng: StdRng,
    /// The particles each member serves (TS∞: fixed; TS1: redrawn at every step).
    groups: Vec<Vec<usize>>,
    /// The members' own samplers: over their group (TS∞), or over all particles
    /// (TS1, where a particle may come back to a member: its draws stay consistent
    /// with what that member drew for it before).
    samplers: Vec<Option<Box<dyn FunctionSampler<T>>>>,
}

/// Balanced groups of `n` particles over `k` members, in random order.
fn balanced_groups(n: usize, k: usize, rng: &mut StdRng) -> Vec<Vec<usize>> {
    let mut member: Vec<usize> = (0..n).map(|p| p % k).collect();
    member.shuffle(rng);
    let mut groups = vec![Vec::with_capacity(n.div_ceil(k)); k];
    for (p, m) in member.into_iter().enumerate() {
        groups[m].push(p);
    }
    groups
}

impl<M, T> EnsembleSampler<M, T>
where
    M: Evaluate,
    T: Scalar,
{
    /// A sampler for `particles` particles with members drawn from `seed`.
    pub fn new(
        members: Arc<[M]>,
        mode: TrajectorySampling,
        particles: usize,
        seed: u64,
    ) -> Result<Self> {
        let k = members.len();
        if k == 0 {
            return Err(Error::invalid(
                "ensemble members",
                "K = 0: needs at least one",
            ));
        }
        let mut rng = StdRng::seed_from_u64(seed);
        let groups = balanced_groups(particles, k, &mut rng);
        let samplers = members
            .iter()
            .zip(&groups)
            .enumerate()
            .map(|(i, (m, g))| {
                let count = match mode {
                    TrajectorySampling::TsInf => g.len(),
                    TrajectorySampling::Ts1 => particles,
                };
                let member_seed = seed.wrapping_add((i as u64 + 1).wrapping_mul(0x9E37_79B9));
                m.function_sampler(count, member_seed).transpose()
            })
            .collect::<Result<_>>()?;
        Ok(EnsembleSampler {
            members,
            mode,
            rng,
            groups,
            samplers,
        })
    }
}

impl<M, T> FunctionSampler<T> for EnsembleSampler<M, T>
where
    M: Evaluate + Send + Sync,
    T: Scalar,
{
    fn draw(&mut self, xs: &DMatrix<T>, z: &DMatrix<f64>) -> Result<DMatrix<T>> {
        let n = xs.nrows();
        let particles: usize = self.groups.iter().map(Vec::len).sum();
        if n != particles {
            return Err(Error::dims("ensemble sampler particles", particles, n));
        }
        let e = self.members[0].output_dim();
        if z.nrows() != n || z.ncols() != e {
            return Err(Error::dims(
                "ensemble sampler normals (columns = outputs)",
                e,
                z.ncols(),
            ));
        }
        if self.mode == TrajectorySampling::Ts1 {
            self.groups = balanced_groups(n, self.members.len(), &mut self.rng);
        }
        let real = real_rows(xs);
        let mut out = DMatrix::zeros(n, e);
        for ((member, group), sampler) in self
            .members
            .iter()
            .zip(&self.groups)
            .zip(self.samplers.iter_mut())
        {
            match (sampler, self.mode, real) {
                (Some(s), TrajectorySampling::Ts1, _) => {
                    let all = s.draw(xs, z)?;
                    for &p in group {
                        out.row_mut(p).copy_from(&all.row(p));
                    }
                }
                (Some(s), TrajectorySampling::TsInf, _) => {
                    if group.is_empty() {
                        continue;
                    }
                    let ys = s.draw(&xs.select_rows(group), &z.select_rows(group))?;
                    for (r, &p) in group.iter().enumerate() {
                        out.row_mut(p).copy_from(&ys.row(r));
                    }
                }
                (None, _, Some(real)) => {
                    let (mean, var) = member.evaluate_rows(&real.select_rows(group))?;
                    for (r, &p) in group.iter().enumerate() {
                        for a in 0..e {
                            let mut y = mean[(r, a)];
                            if let Some(v) = &var
                                && v[(r, a)] > 0.0
                            {
                                y += v[(r, a)].sqrt() * z[(p, a)];
                            }
                            out[(p, a)] = T::cst(y);
                        }
                    }
                }
                (None, _, None) => {
                    for &p in group {
                        let pred = member.evaluate(&xs.row(p).transpose())?;
                        for a in 0..e {
                            let mut y = pred.mean[a];
                            if let Some(v) = &pred.variance
                                && v[a].re() > 0.0
                            {
                                y += v[a].sqrt() * T::cst(z[(p, a)]);
                            }
                            out[(p, a)] = y;
                        }
                    }
                }
            }
        }
        Ok(out)
    }
}

/// `xs` as an f64 matrix when the scalar is f64 (the rows then go through the
/// members' batch forms, [`Evaluate::evaluate_rows`]); `None` for dual numbers.
fn real_rows<T: Scalar>(xs: &DMatrix<T>) -> Option<&DMatrix<f64>> {
    (xs as &dyn std::any::Any).downcast_ref::<DMatrix<f64>>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::{Ensemble, Gp};

    #[test]
    fn groups_are_balanced_and_cover_every_particle() {
        let mut rng = StdRng::seed_from_u64(7);
        let groups = balanced_groups(23, 5, &mut rng);
        let mut seen: Vec<usize> = groups.iter().flatten().copied().collect();
        seen.sort_unstable();
        assert_eq!(seen, (0..23).collect::<Vec<_>>());
        assert!(groups.iter().all(|g| g.len() == 4 || g.len() == 5));
    }

    /// GP members keep their fantasy data per particle: under TS∞ a particle that
    /// comes back to a point gets its value again; different members disagree there.
    #[test]
    fn ts_infinity_draws_are_function_consistent_per_member() {
        let gp = |shift: f64| {
            let x = DMatrix::from_fn(6, 1, |i, _| i as f64 * 0.4);
            let y = x.map(|v| (v + shift).sin());
            Gp::new(x, y, DMatrix::from_column_slice(3, 1, &[0.0, 0.0, -3.0])).expect("gp")
        };
        let ens = Ensemble::new(vec![gp(0.0), gp(1.0)]).expect("ensemble");
        let mut s = ens
            .function_sampler::<f64>(6, 3)
            .expect("has a sampler")
            .expect("sampler");
        let far = DMatrix::from_element(6, 1, 5.0);
        let first = s
            .draw(&far, &DMatrix::from_fn(6, 1, |p, _| p as f64 - 2.5))
            .expect("draw");
        let again = s
            .draw(&far, &DMatrix::from_fn(6, 1, |p, _| 2.5 - p as f64))
            .expect("draw");
        assert!((&first - &again).amax() < 1e-3, "{first} vs {again}");
        // Near the data the members' means differ: each particle shows its member's.
        let near = DMatrix::from_element(6, 1, 1.0);
        let z = DMatrix::zeros(6, 1);
        let y = s.draw(&near, &z).expect("draw");
        let (a, b) = ((1.0f64).sin(), (2.0f64).sin());
        let count_a = y.iter().filter(|v| (*v - a).abs() < 0.05).count();
        let count_b = y.iter().filter(|v| (*v - b).abs() < 0.05).count();
        assert_eq!((count_a, count_b), (3, 3), "{y}");
        assert!(
            s.draw(&DMatrix::zeros(5, 1), &DMatrix::zeros(5, 1))
                .is_err()
        );
    }
}
