//! Agents, their ids in the game's own words, and their actions (contract §1 "Agents").

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::grid::Move;

/// The three roles of the game.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    Drone,
    Ranger,
    Attacker,
}

impl Role {
    pub const fn name(self) -> &'static str {
        match self {
            Role::Drone => "drone",
            Role::Ranger => "ranger",
            Role::Attacker => "attacker",
        }
    }

    /// Number of actions of the role (drones: 5 moves x 3 comms).
    pub const fn n_actions(self) -> usize {
        match self {
            Role::Drone => DroneAction::COUNT,
            Role::Ranger | Role::Attacker => Move::COUNT,
        }
    }

    /// The action index of "stay, no comm": what an agent that did not act in time gets, and
    /// the fallback for an index a network or a peer got wrong.
    pub const fn stay_action(self) -> usize {
        match self {
            Role::Drone => DroneAction::STAY.index(),
            Role::Ranger | Role::Attacker => Move::Stay.index(),
        }
    }
}

/// An agent id: `drone_0`, `ranger_1`, `attacker_0`...
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct AgentId {
    pub role: Role,
    pub index: usize,
}

impl AgentId {
    pub const fn drone(index: usize) -> Self {
        AgentId { role: Role::Drone, index }
    }
    pub const fn ranger(index: usize) -> Self {
        AgentId { role: Role::Ranger, index }
    }
    pub const fn attacker(index: usize) -> Self {
        AgentId { role: Role::Attacker, index }
    }

    /// The stable number hashed into random keys.
    pub const fn code(self) -> u64 {
        let role = match self.role {
            Role::Drone => 1u64,
            Role::Ranger => 2,
            Role::Attacker => 3,
        };
        (role << 32) | self.index as u64
    }

    /// Parses `drone_0`-style ids.
    pub fn parse(s: &str) -> Option<AgentId> {
        let (role, idx) = s.rsplit_once('_')?;
        let index: usize = idx.parse().ok()?;
        if idx.len() > 1 && idx.starts_with('0') {
            return None;
        }
        let role = match role {
            "drone" => Role::Drone,
            "ranger" => Role::Ranger,
            "attacker" => Role::Attacker,
            _ => return None,
        };
        Some(AgentId { role, index })
    }
}

impl fmt::Display for AgentId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}_{}", self.role.name(), self.index)
    }
}

/// A drone's communication this step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Comm {
    /// Signal the attacker in the drone's cell (it may flee).
    Signal = 0,
    /// Notify the rangers (seen by teammates only).
    Notify = 1,
    /// No communication.
    None = 2,
}

impl Comm {
    pub const ALL: [Comm; 3] = [Comm::Signal, Comm::Notify, Comm::None];
}

/// A drone's action: index `move * 3 + comm` (15 in all).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct DroneAction {
    pub mv: Move,
    pub comm: Comm,
}

impl DroneAction {
    pub const COUNT: usize = 15;
    pub const STAY: DroneAction = DroneAction { mv: Move::Stay, comm: Comm::None };

    pub fn from_index(i: usize) -> Option<DroneAction> {
        if i >= Self::COUNT {
            return None;
        }
        Some(DroneAction { mv: Move::ALL[i / 3], comm: Comm::ALL[i % 3] })
    }

    pub const fn index(self) -> usize {
        self.mv as usize * 3 + self.comm as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drone_action_index_round_trips() {
        for i in 0..15 {
            assert_eq!(DroneAction::from_index(i).unwrap().index(), i);
        }
        assert_eq!(DroneAction::from_index(15), None);
        let a = DroneAction::from_index(3 * 3 + 1).unwrap();
        assert_eq!((a.mv, a.comm), (Move::Right, Comm::Notify));
        assert_eq!(DroneAction::STAY.index(), 14);
        assert_eq!(Role::Drone.stay_action(), 14);
        assert_eq!(DroneAction::from_index(Role::Drone.stay_action()), Some(DroneAction::STAY));
        for r in [Role::Ranger, Role::Attacker] {
            assert_eq!(Move::from_index(r.stay_action()), Some(Move::Stay));
        }
    }

    #[test]
    fn agent_ids_print_and_parse() {
        for id in [AgentId::drone(0), AgentId::ranger(12), AgentId::attacker(1)] {
            assert_eq!(AgentId::parse(&id.to_string()), Some(id));
        }
        assert_eq!(AgentId::parse("drone_01"), None);
        assert_eq!(AgentId::parse("poacher_0"), None);
        assert_eq!(AgentId::parse("drone_"), None);
    }
}
