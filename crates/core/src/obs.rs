//! The 9-channel observation of a drone or ranger (contract §1 "Observation").
//!
//! Channels, each `N x N`:
//! 0 own position · 1 own detector output (at own cell; drones only) · 2 other drones (counts)
//! · 3 other rangers (counts) · 4 drone detector outputs (self included) · 5 notifying drones
//! · 6 signalling drones · 7 density of the cells this agent visited · 8 all defenders' visit
//! counts divided by `T`.
//!
//! One builder serves everyone: `TeamView` is what a defender knows (its team's positions,
//! detections and comms, and the visit counts built from them). The world fills it from its
//! state; a distributed agent fills it from its teammates' messages. `ObservationWriter` keeps a
//! buffer up to date step by step (only the few cells that change), and is tested to equal the
//! full build.

use crate::agent::{AgentId, Comm, Role};

pub const CHANNELS: usize = 9;

/// What the defender team knows after the last completed step. Cells are row-major indices.
#[derive(Clone, Copy, Debug)]
pub struct TeamView<'a> {
    pub cells: usize,
    /// `T`: channel 8 divides by it.
    pub horizon: usize,
    pub drones: &'a [usize],
    pub rangers: &'a [usize],
    pub drone_detected: &'a [bool],
    pub drone_comm: &'a [Comm],
    pub visit_counts: &'a [u32],
}

impl<'a> TeamView<'a> {
    pub fn of_world(world: &'a crate::world::World) -> TeamView<'a> {
        TeamView {
            cells: world.game().cells(),
            horizon: world.game().horizon(),
            drones: world.drones(),
            rangers: world.rangers(),
            drone_detected: world.drone_detected(),
            drone_comm: world.drone_comm(),
            visit_counts: world.visit_counts(),
        }
    }

    fn position(&self, me: AgentId) -> usize {
        match me.role {
            Role::Drone => self.drones[me.index],
            _ => self.rangers[me.index],
        }
    }
}

/// The sparse channels 0-6, written into a zeroed (at these cells) block.
fn write_sparse(view: &TeamView<'_>, me: AgentId, out: &mut [f32]) {
    let n2 = view.cells;
    let pos = view.position(me);
    out[pos] = 1.0;
    if me.role == Role::Drone && view.drone_detected[me.index] {
        out[n2 + pos] = 1.0;
    }
    for (i, &c) in view.drones.iter().enumerate() {
        if !(me.role == Role::Drone && me.index == i) {
            out[2 * n2 + c] += 1.0;
        }
        if view.drone_detected[i] {
            out[4 * n2 + c] = 1.0;
        }
        match view.drone_comm[i] {
            Comm::Notify => out[5 * n2 + c] = 1.0,
            Comm::Signal => out[6 * n2 + c] = 1.0,
            Comm::None => {}
        }
    }
    for (i, &c) in view.rangers.iter().enumerate() {
        if !(me.role == Role::Ranger && me.index == i) {
            out[3 * n2 + c] += 1.0;
        }
    }
}

#[inline]
fn visit_value(count: u32, horizon: usize) -> f32 {
    count as f32 / horizon as f32
}

/// Builds agent `me`'s observation from scratch into `out` (`CHANNELS * cells` floats).
/// `own_visited[c]`: `me` has visited cell `c` this episode; `density` is row-major.
pub fn write_observation(view: &TeamView<'_>, me: AgentId, own_visited: &[bool], density: &[f32], out: &mut [f32]) {
    let n2 = view.cells;
    assert_eq!(out.len(), CHANNELS * n2, "observation buffer size");
    out.fill(0.0);
    write_sparse(view, me, out);
    for c in 0..n2 {
        if own_visited[c] {
            out[7 * n2 + c] = density[c];
        }
        if view.visit_counts[c] > 0 {
            out[8 * n2 + c] = visit_value(view.visit_counts[c], view.horizon);
        }
    }
}

/// Keeps the observations of a team in two buffers (drones `[n_d, 9, N, N]`, rangers
/// `[n_r, 9, N, N]`) up to date, touching only the cells that change each step.
#[derive(Clone, Debug, Default)]
pub struct ObservationWriter {
    /// Defender cells (drones then rangers) at the last write: where channels 0-6 are non-zero.
    last: Vec<usize>,
    valid: bool,
}

impl ObservationWriter {
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets the buffers' content: the next write is a full build (after a reset).
    pub fn invalidate(&mut self) {
        self.valid = false;
    }

    /// Writes every defender's observation. `visited(k)` gives defender `k`'s visited cells
    /// (drones first). Incremental unless invalidated since the last write.
    pub fn write<'v>(
        &mut self,
        view: &TeamView<'_>,
        visited: impl Fn(usize) -> &'v [bool],
        density: &[f32],
        drone_out: &mut [f32],
        ranger_out: &mut [f32],
    ) {
        let n2 = view.cells;
        let block = CHANNELS * n2;
        let nd = view.drones.len();
        assert_eq!(drone_out.len(), nd * block, "drone observation buffer size");
        assert_eq!(ranger_out.len(), view.rangers.len() * block, "ranger observation buffer size");
        let agents = (0..nd).map(AgentId::drone).chain((0..view.rangers.len()).map(AgentId::ranger));
        for (k, me) in agents.enumerate() {
            let out = if k < nd {
                &mut drone_out[k * block..(k + 1) * block]
            } else {
                &mut ranger_out[(k - nd) * block..(k - nd + 1) * block]
            };
            if !self.valid {
                write_observation(view, me, visited(k), density, out);
                continue;
            }
            for &c in &self.last {
                for ch in 0..7 {
                    out[ch * n2 + c] = 0.0;
                }
            }
            write_sparse(view, me, out);
            // Visited density and visit counts only change where defenders stand now.
            let pos = view.position(me);
            out[7 * n2 + pos] = density[pos];
            for &c in view.drones.iter().chain(view.rangers) {
                out[8 * n2 + c] = visit_value(view.visit_counts[c], view.horizon);
            }
        }
        self.last.clear();
        self.last.extend(view.drones.iter().chain(view.rangers));
        self.valid = true;
    }
}
