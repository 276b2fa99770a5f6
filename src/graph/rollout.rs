//! Rolling a belief over the horizon, and the gradient of J (plus any belief
//! objective) by reverse (adjoint) chaining of the nodes' vector–Jacobian products.

use super::Plan;
use super::objective::{BeliefObjective, NoObjective, objective_term};
use super::particle_node::ParticleStates;
use super::plan::{Preparations, StepRecord};
use crate::belief::{Gaussian, append_adjoint};
use crate::error::{Error, Result};
use crate::linalg::symmetrise;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// The outcome of [`Plan::rollout`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rollout {
    /// x₀ … x_H.
    pub beliefs: Vec<Gaussian>,
    /// E\[cₜ\] for t = 1 … H (undiscounted; the sum over the graph's costs).
    pub cost_mean: Vec<f64>,
    /// Var\[cₜ\] for t = 1 … H.
    pub cost_var: Vec<f64>,
    /// J = Σₜ γᵗ E\[cₜ\].
    pub value: f64,
}

impl Plan {
    fn forward(
        &self,
        theta: &[f64],
        x0: &Gaussian,
        horizon: usize,
        record: bool,
    ) -> Result<(Rollout, Vec<StepRecord>, Preparations)> {
        self.check_theta(theta)?;
        self.check_horizon(horizon)?;
        // The steps run on a worker of rayon's pool (at once when already on one): the
        // nodes' parallel loops (a GP's output pairs, the dual-number passes) then
        // start from inside the pool, without the hand-off to it and back (a futex
        // wake and wait each, tens of µs on a virtual machine) that every loop
        // started from outside costs.
        rayon::scope(|_| {
            let prepared = self.prepare(theta)?;
            let (rollout, records) = self.forward_steps(theta, &prepared, x0, horizon, record)?;
            Ok((rollout, records, prepared))
        })
    }

    fn forward_steps(
        &self,
        theta: &[f64],
        prepared: &Preparations,
        x0: &Gaussian,
        horizon: usize,
        record: bool,
    ) -> Result<(Rollout, Vec<StepRecord>)> {
        let mut beliefs = Vec::with_capacity(horizon + 1);
        beliefs.push(x0.clone());
        let mut records = Vec::with_capacity(horizon);
        let (mut cost_mean, mut cost_var) =
            (Vec::with_capacity(horizon), Vec::with_capacity(horizon));
        let mut value = 0.0;
        let mut particles = ParticleStates::new(self)?;
        for t in 1..=horizon {
            let mut r = self.step(theta, prepared, &beliefs[t - 1], t, record, &mut particles)?;
            value += self.discount().powi(t as i32) * r.cost_mean;
            cost_mean.push(r.cost_mean);
            cost_var.push(r.cost_var);
            beliefs.push(std::mem::replace(
                &mut r.next,
                Gaussian::new_unchecked(DVector::zeros(0), DMatrix::zeros(0, 0)),
            ));
            records.push(r);
        }
        Ok((
            Rollout {
                beliefs,
                cost_mean,
                cost_var,
                value,
            },
            records,
        ))
    }

    /// Rolls `x0` forward `horizon` steps at the plan's own θ ([`params`](Self::params)).
    pub fn rollout(&self, x0: &Gaussian, horizon: usize) -> Result<Rollout> {
        self.rollout_at(self.params(), x0, horizon)
    }

    /// Rolls `x0` forward `horizon` steps at the marked parameters `theta`
    /// ([`params`](Self::params) layout). Takes `&self`: candidate parameter vectors
    /// can be evaluated in parallel on one plan.
    pub fn rollout_at(&self, theta: &[f64], x0: &Gaussian, horizon: usize) -> Result<Rollout> {
        Ok(self.forward(theta, x0, horizon, false)?.0)
    }

    /// [`rollout_with_gradient_at`](Self::rollout_with_gradient_at) at the plan's own θ.
    pub fn rollout_with_gradient(
        &self,
        x0: &Gaussian,
        horizon: usize,
    ) -> Result<(Rollout, Vec<f64>)> {
        self.rollout_with_gradient_at(self.params(), x0, horizon)
    }

    /// Rolls `x0` forward at `theta` and returns dJ/dθ ([`params`](Self::params)
    /// layout), by applying every node's adjoint in reverse over the steps and the
    /// horizon (forward sensitivities when a node uses particles).
    pub fn rollout_with_gradient_at(
        &self,
        theta: &[f64],
        x0: &Gaussian,
        horizon: usize,
    ) -> Result<(Rollout, Vec<f64>)> {
        if self.has_particles() {
            return self.rollout_with_forward_sensitivities_at(theta, x0, horizon);
        }
        let none: Option<&NoObjective> = None;
        let (rollout, _, grad) = self.reverse(theta, x0, horizon, none)?;
        Ok((rollout, grad))
    }

    /// Rolls `x0` forward at `theta` and returns the objective
    /// J + Σₜ gₜ(mₜ, Sₜ) (t = 1 … H, `objective` the gₜ) with its gradient with respect
    /// to θ, from one reverse pass: each gₜ's derivatives with respect to the state
    /// belief (by dual numbers) seed the adjoint of step t.
    pub fn rollout_with_objective_at<O: BeliefObjective + ?Sized>(
        &self,
        theta: &[f64],
        x0: &Gaussian,
        horizon: usize,
        objective: &O,
    ) -> Result<ObjectiveRollout> {
        if self.has_particles() {
            return Err(Error::UnsupportedStrategy {
                node: "plan".into(),
                requested: "particles".into(),
                missing: "belief objectives need the reverse pass, which particle nodes \
                          do not have"
                    .into(),
            });
        }
        let (rollout, terms, gradient) = self.reverse(theta, x0, horizon, Some(objective))?;
        let value = rollout.value + terms.iter().sum::<f64>();
        Ok(ObjectiveRollout {
            rollout,
            terms,
            value,
            gradient,
        })
    }

    /// The forward pass with records and the reverse pass over them.
    fn reverse<O: BeliefObjective + ?Sized>(
        &self,
        theta: &[f64],
        x0: &Gaussian,
        horizon: usize,
        objective: Option<&O>,
    ) -> Result<(Rollout, Vec<f64>, Vec<f64>)> {
        let (rollout, records, prepared) = self.forward(theta, x0, horizon, true)?;
        let mut grad = vec![0.0; theta.len()];
        let mut z_bar = intermediate_adjoints(&prepared);
        let mut terms = vec![0.0; if objective.is_some() { horizon } else { 0 }];
        let d0 = self.state_dim();
        let mut m_bar = DVector::zeros(d0);
        let mut s_bar = DMatrix::zeros(d0, d0);
        for (k, rec) in records.iter().enumerate().rev() {
            let t = k + 1;
            if let Some(obj) = objective {
                let (g, gm, gs) = objective_term(obj, t, &rollout.beliefs[t])?;
                terms[k] = g;
                m_bar += gm;
                s_bar += gs;
            }
            let weight = self.discount().powi(t as i32);
            (m_bar, s_bar) =
                self.backward_step(rec, t, &m_bar, &s_bar, weight, &mut grad, &mut z_bar)?;
        }
        self.pull_back(&prepared, &z_bar, &mut grad)?;
        Ok((rollout, terms, grad))
    }

    /// One step and the Jacobian of the next state's mean and covariance with respect
    /// to the state's mean and covariance and to θ (pilco's `propagated` layout:
    /// rows vec(·), covariance columns in the symmetric-split convention).
    pub fn step_jacobian(&self, x: &Gaussian) -> Result<StepJacobian> {
        let theta = self.params();
        let prepared = self.prepare(theta)?;
        let rec = self.step(
            theta,
            &prepared,
            x,
            1,
            true,
            &mut ParticleStates::new(self)?,
        )?;
        let d = self.state_dim();
        let np = self.params().len();
        let rows = d + d * d;
        let (mut dm, mut ds, mut dp) = (
            DMatrix::zeros(rows, d),
            DMatrix::zeros(rows, d * d),
            DMatrix::zeros(rows, np),
        );
        for r in 0..rows {
            let mut m_bar = DVector::zeros(d);
            let mut s_bar = DMatrix::zeros(d, d);
            if r < d {
                m_bar[r] = 1.0;
            } else {
                s_bar[((r - d) % d, (r - d) / d)] = 1.0;
            }
            let mut g = vec![0.0; np];
            let mut z_bar = intermediate_adjoints(&prepared);
            let (gm, gs) = self.backward_step(&rec, 1, &m_bar, &s_bar, 0.0, &mut g, &mut z_bar)?;
            self.pull_back(&prepared, &z_bar, &mut g)?;
            dm.row_mut(r).copy_from(&gm.transpose());
            ds.row_mut(r)
                .copy_from(&DVector::from_column_slice(gs.as_slice()).transpose());
            dp.row_mut(r).copy_from(&DVector::from_vec(g).transpose());
        }
        Ok(StepJacobian {
            next: rec.next,
            dm,
            ds,
            dp,
        })
    }

    /// The adjoint of one step: from the adjoints of the next state's mean and
    /// covariance (and the weight of this step's cost in J) to those of the state
    /// entering the step t, adding dJ/dθ contributions to `grad` — or, for a node
    /// evaluated from a preparation, the adjoint of its intermediates to its entry of
    /// `z_bar` ([`pull_back`](Self::pull_back) maps them to θ once all steps are in).
    #[allow(clippy::too_many_arguments)]
    fn backward_step(
        &self,
        rec: &StepRecord,
        t: usize,
        m_next: &DVector<f64>,
        s_next: &DMatrix<f64>,
        cost_weight: f64,
        grad: &mut [f64],
        z_bar: &mut [Option<DVector<f64>>],
    ) -> Result<(DVector<f64>, DMatrix<f64>)> {
        let d0 = self.state_dim();
        let joint = rec
            .nodes
            .last()
            .map(|r| r.d_old + r.adjoint.moments().mean.len())
            .unwrap_or(d0);
        let mut mu = DVector::zeros(joint);
        let mut sig = DMatrix::zeros(joint, joint);
        for (a, &i) in self.next_state.iter().enumerate() {
            mu[i] += m_next[a];
            for (b, &j) in self.next_state.iter().enumerate() {
                sig[(i, j)] += s_next[(a, b)];
            }
        }
        for n in self.nodes.iter().filter(|n| n.is_cost) {
            mu[n.output_start] += cost_weight;
        }
        for ((n, r), z) in self.nodes.iter().zip(&rec.nodes).zip(z_bar).rev() {
            let moments = r.adjoint.moments();
            // Adjoints of the node's outputs: M, S and C (through Cov[z, y] = Σ[:, I] C).
            // (mu and sig are the joint up to this node's outputs: d_old + e entries.)
            let wrap = |e: Error| Error::Rollout {
                node: n.name.clone(),
                step: t,
                source: Box::new(e),
            };
            let (mut mu_old, mut sig_old, bar) =
                append_adjoint(&r.cross, &moments.io, &n.input, &mu, &sig).map_err(wrap)?;
            let adj = r.adjoint.vjp(&bar).map_err(wrap)?;
            let (m_in, s_in) = (&adj.mean, &adj.cov);
            if let Some(z) = z {
                if adj.params.len() != z.len() {
                    return Err(wrap(Error::dims(
                        "adjoint of the prepared intermediates",
                        z.len(),
                        adj.params.len(),
                    )));
                }
                *z += &adj.params;
            } else if let Some(range) = n.binding.range(t) {
                // An adjoint without the marked parameters' entries would otherwise
                // give a zero gradient without a word.
                if adj.params.len() != range.len() {
                    return Err(wrap(Error::dims(
                        "parameter adjoint (the node's marked parameters)",
                        range.len(),
                        adj.params.len(),
                    )));
                }
                if let Some(g) = grad.get_mut(range) {
                    for (g, pi) in g.iter_mut().zip(adj.params.iter()) {
                        *g += pi;
                    }
                }
            }
            // The joint before the node: add the input adjoints.
            for (kk, &i) in n.input.iter().enumerate() {
                mu_old[i] += m_in[kk];
                for (ll, &j) in n.input.iter().enumerate() {
                    sig_old[(i, j)] += s_in[(kk, ll)];
                }
            }
            symmetrise(&mut sig_old);
            mu = mu_old;
            sig = sig_old;
        }
        Ok((mu, sig))
    }
}

impl Plan {
    /// Adds to `grad` the pullbacks of the prepared nodes' summed intermediate
    /// adjoints `z_bar` (one per rollout: the part of dJ/dθ that goes through what the
    /// node prepared from θ alone).
    fn pull_back(
        &self,
        prepared: &Preparations,
        z_bar: &[Option<DVector<f64>>],
        grad: &mut [f64],
    ) -> Result<()> {
        for ((n, p), z) in self.nodes.iter().zip(prepared).zip(z_bar) {
            let (Some(p), Some(z), Some(range)) = (p, z, n.binding.block()) else {
                continue;
            };
            let wrap = |e: Error| Error::Rollout {
                node: n.name.clone(),
                step: 1,
                source: Box::new(e),
            };
            let theta_bar = p.pullback(z).map_err(wrap)?;
            if theta_bar.len() != range.len() {
                return Err(wrap(Error::dims(
                    "parameter adjoint (the node's marked parameters)",
                    range.len(),
                    theta_bar.len(),
                )));
            }
            if let Some(g) = grad.get_mut(range) {
                for (g, pi) in g.iter_mut().zip(theta_bar.iter()) {
                    *g += pi;
                }
            }
        }
        Ok(())
    }
}

/// Zeroed accumulators for the prepared nodes' intermediate adjoints.
fn intermediate_adjoints(prepared: &Preparations) -> Vec<Option<DVector<f64>>> {
    prepared
        .iter()
        .map(|p| p.as_ref().map(|p| DVector::zeros(p.intermediate_len())))
        .collect()
}

/// The outcome of [`Plan::rollout_with_objective_at`].
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectiveRollout {
    /// The rollout (its `value` is J alone).
    pub rollout: Rollout,
    /// gₜ(mₜ, Sₜ) for t = 1 … H.
    pub terms: Vec<f64>,
    /// J + Σₜ gₜ.
    pub value: f64,
    /// d(J + Σₜ gₜ)/dθ.
    pub gradient: Vec<f64>,
}

/// One step's next state and its Jacobian ([`Plan::step_jacobian`]). Rows are
/// `[m (D); vec(S) (D²)]` of the next state; `dm`, `ds` and `dp` hold the columns for
/// the state mean, covariance (symmetric split) and the marked parameters.
#[derive(Debug, Clone)]
pub struct StepJacobian {
    /// The next state belief.
    pub next: Gaussian,
    /// ∂/∂m.
    pub dm: DMatrix<f64>,
    /// ∂/∂S.
    pub ds: DMatrix<f64>,
    /// ∂/∂θ.
    pub dp: DMatrix<f64>,
}
