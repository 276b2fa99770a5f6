//! The gradient of J by forward sensitivities: the joint belief is carried as dual
//! numbers, [`CHUNK`] parameter directions per pass, through every node and over the
//! horizon.
//!
//! Gaussian nodes are evaluated once per step in `f64` with their local Jacobian, and
//! each pass's tangents are pushed through it (M, S, C and their directional
//! derivatives); particle nodes run on the dual numbers themselves — the same random
//! numbers, so their derivatives are the reparameterised ones — and their fantasy
//! data carry derivatives from step to step. This is what makes particle nodes
//! differentiable (their fantasy data couple the steps, so the reverse chaining of
//! [`Plan::rollout_with_gradient`] does not apply); for Gaussian-only plans the reverse
//! chaining is faster (see the `cartpole_value` benchmark) and
//! `rollout_with_gradient` uses it.

use super::Plan;
use super::Strategy;
use super::particle_node::{ParticleNoise, ParticleStates, particle_moments};
use super::rollout::Rollout;
use crate::belief::{Gaussian, Moments, append_moments};
use crate::derivatives::{CHUNK, Chunk, MomentJacobian};
use crate::error::{Error, Result};
use crate::linalg::symmetrise;
use nalgebra::{Const, DMatrix, DVector, SVector, U1};
use num_dual::Derivative;
use rayon::prelude::*;

fn eps(x: &Chunk) -> SVector<f64, CHUNK> {
    x.eps.unwrap_generic(Const::<CHUNK>, U1)
}

/// The moments of a Gaussian node with the tangents of one pass pushed through its
/// local Jacobian.
fn tangent_moments(
    jac: &MomentJacobian,
    m: &DVector<Chunk>,
    s: &DMatrix<Chunk>,
    block: Option<std::ops::Range<usize>>,
    start: usize,
) -> Result<Moments<Chunk>> {
    let d = m.len();
    let e = jac.moments.mean.len();
    let dm = DMatrix::from_fn(d, CHUNK, |i, j| eps(&m[i])[j]);
    let ds = DMatrix::from_fn(d * d, CHUNK, |k, j| eps(&s[k])[j]);
    let mut out = &jac.dm * dm + &jac.ds * ds;
    if let Some(block) = block {
        // A marked node whose Jacobian lacks its parameter columns would otherwise
        // give a zero gradient without a word.
        if jac.dp.ncols() != block.len() {
            return Err(Error::dims(
                "parameter Jacobian columns (the node's marked parameters)",
                block.len(),
                jac.dp.ncols(),
            ));
        }
        for j in 0..CHUNK {
            let i = start + j;
            if block.contains(&i) {
                out.column_mut(j)
                    .axpy(1.0, &jac.dp.column(i - block.start), 1.0);
            }
        }
    }
    let flat: Vec<Chunk> = jac
        .moments
        .flatten()
        .into_iter()
        .enumerate()
        .map(|(r, re)| Chunk::new(re, Derivative::some(SVector::from_fn(|j, _| out[(r, j)]))))
        .collect();
    Moments::unflatten(&flat, d, e)
}

/// The Gaussian nodes' local Jacobians by step and node, filled by the first pass
/// and reused by the others (they depend on values only, the same in every pass).
type JacobianCache = Vec<Vec<Option<MomentJacobian>>>;

/// The first pass fills the cache, the others read it.
enum Cache<'a> {
    Fill(&'a mut JacobianCache),
    Read(&'a JacobianCache),
}

/// What the first pass records for the rollout.
#[derive(Default)]
struct Trace {
    beliefs: Vec<Gaussian>,
    cost_mean: Vec<f64>,
    cost_var: Vec<f64>,
}

impl Plan {
    /// Rolls `x0` forward and returns dJ/dθ by forward sensitivities (dual numbers
    /// over the marked parameters, eight at a time). Works for every strategy,
    /// particles included; [`rollout_with_gradient`](Self::rollout_with_gradient)
    /// calls it for plans with particle nodes and chains in reverse otherwise.
    pub fn rollout_with_forward_sensitivities(
        &self,
        x0: &Gaussian,
        horizon: usize,
    ) -> Result<(Rollout, Vec<f64>)> {
        self.rollout_with_forward_sensitivities_at(self.params(), x0, horizon)
    }

    /// [`rollout_with_forward_sensitivities`](Self::rollout_with_forward_sensitivities)
    /// at the marked parameters `theta`.
    pub fn rollout_with_forward_sensitivities_at(
        &self,
        theta: &[f64],
        x0: &Gaussian,
        horizon: usize,
    ) -> Result<(Rollout, Vec<f64>)> {
        self.check_theta(theta)?;
        self.check_horizon(horizon)?;
        let d0 = self.state_dim();
        if x0.dim() != d0 {
            return Err(Error::dims("state belief", d0, x0.dim()));
        }
        let np = theta.len();
        let starts: Vec<usize> = (0..np.div_ceil(CHUNK).max(1)).map(|k| k * CHUNK).collect();
        // The first pass computes the Gaussian nodes' Jacobians, the others reuse them
        // (in parallel, each with its own fantasy data).
        let mut cache: JacobianCache = Vec::with_capacity(horizon);
        let mut trace = Trace::default();
        let first = self.pass(
            theta,
            x0,
            horizon,
            starts[0],
            Cache::Fill(&mut cache),
            Some(&mut trace),
        )?;
        let rest = starts[1..]
            .par_iter()
            .map(|&start| self.pass(theta, x0, horizon, start, Cache::Read(&cache), None))
            .collect::<Result<Vec<_>>>()?;
        let mut grad = vec![0.0; np];
        for (start, value) in starts.iter().zip(std::iter::once(&first).chain(&rest)) {
            let e = eps(value);
            for j in 0..CHUNK.min(np.saturating_sub(*start)) {
                grad[start + j] = e[j];
            }
        }
        Ok((
            Rollout {
                beliefs: trace.beliefs,
                cost_mean: trace.cost_mean,
                cost_var: trace.cost_var,
                value: first.re,
            },
            grad,
        ))
    }

    /// One forward pass over the directions `start .. start + CHUNK`: returns J with
    /// those derivatives. Records the rollout into `trace` when given.
    fn pass(
        &self,
        theta_re: &[f64],
        x0: &Gaussian,
        horizon: usize,
        start: usize,
        mut cache: Cache<'_>,
        mut trace: Option<&mut Trace>,
    ) -> Result<Chunk> {
        let theta: Vec<Chunk> = theta_re
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                let x = Chunk::from_re(v);
                if i >= start && i < start + CHUNK {
                    x.derivative(i - start)
                } else {
                    x
                }
            })
            .collect();
        let mut samplers = ParticleStates::<Chunk>::new(self)?;
        let mut mean = x0.mean().map(Chunk::from_re);
        let mut cov = x0.cov().map(Chunk::from_re);
        let mut value = Chunk::from_re(0.0);
        if let Some(tr) = trace.as_deref_mut() {
            tr.beliefs.push(x0.clone());
        }
        let costs: Vec<usize> = self
            .nodes
            .iter()
            .filter(|n| n.is_cost)
            .map(|n| n.output_start)
            .collect();
        for t in 1..=horizon {
            if let Cache::Fill(c) = &mut cache {
                c.push(Vec::with_capacity(self.nodes.len()));
            }
            for (index, n) in self.nodes.iter().enumerate() {
                let wrap = |e: Error| Error::Rollout {
                    node: n.name.clone(),
                    step: t,
                    source: Box::new(e),
                };
                let idx = &n.input;
                let m = DVector::from_fn(idx.len(), |i, _| mean[idx[i]]);
                let s = DMatrix::from_fn(idx.len(), idx.len(), |i, j| cov[(idx[i], idx[j])]);
                let y = if let Strategy::Particles(pp) = n.strategy {
                    if let Cache::Fill(c) = &mut cache {
                        c[t - 1].push(None);
                    }
                    let noise = ParticleNoise::draw(pp, index, t, idx.len(), n.node.output_dim())
                        .map_err(wrap)?;
                    let params = n.binding.values(&theta, t);
                    particle_moments(
                        n.node.as_ref(),
                        params.as_deref(),
                        &m,
                        &s,
                        &noise,
                        samplers.sampler(index),
                    )
                    .map_err(wrap)?
                } else {
                    if let Cache::Fill(c) = &mut cache {
                        let real = Gaussian::new_unchecked(m.map(|x| x.re), s.map(|x| x.re));
                        let params = n.binding.values(theta_re, t);
                        let jac = n
                            .node
                            .jacobian(n.strategy, params.as_deref(), &real)
                            .map_err(wrap)?;
                        c[t - 1].push(Some(jac));
                    }
                    let recorded = match &cache {
                        Cache::Fill(c) => &**c,
                        Cache::Read(c) => *c,
                    };
                    let jac = recorded
                        .get(t - 1)
                        .and_then(|c| c.get(index))
                        .and_then(Option::as_ref)
                        .ok_or_else(|| wrap(Error::invalid("cache", "no Jacobian recorded")))?;
                    tangent_moments(jac, &m, &s, n.binding.range(t), start).map_err(wrap)?
                };
                let flat = y.re().flatten();
                if let Some(i) = flat.iter().position(|v| !v.is_finite()) {
                    return Err(wrap(Error::NonFinite {
                        context: "node moments".into(),
                        index: i,
                        value: flat[i],
                    }));
                }
                (mean, cov) = append_moments(&mean, &cov, idx, &y);
            }
            let c = costs
                .iter()
                .fold(Chunk::from_re(0.0), |acc, &i| acc + mean[i]);
            value += c * self.discount().powi(t as i32);
            if let Some(tr) = trace.as_deref_mut() {
                tr.cost_mean.push(c.re);
                tr.cost_var.push(
                    costs
                        .iter()
                        .flat_map(|&i| costs.iter().map(move |&j| (i, j)))
                        .map(|(i, j)| cov[(i, j)].re)
                        .sum(),
                );
            }
            let ns = &self.next_state;
            let next_mean = DVector::from_fn(ns.len(), |i, _| mean[ns[i]]);
            let next_cov = DMatrix::from_fn(ns.len(), ns.len(), |i, j| cov[(ns[i], ns[j])]);
            cov = (&next_cov + next_cov.transpose()) * Chunk::from_re(0.5);
            mean = next_mean;
            if let Some(tr) = trace.as_deref_mut() {
                let mut c = cov.map(|x| x.re);
                symmetrise(&mut c);
                tr.beliefs
                    .push(Gaussian::new_unchecked(mean.map(|x| x.re), c));
            }
        }
        Ok(value)
    }
}
