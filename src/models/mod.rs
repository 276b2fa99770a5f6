//! Learned models: the full [`Gp`], the FITC [`SparseGp`], the sparse variational
//! [`Svgp`] (with its evidence bounds, [`svgp_bound`], and
//! [`latent_tasks`] for models learnt across tasks: their training, [`latent_training`],
//! and the online inference of a new task, [`task_inference`]) and the mean-only [`GpMean`], all with the SE-ARD [`kernel`] and exact moment matching
//! ([`moment_matching`]); Bayesian linear regression [`Blr`] over linear, RBF and
//! random Fourier [`Features`] (trained by evidence maximisation, [`blr_training`]);
//! probabilistic neural networks [`Pnn`] (a Gaussian head, trained with Adam,
//! [`pnn_training`]); and [`Ensemble`]s of any of them (exact mixture moments, TS1/TS∞ particles,
//! bootstrap training). The
//! SE kernel's Gaussian expectations ([`se_expectations`]) serve both the GP and the
//! RBF features.

pub mod blr;
pub mod blr_adjoint;
pub mod blr_training;
pub mod conditioning;
pub mod ensemble;
pub mod fantasy;
pub mod fast_moments;
pub mod features;
pub mod fitc_training;
pub mod kernel;
pub mod latent_tasks;
pub mod latent_training;
pub mod mean_gp_prepared;
pub mod moment_adjoint;
pub mod moment_matching;
pub mod pnn;
pub mod pnn_batch;
pub mod pnn_training;
pub mod posterior;
pub mod se_expectations;
pub mod svgp_bound;
pub mod task_inference;
pub mod task_statistics;
pub mod training;
pub mod trajectory_sampling;

mod gp;
pub(crate) mod gp_mean;
mod pair_sums;
mod posterior_model;
mod sparse_gp;
mod svgp;
mod workspace_pool;

pub use blr::{Blr, BlrData};
pub use blr_training::{BlrFitOptions, BlrFitReport};
pub use ensemble::{Ensemble, EnsembleData};
pub use fast_moments::{MomentMatcher, MomentWorkspace};
pub use features::{FeatureMoments, FeatureSpec, Features};
pub use gp::{Gp, GpData};
pub use gp_mean::{GpMean, MEAN_ONLY_JITTER};
pub use pnn::{Dense, Pnn, PnnData};
pub use pnn_batch::BatchPrecision;
pub use pnn_training::{PnnFitReport, PnnOptions};
pub use sparse_gp::{SparseGp, SparseGpData};
pub use svgp::{Svgp, SvgpData};
pub use training::{Curb, FitReport, OutputFit, TrainingOptions};
pub use trajectory_sampling::TrajectorySampling;
