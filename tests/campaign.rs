//! The bad-input campaign: 10 000 generated cases a run over the public API — random
//! graphs (dimensions, wiring, strategies, marked parameters, wrong ones included)
//! fed random data (NaN, ±∞, huge and tiny values, duplicated inputs that make K
//! singular, empty sets, non-PSD covariances, ragged rows, damaged checkpoints) —
//! asserting that nothing panics: every failure is a typed [`Error`] with a message,
//! and every variant of it is reached by some case.

use nalgebra::{DMatrix, DVector};
use propel::Error;
use propel::belief::{Gaussian, Moments};
use propel::costs::{QuadraticCost, SaturatingCost, TrigSaturatingCost};
use propel::derivatives::unpack_lower;
use propel::env::{CartPole, Pendulum, rk4_step};
use propel::graph::{GraphBuilder, PilcoLayout, Strategy as Propagation};
use propel::learning::{
    Algorithm, CHECKPOINT, Episode, Observer, Runner, Silent, Transitions, Trial,
};
use propel::linalg::{JitteredCholesky, check_psd, check_symmetric};
use propel::models::{Gp, TrainingOptions};
use propel::node::{Evaluate, ExactMoments, Node, Prediction, check_point};
use propel::optim::{MinimizeOptions, Objective, minimize};
use propel::policies::{LinearPolicy, Squashed};
use propel::scalar::Scalar;
use propel::testing::{MonteCarlo, check_monte_carlo};
use propel::transforms::{Affine, Sin};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};
use rand::rngs::StdRng;
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;

/// Cases per run.
const CASES: u32 = 10_000;

/// Every variant of [`Error`]; the campaign must reach each (add a new one here).
const VARIANTS: [&str; 14] = [
    "DimensionMismatch",
    "NonFinite",
    "NotSymmetric",
    "NotPositiveSemiDefinite",
    "NotPositiveDefinite",
    "InvalidArgument",
    "Graph",
    "UnsupportedStrategy",
    "Rollout",
    "Optimisation",
    "Load",
    "CheckFailed",
    "CheckpointFormat",
    "Write",
];

fn variant(e: &Error) -> &'static str {
    match e {
        Error::DimensionMismatch { .. } => "DimensionMismatch",
        Error::NonFinite { .. } => "NonFinite",
        Error::NotSymmetric { .. } => "NotSymmetric",
        Error::NotPositiveSemiDefinite { .. } => "NotPositiveSemiDefinite",
        Error::NotPositiveDefinite { .. } => "NotPositiveDefinite",
        Error::InvalidArgument { .. } => "InvalidArgument",
        Error::Graph { .. } => "Graph",
        Error::UnsupportedStrategy { .. } => "UnsupportedStrategy",
        Error::Rollout { .. } => "Rollout",
        Error::Optimisation { .. } => "Optimisation",
        Error::Load { .. } => "Load",
        Error::CheckFailed { .. } => "CheckFailed",
        Error::CheckpointFormat { .. } => "CheckpointFormat",
        Error::Write { .. } => "Write",
        _ => "unknown",
    }
}

/// The cases that passed, by family.
const OK: [&str; 9] = [
    "ok: graph",
    "ok: graph",
    "ok: beliefs",
    "ok: linalg",
    "ok: gp",
    "ok: plant",
    "ok: checkpoint",
    "ok: optimisation",
    "ok: kit or constructors",
];

/// Numbers a careless caller or a broken sensor hands over.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        12 => -3.0..3.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e300),
        1 => Just(-1e300),
        1 => Just(1e-300),
        2 => Just(0.0),
    ]
}

/// Fills shapes from a pool of generated numbers, cycling through it.
/// A tame pool hands finite, moderate numbers only (the wild ones folded into
/// [−3, 3]), so that a case gets past the input checks to the numerics behind them.
struct Pool<'a> {
    numbers: &'a [f64],
    next: usize,
    tame: bool,
}

impl Pool<'_> {
    fn take(&mut self) -> f64 {
        if self.numbers.is_empty() {
            return 0.5;
        }
        let x = self.numbers[self.next % self.numbers.len()];
        self.next += 1;
        if self.tame && (x.is_nan() || x.abs() > 3.0) {
            return 0.1 * (self.next % 30) as f64 - 1.5;
        }
        x
    }
    fn vector(&mut self, n: usize) -> DVector<f64> {
        DVector::from_fn(n, |_, _| self.take())
    }
    fn matrix(&mut self, r: usize, c: usize) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| self.take())
    }
    /// Symmetric, and positive definite when the numbers are tame.
    fn covariance(&mut self, n: usize) -> DMatrix<f64> {
        let a = self.matrix(n, n);
        &a * a.transpose() * 0.1 + DMatrix::identity(n, n) * 0.01
    }
    fn gaussian(&mut self, n: usize, checked: bool) -> propel::Result<Gaussian> {
        let (mean, cov) = (self.vector(n), self.covariance(n));
        if checked {
            Gaussian::new(mean, cov)
        } else {
            // The unchecked constructor is public: the engine must not trust it.
            Ok(Gaussian::new_unchecked(mean, cov))
        }
    }
}

/// One generated case: a family, a few sizes and choices, and a pool of numbers.
#[derive(Debug, Clone)]
struct Case {
    family: u8,
    sizes: Vec<usize>,
    choices: Vec<u8>,
    numbers: Vec<f64>,
}

fn case() -> impl Strategy<Value = Case> {
    (
        0u8..9,
        proptest::collection::vec(0usize..5, 8),
        proptest::collection::vec(any::<u8>(), 12),
        proptest::collection::vec(wild(), 0..40),
    )
        .prop_map(|(family, sizes, choices, numbers)| Case {
            family,
            sizes,
            choices,
            numbers,
        })
}

/// A user's point node: y_a = p₀·sin(x_a mod n) + x_a mod n, shape as asked.
#[derive(Debug)]
struct Wobble {
    input: usize,
    output: usize,
    gain: f64,
}

impl Node for Wobble {
    fn name(&self) -> &'static str {
        "Wobble"
    }
    fn input_dim(&self) -> usize {
        self.input
    }
    fn output_dim(&self) -> usize {
        self.output
    }
    fn params(&self) -> Vec<f64> {
        vec![self.gain]
    }
}

impl Evaluate for Wobble {
    fn evaluate_with<T: Scalar>(&self, p: &[T], x: &DVector<T>) -> propel::Result<Prediction<T>> {
        check_point(self, x)?;
        let n = x.len().max(1);
        let y = DVector::from_fn(self.output, |a, _| {
            let v = x.get(a % n).copied().unwrap_or_else(T::zero);
            p[0] * v.sin() + v
        });
        Ok(Prediction::point(y))
    }
}

const NAMES: [&str; 4] = ["policy", "dynamics", "cost", "nowhere"];

fn strategy(choice: u8, count: usize) -> Propagation {
    match choice % 4 {
        0 => Propagation::Exact,
        1 => Propagation::Linearize,
        2 => Propagation::unscented(),
        _ => Propagation::particles(count, 3),
    }
}

/// A random graph: policy, dynamics (affine, a GP, a user's point node or a sine),
/// wiring, next state, cost and marks — in half the cases each possibly wrong, in the
/// other half all right, so that the rollouts behind the checks run — compiled and
/// rolled out with and without gradients, and at a parameter vector.
fn graph(c: &Case, pool: &mut Pool) -> propel::Result<()> {
    let (s, ch) = (&c.sizes, &c.choices);
    // Mistake k (a chance of 1 in `odds`) is made only in the careless half.
    let wrong = |k: usize, odds: u8| ch[0] % 2 == 0 && ch[k] % odds == 0;
    let d = if wrong(1, 4) { s[0] } else { s[0].max(1) };
    let u_dim = if wrong(2, 4) { 0 } else { s[1] % 2 + 1 };
    let mut g = GraphBuilder::new(d);
    let x = g.state();
    let policy_in = if wrong(3, 5) { s[2] } else { d };
    let policy = LinearPolicy::new(pool.matrix(u_dim, policy_in), pool.vector(u_dim))?;
    let u = if ch[1] % 3 == 0 {
        let max_u = (0..u_dim).map(|_| pool.take().abs() + 0.1).collect();
        g.node(NAMES[0], Squashed::new(policy, max_u)?, &x)?
    } else {
        g.node(NAMES[0], policy, &x)?
    };
    let xu = g.concat(&[&x, &u]);
    let xu = if wrong(4, 6) {
        let picks: Vec<usize> = ch[5..8].iter().map(|&i| usize::from(i % 8)).collect();
        g.select(&xu, &picks)?
    } else {
        xu
    };
    let input = if wrong(5, 7) { s[3] } else { d + u_dim };
    let out = if wrong(6, 7) { s[4] } else { d };
    // A second node named "policy" is a mistake.
    let name = if wrong(7, 5) { NAMES[0] } else { NAMES[1] };
    let next = match ch[8] % 4 {
        0 => g.node(
            name,
            Affine::new(pool.matrix(out, input), pool.vector(out))?,
            &xu,
        )?,
        1 => {
            let n = s[5] + 1;
            let inputs = pool.matrix(n, input);
            let inputs = if ch[9] % 2 == 0 {
                // Duplicated rows: a singular Gram matrix without noise.
                DMatrix::from_fn(n, input, |i, j| inputs[(i / 2, j)])
            } else {
                inputs
            };
            let gp = Gp::new(inputs, pool.matrix(n, out), pool.matrix(input + 2, out))?;
            g.node(name, gp, &xu)?
        }
        2 => g.point_node(
            name,
            Wobble {
                input,
                output: out,
                gain: pool.take(),
            },
            &xu,
        )?,
        _ => {
            let span = input + usize::from(wrong(9, 3));
            let indices: Vec<usize> = (0..out).map(|i| (i + s[6]) % span.max(1)).collect();
            g.node(name, Sin::new(input, indices, vec![pool.take(); out])?, &xu)?
        }
    };
    if !wrong(10, 8) {
        g.set_next_state(&next)?;
    }
    if !wrong(11, 8) {
        let dc = if wrong(2, 5) { s[7] } else { d };
        let (target, weight) = (pool.vector(dc), pool.covariance(dc));
        if ch[10] % 2 == 0 {
            g.cost(NAMES[2], SaturatingCost::new(target, weight)?, &next)?;
        } else {
            g.cost(NAMES[2], QuadraticCost::new(target, weight)?, &next)?;
        }
    }
    let names = if ch[0] % 2 == 0 { 4 } else { 2 };
    for k in 0..usize::from(ch[11] % 3) {
        g.mark(NAMES[usize::from(ch[k + 3]) % names])?;
    }
    let chosen = strategy(ch[9] / 2, s[5] * 3 + usize::from(ch[0] % 2));
    let plan = if ch[0] % 2 == 0 {
        g.compile(&[chosen])?
    } else {
        // The careful caller offers a fallback for point-only nodes.
        g.compile(&[chosen, Propagation::Linearize])?
    };
    let x0 = pool.gaussian(d, !wrong(3, 4))?;
    let horizon = s[6] + usize::from(ch[0] % 2);
    plan.rollout(&x0, horizon)?;
    plan.rollout_with_gradient(&x0, horizon)?;
    let theta: Vec<f64> = (0..plan.params().len() + usize::from(wrong(4, 3)))
        .map(|_| pool.take())
        .collect();
    plan.rollout_at(&theta, &x0, horizon)?;
    Ok(())
}

/// Beliefs, moments and packed matrices of random sizes and values.
fn beliefs(c: &Case, pool: &mut Pool) -> propel::Result<()> {
    let (s, ch) = (&c.sizes, &c.choices);
    let mean = pool.vector(s[0]);
    let cov = match ch[0] % 4 {
        0 => pool.matrix(s[1], s[1]),
        1 => pool.matrix(s[0], s[1]),
        2 => -pool.covariance(s[0]),
        _ => pool.covariance(s[0]),
    };
    let flat: Vec<f64> = (0..s[2] * 3 + s[3]).map(|_| pool.take()).collect();
    let square = pool.matrix(s[2], s[2]);
    first([
        Gaussian::new(mean, cov).map(drop),
        Moments::unflatten(&flat, s[0], s[1]).map(drop),
        unpack_lower(&flat, s[4]).map(drop),
        check_symmetric("random matrix", &square),
        check_psd("random matrix", &square),
    ])
}

/// Every call of a family runs; the first error is the case's outcome.
fn first<const N: usize>(results: [propel::Result<()>; N]) -> propel::Result<()> {
    results.into_iter().collect()
}

/// Jittered Cholesky of random (often indefinite) matrices.
fn linalg(c: &Case, pool: &mut Pool) -> propel::Result<()> {
    let (s, ch) = (&c.sizes, &c.choices);
    let n = s[0] + 1;
    let a = match ch[0] % 3 {
        0 => pool.matrix(n, s[1] + 1),
        1 => {
            let a = pool.matrix(n, n);
            &a + a.transpose()
        }
        _ => pool.covariance(n),
    };
    let chol = JitteredCholesky::factor("random matrix", &a)?;
    let _ = chol.log_det();
    Ok(())
}

/// A GP built or trained on random data, then queried.
fn gp(c: &Case, pool: &mut Pool) -> propel::Result<()> {
    let (s, ch) = (&c.sizes, &c.choices);
    let (n, d, e) = (s[0] + usize::from(ch[0] % 4 != 0) * 3, s[1], s[2]);
    let inputs = pool.matrix(n, d);
    let mut targets = pool.matrix(n, e);
    if ch[1] % 3 == 0 && e > 0 {
        // A state that never moved in a short trial: one constant target column.
        targets.column_mut(0).fill(1.0);
    }
    let gp = if ch[2] % 2 == 0 {
        let mut options = TrainingOptions::default();
        options.optimizer.max_iterations = u64::from(ch[3] % 12);
        Gp::fit(inputs, targets, &options)?.0
    } else {
        Gp::new(inputs, targets, pool.matrix(d + 2, e))?
    };
    let input = pool.gaussian(s[3], ch[4] % 3 != 0)?;
    gp.propagate(&input)?;
    gp.predict(&pool.vector(s[4]))?;
    Ok(())
}

/// The simulated systems and PILCO's plant layout with random indices and data.
fn plant(c: &Case, pool: &mut Pool) -> propel::Result<()> {
    let (s, ch) = (&c.sizes, &c.choices);
    let (x, u) = (pool.vector(s[0]), pool.vector(s[1]));
    let dt = pool.take();
    let step = if ch[0] % 2 == 0 {
        rk4_step(&CartPole::default(), x.as_slice(), u.as_slice(), dt, s[2])
    } else {
        rk4_step(&Pendulum::default(), x.as_slice(), u.as_slice(), dt, s[2])
    };
    let index = |k: usize| usize::from(ch[k] % 7);
    let layout = PilcoLayout {
        state_dim: s[3],
        angles: (0..s[4] % 3).map(|k| index(k + 1)).collect(),
        policy_inputs: (0..s[5]).map(|k| index(k + 3)).collect(),
        dynamics_inputs: (0..s[6]).map(|k| index(k + 5)).collect(),
        differences: (0..s[7] % 3).map(|k| index(k + 8)).collect(),
    };
    let mut data = Transitions::default();
    for k in 0..s[2] {
        let ragged = usize::from(ch[10] % 5 == 0 && k == 1);
        data.push(
            (0..s[3] + ragged).map(|_| pool.take()).collect(),
            (0..s[1]).map(|_| pool.take()).collect(),
            (0..s[3]).map(|_| pool.take()).collect(),
        );
    }
    first([
        step.map(drop),
        data.model_data(&layout).map(drop),
        layout.check(),
        layout.augment(x.as_slice()).map(drop),
        layout.select(x.as_slice(), &layout.policy_inputs).map(drop),
    ])
}

/// A stand-in algorithm for the checkpoint family.
struct Steady(Vec<f64>);

impl Algorithm for Steady {
    type State = Vec<f64>;
    fn trial(
        &mut self,
        trial: usize,
        _: &mut StdRng,
        _: &mut dyn Observer,
    ) -> propel::Result<Trial> {
        let episode = Episode {
            states: Vec::new(),
            actions: Vec::new(),
            costs: Vec::new(),
        };
        Ok(Trial::exploration(trial, episode, false))
    }
    fn state(&self) -> Vec<f64> {
        self.0.clone()
    }
    fn restore(&mut self, state: Vec<f64>) -> propel::Result<()> {
        self.0 = state;
        Ok(())
    }
}

/// A run's checkpoint, damaged at random (cut, bytes overwritten, its format or a
/// field changed), loaded back; or a run asked to write where it cannot.
fn checkpoint(c: &Case, pool: &mut Pool, root: &std::path::Path, id: usize) -> propel::Result<()> {
    let (s, ch) = (&c.sizes, &c.choices);
    let dir = root.join(format!("case{id}"));
    let mut runner = Runner::new(1, s[0] % 2);
    runner.checkpoint_dir = Some(if ch[0] % 6 == 0 {
        // Below a plain file: the folder cannot be made.
        root.join("a-file").join("run")
    } else {
        dir.clone()
    });
    let finite: Vec<f64> = (0..s[1])
        .map(|_| pool.take())
        .filter(|x| x.is_finite())
        .collect();
    runner.run(&mut Steady(finite), &mut Silent)?;
    let path = dir.join(CHECKPOINT);
    let mut bytes = std::fs::read(&path).map_err(|e| Error::invalid("test", e.to_string()))?;
    match ch[1] % 5 {
        0 => bytes.truncate(usize::from(ch[2]) * bytes.len() / 256),
        1 => {
            for k in 0..usize::from(ch[3] % 4) + 1 {
                let at = (usize::from(ch[4 + k]) * 97) % bytes.len().max(1);
                if let Some(b) = bytes.get_mut(at) {
                    *b = ch[8 + k];
                }
            }
        }
        2 => {
            let text = String::from_utf8_lossy(&bytes).replacen(
                "\"format\":1",
                &format!("\"format\":{}", ch[2]),
                1,
            );
            bytes = text.into_bytes();
        }
        3 => {
            let text = String::from_utf8_lossy(&bytes).replacen("\"seed\":1", "\"seed\":-1", 1);
            bytes = text.into_bytes();
        }
        _ => {}
    }
    std::fs::write(&path, &bytes).map_err(|e| Error::invalid("test", e.to_string()))?;
    let loaded = Runner::load::<Vec<f64>>(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    loaded.map(|_| ())
}

/// f(x) = Σ wᵢ·(xᵢ − 1)² with random weights; NaN and ∞ included.
struct Wild(Vec<f64>);

impl Objective for Wild {
    fn value_and_gradient(&self, x: &[f64]) -> propel::Result<(f64, Vec<f64>)> {
        let f = x
            .iter()
            .zip(&self.0)
            .map(|(x, w)| w * (x - 1.0).powi(2))
            .sum();
        let g = x
            .iter()
            .zip(&self.0)
            .map(|(x, w)| 2.0 * w * (x - 1.0))
            .collect();
        Ok((f, g))
    }
}

/// L-BFGS on random objectives, starting points and settings.
fn optimisation(c: &Case, pool: &mut Pool) -> propel::Result<()> {
    let (s, ch) = (&c.sizes, &c.choices);
    let n = s[0];
    let weights: Vec<f64> = (0..n).map(|_| pool.take()).collect();
    let x0: Vec<f64> = (0..n + usize::from(ch[0] % 5 == 0))
        .map(|_| pool.take())
        .collect();
    let options = MinimizeOptions {
        max_iterations: u64::from(ch[1] % 20),
        memory: usize::from(ch[2] % 4),
        tolerance_grad: if ch[3] % 4 == 0 { pool.take() } else { 1e-8 },
        ..MinimizeOptions::default()
    };
    minimize(&Wild(weights), x0, &options)?;
    Ok(())
}

/// The testing kit's Monte-Carlo check on a linear map with wrong moments.
fn kit(c: &Case, pool: &mut Pool) -> propel::Result<()> {
    let (s, ch) = (&c.sizes, &c.choices);
    let d = s[0] + 1;
    let input = pool.gaussian(d, true)?;
    let scale = 1.0 + f64::from(ch[0] % 3) * pool.take();
    let f = move |x: &DVector<f64>, _: &mut StdRng| Ok(x * scale);
    let claimed = Moments {
        mean: pool.vector(d + usize::from(ch[1] % 7 == 0)),
        cov: pool.covariance(d),
        io: DMatrix::identity(d, d),
    };
    let mc = MonteCarlo {
        samples: 32 * (s[1] + 1),
        ..MonteCarlo::default()
    };
    check_monte_carlo("random", &claimed, &input, f, &mc)?.ensure()?;
    Ok(())
}

/// Constructors of costs, policies and transforms with random shapes and numbers,
/// then one propagation.
fn constructors(c: &Case, pool: &mut Pool) -> propel::Result<()> {
    let (s, ch) = (&c.sizes, &c.choices);
    let d = s[0];
    let input = pool.gaussian(d, true)?;
    let moments = match ch[0] % 5 {
        0 => TrigSaturatingCost::new(
            vec![s[1]],
            pool.matrix(d + 1, s[2]),
            pool.vector(d),
            vec![pool.take(); s[3]],
        )?
        .propagate(&input)?,
        1 => Squashed::new(
            LinearPolicy::new(pool.matrix(s[1], d), pool.vector(s[2]))?,
            vec![pool.take(); s[3]],
        )?
        .propagate(&input)?,
        2 => Sin::new(
            d,
            (0..s[1]).map(|k| (k * 3 + s[2]) % (d + 2)).collect(),
            vec![pool.take(); s[3]],
        )?
        .propagate(&input)?,
        3 => Affine::new(pool.matrix(s[1], s[2]), pool.vector(s[3]))?.propagate(&input)?,
        _ => SaturatingCost::new(pool.vector(s[1]), pool.matrix(s[2], s[2]))?.propagate(&input)?,
    };
    propel::linalg::check_finite("moments", moments.mean.as_slice())
}

#[test]
fn ten_thousand_bad_inputs_give_typed_errors_and_no_panic() {
    let root = std::env::temp_dir().join(format!("propel-campaign-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).expect("folder");
    std::fs::write(root.join("a-file"), b"not a folder").expect("file");
    let reached: RefCell<BTreeMap<&'static str, usize>> = RefCell::new(BTreeMap::new());
    let counter = RefCell::new(0usize);
    let mut runner = TestRunner::new(Config {
        cases: CASES,
        failure_persistence: None,
        ..Config::default()
    });
    let result = runner.run(&case(), |c| {
        let id = {
            let mut k = counter.borrow_mut();
            *k += 1;
            *k
        };
        let root: PathBuf = root.clone();
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let mut pool = Pool {
                numbers: &c.numbers,
                next: 0,
                tame: c.choices[11] % 3 != 0,
            };
            match c.family {
                0 | 1 => graph(&c, &mut pool),
                2 => beliefs(&c, &mut pool),
                3 => linalg(&c, &mut pool),
                4 => gp(&c, &mut pool),
                5 => plant(&c, &mut pool),
                6 => checkpoint(&c, &mut pool, &root, id),
                7 => optimisation(&c, &mut pool),
                _ => {
                    if c.choices[11] % 2 == 0 {
                        kit(&c, &mut pool)
                    } else {
                        constructors(&c, &mut pool)
                    }
                }
            }
        }));
        let outcome = outcome.map_err(|_| TestCaseError::fail(format!("panicked on {c:?}")))?;
        let mut reached = reached.borrow_mut();
        match outcome {
            Ok(()) => *reached.entry(OK[usize::from(c.family)]).or_default() += 1,
            Err(e) => {
                prop_assert!(!e.to_string().is_empty(), "an empty message for {c:?}");
                let mut e = &e;
                loop {
                    *reached.entry(variant(e)).or_default() += 1;
                    match e {
                        Error::Rollout { source, .. } => e = source,
                        _ => break,
                    }
                }
            }
        }
        Ok(())
    });
    let _ = std::fs::remove_dir_all(&root);
    result.expect("no case panicked");
    let reached = reached.into_inner();
    println!("{reached:?}");
    assert!(
        !reached.contains_key("unknown"),
        "a variant missing from VARIANTS"
    );
    for v in VARIANTS {
        assert!(
            reached.contains_key(v),
            "no case reached Error::{v}: {reached:?}"
        );
    }
}
