//! The evaluation protocol of allocation strategies (docs/allocation.md), shared by `gsg eval
//! table`, `gsg eval exploit`, `gsg eval sweep` and training's final evaluation:
//!
//! - every measurement restarts the simulator (fresh worlds, episode 0) and plays a burn-in of
//!   the defender's own deployments (seed 0, never an evaluation seed), so the attackers' score
//!   maps (contract §1: a persistent, adapting opponent) have adapted to that defender, and a result
//!   does not depend on what was measured before;
//! - co-trained utility: the defender against its own attacker policy;
//! - cross-play: every defender against every attacker policy;
//! - worst case: the defender against a best-response attacker allocation (`exploit`).

use std::sync::Arc;

use gsg_core::{Allocation, Game};

use crate::alloc::PayoffSimulator;
use crate::embed::{Side, SideCells, side_cells};
use crate::exploit::{BestResponse, BestResponseConfig, best_response_attacker};

/// Burn-in episodes per batch slot: each slot's score map (an average with rate 0.1, contract) then
/// keeps 0.9^30 = 4% of its fresh start.
pub const BURN_IN_PER_SLOT: u64 = 30;

/// One side's deployment for `(seed, episode)`.
pub type Draw<'a> = &'a dyn Fn(u64, u64) -> SideCells;

/// Uniformly random cells of `side` (the `Allocation::uniform` draw).
pub fn uniform(game: &Arc<Game>, side: Side) -> impl Fn(u64, u64) -> SideCells + use<> {
    let game = Arc::clone(game);
    move |seed, episode| side_cells(Allocation::uniform(&game, seed, episode), side)
}

/// The default burn-in of a simulator: [`BURN_IN_PER_SLOT`] episodes per slot.
pub fn default_burn_in(sim: &PayoffSimulator) -> u64 {
    BURN_IN_PER_SLOT * sim.batch() as u64
}

/// Restarts `sim` and plays `episodes` unmeasured episodes of `defender` (seed 0) against
/// `attacker`.
pub fn burn_in(sim: &mut PayoffSimulator, defender: Draw<'_>, attacker: Draw<'_>, episodes: u64) {
    sim.restart();
    let warm: Vec<(SideCells, SideCells)> = (0..episodes).map(|e| (defender(0, e), attacker(0, e))).collect();
    sim.play(&warm);
}

/// Mean defender utility per seed: after [`burn_in`], `episodes` pairs per seed, each side drawn
/// from its source with that seed.
pub fn utility_per_seed(
    sim: &mut PayoffSimulator,
    defender: Draw<'_>,
    attacker: Draw<'_>,
    seeds: &[u64],
    episodes: u64,
    burn_in_episodes: u64,
) -> Vec<f64> {
    burn_in(sim, defender, attacker, burn_in_episodes);
    seeds
        .iter()
        .map(|&seed| {
            let pairs: Vec<(SideCells, SideCells)> =
                (0..episodes).map(|e| (defender(seed, e), attacker(seed, e))).collect();
            mean(&sim.play(&pairs))
        })
        .collect()
}

pub fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len().max(1) as f64
}

/// The defender's worst case: after a burn-in against uniform attackers, the best-response
/// search of `exploit`.
pub fn worst_case(
    sim: &mut PayoffSimulator,
    defender: Draw<'_>,
    cfg: &BestResponseConfig,
    burn_in_episodes: u64,
    progress: &mut dyn FnMut(&str),
) -> BestResponse {
    let game = Arc::clone(&sim.game);
    let att = uniform(&game, Side::Attacker);
    burn_in(sim, defender, &att, burn_in_episodes);
    best_response_attacker(&game, cfg, defender, &mut |p| sim.play(p), progress)
}

/// Cross-play: `result[i][j]` is defender `i` against attacker `j`, per seed (each entry measured
/// with its own restart and burn-in).
pub fn crossplay(
    sim: &mut PayoffSimulator,
    defenders: &[Draw<'_>],
    attackers: &[Draw<'_>],
    seeds: &[u64],
    episodes: u64,
    burn_in_episodes: u64,
) -> Vec<Vec<Vec<f64>>> {
    defenders
        .iter()
        .map(|d| attackers.iter().map(|a| utility_per_seed(sim, *d, *a, seeds, episodes, burn_in_episodes)).collect())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alloc::Patrol;
    use gsg_core::{Cell, DensityMap, Scenario};

    /// A park with a known best response: one step per episode, every defender stays; the
    /// densest cell (density 1) has a ranger on it, the second (0.6) is undefended. An attacker
    /// moves once and attacks the cell it moves to: next to the undefended cell it takes 0.6;
    /// moving onto the ranger it is captured. The best response is a neighbour of the
    /// undefended cell, worth exactly -0.6 to the defender.
    fn known() -> (Arc<Game>, SideCells, Cell) {
        let mut s = Scenario::preset("ss-10").unwrap();
        s.patrol.steps = Some(1);
        let mut rows = vec![vec![0.0; 10]; 10];
        rows[2][2] = 1.0;
        let hot = Cell::new(7, 6);
        rows[hot.row][hot.col] = 0.6;
        let game = Game::new(s, DensityMap::from_rows(10, &rows).unwrap()).unwrap();
        let defenders = vec![Cell::new(0, 0), Cell::new(0, 1), Cell::new(1, 0), Cell::new(2, 2), Cell::new(1, 1)];
        (game, defenders, hot)
    }

    #[test]
    fn the_best_response_of_a_known_park() {
        let (game, defenders, hot) = known();
        let mut sim = PayoffSimulator::new(game.clone(), Patrol::Stay, 1, 8);
        let d = defenders.clone();
        let fixed = move |_: u64, _: u64| d.clone();
        let cfg = BestResponseConfig { screen_episodes: 100, ..Default::default() };
        let br = worst_case(&mut sim, &fixed, &cfg, 80, &mut |_| {});
        let c = br.attackers[0];
        assert_eq!(c.row.abs_diff(hot.row) + c.col.abs_diff(hot.col), 1, "{br:?}");
        assert!((br.value - -0.6).abs() < 1e-9, "{}", br.value);
        // The uniform attacker does far less damage.
        let u = uniform(&game, Side::Attacker);
        let mean_uniform = mean(&utility_per_seed(&mut sim, &fixed, &u, &[1, 2], 200, 80));
        assert!(mean_uniform > -0.1, "{mean_uniform}");
    }

    #[test]
    fn a_measurement_does_not_depend_on_what_came_before() {
        let g = Game::new(Scenario::preset("ss-10").unwrap(), DensityMap::random(10, 0)).unwrap();
        let d = uniform(&g, Side::Defender);
        let a = uniform(&g, Side::Attacker);
        let mut sim = PayoffSimulator::new(g.clone(), Patrol::Random, 3, 4);
        let first = utility_per_seed(&mut sim, &d, &a, &[1], 12, 8);
        sim.play(&[(d(5, 5), a(5, 5))]);
        let again = utility_per_seed(&mut sim, &d, &a, &[1], 12, 8);
        assert_eq!(first, again);
    }
}
