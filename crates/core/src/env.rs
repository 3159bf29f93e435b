//! The multi-agent environment, PettingZoo "parallel" style, and its vectorised form.
//!
//! The defenders (drones, rangers) are the agents; the attackers are part of the environment
//! and play the heuristic of `attacker`, with a score map that persists across the episodes of
//! one environment. `VecEnv` steps many episodes at once and writes every observation into two
//! contiguous buffers (`[n_envs, n_drones, 9, N, N]` and `[n_envs, n_rangers, 9, N, N]`),
//! ready to become tensors without a copy per agent.

use std::sync::Arc;

use crate::agent::{AgentId, DroneAction, Role};
use crate::attacker::{AttackerBrain, attractiveness};
use crate::game::{Allocation, AllocationError, Game};
use crate::grid::Move;
use crate::obs::{CHANNELS, ObservationWriter, TeamView};
use crate::world::{JointAction, StepError, StepOutcome, World};

/// One environment without its observation buffers: world, attackers, observation writer.
#[derive(Clone, Debug)]
pub struct Slot {
    world: World,
    attackers: Vec<AttackerBrain>,
    writer: ObservationWriter,
    attacker_moves: Vec<Move>,
    rewards: Vec<f64>,
    defender_cells: Vec<usize>,
}

impl Slot {
    pub fn new(game: Arc<Game>, seed: u64) -> Slot {
        let (na, nd, cells) = (game.n_attackers(), game.n_defenders(), game.cells());
        Slot {
            attackers: (0..na).map(|j| AttackerBrain::new(j, cells)).collect(),
            attacker_moves: vec![Move::Stay; na],
            rewards: vec![0.0; nd],
            defender_cells: Vec::with_capacity(nd),
            writer: ObservationWriter::new(),
            world: World::new(game, seed),
        }
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    pub fn attackers(&self) -> &[AttackerBrain] {
        &self.attackers
    }

    /// Starts an episode: the world takes the allocation, each attacker sees the defender's
    /// allocation and updates its score map, and the observations are built afresh.
    pub fn reset(
        &mut self,
        episode: u64,
        allocation: &Allocation,
        drone_out: &mut [f32],
        ranger_out: &mut [f32],
    ) -> Result<(), AllocationError> {
        self.world.reset(episode, allocation)?;
        let game = Arc::clone(self.world.game());
        self.defender_cells.clear();
        self.defender_cells.extend(self.world.drones().iter().chain(self.world.rangers()));
        let s_av = attractiveness(&game, &self.defender_cells);
        let rate = game.scenario().attacker.score_rate;
        for (brain, &cell) in self.attackers.iter_mut().zip(self.world.attackers()) {
            brain.begin_episode(&s_av, rate, cell);
        }
        self.writer.invalidate();
        self.write_observations(drone_out, ranger_out);
        Ok(())
    }

    /// The attackers' heuristic moves for the current step.
    pub fn attacker_moves(&mut self) -> &[Move] {
        let w = &self.world;
        for (j, brain) in self.attackers.iter().enumerate() {
            self.attacker_moves[j] = brain.choose(w.game(), w.attackers()[j], w.seed(), w.episode(), w.t());
        }
        &self.attacker_moves
    }

    /// One step: attackers choose, the world applies everything, observations are updated.
    pub fn step(
        &mut self,
        drones: &[DroneAction],
        rangers: &[Move],
        drone_out: &mut [f32],
        ranger_out: &mut [f32],
    ) -> Result<&StepOutcome, StepError> {
        self.attacker_moves();
        let actions = JointAction { drones, rangers, attackers: &self.attacker_moves };
        self.world.step(actions)?;
        for (brain, &cell) in self.attackers.iter_mut().zip(self.world.attackers()) {
            brain.observe(cell);
        }
        let o = self.world.last_outcome();
        let nd = o.comm_rewards.len();
        for (k, r) in self.rewards.iter_mut().enumerate() {
            *r = o.team_reward + if k < nd { o.comm_rewards[k] } else { 0.0 };
        }
        self.write_observations(drone_out, ranger_out);
        Ok(self.world.last_outcome())
    }

    /// Each defender's learning reward of the last step (drones first): team reward, plus the
    /// drone's own comm term.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }

    fn write_observations(&mut self, drone_out: &mut [f32], ranger_out: &mut [f32]) {
        let w = &self.world;
        let view = TeamView::of_world(w);
        self.writer.write(&view, |k| w.visited(k), w.game().density_f32(), drone_out, ranger_out);
    }
}

/// What `Env::step` returns.
#[derive(Clone, Debug)]
pub struct StepResult<'a> {
    /// Per defender, drones first (see `Env::agents`).
    pub rewards: &'a [f64],
    /// Every attacker is captured or fled.
    pub terminated: bool,
    /// The horizon `T` was reached first.
    pub truncated: bool,
    pub outcome: &'a StepOutcome,
}

/// A single environment with the PettingZoo parallel API.
#[derive(Clone, Debug)]
pub struct Env {
    slot: Slot,
    drone_obs: Vec<f32>,
    ranger_obs: Vec<f32>,
    seed: u64,
}

impl Env {
    pub fn new(game: Arc<Game>, seed: u64) -> Env {
        let block = CHANNELS * game.cells();
        Env {
            drone_obs: vec![0.0; game.n_drones() * block],
            ranger_obs: vec![0.0; game.n_rangers() * block],
            slot: Slot::new(game, seed),
            seed,
        }
    }

    /// The defender agents, in the order of rewards and observations.
    pub fn agents(&self) -> Vec<AgentId> {
        self.game().defender_ids()
    }

    pub fn game(&self) -> &Arc<Game> {
        self.slot.world.game()
    }

    /// Starts episode `episode` with uniform random allocations of both sides (seeded by the
    /// run seed and the episode).
    pub fn reset(&mut self, episode: u64) {
        let alloc = Allocation::uniform(self.game(), self.seed, episode);
        self.reset_with(episode, &alloc).expect("uniform allocations are valid");
    }

    /// Starts episode `episode` from a given allocation.
    pub fn reset_with(&mut self, episode: u64, allocation: &Allocation) -> Result<(), AllocationError> {
        self.slot.reset(episode, allocation, &mut self.drone_obs, &mut self.ranger_obs)
    }

    pub fn step(&mut self, drones: &[DroneAction], rangers: &[Move]) -> Result<StepResult<'_>, StepError> {
        self.slot.step(drones, rangers, &mut self.drone_obs, &mut self.ranger_obs)?;
        let o = self.slot.world.last_outcome();
        Ok(StepResult { rewards: &self.slot.rewards, terminated: o.terminated, truncated: o.truncated, outcome: o })
    }

    /// One defender's observation, `9 x N x N` floats (`None` for attackers and unknown ids).
    pub fn observation(&self, agent: AgentId) -> Option<&[f32]> {
        let block = CHANNELS * self.game().cells();
        let buf = match agent.role {
            Role::Drone => &self.drone_obs,
            Role::Ranger => &self.ranger_obs,
            Role::Attacker => return None,
        };
        buf.get(agent.index * block..(agent.index + 1) * block)
    }

    /// All drones' observations `[n_drones, 9, N, N]`.
    pub fn drone_observations(&self) -> &[f32] {
        &self.drone_obs
    }

    /// All rangers' observations `[n_rangers, 9, N, N]`.
    pub fn ranger_observations(&self) -> &[f32] {
        &self.ranger_obs
    }

    pub fn world(&self) -> &World {
        &self.slot.world
    }

    pub fn slot(&self) -> &Slot {
        &self.slot
    }

    /// The global state (see `World::write_state`).
    pub fn state(&self) -> Vec<f32> {
        let mut s = vec![0.0; crate::world::STATE_CHANNELS * self.game().cells()];
        self.slot.world.write_state(&mut s);
        s
    }
}

/// Many environments stepped together; observations in two contiguous buffers.
#[derive(Clone, Debug)]
pub struct VecEnv {
    game: Arc<Game>,
    seed: u64,
    slots: Vec<Slot>,
    drone_obs: Vec<f32>,
    ranger_obs: Vec<f32>,
    next_episode: u64,
    episodes: Vec<u64>,
}

impl VecEnv {
    /// `n` environments of run `seed`. Episode numbers are handed out in order as slots reset,
    /// so the run is deterministic for a given `n`.
    pub fn new(game: Arc<Game>, seed: u64, n: usize) -> VecEnv {
        let block = CHANNELS * game.cells();
        let mut v = VecEnv {
            drone_obs: vec![0.0; n * game.n_drones() * block],
            ranger_obs: vec![0.0; n * game.n_rangers() * block],
            slots: (0..n).map(|_| Slot::new(Arc::clone(&game), seed)).collect(),
            game,
            seed,
            next_episode: 0,
            episodes: vec![0; n],
        };
        for i in 0..n {
            v.reset_slot(i);
        }
        v
    }

    pub fn len(&self) -> usize {
        self.slots.len()
    }

    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    pub fn game(&self) -> &Arc<Game> {
        &self.game
    }

    fn buffers(&mut self, i: usize) -> (&mut Slot, &mut [f32], &mut [f32]) {
        let block = CHANNELS * self.game.cells();
        let (nd, nr) = (self.game.n_drones() * block, self.game.n_rangers() * block);
        (&mut self.slots[i], &mut self.drone_obs[i * nd..(i + 1) * nd], &mut self.ranger_obs[i * nr..(i + 1) * nr])
    }

    /// Resets slot `i` to the next episode number with uniform allocations.
    pub fn reset_slot(&mut self, i: usize) {
        let ep = self.next_episode;
        self.next_episode += 1;
        let alloc = Allocation::uniform(&self.game, self.seed, ep);
        self.episodes[i] = ep;
        let (slot, d, r) = self.buffers(i);
        slot.reset(ep, &alloc, d, r).expect("uniform allocations are valid");
    }

    /// Resets slot `i` to episode `episode` with a given allocation.
    pub fn reset_slot_with(&mut self, i: usize, episode: u64, allocation: &Allocation) -> Result<(), AllocationError> {
        self.episodes[i] = episode;
        let (slot, d, r) = self.buffers(i);
        slot.reset(episode, allocation, d, r)
    }

    /// Steps every slot. `drones` holds `n * n_drones` actions, `rangers` `n * n_rangers`,
    /// slot-major. Slots whose episode is over must be reset first.
    pub fn step(&mut self, drones: &[DroneAction], rangers: &[Move]) -> Result<(), StepError> {
        let (nd, nr) = (self.game.n_drones(), self.game.n_rangers());
        let n = self.slots.len();
        if drones.len() != n * nd {
            return Err(StepError::ActionCount { role: "drone", got: drones.len(), want: n * nd });
        }
        if rangers.len() != n * nr {
            return Err(StepError::ActionCount { role: "ranger", got: rangers.len(), want: n * nr });
        }
        // Check every slot first, so an error leaves no slot half-stepped.
        if let Some(w) = self.slots.iter().map(|s| &s.world).find(|w| w.is_done()) {
            return Err(StepError::EpisodeOver { t: w.t(), horizon: self.game.horizon() });
        }
        for i in 0..n {
            let (slot, d, r) = self.buffers(i);
            slot.step(&drones[i * nd..(i + 1) * nd], &rangers[i * nr..(i + 1) * nr], d, r)?;
        }
        Ok(())
    }

    /// Steps only the slots with `mask[i]` true whose episode is still running; the others (and
    /// their actions) are left alone. Returns how many slots were stepped.
    pub fn step_running_masked(
        &mut self,
        drones: &[DroneAction],
        rangers: &[Move],
        mask: &[bool],
    ) -> Result<usize, StepError> {
        let (nd, nr) = (self.game.n_drones(), self.game.n_rangers());
        let n = self.slots.len();
        if drones.len() != n * nd || rangers.len() != n * nr {
            return Err(StepError::ActionCount { role: "drone", got: drones.len(), want: n * nd });
        }
        let mut stepped = 0;
        for i in 0..n {
            if !mask.get(i).copied().unwrap_or(false) || self.slots[i].world.is_done() {
                continue;
            }
            let (slot, d, r) = self.buffers(i);
            slot.step(&drones[i * nd..(i + 1) * nd], &rangers[i * nr..(i + 1) * nr], d, r)?;
            stepped += 1;
        }
        Ok(stepped)
    }

    /// Restarts every slot (episode numbers continue in order) with `allocate(episode)`'s
    /// allocation; an invalid allocation is an error and leaves the remaining slots as they were.
    pub fn reset_all_with(&mut self, mut allocate: impl FnMut(u64) -> Allocation) -> Result<usize, AllocationError> {
        for i in 0..self.slots.len() {
            let ep = self.next_episode;
            self.next_episode += 1;
            self.reset_slot_with(i, ep, &allocate(ep))?;
        }
        Ok(self.slots.len())
    }

    /// Like [`VecEnv::reset_done`], with `allocate(episode)`'s allocation instead of the uniform one.
    pub fn reset_done_with(&mut self, mut allocate: impl FnMut(u64) -> Allocation) -> Result<usize, AllocationError> {
        let mut k = 0;
        for i in 0..self.slots.len() {
            if self.slots[i].world.is_done() {
                let ep = self.next_episode;
                self.next_episode += 1;
                self.reset_slot_with(i, ep, &allocate(ep))?;
                k += 1;
            }
        }
        Ok(k)
    }

    /// Resets every slot whose episode is over; returns how many were reset.
    pub fn reset_done(&mut self) -> usize {
        let mut k = 0;
        for i in 0..self.slots.len() {
            if self.slots[i].world.is_done() {
                self.reset_slot(i);
                k += 1;
            }
        }
        k
    }

    pub fn slot(&self, i: usize) -> &Slot {
        &self.slots[i]
    }

    /// Episode number of slot `i`.
    pub fn episode(&self, i: usize) -> u64 {
        self.episodes[i]
    }

    /// `[n, n_drones, 9, N, N]`.
    pub fn drone_observations(&self) -> &[f32] {
        &self.drone_obs
    }

    /// `[n, n_rangers, 9, N, N]`.
    pub fn ranger_observations(&self) -> &[f32] {
        &self.ranger_obs
    }
}
