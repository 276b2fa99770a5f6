//! Adam (Kingma & Ba 2015): stochastic first-order steps with per-coordinate step
//! sizes from running averages of the gradient and its square, bias-corrected.

use serde::{Deserialize, Serialize};

/// Adam's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdamOptions {
    /// Step size α (default 1e-3).
    pub learning_rate: f64,
    /// Decay of the gradient average β₁ (default 0.9).
    pub beta1: f64,
    /// Decay of the squared-gradient average β₂ (default 0.999).
    pub beta2: f64,
    /// ε in the denominator (default 1e-8).
    pub epsilon: f64,
}

impl Default for AdamOptions {
    fn default() -> Self {
        AdamOptions {
            learning_rate: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-8,
        }
    }
}

/// Adam's state for one parameter vector.
///
/// ```
/// use propel::optim::{Adam, AdamOptions};
/// // Minimise (x − 3)²: the gradient is 2 (x − 3).
/// let mut x = vec![0.0];
/// let mut adam = Adam::new(1, AdamOptions { learning_rate: 0.1, ..AdamOptions::default() });
/// for _ in 0..500 {
///     let g = vec![2.0 * (x[0] - 3.0)];
///     adam.step(&mut x, &g);
/// }
/// assert!((x[0] - 3.0).abs() < 1e-3);
/// ```
#[derive(Debug, Clone)]
pub struct Adam {
    options: AdamOptions,
    m: Vec<f64>,
    v: Vec<f64>,
    t: i32,
}

impl Adam {
    /// Fresh state for `n` parameters.
    pub fn new(n: usize, options: AdamOptions) -> Self {
        Adam {
            options,
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    /// One step on `theta` with the gradient `grad` (both of the length given to
    /// [`Adam::new`]; extra entries of either are ignored).
    pub fn step(&mut self, theta: &mut [f64], grad: &[f64]) {
        let o = &self.options;
        self.t = self.t.saturating_add(1);
        let c1 = 1.0 - o.beta1.powi(self.t);
        let c2 = 1.0 - o.beta2.powi(self.t);
        let rate = o.learning_rate * c2.sqrt() / c1;
        for (((x, g), m), v) in theta
            .iter_mut()
            .zip(grad)
            .zip(self.m.iter_mut())
            .zip(self.v.iter_mut())
        {
            *m = o.beta1 * *m + (1.0 - o.beta1) * g;
            *v = o.beta2 * *v + (1.0 - o.beta2) * g * g;
            *x -= rate * *m / (v.sqrt() + o.epsilon * c2.sqrt());
        }
    }
}
