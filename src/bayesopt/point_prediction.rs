//! The SE-ARD GP's prediction at one point with its gradient in the point, written
//! out by hand: the inner loop of acquisition maximisation. The same numbers come
//! from the generic [`predict_summary`](crate::models::moment_matching::predict_summary)
//! with dual numbers; a test holds the two together.

use nalgebra::{DMatrix, DVector};

/// Means kᵀβ_s for several weight vectors β_s on the same centres, the latent
/// variance σ_f² − kᵀWk, and their gradients in the point x.
#[derive(Debug, Clone, PartialEq)]
pub struct PointPrediction {
    /// kᵀβ_s, one per weight vector.
    pub means: Vec<f64>,
    /// ∇ₓ(kᵀβ_s), one per weight vector.
    pub mean_gradients: Vec<Vec<f64>>,
    /// σ_f² − kᵀWk (not clamped: it may round below 0 at a training point).
    pub variance: f64,
    /// ∇ₓ of the variance.
    pub variance_gradient: Vec<f64>,
}

/// The kernel of a prediction: centres (n×D), log hyper-parameters [log ℓ; log σ_f;
/// …] (at least D + 1 entries), the weight vectors and W (n×n).
pub(crate) struct PredictionKernel<'a> {
    pub centres: &'a DMatrix<f64>,
    pub log_hyp: &'a [f64],
    pub betas: &'a [DVector<f64>],
    pub w: &'a DMatrix<f64>,
}

impl PredictionKernel<'_> {
    /// The prediction at x (length D; the caller checks it). With
    /// ∂k_i/∂x = −k_i Λ⁻¹(x − c_i): ∇(kᵀβ) = Σ_i β_i ∂k_i, ∇(kᵀWk) = 2 Σ_i (Wk)_i ∂k_i.
    pub fn at(&self, x: &[f64]) -> PointPrediction {
        let (n, d) = self.centres.shape();
        let inv_ell2: Vec<f64> = (0..d).map(|k| (-2.0 * self.log_hyp[k]).exp()).collect();
        let sf2 = (2.0 * self.log_hyp[d]).exp();
        let mut k = vec![0.0; n];
        // −Λ⁻¹(x − c_i), row by row
        let mut dir = vec![0.0; n * d];
        for i in 0..n {
            let mut r2 = 0.0;
            for j in 0..d {
                let u = x[j] - self.centres[(i, j)];
                r2 += u * u * inv_ell2[j];
                dir[i * d + j] = -u * inv_ell2[j];
            }
            k[i] = sf2 * (-0.5 * r2).exp();
        }
        let weighted_gradient = |weights: &[f64]| {
            let mut g = vec![0.0; d];
            for i in 0..n {
                let c = weights[i] * k[i];
                for j in 0..d {
                    g[j] += c * dir[i * d + j];
                }
            }
            g
        };
        let means = self
            .betas
            .iter()
            .map(|b| b.iter().zip(&k).map(|(b, k)| b * k).sum())
            .collect();
        let mean_gradients = self
            .betas
            .iter()
            .map(|b| weighted_gradient(b.as_slice()))
            .collect();
        let k_vec = DVector::from_column_slice(&k);
        let wk = self.w * &k_vec;
        let quad = wk.dot(&k_vec);
        let variance_gradient = weighted_gradient(wk.as_slice())
            .iter()
            .map(|g| -2.0 * g)
            .collect();
        PointPrediction {
            means,
            mean_gradients,
            variance: sf2 - quad,
            variance_gradient,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::Gp;
    use crate::models::moment_matching::{VarianceTerm, predict_summary};
    use num_dual::Dual64;

    #[test]
    fn hand_gradients_equal_the_dual_numbers_of_the_generic_prediction() {
        let x = DMatrix::from_fn(12, 3, |i, j| {
            ((i * 5 + j * 3) as f64 * 0.61).sin() * 0.5 + 0.5
        });
        let y = DMatrix::from_fn(12, 1, |i, _| {
            (x[(i, 0)] * 3.0).sin() + x[(i, 1)] * x[(i, 2)]
        });
        let hyp = DMatrix::from_column_slice(5, 1, &[-1.0, -0.5, 0.2, 0.1, -2.0]);
        let gp = Gp::new(x.clone(), y, hyp.clone()).unwrap();
        let s = gp.summary();
        let VarianceTerm::Model(w) = &s.variance else {
            panic!("a full GP has a variance term")
        };
        let kernel = PredictionKernel {
            centres: &s.centres[0],
            log_hyp: hyp.as_slice(),
            betas: &s.beta,
            w: &w[0],
        };
        for point in [
            [0.3, 0.7, 0.1],
            [0.9, 0.05, 0.5],
            [x[(4, 0)], x[(4, 1)], x[(4, 2)]],
        ] {
            let fast = kernel.at(&point);
            for j in 0..3 {
                let p = DVector::from_fn(3, |k, _| {
                    let v = Dual64::from_re(point[k]);
                    if k == j { v.derivative() } else { v }
                });
                let generic = predict_summary::<f64, Dual64>(s, &p);
                let var = generic.variance.as_ref().unwrap()[0];
                let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + b.abs());
                assert!(close(fast.means[0], generic.mean[0].re));
                assert!(close(fast.variance, var.re));
                assert!(
                    close(fast.mean_gradients[0][j], generic.mean[0].eps),
                    "{point:?} {j}"
                );
                assert!(close(fast.variance_gradient[j], var.eps), "{point:?} {j}");
            }
        }
    }
}
