//! Particle rollouts: every node evaluated on samples, GP nodes drawing
//! function-consistent trajectories by fantasy data.

use super::Plan;
use crate::belief::Gaussian;
use crate::error::{Error, Result};
use crate::linalg::{JitteredCholesky, symmetrise};
use crate::models::fantasy::FunctionSampler;
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Particles are processed in independent batches of at most this many, in parallel
/// (memory of the fantasy data grows with particles × steps × training points).
const BATCH: usize = 1024;

/// The outcome of [`Plan::rollout_particles`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticleRollout {
    /// Moment-matched Gaussians of the particles, x₀ … x_H.
    pub beliefs: Vec<Gaussian>,
    /// Sample mean of the step cost, t = 1 … H.
    pub cost_mean: Vec<f64>,
    /// Sample variance of the step cost.
    pub cost_var: Vec<f64>,
    /// The Monte-Carlo estimate of J = Σₜ γᵗ E\[cₜ\].
    pub value: f64,
    /// Number of particles.
    pub particles: usize,
    /// Every particle's own discounted cost Σₜ γᵗ cₜ (their mean is `value`): what
    /// MPPI weights and what a risk-sensitive planner ranks by.
    #[serde(default)]
    pub trajectory_costs: Vec<f64>,
}

/// Running sums of a step's particles.
#[derive(Clone)]
struct Sums {
    n: f64,
    x: DVector<f64>,
    xx: DMatrix<f64>,
    c: f64,
    cc: f64,
}

/// What a batch gathers of one candidate: the sums per step and every particle's
/// discounted cost.
struct Gathered {
    sums: Vec<Sums>,
    costs: Vec<f64>,
}

impl Gathered {
    fn new(d0: usize, horizon: usize, particles: usize) -> Self {
        let empty = Sums {
            n: 0.0,
            x: DVector::zeros(d0),
            xx: DMatrix::zeros(d0, d0),
            c: 0.0,
            cc: 0.0,
        };
        Gathered {
            sums: vec![empty; horizon],
            costs: vec![0.0; particles],
        }
    }

    /// Adds another batch of the same candidate (its particles after these).
    fn merge(&mut self, other: Gathered) {
        self.costs.extend(other.costs);
        for (s, p) in self.sums.iter_mut().zip(other.sums) {
            s.n += p.n;
            s.x += p.x;
            s.xx += p.xx;
            s.c += p.c;
            s.cc += p.cc;
        }
    }
}

/// The random numbers of batch `k` of a rollout seeded with `seed`.
fn batch_rng(seed: u64, k: u64) -> StdRng {
    StdRng::seed_from_u64(seed.wrapping_add(k.wrapping_mul(0x9E37_79B9_7F4A_7C15)))
}

impl Plan {
    /// Rolls `particles` samples of `x0` forward `horizon` steps, evaluating every
    /// node on every particle: deterministic nodes by their point function, GP nodes
    /// by function-consistent draws (each particle conditioned on its own earlier
    /// draws: fantasy data), other stochastic nodes by independent draws from their
    /// predictive distribution. The random numbers come from `seed` (common random
    /// numbers: the same seed gives the same particles). Nodes need point evaluation;
    /// GP nodes are sampled at their own parameters, so their parameters must not be
    /// marked.
    pub fn rollout_particles(
        &self,
        x0: &Gaussian,
        horizon: usize,
        particles: usize,
        seed: u64,
    ) -> Result<ParticleRollout> {
        self.rollout_particles_at(self.params(), x0, horizon, particles, seed)
    }

    /// [`rollout_particles`](Self::rollout_particles) at the marked parameters
    /// `theta` ([`params`](Self::params) layout), through `&self`: candidates can be
    /// rolled out in parallel on one plan.
    pub fn rollout_particles_at(
        &self,
        theta: &[f64],
        x0: &Gaussian,
        horizon: usize,
        particles: usize,
        seed: u64,
    ) -> Result<ParticleRollout> {
        self.check_theta(theta)?;
        let l0 = self.particle_start(x0, horizon, particles)?;
        // Independent batches, in parallel; each has its own seeded random numbers.
        let batches: Vec<(u64, usize)> = (0..particles.div_ceil(BATCH))
            .map(|k| (k as u64, BATCH.min(particles - k * BATCH)))
            .collect();
        let partial: Vec<Gathered> = batches
            .par_iter()
            .map(|&(k, b)| {
                let mut g = self.batch(&[theta], b, x0, &l0, horizon, &mut batch_rng(seed, k))?;
                g.pop()
                    .ok_or_else(|| Error::invalid("particles", "a batch gathered nothing"))
            })
            .collect::<Result<_>>()?;
        let mut total = Gathered::new(self.state_dim(), horizon, 0);
        for part in partial {
            total.merge(part);
        }
        Ok(self.finish(x0, total, particles))
    }

    /// Rolls every candidate θ of `thetas` out on `particles` particles of `x0`, all
    /// with the random numbers of `seed` (common random numbers: the candidates are
    /// compared on the same initial states and the same noise, so the comparison's
    /// noise is far below each estimate's). The candidates go through the plan
    /// together, as many to a batch as fit in one (1024 particles), the batches in
    /// parallel: a learned model then evaluates the whole batch at once, and only the
    /// nodes with marked parameters (the actions) run candidate by candidate. A
    /// candidate's rollout equals its own
    /// [`rollout_particles_at`](Self::rollout_particles_at) when its particles fit in
    /// one batch and no node draws random numbers of its own (a GP's fantasy draws do
    /// not; an ensemble's assignment of particles to members does).
    pub fn rollout_candidates(
        &self,
        thetas: &[Vec<f64>],
        x0: &Gaussian,
        horizon: usize,
        particles: usize,
        seed: u64,
    ) -> Result<Vec<ParticleRollout>> {
        for theta in thetas {
            self.check_theta(theta)?;
        }
        let l0 = self.particle_start(x0, horizon, particles)?;
        if particles > BATCH {
            return thetas
                .par_iter()
                .map(|theta| self.rollout_particles_at(theta, x0, horizon, particles, seed))
                .collect();
        }
        let chunks: Vec<Vec<&[f64]>> = thetas
            .chunks((BATCH / particles).max(1))
            .map(|c| c.iter().map(Vec::as_slice).collect())
            .collect();
        let gathered: Vec<Vec<Gathered>> = chunks
            .par_iter()
            .map(|c| self.batch(c, particles, x0, &l0, horizon, &mut batch_rng(seed, 0)))
            .collect::<Result<_>>()?;
        Ok(gathered
            .into_iter()
            .flatten()
            .map(|g| self.finish(x0, g, particles))
            .collect())
    }

    /// Checks a particle rollout's arguments; the factor of x₀'s covariance.
    fn particle_start(
        &self,
        x0: &Gaussian,
        horizon: usize,
        particles: usize,
    ) -> Result<DMatrix<f64>> {
        if particles < 2 {
            return Err(Error::invalid("particles", "need at least two particles"));
        }
        let d0 = self.state_dim();
        if x0.dim() != d0 {
            return Err(Error::dims("state belief", d0, x0.dim()));
        }
        self.check_horizon(horizon)?;
        Ok(JitteredCholesky::factor("initial state covariance", x0.cov())?.factor_l())
    }

    /// The rollout of one candidate from what its batches gathered.
    fn finish(&self, x0: &Gaussian, g: Gathered, particles: usize) -> ParticleRollout {
        let horizon = g.sums.len();
        let mut beliefs = vec![x0.clone()];
        let (mut cost_mean, mut cost_var) =
            (Vec::with_capacity(horizon), Vec::with_capacity(horizon));
        let mut value = 0.0;
        for (t, s) in g.sums.iter().enumerate() {
            let mean = &s.x / s.n;
            let mut cov = (&s.xx - &mean * mean.transpose() * s.n) / (s.n - 1.0);
            symmetrise(&mut cov);
            beliefs.push(Gaussian::new_unchecked(mean, cov));
            let cm = s.c / s.n;
            cost_mean.push(cm);
            cost_var.push(((s.cc - s.n * cm * cm) / (s.n - 1.0)).max(0.0));
            value += self.discount().powi(t as i32 + 1) * cm;
        }
        ParticleRollout {
            beliefs,
            cost_mean,
            cost_var,
            value,
            particles,
            trajectory_costs: g.costs,
        }
    }

    /// One batch: `per` particles for each candidate of `thetas` (rows g·per … of
    /// candidate g), every candidate's particles from the same standard normal
    /// numbers. Nodes with marked parameters are evaluated candidate by candidate,
    /// every other node on the whole batch.
    fn batch(
        &self,
        thetas: &[&[f64]],
        per: usize,
        x0: &Gaussian,
        l0: &DMatrix<f64>,
        horizon: usize,
        rng: &mut StdRng,
    ) -> Result<Vec<Gathered>> {
        let d0 = self.state_dim();
        let b = thetas.len() * per;
        let z0 = DMatrix::from_fn(d0, per, |_, _| rng.sample::<f64, _>(StandardNormal));
        let start = (l0 * z0).transpose();
        let mut state = DMatrix::from_fn(b, d0, |p, k| start[(p % per, k)] + x0.mean()[k]);
        let mut samplers: Vec<Option<Box<dyn FunctionSampler<f64>>>> =
            Vec::with_capacity(self.nodes.len());
        for n in &self.nodes {
            let s = match n.node.sampler(b, rng.random()) {
                Some(Ok(s)) if n.binding.is_marked() => {
                    drop(s);
                    return Err(Error::UnsupportedStrategy {
                        node: n.name.clone(),
                        requested: "particles".into(),
                        missing: "function samples at marked (changing) parameters".into(),
                    });
                }
                Some(Ok(s)) => Some(s),
                Some(Err(e)) => return Err(e),
                None => None,
            };
            samplers.push(s);
        }
        let mut out: Vec<Gathered> = thetas
            .iter()
            .map(|_| Gathered::new(d0, horizon, per))
            .collect();
        let total: usize = d0
            + self
                .nodes
                .iter()
                .map(|n| n.node.output_dim())
                .sum::<usize>();
        for t in 0..horizon {
            let mut joint = DMatrix::zeros(b, total);
            joint.columns_mut(0, d0).copy_from(&state);
            for (n, sampler) in self.nodes.iter().zip(samplers.iter_mut()) {
                let e = n.node.output_dim();
                let xs = DMatrix::from_fn(b, n.input.len(), |p, k| joint[(p, n.input[k])]);
                let wrap = |err: Error| Error::Rollout {
                    node: n.name.clone(),
                    step: t + 1,
                    source: Box::new(err),
                };
                let zs = DMatrix::from_fn(per, e, |_, _| rng.sample::<f64, _>(StandardNormal));
                let z = DMatrix::from_fn(b, e, |p, k| zs[(p % per, k)]);
                let ys = match sampler {
                    Some(s) => s.draw(&xs, &z).map_err(wrap)?,
                    None if n.binding.is_marked() => {
                        let mut ys = DMatrix::zeros(b, e);
                        for (g, theta) in thetas.iter().enumerate() {
                            let rows = xs.rows(g * per, per).into_owned();
                            let params = n.binding.values(theta, t + 1);
                            let (mean, var) = n
                                .node
                                .evaluate_batch(params.as_deref(), &rows)
                                .map_err(wrap)?;
                            let zg = z.rows(g * per, per).into_owned();
                            ys.rows_mut(g * per, per)
                                .copy_from(&with_noise(mean, var, &zg));
                        }
                        ys
                    }
                    None => {
                        let params = n.binding.values(self.params(), t + 1);
                        let (mean, var) = n
                            .node
                            .evaluate_batch(params.as_deref(), &xs)
                            .map_err(wrap)?;
                        with_noise(mean, var, &z)
                    }
                };
                if let Some(i) = ys.iter().position(|v| !v.is_finite()) {
                    return Err(wrap(Error::NonFinite {
                        context: "particle values".into(),
                        index: i,
                        value: ys[i],
                    }));
                }
                joint.columns_mut(n.output_start, e).copy_from(&ys);
            }
            state = DMatrix::from_fn(b, d0, |p, k| joint[(p, self.next_state[k])]);
            let weight = self.discount().powi(t as i32 + 1);
            for (g, gathered) in out.iter_mut().enumerate() {
                let sum = &mut gathered.sums[t];
                sum.n += per as f64;
                for (q, trajectory) in gathered.costs.iter_mut().enumerate() {
                    let p = g * per + q;
                    for i in 0..d0 {
                        let xi = state[(p, i)];
                        sum.x[i] += xi;
                        for j in 0..d0 {
                            sum.xx[(i, j)] += xi * state[(p, j)];
                        }
                    }
                    let c: f64 = self
                        .nodes
                        .iter()
                        .filter(|n| n.is_cost)
                        .map(|n| joint[(p, n.output_start)])
                        .sum();
                    sum.c += c;
                    sum.cc += c * c;
                    *trajectory += weight * c;
                }
            }
        }
        Ok(out)
    }
}

/// A node's particle outputs: the means, plus the standard deviations times `z`
/// when the node has a predictive variance.
fn with_noise(mean: DMatrix<f64>, var: Option<DMatrix<f64>>, z: &DMatrix<f64>) -> DMatrix<f64> {
    match var {
        Some(v) => mean + v.map(|x| x.max(0.0).sqrt()).component_mul(z),
        None => mean,
    }
}
