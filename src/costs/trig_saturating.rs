//! Scenario costs on the pendulum tip: loss_cp (cart-pole), loss_pendulum, loss_dp
//! (double pendulum) and loss_cdp (cart-double-pendulum).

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
/// (pilco-matlab's loss_cp, loss_pendulum, loss_dp and loss_cdp).
///
/// 1. The state x (dimension D₀) is augmented with [sin θᵢ, cos θᵢ] of its A angles
///    ([`Trig`]) and moment matched to a Gaussian over
///    x̃ = [x; sin θ₁; cos θ₁; …; sin θ_A; cos θ_A];
/// 2. for each width w, a saturating cost with W = Q / w² and target
///    z = [x*; sin θ₁*; cos θ₁*; …] is applied to x̃, where (x̃ − z)ᵀ Q (x̃ − z) is the
///    squared distance of the pendulum tip to the target tip;
/// 3. E\[c\], Var\[c\] and the input-output term are the averages over the widths (the
///    variance too, as pilco-matlab: it is the mean of the per-width variances, not
///    the variance of the mean cost).
///
/// No parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrigSaturatingCost {
    state_dim: usize,
    angles: Vec<usize>,
    q: DMatrix<f64>,
    target: DVector<f64>,
    widths: Vec<f64>,
}

impl TrigSaturatingCost {
    /// The target state x\* (dimension D₀).
    pub fn target(&self) -> &DVector<f64> {
        &self.target
    }

    /// The general form: the angles' indices, the (D₀+2A)² tip metric Q on
    /// [x; sin θ₁; cos θ₁; …], the target state (dimension D₀) and the widths.
    pub fn new(
        angles: Vec<usize>,
        q: DMatrix<f64>,
        target: DVector<f64>,
        widths: Vec<f64>,
    ) -> Result<Self> {
        let d0 = target.len();
        Trig::unit(d0, angles.clone())?; // every angle inside the state
        let repeated = angles
            .iter()
            .enumerate()
            .any(|(k, a)| angles[..k].contains(a));
        if angles.is_empty() || repeated {
            return Err(Error::invalid(
                "angles",
                format!("need distinct angle indices, at least one: {angles:?}"),
            ));
        }
        let d1 = d0 + 2 * angles.len();
        if q.nrows() != d1 || q.ncols() != d1 {
            return Err(Error::dims(
                "TrigSaturatingCost Q (= state dimension + 2 × angles)",
                d1,
                if q.nrows() != d1 {
                    q.nrows()
                } else {
                    q.ncols()
                },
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
            angles,
            q,
            target,
            widths,
        })
    }

    /// The same cost on a state with `extra` entries appended that it does not score
    /// (a latent task variable carried in the state, [`latent_task_graph`]): Q gains
    /// zero rows and columns for them, the target zeros.
    ///
    /// [`latent_task_graph`]: crate::graph::latent_task_graph
    pub fn with_unscored_states(&self, extra: usize) -> Result<Self> {
        let (d0, d1) = (self.state_dim, self.q.nrows());
        let map = |i: usize| if i < d0 { i } else { i + extra };
        let mut q = DMatrix::zeros(d1 + extra, d1 + extra);
        for j in 0..d1 {
            for i in 0..d1 {
                q[(map(i), map(j))] = self.q[(i, j)];
            }
        }
        let target = DVector::from_fn(d0 + extra, |i, _| if i < d0 { self.target[i] } else { 0.0 });
        Self::new(self.angles.clone(), q, target, self.widths.clone())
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
        Self::new(vec![3], q, target, widths)
    }

    /// loss_pendulum: x = [angular velocity, angle], pendulum length `l`;
    /// Q(3,3) = Q(4,4) = l² (1-based).
    pub fn pendulum(l: f64, target: DVector<f64>, widths: Vec<f64>) -> Result<Self> {
        let mut q = DMatrix::zeros(4, 4);
        q[(2, 2)] = l * l;
        q[(3, 3)] = l * l;
        Self::new(vec![1], q, target, widths)
    }

    /// loss_dp: x = [θ̇₁, θ̇₂, θ₁, θ₂] (absolute angles, 0 upright), link lengths
    /// `l = [l₁, l₂]`; the tip is at (l₁ sin θ₁ + l₂ sin θ₂, l₁ cos θ₁ + l₂ cos θ₂), so
    /// Q = CᵀC on [sin θ₁, cos θ₁, sin θ₂, cos θ₂] with C = [[l₁, 0, l₂, 0], [0, l₁, 0, l₂]].
    pub fn double_pendulum(l: [f64; 2], target: DVector<f64>, widths: Vec<f64>) -> Result<Self> {
        let c = DMatrix::from_row_slice(2, 4, &[l[0], 0.0, l[1], 0.0, 0.0, l[0], 0.0, l[1]]);
        let mut q = DMatrix::zeros(8, 8);
        q.view_mut((4, 4), (4, 4)).copy_from(&c.tr_mul(&c));
        Self::new(vec![2, 3], q, target, widths)
    }

    /// loss_cdp: x = [x_c, ẋ_c, θ̇₂, θ̇₃, θ₂, θ₃] (absolute angles, 0 upright), link
    /// lengths `l = [l₂, l₃]`; the tip is at (x_c − l₂ sin θ₂ − l₃ sin θ₃,
    /// l₂ cos θ₂ + l₃ cos θ₃), so Q = CᵀC on [x_c, sin θ₂, cos θ₂, sin θ₃, cos θ₃] with
    /// C = [[1, −l₂, 0, −l₃, 0], [0, 0, l₂, 0, l₃]].
    pub fn cart_double_pendulum(
        l: [f64; 2],
        target: DVector<f64>,
        widths: Vec<f64>,
    ) -> Result<Self> {
        let c = DMatrix::from_row_slice(
            2,
            5,
            &[1.0, -l[0], 0.0, -l[1], 0.0, 0.0, 0.0, l[0], 0.0, l[1]],
        );
        let ctc = c.tr_mul(&c);
        let rows = [0, 6, 7, 8, 9];
        let q = DMatrix::from_fn(10, 10, |i, j| {
            match (
                rows.iter().position(|&r| r == i),
                rows.iter().position(|&r| r == j),
            ) {
                (Some(a), Some(b)) => ctc[(a, b)],
                _ => 0.0,
            }
        });
        Self::new(vec![4, 5], q, target, widths)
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
    /// The trig augmentation of the state's angles.
    fn trig(&self) -> Result<Trig> {
        Trig::unit(self.state_dim, self.angles.clone())
    }

    /// The dimension of the augmented state, D₀ + 2A.
    fn augmented_dim(&self) -> usize {
        self.state_dim + 2 * self.angles.len()
    }

    /// The target on the augmented state, z = [x*; sin θ₁*; cos θ₁*; …].
    fn augmented_target(&self) -> DVector<f64> {
        let d0 = self.state_dim;
        let mut z = DVector::zeros(self.augmented_dim());
        z.rows_mut(0, d0).copy_from(&self.target);
        for (a, &i) in self.angles.iter().enumerate() {
            z[d0 + 2 * a] = self.target[i].sin();
            z[d0 + 2 * a + 1] = self.target[i].cos();
        }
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
        let (mut mean, mut var, mut io6) = (0.0, 0.0, DVector::zeros(self.augmented_dim()));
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
        let (d0, t) = (self.state_dim, 2 * self.angles.len());
        let io = io6.rows(0, d0) + &trig.io * io6.rows(d0, t);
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
        let mut io6 = DVector::zeros(self.augmented_dim());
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
        let (d0, d1) = (self.cols.nrows(), self.io6.len());
        let c_bar = bar.io.column(0);
        // C = C̃_x + C_trig C̃_t.
        let t_io = &self.trig.moments().io;
        let mut io6_bar = DVector::zeros(d1);
        io6_bar.rows_mut(0, d0).copy_from(&c_bar);
        io6_bar
            .rows_mut(d0, d1 - d0)
            .copy_from(&t_io.tr_mul(&c_bar));
        let k = 1.0 / self.widths.len() as f64;
        let mut jm_bar = DVector::zeros(d1);
        let mut js_bar = DMatrix::zeros(d1, d1);
        for c in &self.widths {
            let (m, s) = c.apply(bar.mean[0] * k, bar.cov[(0, 0)] * k, &(&io6_bar * k));
            jm_bar += m;
            js_bar += s;
        }
        let idx: Vec<usize> = (0..d0).collect();
        let (mut mean, mut cov, mut t_bar) =
            append_adjoint(&self.cols, t_io, &idx, &jm_bar, &js_bar)?;
        t_bar.io += c_bar * self.io6.rows(d0, d1 - d0).transpose();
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
    /// The cost at the state whose entry k is `x(k)`; `r` (length D₀ + 2A) is
    /// scratch for the residual [x − x*; sin θ₁ − sin θ₁*; cos θ₁ − cos θ₁*; …].
    fn cost_at<T: Scalar>(&self, x: impl Fn(usize) -> T, r: &mut [T]) -> T {
        let d0 = self.state_dim;
        for (k, rk) in r.iter_mut().enumerate().take(d0) {
            *rk = x(k) - T::cst(self.target[k]);
        }
        for (a, &i) in self.angles.iter().enumerate() {
            let th = self.target[i];
            r[d0 + 2 * a] = x(i).sin() - T::cst(th.sin());
            r[d0 + 2 * a + 1] = x(i).cos() - T::cst(th.cos());
        }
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
        let mut r = vec![T::zero(); self.augmented_dim()];
        let c = self.cost_at(|k| x[k], &mut r);
        Ok(Prediction::point(DVector::from_element(1, c)))
    }

    fn evaluate_rows(&self, xs: &DMatrix<f64>) -> Result<(DMatrix<f64>, Option<DMatrix<f64>>)> {
        check_rows(self, xs)?;
        let mut r = vec![0.0; self.augmented_dim()];
        let mut c = DMatrix::zeros(xs.nrows(), 1);
        for i in 0..xs.nrows() {
            c[(i, 0)] = self.cost_at(|k| xs[(i, k)], &mut r);
        }
        Ok((c, None))
    }
}
