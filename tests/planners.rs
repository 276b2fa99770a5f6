//! The sampling planners against problems whose optimum is known: a linear-quadratic
//! system (the optimal open-loop sequence from the normal equations, which is the
//! finite-horizon LQR's), also through particle rollouts of a compiled plan, MPPI's
//! update against its closed form on a one-step problem, and their errors on bad
//! input.

use nalgebra::{DMatrix, DVector};
use propel::Error;
use propel::belief::Gaussian;
use propel::costs::QuadraticCost;
use propel::graph::{GraphBuilder, Plan, Strategy};
use propel::planners::{
    ActionBox, BatchCost, Cem, CemConfig, Mppi, MppiConfig, ParticleCost, Planner, RandomShooting,
    mppi_update,
};
use propel::policies::OpenLoop;
use propel::transforms::Affine;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};

/// A double integrator x = [p, v], x⁺ = A x + B u (dt = 0.1), from x₀ = [1, 0], with
/// J(u) = Σₜ₌₁ᴴ xₜᵀxₜ + r Σₜ u_t² (r = 0.01) over H = 8 steps.
struct Lq {
    a: DMatrix<f64>,
    b: DVector<f64>,
    x0: DVector<f64>,
    r: f64,
    horizon: usize,
}

impl Lq {
    fn new() -> Self {
        Lq {
            a: DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 1.0]),
            b: DVector::from_vec(vec![0.005, 0.1]),
            x0: DVector::from_vec(vec![1.0, 0.0]),
            r: 0.01,
            horizon: 8,
        }
    }

    fn cost(&self, u: &[f64]) -> f64 {
        let mut x = self.x0.clone();
        let mut j = 0.0;
        for ut in u {
            x = &self.a * &x + &self.b * *ut;
            j += x.norm_squared() + self.r * ut * ut;
        }
        j
    }

    /// The minimiser of the quadratic J(u): x_t = Aᵗx₀ + Σ_{s<t} A^{t−1−s}B u_s, so
    /// J = Σₜ ‖Fₜ + Gₜu‖² + r‖u‖², minimised by (Σ GₜᵀGₜ + rI) u = −Σ GₜᵀFₜ.
    fn optimum(&self) -> Vec<f64> {
        let h = self.horizon;
        let mut lhs = DMatrix::identity(h, h) * self.r;
        let mut rhs = DVector::zeros(h);
        let mut f = self.x0.clone();
        let mut g = DMatrix::zeros(2, h);
        for t in 0..h {
            f = &self.a * &f;
            g = &self.a * &g;
            g.set_column(t, &self.b);
            lhs += g.transpose() * &g;
            rhs -= g.transpose() * &f;
        }
        let u = lhs.cholesky().expect("positive definite").solve(&rhs);
        u.as_slice().to_vec()
    }

    /// The same problem as a graph over `steps` steps: an open-loop action node
    /// marked per step, the linear step, the state's and the action's quadratic
    /// costs.
    fn plan(&self, steps: usize) -> Plan {
        let mut g = GraphBuilder::new(2);
        let x = g.state();
        let u = g
            .node("actions", OpenLoop::new(2, DVector::zeros(1)).unwrap(), &x)
            .unwrap();
        let xu = g.concat(&[&x, &u]);
        let mut ab = DMatrix::zeros(2, 3);
        ab.view_mut((0, 0), (2, 2)).copy_from(&self.a);
        ab.set_column(2, &self.b);
        let next = g
            .node("dynamics", Affine::new(ab, DVector::zeros(2)).unwrap(), &xu)
            .unwrap();
        g.set_next_state(&next).unwrap();
        let state_cost = QuadraticCost::new(DVector::zeros(2), DMatrix::identity(2, 2)).unwrap();
        g.cost("state", state_cost, &next).unwrap();
        let effort =
            QuadraticCost::new(DVector::zeros(1), DMatrix::identity(1, 1) * self.r).unwrap();
        g.cost("effort", effort, &u).unwrap();
        g.mark_per_step("actions", steps).unwrap();
        g.compile(&[Strategy::Exact]).unwrap()
    }

    fn batch(&self) -> impl Fn(&[Vec<f64>]) -> propel::Result<Vec<f64>> + '_ {
        move |c: &[Vec<f64>]| Ok(c.iter().map(|u| self.cost(u)).collect())
    }
}

#[test]
fn cem_finds_the_linear_quadratic_optimum() {
    let lq = Lq::new();
    let optimum = lq.optimum();
    let space = ActionBox::symmetric(lq.horizon, &[10.0]).unwrap();
    let config = CemConfig {
        iterations: 30,
        ..CemConfig::default()
    };
    let mut cem = Cem::new(space, config).unwrap();
    let mut rng = StdRng::seed_from_u64(3);
    let plan = cem.plan(&lq.batch(), &mut rng).unwrap();
    let (j, j_star) = (lq.cost(&plan.actions), lq.cost(&optimum));
    assert!(j - j_star < 1e-3 * j_star, "J {j} against {j_star}");
    assert!(
        (plan.actions[0] - optimum[0]).abs() < 0.02 * optimum[0].abs(),
        "first action {} against the LQR's {}",
        plan.actions[0],
        optimum[0]
    );
    assert_eq!(plan.cost, j);
}

#[test]
fn mppi_finds_the_linear_quadratic_optimum() {
    let lq = Lq::new();
    let optimum = lq.optimum();
    let space = ActionBox::symmetric(lq.horizon, &[10.0]).unwrap();
    let config = MppiConfig {
        samples: 4000,
        iterations: 60,
        temperature: 0.5,
        noise_std: 0.05,
    };
    let mut mppi = Mppi::new(space, config).unwrap();
    let mut rng = StdRng::seed_from_u64(4);
    let plan = mppi.plan(&lq.batch(), &mut rng).unwrap();
    let (j, j_star) = (lq.cost(&plan.actions), lq.cost(&optimum));
    assert!(j - j_star < 1e-2 * j_star, "J {j} against {j_star}");
    assert!(
        (plan.actions[0] - optimum[0]).abs() < 0.05 * optimum[0].abs(),
        "first action {} against the LQR's {}",
        plan.actions[0],
        optimum[0]
    );
}

#[test]
fn random_shooting_approaches_a_one_step_optimum() {
    let space = ActionBox::new(1, vec![-1.0, 0.0], vec![1.0, 2.0]).unwrap();
    let cost = |c: &[Vec<f64>]| -> propel::Result<Vec<f64>> {
        Ok(c.iter()
            .map(|u| (u[0] - 0.4).powi(2) + (u[1] - 1.5).powi(2))
            .collect())
    };
    let mut rs = RandomShooting::new(space, 20_000).unwrap();
    let plan = rs.plan(&cost, &mut StdRng::seed_from_u64(5)).unwrap();
    assert!(plan.cost < 1e-3, "best cost {}", plan.cost);
    assert_eq!(plan.evaluations, 20_000);
    assert!(plan.actions[1] >= 0.0 && plan.actions[1] <= 2.0);
}

/// S(u) = (u − a)²/2 with u = μ + ε, ε ~ N(0, σ²): the update tends to the mean of
/// N(μ, σ²)·exp(−S/λ), (μλ + aσ²)/(λ + σ²), within its Monte-Carlo error.
#[test]
fn mppi_update_equals_its_closed_form_on_one_step() {
    let (mu, a, sigma, lambda) = (0.2, 1.1, 0.5, 0.3);
    let mut rng = StdRng::seed_from_u64(6);
    let noise = Normal::new(0.0, sigma).unwrap();
    let eps: Vec<Vec<f64>> = (0..200_000).map(|_| vec![noise.sample(&mut rng)]).collect();
    let costs: Vec<f64> = eps
        .iter()
        .map(|e| 0.5 * (mu + e[0] - a) * (mu + e[0] - a))
        .collect();
    let updated = mppi_update(&[mu], &eps, &costs, lambda).unwrap()[0];
    let closed = (mu * lambda + a * sigma * sigma) / (lambda + sigma * sigma);
    // the tilted density's variance over the effective sample size
    let w: Vec<f64> = costs.iter().map(|s| (-s / lambda).exp()).collect();
    let ess = w.iter().sum::<f64>().powi(2) / w.iter().map(|x| x * x).sum::<f64>();
    let tilted_var = 1.0 / (1.0 / (sigma * sigma) + 1.0 / lambda);
    let tolerance = 4.0 * (tilted_var / ess).sqrt();
    assert!(
        (updated - closed).abs() < tolerance,
        "update {updated}, closed form {closed}, tolerance {tolerance}"
    );
}

#[test]
fn shifting_moves_the_warm_start_one_step() {
    let space = ActionBox::new(3, vec![-1.0, 0.0], vec![1.0, 4.0]).unwrap();
    let mut cem = Cem::new(space.clone(), CemConfig::default()).unwrap();
    cem.set_mean(&[0.1, 1.0, 0.2, 2.0, 0.3, 9.0]).unwrap();
    assert_eq!(cem.mean(), &[0.1, 1.0, 0.2, 2.0, 0.3, 4.0]);
    cem.shift();
    assert_eq!(cem.mean(), &[0.2, 2.0, 0.3, 4.0, 0.0, 2.0]);
    let mut mppi = Mppi::new(space, MppiConfig::default()).unwrap();
    mppi.shift();
    assert_eq!(mppi.mean(), &[0.0, 2.0, 0.0, 2.0, 0.0, 2.0]);
}

#[test]
fn bad_settings_and_bad_costs_are_typed_errors() {
    assert!(ActionBox::new(0, vec![-1.0], vec![1.0]).is_err());
    assert!(ActionBox::new(2, vec![1.0], vec![-1.0]).is_err());
    assert!(ActionBox::new(2, vec![-1.0], vec![f64::NAN]).is_err());
    assert!(matches!(
        ActionBox::new(2, vec![-1.0, 0.0], vec![1.0]),
        Err(Error::DimensionMismatch { .. })
    ));
    let space = ActionBox::symmetric(2, &[1.0]).unwrap();
    let bad_cem = CemConfig {
        elites: 500,
        ..CemConfig::default()
    };
    assert!(Cem::new(space.clone(), bad_cem).is_err());
    let bad_mppi = MppiConfig {
        temperature: 0.0,
        ..MppiConfig::default()
    };
    assert!(Mppi::new(space.clone(), bad_mppi).is_err());
    assert!(RandomShooting::new(space.clone(), 0).is_err());
    let mut cem = Cem::new(space.clone(), CemConfig::default()).unwrap();
    assert!(matches!(
        cem.set_mean(&[0.0]),
        Err(Error::DimensionMismatch { .. })
    ));

    let mut rng = StdRng::seed_from_u64(7);
    let too_few = |c: &[Vec<f64>]| -> propel::Result<Vec<f64>> { Ok(vec![0.0; c.len() - 1]) };
    let not_a_number =
        |c: &[Vec<f64>]| -> propel::Result<Vec<f64>> { Ok(c.iter().map(|_| f64::NAN).collect()) };
    let planners: Vec<Box<dyn Planner>> = vec![
        Box::new(cem.clone()),
        Box::new(Mppi::new(space.clone(), MppiConfig::default()).unwrap()),
        Box::new(RandomShooting::new(space, 10).unwrap()),
    ];
    for mut p in planners {
        let costs: [&dyn BatchCost; 2] = [&too_few, &not_a_number];
        assert!(matches!(
            p.plan(costs[0], &mut rng),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            p.plan(costs[1], &mut rng),
            Err(Error::NonFinite { .. })
        ));
    }
    // a failed re-plan leaves the warm start as it was
    assert!(cem.plan(&not_a_number, &mut rng).is_err());
    assert_eq!(cem.mean(), &[0.0, 0.0]);
}

/// The double integrator as a graph ([`Lq::plan`]) planned by CEM through particle
/// rollouts from a narrow x₀: the LQ optimum again.
#[test]
fn cem_through_particle_rollouts_of_a_plan() {
    let lq = Lq::new();
    let plan = lq.plan(lq.horizon);
    let x0 = Gaussian::new(lq.x0.clone(), DMatrix::identity(2, 2) * 1e-6).unwrap();

    let cost = ParticleCost {
        plan: &plan,
        x0: &x0,
        horizon: lq.horizon,
        particles: 20,
        seed: 9,
    };
    // the effort cost is read at step t from u_t, the state cost from x_{t+1}: the
    // same J as the closed-form problem, up to the particles' spread around x₀
    let one = plan
        .rollout_candidates(&[lq.optimum()], &x0, lq.horizon, 20, 9)
        .unwrap();
    assert!((one[0].value - lq.cost(&lq.optimum())).abs() < 1e-2 * lq.cost(&lq.optimum()));
    let mean_of_trajectories =
        one[0].trajectory_costs.iter().sum::<f64>() / one[0].trajectory_costs.len() as f64;
    assert!((mean_of_trajectories - one[0].value).abs() < 1e-12 * one[0].value);

    let space = ActionBox::symmetric(lq.horizon, &[10.0]).unwrap();
    let config = CemConfig {
        iterations: 30,
        ..CemConfig::default()
    };
    let mut cem = Cem::new(space, config).unwrap();
    let plan_out = cem.plan(&cost, &mut StdRng::seed_from_u64(10)).unwrap();
    let optimum = lq.optimum();
    assert!(
        (plan_out.actions[0] - optimum[0]).abs() < 0.02 * optimum[0].abs(),
        "first action {} against the LQR's {}",
        plan_out.actions[0],
        optimum[0]
    );
}

#[test]
fn candidates_roll_out_as_each_alone() {
    let lq = Lq::new();
    let mut plan = lq.plan(3);
    let x0 = Gaussian::new(lq.x0.clone(), DMatrix::identity(2, 2) * 0.1).unwrap();
    let thetas = vec![vec![0.5, -1.0, 2.0], vec![-3.0, 0.0, 1.0]];
    let all = plan.rollout_candidates(&thetas, &x0, 3, 50, 1).unwrap();
    for (theta, r) in thetas.iter().zip(&all) {
        plan.set_params(theta).unwrap();
        assert_eq!(&plan.rollout_particles(&x0, 3, 50, 1).unwrap(), r);
    }
    assert!(matches!(
        plan.rollout_candidates(&[vec![0.0; 2]], &x0, 3, 50, 1),
        Err(Error::DimensionMismatch { .. })
    ));
}
