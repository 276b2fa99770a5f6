//! What every model that is a GP posterior summary shares ([`Gp`](super::Gp),
//! [`SparseGp`](super::SparseGp), [`Svgp`](super::Svgp)): the fast moments and
//! Jacobian of its [`MomentMatcher`](super::MomentMatcher), point predictions, and
//! the [`ExactMoments`](crate::node::ExactMoments) and
//! [`Evaluate`](crate::node::Evaluate) implementations, written once.
//!
//! [`posterior_model!`] implements them for a type with fields `summary:
//! GpSummary<f64>`, `matcher: MomentMatcher`, `pool: WorkspacePool` and `jitter: f64`
//! and a method `summary_at<T: Scalar>(&self, p: &[T]) -> Result<GpSummary<T>>` (the
//! summary at parameters p in [`Node::params`](crate::node::Node::params) layout, the
//! dual-number path for parameter derivatives).

/// Implements the shared methods and traits of a posterior-summary model (see the
/// module docs).
macro_rules! posterior_model {
    ($model:ty) => {
        impl $model {
            /// Largest diagonal jitter the factorisations needed beyond their fixed
            /// ridge.
            pub fn jitter(&self) -> f64 {
                self.jitter
            }

            /// The posterior summary used by moment matching.
            pub fn summary(&self) -> &$crate::models::moment_matching::GpSummary<f64> {
                &self.summary
            }

            /// Exact moments by the hand-derived fast path
            /// ([`MomentMatcher`](crate::models::MomentMatcher)), reusing the scratch
            /// memory in `ws`.
            pub fn moments_fast(
                &self,
                input: &$crate::belief::Gaussian,
                ws: &mut $crate::models::MomentWorkspace,
            ) -> $crate::error::Result<$crate::belief::Moments<f64>> {
                self.matcher.moments(input.mean(), input.cov(), ws)
            }

            /// Exact moments and their Jacobians with respect to the input mean and
            /// covariance by the hand-derived fast path (the dual-number path,
            /// [`moment_jacobian`](crate::derivatives::moment_jacobian), gives the
            /// same numbers and also parameter derivatives).
            pub fn moment_jacobian(
                &self,
                input: &$crate::belief::Gaussian,
                ws: &mut $crate::models::MomentWorkspace,
            ) -> $crate::error::Result<$crate::derivatives::MomentJacobian> {
                self.matcher.jacobian(input.mean(), input.cov(), ws)
            }

            /// Latent predictive mean and variance at the point `x`.
            pub fn predict(
                &self,
                x: &nalgebra::DVector<f64>,
            ) -> $crate::error::Result<(nalgebra::DVector<f64>, nalgebra::DVector<f64>)> {
                $crate::models::moment_matching::predict_point(&self.summary, x)
            }
        }

        impl $crate::node::ExactMoments for $model {
            fn moments_with<T: $crate::scalar::Scalar>(
                &self,
                p: &[T],
                m: &nalgebra::DVector<T>,
                s: &nalgebra::DMatrix<T>,
            ) -> $crate::error::Result<$crate::belief::Moments<T>> {
                $crate::node::check_input(self, Some(p), m, s)?;
                $crate::models::moment_matching::gp_moments(&self.summary_at(p)?, m, s)
            }

            fn moments<T: $crate::scalar::Scalar>(
                &self,
                m: &nalgebra::DVector<T>,
                s: &nalgebra::DMatrix<T>,
            ) -> $crate::error::Result<$crate::belief::Moments<T>> {
                $crate::node::check_input::<_, T>(self, None, m, s)?;
                $crate::models::moment_matching::gp_moments(&self.summary.cast(), m, s)
            }

            fn propagate(
                &self,
                input: &$crate::belief::Gaussian,
            ) -> $crate::error::Result<$crate::belief::Moments<f64>> {
                self.pool.with(|ws| self.moments_fast(input, ws))
            }

            fn input_jacobian(
                &self,
                input: &$crate::belief::Gaussian,
            ) -> Option<$crate::error::Result<$crate::derivatives::MomentJacobian>> {
                Some(self.pool.with(|ws| self.moment_jacobian(input, ws)))
            }

            /// The fast Jacobian without parameters, none with them
            /// (the pool's `input_adjoint`).
            fn moments_with_adjoint(
                &self,
                params: Option<&[f64]>,
                input: &$crate::belief::Gaussian,
            ) -> Option<$crate::error::Result<Box<dyn $crate::derivatives::MomentAdjoint>>> {
                self.pool
                    .input_adjoint(params, |ws| self.moment_jacobian(input, ws))
            }
        }

        impl $crate::node::Evaluate for $model {
            fn evaluate_with<T: $crate::scalar::Scalar>(
                &self,
                p: &[T],
                x: &nalgebra::DVector<T>,
            ) -> $crate::error::Result<$crate::node::Prediction<T>> {
                $crate::node::check_point(self, x)?;
                $crate::node::check_params(self, p)?;
                Ok($crate::models::moment_matching::predict_summary(
                    &self.summary_at(p)?,
                    x,
                ))
            }

            fn evaluate<T: $crate::scalar::Scalar>(
                &self,
                x: &nalgebra::DVector<T>,
            ) -> $crate::error::Result<$crate::node::Prediction<T>> {
                $crate::node::check_point(self, x)?;
                Ok($crate::models::moment_matching::predict_summary(
                    &self.summary,
                    x,
                ))
            }

            fn function_sampler<T: $crate::scalar::Scalar>(
                &self,
                particles: usize,
                _seed: u64,
            ) -> Option<$crate::error::Result<Box<dyn $crate::models::fantasy::FunctionSampler<T>>>>
            {
                Some(
                    $crate::models::fantasy::GpFantasySampler::<T>::new(
                        self.summary.clone(),
                        particles,
                    )
                    .map(|s| Box::new(s) as Box<dyn $crate::models::fantasy::FunctionSampler<T>>),
                )
            }
        }
    };
}

pub(crate) use posterior_model;
