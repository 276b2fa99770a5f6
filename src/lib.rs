//! propel: model-based reinforcement learning with uncertainty propagation.
pub mod belief;
pub mod costs;
pub mod derivatives;
pub mod error;
pub mod linalg;
pub mod models;
pub mod node;
pub mod optim;
pub mod policies;
pub mod scalar;
pub mod transforms;

pub use error::{Error, Result};
