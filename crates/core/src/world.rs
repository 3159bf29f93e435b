//! One episode of the patrolling stage: the step order of contract §1.
//!
//! The world is pure physics and bookkeeping: it takes every agent's action (the attacker
//! heuristic lives in `attacker`, the defenders' policies elsewhere) and applies one step.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::agent::{AgentId, Comm, DroneAction};
use crate::game::{Allocation, AllocationError, Game};
use crate::grid::Move;
use crate::rng::{Purpose, RngKey};

/// Where an attacker stands in the game. *Present* = active or fleeing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AttackerStatus {
    Active,
    Fleeing,
    Captured,
    Fled,
}

impl AttackerStatus {
    pub const fn is_present(self) -> bool {
        matches!(self, AttackerStatus::Active | AttackerStatus::Fleeing)
    }
    pub const fn is_active(self) -> bool {
        matches!(self, AttackerStatus::Active)
    }
    pub const fn name(self) -> &'static str {
        match self {
            AttackerStatus::Active => "active",
            AttackerStatus::Fleeing => "fleeing",
            AttackerStatus::Captured => "captured",
            AttackerStatus::Fled => "fled",
        }
    }
}

/// Every agent's action for one step. Attackers' moves are ignored while they flee (the world
/// moves them along the flee path) and once they are captured or fled.
#[derive(Clone, Copy, Debug)]
pub struct JointAction<'a> {
    pub drones: &'a [DroneAction],
    pub rangers: &'a [Move],
    pub attackers: &'a [Move],
}

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum StepError {
    #[error("the episode is over (step {t} of {horizon}, done); reset before stepping")]
    EpisodeOver { t: usize, horizon: usize },
    #[error("the episode has not been reset yet")]
    NotReset,
    #[error("{got} {role} actions given, the scenario has {want} {role}s")]
    ActionCount { role: &'static str, got: usize, want: usize },
}

/// What one step did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepOutcome {
    /// The step just applied (`t` before the step).
    pub t: usize,
    /// `r_def(t)`: capture and damage terms.
    pub team_reward: f64,
    /// Damage done this step (positive: `sum r_attack * d`).
    pub damage: f64,
    /// Each drone's comm term.
    pub comm_rewards: Vec<f64>,
    /// Each drone's detector output.
    pub detected: Vec<bool>,
    /// Each attacker: saw a signal this step.
    pub signal_seen: Vec<bool>,
    pub captures: usize,
    pub fled: usize,
    /// Actions as applied (a fleeing attacker's flee move, a gone attacker's stay).
    pub drone_actions: Vec<DroneAction>,
    pub ranger_moves: Vec<Move>,
    pub attacker_moves: Vec<Move>,
    /// Every attacker is captured or fled.
    pub terminated: bool,
    /// `t + 1 == T` without termination.
    pub truncated: bool,
}

impl StepOutcome {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }

    /// The step's share of the allocation payoff `R_d`: team reward plus every comm term.
    pub fn defender_utility(&self) -> f64 {
        self.team_reward + self.comm_rewards.iter().sum::<f64>()
    }
}

/// Running totals of an episode.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeTotals {
    pub steps: usize,
    /// `R_d = sum_t r_def(t)`, comm terms included.
    pub defender_utility: f64,
    pub captures: usize,
    pub fled: usize,
    /// Total damage (positive).
    pub damage: f64,
}

#[derive(Clone, Debug)]
pub struct World {
    game: Arc<Game>,
    seed: u64,
    episode: u64,
    t: usize,
    reset: bool,
    allocation: Allocation,
    drones: Vec<usize>,
    rangers: Vec<usize>,
    attackers: Vec<usize>,
    status: Vec<AttackerStatus>,
    drone_comm: Vec<Comm>,
    drone_detected: Vec<bool>,
    /// Visits of all defenders per cell since the episode began.
    visit_counts: Vec<u32>,
    /// Per defender (drones then rangers), per cell: visited this episode.
    visited: Vec<bool>,
    outcome: StepOutcome,
    totals: EpisodeTotals,
    active_before_signal: Vec<bool>,
}

impl World {
    pub fn new(game: Arc<Game>, seed: u64) -> World {
        let (nd, nr, na, cells) = (game.n_drones(), game.n_rangers(), game.n_attackers(), game.cells());
        World {
            seed,
            episode: 0,
            t: 0,
            reset: false,
            allocation: Allocation { drones: vec![], rangers: vec![], attackers: vec![] },
            drones: vec![0; nd],
            rangers: vec![0; nr],
            attackers: vec![0; na],
            status: vec![AttackerStatus::Active; na],
            drone_comm: vec![Comm::None; nd],
            drone_detected: vec![false; nd],
            visit_counts: vec![0; cells],
            visited: vec![false; (nd + nr) * cells],
            outcome: StepOutcome {
                comm_rewards: vec![0.0; nd],
                detected: vec![false; nd],
                signal_seen: vec![false; na],
                drone_actions: vec![DroneAction::STAY; nd],
                ranger_moves: vec![Move::Stay; nr],
                attacker_moves: vec![Move::Stay; na],
                ..StepOutcome::default()
            },
            totals: EpisodeTotals::default(),
            active_before_signal: vec![false; na],
            game,
        }
    }

    /// Starts episode `episode` from an allocation (checked against the game).
    pub fn reset(&mut self, episode: u64, allocation: &Allocation) -> Result<(), AllocationError> {
        allocation.validate(&self.game)?;
        let g = self.game.grid();
        self.episode = episode;
        self.t = 0;
        self.reset = true;
        self.allocation.clone_from(allocation);
        for (dst, src) in self.drones.iter_mut().zip(&allocation.drones) {
            *dst = g.index(*src);
        }
        for (dst, src) in self.rangers.iter_mut().zip(&allocation.rangers) {
            *dst = g.index(*src);
        }
        for (dst, src) in self.attackers.iter_mut().zip(&allocation.attackers) {
            *dst = g.index(*src);
        }
        self.status.iter_mut().for_each(|s| *s = AttackerStatus::Active);
        self.drone_comm.iter_mut().for_each(|c| *c = Comm::None);
        self.drone_detected.iter_mut().for_each(|d| *d = false);
        self.visit_counts.iter_mut().for_each(|v| *v = 0);
        self.visited.iter_mut().for_each(|v| *v = false);
        // The allocation cell is each defender's first visit.
        self.record_visits();
        self.totals = EpisodeTotals::default();
        let o = &mut self.outcome;
        o.t = 0;
        o.team_reward = 0.0;
        o.damage = 0.0;
        o.captures = 0;
        o.fled = 0;
        o.terminated = false;
        o.truncated = false;
        o.comm_rewards.iter_mut().for_each(|r| *r = 0.0);
        o.detected.iter_mut().for_each(|d| *d = false);
        o.signal_seen.iter_mut().for_each(|s| *s = false);
        Ok(())
    }

    fn record_visits(&mut self) {
        let cells = self.game.cells();
        for (k, &c) in self.drones.iter().chain(&self.rangers).enumerate() {
            self.visit_counts[c] += 1;
            self.visited[k * cells + c] = true;
        }
    }

    /// Applies one patrolling step (contract §1 "One patrolling step", in its order).
    pub fn step(&mut self, actions: JointAction<'_>) -> Result<&StepOutcome, StepError> {
        let game = Arc::clone(&self.game);
        let (nd, nr, na) = (game.n_drones(), game.n_rangers(), game.n_attackers());
        if !self.reset {
            return Err(StepError::NotReset);
        }
        if self.is_done() {
            return Err(StepError::EpisodeOver { t: self.t, horizon: game.horizon() });
        }
        for (role, got, want) in [
            ("drone", actions.drones.len(), nd),
            ("ranger", actions.rangers.len(), nr),
            ("attacker", actions.attackers.len(), na),
        ] {
            if got != want {
                return Err(StepError::ActionCount { role, got, want });
            }
        }
        let g = game.grid();
        let sc = game.scenario();
        let (seed, episode, t) = (self.seed, self.episode, self.t);
        let o = &mut self.outcome;
        o.t = t;

        // 2. Everyone moves. A fleeing attacker follows the flee path; gone attackers stay.
        for (i, a) in actions.drones.iter().enumerate() {
            self.drones[i] = g.apply(self.drones[i], a.mv);
            self.drone_comm[i] = a.comm;
            o.drone_actions[i] = *a;
        }
        for (i, &m) in actions.rangers.iter().enumerate() {
            self.rangers[i] = g.apply(self.rangers[i], m);
            o.ranger_moves[i] = m;
        }
        for j in 0..na {
            let m = match self.status[j] {
                AttackerStatus::Active => actions.attackers[j],
                AttackerStatus::Fleeing => g.flee_move(self.attackers[j]),
                AttackerStatus::Captured | AttackerStatus::Fled => Move::Stay,
            };
            self.attackers[j] = g.apply(self.attackers[j], m);
            o.attacker_moves[j] = m;
        }

        // 3. Detection: one draw per (drone, present attacker in its cell); false negatives only.
        let p_detect = 1.0 - sc.patrol.beta;
        for d in 0..nd {
            let mut hit = false;
            for j in 0..na {
                if self.status[j].is_present() && self.attackers[j] == self.drones[d] {
                    let key = drone_key(seed, episode, t, d, Purpose::Detection { attacker: j as u32 });
                    hit |= key.uniform() < p_detect;
                }
            }
            self.drone_detected[d] = hit;
            o.detected[d] = hit;
        }

        // 4. Signal: one draw per (signalling drone, active attacker in its cell). All draws
        // see the statuses from before this step's signals, so drone order does not matter.
        let p_see = 1.0 - sc.patrol.kappa;
        for j in 0..na {
            self.active_before_signal[j] = self.status[j].is_active();
            o.signal_seen[j] = false;
        }
        for d in 0..nd {
            if self.drone_comm[d] != Comm::Signal {
                continue;
            }
            for j in 0..na {
                if self.active_before_signal[j] && self.attackers[j] == self.drones[d] {
                    let key = drone_key(seed, episode, t, d, Purpose::Signal { attacker: j as u32 });
                    if key.uniform() < p_see {
                        o.signal_seen[j] = true;
                    }
                }
            }
        }
        for j in 0..na {
            if o.signal_seen[j] {
                self.status[j] = AttackerStatus::Fleeing;
            }
        }

        // 5. Capture: a present attacker sharing a cell with a ranger.
        let mut capture_reward = 0.0;
        o.captures = 0;
        for j in 0..na {
            if self.status[j].is_present() && self.rangers.contains(&self.attackers[j]) {
                self.status[j] = AttackerStatus::Captured;
                capture_reward += sc.rewards.capture;
                o.captures += 1;
            }
        }

        // 6. Damage by every active, not fleeing attacker on its cell.
        let mut damage = 0.0;
        for j in 0..na {
            if self.status[j].is_active() {
                damage += sc.rewards.attack * game.density()[self.attackers[j]];
            }
        }

        // 7. A fleeing attacker on an edge cell has fled.
        o.fled = 0;
        for j in 0..na {
            if self.status[j] == AttackerStatus::Fleeing && g.is_edge(self.attackers[j]) {
                self.status[j] = AttackerStatus::Fled;
                o.fled += 1;
            }
        }

        // 8. Comm terms per drone.
        for d in 0..nd {
            o.comm_rewards[d] = match self.drone_comm[d] {
                Comm::None => 0.0,
                _ if self.drone_detected[d] => sc.rewards.comm_hit,
                _ => sc.rewards.comm_miss,
            };
        }

        o.team_reward = capture_reward - damage;
        o.damage = damage;
        self.t += 1;
        o.terminated = self.status.iter().all(|s| !s.is_present());
        o.truncated = !o.terminated && self.t >= game.horizon();

        // Visits after the move: channels 7 and 8.
        let cells = game.cells();
        for (k, &c) in self.drones.iter().chain(&self.rangers).enumerate() {
            self.visit_counts[c] += 1;
            self.visited[k * cells + c] = true;
        }

        let tot = &mut self.totals;
        tot.steps += 1;
        tot.defender_utility += o.team_reward + o.comm_rewards.iter().sum::<f64>();
        tot.captures += o.captures;
        tot.fled += o.fled;
        tot.damage += damage;
        Ok(&self.outcome)
    }

    pub fn game(&self) -> &Arc<Game> {
        &self.game
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }
    pub fn episode(&self) -> u64 {
        self.episode
    }
    /// The next step to play (steps played so far).
    pub fn t(&self) -> usize {
        self.t
    }
    pub fn is_done(&self) -> bool {
        self.reset && (self.outcome.terminated || self.outcome.truncated)
    }
    pub fn allocation(&self) -> &Allocation {
        &self.allocation
    }
    /// Drone cells (row-major indices).
    pub fn drones(&self) -> &[usize] {
        &self.drones
    }
    pub fn rangers(&self) -> &[usize] {
        &self.rangers
    }
    pub fn attackers(&self) -> &[usize] {
        &self.attackers
    }
    pub fn status(&self) -> &[AttackerStatus] {
        &self.status
    }
    /// Each drone's comm in the last completed step (`None` at `t = 0`).
    pub fn drone_comm(&self) -> &[Comm] {
        &self.drone_comm
    }
    /// Each drone's detector output in the last completed step.
    pub fn drone_detected(&self) -> &[bool] {
        &self.drone_detected
    }
    pub fn visit_counts(&self) -> &[u32] {
        &self.visit_counts
    }
    /// Defender `k`'s visited cells (drones first, then rangers).
    pub fn visited(&self, k: usize) -> &[bool] {
        let cells = self.game.cells();
        &self.visited[k * cells..(k + 1) * cells]
    }
    pub fn last_outcome(&self) -> &StepOutcome {
        &self.outcome
    }
    pub fn totals(&self) -> &EpisodeTotals {
        &self.totals
    }

    /// The global state for centralised training: `STATE_CHANNELS x N x N` floats — density,
    /// drone counts, ranger counts, active attackers, fleeing attackers.
    pub fn write_state(&self, out: &mut [f32]) {
        let cells = self.game.cells();
        assert_eq!(out.len(), STATE_CHANNELS * cells, "state buffer size");
        out.fill(0.0);
        out[..cells].copy_from_slice(self.game.density_f32());
        for &c in &self.drones {
            out[cells + c] += 1.0;
        }
        for &c in &self.rangers {
            out[2 * cells + c] += 1.0;
        }
        for (j, &c) in self.attackers.iter().enumerate() {
            match self.status[j] {
                AttackerStatus::Active => out[3 * cells + c] += 1.0,
                AttackerStatus::Fleeing => out[4 * cells + c] += 1.0,
                _ => {}
            }
        }
    }
}

/// The keyed draw of drone `d` at step `t` for `purpose` (detection and signal observation).
fn drone_key(seed: u64, episode: u64, t: usize, d: usize, purpose: Purpose) -> RngKey {
    RngKey::new(seed, episode, t as u64, Some(AgentId::drone(d)), purpose)
}

/// Channels of `World::write_state`.
pub const STATE_CHANNELS: usize = 5;
