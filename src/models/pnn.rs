//! A probabilistic neural network (Chua et al. 2018, PETS's "P" model): a multilayer
//! perceptron with swish activations whose head gives, per output a, a mean μ_a(x)
//! and a log-variance log σ²_a(x) of the aleatoric noise, kept inside learned soft
//! bounds [l_a, u_a]:
//!
//! log σ²_a = l_a + softplus(v − l_a), v = u_a − softplus(u_a − r_a),
//!
//! with r_a the raw head output. Inputs and outputs are standardised with the training
//! data's means and scales, so the network works in units of the data's spread.
//!
//! It has no exact moments under a Gaussian input; it propagates by Linearize,
//! Unscented or particles (add it with `GraphBuilder::point_node`), and ensembles of
//! it ([`Ensemble`](super::Ensemble)) by TS1 or TS∞. The forward pass is written once
//! over any scalar for the activations (dual numbers give input Jacobians) and over
//! f64 or dual weights (dual weights check the hand-written training gradient,
//! [`pnn_training`](super::pnn_training)).
//!
//! ```
//! use nalgebra::{DMatrix, dvector};
//! use propel::models::{Pnn, PnnOptions};
//! use propel::node::Evaluate;
//! use rand::{SeedableRng, rngs::StdRng};
//! // y = 2x plus noise of variance 0.01 on x in [-1, 1]: a small network learns both.
//! let mut rng = StdRng::seed_from_u64(1);
//! let x = DMatrix::from_fn(200, 1, |i, _| -1.0 + 2.0 * i as f64 / 199.0);
//! let y = DMatrix::from_fn(200, 1, |i, _| 2.0 * x[(i, 0)] + 0.1 * if i % 2 == 0 { 1.0 } else { -1.0 });
//! let options = PnnOptions { hidden: vec![16, 16], epochs: 200, ..PnnOptions::default() };
//! let (net, _) = Pnn::fit(&x, &y, &options, &mut rng).unwrap();
//! let p = net.evaluate(&dvector![0.5]).unwrap();
//! assert!((p.mean[0] - 1.0).abs() < 0.1);
//! assert!((p.variance.unwrap()[0] - 0.01).abs() < 0.01);
//! ```

use crate::derivatives::Chunk;
use crate::error::{Error, Result};
use crate::linalg::check_finite;
use crate::models::pnn_batch::{BatchPrecision, bounded_variances, forward_rows};
use crate::node::{Evaluate, Node, Prediction, check_params, check_point, check_rows};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A dense layer z = Wᵀh + b; `weights` is in×out (column o holds the weights into
/// output o).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dense {
    /// in×out weights.
    pub weights: DMatrix<f64>,
    /// out biases.
    pub bias: DVector<f64>,
}

/// Everything a [`Pnn`] is rebuilt from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PnnData {
    /// The hidden layers (swish after each), then the head with 2E outputs: E means,
    /// then E raw log-variances.
    pub layers: Vec<Dense>,
    /// Upper soft bounds u_a of the log-variances (E), in standardised units.
    pub max_log_var: DVector<f64>,
    /// Lower soft bounds l_a of the log-variances (E).
    pub min_log_var: DVector<f64>,
    /// Input means (D) subtracted before the first layer.
    pub input_mean: DVector<f64>,
    /// Input scales (D, positive) divided by before the first layer.
    pub input_scale: DVector<f64>,
    /// Output means (E) added to the network's mean.
    pub output_mean: DVector<f64>,
    /// Output scales (E, positive) multiplying the network's mean and standard
    /// deviation.
    pub output_scale: DVector<f64>,
}

impl PnnData {
    /// Checks that the layers chain, the head has 2E outputs, every number is finite
    /// and the scales are positive.
    pub fn validate(&self) -> Result<()> {
        let first = self
            .layers
            .first()
            .ok_or_else(|| Error::invalid("network layers", "none: needs at least the head"))?;
        let mut width = first.weights.nrows();
        if width == 0 {
            return Err(Error::invalid("network input", "no input dimensions"));
        }
        if self.input_mean.len() != width || self.input_scale.len() != width {
            return Err(Error::dims(
                "network input normalisation (first layer's inputs)",
                width,
                self.input_mean.len().min(self.input_scale.len()),
            ));
        }
        for (l, layer) in self.layers.iter().enumerate() {
            if layer.weights.nrows() != width {
                return Err(Error::dims(
                    format!("inputs of network layer {l}"),
                    width,
                    layer.weights.nrows(),
                ));
            }
            width = layer.weights.ncols();
            if width == 0 {
                return Err(Error::invalid(
                    format!("network layer {l}"),
                    "no outputs (a layer needs at least one unit)",
                ));
            }
            if layer.bias.len() != width {
                return Err(Error::dims(
                    format!("biases of network layer {l}"),
                    width,
                    layer.bias.len(),
                ));
            }
            check_finite(
                &format!("weights of network layer {l}"),
                layer.weights.as_slice(),
            )?;
            check_finite(
                &format!("biases of network layer {l}"),
                layer.bias.as_slice(),
            )?;
        }
        let e = self.max_log_var.len();
        if width != 2 * e || e == 0 {
            return Err(Error::dims(
                "network head outputs (2 × outputs: means, then log-variances)",
                2 * e.max(1),
                width,
            ));
        }
        for (name, v, len) in [
            ("network lower log-variance bounds", &self.min_log_var, e),
            ("network output means", &self.output_mean, e),
            ("network output scales", &self.output_scale, e),
        ] {
            if v.len() != len {
                return Err(Error::dims(name, len, v.len()));
            }
        }
        for (name, v) in [
            ("network upper log-variance bounds", &self.max_log_var),
            ("network lower log-variance bounds", &self.min_log_var),
            ("network input means", &self.input_mean),
            ("network input scales", &self.input_scale),
            ("network output means", &self.output_mean),
            ("network output scales", &self.output_scale),
        ] {
            check_finite(name, v.as_slice())?;
        }
        for (name, v) in [
            ("network input scales", &self.input_scale),
            ("network output scales", &self.output_scale),
        ] {
            if let Some(i) = v.iter().position(|s| *s <= 0.0) {
                return Err(Error::invalid(
                    name,
                    format!("entry {i} is {}, must be positive", v[i]),
                ));
            }
        }
        Ok(())
    }
}

/// A probabilistic neural network with E outputs (see the [module docs](self)).
///
/// Parameters ([`Node::params`]): none; the network is fixed once trained.
///
/// Its batch forward pass ([`Evaluate::evaluate_rows`], what particle rollouts use)
/// runs in f64 unless set to f32 by [`Pnn::with_batch_precision`]; the stored form
/// ([`PnnData`], serde) holds the weights only, so a network read back runs in f64.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PnnData", into = "PnnData")]
pub struct Pnn {
    data: PnnData,
    /// The layers' weights rounded to f32 when the batch pass runs in single
    /// precision.
    single: Option<Vec<DMatrix<f32>>>,
}

impl TryFrom<PnnData> for Pnn {
    type Error = Error;
    fn try_from(data: PnnData) -> Result<Self> {
        data.validate()?;
        Ok(Pnn { data, single: None })
    }
}

impl From<Pnn> for PnnData {
    fn from(p: Pnn) -> PnnData {
        p.data
    }
}

impl Pnn {
    /// A network from its layers, bounds and normalisation (validated).
    pub fn new(data: PnnData) -> Result<Self> {
        Pnn::try_from(data)
    }

    /// The stored form.
    pub fn data(&self) -> &PnnData {
        &self.data
    }

    /// This network with its batch forward pass in `precision` (the point pass,
    /// [`Evaluate::evaluate`], and everything with dual numbers stay f64).
    pub fn with_batch_precision(mut self, precision: BatchPrecision) -> Self {
        self.single = match precision {
            BatchPrecision::Double => None,
            BatchPrecision::Single => Some(
                self.data
                    .layers
                    .iter()
                    .map(|l| l.weights.map(|w| w as f32))
                    .collect(),
            ),
        };
        self
    }

    /// The arithmetic of the batch forward pass.
    pub fn batch_precision(&self) -> BatchPrecision {
        match self.single {
            None => BatchPrecision::Double,
            Some(_) => BatchPrecision::Single,
        }
    }

    /// The network as a view of its f64 weights.
    pub(crate) fn view(&self) -> NetView<'_, f64> {
        NetView {
            layers: self
                .data
                .layers
                .iter()
                .map(|l| LayerView {
                    weights: l.weights.as_slice(),
                    bias: l.bias.as_slice(),
                    inputs: l.weights.nrows(),
                })
                .collect(),
            max_log_var: self.data.max_log_var.as_slice(),
            min_log_var: self.data.min_log_var.as_slice(),
        }
    }
}

/// A weight the forward pass multiplies activations of scalar `T` by: f64 weights for
/// prediction, dual weights (with `T` the same dual) for derivatives with respect to
/// the weights.
pub(crate) trait Coefficient<T>: Copy {
    /// The weight as an activation.
    fn lift(self) -> T;
    /// Σᵢ hᵢ wᵢ.
    fn dot(h: &[T], w: &[Self]) -> T;
}

impl<T: Scalar> Coefficient<T> for f64 {
    fn lift(self) -> T {
        T::cst(self)
    }
    fn dot(h: &[T], w: &[f64]) -> T {
        T::dot_real(h, w)
    }
}

impl Coefficient<Chunk> for Chunk {
    fn lift(self) -> Chunk {
        self
    }
    fn dot(h: &[Chunk], w: &[Chunk]) -> Chunk {
        h.iter()
            .zip(w)
            .fold(Chunk::from(0.0), |acc, (a, b)| acc + *a * *b)
    }
}

/// One layer's weights (in×out, column-major) and biases, borrowed.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LayerView<'a, W> {
    pub weights: &'a [W],
    pub bias: &'a [W],
    pub inputs: usize,
}

/// A network's weights and log-variance bounds, borrowed.
#[derive(Debug, Clone)]
pub(crate) struct NetView<'a, W> {
    pub layers: Vec<LayerView<'a, W>>,
    pub max_log_var: &'a [W],
    pub min_log_var: &'a [W],
}

/// swish(z) = z σ(z).
pub(crate) fn swish<T: Scalar>(z: T) -> T {
    z / (T::one() + (-z).exp())
}

/// A raw log-variance r between the soft bounds: l + softplus(u − softplus(u − r) − l).
pub(crate) fn soft_bounded<T: Scalar>(raw: T, upper: T, lower: T) -> T {
    let v = upper - softplus(upper - raw);
    lower + softplus(v - lower)
}

/// softplus(z) = ln(1 + eᶻ), without overflow.
pub(crate) fn softplus<T: Scalar>(z: T) -> T {
    if z.re() > 0.0 {
        z + (T::one() + (-z).exp()).ln()
    } else {
        (T::one() + z.exp()).ln()
    }
}

/// The network on a standardised input `xn`: the standardised means and the
/// log-variances (soft-bounded), E each.
pub(crate) fn network<T: Scalar, W: Coefficient<T>>(
    net: &NetView<'_, W>,
    xn: &[T],
) -> (Vec<T>, Vec<T>) {
    let mut h: Vec<T> = xn.to_vec();
    let last = net.layers.len().saturating_sub(1);
    for (l, layer) in net.layers.iter().enumerate() {
        let out = layer.bias.len();
        let mut z: Vec<T> = (0..out)
            .map(|o| {
                let col = &layer.weights[o * layer.inputs..(o + 1) * layer.inputs];
                W::dot(&h, col) + layer.bias[o].lift()
            })
            .collect();
        if l < last {
            z.iter_mut().for_each(|v| *v = swish(*v));
        }
        h = z;
    }
    let e = net.max_log_var.len();
    let raw = h.split_off(e);
    let log_var = raw
        .iter()
        .zip(net.max_log_var.iter().zip(net.min_log_var))
        .map(|(r, (u, l))| soft_bounded(*r, u.lift(), l.lift()))
        .collect();
    (h, log_var)
}

impl Node for Pnn {
    fn name(&self) -> &'static str {
        "Pnn"
    }
    fn input_dim(&self) -> usize {
        self.data.input_mean.len()
    }
    fn output_dim(&self) -> usize {
        self.data.output_mean.len()
    }
    fn params(&self) -> Vec<f64> {
        Vec::new()
    }
}

impl Evaluate for Pnn {
    fn evaluate_with<T: Scalar>(&self, params: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_params(self, params)?;
        self.evaluate(x)
    }

    /// The forward pass of all rows at once, each layer one matrix product
    /// ([`pnn_batch`](super::pnn_batch)): the numbers of
    /// [`evaluate`](Evaluate::evaluate) row by row, up to rounding, in f64; to
    /// float32 rounding in [`BatchPrecision::Single`] (tests compare both).
    fn evaluate_rows(&self, xs: &DMatrix<f64>) -> Result<(DMatrix<f64>, Option<DMatrix<f64>>)> {
        let d = &self.data;
        check_rows(self, xs)?;
        check_finite("network inputs", xs.as_slice())?;
        let n = xs.nrows();
        let xn = DMatrix::from_fn(n, xs.ncols(), |i, k| {
            (xs[(i, k)] - d.input_mean[k]) / d.input_scale[k]
        });
        let h = match &self.single {
            None => forward_rows(d.layers.iter().map(|l| &l.weights), &d.layers, xn)?,
            Some(single) => forward_rows(single.iter(), &d.layers, xn.map(|v| v as f32))?,
        };
        let e = self.output_dim();
        let mean = DMatrix::from_fn(n, e, |i, a| {
            h[(i, a)] * d.output_scale[a] + d.output_mean[a]
        });
        let mut variance = h.columns(e, e).into_owned();
        for (a, mut column) in variance.column_iter_mut().enumerate() {
            bounded_variances(
                column.as_mut_slice(),
                d.max_log_var[a],
                d.min_log_var[a],
                d.output_scale[a],
            );
        }
        Ok((mean, Some(variance)))
    }

    /// The predictive mean and the aleatoric variance σ²_a(x) per output.
    fn evaluate<T: Scalar>(&self, x: &DVector<T>) -> Result<Prediction<T>> {
        check_point(self, x)?;
        let d = &self.data;
        let xn: Vec<T> = (0..x.len())
            .map(|k| (x[k] - T::cst(d.input_mean[k])) / T::cst(d.input_scale[k]))
            .collect();
        let (mean_n, log_var) = network(&self.view(), &xn);
        let e = self.output_dim();
        let mean = DVector::from_fn(e, |a, _| {
            mean_n[a] * T::cst(d.output_scale[a]) + T::cst(d.output_mean[a])
        });
        let variance = DVector::from_fn(e, |a, _| {
            log_var[a].exp() * T::cst(d.output_scale[a].powi(2))
        });
        Ok(Prediction {
            mean,
            variance: Some(variance),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> PnnData {
        PnnData {
            layers: vec![
                Dense {
                    weights: DMatrix::from_row_slice(2, 3, &[0.5, -0.3, 0.2, 0.1, 0.4, -0.6]),
                    bias: DVector::from_vec(vec![0.1, 0.0, -0.2]),
                },
                Dense {
                    weights: DMatrix::from_row_slice(3, 2, &[0.3, -0.2, 0.7, 0.5, -0.4, 0.1]),
                    bias: DVector::from_vec(vec![0.05, -1.0]),
                },
            ],
            max_log_var: DVector::from_element(1, 0.5),
            min_log_var: DVector::from_element(1, -10.0),
            input_mean: DVector::from_vec(vec![1.0, -1.0]),
            input_scale: DVector::from_vec(vec![2.0, 0.5]),
            output_mean: DVector::from_element(1, 3.0),
            output_scale: DVector::from_element(1, 0.1),
        }
    }

    #[test]
    fn batch_forward_equals_the_forward_pass_row_by_row() {
        let net = Pnn::new(tiny()).expect("net");
        let xs = DMatrix::from_fn(7, 2, |i, k| ((3 * i + k) as f64 * 0.7).sin() * 3.0);
        crate::testing::check_batch_form("Pnn", &net, &xs, 1e-13)
            .and_then(|r| r.ensure())
            .expect("batch form");
        assert!(net.evaluate_rows(&DMatrix::zeros(3, 5)).is_err());
    }

    /// A network of 3×200 swish units with random weights of unit-variance
    /// activations (the planners' benchmark size).
    fn wide(seed: u64) -> PnnData {
        use rand::{RngExt, SeedableRng, rngs::StdRng};
        let mut rng = StdRng::seed_from_u64(seed);
        let mut fan_in = 6;
        let layers = [200, 200, 200, 8]
            .iter()
            .map(|&out| {
                let scale = (3.0 / fan_in as f64).sqrt();
                let layer = Dense {
                    weights: DMatrix::from_fn(fan_in, out, |_, _| {
                        scale * rng.random_range(-1.0..1.0)
                    }),
                    bias: DVector::from_fn(out, |_, _| rng.random_range(-0.5..0.5)),
                };
                fan_in = out;
                layer
            })
            .collect();
        PnnData {
            layers,
            max_log_var: DVector::from_element(4, 0.5),
            min_log_var: DVector::from_element(4, -10.0),
            input_mean: DVector::from_element(6, 0.3),
            input_scale: DVector::from_element(6, 2.0),
            output_mean: DVector::from_element(4, -1.0),
            output_scale: DVector::from_element(4, 0.1),
        }
    }

    /// The f32 batch pass is the point pass to float32 rounding (1e-5 of the
    /// largest entry), on the tiny network and on 3×200 units; switching back to
    /// f64 gives the f64 numbers exactly.
    #[test]
    fn single_precision_batch_forward_is_the_forward_pass_to_float32_rounding() {
        for (data, rows) in [(tiny(), 7), (wide(3), 300), (wide(4), 1)] {
            let net = Pnn::new(data).expect("net");
            let d = net.input_dim();
            let xs = DMatrix::from_fn(rows, d, |i, k| ((3 * i + k) as f64 * 0.7).sin() * 3.0);
            let single = net.clone().with_batch_precision(BatchPrecision::Single);
            assert_eq!(single.batch_precision(), BatchPrecision::Single);
            crate::testing::check_batch_form("Pnn (f32)", &single, &xs, 1e-5)
                .and_then(|r| r.ensure())
                .expect("batch form in f32");
            let (m32, _) = single.evaluate_rows(&xs).expect("f32 rows");
            let (m64, _) = net.evaluate_rows(&xs).expect("f64 rows");
            assert!(
                (&m32 - &m64).amax() > 0.0 || rows == 1,
                "f32 rounding shows"
            );
            let back = single.with_batch_precision(BatchPrecision::Double);
            assert_eq!(back, net);
            assert_eq!(back.evaluate_rows(&xs).expect("rows").0, m64);
        }
    }

    #[test]
    fn forward_pass_is_the_formula() {
        let net = Pnn::new(tiny()).expect("net");
        let x = DVector::from_vec(vec![2.0, -0.5]);
        let p = net.evaluate(&x).expect("p");
        let xn = [(2.0 - 1.0) / 2.0, (-0.5 + 1.0) / 0.5];
        let d = tiny();
        let h: Vec<f64> = (0..3)
            .map(|o| {
                let z = xn[0] * d.layers[0].weights[(0, o)]
                    + xn[1] * d.layers[0].weights[(1, o)]
                    + d.layers[0].bias[o];
                z / (1.0 + (-z).exp())
            })
            .collect();
        let out: Vec<f64> = (0..2)
            .map(|o| {
                (0..3)
                    .map(|i| h[i] * d.layers[1].weights[(i, o)])
                    .sum::<f64>()
                    + d.layers[1].bias[o]
            })
            .collect();
        let sp = |z: f64| (1.0 + z.exp()).ln();
        let v = 0.5 - sp(0.5 - out[1]);
        let lv = -10.0 + sp(v + 10.0);
        assert!((p.mean[0] - (3.0 + 0.1 * out[0])).abs() < 1e-14);
        assert!((p.variance.expect("v")[0] - 0.01 * lv.exp()).abs() < 1e-15);
        // Soft bounds hold far outside.
        let huge = Pnn::new(PnnData {
            layers: vec![Dense {
                weights: DMatrix::from_row_slice(2, 2, &[0.0, 1e3, 0.0, 0.0]),
                bias: DVector::zeros(2),
            }],
            ..tiny()
        })
        .expect("net");
        for s in [-1.0, 1.0] {
            let v = huge
                .evaluate(&DVector::from_vec(vec![1.0 + s * 100.0, 0.0]))
                .expect("p");
            let lv = (v.variance.expect("v")[0] / 0.01).ln();
            // Soft: the bounds hold up to e^{-(u - l)} ≈ 3e-5.
            assert!((-10.0..=0.5 + 1e-4).contains(&lv), "{lv}");
        }
    }

    #[test]
    fn bad_networks_give_typed_errors() {
        let mut d = tiny();
        d.layers[1].weights = DMatrix::zeros(2, 2);
        assert!(matches!(Pnn::new(d), Err(Error::DimensionMismatch { .. })));
        let mut d = tiny();
        d.layers[0].weights[(0, 0)] = f64::NAN;
        assert!(matches!(Pnn::new(d), Err(Error::NonFinite { .. })));
        let mut d = tiny();
        d.input_scale[1] = 0.0;
        assert!(matches!(Pnn::new(d), Err(Error::InvalidArgument { .. })));
        let mut d = tiny();
        d.layers.clear();
        assert!(Pnn::new(d).is_err());
        let net = Pnn::new(tiny()).expect("net");
        assert!(net.evaluate(&DVector::<f64>::zeros(3)).is_err());
        let text = serde_json::to_string(&net).expect("save");
        assert_eq!(serde_json::from_str::<Pnn>(&text).expect("load"), net);
        let broken = text.replace("0.5,", "\"x\",");
        assert!(serde_json::from_str::<Pnn>(&broken).is_err());
    }
}
