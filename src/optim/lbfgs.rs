//! The L-BFGS driver.

use crate::error::{Error, Result};
use argmin::core::{CostFunction, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;

/// A differentiable function to minimise.
pub trait Objective {
    /// f(x) and ∇f(x).
    fn value_and_gradient(&self, x: &[f64]) -> Result<(f64, Vec<f64>)>;
}

/// Settings of [`minimize`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MinimizeOptions {
    /// Largest number of L-BFGS iterations (default 300).
    pub max_iterations: u64,
    /// Number of correction pairs kept (default 10).
    pub memory: usize,
    /// Stop when ‖∇f‖ falls below this (default 1e-6).
    pub tolerance_grad: f64,
    /// Stop when one iteration lowers f by less than this (default 0: only the
    /// gradient tolerance and the budget stop).
    #[serde(default)]
    pub tolerance_cost: f64,
    /// The length of the first step. L-BFGS's first step is −∇f unscaled, which
    /// overshoots wildly when the gradient is large; with `Some(δ)` the problem is
    /// rescaled, x = x₀ + c·y with c² = δ/‖∇f(x₀)‖, so that the first step has length δ
    /// (default `None`: unscaled).
    #[serde(default)]
    pub initial_step: Option<f64>,
    /// When a line search fails (no descent within its budget), argmin stops with an
    /// error, or the run ends at an iterate worse than the best point it evaluated,
    /// start again from the best point, rescaled, up to this many times within the
    /// iteration budget (default 0).
    #[serde(default)]
    pub retries: usize,
    /// The length of a retry's first step (default `None`: as `initial_step`). A
    /// retry starts from the best point with L-BFGS's memory cleared, so its first
    /// step is −∇f again: where the failed line search left the region in which f is
    /// defined, a short first step keeps the retry from failing the same way.
    #[serde(default)]
    pub retry_step: Option<f64>,
    /// The most evaluations of f and ∇f one run may spend (default `None`: 25 per
    /// iteration of `max_iterations`, at least 100). A line search can otherwise
    /// evaluate without end inside one iteration: on an objective unbounded below
    /// (a GP's likelihood on a constant target column, whose noise level can shrink
    /// forever) it extrapolates step after step. When the budget runs out the run
    /// ends at the best point, with `budget_exhausted` set and the reason in
    /// `termination`.
    #[serde(default)]
    pub max_evaluations: Option<u64>,
}

impl MinimizeOptions {
    /// The evaluation budget of one run ([`max_evaluations`](Self::max_evaluations)).
    pub fn evaluation_budget(&self) -> u64 {
        self.max_evaluations
            .unwrap_or_else(|| self.max_iterations.saturating_mul(25).max(100))
    }
}

impl Default for MinimizeOptions {
    fn default() -> Self {
        MinimizeOptions {
            max_iterations: 300,
            memory: 10,
            tolerance_grad: 1e-6,
            tolerance_cost: 0.0,
            initial_step: None,
            retries: 0,
            retry_step: None,
            max_evaluations: None,
        }
    }
}

/// The outcome of [`minimize`]: the best point evaluated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Minimum {
    /// The best parameters found.
    pub x: Vec<f64>,
    /// f at `x`.
    pub value: f64,
    /// L-BFGS iterations performed.
    pub iterations: u64,
    /// Evaluations of f and ∇f.
    pub evaluations: usize,
    /// Why the optimiser stopped (argmin's termination reason, or the error that
    /// ended it).
    pub termination: String,
    /// Whether the iteration or evaluation budget ran out before any other stopping
    /// rule held (the point may still be far from a minimum).
    #[serde(default)]
    pub budget_exhausted: bool,
}

/// How a run that stopped at an iterate worse than the best point it evaluated says
/// so (on a non-convex objective the line search can accept a step uphill of an
/// earlier trial point; measured on PILCO's J at 600 cart-pole points: the best point
/// 39.26, the run stopped by its cost tolerance at 39.64). Such a run is retried from
/// the best point like a failed line search.
const ABOVE_BEST: &str = "ended above its best point";

/// A parameter vector with its value and gradient.
type Evaluation = (Vec<f64>, f64, Vec<f64>);

/// What the evaluations have seen: the last point (memo), the best one (with its
/// gradient), and how many trial points failed, with the last reason.
#[derive(Default)]
struct Tracker {
    last: RefCell<Option<Evaluation>>,
    best: RefCell<Option<Evaluation>>,
    evaluations: RefCell<usize>,
    failures: RefCell<usize>,
    last_failure: RefCell<Option<String>>,
    /// Whether an evaluation was refused for want of budget.
    exhausted: RefCell<bool>,
}

struct Memo<'a, O> {
    objective: &'a O,
    seen: &'a Tracker,
    /// Evaluations allowed.
    budget: usize,
}

/// How a run handed a non-finite trial point says so.
const NON_FINITE_STEP: &str = "a non-finite trial point";

/// How a run that ran out of evaluations says so.
const EVALUATIONS_EXHAUSTED: &str = "evaluation budget exhausted";

impl<O: Objective> Memo<'_, O> {
    fn eval(&self, x: &[f64]) -> std::result::Result<(f64, Vec<f64>), argmin::core::Error> {
        if let Some((lx, f, g)) = self.seen.last.borrow().as_ref()
            && lx.as_slice() == x
        {
            return Ok((*f, g.clone()));
        }
        // A trial point with a non-finite entry comes from a search direction or step
        // that is itself non-finite: no shorter step can mend it, so the run ends
        // here instead of spending its whole evaluation budget on such points (the
        // latent-task training of meta-RL seed 7 spent 24 957 evaluations so and
        // stopped after 24 of its 1 000 iterations).
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(argmin::core::Error::msg(format!(
                "{NON_FINITE_STEP} (entry {i} is {})",
                x[i]
            )));
        }
        if *self.seen.evaluations.borrow() >= self.budget {
            *self.seen.exhausted.borrow_mut() = true;
            return Err(argmin::core::Error::msg(format!(
                "{EVALUATIONS_EXHAUSTED} ({} evaluations)",
                self.budget
            )));
        }
        *self.seen.evaluations.borrow_mut() += 1;
        let outcome = match self.objective.value_and_gradient(x) {
            Ok((_, g)) if g.len() != x.len() => Err(format!(
                "the objective's gradient has {} entries for {} parameters",
                g.len(),
                x.len()
            )),
            Ok((f, g)) if f.is_finite() && g.iter().all(|v| v.is_finite()) => Ok((f, g)),
            Ok((f, _)) => Err(format!("non-finite objective {f} or gradient")),
            Err(e) => Err(e.to_string()),
        };
        let (f, g) = match outcome {
            Ok(v) => v,
            Err(reason) => {
                // A trial point that cannot be evaluated is reported to the line
                // search as a point higher than the best by 1 + |f_best|, with the best
                // point's gradient, so that it backtracks (More–Thuente brackets the
                // step and interpolates into the valid part); it never becomes the best.
                let best = self.seen.best.borrow();
                let Some((_, bf, bg)) = best.as_ref() else {
                    return Err(argmin::core::Error::msg(reason));
                };
                *self.seen.failures.borrow_mut() += 1;
                *self.seen.last_failure.borrow_mut() = Some(reason);
                return Ok((bf + 1.0 + bf.abs(), bg.clone()));
            }
        };
        let better = self
            .seen
            .best
            .borrow()
            .as_ref()
            .is_none_or(|(_, bf, _)| f < *bf);
        if better {
            *self.seen.best.borrow_mut() = Some((x.to_vec(), f, g.clone()));
        }
        *self.seen.last.borrow_mut() = Some((x.to_vec(), f, g.clone()));
        Ok((f, g))
    }
}

impl<O: Objective> CostFunction for Memo<'_, O> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Vec<f64>) -> std::result::Result<f64, argmin::core::Error> {
        Ok(self.eval(x)?.0)
    }
}

impl<O: Objective> Gradient for Memo<'_, O> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, x: &Vec<f64>) -> std::result::Result<Vec<f64>, argmin::core::Error> {
        Ok(self.eval(x)?.1)
    }
}

/// Minimises `objective` from `x0` with L-BFGS (More–Thuente line search).
///
/// Fails only when not even `x0` can be evaluated to a finite value; any later
/// failure ends the run at the best point seen, with the reason in
/// [`Minimum::termination`].
///
/// ```
/// use propel::optim::{minimize, MinimizeOptions, Objective};
/// struct Bowl;
/// impl Objective for Bowl {
///     fn value_and_gradient(&self, x: &[f64]) -> propel::Result<(f64, Vec<f64>)> {
///         Ok(((x[0] - 1.0).powi(2) + 10.0 * (x[1] + 2.0).powi(2), vec![2.0 * (x[0] - 1.0), 20.0 * (x[1] + 2.0)]))
///     }
/// }
/// let m = minimize(&Bowl, vec![0.0, 0.0], &MinimizeOptions::default()).unwrap();
/// assert!((m.x[0] - 1.0).abs() < 1e-6 && (m.x[1] + 2.0).abs() < 1e-6);
/// ```
pub fn minimize<O: Objective>(
    objective: &O,
    x0: Vec<f64>,
    options: &MinimizeOptions,
) -> Result<Minimum> {
    for (name, step) in [
        ("initial_step", options.initial_step),
        ("retry_step", options.retry_step),
    ] {
        if let Some(step) = step
            && !(step > 0.0 && step.is_finite())
        {
            return Err(Error::invalid(
                name,
                format!("a first step's length must be positive and finite, not {step}"),
            ));
        }
    }
    let mut best = scaled_run(objective, x0, options, options.max_iterations)?;
    let (mut iterations, mut evaluations) = (best.iterations, best.evaluations);
    let mut notes = vec![best.termination.clone()];
    let retry = MinimizeOptions {
        initial_step: options.retry_step.or(options.initial_step),
        ..options.clone()
    };
    for _ in 0..options.retries {
        let left = options.max_iterations.saturating_sub(iterations);
        let failed = best.termination.starts_with("Line search")
            || best.termination.starts_with("stopped by error")
            || best.termination.starts_with(ABOVE_BEST);
        if !failed || left == 0 || best.budget_exhausted {
            break;
        }
        let next = scaled_run(objective, best.x.clone(), &retry, left)?;
        iterations += next.iterations.max(1);
        evaluations += next.evaluations;
        notes.push(format!(
            "restarted from the best point: {}",
            next.termination
        ));
        let improved = next.value < best.value;
        if improved {
            best = next;
        } else {
            best.termination = next.termination;
            best.budget_exhausted |= next.budget_exhausted;
            break;
        }
    }
    best.iterations = iterations;
    best.evaluations = evaluations;
    best.termination = notes.join("; ");
    best.budget_exhausted |= iterations >= options.max_iterations;
    Ok(best)
}

/// f(x₀ + c·y) over y, for the initial-step scaling.
struct Scaled<'a, O> {
    inner: &'a O,
    origin: Vec<f64>,
    scale: f64,
}

impl<O: Objective> Objective for Scaled<'_, O> {
    fn value_and_gradient(&self, y: &[f64]) -> Result<(f64, Vec<f64>)> {
        let x: Vec<f64> = self
            .origin
            .iter()
            .zip(y)
            .map(|(o, v)| o + self.scale * v)
            .collect();
        let (f, g) = self.inner.value_and_gradient(&x)?;
        Ok((f, g.into_iter().map(|v| v * self.scale).collect()))
    }
}

/// One L-BFGS run from `x0`, rescaled when the options ask for it.
fn scaled_run<O: Objective>(
    objective: &O,
    x0: Vec<f64>,
    options: &MinimizeOptions,
    max_iterations: u64,
) -> Result<Minimum> {
    let Some(step) = options.initial_step else {
        return run(objective, x0, options, max_iterations);
    };
    let (_, g) = objective
        .value_and_gradient(&x0)
        .map_err(|e| Error::Optimisation {
            reason: format!("cannot evaluate the starting point: {e}"),
        })?;
    let norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
    let scale = if norm > 0.0 && norm.is_finite() {
        (step / norm).sqrt()
    } else {
        1.0
    };
    let scaled = Scaled {
        inner: objective,
        origin: x0.clone(),
        scale,
    };
    let mut m = run(&scaled, vec![0.0; x0.len()], options, max_iterations)?;
    m.x = x0.iter().zip(&m.x).map(|(o, v)| o + scale * v).collect();
    m.evaluations += 1;
    Ok(m)
}

fn run<O: Objective>(
    objective: &O,
    x0: Vec<f64>,
    options: &MinimizeOptions,
    max_iterations: u64,
) -> Result<Minimum> {
    let seen = Tracker::default();
    let memo = Memo {
        objective,
        seen: &seen,
        budget: usize::try_from(options.evaluation_budget()).unwrap_or(usize::MAX),
    };
    memo.eval(&x0).map_err(|e| Error::Optimisation {
        reason: format!("cannot evaluate the starting point: {e}"),
    })?;
    let solver = LBFGS::new(MoreThuenteLineSearch::new(), options.memory.max(1))
        .with_tolerance_grad(options.tolerance_grad)
        .and_then(|s| s.with_tolerance_cost(options.tolerance_cost.max(f64::EPSILON)))
        .map_err(|e| Error::invalid("tolerance", e.to_string()))?;
    let outcome = Executor::new(memo, solver)
        .configure(|s| s.param(x0).max_iters(max_iterations))
        .run();
    let (iterations, termination, last_cost) = match &outcome {
        Ok(res) => (
            res.state().get_iter(),
            res.state()
                .get_termination_reason()
                .map(|r| r.text().to_string())
                .unwrap_or_else(|| "unknown".into()),
            res.state().get_cost(),
        ),
        Err(e) => (0, format!("stopped by error: {e}"), f64::NAN),
    };
    let evaluations = *seen.evaluations.borrow();
    let termination = match seen.last_failure.borrow().as_ref() {
        Some(last) => format!(
            "{termination} ({} trial points could not be evaluated, the last: {last})",
            seen.failures.borrow()
        ),
        None => termination,
    };
    let best = seen.best.borrow().clone();
    let termination = match &best {
        Some((_, value, _)) if last_cost > *value => {
            format!("{ABOVE_BEST} ({last_cost} > {value}): {termination}")
        }
        _ => termination,
    };
    let budget_exhausted = *seen.exhausted.borrow();
    match best {
        Some((x, value, _)) => Ok(Minimum {
            x,
            value,
            iterations,
            evaluations,
            termination,
            budget_exhausted,
        }),
        None => Err(Error::Optimisation {
            reason: termination,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 100·‖x − 0.9‖², defined only where every xᵢ < 1: outside it fails with an
    /// error or, with `nan`, returns NaN. From 0 the first L-BFGS step (−∇f, length
    /// 180·√D) leaves the domain.
    struct Walled {
        nan: bool,
    }

    impl Objective for Walled {
        fn value_and_gradient(&self, x: &[f64]) -> Result<(f64, Vec<f64>)> {
            if x.iter().any(|&v| v >= 1.0) {
                if self.nan {
                    return Ok((f64::NAN, vec![f64::NAN; x.len()]));
                }
                return Err(Error::Optimisation {
                    reason: "outside the domain".into(),
                });
            }
            let f = x.iter().map(|v| 100.0 * (v - 0.9).powi(2)).sum();
            Ok((f, x.iter().map(|v| 200.0 * (v - 0.9)).collect()))
        }
    }

    #[test]
    fn failed_trial_points_make_the_line_search_backtrack() {
        for nan in [false, true] {
            let m = minimize(&Walled { nan }, vec![0.0; 3], &MinimizeOptions::default())
                .expect("the start is valid");
            for v in &m.x {
                assert!((v - 0.9).abs() < 1e-6, "nan = {nan}: x = {:?}", m.x);
            }
            assert!(
                m.termination.contains("could not be evaluated"),
                "{}",
                m.termination
            );
        }
    }

    /// A non-finite trial point ends the evaluations at once: it is neither counted
    /// nor handed to the objective, and the best point stays.
    #[test]
    fn a_non_finite_trial_point_stops_the_run() {
        let seen = Tracker::default();
        let memo = Memo {
            objective: &Walled { nan: false },
            seen: &seen,
            budget: 10,
        };
        memo.eval(&[0.5, 0.5]).expect("a valid point");
        for bad in [f64::NAN, f64::INFINITY] {
            let e = memo.eval(&[0.5, bad]).expect_err("a non-finite point");
            assert!(e.to_string().contains(NON_FINITE_STEP), "{e}");
        }
        assert_eq!(*seen.evaluations.borrow(), 1);
        let best = seen.best.borrow().as_ref().map(|b| b.1);
        assert!(best.is_some_and(|f| (f - 32.0).abs() < 1e-12), "{best:?}");
    }

    #[test]
    fn a_first_step_that_is_not_a_positive_length_is_an_error() {
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            for options in [
                MinimizeOptions {
                    initial_step: Some(bad),
                    ..MinimizeOptions::default()
                },
                MinimizeOptions {
                    retry_step: Some(bad),
                    ..MinimizeOptions::default()
                },
            ] {
                let r = minimize(&Walled { nan: false }, vec![0.0], &options);
                assert!(
                    matches!(r, Err(Error::InvalidArgument { .. })),
                    "{bad}: {r:?}"
                );
            }
        }
    }

    #[test]
    fn a_start_that_cannot_be_evaluated_is_an_error() {
        let r = minimize(
            &Walled { nan: false },
            vec![2.0],
            &MinimizeOptions::default(),
        );
        assert!(matches!(r, Err(Error::Optimisation { .. })), "{r:?}");
    }

    /// Rosenbrock's valley: L-BFGS needs a few dozen iterations from (−1.2, 1).
    struct Rosenbrock;

    impl Objective for Rosenbrock {
        fn value_and_gradient(&self, x: &[f64]) -> Result<(f64, Vec<f64>)> {
            let (a, b) = (1.0 - x[0], x[1] - x[0] * x[0]);
            Ok((
                a * a + 100.0 * b * b,
                vec![-2.0 * a - 400.0 * x[0] * b, 200.0 * b],
            ))
        }
    }

    #[test]
    fn a_run_cut_short_by_its_budget_says_so() {
        let short = MinimizeOptions {
            max_iterations: 3,
            ..MinimizeOptions::default()
        };
        let cut = minimize(&Rosenbrock, vec![-1.2, 1.0], &short).expect("valid start");
        assert!(cut.budget_exhausted && cut.value > 1e-3, "{cut:?}");
        let done = minimize(&Rosenbrock, vec![-1.2, 1.0], &MinimizeOptions::default())
            .expect("valid start");
        assert!(!done.budget_exhausted && done.value < 1e-10, "{done:?}");
    }

    /// Rosenbrock's valley, raised by 10 everywhere after its 20th evaluation: the run
    /// ends at an iterate above the best point it evaluated.
    struct Raised {
        calls: std::cell::Cell<usize>,
    }

    impl Objective for Raised {
        fn value_and_gradient(&self, x: &[f64]) -> Result<(f64, Vec<f64>)> {
            self.calls.set(self.calls.get() + 1);
            let lift = if self.calls.get() > 20 { 10.0 } else { 0.0 };
            let (f, g) = Rosenbrock.value_and_gradient(x)?;
            Ok((f + lift, g))
        }
    }

    #[test]
    fn a_run_that_ends_above_its_best_point_is_retried_from_there() {
        let options = MinimizeOptions {
            retries: 1,
            ..MinimizeOptions::default()
        };
        let raised = Raised {
            calls: std::cell::Cell::new(0),
        };
        let m = minimize(&raised, vec![-1.2, 1.0], &options).expect("valid start");
        assert!(m.value < 10.0, "{m:?}");
        assert!(
            m.termination.starts_with(ABOVE_BEST)
                && m.termination.contains("restarted from the best point"),
            "{}",
            m.termination
        );
    }

    /// f(x) = −x·e^{x/10} is unbounded below; runs end within their evaluation budget
    /// (the line search would otherwise extrapolate without end).
    #[test]
    fn an_unbounded_objective_ends_within_the_evaluation_budget() {
        struct Unbounded;
        impl Objective for Unbounded {
            fn value_and_gradient(&self, x: &[f64]) -> Result<(f64, Vec<f64>)> {
                let e = (x[0] / 10.0).exp();
                Ok((-x[0] * e, vec![-e * (1.0 + x[0] / 10.0)]))
            }
        }
        let options = MinimizeOptions {
            max_evaluations: Some(60),
            retries: 2,
            ..MinimizeOptions::default()
        };
        let m = minimize(&Unbounded, vec![0.0], &options).expect("the start is valid");
        assert!(m.evaluations <= 60 * 3, "{m:?}");
        assert!(m.value < 0.0, "{m:?}");
    }

    /// A gradient of the wrong length (a caller's bug) is an error, not a panic in
    /// argmin's vector arithmetic (found by the bad-input campaign).
    #[test]
    fn a_gradient_of_the_wrong_length_is_an_error() {
        struct Short;
        impl Objective for Short {
            fn value_and_gradient(&self, x: &[f64]) -> Result<(f64, Vec<f64>)> {
                Ok((x.iter().map(|v| v * v).sum(), vec![1.0]))
            }
        }
        let e = minimize(&Short, vec![1.0, 2.0], &MinimizeOptions::default()).unwrap_err();
        assert!(
            matches!(&e, Error::Optimisation { reason } if reason.contains("1 entries for 2")),
            "{e}"
        );
    }
}
