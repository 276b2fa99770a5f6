//! Training a [`Pnn`] on the Gaussian negative log-likelihood with Adam on
//! minibatches (PETS's recipe):
//!
//! L(θ) = (1/B) Σ_rows Σ_a ½ [(y_a − μ_a)² / σ²_a + log σ²_a]
//!        + λ (Σ_a u_a − Σ_a l_a) + w Σ_layers ‖W‖²,
//!
//! in standardised units, where the middle term keeps the soft log-variance bounds
//! tight (PETS: λ = 0.01) and the last is weight decay. The gradient is a
//! hand-written backward pass over the whole minibatch (matrix products); a test
//! checks it against dual numbers through the forward pass that prediction uses.

use super::pnn::{Dense, LayerView, NetView, Pnn, PnnData, softplus};
use crate::error::{Error, Result};
use crate::linalg::check_finite;
use crate::optim::{Adam, AdamOptions};
use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut, DVector};
use rand::Rng;
use rand::seq::SliceRandom;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Settings of [`Pnn::fit`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PnnOptions {
    /// Widths of the hidden layers (default 200, 200, 200: PETS's networks).
    pub hidden: Vec<usize>,
    /// Passes over the data (default 50).
    pub epochs: usize,
    /// Rows per minibatch (default 32).
    pub batch_size: usize,
    /// Adam's settings (default learning rate 1e-3).
    pub adam: AdamOptions,
    /// Weight decay w on the weights, not the biases (default 5e-5).
    pub weight_decay: f64,
    /// λ on the width of the log-variance bounds (default 0.01).
    pub log_var_bound_penalty: f64,
}

impl Default for PnnOptions {
    fn default() -> Self {
        PnnOptions {
            hidden: vec![200, 200, 200],
            epochs: 50,
            batch_size: 32,
            adam: AdamOptions::default(),
            weight_decay: 5e-5,
            log_var_bound_penalty: 0.01,
        }
    }
}

/// What [`Pnn::fit`] did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PnnFitReport {
    /// The mean Gaussian negative log-likelihood per row and output over each epoch's
    /// minibatches, in standardised units, ½ log 2π included.
    pub loss: Vec<f64>,
}

/// The widths of a network, input to head: [D, h₁, …, 2E].
#[derive(Debug, Clone)]
pub(crate) struct Shape {
    widths: Vec<usize>,
}

impl Shape {
    pub fn new(d: usize, hidden: &[usize], e: usize) -> Self {
        let mut widths = vec![d];
        widths.extend_from_slice(hidden);
        widths.push(2 * e);
        Shape { widths }
    }

    fn outputs(&self) -> usize {
        self.widths.last().copied().unwrap_or(0) / 2
    }

    /// Offsets of layer l's weights and biases in the flat parameter vector (each
    /// layer's in×out weights column-major, then its biases; the upper then the lower
    /// log-variance bounds at the end).
    fn layer_offsets(&self) -> Vec<(usize, usize)> {
        let mut off = 0;
        self.widths
            .windows(2)
            .map(|w| {
                let (wo, bo) = (off, off + w[0] * w[1]);
                off = bo + w[1];
                (wo, bo)
            })
            .collect()
    }

    pub fn len(&self) -> usize {
        let layers: usize = self.widths.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
        layers + 2 * self.outputs()
    }

    /// The network read from the flat parameters `theta`.
    pub fn view<'a, W>(&self, theta: &'a [W]) -> NetView<'a, W> {
        let offsets = self.layer_offsets();
        let layers = self
            .widths
            .windows(2)
            .zip(&offsets)
            .map(|(w, &(wo, bo))| LayerView {
                weights: &theta[wo..bo],
                bias: &theta[bo..bo + w[1]],
                inputs: w[0],
            })
            .collect();
        let e = self.outputs();
        let end = self.len();
        NetView {
            layers,
            max_log_var: &theta[end - 2 * e..end - e],
            min_log_var: &theta[end - e..end],
        }
    }
}

fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

/// L(θ) on the minibatch (`xn` B×D, `yn` B×E, standardised) and its gradient, written
/// into `grad`; returns (L, the mean NLL per row and output without the penalties).
pub(crate) fn loss_and_gradient(
    shape: &Shape,
    theta: &[f64],
    xn: &DMatrix<f64>,
    yn: &DMatrix<f64>,
    options: &PnnOptions,
    grad: &mut [f64],
) -> (f64, f64) {
    let b = xn.nrows();
    let offsets = shape.layer_offsets();
    let layers = offsets.len();
    let weights = |l: usize| {
        let (wo, bo) = offsets[l];
        DMatrixView::from_slice(&theta[wo..bo], shape.widths[l], shape.widths[l + 1])
    };
    // Forward: every layer's input, the slopes swish'(z) of the hidden layers (kept
    // for the backward pass, so each unit costs one exponential), and the head.
    let mut inputs: Vec<DMatrix<f64>> = vec![xn.clone()];
    let mut slopes: Vec<DMatrix<f64>> = Vec::with_capacity(layers);
    let mut head = DMatrix::zeros(0, 0);
    for l in 0..layers {
        let (_, bo) = offsets[l];
        let mut z = &inputs[l] * weights(l);
        for (o, mut col) in z.column_iter_mut().enumerate() {
            col.add_scalar_mut(theta[bo + o]);
        }
        if l + 1 < layers {
            let mut slope = z.clone();
            for (z, d) in z.iter_mut().zip(slope.iter_mut()) {
                let s = sigmoid(*z);
                *d = s * (1.0 + *z * (1.0 - s));
                *z *= s;
            }
            inputs.push(z);
            slopes.push(slope);
        } else {
            head = z;
        }
    }
    let e = shape.outputs();
    let end = shape.len();
    let (upper, lower) = (end - 2 * e, end - e);
    grad.iter_mut().for_each(|g| *g = 0.0);
    let mut delta = DMatrix::zeros(b, 2 * e);
    let inv_b = 1.0 / b as f64;
    let mut nll = 0.0;
    for a in 0..e {
        let (u, lo) = (theta[upper + a], theta[lower + a]);
        let (mut du, mut dl) = (0.0, 0.0);
        for r in 0..b {
            let s1 = u - head[(r, e + a)];
            let v = u - softplus(s1);
            let s2 = v - lo;
            let lv = lo + softplus(s2);
            let diff = head[(r, a)] - yn[(r, a)];
            let inv_var = (-lv).exp();
            nll += 0.5 * (diff * diff * inv_var + lv);
            delta[(r, a)] = diff * inv_var * inv_b;
            let dlv = 0.5 * (1.0 - diff * diff * inv_var) * inv_b;
            let (g1, g2) = (sigmoid(s1), sigmoid(s2));
            let dv = dlv * g2;
            dl += dlv * (1.0 - g2);
            delta[(r, e + a)] = dv * g1;
            du += dv * (1.0 - g1);
        }
        grad[upper + a] = du + options.log_var_bound_penalty;
        grad[lower + a] = dl - options.log_var_bound_penalty;
    }
    nll *= inv_b;
    let mut loss = nll
        + options.log_var_bound_penalty
            * (theta[upper..lower].iter().sum::<f64>() - theta[lower..end].iter().sum::<f64>());
    // Backward through the layers.
    for l in (0..layers).rev() {
        let (wo, bo) = offsets[l];
        let (n_in, n_out) = (shape.widths[l], shape.widths[l + 1]);
        let w = weights(l);
        // An explicit transpose: nalgebra's Aᵀ B runs as dot products, several times
        // slower than the blocked product at these sizes.
        let gw = &mut grad[wo..bo];
        DMatrixViewMut::from_slice(gw, n_in, n_out).copy_from(&(inputs[l].transpose() * &delta));
        let decay = 2.0 * options.weight_decay;
        for (g, w) in gw.iter_mut().zip(&theta[wo..bo]) {
            *g += decay * w;
        }
        loss += options.weight_decay * theta[wo..bo].iter().map(|w| w * w).sum::<f64>();
        for (o, col) in delta.column_iter().enumerate() {
            grad[bo + o] = col.sum();
        }
        if l > 0 {
            let mut dh = &delta * w.transpose();
            dh.component_mul_assign(&slopes[l - 1]);
            delta = dh;
        }
    }
    (loss, nll / e as f64)
}

/// Column means and scales (population standard deviations; 1 for a constant column).
fn standardisation(data: &DMatrix<f64>) -> (DVector<f64>, DVector<f64>) {
    let n = data.nrows() as f64;
    let mean = DVector::from_fn(data.ncols(), |c, _| data.column(c).sum() / n);
    let scale = DVector::from_fn(data.ncols(), |c, _| {
        let var = data
            .column(c)
            .iter()
            .map(|v| (v - mean[c]).powi(2))
            .sum::<f64>()
            / n;
        let sd = var.sqrt();
        if sd > 1e-12 * mean[c].abs().max(1.0) {
            sd
        } else {
            1.0
        }
    });
    (mean, scale)
}

fn standardise(data: &DMatrix<f64>, mean: &DVector<f64>, scale: &DVector<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(data.nrows(), data.ncols(), |r, c| {
        (data[(r, c)] - mean[c]) / scale[c]
    })
}

impl Pnn {
    /// Trains a network on the rows of `inputs` (n×D) and `targets` (n×E): weights
    /// drawn from N(0, 1/fan-in), biases 0, log-variance bounds [−10, 0.5]
    /// (standardised), then `options.epochs` passes of Adam over shuffled minibatches.
    /// Fails, with the data untouched, on empty or non-finite data, bad options, or a
    /// loss that becomes non-finite.
    pub fn fit(
        inputs: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        options: &PnnOptions,
        rng: &mut impl Rng,
    ) -> Result<(Pnn, PnnFitReport)> {
        let (n, d) = inputs.shape();
        let e = targets.ncols();
        if n == 0 || d == 0 || e == 0 {
            return Err(Error::invalid(
                "network training data",
                format!("{n} rows, {d} inputs, {e} outputs: needs at least one of each"),
            ));
        }
        if targets.nrows() != n {
            return Err(Error::dims(
                "network training targets (rows = inputs' rows)",
                n,
                targets.nrows(),
            ));
        }
        check_finite("network training inputs", inputs.as_slice())?;
        check_finite("network training targets", targets.as_slice())?;
        if let Some(i) = options.hidden.iter().position(|&w| w == 0) {
            return Err(Error::invalid(
                "network hidden widths",
                format!("layer {i} has no units"),
            ));
        }
        if options.batch_size == 0 || options.epochs == 0 {
            return Err(Error::invalid(
                "network training options",
                "batch size and epochs must be at least 1",
            ));
        }
        let rate = options.adam.learning_rate;
        let valid = rate.is_finite()
            && rate > 0.0
            && options.weight_decay >= 0.0
            && options.log_var_bound_penalty >= 0.0;
        if !valid {
            return Err(Error::invalid(
                "network training options",
                format!(
                    "learning rate {rate} must be positive; weight decay {} and bound penalty {} non-negative",
                    options.weight_decay, options.log_var_bound_penalty
                ),
            ));
        }
        let (x_mean, x_scale) = standardisation(inputs);
        let (y_mean, y_scale) = standardisation(targets);
        let xn = standardise(inputs, &x_mean, &x_scale);
        let yn = standardise(targets, &y_mean, &y_scale);
        let shape = Shape::new(d, &options.hidden, e);
        let mut theta = vec![0.0; shape.len()];
        for (l, &(wo, bo)) in shape.layer_offsets().iter().enumerate() {
            let sd = 1.0 / (shape.widths[l] as f64).sqrt();
            for w in &mut theta[wo..bo] {
                let z: f64 = StandardNormal.sample(rng);
                *w = sd * z;
            }
        }
        let end = shape.len();
        theta[end - 2 * e..end - e].fill(0.5);
        theta[end - e..end].fill(-10.0);
        let mut adam = Adam::new(theta.len(), options.adam.clone());
        let mut grad = vec![0.0; theta.len()];
        let mut order: Vec<usize> = (0..n).collect();
        let mut report = PnnFitReport {
            loss: Vec::with_capacity(options.epochs),
        };
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        for epoch in 0..options.epochs {
            order.shuffle(rng);
            let (mut sum, mut rows) = (0.0, 0usize);
            for batch in order.chunks(options.batch_size) {
                let (xb, yb) = (xn.select_rows(batch), yn.select_rows(batch));
                let (loss, nll) = loss_and_gradient(&shape, &theta, &xb, &yb, options, &mut grad);
                if !loss.is_finite() || grad.iter().any(|g| !g.is_finite()) {
                    return Err(Error::Optimisation {
                        reason: format!(
                            "network training diverged in epoch {epoch} (loss {loss}); lower the learning rate"
                        ),
                    });
                }
                adam.step(&mut theta, &grad);
                sum += nll * batch.len() as f64;
                rows += batch.len();
            }
            report.loss.push(sum / rows as f64 + half_log_2pi);
        }
        let view = shape.view(&theta);
        let layers = view
            .layers
            .iter()
            .map(|l| Dense {
                weights: DMatrix::from_column_slice(l.inputs, l.bias.len(), l.weights),
                bias: DVector::from_column_slice(l.bias),
            })
            .collect();
        let net = Pnn::new(PnnData {
            layers,
            max_log_var: DVector::from_column_slice(view.max_log_var),
            min_log_var: DVector::from_column_slice(view.min_log_var),
            input_mean: x_mean,
            input_scale: x_scale,
            output_mean: y_mean,
            output_scale: y_scale,
        })?;
        Ok((net, report))
    }
}

#[cfg(test)]
mod tests {
    use super::super::pnn::network;
    use super::*;
    use crate::derivatives::{CHUNK, Chunk};
    use crate::node::Evaluate;
    use nalgebra::{ComplexField, Const, U1};
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    /// L(θ) through the prediction's forward pass, over dual weights.
    fn generic_loss(
        shape: &Shape,
        theta: &[Chunk],
        xn: &DMatrix<f64>,
        yn: &DMatrix<f64>,
        options: &PnnOptions,
    ) -> Chunk {
        let view = shape.view(theta);
        let b = xn.nrows();
        let mut total = Chunk::from(0.0);
        for r in 0..b {
            let x: Vec<Chunk> = xn.row(r).iter().map(|&v| Chunk::from(v)).collect();
            let (mean, log_var) = network(&view, &x);
            for a in 0..yn.ncols() {
                let diff = mean[a] - Chunk::from(yn[(r, a)]);
                total += (diff * diff * (-log_var[a]).exp() + log_var[a]) * 0.5;
            }
        }
        let mut loss = total / b as f64;
        let e = yn.ncols();
        for a in 0..e {
            loss += (view.max_log_var[a] - view.min_log_var[a]) * options.log_var_bound_penalty;
        }
        for l in &view.layers {
            for w in l.weights {
                loss += *w * *w * options.weight_decay;
            }
        }
        loss
    }

    #[test]
    fn backward_pass_matches_dual_numbers() {
        let mut rng = StdRng::seed_from_u64(5);
        let options = PnnOptions {
            weight_decay: 0.01,
            ..PnnOptions::default()
        };
        for (d, hidden, e) in [(2, vec![3, 4], 2), (3, vec![5], 1), (1, vec![], 3)] {
            let shape = Shape::new(d, &hidden, e);
            let theta: Vec<f64> = (0..shape.len())
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let b = 7;
            let xn = DMatrix::from_fn(b, d, |_, _| rng.random_range(-2.0..2.0));
            let yn = DMatrix::from_fn(b, e, |_, _| rng.random_range(-2.0..2.0));
            let mut grad = vec![0.0; theta.len()];
            let (loss, _) = loss_and_gradient(&shape, &theta, &xn, &yn, &options, &mut grad);
            for start in (0..theta.len()).step_by(CHUNK) {
                let width = CHUNK.min(theta.len() - start);
                let dual: Vec<Chunk> = theta
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| {
                        let x = Chunk::from_re(v);
                        if (start..start + width).contains(&i) {
                            x.derivative(i - start)
                        } else {
                            x
                        }
                    })
                    .collect();
                let g = generic_loss(&shape, &dual, &xn, &yn, &options);
                assert!((g.re - loss).abs() < 1e-12 * loss.abs().max(1.0));
                let eps = g.eps.unwrap_generic(Const::<CHUNK>, U1);
                for k in 0..width {
                    let want = eps[k];
                    assert!(
                        (grad[start + k] - want).abs() < 1e-10 * want.abs().max(1.0),
                        "{d}/{hidden:?}/{e}: parameter {}: {} vs {want}",
                        start + k,
                        grad[start + k]
                    );
                }
            }
        }
    }

    /// Heteroscedastic data: y = sin(3x) + ε with sd(ε) = 0.05 + 0.2 |x|. The network
    /// learns the mean and the growth of the noise.
    #[test]
    fn fit_learns_mean_and_input_dependent_noise() {
        let mut rng = StdRng::seed_from_u64(11);
        let n = 800;
        let x: DMatrix<f64> = DMatrix::from_fn(n, 1, |_, _| rng.random_range(-1.0..1.0));
        let y = DMatrix::from_fn(n, 1, |i, _| {
            let z: f64 = StandardNormal.sample(&mut rng);
            (3.0 * x[(i, 0)]).sin() + (0.05 + 0.2 * x[(i, 0)].abs()) * z
        });
        let options = PnnOptions {
            hidden: vec![32, 32],
            epochs: 150,
            ..PnnOptions::default()
        };
        let (net, report) = Pnn::fit(&x, &y, &options, &mut rng).expect("fit");
        assert!(
            report.loss.last() < report.loss.first(),
            "{:?}",
            report.loss
        );
        for (at, sd) in [(0.0, 0.05), (0.8, 0.21)] {
            let p = net.evaluate(&DVector::from_element(1, at)).expect("p");
            let got_sd = p.variance.expect("v")[0].sqrt();
            assert!(
                (p.mean[0] - (3.0f64 * at).sin()).abs() < 0.08,
                "mean at {at}: {}",
                p.mean[0]
            );
            assert!(
                (got_sd / sd - 1.0).abs() < 0.4,
                "sd at {at}: {got_sd} vs {sd}"
            );
        }
    }

    #[test]
    fn bad_training_input_gives_typed_errors() {
        let mut rng = StdRng::seed_from_u64(1);
        let x = DMatrix::from_fn(10, 2, |i, j| (i + j) as f64);
        let y = DMatrix::from_fn(10, 1, |i, _| i as f64);
        let o = PnnOptions {
            hidden: vec![4],
            epochs: 2,
            ..PnnOptions::default()
        };
        assert!(Pnn::fit(&DMatrix::zeros(0, 2), &DMatrix::zeros(0, 1), &o, &mut rng).is_err());
        assert!(matches!(
            Pnn::fit(&x, &DMatrix::zeros(9, 1), &o, &mut rng),
            Err(Error::DimensionMismatch { .. })
        ));
        let mut bad = x.clone();
        bad[(3, 1)] = f64::NAN;
        assert!(matches!(
            Pnn::fit(&bad, &y, &o, &mut rng),
            Err(Error::NonFinite { .. })
        ));
        for broken in [
            PnnOptions {
                hidden: vec![4, 0],
                ..o.clone()
            },
            PnnOptions {
                batch_size: 0,
                ..o.clone()
            },
            PnnOptions {
                adam: AdamOptions {
                    learning_rate: -1.0,
                    ..AdamOptions::default()
                },
                ..o.clone()
            },
        ] {
            assert!(matches!(
                Pnn::fit(&x, &y, &broken, &mut rng),
                Err(Error::InvalidArgument { .. })
            ));
        }
        // A constant target column is fine (scale 1).
        let flat = DMatrix::from_element(10, 1, 3.0);
        let (net, _) = Pnn::fit(&x, &flat, &o, &mut rng).expect("fit");
        let p = net.evaluate(&DVector::from_vec(vec![1.0, 2.0])).expect("p");
        assert!(p.mean[0].is_finite());
    }
}
