//! What every check of the kit returns: how many entries it compared and the worst
//! one, with its tolerance and the seed that reproduces it.

use crate::error::{Error, Result};
use std::fmt;

/// One compared entry: a value against its reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Which entry (`"Cov[y0,y1]"`, `"d vec(S)[3] / dm[1]"`).
    pub what: String,
    /// The value checked.
    pub got: f64,
    /// The reference (Monte Carlo, finite differences, dual numbers).
    pub want: f64,
    /// |got − want| (NaN when either is NaN).
    pub error: f64,
    /// The error allowed for this entry.
    pub tolerance: f64,
}

impl Entry {
    /// Whether the error is within the tolerance (never for a NaN error).
    pub fn passed(&self) -> bool {
        self.error <= self.tolerance
    }

    /// error / tolerance: how close the entry is to failing (∞ for a NaN error or a
    /// non-zero error against a zero tolerance).
    pub fn ratio(&self) -> f64 {
        if self.passed() && self.error == 0.0 {
            0.0
        } else if self.error.is_nan() || self.tolerance <= 0.0 {
            f64::INFINITY
        } else {
            self.error / self.tolerance
        }
    }
}

/// The outcome of one check.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// The check and the node or graph it ran on (`"Monte Carlo moments of MyNode"`).
    pub check: String,
    /// Entries compared.
    pub compared: usize,
    /// The entry with the largest error relative to its tolerance.
    pub worst: Option<Entry>,
    /// The seed of the random numbers the check drew, where it drew any.
    pub seed: Option<u64>,
}

impl CheckReport {
    /// An empty report for `check`.
    pub fn new(check: impl Into<String>, seed: Option<u64>) -> Self {
        CheckReport {
            check: check.into(),
            compared: 0,
            worst: None,
            seed,
        }
    }

    /// Compares `got` with `want`, allowing `tolerance`; `what` names the entry (called
    /// only when the entry becomes the worst).
    pub fn compare(&mut self, what: impl FnOnce() -> String, got: f64, want: f64, tolerance: f64) {
        let entry = Entry {
            what: String::new(),
            got,
            want,
            error: (got - want).abs(),
            tolerance,
        };
        self.compared += 1;
        let worse = match &self.worst {
            None => true,
            Some(w) => entry.ratio() > w.ratio(),
        };
        if worse {
            self.worst = Some(Entry {
                what: what(),
                ..entry
            });
        }
    }

    /// Compares two equally long lists entry by entry with the tolerance
    /// `rel` × (the largest |want|, at least `floor`); `name(k)` names entry k. A length
    /// mismatch is an error.
    pub fn compare_all(
        &mut self,
        name: impl Fn(usize) -> String,
        got: &[f64],
        want: &[f64],
        rel: f64,
        floor: f64,
    ) -> Result<()> {
        if got.len() != want.len() {
            return Err(Error::dims(
                format!("{}: entries compared", self.check),
                want.len(),
                got.len(),
            ));
        }
        let scale = want.iter().fold(floor, |m, w| m.max(w.abs()));
        for (k, (g, w)) in got.iter().zip(want).enumerate() {
            self.compare(|| name(k), *g, *w, rel * scale);
        }
        Ok(())
    }

    /// Whether every entry is within its tolerance.
    pub fn passed(&self) -> bool {
        self.worst.as_ref().is_none_or(Entry::passed)
    }

    /// The report when it passed, [`Error::CheckFailed`] with the worst entry
    /// otherwise: the assertion form (`check(...)?.ensure()?` in a test).
    pub fn ensure(self) -> Result<Self> {
        match &self.worst {
            Some(w) if !w.passed() => Err(Error::CheckFailed {
                check: self.check.clone(),
                what: w.what.clone(),
                got: w.got,
                want: w.want,
                error: w.error,
                tolerance: w.tolerance,
                seed: self.seed,
            }),
            _ => Ok(self),
        }
    }
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let verdict = if self.passed() { "passed" } else { "FAILED" };
        write!(f, "{}: {verdict}, {} entries", self.check, self.compared)?;
        if let Some(w) = &self.worst {
            write!(
                f,
                "; worst {}: {} against {} (error {:.3e}, tolerance {:.3e})",
                w.what, w.got, w.want, w.error, w.tolerance
            )?;
        }
        if let Some(s) = self.seed {
            write!(f, "; seed {s}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_worst_entry_decides_and_nan_fails() {
        let mut r = CheckReport::new("demo", Some(3));
        r.compare(|| "a".into(), 1.0, 1.0, 0.1);
        r.compare(|| "b".into(), 1.05, 1.0, 0.1);
        assert!(r.passed());
        assert_eq!(r.worst.as_ref().map(|w| w.what.as_str()), Some("b"));
        r.compare(|| "c".into(), f64::NAN, 1.0, 0.1);
        assert!(!r.passed());
        assert!(matches!(
            r.clone().ensure(),
            Err(Error::CheckFailed { seed: Some(3), ref what, .. }) if what == "c"
        ));
        assert!(
            r.compare_all(|_| "x".into(), &[1.0], &[1.0, 2.0], 1e-9, 0.0)
                .is_err()
        );
        assert!(r.to_string().contains("FAILED"));
    }
}
