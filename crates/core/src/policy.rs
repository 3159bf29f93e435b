//! Patrol policies: what the defenders do each step. Learned policies (in `gsg-learn`)
//! implement the same trait, so simulation, evaluation and the runtime drive them alike.

use crate::agent::{AgentId, DroneAction};
use crate::grid::Move;
use crate::rng::{Purpose, RngKey, below};

/// Where in a run a decision is made; policies that draw randomness key it on this.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PolicyContext {
    pub seed: u64,
    pub episode: u64,
    pub t: usize,
}

/// A defender patrol policy, deciding for every drone and every ranger at once (so learned
/// policies can run one batched forward per role).
pub trait PatrolPolicy {
    fn name(&self) -> &str;
    /// `drone_obs`: `[n_drones, 9, N, N]`, `ranger_obs`: `[n_rangers, 9, N, N]`.
    fn act(
        &mut self,
        ctx: &PolicyContext,
        drone_obs: &[f32],
        ranger_obs: &[f32],
        drones: &mut [DroneAction],
        rangers: &mut [Move],
    );
}

/// Uniform random actions, drawn from the counter-based stream of each agent.
#[derive(Clone, Debug, Default)]
pub struct RandomPatrol;

impl RandomPatrol {
    pub fn drone_action(ctx: &PolicyContext, index: usize) -> DroneAction {
        let key = RngKey::new(ctx.seed, ctx.episode, ctx.t as u64, Some(AgentId::drone(index)), Purpose::Action);
        DroneAction::from_index(below(&key, DroneAction::COUNT)).unwrap_or(DroneAction::STAY)
    }

    pub fn ranger_move(ctx: &PolicyContext, index: usize) -> Move {
        let key = RngKey::new(ctx.seed, ctx.episode, ctx.t as u64, Some(AgentId::ranger(index)), Purpose::Action);
        Move::from_index(below(&key, Move::COUNT)).unwrap_or(Move::Stay)
    }
}

impl PatrolPolicy for RandomPatrol {
    fn name(&self) -> &str {
        "random"
    }
    fn act(&mut self, ctx: &PolicyContext, _: &[f32], _: &[f32], drones: &mut [DroneAction], rangers: &mut [Move]) {
        for (i, a) in drones.iter_mut().enumerate() {
            *a = Self::drone_action(ctx, i);
        }
        for (i, m) in rangers.iter_mut().enumerate() {
            *m = Self::ranger_move(ctx, i);
        }
    }
}

/// Everyone stays where allocated, no comm: the allocation alone defends.
#[derive(Clone, Debug, Default)]
pub struct StayPatrol;

impl PatrolPolicy for StayPatrol {
    fn name(&self) -> &str {
        "stay"
    }
    fn act(&mut self, _: &PolicyContext, _: &[f32], _: &[f32], drones: &mut [DroneAction], rangers: &mut [Move]) {
        drones.fill(DroneAction::STAY);
        rangers.fill(Move::Stay);
    }
}
