//! Helpers shared by the integration tests: hand-made scenarios and games.
#![allow(dead_code)]

use std::sync::Arc;

use gsg_core::{Allocation, Cell, Comm, DensityKind, DensityMap, DroneAction, Game, Move, Scenario};

/// A hand-made scenario on an `n x n` grid, starting from the `ss-10` preset.
#[derive(Clone, Debug)]
pub struct Setup {
    pub scenario: Scenario,
    /// Raw (not yet normalised) density rows.
    pub rows: Vec<Vec<f64>>,
}

impl Setup {
    pub fn new(n: usize, drones: usize, rangers: usize, attackers: usize) -> Setup {
        let mut s = Scenario::preset("ss-10").unwrap();
        s.name = "test".into();
        s.park.grid = n;
        s.park.density = DensityKind::File;
        s.park.density_file = Some("hand-made".into());
        s.agents.drones = drones;
        s.agents.rangers = rangers;
        s.agents.attackers = attackers;
        Setup { scenario: s, rows: vec![vec![1.0; n]; n] }
    }

    pub fn beta(mut self, beta: f64) -> Self {
        self.scenario.patrol.beta = beta;
        self
    }
    pub fn kappa(mut self, kappa: f64) -> Self {
        self.scenario.patrol.kappa = kappa;
        self
    }
    pub fn steps(mut self, t: usize) -> Self {
        self.scenario.patrol.steps = Some(t);
        self
    }
    pub fn density(mut self, rows: Vec<Vec<f64>>) -> Self {
        self.rows = rows;
        self
    }
    pub fn with(mut self, f: impl FnOnce(&mut Scenario)) -> Self {
        f(&mut self.scenario);
        self
    }
    pub fn game(&self) -> Arc<Game> {
        let n = self.scenario.park.grid;
        Game::new(self.scenario.clone(), DensityMap::from_rows(n, &self.rows).unwrap()).unwrap()
    }
}

pub fn c(row: usize, col: usize) -> Cell {
    Cell::new(row, col)
}

/// Row-major index of `(row, col)` on an `n x n` grid.
pub fn ix(n: usize, row: usize, col: usize) -> usize {
    row * n + col
}

pub fn alloc(drones: &[(usize, usize)], rangers: &[(usize, usize)], attackers: &[(usize, usize)]) -> Allocation {
    let cells = |v: &[(usize, usize)]| v.iter().map(|&(r, cc)| c(r, cc)).collect();
    Allocation { drones: cells(drones), rangers: cells(rangers), attackers: cells(attackers) }
}

pub fn da(mv: Move, comm: Comm) -> DroneAction {
    DroneAction { mv, comm }
}

pub const STAY: DroneAction = DroneAction::STAY;

/// An independent re-implementation of the contract's ranks: 1-based, ascending, ties share the
/// average rank, scaled `(rank - 1) / (n - 1)`; by counting, not by sorting.
pub fn spec_ranks(values: &[f64]) -> Vec<f64> {
    let n = values.len();
    values
        .iter()
        .map(|&v| {
            let below = values.iter().filter(|&&w| w < v).count();
            let equal = values.iter().filter(|&&w| w == v).count();
            // Ranks below+1 ..= below+equal; their average.
            let avg = below as f64 + (equal as f64 + 1.0) / 2.0;
            (avg - 1.0) / (n as f64 - 1.0)
        })
        .collect()
}

/// `s_av = w d + (1 - w) dr` from first principles, for an `n x n` park.
pub fn spec_s_av(n: usize, density: &[f64], defenders: &[(usize, usize)], w: f64) -> Vec<f64> {
    let dist: Vec<f64> = (0..n * n)
        .map(|i| {
            let (r, cc) = (i / n, i % n);
            defenders.iter().map(|&(dr, dc)| r.abs_diff(dr) + cc.abs_diff(dc)).min().unwrap() as f64
        })
        .collect();
    let dr = spec_ranks(&dist);
    density.iter().zip(&dr).map(|(&d, &r)| w * d + (1.0 - w) * r).collect()
}
