//! The mean-only GP (the RBF policy) prepared once per rollout: its Gram factors and
//! weights β at given parameters, the fast moments over them, and the adjoint of β.
//!
//! A step's moments read the parameters θ = `[vec(log_hyp); vec(X); vec(Y)]` through
//! z = (log_hyp, X, β) with β_a = (K_a + σ_n²I)⁻¹y_a; the step's adjoint
//! ([`MeanGpAdjoint`]) stops at z̄. The rest is [`MeanGpPrepared::pullback`], once per
//! rollout on the steps' summed z̄: ȳ_a = (K_a + σ_n²I)⁻¹β̄_a and K̄_a = −ȳ_aβ_aᵀ,
//! chained to the centres and the log hyper-parameters through
//! K_ij = σ_f² exp(−½ Σ_k (x_ik − x_jk)²/ℓ_k²) (and σ_n² on the diagonal). Per step
//! this saves the O(N³) factorisation, the solves and the O(N²D) Gram adjoint.

use super::fast_moments::MomentMatcher;
use super::kernel::se_ard_cross;
use super::moment_adjoint::MeanGpAdjoint;
use super::moment_matching::{GpSummary, VarianceTerm};
use super::posterior::noisy_gram_factor;
use super::workspace_pool::WorkspacePool;
use crate::belief::{Gaussian, Moments};
use crate::derivatives::{MomentAdjoint, PreparedMoments, check_intermediates};
use crate::error::{Error, Result};
use crate::linalg::GenericCholesky;
use nalgebra::{DMatrix, DVector};

/// A mean-only GP at fixed parameters: what its steps share.
#[derive(Debug)]
pub struct MeanGpPrepared {
    /// Centres, β, log hyper-parameters (as the moments use them) and the jitter.
    post: GpSummary<f64>,
    /// The fast moments over `post`.
    matcher: MomentMatcher,
    pool: WorkspacePool,
    /// Per output, the factor of K_a + σ_n²I.
    factors: Vec<GenericCholesky<f64>>,
    /// Rows of log_hyp whose derivatives are zero (hyper-parameters forced).
    fixed_rows: Vec<usize>,
}

impl MeanGpPrepared {
    /// Factorises the Gram matrices of the mean-only GP with `inputs` (N×D),
    /// `targets` (N×E) and `log_hyp` ((D+2)×E) and solves for β; the pullback's
    /// derivatives of the log_hyp rows in `fixed_rows` are zero.
    pub fn new(
        inputs: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        log_hyp: &DMatrix<f64>,
        jitter: f64,
        fixed_rows: Vec<usize>,
    ) -> Result<Self> {
        let (n, d) = inputs.shape();
        let e = targets.ncols();
        if e == 0 {
            return Err(Error::dims("mean-only GP outputs", 1, 0));
        }
        if targets.nrows() != n {
            return Err(Error::dims(
                "mean-only GP targets (rows)",
                n,
                targets.nrows(),
            ));
        }
        if log_hyp.nrows() != d + 2 || log_hyp.ncols() != e {
            return Err(Error::dims(
                "mean-only GP log hyper-parameters (rows = D + 2)",
                d + 2,
                log_hyp.nrows(),
            ));
        }
        let mut factors = Vec::with_capacity(e);
        let mut beta = Vec::with_capacity(e);
        for a in 0..e {
            let f = noisy_gram_factor(inputs, log_hyp, a)?;
            beta.push(f.solve_vec(&targets.column(a).into_owned()));
            factors.push(f);
        }
        let post = GpSummary {
            centres: vec![inputs.clone(); e],
            beta,
            log_hyp: log_hyp.clone(),
            variance: VarianceTerm::MeanOnly(jitter),
        };
        let matcher = MomentMatcher::new(&post);
        Ok(MeanGpPrepared {
            post,
            matcher,
            pool: WorkspacePool::default(),
            factors,
            fixed_rows,
        })
    }

    /// N×D centres.
    fn inputs(&self) -> &DMatrix<f64> {
        &self.post.centres[0]
    }

    fn check(&self, input: &Gaussian) -> Result<()> {
        let d = self.inputs().ncols();
        if input.dim() != d {
            return Err(Error::dims("mean-only GP input", d, input.dim()));
        }
        Ok(())
    }

    /// The adjoint with respect to the input alone (no parameter part).
    pub fn input_adjoint(&self, input: &Gaussian) -> Result<Box<dyn MomentAdjoint>> {
        self.adjoint_at(input, false)
    }

    /// The adjoint at `input`, with respect to the intermediates when `intermediates`.
    fn adjoint_at(&self, input: &Gaussian, intermediates: bool) -> Result<Box<dyn MomentAdjoint>> {
        let moments = self.moments(input)?;
        Ok(Box::new(MeanGpAdjoint::at_posterior(
            &self.post,
            input.mean(),
            input.cov(),
            moments,
            intermediates,
        )?))
    }

    /// K̄ (of K_a + σ_n²I) into the centres and the log hyper-parameters.
    fn gram_adjoint(
        &self,
        a: usize,
        kbar: &DMatrix<f64>,
        x_bar: &mut DMatrix<f64>,
        lh: &mut DMatrix<f64>,
    ) {
        let inputs = self.inputs();
        let log_hyp = &self.post.log_hyp;
        let (n, d) = inputs.shape();
        let k = se_ard_cross(inputs, inputs, log_hyp.column(a));
        let inv_l2: Vec<f64> = (0..d).map(|kk| (-2.0 * log_hyp[(kk, a)]).exp()).collect();
        let g = kbar.component_mul(&k);
        lh[(d, a)] += 2.0 * g.sum();
        lh[(d + 1, a)] += 2.0 * (2.0 * log_hyp[(d + 1, a)]).exp() * kbar.trace();
        for kk in 0..d {
            let mut lsum = 0.0;
            for j in 0..n {
                for i in 0..n {
                    let diff = inputs[(i, kk)] - inputs[(j, kk)];
                    let gij = g[(i, j)];
                    lsum += gij * diff * diff;
                    x_bar[(i, kk)] -= gij * diff * inv_l2[kk];
                    x_bar[(j, kk)] += gij * diff * inv_l2[kk];
                }
            }
            lh[(kk, a)] += lsum * inv_l2[kk];
        }
    }
}

impl PreparedMoments for MeanGpPrepared {
    fn moments(&self, input: &Gaussian) -> Result<Moments<f64>> {
        self.check(input)?;
        self.pool
            .with(|ws| self.matcher.moments(input.mean(), input.cov(), ws))
    }

    fn adjoint(&self, input: &Gaussian) -> Result<Box<dyn MomentAdjoint>> {
        self.adjoint_at(input, true)
    }

    fn intermediate_len(&self) -> usize {
        let (n, d) = self.inputs().shape();
        let e = self.post.beta.len();
        (d + 2) * e + n * d + n * e
    }

    fn pullback(&self, z_bar: &DVector<f64>) -> Result<DVector<f64>> {
        check_intermediates(self, z_bar)?;
        let (n, d) = self.inputs().shape();
        let e = self.post.beta.len();
        let h = (d + 2) * e;
        let z = z_bar.as_slice();
        let mut lh_bar = DMatrix::from_column_slice(d + 2, e, &z[..h]);
        let mut x_bar = DMatrix::from_column_slice(n, d, &z[h..h + n * d]);
        let beta_bar = &z[h + n * d..];
        let mut y_bar = DMatrix::zeros(n, e);
        for (a, (factor, beta)) in self.factors.iter().zip(&self.post.beta).enumerate() {
            let bb = DVector::from_column_slice(&beta_bar[a * n..(a + 1) * n]);
            let yb = factor.solve_vec(&bb);
            let kbar = -(&yb * beta.transpose());
            self.gram_adjoint(a, &kbar, &mut x_bar, &mut lh_bar);
            y_bar.column_mut(a).copy_from(&yb);
        }
        for &r in &self.fixed_rows {
            if r < d + 2 {
                lh_bar.row_mut(r).fill(0.0);
            }
        }
        let mut params = Vec::with_capacity(h + n * d + n * e);
        params.extend_from_slice(lh_bar.as_slice());
        params.extend_from_slice(x_bar.as_slice());
        params.extend_from_slice(y_bar.as_slice());
        Ok(DVector::from_vec(params))
    }
}
