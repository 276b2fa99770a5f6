//! Scenario costs on the pendulum tip: loss_cp (cart-pole) and loss_pendulum.

use super::saturating::{SaturatingAdjoint, saturating_moments};
use crate::belief::{Gaussian, Moments, append_adjoint, append_moments};
use crate::derivatives::{InputAdjoint, MomentAdjoint, check_adjoint_shape};
use crate::error::{Error, Result};
use crate::linalg::{check_finite, symmetrise};
use crate::node::{Evaluate, ExactMoments, Node, Prediction, check_input, check_point, check_rows};
use crate::scalar::Scalar;
use crate::transforms::{PhaseAdjoint, Trig};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A saturating cost on a trig-augmented state, averaged over several widths
/// (pilco-matlab's loss_cp and loss_pendulum).
///
/// 1. The state x (dimension D₀) is augmented with [sin θ, cos θ] of its angle
///    ([`Trig`]) and moment matched to a Gaussian over x̃ = [x; sin θ; cos θ];
/// 2. for each width w, a saturating cost with W = Q / w² and target
///    z = [x*; sin θ*; cos θ*] is applied to x̃, where (x̃ − z)ᵀ Q (x̃ − z) is the
///    squared distance of the pendulum tip to the target tip;
/// 3. E\[c\], Var\[c\] and the input-output term are the averages over the widths (the
///    variance too, as pilco-matlab: it is the mean of the per-width variances, not
///    the variance of the mean cost).
///
/// No parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrigSaturatingCost {
    state_dim: usize,
    angle: usize,
    q: DMatrix<f64>,
    target: DVector<f64>,
    widths: Vec<f64>,
}

impl TrigSaturatingCost {
    /// The target state x\* (dimension D₀).
    pub fn target(&self) -> &DVector<f64> {
        &self.target
    }

    /// The general form: state dimension, the angle's index, the (D₀+2)² tip metric Q
    /// on [x; sin θ; cos θ], the target state and the widths.
    pub fn new(
        angle: usize,
        q: DMatrix<f64>,
        target: DVector<f64>,
        widths: Vec<f64>,
    ) -> Result<Self> {
        let d0 = target.len();
        if angle >= d0 {
            return Err(Error::invalid(
                "angle",
                format!("index {angle} outside a state of dimension {d0}"),
            ));
        }
        if q.nrows() != d0 + 2 || q.ncols() != d0 + 2 {
            return Err(Error::dims(
                "TrigSaturatingCost Q (= state dimension + 2)",
                d0 + 2,
                q.nrows(),
            ));
        }
        if widths.is_empty()
            || widths
                .iter()
                .any(|w| w.is_nan() || *w <= 0.0 || w.is_infinite())
        {
            return Err(Error::invalid(
                "widths",
                "need at least one finite positive width",
            ));
        }
        check_finite("TrigSaturatingCost Q", q.as_slice())?;
        check_finite("TrigSaturatingCost target", target.as_slice())?;
        crate::linalg::check_symmetric("TrigSaturatingCost Q", &q)?;
        Ok(TrigSaturatingCost {
            state_dim: d0,
            angle,
            q,
            target,
            widths,
        })
    }

    /// loss_cp: x = [cart position, cart velocity, angular velocity, angle], pendulum
    /// length `l`; the tip is at (x_c − l sin θ, l cos θ) up to sign conventions, so
    /// Q(1,1) = 1, Q(1,5) = Q(5,1) = l, Q(5,5) = Q(6,6) = l² (1-based).
    pub fn cart_pole(l: f64, target: DVector<f64>, widths: Vec<f64>) -> Result<Self> {
        let mut q = DMatrix::zeros(6, 6);
        q[(0, 0)] = 1.0;
        q[(0, 4)] = l;
        q[(4, 0)] = l;
        q[(4, 4)] = l * l;
        q[(5, 5)] = l * l;
        Self::new(3, q, target, widths)
    }

    /// loss_pendulum: x = [angular velocity, angle], pendulum length `l`;
    /// Q(3,3) = Q(4,4) = l² (1-based).
    pub fn pendulum(l: f64, target: DVector<f64>, widths: Vec<f64>) -> Result<Self> {
        let mut q = DMatrix::zeros(4, 4);
        q[(2, 2)] = l * l;
        q[(3, 3)] = l * l;
        Self::new(1, q, target, widths)
    }
}

impl Node for TrigSaturatingCost {
    fn name(&self) -> &'static str {
        "TrigSaturatingCost"
    }
    fn input_dim(&self) -> usize {
        self.state_dim
    }
    fn output_dim(&self) -> usize {
        1
    }
    fn params(&self) -> Vec<f64> {
        Vec::new()
    }
}

impl TrigSaturatingCost {
    /// The trig augmentation of the state's angle.
    fn trig(&self) -> Result<Trig> {
        Trig::unit(self.state_dim, vec![self.angle])
    }

    /// The target on the augmented state, z = [x*; sin θ*; cos θ*].
    fn augmented_target(&self) -> DVector<f64> {
        let d0 = self.state_dim;
        let th = self.target[self.angle];
        let mut z = DVector::zeros(d0 + 2);
        z.rows_mut(0, d0).copy_from(&self.target);
        z[d0] = th.sin();
        z[d0 + 1] = th.cos();
        z
    }

    /// The saturating weight for width `w`: Q / w².
    fn weight<T: Scalar>(&self, w: f64) -> DMatrix<T> {
        self.q.map(|x| T::cst(x / (w * w)))
    }

    /// The adjoint: the trig step's, the append rule's and every width's saturating
    /// adjoint, all hand-derived.
    fn adjoint(&self, params: Option<&[f64]>, input: &Gaussian) -> Result<TrigSaturatingAdjoint> {
        check_input(self, params, input.mean(), input.cov())?;
        let (m, s) = (input.mean(), input.cov());
        let trig = self.trig()?.phase_adjoint(None, input)?;
        let idx: Vec<usize> = (0..self.state_dim).collect();
        let (jm, js) = append_moments(m, s, &idx, trig.moments());
        let z = self.augmented_target();
        let widths = self
            .widths
            .iter()
            .map(|&w| SaturatingAdjoint::new(&z, &self.weight(w), &jm, &js))
            .collect::<Result<Vec<_>>>()?;
        let k = 1.0 / widths.len() as f64;
        let d6 = self.state_dim + 2;
        let (mut mean, mut var, mut io6) = (0.0, 0.0, DVector::zeros(d6));
        for c in &widths {
            let c = SaturatingAdjoint::moments(c);
            mean += c.mean[0] * k;
            var += c.cov[(0, 0)] * k;
            io6 += c.io.column(0) * k;
        }
        let moments = self.combine(mean, var, &io6, trig.moments());
        Ok(TrigSaturatingAdjoint {
            moments,
            cols: s.clone(),
            io6,
            trig,
            widths,
        })
    }

    /// The cost's moments from the width averages on the augmented state:
    /// C = [I, C_trig] C̃.
    fn combine<T: Scalar>(
        &self,
        mean: T,
        var: T,
        io6: &DVector<T>,
        trig: &Moments<T>,
    ) -> Moments<T> {
        let d0 = self.state_dim;
        let io = io6.rows(0, d0) + &trig.io * io6.rows(d0, 2);
        Moments {
            mean: DVector::from_element(1, mean),
            cov: DMatrix::from_element(1, 1, var),
            io: DMatrix::from_column_slice(d0, 1, io.as_slice()),
        }
    }
}

impl ExactMoments for TrigSaturatingCost {
    fn moments_with<T: Scalar>(
        &self,
        p: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(p), m, s)?;
        let t = self.trig()?.moments_with(&[], m, s)?;
        let idx: Vec<usize> = (0..self.state_dim).collect();
        let (jm, js) = append_moments(m, s, &idx, &t);
        let z = self.augmented_target().map(T::cst);
        let k = T::cst(1.0 / self.widths.len() as f64);
        let mut mean = T::zero();
        let mut var = T::zero();
        let mut io6 = DVector::zeros(self.state_dim + 2);
        for &w in &self.widths {
            let c = saturating_moments(&z, &self.weight(w), &jm, &js)?;
            mean += c.mean[0] * k;
            var += c.cov[(0, 0)] * k;
            io6 += c.io.column(0) * k;
        }
        Ok(self.combine(mean, var, &io6, &t))
    }

    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        Some(
            self.adjoint(params, input)
                .map(|a| Box::new(a) as Box<dyn MomentAdjoint>),
        )
    }
}

/// [`TrigSaturatingCost`]'s adjoint, kept from the forward pass.
#[derive(Debug)]
struct TrigSaturatingAdjoint {
    moments: Moments<f64>,
    /// The input covariance (Σ[:, idx] of the append rule: every column).
    cols: DMatrix<f64>,
    /// The width-averaged C̃ on the augmented state.
    io6: DVector<f64>,
    trig: PhaseAdjoint,
    widths: Vec<SaturatingAdjoint>,
}

impl MomentAdjoint for TrigSaturatingAdjoint {
    fn moments(&self) -> &Moments<f64> {
        &self.moments
    }

    fn vjp(&self, bar: &Moments<f64>) -> Result<InputAdjoint> {
        check_adjoint_shape(&self.moments, bar)?;
        let d0 = self.cols.nrows();
        let c_bar = bar.io.column(0);
        // C = C̃_x + C_trig C̃_t.
        let t_io = &self.trig.moments().io;
        let mut io6_bar = DVector::zeros(d0 + 2);
        io6_bar.rows_mut(0, d0).copy_from(&c_bar);
        io6_bar.rows_mut(d0, 2).copy_from(&t_io.tr_mul(&c_bar));
        let k = 1.0 / self.widths.len() as f64;
        let mut jm_bar = DVector::zeros(d0 + 2);
        let mut js_bar = DMatrix::zeros(d0 + 2, d0 + 2);
        for c in &self.widths {
            let (m, s) = c.apply(bar.mean[0] * k, bar.cov[(0, 0)] * k, &(&io6_bar * k));
            jm_bar += m;
            js_bar += s;
        }
        let idx: Vec<usize> = (0..d0).collect();
        let (mut mean, mut cov, mut t_bar) =
            append_adjoint(&self.cols, t_io, &idx, &jm_bar, &js_bar)?;
        t_bar.io += c_bar * self.io6.rows(d0, 2).transpose();
        let t_adj = self.trig.vjp(&t_bar)?;
        mean += t_adj.mean;
        cov += t_adj.cov;
        symmetrise(&mut cov);
        Ok(InputAdjoint {
            mean,
            cov,
            params: DVector::zeros(0),
        })
    }
}

impl TrigSaturatingCost {
    /// The cost at the state whose entry k is `x(k)`; `r` (length D₀ + 2) is
    /// scratch for the residual [x − x*; sin θ − sin θ*; cos θ − cos θ*].
    fn cost_at<T: Scalar>(&self, x: impl Fn(usize) -> T, r: &mut [T]) -> T {
        let d0 = self.state_dim;
        let th = self.target[self.angle];
        for (k, rk) in r.iter_mut().enumerate().take(d0) {
            *rk = x(k) - T::cst(self.target[k]);
        }
        r[d0] = x(self.angle).sin() - T::cst(th.sin());
        r[d0 + 1] = x(self.angle).cos() - T::cst(th.cos());
        let mut q = T::zero();
        for (j, &rj) in r.iter().enumerate() {
            let mut qr = T::zero();
            for (i, &ri) in r.iter().enumerate() {
                qr += ri * T::cst(self.q[(i, j)]);
            }
            q += qr * rj;
        }
        let mut c = T::zero();
        for &w in &self.widths {
            c += T::one() - (-q * T::cst(0.5 / (w * w))).exp();
        }
        c * T::cst(1.0 / self.widths.len() as f64)
    }
}

impl Evaluate for TrigSaturatingCost {
    fn evaluate_with<T: Scalar>(&self, _p: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        let mut r = vec![T::zero(); self.state_dim + 2];
        let c = self.cost_at(|k| x[k], &mut r);
        Ok(Prediction::point(DVector::from_element(1, c)))
    }

    fn evaluate_rows(&self, xs: &DMatrix<f64>) -> Result<(DMatrix<f64>, Option<DMatrix<f64>>)> {
        check_rows(self, xs)?;
        let mut r = vec![0.0; self.state_dim + 2];
        let mut c = DMatrix::zeros(xs.nrows(), 1);
        for i in 0..xs.nrows() {
            c[(i, 0)] = self.cost_at(|k| xs[(i, k)], &mut r);
        }
        Ok((c, None))
    }
}
