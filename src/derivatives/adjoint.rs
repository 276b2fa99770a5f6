//! Vector–Jacobian products of a node's moments: what the reverse pass needs.
//!
//! The reverse (adjoint) pass over a rollout never needs a node's whole local Jacobian,
//! only its product with the adjoint of the node's outputs: given M̄, S̄ and C̄ (the
//! derivatives of the objective with respect to the output moments M, S and C), the
//! derivatives with respect to the input mean m, the input covariance s and the node's
//! parameters θ,
//!
//! m̄ = (∂M/∂m)ᵀM̄ + (∂S/∂m)ᵀS̄ + (∂C/∂m)ᵀC̄, and likewise s̄ and θ̄.
//!
//! A [`MomentAdjoint`] is kept from the forward pass (a node keeps what it needs: the
//! exponentials of a GP's kernel expectations, a policy's β computed once per rollout)
//! and applied once the adjoint seed is known. Every node gets one for free: the dense
//! [`MomentJacobian`] from dual numbers is a [`MomentAdjoint`]. Hand-derived adjoints
//! are optimisations that a property test checks against it.
//!
//! Conventions: `cov` of an [`InputAdjoint`] is the symmetrised gradient with respect to
//! s (entry (a, b) is half the derivative of moving s(a, b) and s(b, a) together), the
//! convention of [`MomentJacobian::ds`]; an output adjoint S̄ is applied as Σ S̄_ab ∂S_ab,
//! so a symmetric S̄ counts each off-diagonal pair twice, as the flattened rows do.

use super::MomentJacobian;
use crate::belief::Moments;
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// The adjoint of a node's inputs: m̄ (D), s̄ (D×D, symmetrised) and θ̄ (the node's
/// parameters; empty when parameter derivatives were not asked for).
#[derive(Debug, Clone, PartialEq)]
pub struct InputAdjoint {
    /// ∂/∂m.
    pub mean: DVector<f64>,
    /// ∂/∂s, symmetrised.
    pub cov: DMatrix<f64>,
    /// ∂/∂θ.
    pub params: DVector<f64>,
}

/// The reverse-mode derivative of one node's moments at one input, kept from the
/// forward pass.
pub trait MomentAdjoint: Send + Sync + std::fmt::Debug {
    /// The moments the forward pass computed.
    fn moments(&self) -> &Moments<f64>;
    /// The vector–Jacobian product for the output adjoint `bar` (M̄, S̄, C̄ in the
    /// shapes of the moments).
    fn vjp(&self, bar: &Moments<f64>) -> Result<InputAdjoint>;
}

/// Checks that an output adjoint has the shapes of the moments.
pub fn check_adjoint_shape(moments: &Moments<f64>, bar: &Moments<f64>) -> Result<()> {
    let shape = |m: &Moments<f64>| (m.mean.len(), m.cov.shape(), m.io.shape());
    if shape(moments) != shape(bar) {
        return Err(Error::dims(
            "output adjoint (entries of [M; vec(S); vec(C)])",
            moments.flatten().len(),
            bar.flatten().len(),
        ));
    }
    Ok(())
}

impl MomentAdjoint for MomentJacobian {
    fn moments(&self) -> &Moments<f64> {
        &self.moments
    }

    fn vjp(&self, bar: &Moments<f64>) -> Result<InputAdjoint> {
        check_adjoint_shape(&self.moments, bar)?;
        let v = DVector::from_vec(bar.flatten());
        let d = self.dm.ncols();
        let mean = self.dm.tr_mul(&v);
        let cov = DMatrix::from_column_slice(d, d, self.ds.tr_mul(&v).as_slice());
        let params = self.dp.tr_mul(&v);
        Ok(InputAdjoint { mean, cov, params })
    }
}

/// The largest relative difference between two adjoints, entry by entry, relative to
/// the largest magnitude of the reference (for tests of hand adjoints against the
/// dual-number ones).
pub fn adjoint_rel_diff(a: &InputAdjoint, reference: &InputAdjoint) -> f64 {
    let pairs = [
        (a.mean.as_slice(), reference.mean.as_slice()),
        (a.cov.as_slice(), reference.cov.as_slice()),
        (a.params.as_slice(), reference.params.as_slice()),
    ];
    let mut worst = 0.0f64;
    for (x, y) in pairs {
        if x.len() != y.len() {
            return f64::INFINITY;
        }
        let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
        for (p, q) in x.iter().zip(y) {
            worst = worst.max((p - q).abs() / scale);
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::Gaussian;
    use crate::derivatives::moment_jacobian;
    use crate::transforms::Sin;
    use nalgebra::{dmatrix, dvector};

    #[test]
    fn dense_vjp_is_the_transposed_jacobian_product() {
        let sin = Sin::new(2, vec![0, 1], vec![1.0, 2.0]).unwrap();
        let g = Gaussian::new(dvector![0.3, -0.2], dmatrix![0.2, 0.05; 0.05, 0.1]).unwrap();
        let j = moment_jacobian(&sin, &g, false).unwrap();
        let bar = Moments {
            mean: dvector![1.0, -0.5],
            cov: dmatrix![0.3, 0.1; 0.1, 0.7],
            io: dmatrix![0.2, 0.0; -0.4, 1.0],
        };
        let adj = j.vjp(&bar).unwrap();
        let flat = DVector::from_vec(bar.flatten());
        for k in 0..2 {
            let want: f64 = j.dm.column(k).dot(&flat);
            assert!((adj.mean[k] - want).abs() < 1e-15);
        }
        assert_eq!(adj.params.len(), 0);
        let wrong = Moments {
            mean: dvector![1.0],
            ..bar
        };
        assert!(j.vjp(&wrong).is_err());
    }
}
