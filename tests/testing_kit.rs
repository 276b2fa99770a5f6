//! The testing kit catches what it is for: a node with a planted wrong derivative,
//! a wrong variance or a wrong hand adjoint fails the matching check, and the same
//! node without the fault passes all of them.

use nalgebra::{DMatrix, DVector, dmatrix, dvector};
use propel::belief::{Gaussian, Moments};
use propel::derivatives::{MomentAdjoint, MomentJacobian, moment_jacobian_at};
use propel::node::{ExactMoments, Node};
use propel::scalar::Scalar;
use propel::testing::{
    MonteCarlo, check_adjoint, check_covariance, check_derivatives, check_monte_carlo,
};
use propel::{Error, Result};
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};

/// Which fault the node carries.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    None,
    /// ∂M/∂m lost: the mean goes through f64.
    Derivative,
    /// The output variance 10 % too large.
    Variance,
    /// The hand adjoint's m̄ twice what it should be.
    Adjoint,
}

/// y = θ₀·x₀ + θ₁·x₁ + ε, ε ~ N(0, 0.01): D = 2, E = 1.
#[derive(Debug)]
struct Linear(Fault);

const NOISE: f64 = 0.01;

impl Node for Linear {
    fn name(&self) -> &'static str {
        "Linear"
    }
    fn input_dim(&self) -> usize {
        2
    }
    fn output_dim(&self) -> usize {
        1
    }
    fn params(&self) -> Vec<f64> {
        vec![0.8, -1.5]
    }
}

impl ExactMoments for Linear {
    fn moments_with<T: Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        let w = DVector::from_vec(p.to_vec());
        let mut mean = w.dot(m);
        if self.0 == Fault::Derivative {
            mean = T::cst(mean.re());
        }
        let mut var = w.dot(&(s * &w)) + T::cst(NOISE);
        if self.0 == Fault::Variance {
            var *= T::cst(1.1);
        }
        Ok(Moments {
            mean: DVector::from_element(1, mean),
            cov: DMatrix::from_element(1, 1, var),
            io: DMatrix::from_column_slice(2, 1, w.as_slice()),
        })
    }

    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        // The dense dual-number Jacobian stands in for a hand-derived adjoint here.
        Some(
            moment_jacobian_at(self, input.mean(), input.cov(), params).map(
                |mut j: MomentJacobian| {
                    if self.0 == Fault::Adjoint {
                        j.dm *= 2.0;
                    }
                    Box::new(j) as Box<dyn MomentAdjoint>
                },
            ),
        )
    }
}

fn point(x: &DVector<f64>, rng: &mut StdRng) -> Result<DVector<f64>> {
    let e: f64 = StandardNormal.sample(rng);
    Ok(dvector![0.8 * x[0] - 1.5 * x[1] + NOISE.sqrt() * e])
}

fn input() -> Gaussian {
    Gaussian::new(dvector![0.4, -0.3], dmatrix![0.3, 0.1; 0.1, 0.2]).expect("input")
}

/// All three checks on one node; Ok(names of the failed checks).
fn failures(node: &Linear) -> Result<Vec<&'static str>> {
    let g = input();
    let mut failed = Vec::new();
    let mc = MonteCarlo {
        samples: 200_000,
        seed: 7,
        ..MonteCarlo::default()
    };
    if !check_monte_carlo("Linear", &node.propagate(&g)?, &g, point, &mc)?.passed() {
        failed.push("monte carlo");
    }
    if !check_derivatives("Linear", node, &g, true, 1e-6)?.passed() {
        failed.push("derivatives");
    }
    for params in [None, Some(&[0.5, 0.2][..])] {
        if !check_adjoint("Linear", node, &g, params, 3, 1e-12)?.passed() {
            failed.push("adjoint");
            break;
        }
    }
    Ok(failed)
}

#[test]
fn each_planted_fault_is_caught_by_its_check_and_only_there() -> Result<()> {
    assert_eq!(failures(&Linear(Fault::None))?, Vec::<&str>::new());
    assert_eq!(failures(&Linear(Fault::Derivative))?, vec!["derivatives"]);
    assert_eq!(failures(&Linear(Fault::Variance))?, vec!["monte carlo"]);
    assert_eq!(failures(&Linear(Fault::Adjoint))?, vec!["adjoint"]);
    Ok(())
}

#[test]
fn a_failed_check_is_a_typed_error_with_the_worst_entry() -> Result<()> {
    let g = input();
    let report = check_derivatives("Linear", &Linear(Fault::Derivative), &g, false, 1e-6)?;
    match report.ensure() {
        Err(Error::CheckFailed {
            what, got, want, ..
        }) => {
            assert!(what.contains("M[0]"), "{what}");
            assert_eq!(got, 0.0);
            assert!((want.abs() - 0.8).abs() < 1e-6 || (want.abs() - 1.5).abs() < 1e-6);
        }
        other => panic!("expected CheckFailed, got {other:?}"),
    }
    assert!(!check_covariance("bad", &dmatrix![1.0, 0.0; 0.0, -0.5]).passed());
    Ok(())
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(8))]

    /// Every Gaussian strategy is the Kalman prediction on linear-Gaussian graphs, and
    /// the check sees a plan whose dynamics differ from the model it is compared with.
    #[test]
    fn the_kalman_check_passes_exact_plans_and_catches_a_wrong_model(
        (mut graph, x0) in propel::testing::strategies::linear_gaussian(propel::graph::Strategy::Exact)
    ) {
        propel::testing::check_kalman(&graph, &x0, 5, 1e-11)?.ensure()?;
        graph.a[(0, 0)] += 0.05;
        proptest::prop_assert!(!propel::testing::check_kalman(&graph, &x0, 5, 1e-11)?.passed());
    }
}

/// The batch forms the crate's nodes override (matrix products, one residual buffer)
/// agree with their point forms, and a batch form that is off is caught.
#[test]
fn batch_forms_agree_with_point_forms_and_a_wrong_one_is_caught() -> Result<()> {
    use propel::costs::TrigSaturatingCost;
    use propel::node::{Evaluate, Prediction};
    use propel::testing::check_batch_form;
    use propel::transforms::{Affine, Trig};
    let xs = DMatrix::from_fn(9, 4, |i, k| ((5 * i + 3 * k) as f64 * 0.37).sin() * 4.0);
    let affine = Affine::new(
        DMatrix::from_fn(3, 4, |i, k| (i as f64 - k as f64) * 0.4),
        dvector![0.1, -2.0, 3.0],
    )?;
    check_batch_form("Affine", &affine, &xs, 1e-14)?.ensure()?;
    check_batch_form(
        "Trig",
        &Trig::new(4, vec![3, 1], vec![1.0, 0.5])?,
        &xs,
        1e-14,
    )?
    .ensure()?;
    let target = dvector![0.0, 0.0, 0.0, std::f64::consts::PI];
    let cost = TrigSaturatingCost::cart_pole(0.5, target, vec![0.25, 1.0])?;
    check_batch_form("TrigSaturatingCost", &cost, &xs, 1e-13)?.ensure()?;

    /// An affine map whose batch form forgets the offset.
    #[derive(Debug)]
    struct NoOffset(Affine);
    impl Node for NoOffset {
        fn name(&self) -> &'static str {
            "NoOffset"
        }
        fn input_dim(&self) -> usize {
            self.0.input_dim()
        }
        fn output_dim(&self) -> usize {
            self.0.output_dim()
        }
        fn params(&self) -> Vec<f64> {
            Vec::new()
        }
    }
    impl Evaluate for NoOffset {
        fn evaluate_with<T: Scalar>(&self, p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
            self.0.evaluate_with(p, x)
        }
        fn evaluate_rows(&self, xs: &DMatrix<f64>) -> Result<(DMatrix<f64>, Option<DMatrix<f64>>)> {
            let (y, v) = self.0.evaluate_rows(xs)?;
            Ok((y.add_scalar(-0.1), v))
        }
    }
    let report = check_batch_form("NoOffset", &NoOffset(affine), &xs, 1e-10)?;
    assert!(!report.passed(), "{report:?}");
    Ok(())
}

/// The double pendulums' costs (two angles, pilco-matlab's loss_dp and loss_cdp): the
/// point cost, which scores real trials, is the moments' limit for a belief shrinking
/// to a point, and the moments' derivatives agree with finite differences at a wide
/// belief. (The moments are pilco-matlab's to 1e-11 in the conformance fixtures.)
/// Monte Carlo of the point cost is no check of them: the cost is exact for a Gaussian
/// [x; sin θ; cos θ], which the trig augmentation moment-matches, so at σ ≈ 0.1 rad
/// loss_dp's variance is 3 % below the sampled one (σ ≈ 0.55: 0.042 against 0.051),
/// in pilco-matlab as here.
#[test]
fn double_pendulum_costs_are_their_point_cost_in_the_limit() -> Result<()> {
    use propel::costs::TrigSaturatingCost;
    use propel::node::Evaluate;
    let dp = TrigSaturatingCost::double_pendulum([0.5, 0.5], DVector::zeros(4), vec![0.5])?;
    let cdp =
        TrigSaturatingCost::cart_double_pendulum([1.0, 1.0], DVector::zeros(6), vec![0.5, 1.5])?;
    for (name, cost, mean) in [
        ("loss_dp", dp, dvector![0.5, -1.0, 0.6, -0.4]),
        ("loss_cdp", cdp, dvector![0.2, 0.1, 0.5, -1.0, 0.4, -0.3]),
    ] {
        let d = mean.len();
        let tight = Gaussian::new(mean.clone(), DMatrix::identity(d, d) * 1e-14)?;
        let (limit, point) = (
            cost.propagate(&tight)?.mean[0],
            cost.evaluate(&mean)?.mean[0],
        );
        if (limit - point).abs() > 1e-10 {
            return Err(Error::invalid(
                name,
                format!("moments {limit} at a point, cost {point}"),
            ));
        }
        let wide = DMatrix::from_fn(d, d, |i, k| if i == k { 0.3 } else { 0.05 });
        check_derivatives(name, &cost, &Gaussian::new(mean, wide)?, false, 1e-6)?.ensure()?;
    }
    Ok(())
}
