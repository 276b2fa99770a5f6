//! The Particles strategy on one node: a Gaussian input enters by sampling, the node
//! is evaluated on every particle, and the output leaves by moment matching.
//!
//! The input samples are x_k = m + L z̃_k with L Lᵀ = S and standard normals z̃_k that
//! are *whitened*: their sample mean is exactly 0 and their sample covariance (1/N)
//! exactly I. Then the joint sample covariance of (x, y) has the input block S
//! exactly and is PSD, so the belief after the append rule is PSD, and a linear node
//! is propagated exactly (its particle moments are the Kalman prediction). With
//! M = ȳ, S_y = (1/N) Σ (y_k − ȳ)(y_k − ȳ)ᵀ and
//! C = S⁻¹ Cov[x, y] = L⁻ᵀ (1/N) Σ z̃_k (y_k − ȳ)ᵀ.
//!
//! Everything is written over a scalar, so that with dual numbers the same random
//! numbers give the reparameterised derivatives of the moments.

use super::ParticleParams;
use super::Plan;
use super::step_node::{Batch, StepNode};
use crate::belief::Moments;
use crate::derivatives::Chunk;
use crate::error::{Error, Result};
use crate::linalg::cholesky_generic;
use crate::models::fantasy::FunctionSampler;
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;

/// A scalar the particle strategy runs on: it knows which of the node's batch
/// evaluations and samplers to call.
pub(crate) trait ParticleScalar: Scalar {
    fn evaluate(
        node: &dyn StepNode,
        params: Option<&[Self]>,
        xs: &DMatrix<Self>,
    ) -> Result<Batch<Self>>;
    fn sampler(
        node: &dyn StepNode,
        particles: usize,
        seed: u64,
    ) -> Option<Result<Box<dyn FunctionSampler<Self>>>>;
}

impl ParticleScalar for f64 {
    fn evaluate(
        node: &dyn StepNode,
        params: Option<&[f64]>,
        xs: &DMatrix<f64>,
    ) -> Result<Batch<f64>> {
        node.evaluate_batch(params, xs)
    }
    fn sampler(
        node: &dyn StepNode,
        particles: usize,
        seed: u64,
    ) -> Option<Result<Box<dyn FunctionSampler<f64>>>> {
        node.sampler(particles, seed)
    }
}

impl ParticleScalar for Chunk {
    fn evaluate(
        node: &dyn StepNode,
        params: Option<&[Chunk]>,
        xs: &DMatrix<Chunk>,
    ) -> Result<Batch<Chunk>> {
        node.evaluate_batch_dual(params, xs)
    }
    fn sampler(
        node: &dyn StepNode,
        particles: usize,
        seed: u64,
    ) -> Option<Result<Box<dyn FunctionSampler<Chunk>>>> {
        node.sampler_dual(particles, seed)
    }
}

/// The function-consistent samplers of a plan's particle nodes for one rollout (their
/// fantasy data grow over the horizon), by node position.
pub(crate) struct ParticleStates<T: Scalar> {
    samplers: Vec<Option<Box<dyn FunctionSampler<T>>>>,
}

impl<T: ParticleScalar> ParticleStates<T> {
    /// Fresh samplers (empty histories) for every particle node that has one.
    pub fn new(plan: &Plan) -> Result<Self> {
        let samplers = plan
            .nodes
            .iter()
            .enumerate()
            .map(|(index, n)| match n.strategy {
                super::Strategy::Particles(p) => T::sampler(
                    n.node.as_ref(),
                    p.count,
                    stream_key(p.seed, index, u64::MAX),
                )
                .transpose(),
                _ => Ok(None),
            })
            .collect::<Result<_>>()?;
        Ok(ParticleStates { samplers })
    }

    /// The sampler of the node at `index`, when it has one.
    pub fn sampler(&mut self, index: usize) -> Option<&mut Box<dyn FunctionSampler<T>>> {
        self.samplers.get_mut(index).and_then(Option::as_mut)
    }
}

/// The seed of the random stream of node `node` at step `step` of a plan seeded with
/// `seed` (`u64::MAX` for the node's sampler, fixed over the rollout).
fn stream_key(seed: u64, node: usize, step: u64) -> u64 {
    seed.wrapping_add((node as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add(step.wrapping_mul(0xBF58_476D_1CE4_E5B9))
}

/// The common random numbers of one particle node in one step.
pub(crate) struct ParticleNoise {
    /// Whitened input normals z̃ (N×D).
    input: DMatrix<f64>,
    /// Output normals (N×E) for stochastic nodes.
    output: DMatrix<f64>,
}

impl ParticleNoise {
    /// The numbers of node `node` at step `step` (a pure function of the arguments).
    pub fn draw(p: ParticleParams, node: usize, step: usize, d: usize, e: usize) -> Result<Self> {
        let n = p.count;
        if n <= d {
            return Err(Error::invalid(
                "particles",
                format!(
                    "{n} particles cannot represent a {d}-dimensional input; use more than {d}"
                ),
            ));
        }
        let mut rng = StdRng::seed_from_u64(stream_key(p.seed, node, step as u64));
        let mut z = DMatrix::from_fn(n, d, |_, _| rng.sample::<f64, _>(StandardNormal));
        let output = DMatrix::from_fn(n, e, |_, _| rng.sample::<f64, _>(StandardNormal));
        // Whiten: centre, then z ← z L_z⁻ᵀ with L_z L_zᵀ the sample covariance.
        for mut col in z.column_iter_mut() {
            let mean = col.mean();
            col.add_scalar_mut(-mean);
        }
        let cov = z.transpose() * &z / n as f64;
        let l = cholesky_generic("particle normals", cov)?.factor.l();
        let input = l
            .solve_lower_triangular(&z.transpose())
            .ok_or_else(|| Error::invalid("particles", "singular sample covariance of normals"))?
            .transpose();
        Ok(ParticleNoise { input, output })
    }
}

/// The moments of `node`'s output for input N(`m`, `s`) by particles with the
/// random numbers `noise`; GP nodes draw from `sampler` (and extend its fantasy data).
pub(crate) fn particle_moments<T: ParticleScalar>(
    node: &dyn StepNode,
    params: Option<&[T]>,
    m: &DVector<T>,
    s: &DMatrix<T>,
    noise: &ParticleNoise,
    sampler: Option<&mut Box<dyn FunctionSampler<T>>>,
) -> Result<Moments<T>> {
    let n = noise.input.nrows();
    let l = cholesky_generic("particle input covariance", s.clone())?
        .factor
        .l();
    let z = noise.input.map(T::cst);
    let mut xs = &z * l.transpose();
    for mut row in xs.row_iter_mut() {
        row += m.transpose();
    }
    let ys = match sampler {
        Some(s) => s.draw(&xs, &noise.output)?,
        None => {
            let (mean, var) = T::evaluate(node, params, &xs)?;
            match var {
                Some(v) => {
                    let mut y = mean;
                    for ((y, v), z) in y.iter_mut().zip(v.iter()).zip(noise.output.iter()) {
                        if v.re() > 0.0 {
                            *y += v.sqrt() * T::cst(*z);
                        }
                    }
                    y
                }
                None => mean,
            }
        }
    };
    let e = ys.ncols();
    let inv_n = T::cst(1.0 / n as f64);
    let mean = DVector::from_fn(e, |a, _| ys.column(a).sum() * inv_n);
    let mut centred = ys;
    for mut row in centred.row_iter_mut() {
        row -= mean.transpose();
    }
    let cov = centred.transpose() * &centred * inv_n;
    let cross = z.transpose() * &centred * inv_n;
    let io = l
        .transpose()
        .solve_upper_triangular(&cross)
        .ok_or_else(|| Error::invalid("particles", "singular input covariance factor"))?;
    Ok(Moments { mean, cov, io })
}
