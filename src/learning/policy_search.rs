//! Policy search: L-BFGS on J(θ) of a compiled plan (plus state constraints, if any)
//! from several starts, the best winning, with the engine's gradient. One plan serves
//! every start (θ is an argument of its evaluation).

use super::{Observer, StateConstraints};
use crate::belief::Gaussian;
use crate::error::{Error, Result};
use crate::graph::{Plan, Rollout};
use crate::optim::{MinimizeOptions, Minimum, Objective, minimize};
use std::cell::RefCell;

/// What a policy search found.
#[derive(Debug, Clone)]
pub struct SearchOutcome {
    /// The best minimum over the starts.
    pub best: Minimum,
    /// Every start's minimum, in the order the starts were tried (a start that could
    /// not be evaluated has none).
    pub minima: Vec<Minimum>,
    /// L-BFGS iterations over all starts.
    pub iterations: u64,
    /// What went wrong or stopped early, one line per start.
    pub notes: Vec<String>,
    /// The rollout at the best θ.
    pub prediction: Rollout,
}

impl SearchOutcome {
    /// The starts that did not win and stopped only because their iteration budget
    /// ran out (still descending: worth continuing), best first.
    pub fn unfinished_runners_up(&self) -> Vec<&Minimum> {
        let winner = self
            .minima
            .iter()
            .position(|m| m.value == self.best.value && m.x == self.best.x);
        let mut rest: Vec<&Minimum> = self
            .minima
            .iter()
            .enumerate()
            .filter(|&(i, m)| Some(i) != winner && m.budget_exhausted)
            .map(|(_, m)| m)
            .collect();
        rest.sort_by(|a, b| a.value.total_cmp(&b.value));
        rest
    }
}

/// L-BFGS on J(θ) = `plan.rollout_at(θ, x0, horizon).value` plus the constraint
/// terms Σₜ gₜ, `options` per start.
#[derive(Debug, Clone, Copy)]
pub struct PolicySearch<'a> {
    /// The compiled plan whose marked parameters are θ.
    pub plan: &'a Plan,
    /// The initial state belief.
    pub x0: &'a Gaussian,
    /// The horizon H.
    pub horizon: usize,
    /// L-BFGS settings for every start.
    pub options: &'a MinimizeOptions,
    /// State constraints added to J as penalties ([`StateConstraints::None`]: J
    /// alone, the only choice for plans with particle nodes).
    pub constraints: &'a StateConstraints,
}

impl PolicySearch<'_> {
    /// Minimises the objective from each of `starts`, reporting every evaluation to `observer`;
    /// the best J wins. A start that cannot be evaluated at all is replaced by one
    /// from `fresh` while no start has succeeded, until `max_starts` were tried.
    pub fn run(
        &self,
        starts: Vec<Vec<f64>>,
        max_starts: usize,
        observer: &mut dyn Observer,
        fresh: impl FnMut() -> Result<Vec<f64>>,
    ) -> Result<SearchOutcome> {
        search(self, starts, max_starts, observer, fresh)
    }
}

fn search(
    s: &PolicySearch<'_>,
    mut starts: Vec<Vec<f64>>,
    max_starts: usize,
    observer: &mut dyn Observer,
    mut fresh: impl FnMut() -> Result<Vec<f64>>,
) -> Result<SearchOutcome> {
    let (plan, x0, options) = (s.plan, s.x0, s.options);
    let mut minima: Vec<Minimum> = Vec::new();
    let (mut iterations, mut notes) = (0, Vec::new());
    let mut k = 0;
    while k < starts.len() {
        let theta0 = starts[k].clone();
        observer.optimisation_started(k, options.max_iterations as usize);
        let objective = JObjective {
            search: s,
            observer: RefCell::new(&mut *observer),
            best: RefCell::new(f64::INFINITY),
        };
        match minimize(&objective, theta0, options) {
            Ok(m) => {
                iterations += m.iterations;
                if !m.termination.contains("iterations") && !m.termination.contains("gradient") {
                    notes.push(format!("start {k}: {}", m.termination));
                }
                minima.push(m);
            }
            Err(e) => {
                notes.push(format!("start {k} failed: {e}"));
                if minima.is_empty() && starts.len() < max_starts {
                    starts.push(fresh()?);
                }
            }
        }
        k += 1;
    }
    let best = minima
        .iter()
        .min_by(|a, b| a.value.total_cmp(&b.value))
        .cloned()
        .ok_or_else(|| Error::Optimisation {
            reason: format!("no policy start could be evaluated: {}", notes.join("; ")),
        })?;
    let prediction = plan.rollout_at(&best.x, x0, s.horizon)?;
    Ok(SearchOutcome {
        best,
        minima,
        iterations,
        notes,
        prediction,
    })
}

/// J(θ) (with the constraint terms) and its gradient, with every evaluation reported.
struct JObjective<'a> {
    search: &'a PolicySearch<'a>,
    observer: RefCell<&'a mut dyn Observer>,
    best: RefCell<f64>,
}

impl Objective for JObjective<'_> {
    fn value_and_gradient(&self, theta: &[f64]) -> Result<(f64, Vec<f64>)> {
        let s = self.search;
        let (value, grad) = match s.constraints {
            StateConstraints::None => {
                let (r, g) = s.plan.rollout_with_gradient_at(theta, s.x0, s.horizon)?;
                (r.value, g)
            }
            c => {
                let r = s
                    .plan
                    .rollout_with_objective_at(theta, s.x0, s.horizon, c)?;
                (r.value, r.gradient)
            }
        };
        let mut best = self.best.borrow_mut();
        if value < *best {
            *best = value;
        }
        self.observer.borrow_mut().evaluation(value, *best);
        Ok((value, grad))
    }
}
