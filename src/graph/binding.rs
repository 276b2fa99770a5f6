//! Which parameter values a node of a plan is evaluated at in step t.
//!
//! A plan's marked parameters θ are an argument of its evaluation, laid out node after
//! node in graph order. A marked node either shares one block of θ over all steps (a
//! feedback policy) or owns one block per step (an open-loop action sequence
//! u₀ … u_{H−1}, bound with [`GraphBuilder::mark_per_step`](super::GraphBuilder::mark_per_step));
//! an unmarked node uses its own parameters, or fixed values per step (a time-varying
//! cost target, bound with [`GraphBuilder::schedule`](super::GraphBuilder::schedule)).

use crate::error::{Error, Result};
use crate::scalar::Scalar;
use std::borrow::Cow;
use std::ops::Range;

/// How one node's parameters are bound.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Binding {
    /// The node's own parameters in every step.
    Own,
    /// θ\[offset .. offset + len\] in every step.
    Shared { offset: usize, len: usize },
    /// Step t (1-based) uses θ\[offset + (t − 1)·len ..\]\[..len\], for t ≤ `steps`.
    PerStep {
        offset: usize,
        len: usize,
        steps: usize,
    },
    /// Fixed values for steps 1, 2, … (not marked).
    Scheduled(Vec<Vec<f64>>),
}

impl Binding {
    /// Whether the node's parameters are part of θ.
    pub fn is_marked(&self) -> bool {
        matches!(self, Binding::Shared { .. } | Binding::PerStep { .. })
    }

    /// The range of θ the node reads in step `t`, when marked.
    pub fn range(&self, t: usize) -> Option<Range<usize>> {
        match *self {
            Binding::Shared { offset, len } => Some(offset..offset + len),
            Binding::PerStep { offset, len, .. } => {
                let start = offset + t.saturating_sub(1) * len;
                Some(start..start + len)
            }
            Binding::Own | Binding::Scheduled(_) => None,
        }
    }

    /// The whole range of θ the node owns (all its steps), when marked.
    pub fn block(&self) -> Option<Range<usize>> {
        match *self {
            Binding::Shared { offset, len } => Some(offset..offset + len),
            Binding::PerStep { offset, len, steps } => Some(offset..offset + len * steps),
            Binding::Own | Binding::Scheduled(_) => None,
        }
    }

    /// The number of steps the binding has values for (`None`: every step).
    pub fn steps(&self) -> Option<usize> {
        match self {
            Binding::PerStep { steps, .. } => Some(*steps),
            Binding::Scheduled(v) => Some(v.len()),
            Binding::Own | Binding::Shared { .. } => None,
        }
    }

    /// The parameter values for step `t` (`None`: the node's own), from θ over any
    /// scalar (scheduled values become constants).
    pub fn values<'a, T: Scalar>(&'a self, theta: &'a [T], t: usize) -> Option<Cow<'a, [T]>> {
        match self {
            Binding::Own => None,
            Binding::Scheduled(v) => {
                let row = v.get(t.saturating_sub(1))?;
                Some(Cow::Owned(row.iter().map(|&x| T::cst(x)).collect()))
            }
            _ => self.range(t).and_then(|r| theta.get(r)).map(Cow::Borrowed),
        }
    }

    /// Checks that the binding covers a rollout of `horizon` steps.
    pub fn check_horizon(&self, node: &str, horizon: usize) -> Result<()> {
        match self.steps() {
            Some(steps) if steps < horizon => Err(Error::invalid(
                "horizon",
                format!(
                    "node {node} has parameter values for {steps} steps, the rollout asks \
                     for {horizon}"
                ),
            )),
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn per_step_blocks_follow_the_step() {
        let b = Binding::PerStep {
            offset: 3,
            len: 2,
            steps: 4,
        };
        assert_eq!(b.range(1), Some(3..5));
        assert_eq!(b.range(4), Some(9..11));
        assert_eq!(b.block(), Some(3..11));
        let theta: Vec<f64> = (0..11).map(f64::from).collect();
        assert_eq!(b.values(&theta, 2).unwrap().as_ref(), &[5.0, 6.0]);
        assert!(b.check_horizon("u", 4).is_ok());
        assert!(b.check_horizon("u", 5).is_err());
        let s = Binding::Scheduled(vec![vec![1.0], vec![2.0]]);
        assert_eq!(s.values::<f64>(&[], 2).unwrap().as_ref(), &[2.0]);
        assert!(!s.is_marked());
        assert!(Binding::Own.values::<f64>(&theta, 1).is_none());
    }
}
