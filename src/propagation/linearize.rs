//! Linearisation: first-order Taylor expansion at the input mean.
//!
//! With J = ∂f/∂x at m and v(m) the node's predictive variance there (zero for
//! deterministic nodes): M = f(m), S = J s Jᵀ + diag v(m), C = Jᵀ. The local Jacobian
//! needs second derivatives of f (C = Jᵀ depends on m and θ); they come from
//! hyper-dual numbers (`HyperDualSVec64<8, 8>`: eight input directions for J times
//! eight directions of (m, θ)), and the Jacobian is assembled from them:
//! ∂S_ef/∂w = Hₑ(w) s J_fᵀ + Jₑ s H_f(w)ᵀ + δ_ef ∂v_e/∂w, ∂S/∂s = J ⊗ J.

use crate::belief::Moments;
use crate::derivatives::{MomentJacobian, VectorFn, jacobian};
use crate::error::Result;
use crate::node::Evaluate;
use crate::scalar::Scalar;
use nalgebra::{Const, DMatrix, DVector, U1};
use num_dual::HyperDualSVec64;

/// Width of the hyper-dual chunks.
const K: usize = 8;

struct Mean<'a, N> {
    node: &'a N,
    params: Option<&'a [f64]>,
}

impl<N: Evaluate> VectorFn for Mean<'_, N> {
    fn eval<T: Scalar>(&self, x: &[T]) -> Result<Vec<T>> {
        let x = DVector::from_column_slice(x);
        let pred = match self.params {
            Some(p) => self
                .node
                .evaluate_with(&p.iter().map(|v| T::cst(*v)).collect::<Vec<_>>(), &x)?,
            None => self.node.evaluate(&x)?,
        };
        Ok(pred.mean.iter().copied().collect())
    }
}

/// Linearised moments of `node` for x ~ N(m, s), at `params` when given.
pub fn linearized_moments<N: Evaluate + Sync>(
    node: &N,
    params: Option<&[f64]>,
    m: &DVector<f64>,
    s: &DMatrix<f64>,
) -> Result<Moments<f64>> {
    let (f, j) = jacobian(&Mean { node, params }, m.as_slice())?;
    let pred = match params {
        Some(p) => node.evaluate_with(p, m)?,
        None => node.evaluate(m)?,
    };
    let mut cov = &j * s * j.transpose();
    if let Some(v) = pred.variance {
        for a in 0..v.len() {
            cov[(a, a)] += v[a];
        }
    }
    Ok(Moments {
        mean: DVector::from_vec(f),
        cov,
        io: j.transpose(),
    })
}

/// Linearised moments and their Jacobian with respect to m, s and (when given)
/// `params`, in the layout of [`MomentJacobian`].
pub fn linearized_jacobian<N: Evaluate + Sync>(
    node: &N,
    params: Option<&[f64]>,
    m: &DVector<f64>,
    s: &DMatrix<f64>,
) -> Result<MomentJacobian> {
    let d = m.len();
    let e = node.output_dim();
    let theta: Vec<f64> = params.map(|p| p.to_vec()).unwrap_or_default();
    let nw = d + theta.len(); // directions w = (m, θ)
    let mut jx = DMatrix::zeros(e, d); // ∂f/∂x
    let mut fw = DMatrix::zeros(e, nw); // ∂f/∂w
    let mut vw = DMatrix::zeros(e, nw); // ∂v/∂w
    let mut h = vec![DMatrix::zeros(d, nw); e]; // ∂²f_e/∂x_a∂w_b
    let mut f0 = DVector::zeros(e);
    let mut v0: Option<DVector<f64>> = None;
    for a0 in (0..d).step_by(K) {
        for b0 in (0..nw).step_by(K) {
            type H = HyperDualSVec64<K, K>;
            let x: DVector<H> = DVector::from_fn(d, |k, _| {
                let mut v = H::from_re(m[k]);
                if k >= a0 && k < a0 + K {
                    v.eps1 = num_dual::Derivative::derivative_generic(Const::<K>, U1, k - a0);
                }
                if k >= b0 && k < b0 + K {
                    v.eps2 = num_dual::Derivative::derivative_generic(U1, Const::<K>, k - b0);
                }
                v
            });
            let pred = match params {
                Some(_) => {
                    let p: Vec<H> = theta
                        .iter()
                        .enumerate()
                        .map(|(i, &t)| {
                            let mut v = H::from_re(t);
                            let w = d + i;
                            if w >= b0 && w < b0 + K {
                                v.eps2 = num_dual::Derivative::derivative_generic(
                                    U1,
                                    Const::<K>,
                                    w - b0,
                                );
                            }
                            v
                        })
                        .collect();
                    node.evaluate_with(&p, &x)?
                }
                None => node.evaluate(&x)?,
            };
            for r in 0..e {
                let y = &pred.mean[r];
                f0[r] = y.re;
                let g1 = y.eps1.unwrap_generic(Const::<K>, U1);
                let g2 = y.eps2.unwrap_generic(U1, Const::<K>);
                let g12 = y.eps1eps2.unwrap_generic(Const::<K>, Const::<K>);
                for a in a0..(a0 + K).min(d) {
                    jx[(r, a)] = g1[a - a0];
                    for b in b0..(b0 + K).min(nw) {
                        h[r][(a, b)] = g12[(a - a0, b - b0)];
                    }
                }
                for b in b0..(b0 + K).min(nw) {
                    fw[(r, b)] = g2[b - b0];
                }
                if let Some(v) = &pred.variance {
                    let gv = v[r].eps2.unwrap_generic(U1, Const::<K>);
                    for b in b0..(b0 + K).min(nw) {
                        vw[(r, b)] = gv[b - b0];
                    }
                    v0.get_or_insert_with(|| DVector::zeros(e))[r] = v[r].re;
                }
            }
        }
    }
    let mut cov = &jx * s * jx.transpose();
    if let Some(v) = &v0 {
        for a in 0..e {
            cov[(a, a)] += v[a];
        }
    }
    let moments = Moments {
        mean: f0,
        cov,
        io: jx.transpose(),
    };
    let rows = e + e * e + d * e;
    let mut dw = DMatrix::zeros(rows, nw);
    let js = &jx * s; // e × d
    for b in 0..nw {
        for r in 0..e {
            dw[(r, b)] = fw[(r, b)];
        }
        // H(b): e × d with H(b)[r, a] = ∂²f_r/∂x_a∂w_b
        let hb = DMatrix::from_fn(e, d, |r, a| h[r][(a, b)]);
        let ds_b = &hb * js.transpose() + &js * hb.transpose();
        for f in 0..e {
            for r in 0..e {
                let mut v = ds_b[(r, f)];
                if r == f {
                    v += vw[(r, b)];
                }
                dw[(e + r + e * f, b)] = v;
            }
        }
        for r in 0..e {
            for a in 0..d {
                dw[(e + e * e + a + d * r, b)] = hb[(r, a)];
            }
        }
    }
    let mut ds = DMatrix::zeros(rows, d * d);
    for f in 0..e {
        for r in 0..e {
            for k in 0..d {
                for l in 0..d {
                    ds[(e + r + e * f, k + d * l)] =
                        0.5 * (jx[(r, k)] * jx[(f, l)] + jx[(r, l)] * jx[(f, k)]);
                }
            }
        }
    }
    Ok(MomentJacobian {
        moments,
        dm: dw.columns(0, d).into_owned(),
        ds,
        dp: dw.columns(d, nw - d).into_owned(),
    })
}
