//! A fixed affine map y = A x + b (selections, sums, differences of variables).

use crate::belief::{Gaussian, Moments};
use crate::derivatives::{InputAdjoint, MomentAdjoint, check_adjoint_shape};
use crate::error::{Error, Result};
use crate::linalg::{check_finite, symmetrise};
use crate::node::{Evaluate, ExactMoments, Node, Prediction, check_input, check_point, check_rows};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// y = A x + b with fixed A (E×D) and b: exact under any input, M = A m + b,
/// S = A s Aᵀ, C = Aᵀ. No parameters. The graph builder uses it for `add`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Affine {
    a: DMatrix<f64>,
    b: DVector<f64>,
}

impl Affine {
    /// Validates and builds the map.
    pub fn new(a: DMatrix<f64>, b: DVector<f64>) -> Result<Self> {
        if a.nrows() != b.len() {
            return Err(Error::dims(
                "Affine offset (= rows of A)",
                a.nrows(),
                b.len(),
            ));
        }
        check_finite("Affine A", a.as_slice())?;
        check_finite("Affine b", b.as_slice())?;
        Ok(Affine { a, b })
    }

    /// y = x_1 + x_2 for an input [x_1; x_2] of dimension 2·dim.
    pub fn sum_of_halves(dim: usize) -> Self {
        let a = DMatrix::from_fn(dim, 2 * dim, |i, j| if j % dim == i { 1.0 } else { 0.0 });
        Affine {
            a,
            b: DVector::zeros(dim),
        }
    }
}

/// Moments of y = W x + b for x ~ N(m, s).
pub(crate) fn affine_moments<T: Scalar>(
    w: &DMatrix<T>,
    b: &DVector<T>,
    m: &DVector<T>,
    s: &DMatrix<T>,
) -> Moments<T> {
    Moments {
        mean: w * m + b,
        cov: w * s * w.transpose(),
        io: w.transpose(),
    }
}

impl Node for Affine {
    fn name(&self) -> &'static str {
        "Affine"
    }
    fn input_dim(&self) -> usize {
        self.a.ncols()
    }
    fn output_dim(&self) -> usize {
        self.a.nrows()
    }
    fn params(&self) -> Vec<f64> {
        Vec::new()
    }
}

impl ExactMoments for Affine {
    fn moments_with<T: Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(p), m, s)?;
        Ok(affine_moments(
            &self.a.map(T::cst),
            &self.b.map(T::cst),
            m,
            s,
        ))
    }

    /// The adjoint of a linear map: m̄ = AᵀM̄, s̄ = sym(AᵀS̄A); C = Aᵀ does not depend
    /// on the input.
    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        Some(
            check_input(self, params, input.mean(), input.cov()).map(|()| {
                Box::new(AffineAdjoint {
                    moments: affine_moments(&self.a, &self.b, input.mean(), input.cov()),
                    a: self.a.clone(),
                }) as Box<dyn MomentAdjoint>
            }),
        )
    }
}

/// [`Affine`]'s adjoint: the map and the moments it gave.
#[derive(Debug)]
struct AffineAdjoint {
    moments: Moments<f64>,
    a: DMatrix<f64>,
}

impl MomentAdjoint for AffineAdjoint {
    fn moments(&self) -> &Moments<f64> {
        &self.moments
    }

    fn vjp(&self, bar: &Moments<f64>) -> Result<InputAdjoint> {
        check_adjoint_shape(&self.moments, bar)?;
        let mut cov = self.a.tr_mul(&(&bar.cov * &self.a));
        symmetrise(&mut cov);
        Ok(InputAdjoint {
            mean: self.a.tr_mul(&bar.mean),
            cov,
            params: DVector::zeros(0),
        })
    }
}

impl Evaluate for Affine {
    fn evaluate_with<T: Scalar>(&self, _p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        Ok(Prediction::point(
            self.a.map(T::cst) * x + self.b.map(T::cst),
        ))
    }

    /// One matrix product, XAᵀ + 1bᵀ.
    fn evaluate_rows(&self, xs: &DMatrix<f64>) -> Result<(DMatrix<f64>, Option<DMatrix<f64>>)> {
        check_rows(self, xs)?;
        let mut y = xs * self.a.transpose();
        for (o, mut column) in y.column_iter_mut().enumerate() {
            column.add_scalar_mut(self.b[o]);
        }
        Ok((y, None))
    }
}
