//! PILCO's settings from the PILCO examples' command line (shared by the examples
//! that run PILCO; the others do not include this file).

use crate::common::{Args, Model};
use propel::learning::{ModelFamily, PilcoConfig};
use std::error::Error;

/// PILCO's settings: the defaults ([`PilcoConfig::default`] says why each), or the
/// smoke budget under `--smoke`.
pub fn config(args: &Args) -> Result<PilcoConfig, Box<dyn Error>> {
    let mut config = if args.smoke {
        smoke_config(PilcoConfig::default())
    } else {
        PilcoConfig::default()
    };
    if let Some(basis) = args.basis {
        config.basis_functions = Some(basis);
    }
    if let Some(n) = args.sparse_above {
        config.sparse_above = n;
    }
    if let Some(m) = args.inducing {
        config.inducing = m;
    }
    config.model = match args.model.unwrap_or(Model::Gp) {
        Model::Gp => ModelFamily::Gp,
        Model::Blr => ModelFamily::BlrRff {
            features: args.features,
        },
        Model::BlrEnsemble => ModelFamily::BlrEnsemble {
            members: args.members,
            features: args.features,
        },
        Model::PnnEnsemble => {
            return Err(
                "PILCO plans by moment matching, and the network ensemble has no \
                        exact moments: plan on it with the pets_cartpole example"
                    .into(),
            );
        }
    };
    Ok(config)
}

/// The smoke budget: a small policy and few iterations, two learning trials.
fn smoke_config(mut config: PilcoConfig) -> PilcoConfig {
    config.basis_functions = Some(5);
    config.restarts = 0;
    config.policy_optimizer.max_iterations = 8;
    config.model_training.optimizer.max_iterations = 30;
    config
}
