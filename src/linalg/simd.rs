//! Which vector instruction set the hand-vectorised kernels run with.
//!
//! The kernels of [`vexp`](super::vexp) are written once, generic over
//! [`Arith`](super::vexp::Arith); a [`SimdTask`] built from them is compiled three
//! times by [`run_at`]: plainly, for AVX2 + FMA and for AVX-512. [`SimdLevel::detected`]
//! picks the widest the processor supports at run time; a caller may ask for a
//! narrower one (the tests run every level this processor has against each other).
//!
//! ```
//! use propel::linalg::SimdLevel;
//! let best = SimdLevel::detected();
//! assert!(best.is_supported());
//! assert!(SimdLevel::supported().contains(&SimdLevel::Scalar));
//! ```

use super::vexp::{Arith, Fused, Fused512, Unfused};
use crate::error::{Error, Result};

/// An instruction set for the vectorised kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SimdLevel {
    /// Portable code, separate multiply and add (any processor).
    Scalar,
    /// 256-bit AVX2 with fused multiply-add.
    Avx2,
    /// 512-bit AVX-512 (F, DQ, VL) with fused multiply-add.
    Avx512,
}

impl SimdLevel {
    /// Every level, narrowest first.
    pub const ALL: [SimdLevel; 3] = [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512];

    /// The widest level this processor supports.
    pub fn detected() -> Self {
        Self::ALL
            .into_iter()
            .rev()
            .find(|l| l.is_supported())
            .unwrap_or(SimdLevel::Scalar)
    }

    /// Whether this processor can run the level.
    pub fn is_supported(self) -> bool {
        match self {
            SimdLevel::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Avx512 => {
                SimdLevel::Avx2.is_supported()
                    && std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                    && std::arch::is_x86_feature_detected!("avx512vl")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The levels this processor supports, narrowest first.
    pub fn supported() -> Vec<SimdLevel> {
        Self::ALL.into_iter().filter(|l| l.is_supported()).collect()
    }

    /// `self` if the processor supports it, a typed error otherwise.
    pub fn check(self) -> Result<Self> {
        if self.is_supported() {
            Ok(self)
        } else {
            Err(Error::invalid(
                "SIMD level",
                format!(
                    "{self:?} is not supported by this processor (it supports {:?})",
                    Self::supported()
                ),
            ))
        }
    }
}

impl Default for SimdLevel {
    /// The detected level.
    fn default() -> Self {
        Self::detected()
    }
}

/// Work written once, generic over the arithmetic, that [`run_at`] compiles for every
/// instruction set. `run` must be `#[inline(always)]` (and so must what it calls in
/// hot loops) for its body to take the instruction set of the wrapper it runs in.
pub trait SimdTask {
    /// What the task returns.
    type Output;
    /// The task with arithmetic `A`.
    fn run<A: Arith>(self) -> Self::Output;
}

/// Runs `task` compiled for `simd`; a level the processor lacks falls back to the
/// widest one below it that it has.
pub fn run_at<T: SimdTask>(simd: SimdLevel, task: T) -> T::Output {
    #[cfg(target_arch = "x86_64")]
    {
        if simd == SimdLevel::Avx512 && simd.is_supported() {
            // SAFETY: the processor supports AVX-512 F/DQ/VL, AVX2 and FMA.
            return unsafe { run_avx512(task) };
        }
        if simd >= SimdLevel::Avx2 && SimdLevel::Avx2.is_supported() {
            // SAFETY: the processor supports AVX2 and FMA.
            return unsafe { run_avx2(task) };
        }
    }
    let _ = simd;
    task.run::<Unfused>()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn run_avx2<T: SimdTask>(task: T) -> T::Output {
    task.run::<Fused>()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
fn run_avx512<T: SimdTask>(task: T) -> T::Output {
    task.run::<Fused512>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detection_is_consistent() {
        let best = SimdLevel::detected();
        assert!(best.is_supported());
        assert_eq!(SimdLevel::supported().last(), Some(&best));
        for l in SimdLevel::ALL {
            assert_eq!(l.check().is_ok(), l.is_supported());
        }
    }

    struct Dot<'a>(&'a [f64]);
    impl SimdTask for Dot<'_> {
        type Output = f64;
        #[inline(always)]
        fn run<A: Arith>(self) -> f64 {
            crate::linalg::vexp::dot::<A>(self.0, self.0)
        }
    }

    #[test]
    fn every_level_runs_the_same_task() {
        let x: Vec<f64> = (0..100).map(|i| i as f64 / 7.0).collect();
        let want = Dot(&x).run::<Unfused>();
        for l in SimdLevel::ALL {
            assert!((run_at(l, Dot(&x)) - want).abs() <= 1e-12 * want);
        }
    }
}
