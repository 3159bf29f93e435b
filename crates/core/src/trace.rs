//! Episode traces (contract §4): one JSON Lines record per episode start, per step, per summary.
//! Every way of running episodes writes the same records, with actions as the world applied
//! them, so two runs of one seed compare line by line. This module builds the records; writing
//! them is the caller's business (the core does no I/O).

use std::fmt;
use std::marker::PhantomData;

use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::agent::AgentId;
use crate::world::{AttackerStatus, World};

/// A JSON object whose keys keep their order (agents: drones, rangers, attackers).
#[derive(Clone, Debug, PartialEq)]
pub struct AgentMap<V>(pub Vec<(String, V)>);

impl<V> AgentMap<V> {
    pub fn get(&self, key: &str) -> Option<&V> {
        self.0.iter().find(|(k, _)| k == key).map(|(_, v)| v)
    }
}

impl<V: Serialize> Serialize for AgentMap<V> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

impl<'de, V: Deserialize<'de>> Deserialize<'de> for AgentMap<V> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V_<V>(PhantomData<V>);
        impl<'de, V: Deserialize<'de>> Visitor<'de> for V_<V> {
            type Value = AgentMap<V>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a map keyed by agent id")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut a: A) -> Result<Self::Value, A::Error> {
                let mut v = Vec::new();
                while let Some((k, x)) = a.next_entry()? {
                    v.push((k, x));
                }
                Ok(AgentMap(v))
            }
        }
        d.deserialize_map(V_(PhantomData))
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TraceScenario {
    pub grid: usize,
    pub n_drones: usize,
    pub n_rangers: usize,
    pub n_attackers: usize,
    #[serde(rename = "T")]
    pub horizon: usize,
    pub beta: f64,
    pub kappa: f64,
    pub r_capture: f64,
    pub r_attack: f64,
    pub r_comm_hit: f64,
    pub r_comm_miss: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    pub episode: u64,
    pub scenario: TraceScenario,
    pub density: Vec<Vec<f64>>,
    pub allocation: AgentMap<[usize; 2]>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    pub episode: u64,
    pub t: usize,
    pub actions: AgentMap<usize>,
    pub positions: AgentMap<[usize; 2]>,
    pub detected: AgentMap<bool>,
    pub signal_seen: AgentMap<bool>,
    pub status: AgentMap<AttackerStatus>,
    pub rewards: AgentMap<f64>,
    pub done: bool,
    /// Agents whose action did not arrive in time this step (they stayed, no comm): only a DDS
    /// run in degraded conditions has any, and the field is left out when empty, so a clean
    /// run's trace equals the in-process one.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub missing: Vec<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SummaryRecord {
    pub episode: u64,
    pub steps: usize,
    pub defender_utility: f64,
    pub captures: usize,
    pub fled: usize,
}

/// One line of a trace.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum TraceLine {
    Episode(EpisodeRecord),
    Step(StepRecord),
    Summary(SummaryRecord),
}

fn rc(world: &World, i: usize) -> [usize; 2] {
    let c = world.game().grid().cell(i);
    [c.row, c.col]
}

fn names(role: fn(usize) -> AgentId, n: usize) -> impl Iterator<Item = String> {
    (0..n).map(move |i| role(i).to_string())
}

/// The record of an episode's start (call right after `reset`).
pub fn episode_record(world: &World) -> TraceLine {
    let g = world.game();
    let s = g.scenario();
    let cells = |v: &[usize], role: fn(usize) -> AgentId| -> Vec<(String, [usize; 2])> {
        v.iter().enumerate().map(|(i, &c)| (role(i).to_string(), rc(world, c))).collect()
    };
    let mut allocation = cells(world.drones(), AgentId::drone);
    allocation.extend(cells(world.rangers(), AgentId::ranger));
    allocation.extend(cells(world.attackers(), AgentId::attacker));
    TraceLine::Episode(EpisodeRecord {
        episode: world.episode(),
        scenario: TraceScenario {
            grid: g.n(),
            n_drones: g.n_drones(),
            n_rangers: g.n_rangers(),
            n_attackers: g.n_attackers(),
            horizon: g.horizon(),
            beta: s.patrol.beta,
            kappa: s.patrol.kappa,
            r_capture: s.rewards.capture,
            r_attack: s.rewards.attack,
            r_comm_hit: s.rewards.comm_hit,
            r_comm_miss: s.rewards.comm_miss,
        },
        density: g.density().chunks(g.n()).map(<[f64]>::to_vec).collect(),
        allocation: AgentMap(allocation),
    })
}

/// The record of the step just applied (call right after `World::step`).
pub fn step_record(world: &World) -> TraceLine {
    let g = world.game();
    let o = world.last_outcome();
    let (nd, nr, na) = (g.n_drones(), g.n_rangers(), g.n_attackers());
    let mut actions: Vec<(String, usize)> =
        names(AgentId::drone, nd).zip(o.drone_actions.iter().map(|a| a.index())).collect();
    actions.extend(names(AgentId::ranger, nr).zip(o.ranger_moves.iter().map(|m| m.index())));
    actions.extend(names(AgentId::attacker, na).zip(o.attacker_moves.iter().map(|m| m.index())));
    let mut positions: Vec<(String, [usize; 2])> =
        names(AgentId::drone, nd).zip(world.drones().iter().map(|&c| rc(world, c))).collect();
    positions.extend(names(AgentId::ranger, nr).zip(world.rangers().iter().map(|&c| rc(world, c))));
    positions.extend(names(AgentId::attacker, na).zip(world.attackers().iter().map(|&c| rc(world, c))));
    let mut rewards = vec![("team".to_string(), o.team_reward)];
    rewards.extend(names(AgentId::drone, nd).zip(o.comm_rewards.iter().map(|c| o.team_reward + c)));
    rewards.extend(names(AgentId::ranger, nr).map(|n| (n, o.team_reward)));
    TraceLine::Step(StepRecord {
        episode: world.episode(),
        t: o.t,
        actions: AgentMap(actions),
        positions: AgentMap(positions),
        detected: AgentMap(names(AgentId::drone, nd).zip(o.detected.iter().copied()).collect()),
        signal_seen: AgentMap(names(AgentId::attacker, na).zip(o.signal_seen.iter().copied()).collect()),
        status: AgentMap(names(AgentId::attacker, na).zip(world.status().iter().copied()).collect()),
        rewards: AgentMap(rewards),
        done: o.done(),
        missing: Vec::new(),
    })
}

/// The record of an episode's end.
pub fn summary_record(world: &World) -> TraceLine {
    let t = world.totals();
    TraceLine::Summary(SummaryRecord {
        episode: world.episode(),
        steps: t.steps,
        defender_utility: t.defender_utility,
        captures: t.captures,
        fled: t.fled,
    })
}
