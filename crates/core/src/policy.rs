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

/// A hand-written baseline: each drone sweeps its own vertical band of the park, each ranger
/// its own band, heading for the best `density / (1 + distance)` cell the team has not visited
/// (channel 8 is zero there). A drone signals when its detector fired in the last step; a
/// ranger heads for the nearest cell where a drone detected or notified. Decentralised: each
/// agent decides from its own observation and the public density map.
#[derive(Clone, Debug)]
pub struct SweepPatrol {
    n: usize,
    density: Vec<f32>,
}

impl SweepPatrol {
    pub fn new(game: &crate::game::Game) -> Self {
        SweepPatrol { n: game.n(), density: game.density_f32().to_vec() }
    }

    fn own_cell(&self, obs: &[f32]) -> usize {
        obs[..self.n * self.n].iter().position(|&v| v > 0.0).unwrap_or(0)
    }

    /// One step from `from` toward `to` (rows first).
    fn toward(&self, from: usize, to: usize) -> Move {
        let (fr, fc, tr, tc) = (from / self.n, from % self.n, to / self.n, to % self.n);
        if tr < fr {
            Move::Up
        } else if tr > fr {
            Move::Down
        } else if tc < fc {
            Move::Left
        } else if tc > fc {
            Move::Right
        } else {
            Move::Stay
        }
    }

    fn sweep(&self, obs: &[f32], pos: usize, band: usize, bands: usize) -> Move {
        let n = self.n;
        let n2 = n * n;
        let (lo, hi) = (band * n / bands, ((band + 1) * n / bands).max(band * n / bands + 1));
        let dist = |c: usize| (c / n).abs_diff(pos / n) + (c % n).abs_diff(pos % n);
        let mut best = None;
        let mut best_score = f32::NEG_INFINITY;
        for c in 0..n2 {
            let col = c % n;
            if col < lo || col >= hi || obs[8 * n2 + c] > 0.0 {
                continue;
            }
            let s = self.density[c] / (1.0 + dist(c) as f32);
            if s > best_score {
                best_score = s;
                best = Some(c);
            }
        }
        // Band fully visited: go to its densest cell.
        let target = best.unwrap_or_else(|| {
            (0..n2)
                .filter(|c| (lo..hi).contains(&(c % n)))
                .max_by(|&a, &b| self.density[a].total_cmp(&self.density[b]))
                .unwrap_or(pos)
        });
        self.toward(pos, target)
    }
}

impl PatrolPolicy for SweepPatrol {
    fn name(&self) -> &str {
        "sweep"
    }

    fn act(
        &mut self,
        _: &PolicyContext,
        drone_obs: &[f32],
        ranger_obs: &[f32],
        drones: &mut [DroneAction],
        rangers: &mut [Move],
    ) {
        let n2 = self.n * self.n;
        let block = crate::obs::CHANNELS * n2;
        let nd = drones.len();
        for (i, a) in drones.iter_mut().enumerate() {
            let obs = &drone_obs[i * block..(i + 1) * block];
            let pos = self.own_cell(obs);
            let detected = obs[n2 + pos] > 0.0;
            let comm = if detected { crate::agent::Comm::Signal } else { crate::agent::Comm::None };
            *a = DroneAction { mv: self.sweep(obs, pos, i, nd.max(1)), comm };
        }
        let nr = rangers.len();
        for (i, m) in rangers.iter_mut().enumerate() {
            let obs = &ranger_obs[i * block..(i + 1) * block];
            let pos = self.own_cell(obs);
            let dist = |c: usize| (c / self.n).abs_diff(pos / self.n) + (c % self.n).abs_diff(pos % self.n);
            let alert = (0..n2).filter(|&c| obs[4 * n2 + c] > 0.0 || obs[5 * n2 + c] > 0.0).min_by_key(|&c| dist(c));
            *m = match alert {
                Some(c) => self.toward(pos, c),
                None => self.sweep(obs, pos, i, nr.max(1)),
            };
        }
    }
}
