//! A game: a validated scenario with its density map, and allocations (the first stage).

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::density::DensityMap;
use crate::grid::{Cell, Grid};
use crate::rng::{Purpose, RngKey};
use crate::scenario::{Scenario, ScenarioError};

/// A scenario made concrete: everything the patrolling stage needs, immutable and shared.
#[derive(Debug, Clone)]
pub struct Game {
    scenario: Scenario,
    grid: Grid,
    density: Vec<f64>,
    density_f32: Vec<f32>,
    horizon: usize,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum GameError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error("density map is {got}x{got}, but the scenario's park is {want}x{want}")]
    DensityShape { got: usize, want: usize },
}

impl Game {
    pub fn new(scenario: Scenario, density: DensityMap) -> Result<Arc<Game>, GameError> {
        scenario.validate()?;
        let n = scenario.park.grid;
        if density.grid() != n {
            return Err(GameError::DensityShape { got: density.grid(), want: n });
        }
        let horizon = scenario.horizon();
        let density = density.values().to_vec();
        let density_f32 = density.iter().map(|&d| d as f32).collect();
        Ok(Arc::new(Game { scenario, grid: Grid::new(n), density, density_f32, horizon }))
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }
    pub fn grid(&self) -> Grid {
        self.grid
    }
    pub fn n(&self) -> usize {
        self.grid.size()
    }
    pub fn cells(&self) -> usize {
        self.grid.cells()
    }
    /// Row-major density in `[0, 1]`.
    pub fn density(&self) -> &[f64] {
        &self.density
    }
    pub fn density_f32(&self) -> &[f32] {
        &self.density_f32
    }
    /// `T`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
    pub fn n_drones(&self) -> usize {
        self.scenario.agents.drones
    }
    /// The defenders, drones then rangers: the order of allocations, rewards and observations.
    pub fn defender_ids(&self) -> Vec<crate::AgentId> {
        (0..self.n_drones())
            .map(crate::AgentId::drone)
            .chain((0..self.n_rangers()).map(crate::AgentId::ranger))
            .collect()
    }
    pub fn attacker_ids(&self) -> Vec<crate::AgentId> {
        (0..self.n_attackers()).map(crate::AgentId::attacker).collect()
    }
    /// Every agent: the defenders, then the attackers (the graph's agent nodes in this order).
    pub fn agent_ids(&self) -> Vec<crate::AgentId> {
        let mut ids = self.defender_ids();
        ids.extend(self.attacker_ids());
        ids
    }
    pub fn n_rangers(&self) -> usize {
        self.scenario.agents.rangers
    }
    pub fn n_attackers(&self) -> usize {
        self.scenario.agents.attackers
    }
    pub fn n_defenders(&self) -> usize {
        self.n_drones() + self.n_rangers()
    }
}

/// Checks one side's cells of each kind (defender: drones then rangers) as an allocation of
/// `game`.
pub fn validate_sides(game: &Game, defender: &[Cell], attackers: &[Cell]) -> Result<(), AllocationError> {
    let nd = game.n_drones().min(defender.len());
    Allocation { drones: defender[..nd].to_vec(), rangers: defender[nd..].to_vec(), attackers: attackers.to_vec() }
        .validate(game)
}

/// A pure strategy of both sides: a cell for every drone, ranger and attacker.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Allocation {
    pub drones: Vec<Cell>,
    pub rangers: Vec<Cell>,
    pub attackers: Vec<Cell>,
}

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum AllocationError {
    #[error("allocation has {got} {role} cells, the scenario has {want} {role}s")]
    Count { role: &'static str, got: usize, want: usize },
    #[error("{role}_{index} is allocated to ({row}, {col}), outside the {n}x{n} park")]
    OffGrid { role: &'static str, index: usize, row: usize, col: usize, n: usize },
    #[error("two defenders are allocated to the same cell ({row}, {col}); defender cells must be distinct")]
    DefenderOverlap { row: usize, col: usize },
    #[error("two attackers are allocated to the same cell ({row}, {col}); attacker cells must be distinct")]
    AttackerOverlap { row: usize, col: usize },
}

impl Allocation {
    /// Checks counts, bounds and distinctness against a game.
    pub fn validate(&self, game: &Game) -> Result<(), AllocationError> {
        let n = game.n();
        for (role, cells, want) in [
            ("drone", &self.drones, game.n_drones()),
            ("ranger", &self.rangers, game.n_rangers()),
            ("attacker", &self.attackers, game.n_attackers()),
        ] {
            if cells.len() != want {
                return Err(AllocationError::Count { role, got: cells.len(), want });
            }
            for (index, c) in cells.iter().enumerate() {
                if !game.grid().contains(*c) {
                    return Err(AllocationError::OffGrid { role, index, row: c.row, col: c.col, n });
                }
            }
        }
        let mut seen = vec![false; game.cells()];
        for c in self.drones.iter().chain(&self.rangers) {
            let i = game.grid().index(*c);
            if std::mem::replace(&mut seen[i], true) {
                return Err(AllocationError::DefenderOverlap { row: c.row, col: c.col });
            }
        }
        seen.iter_mut().for_each(|s| *s = false);
        for c in &self.attackers {
            let i = game.grid().index(*c);
            if std::mem::replace(&mut seen[i], true) {
                return Err(AllocationError::AttackerOverlap { row: c.row, col: c.col });
            }
        }
        Ok(())
    }

    /// Both sides uniform at random for episode `episode` of run `seed` (the training default).
    pub fn uniform(game: &Game, seed: u64, episode: u64) -> Allocation {
        let (drones, rangers) = uniform_defender(game, seed, episode);
        Allocation { drones, rangers, attackers: uniform_attackers(game, seed, episode) }
    }
}

/// `k` distinct cells drawn uniformly (rejection: `k` is tiny next to the number of cells).
fn distinct_cells(game: &Game, key: RngKey, k: usize) -> Vec<Cell> {
    let mut s = key.stream();
    let mut chosen: Vec<usize> = Vec::with_capacity(k);
    while chosen.len() < k {
        let c = s.below(game.cells());
        if !chosen.contains(&c) {
            chosen.push(c);
        }
    }
    chosen.into_iter().map(|i| game.grid().cell(i)).collect()
}

/// A uniform defender allocation: drones then rangers on distinct cells.
pub fn uniform_defender(game: &Game, seed: u64, episode: u64) -> (Vec<Cell>, Vec<Cell>) {
    let key = RngKey::new(seed, episode, 0, None, Purpose::DefenderAllocation);
    let mut cells = distinct_cells(game, key, game.n_defenders());
    let rangers = cells.split_off(game.n_drones());
    (cells, rangers)
}

/// A uniform attacker allocation on distinct cells.
pub fn uniform_attackers(game: &Game, seed: u64, episode: u64) -> Vec<Cell> {
    let key = RngKey::new(seed, episode, 0, None, Purpose::AttackerAllocation);
    distinct_cells(game, key, game.n_attackers())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn game() -> Arc<Game> {
        let s = Scenario::preset("ms-10").unwrap();
        Game::new(s, DensityMap::random(10, 0)).unwrap()
    }

    #[test]
    fn agent_ids_are_drones_rangers_then_attackers() {
        let g = game();
        let names = |v: Vec<crate::AgentId>| v.iter().map(ToString::to_string).collect::<Vec<_>>();
        assert_eq!(names(g.defender_ids()), ["drone_0", "drone_1", "drone_2", "ranger_0", "ranger_1"]);
        assert_eq!(names(g.attacker_ids()), ["attacker_0", "attacker_1"]);
        assert_eq!(g.agent_ids().len(), 7);
        assert_eq!(g.agent_ids()[..5], g.defender_ids()[..]);
    }

    #[test]
    fn uniform_allocations_are_valid_and_seeded() {
        let g = game();
        for ep in 0..200 {
            let a = Allocation::uniform(&g, 5, ep);
            a.validate(&g).unwrap();
        }
        assert_eq!(Allocation::uniform(&g, 5, 1), Allocation::uniform(&g, 5, 1));
        assert_ne!(Allocation::uniform(&g, 5, 1), Allocation::uniform(&g, 5, 2));
    }

    #[test]
    fn bad_allocations_are_named() {
        let g = game();
        let good = Allocation::uniform(&g, 0, 0);
        let mut a = good.clone();
        a.drones.pop();
        assert!(matches!(a.validate(&g), Err(AllocationError::Count { role: "drone", .. })));
        let mut a = good.clone();
        a.rangers[1] = Cell::new(10, 0);
        assert!(matches!(a.validate(&g), Err(AllocationError::OffGrid { role: "ranger", index: 1, .. })));
        let mut a = good.clone();
        a.rangers[0] = a.drones[0];
        assert!(matches!(a.validate(&g), Err(AllocationError::DefenderOverlap { .. })));
        let mut a = good.clone();
        a.attackers[1] = a.attackers[0];
        assert!(matches!(a.validate(&g), Err(AllocationError::AttackerOverlap { .. })));
        // An attacker on a defender's cell is allowed.
        let mut a = good;
        a.attackers[0] = a.drones[0];
        a.validate(&g).unwrap();
    }

    #[test]
    fn density_shape_must_match() {
        let s = Scenario::preset("ss-15").unwrap();
        assert_eq!(Game::new(s, DensityMap::random(10, 0)).unwrap_err(), GameError::DensityShape { got: 10, want: 15 });
    }
}
