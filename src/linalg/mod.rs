//! Linear algebra split by size.
//!
//! * n×n Gram matrices (n ≥ 100 in practice) are factorised with faer
//!   ([`JitteredCholesky`]), which escalates a diagonal jitter when a factorisation
//!   fails and reports how much it added.
//! * The same factorisation generic over [`Scalar`](crate::scalar::Scalar)
//!   ([`cholesky_generic`]) serves the dual-number paths (derivatives with respect to
//!   hyper-parameters and training data).
//! * Small D×D belief blocks use nalgebra directly, except their products in the hot
//!   moment-matching paths ([`small_mul`]); [`check_psd`] and friends validate
//!   covariances.
//! * Large dense products (a network layer over a batch of rows, the SVGP's
//!   M×n statistics) run on faer ([`dense_mul`], [`gram_rows`], [`gram_cols`],
//!   [`solve_lower`]).
//! * The n×n exponentials of moment matching run in hand-vectorised kernels
//!   ([`vexp`]) at the widest instruction set the processor has ([`SimdLevel`]); their
//!   inner loop, one row of weighted exponentials ([`exp_row`]), has an intrinsics
//!   kernel beside the portable one, written once over vector registers of four
//!   (AVX2) or eight (AVX-512) lanes.

mod checks;
mod cholesky;
mod dense;
pub mod exp_row;
mod generic;
#[cfg(target_arch = "x86_64")]
mod lanes;
mod simd;
mod small;
pub mod vexp;

pub use checks::{check_finite, check_psd, check_symmetric, symmetrise};
pub use cholesky::JitteredCholesky;
pub use dense::{dense_mul, gram_cols, gram_rows, solve_lower};
pub use generic::{GenericCholesky, cholesky_generic};
pub use simd::{SimdLevel, SimdTask, run_at};
pub use small::small_mul;

/// The jitter schedule shared by the f64 and generic factorisations: relative to the
/// mean diagonal, tried in order after a plain attempt fails.
pub(crate) const JITTER_SCHEDULE: [f64; 7] = [1e-12, 1e-11, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6];
