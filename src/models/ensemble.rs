//! Ensembles: K members of one model type, the prediction an equal-weight mixture of
//! theirs (the member drawn independently of the input).
//!
//! Exact mixture moment matching from the members' exact moments for x ~ N(m, s):
//!
//! * M = (1/K) Σ_k M_k;
//! * S = (1/K) Σ_k (S_k + M_k M_kᵀ) − M Mᵀ (within-member plus between-member spread);
//! * s⁻¹Cov\[x, y\] = (1/K) Σ_k s⁻¹Cov\[x, y_k\], since E\[x − m\] = 0 under every member.
//!
//! On particles, each particle is propagated by one member at a time, TS1 or TS∞
//! ([`TrajectorySampling`], [`Ensemble::with_sampling`]).
//!
//! Members are trained on bootstrap resamples of the data, in parallel
//! ([`Ensemble::fit_bootstrap`]). Written over any scalar, as the members are.
//!
//! ```
//! use nalgebra::{DMatrix, dmatrix, dvector};
//! use propel::models::{Blr, Ensemble, Features};
//! use propel::node::ExactMoments;
//! let member = |slope: f64| {
//!     Blr::new(Features::linear(1).unwrap(), dmatrix![slope; 0.0],
//!              vec![DMatrix::zeros(2, 2)], dvector![0.1]).unwrap()
//! };
//! let ens = Ensemble::new(vec![member(1.0), member(3.0)]).unwrap();
//! let mo = ens.moments(&dvector![1.0], &dmatrix![0.0]).unwrap();
//! assert!((mo.mean[0] - 2.0).abs() < 1e-12);
//! assert!((mo.cov[(0, 0)] - 1.0).abs() < 1e-12); // the members disagree by ±1
//! ```

use super::fantasy::FunctionSampler;
use super::trajectory_sampling::{EnsembleSampler, TrajectorySampling};
use crate::belief::Moments;
use crate::derivatives::{InputAdjoint, MomentAdjoint, check_adjoint_shape};
use crate::error::{Error, Result};
use crate::node::{Evaluate, ExactMoments, Node, Prediction, check_input, check_params};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// An equal-weight mixture of K ≥ 1 models of one type (see the [module docs](self)).
///
/// Parameters ([`Node::params`]): none; the members are fixed once built.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "EnsembleData<M>", into = "EnsembleData<M>")]
#[serde(bound(
    serialize = "M: Serialize + Clone",
    deserialize = "M: Deserialize<'de> + Node"
))]
pub struct Ensemble<M> {
    /// Shared with the particle samplers of running rollouts.
    members: Arc<[M]>,
    sampling: TrajectorySampling,
}

/// The stored form of an [`Ensemble`], validated on loading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnsembleData<M> {
    /// The members.
    pub members: Vec<M>,
    /// How particles choose members (TS∞ when absent).
    #[serde(default)]
    pub sampling: TrajectorySampling,
}

impl<M: Node> TryFrom<EnsembleData<M>> for Ensemble<M> {
    type Error = Error;
    fn try_from(data: EnsembleData<M>) -> Result<Self> {
        Ok(Ensemble::new(data.members)?.with_sampling(data.sampling))
    }
}

impl<M: Clone> From<Ensemble<M>> for EnsembleData<M> {
    fn from(e: Ensemble<M>) -> EnsembleData<M> {
        EnsembleData {
            members: e.members.to_vec(),
            sampling: e.sampling,
        }
    }
}

impl<M: Node> Ensemble<M> {
    /// An ensemble of `members` (at least one; all with the same input and output
    /// dimensions).
    pub fn new(members: Vec<M>) -> Result<Self> {
        let first = members
            .first()
            .ok_or_else(|| Error::invalid("ensemble members", "K = 0: needs at least one"))?;
        let (d, e) = (first.input_dim(), first.output_dim());
        for (k, m) in members.iter().enumerate() {
            if m.input_dim() != d {
                return Err(Error::dims(
                    format!("input dimension of ensemble member {k}"),
                    d,
                    m.input_dim(),
                ));
            }
            if m.output_dim() != e {
                return Err(Error::dims(
                    format!("output dimension of ensemble member {k}"),
                    e,
                    m.output_dim(),
                ));
            }
        }
        Ok(Ensemble {
            members: members.into(),
            sampling: TrajectorySampling::default(),
        })
    }

    /// The same ensemble with its particles choosing members by `sampling` (TS∞ by
    /// default).
    pub fn with_sampling(mut self, sampling: TrajectorySampling) -> Self {
        self.sampling = sampling;
        self
    }

    /// How particles choose members.
    pub fn sampling(&self) -> TrajectorySampling {
        self.sampling
    }

    /// The members.
    pub fn members(&self) -> &[M] {
        &self.members
    }
}

impl<M: Node + Send> Ensemble<M> {
    /// K members, each fitted by `fit` to its own bootstrap resample of the n rows of
    /// `inputs` (n×D) and `targets` (n×E) (n rows drawn with replacement), with its own
    /// random stream derived from `rng`; the fits run in parallel. A member whose fit
    /// fails makes the whole call fail with an error naming the member; the data and
    /// the other members are untouched.
    pub fn fit_bootstrap<F>(
        k: usize,
        inputs: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        rng: &mut impl Rng,
        fit: F,
    ) -> Result<Self>
    where
        F: Fn(&DMatrix<f64>, &DMatrix<f64>, &mut StdRng) -> Result<M> + Sync,
    {
        if k == 0 {
            return Err(Error::invalid("ensemble size", "K = 0: needs at least one"));
        }
        let n = inputs.nrows();
        if n == 0 {
            return Err(Error::invalid("ensemble training data", "no rows"));
        }
        if targets.nrows() != n {
            return Err(Error::dims(
                "ensemble training targets (rows = inputs' rows)",
                n,
                targets.nrows(),
            ));
        }
        let seeds: Vec<u64> = (0..k).map(|_| rng.random()).collect();
        let members = seeds
            .into_par_iter()
            .enumerate()
            .map(|(member, seed)| {
                let mut r = StdRng::seed_from_u64(seed);
                let rows: Vec<usize> = (0..n).map(|_| r.random_range(0..n)).collect();
                let x = inputs.select_rows(&rows);
                let y = targets.select_rows(&rows);
                fit(&x, &y, &mut r)
                    .map_err(|e| Error::invalid(format!("ensemble member {member}"), e.to_string()))
            })
            .collect::<Result<Vec<M>>>()?;
        Ensemble::new(members)
    }
}

impl<M: Node> Node for Ensemble<M> {
    fn name(&self) -> &'static str {
        "Ensemble"
    }
    fn input_dim(&self) -> usize {
        self.members[0].input_dim()
    }
    fn output_dim(&self) -> usize {
        self.members[0].output_dim()
    }
    fn params(&self) -> Vec<f64> {
        Vec::new()
    }
}

impl<M: ExactMoments> ExactMoments for Ensemble<M> {
    fn moments_with<T: Scalar>(
        &self,
        params: &[T],
        m: &DVector<T>,
        s: &DMatrix<T>,
    ) -> Result<Moments<T>> {
        check_input(self, Some(params), m, s)?;
        self.mixture(|_, member| member.moments(m, s))
    }

    fn moments<T: Scalar>(&self, m: &DVector<T>, s: &DMatrix<T>) -> Result<Moments<T>> {
        check_input::<_, T>(self, None, m, s)?;
        self.mixture(|_, member| member.moments(m, s))
    }

    /// The members' own f64 paths (their fast moment matching), mixed.
    fn propagate(&self, input: &crate::belief::Gaussian) -> Result<Moments<f64>> {
        check_input::<_, f64>(self, None, input.mean(), input.cov())?;
        self.mixture(|_, member| member.propagate(input))
    }

    /// The members' hand-derived adjoints, mixed (`MixtureAdjoint`), when every
    /// member has one; the dense Jacobian otherwise.
    fn moments_with_adjoint(
        &self,
        params: Option<&[f64]>,
        input: &crate::belief::Gaussian,
    ) -> Option<Result<Box<dyn MomentAdjoint>>> {
        if params.is_some_and(|p| !p.is_empty()) {
            return None;
        }
        if let Err(e) = check_input::<_, f64>(self, None, input.mean(), input.cov()) {
            return Some(Err(e));
        }
        let members = self
            .members
            .iter()
            .map(|m| m.moments_with_adjoint(None, input))
            .collect::<Option<Result<Vec<_>>>>()?;
        Some(members.and_then(|members| {
            let moments = self.mixture(|k, _| {
                members
                    .get(k)
                    .map(|a| a.moments().clone())
                    .ok_or_else(|| Error::invalid("ensemble adjoint", "member missing"))
            })?;
            Ok(Box::new(MixtureAdjoint { moments, members }) as Box<dyn MomentAdjoint>)
        }))
    }
}

/// The reverse pass through the mixture moments: with L = M̄ᵀM + Σ S̄_ab S_ab + ⟨C̄, C⟩,
/// member k sees M̄_k = (M̄ + 2 S̄(M_k − M))/K (S̄ symmetrised), S̄_k = S̄/K and
/// C̄_k = C̄/K, and the input adjoint is the sum of the members'.
#[derive(Debug)]
struct MixtureAdjoint {
    moments: Moments<f64>,
    members: Vec<Box<dyn MomentAdjoint>>,
}

impl MomentAdjoint for MixtureAdjoint {
    fn moments(&self) -> &Moments<f64> {
        &self.moments
    }

    fn vjp(&self, bar: &Moments<f64>) -> Result<InputAdjoint> {
        check_adjoint_shape(&self.moments, bar)?;
        let w = 1.0 / self.members.len() as f64;
        let sbar = (&bar.cov + bar.cov.transpose()) * 0.5;
        let mut total: Option<InputAdjoint> = None;
        for member in &self.members {
            let mk = member.moments();
            let member_bar = Moments {
                mean: (&bar.mean + &sbar * (&mk.mean - &self.moments.mean) * 2.0) * w,
                cov: &sbar * w,
                io: &bar.io * w,
            };
            let a = member.vjp(&member_bar)?;
            total = Some(match total {
                None => a,
                Some(t) => InputAdjoint {
                    mean: t.mean + a.mean,
                    cov: t.cov + a.cov,
                    params: t.params,
                },
            });
        }
        total.ok_or_else(|| Error::invalid("ensemble adjoint", "no members"))
    }
}

impl<M: Node> Ensemble<M> {
    /// The mixture of the members' moments (the [module docs](self)).
    fn mixture<T: Scalar>(
        &self,
        each: impl Fn(usize, &M) -> Result<Moments<T>>,
    ) -> Result<Moments<T>> {
        let w = T::cst(1.0 / self.members.len() as f64);
        let (d, e) = (self.input_dim(), self.output_dim());
        let mut mean = DVector::zeros(e);
        let mut second = DMatrix::zeros(e, e);
        let mut io = DMatrix::zeros(d, e);
        for (k, member) in self.members.iter().enumerate() {
            let mo = each(k, member)?;
            second += (&mo.cov + &mo.mean * mo.mean.transpose()) * w;
            mean += &mo.mean * w;
            io += &mo.io * w;
        }
        let mut cov = second - &mean * mean.transpose();
        cov = (&cov + cov.transpose()) * T::cst(0.5);
        for a in 0..e {
            if cov[(a, a)].re() < 0.0 {
                cov[(a, a)] = T::zero();
            }
        }
        Ok(Moments { mean, cov, io })
    }
}

impl<M: Evaluate + Send + Sync + 'static> Evaluate for Ensemble<M> {
    fn evaluate_with<T: Scalar>(&self, params: &[T], x: &DVector<T>) -> Result<Prediction<T>> {
        check_params(self, params)?;
        self.evaluate(x)
    }

    /// The mixture's mean and per-output variance at x: the mean of the members'
    /// predictions, and the mean of their variances (0 for deterministic members) plus
    /// the spread of their means.
    fn evaluate<T: Scalar>(&self, x: &DVector<T>) -> Result<Prediction<T>> {
        let w = T::cst(1.0 / self.members.len() as f64);
        let e = self.output_dim();
        let mut mean = DVector::zeros(e);
        let mut second = DVector::zeros(e);
        for member in self.members.iter() {
            let p = member.evaluate(x)?;
            let var = p.variance.unwrap_or_else(|| DVector::zeros(e));
            second += (var + p.mean.component_mul(&p.mean)) * w;
            mean += &p.mean * w;
        }
        let variance = DVector::from_fn(e, |a, _| {
            let v = second[a] - mean[a] * mean[a];
            if v.re() < 0.0 { T::zero() } else { v }
        });
        Ok(Prediction {
            mean,
            variance: Some(variance),
        })
    }

    /// Trajectory sampling: each particle draws from one member, TS1 or TS∞ (the
    /// [`trajectory_sampling`](super::trajectory_sampling) docs), members per particle
    /// fixed by `seed`.
    fn function_sampler<T: Scalar>(
        &self,
        particles: usize,
        seed: u64,
    ) -> Option<Result<Box<dyn FunctionSampler<T>>>> {
        Some(
            EnsembleSampler::<M, T>::new(self.members.clone(), self.sampling, particles, seed)
                .map(|s| Box::new(s) as Box<dyn FunctionSampler<T>>),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::{Blr, BlrFitOptions, Features};
    use nalgebra::dmatrix;

    #[test]
    fn bad_ensembles_give_typed_errors() {
        assert!(matches!(
            Ensemble::<Blr>::new(Vec::new()),
            Err(Error::InvalidArgument { .. })
        ));
        let blr = |d: usize| {
            Blr::new(
                Features::linear(d).expect("features"),
                DMatrix::zeros(d + 1, 1),
                vec![DMatrix::zeros(d + 1, d + 1)],
                DVector::from_element(1, 0.1),
            )
            .expect("blr")
        };
        assert!(matches!(
            Ensemble::new(vec![blr(1), blr(2)]),
            Err(Error::DimensionMismatch { .. })
        ));
        let mut rng = StdRng::seed_from_u64(1);
        let x = DMatrix::from_fn(20, 1, |i, _| i as f64 / 10.0);
        let y = x.map(|v| 2.0 * v);
        let fit = |x: &DMatrix<f64>, y: &DMatrix<f64>, _: &mut StdRng| {
            Blr::fit(Features::linear(1)?, x, y, &BlrFitOptions::default()).map(|f| f.0)
        };
        assert!(Ensemble::fit_bootstrap(0, &x, &y, &mut rng, fit).is_err());
        assert!(Ensemble::fit_bootstrap(3, &x, &DMatrix::zeros(19, 1), &mut rng, fit).is_err());
        // One member's data made unusable: the call fails and names a member.
        let failing = |x: &DMatrix<f64>, y: &DMatrix<f64>, r: &mut StdRng| {
            if r.random_bool(0.5) {
                Blr::fit(Features::linear(2)?, x, y, &BlrFitOptions::default()).map(|f| f.0)
            } else {
                fit(x, y, r)
            }
        };
        match Ensemble::fit_bootstrap(8, &x, &y, &mut rng, failing) {
            Err(Error::InvalidArgument { name, .. }) => {
                assert!(name.starts_with("ensemble member"))
            }
            other => panic!("{other:?}"),
        }
    }

    /// Bootstrap members of a BLR on a line agree where the data are and spread
    /// apart away from them; the ensemble's moments are the mixture's.
    #[test]
    fn bootstrap_members_spread_away_from_the_data() {
        let mut rng = StdRng::seed_from_u64(3);
        let x = DMatrix::from_fn(30, 1, |_, _| rng.random_range(-1.0..1.0));
        let y = x.map(|v| 0.5 * v + 0.1 * rng.random_range(-1.0..1.0));
        let ens = Ensemble::fit_bootstrap(8, &x, &y, &mut rng, |x, y, _| {
            Blr::fit(Features::linear(1)?, x, y, &BlrFitOptions::default()).map(|f| f.0)
        })
        .expect("ensemble");
        let near = ens.evaluate(&DVector::from_element(1, 0.0)).expect("p");
        let far = ens.evaluate(&DVector::from_element(1, 10.0)).expect("p");
        let (vn, vf) = (near.variance.expect("v")[0], far.variance.expect("v")[0]);
        assert!(vf > 10.0 * vn, "{vn} {vf}");
        let g =
            crate::belief::Gaussian::new(DVector::from_element(1, 0.3), dmatrix![0.2]).expect("g");
        let mo = ens.propagate(&g).expect("moments");
        let each: Vec<Moments<f64>> = ens
            .members()
            .iter()
            .map(|m| m.propagate(&g).expect("m"))
            .collect();
        let mean = each.iter().map(|m| m.mean[0]).sum::<f64>() / 8.0;
        let second = each
            .iter()
            .map(|m| m.cov[(0, 0)] + m.mean[0].powi(2))
            .sum::<f64>()
            / 8.0;
        assert!((mo.mean[0] - mean).abs() < 1e-14);
        assert!((mo.cov[(0, 0)] - (second - mean * mean)).abs() < 1e-14);
        let generic = ens.moments(g.mean(), g.cov()).expect("generic");
        assert!((generic.cov - &mo.cov).amax() < 1e-13);
        let text = serde_json::to_string(&ens).expect("serialise");
        assert_eq!(
            serde_json::from_str::<Ensemble<Blr>>(&text).expect("load"),
            ens
        );
        assert!(serde_json::from_str::<Ensemble<Blr>>(r#"{"members": []}"#).is_err());
    }

    /// The mixture's reverse pass over the members' hand adjoints against the dense
    /// dual-number Jacobian of the mixture moments.
    #[test]
    fn mixture_adjoint_matches_dual_numbers() {
        use crate::derivatives::{adjoint_rel_diff, moment_jacobian};
        let mut rng = StdRng::seed_from_u64(4);
        let (d, f, e) = (3, 10, 2);
        let members: Vec<Blr> = (0..3)
            .map(|_| crate::models::blr_adjoint::tests::random_rff_blr(&mut rng, d, f, e))
            .collect();
        let ens = Ensemble::new(members).expect("ensemble");
        let input = crate::belief::Gaussian::new(
            DVector::from_vec(vec![0.2, -0.4, 0.1]),
            DMatrix::from_fn(3, 3, |i, j| if i == j { 0.2 } else { 0.05 }),
        )
        .expect("input");
        let hand = ens
            .moments_with_adjoint(None, &input)
            .expect("members have adjoints")
            .expect("adjoint");
        let dense = moment_jacobian(&ens, &input, false).expect("jacobian");
        assert!((&hand.moments().cov - &dense.moments.cov).amax() < 1e-12);
        let bar = Moments {
            mean: DVector::from_vec(vec![0.7, -1.2]),
            cov: dmatrix![0.3, -0.5; 0.2, 1.1],
            io: DMatrix::from_fn(d, e, |i, a| (i + 2 * a) as f64 * 0.3 - 0.4),
        };
        let diff = adjoint_rel_diff(
            &hand.vjp(&bar).expect("hand"),
            &dense.vjp(&bar).expect("dense"),
        );
        assert!(diff < 1e-10, "{diff:e}");
    }
}
