//! PILCO as a user writes it from propel's parts: the step graph in `graph!`, the
//! dynamics model (full GP or FITC, warm-started), multi-start L-BFGS on the plan's
//! J(θ) and episodes on the system. `learning::Pilco` is the same program; a test
//! checks that both give the same trials for the same seed.

use propel::costs::TrigSaturatingCost;
use propel::env::{CartPole, System};
use propel::graph::Strategy;
use propel::learning::*;
use propel::transforms::{Affine, Trig};
use propel::{Result, graph};
use rand::rngs::StdRng;
use std::time::Instant;

/// PILCO on the cart-pole, with PILCO's settings and state (for checkpoints).
pub struct UserPilco {
    pub scenario: Scenario<CartPole, TrigSaturatingCost>,
    pub config: PilcoConfig,
    pub space: RbfPolicySpace,
    pub state: PilcoState,
}

impl Algorithm for UserPilco {
    type State = PilcoState;

    fn trial(&mut self, trial: usize, rng: &mut StdRng, obs: &mut dyn Observer) -> Result<Trial> {
        let (sc, st, c, space) = (&self.scenario, &mut self.state, &self.config, &self.space);
        if trial == 0 {
            return sc.explore(0, rng, &mut st.data);
        }
        obs.phase(trial, "fitting the dynamics model");
        let (clock, n) = (Instant::now(), st.data.len());
        let dynamics = st.fit_model(&sc.layout, c.model_choice(), rng)?;
        let gp_seconds = clock.elapsed().as_secs_f64();

        obs.phase(trial, "optimising the policy");
        let clock = Instant::now();
        let (starts, max_starts) = st.policy_starts(space, &sc.system, c.restarts, rng)?;
        let (trig, policy, saturating) = (
            Trig::unit(4, vec![3])?,
            space.policy(&starts[0])?,
            sc.cost.clone(),
        );
        let next_state = Affine::new(
            nalgebra::DMatrix::from_fn(4, 8, |i, j| f64::from(j % 4 == i)),
            nalgebra::DVector::zeros(4),
        )?;
        let plan = graph! {
            state x: 4;
            angle = trig(x);
            aug = [x, angle];
            u = policy(aug[0, 1, 2, 4, 5]);
            delta = dynamics([aug[0, 1, 2, 4, 5], u]);
            x_next = next_state([x, delta]);
            next x_next;
            cost saturating(x_next);
            mark policy;
        }?
        .compile(&[Strategy::Exact])?;
        let x0 = sc.system.initial();
        let search = PolicySearch {
            plan: &plan,
            x0,
            horizon: sc.horizon,
            options: &c.policy_options(st.solved),
            constraints: &StateConstraints::None,
        };
        let found = search.run(starts, max_starts, obs, || space.random(&sc.system, rng))?;
        let policy_seconds = clock.elapsed().as_secs_f64();

        obs.phase(trial, "applying the policy");
        let policy = space.policy(&found.best.x)?;
        let ep = sc.run_episode(rng, &mut st.data, |o, _| space.act(&policy, o))?;
        st.adopt(&found, c.restarts);
        st.record(sc.solved(&ep.costs));
        Ok(Trial::learnt(
            trial,
            n,
            (gp_seconds, policy_seconds),
            found,
            ep,
            st.solved,
        ))
    }

    fn state(&self) -> PilcoState {
        self.state.clone()
    }

    fn restore(&mut self, state: PilcoState) -> Result<()> {
        self.state = state;
        Ok(())
    }
}
