//! One trial of learning, as the runner drives it.

use super::{Observer, Trial};
use crate::error::Result;
use rand::rngs::StdRng;
use serde::Serialize;
use serde::de::DeserializeOwned;

/// A learning algorithm, one trial (episode) at a time. Its whole state between
/// trials is [`Algorithm::State`], so that a checkpoint can restore it exactly.
pub trait Algorithm {
    /// What must be saved to continue: data, model, policy.
    type State: Serialize + DeserializeOwned;
    /// Runs trial `trial` (0: the initial exploration) with its own random numbers.
    fn trial(
        &mut self,
        trial: usize,
        rng: &mut StdRng,
        observer: &mut dyn Observer,
    ) -> Result<Trial>;
    /// The state after the last finished trial.
    fn state(&self) -> Self::State;
    /// Continues from a saved state.
    fn restore(&mut self, state: Self::State) -> Result<()>;
}
