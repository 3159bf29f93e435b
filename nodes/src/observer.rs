//! A defender's team observer: what it heard from its teammates in, its observation out
//! (contract §2.3, decentralised execution). Pure: the agent node feeds it its sensor message
//! and the team states of the step; `tests` checks it against the training environment's
//! observation step for step.

use std::sync::Arc;

use gsg_core::{AgentId, CHANNELS, Comm, DroneAction, Game, Role, TeamView};

/// What one teammate's team state of a step says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Heard {
    /// Cell index (row-major).
    pub pos: usize,
    /// Its detector (drones; false for a ranger).
    pub detected: bool,
    /// Its comm of the previous step (drones; `Comm::None` for a ranger).
    pub comm: Comm,
}

/// A teammate's part of a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Teammate {
    Heard(Heard),
    /// No team state in time: it stays where it was last seen, with no detection and no comm.
    Silent,
    /// A team state that could not be used (off the grid): what was known stays as it was.
    Ignored,
}

#[derive(Clone, Copy, Debug)]
struct Known {
    pos: usize,
    detected: bool,
    comm: Comm,
}

/// The team slot of defender `a` in `game` (drones `0..nd`, then rangers), if it is one.
pub fn team_slot(game: &Game, a: AgentId) -> Option<usize> {
    match a.role {
        Role::Drone if a.index < game.n_drones() => Some(a.index),
        Role::Ranger if a.index < game.n_rangers() => Some(game.n_drones() + a.index),
        _ => None,
    }
}

/// One defender's running view of its team across the steps of an episode.
pub struct TeamObserver {
    game: Arc<Game>,
    id: AgentId,
    /// This defender's slot: drones `0..nd`, then rangers.
    me: usize,
    episode: Option<u64>,
    visit_counts: Vec<u32>,
    own_visited: Vec<bool>,
    known: Vec<Option<Known>>,
    my_comm: Comm,
    obs: Vec<f32>,
}

impl TeamObserver {
    /// The observer of defender `id` (a drone or ranger of `game`).
    pub fn new(game: Arc<Game>, id: AgentId) -> TeamObserver {
        let cells = game.cells();
        let me = team_slot(&game, id).unwrap_or(0);
        TeamObserver {
            visit_counts: vec![0; cells],
            own_visited: vec![false; cells],
            known: vec![None; game.n_defenders()],
            my_comm: Comm::None,
            obs: vec![0.0; CHANNELS * cells],
            episode: None,
            game,
            id,
            me,
        }
    }

    /// This defender's slot (drones first).
    pub fn slot(&self) -> usize {
        self.me
    }

    pub fn episode(&self) -> Option<u64> {
        self.episode
    }

    /// Starts episode `episode`: visits, teammates and comm forgotten.
    pub fn begin(&mut self, episode: u64) {
        self.episode = Some(episode);
        self.visit_counts.fill(0);
        self.own_visited.fill(false);
        self.known.fill(None);
        self.my_comm = Comm::None;
    }

    /// The comm this defender sends in its team state (its last action's; none for a ranger).
    pub fn my_comm(&self) -> Comm {
        self.my_comm
    }

    /// The observation of a step: this defender at `pos` (its detector `detected`), teammate `k`
    /// as `team[k]` (this defender's own entry is ignored). Returns the observation and the
    /// teammates that were silent.
    pub fn observe(&mut self, pos: usize, detected: bool, team: &[Teammate]) -> (&[f32], Vec<usize>) {
        let nd = self.game.n_drones();
        let nt = self.known.len();
        let mut silent = Vec::new();
        for k in 0..nt {
            if k == self.me {
                self.known[k] = Some(Known { pos, detected, comm: self.my_comm });
                continue;
            }
            match team.get(k).copied().unwrap_or(Teammate::Silent) {
                Teammate::Heard(h) => {
                    let drone = k < nd;
                    self.known[k] = Some(Known {
                        pos: h.pos,
                        detected: drone && h.detected,
                        comm: if drone { h.comm } else { Comm::None },
                    });
                }
                Teammate::Silent => {
                    silent.push(k);
                    if let Some(kn) = self.known[k].as_mut() {
                        kn.detected = false;
                        kn.comm = Comm::None;
                    }
                }
                Teammate::Ignored => {}
            }
        }
        // A teammate never heard of this episode is put on our own cell, then taken out of
        // channels 2 and 3 again.
        let mut positions = vec![pos; nt];
        let mut det = vec![false; nd];
        let mut comm = vec![Comm::None; nd];
        let mut unknown = Vec::new();
        for (k, kn) in self.known.iter().enumerate() {
            match kn {
                Some(kn) => {
                    positions[k] = kn.pos;
                    self.visit_counts[kn.pos] += 1;
                    if k < nd {
                        det[k] = kn.detected;
                        comm[k] = kn.comm;
                    }
                }
                None => unknown.push(k),
            }
        }
        self.own_visited[pos] = true;
        let cells = self.game.cells();
        let view = TeamView {
            cells,
            horizon: self.game.horizon(),
            drones: &positions[..nd],
            rangers: &positions[nd..],
            drone_detected: &det,
            drone_comm: &comm,
            visit_counts: &self.visit_counts,
        };
        gsg_core::write_observation(&view, self.id, &self.own_visited, self.game.density_f32(), &mut self.obs);
        for k in unknown {
            let ch = if k < nd { 2 } else { 3 };
            self.obs[ch * cells + pos] -= 1.0;
        }
        (&self.obs, silent)
    }

    /// Records the action this defender took (a drone's comm goes into its next team state).
    pub fn acted(&mut self, action: usize) {
        if self.id.role == Role::Drone {
            self.my_comm = DroneAction::from_index(action).unwrap_or(DroneAction::STAY).comm;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gsg_core::{Env, PolicyContext, RandomPatrol};
    use proptest::prelude::*;

    /// Plays an episode of `Env` with the random patrol; every defender's observer hears each
    /// teammate's team state (position, detector, last comm) unless `silent(t, k)`, and its
    /// observation is compared with the environment's where everyone was heard.
    fn play(scenario: &str, seed: u64, episode: u64, silent: impl Fn(usize, usize) -> bool) -> (usize, usize) {
        let l = gsg_scenario::load(scenario).unwrap();
        let game = l.game;
        let (nd, nr) = (game.n_drones(), game.n_rangers());
        let ids = game.defender_ids();
        let mut env = Env::new(Arc::clone(&game), seed);
        env.reset(episode);
        let mut obs: Vec<TeamObserver> = ids.iter().map(|&id| TeamObserver::new(Arc::clone(&game), id)).collect();
        obs.iter_mut().for_each(|o| o.begin(episode));
        let (mut compared, mut patched) = (0, 0);
        let mut any_silent_yet = false;
        for t in 0.. {
            let w = env.world();
            let pos: Vec<usize> = w.drones().iter().chain(w.rangers()).copied().collect();
            let det: Vec<bool> = (0..nd + nr).map(|k| k < nd && w.drone_detected()[k]).collect();
            let comms: Vec<Comm> = obs.iter().map(TeamObserver::my_comm).collect();
            let step_silent: Vec<bool> = (0..nd + nr).map(|k| silent(t, k)).collect();
            any_silent_yet |= step_silent.iter().any(|&s| s);
            for (k, o) in obs.iter_mut().enumerate() {
                let team: Vec<Teammate> = (0..nd + nr)
                    .map(|j| {
                        if step_silent[j] {
                            Teammate::Silent
                        } else {
                            Teammate::Heard(Heard { pos: pos[j], detected: det[j], comm: comms[j] })
                        }
                    })
                    .collect();
                let (mine, silent_k) = o.observe(pos[k], det[k], &team);
                assert_eq!(silent_k, (0..nd + nr).filter(|&j| j != k && step_silent[j]).collect::<Vec<_>>());
                if !any_silent_yet {
                    assert_eq!(
                        mine,
                        env.observation(ids[k]).unwrap(),
                        "{scenario} seed {seed} ep {episode} t {t}: {}",
                        ids[k]
                    );
                    compared += 1;
                } else {
                    patched += 1;
                }
            }
            let ctx = PolicyContext { seed, episode, t };
            let drones: Vec<DroneAction> = (0..nd).map(|i| RandomPatrol::drone_action(&ctx, i)).collect();
            let rangers: Vec<gsg_core::Move> = (0..nr).map(|i| RandomPatrol::ranger_move(&ctx, i)).collect();
            for (k, o) in obs.iter_mut().enumerate() {
                o.acted(if k < nd { drones[k].index() } else { rangers[k - nd].index() });
            }
            let r = env.step(&drones, &rangers).unwrap();
            if r.terminated || r.truncated {
                break;
            }
        }
        (compared, patched)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// Decentralised execution equals training: with every team state heard, each defender's
        /// observation is the environment's, step for step.
        #[test]
        fn a_heard_team_gives_the_training_observation(
            scenario in prop::sample::select(vec!["ss-10", "ms-10", "mr-10", "ss-15"]),
            seed in 0u64..1000,
            episode in 0u64..50,
        ) {
            let (compared, _) = play(scenario, seed, episode, |_, _| false);
            prop_assert!(compared > 0);
        }
    }

    #[test]
    fn a_silent_teammate_stays_where_it_was_seen_without_detection_or_comm() {
        let game = gsg_scenario::load("ms-10").unwrap().game;
        let mut o = TeamObserver::new(Arc::clone(&game), AgentId::drone(0));
        o.begin(0);
        let cells = game.cells();
        let heard = |pos, detected, comm| Teammate::Heard(Heard { pos, detected, comm });
        let team = [
            Teammate::Silent,
            heard(5, true, Comm::Signal),
            heard(7, false, Comm::None),
            heard(9, false, Comm::None),
            heard(11, false, Comm::None),
        ];
        let (first, silent) = o.observe(0, false, &team);
        assert!(silent.is_empty());
        let first = first.to_vec();
        // Drone 1 falls silent: its position stays, its detection and comm are gone.
        let team2 = [
            Teammate::Silent,
            Teammate::Silent,
            heard(7, false, Comm::None),
            heard(9, false, Comm::None),
            heard(11, false, Comm::None),
        ];
        let (second, silent) = o.observe(1, false, &team2);
        assert_eq!(silent, [1]);
        let mut fresh = TeamObserver::new(Arc::clone(&game), AgentId::drone(0));
        fresh.begin(0);
        let as_heard = [
            Teammate::Silent,
            heard(5, false, Comm::None),
            heard(7, false, Comm::None),
            heard(9, false, Comm::None),
            heard(11, false, Comm::None),
        ];
        fresh.observe(0, false, &team);
        let (want, _) = fresh.observe(1, false, &as_heard);
        assert_eq!(second, want, "silent = last seen, no detection, no comm");
        assert_ne!(first, second);
        // An unusable state keeps what was known, detection included.
        let mut keep = TeamObserver::new(Arc::clone(&game), AgentId::drone(0));
        keep.begin(0);
        keep.observe(0, false, &team);
        let ignored = [
            Teammate::Silent,
            Teammate::Ignored,
            heard(7, false, Comm::None),
            heard(9, false, Comm::None),
            heard(11, false, Comm::None),
        ];
        let (kept, silent) = keep.observe(1, false, &ignored);
        assert!(silent.is_empty());
        let mut again = TeamObserver::new(Arc::clone(&game), AgentId::drone(0));
        again.begin(0);
        again.observe(0, false, &team);
        let (want, _) = again.observe(1, false, &team);
        assert_eq!(kept, want);
        // A teammate never heard this episode is not in the team channels.
        let mut alone = TeamObserver::new(Arc::clone(&game), AgentId::ranger(1));
        alone.begin(3);
        let (obs, silent) = alone.observe(42, false, &[Teammate::Silent; 5]);
        assert_eq!(silent, [0, 1, 2, 3]);
        for ch in 2..4 {
            assert!(obs[ch * cells..(ch + 1) * cells].iter().all(|&v| v == 0.0), "channel {ch}");
        }
    }
}
