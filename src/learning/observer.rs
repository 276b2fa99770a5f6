//! Hooks for logging and progress display.

use super::Trial;

/// Called by the runner and the algorithm as learning proceeds. Every method has an
/// empty default, so an observer implements only what it shows.
pub trait Observer {
    /// A trial begins.
    fn trial_started(&mut self, _trial: usize) {}
    /// The algorithm enters a phase ("fitting the dynamics model", …).
    fn phase(&mut self, _trial: usize, _what: &str) {}
    /// A policy optimisation of at most `budget` evaluations starts (`restart` counts
    /// from 0).
    fn optimisation_started(&mut self, _restart: usize, _budget: usize) {}
    /// One evaluation of the objective: its value and the best so far.
    fn evaluation(&mut self, _value: f64, _best: f64) {}
    /// A trial ended.
    fn trial_finished(&mut self, _trial: &Trial) {}
    /// The checkpoint after a trial was written.
    fn checkpoint_written(&mut self, _path: &std::path::Path) {}
}

/// An observer that shows nothing.
#[derive(Debug, Default, Clone, Copy)]
pub struct Silent;

impl Observer for Silent {}
