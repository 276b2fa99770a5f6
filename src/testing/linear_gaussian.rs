//! Random linear-Gaussian graphs and their Kalman prediction: on a linear step every
//! Gaussian strategy (and whitened particles) must reproduce the Kalman filter's
//! prediction and the closed-form expected quadratic cost exactly, up to rounding.

use super::report::CheckReport;
use crate::belief::Gaussian;
use crate::costs::QuadraticCost;
use crate::error::Result;
use crate::graph::{GraphBuilder, Plan, Strategy};
use crate::policies::LinearPolicy;
use crate::transforms::Affine;
use nalgebra::{DMatrix, DVector};
use rand::RngExt;
use rand::rngs::StdRng;

/// x' = A x + B u with u = K x + b (a marked [`LinearPolicy`]), and the cost
/// (x' − z)ᵀ W (x' − z) on x', compiled as a plan.
#[derive(Debug)]
pub struct LinearGaussian {
    /// The compiled step: the policy and the dynamics under the strategy asked for,
    /// the cost exact.
    pub plan: Plan,
    /// A (D×D).
    pub a: DMatrix<f64>,
    /// B (D×U).
    pub b: DMatrix<f64>,
    /// K (U×D).
    pub k: DMatrix<f64>,
    /// b (U).
    pub offset: DVector<f64>,
    /// W (D×D, SPD).
    pub w: DMatrix<f64>,
    /// z (D).
    pub z: DVector<f64>,
}

/// The Kalman prediction over a horizon: x₀ … x_H, E\[cₜ\] for t = 1 … H and J.
#[derive(Debug, Clone, PartialEq)]
pub struct KalmanPrediction {
    /// x₀ … x_H.
    pub beliefs: Vec<Gaussian>,
    /// E\[cₜ\], t = 1 … H.
    pub cost_mean: Vec<f64>,
    /// J = Σₜ E\[cₜ\] (undiscounted).
    pub value: f64,
}

impl LinearGaussian {
    /// A random instance: D ∈ 1..5, U ∈ 1..3, entries of A in ±0.6, of B and K in ±0.5,
    /// of b in ±0.3, z in ±1, W = RRᵀ/D + 0.05 I with R in ±1.
    pub fn random(rng: &mut StdRng, strategy: Strategy) -> Result<Self> {
        let d = rng.random_range(1..5);
        let u = rng.random_range(1..3);
        let mut random = |r: usize, c: usize, scale: f64| {
            DMatrix::from_fn(r, c, |_, _| rng.random_range(-scale..scale))
        };
        let a = random(d, d, 0.6);
        let b = random(d, u, 0.5);
        let k = random(u, d, 0.5);
        let offset = random(u, 1, 0.3).column(0).into_owned();
        let r = random(d, d, 1.0);
        let w = (&r * r.transpose()) / d as f64 + DMatrix::identity(d, d) * 0.05;
        let z = random(d, 1, 1.0).column(0).into_owned();
        let mut g = GraphBuilder::new(d);
        let x = g.state();
        let act = g.node("policy", LinearPolicy::new(k.clone(), offset.clone())?, &x)?;
        let xu = g.concat(&[&x, &act]);
        let mut ab = DMatrix::zeros(d, d + u);
        ab.view_mut((0, 0), (d, d)).copy_from(&a);
        ab.view_mut((0, d), (d, u)).copy_from(&b);
        let next = g.node("dynamics", Affine::new(ab, DVector::zeros(d))?, &xu)?;
        g.set_next_state(&next)?;
        g.cost("cost", QuadraticCost::new(z.clone(), w.clone())?, &next)?;
        g.mark("policy")?;
        // Strategies mix in one graph: the cost keeps its exact expectation.
        g.prefer("cost", &[Strategy::Exact]);
        Ok(LinearGaussian {
            plan: g.compile(&[strategy])?,
            a,
            b,
            k,
            offset,
            w,
            z,
        })
    }

    /// The closed loop's prediction from `x0`: mₜ₊₁ = F mₜ + B b, Sₜ₊₁ = F Sₜ Fᵀ with
    /// F = A + B K, and E\[c\] = tr(W S) + (m − z)ᵀ W (m − z).
    pub fn kalman(&self, x0: &Gaussian, horizon: usize) -> KalmanPrediction {
        let f = &self.a + &self.b * &self.k;
        let drift = &self.b * &self.offset;
        let (mut m, mut s) = (x0.mean().clone(), x0.cov().clone());
        let mut beliefs = vec![x0.clone()];
        let mut cost_mean = Vec::with_capacity(horizon);
        for _ in 0..horizon {
            m = &f * &m + &drift;
            s = &f * &s * f.transpose();
            let e = &m - &self.z;
            cost_mean.push((&self.w * &s).trace() + e.dot(&(&self.w * &e)));
            beliefs.push(Gaussian::new_unchecked(m.clone(), s.clone()));
        }
        let value = cost_mean.iter().sum();
        KalmanPrediction {
            beliefs,
            cost_mean,
            value,
        }
    }
}

/// The plan's rollout from `x0` against [`LinearGaussian::kalman`]: every belief's
/// mean and covariance, every expected cost and J, within `tolerance` relative to the
/// largest entry of each (at least 1).
pub fn check_kalman(
    graph: &LinearGaussian,
    x0: &Gaussian,
    horizon: usize,
    tolerance: f64,
) -> Result<CheckReport> {
    let rollout = graph.plan.rollout(x0, horizon)?;
    let want = graph.kalman(x0, horizon);
    let mut report = CheckReport::new(format!("Kalman prediction over {horizon} steps"), None);
    for (t, (got, kf)) in rollout.beliefs.iter().zip(&want.beliefs).enumerate() {
        report.compare_all(
            |i| format!("E[x{t}][{i}]"),
            got.mean().as_slice(),
            kf.mean().as_slice(),
            tolerance,
            1.0,
        )?;
        report.compare_all(
            |i| format!("Cov[x{t}] entry {i}"),
            got.cov().as_slice(),
            kf.cov().as_slice(),
            tolerance,
            1.0,
        )?;
    }
    report.compare_all(
        |t| format!("E[c{}]", t + 1),
        &rollout.cost_mean,
        &want.cost_mean,
        tolerance,
        1.0,
    )?;
    report.compare(
        || "J".into(),
        rollout.value,
        want.value,
        tolerance * want.value.abs().max(1.0),
    );
    Ok(report)
}
