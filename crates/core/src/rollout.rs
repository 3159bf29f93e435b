//! Playing whole episodes with a patrol policy: the loop that simulation, evaluation and tests
//! share.

use crate::agent::DroneAction;
use crate::env::Env;
use crate::game::{Allocation, AllocationError};
use crate::grid::Move;
use crate::policy::{PatrolPolicy, PolicyContext};
use crate::trace::{self, TraceLine};
use crate::world::{EpisodeTotals, StepError};

#[derive(Debug, thiserror::Error)]
pub enum RolloutError {
    #[error(transparent)]
    Allocation(#[from] AllocationError),
    #[error(transparent)]
    Step(#[from] StepError),
}

/// Plays episode `episode` from `allocation` to its end with `policy`; every trace line goes
/// to `on_line` (pass `|_| {}` to skip tracing). Returns the episode's totals.
pub fn play_episode(
    env: &mut Env,
    policy: &mut dyn PatrolPolicy,
    seed: u64,
    episode: u64,
    allocation: &Allocation,
    mut on_line: impl FnMut(TraceLine),
) -> Result<EpisodeTotals, RolloutError> {
    env.reset_with(episode, allocation)?;
    let (nd, nr) = (env.game().n_drones(), env.game().n_rangers());
    let mut drones = vec![DroneAction::STAY; nd];
    let mut rangers = vec![Move::Stay; nr];
    on_line(trace::episode_record(env.world()));
    loop {
        let ctx = PolicyContext { seed, episode, t: env.world().t() };
        policy.act(&ctx, env.drone_observations(), env.ranger_observations(), &mut drones, &mut rangers);
        let done = {
            let r = env.step(&drones, &rangers)?;
            r.terminated || r.truncated
        };
        on_line(trace::step_record(env.world()));
        if done {
            break;
        }
    }
    on_line(trace::summary_record(env.world()));
    Ok(env.world().totals().clone())
}
