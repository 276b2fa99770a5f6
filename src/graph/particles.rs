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
        if particles < 2 {
            return Err(Error::invalid("particles", "need at least two particles"));
        }
        let d0 = self.state_dim();
        if x0.dim() != d0 {
            return Err(Error::dims("state belief", d0, x0.dim()));
        }
        self.check_horizon(horizon)?;
        let l0 = JitteredCholesky::factor("initial state covariance", x0.cov())?.factor_l();
        let empty = Sums {
            n: 0.0,
            x: DVector::zeros(d0),
            xx: DMatrix::zeros(d0, d0),
            c: 0.0,
            cc: 0.0,
        };
        // Independent batches, in parallel; each has its own seeded random numbers.
        let batches: Vec<(u64, usize)> = (0..particles.div_ceil(BATCH))
            .map(|k| (k as u64, BATCH.min(particles - k * BATCH)))
            .collect();
        let partial: Vec<(Vec<Sums>, Vec<f64>)> = batches
            .par_iter()
            .map(|&(k, b)| {
                let mut rng =
                    StdRng::seed_from_u64(seed.wrapping_add(k.wrapping_mul(0x9E37_79B9_7F4A_7C15)));
                let mut sums = vec![empty.clone(); horizon];
                let mut costs = vec![0.0; b];
                self.batch(theta, x0, &l0, horizon, &mut rng, &mut sums, &mut costs)?;
                Ok((sums, costs))
            })
            .collect::<Result<_>>()?;
        let mut sums = vec![empty; horizon];
        let mut trajectory_costs = Vec::with_capacity(particles);
        for (part, costs) in partial {
            trajectory_costs.extend(costs);
            for (s, p) in sums.iter_mut().zip(part) {
                s.n += p.n;
                s.x += p.x;
                s.xx += p.xx;
                s.c += p.c;
                s.cc += p.cc;
            }
        }
        let mut beliefs = vec![x0.clone()];
        let (mut cost_mean, mut cost_var) =
            (Vec::with_capacity(horizon), Vec::with_capacity(horizon));
        let mut value = 0.0;
        for (t, s) in sums.iter().enumerate() {
            let mean = &s.x / s.n;
            let mut cov = (&s.xx - &mean * mean.transpose() * s.n) / (s.n - 1.0);
            symmetrise(&mut cov);
            beliefs.push(Gaussian::new_unchecked(mean, cov));
            let cm = s.c / s.n;
            cost_mean.push(cm);
            cost_var.push(((s.cc - s.n * cm * cm) / (s.n - 1.0)).max(0.0));
            value += self.discount().powi(t as i32 + 1) * cm;
        }
        Ok(ParticleRollout {
            beliefs,
            cost_mean,
            cost_var,
            value,
            particles,
            trajectory_costs,
        })
    }

    /// Rolls every candidate θ of `thetas` out on `particles` particles of `x0`, in
    /// parallel, all with the same random numbers from `seed` (common random numbers:
    /// candidates are compared on the same initial states and model draws, so the
    /// comparison's noise is far below each estimate's).
    pub fn rollout_candidates(
        &self,
        thetas: &[Vec<f64>],
        x0: &Gaussian,
        horizon: usize,
        particles: usize,
        seed: u64,
    ) -> Result<Vec<ParticleRollout>> {
        thetas
            .par_iter()
            .map(|theta| self.rollout_particles_at(theta, x0, horizon, particles, seed))
            .collect()
    }

    /// One batch of particles (`costs.len()` of them) at `theta`: their moments' sums
    /// per step into `sums`, each particle's discounted cost into `costs`.
    #[allow(clippy::too_many_arguments)]
    fn batch(
        &self,
        theta: &[f64],
        x0: &Gaussian,
        l0: &DMatrix<f64>,
        horizon: usize,
        rng: &mut StdRng,
        sums: &mut [Sums],
        costs: &mut [f64],
    ) -> Result<()> {
        let b = costs.len();
        let d0 = self.state_dim();
        let z0 = DMatrix::from_fn(d0, b, |_, _| rng.sample::<f64, _>(StandardNormal));
        let mut state = (l0 * z0).transpose();
        for mut row in state.row_iter_mut() {
            row += x0.mean().transpose();
        }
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
        for (t, sum) in sums.iter_mut().enumerate().take(horizon) {
            let total: usize = d0
                + self
                    .nodes
                    .iter()
                    .map(|n| n.node.output_dim())
                    .sum::<usize>();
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
                let z = DMatrix::from_fn(b, e, |_, _| rng.sample::<f64, _>(StandardNormal));
                let ys = match sampler {
                    Some(s) => s.draw(&xs, &z).map_err(wrap)?,
                    None => {
                        let params = n.binding.values(theta, t + 1);
                        let (mean, var) = n
                            .node
                            .evaluate_batch(params.as_deref(), &xs)
                            .map_err(wrap)?;
                        match var {
                            Some(v) => mean + v.map(|x| x.max(0.0).sqrt()).component_mul(&z),
                            None => mean,
                        }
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
            sum.n += b as f64;
            let weight = self.discount().powi(t as i32 + 1);
            for (p, trajectory) in costs.iter_mut().enumerate() {
                let x = state.row(p).transpose();
                sum.x += &x;
                sum.xx += &x * x.transpose();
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
        Ok(())
    }
}
