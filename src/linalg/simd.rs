//! Which vector instruction set the hand-vectorised kernels run with.
//!
//! The kernels of [`vexp`](super::vexp) are written once, generic over
//! [`Arith`](super::vexp::Arith), and compiled three times: plainly, for AVX2 + FMA and
//! for AVX-512. [`SimdLevel::detected`] picks the widest the processor supports at run
//! time; a caller may ask for a narrower one (the tests run every level this processor
//! has against each other).
//!
//! ```
//! use propel::linalg::SimdLevel;
//! let best = SimdLevel::detected();
//! assert!(best.is_supported());
//! assert!(SimdLevel::supported().contains(&SimdLevel::Scalar));
//! ```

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
}
