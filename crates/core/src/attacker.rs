//! The attacker's heuristic (paper §4.1; contract §1 "Attacker behaviour").
//!
//! `s_av = w * d + (1 - w) * dr`, with `dr` the rank of each cell's distance to the nearest
//! defender allocation cell (farther = higher). The score map persists across episodes:
//! `score = s_av` in the first, then `score += rate * (s_av - score)` at the start of each
//! episode, once the attacker has seen the defender's allocation. Each step the attacker moves
//! to the best-scored in-grid neighbour it has not attacked this episode.

use crate::agent::AgentId;
use crate::density::distance_ranks;
use crate::game::Game;
use crate::grid::Move;
use crate::rng::{Purpose, RngKey};

/// `s_av` for this episode's defender allocation (cells as row-major indices).
pub fn attractiveness(game: &Game, defender_cells: &[usize]) -> Vec<f64> {
    let g = game.grid();
    let dist: Vec<f64> =
        (0..g.cells()).map(|i| defender_cells.iter().map(|&d| g.manhattan(i, d)).min().unwrap_or(0) as f64).collect();
    let dr = distance_ranks(&dist);
    let w = game.scenario().attacker.density_weight;
    game.density().iter().zip(&dr).map(|(&d, &r)| w * d + (1.0 - w) * r).collect()
}

/// One attacker's mind: its persistent score map and what it attacked this episode.
#[derive(Clone, Debug)]
pub struct AttackerBrain {
    index: usize,
    score: Vec<f64>,
    episodes: u64,
    visited: Vec<bool>,
}

impl AttackerBrain {
    pub fn new(index: usize, cells: usize) -> Self {
        AttackerBrain { index, score: vec![0.0; cells], episodes: 0, visited: vec![false; cells] }
    }

    pub fn index(&self) -> usize {
        self.index
    }

    /// The score map (row-major).
    pub fn score(&self) -> &[f64] {
        &self.score
    }

    /// How many episodes have updated the score map.
    pub fn episodes(&self) -> u64 {
        self.episodes
    }

    /// Starts an episode: updates the score with this episode's `s_av`, forgets the cells
    /// attacked last episode, and marks the allocation cell as visited.
    pub fn begin_episode(&mut self, s_av: &[f64], rate: f64, start_cell: usize) {
        if self.episodes == 0 {
            self.score.copy_from_slice(s_av);
        } else {
            for (s, &a) in self.score.iter_mut().zip(s_av) {
                *s += rate * (a - *s);
            }
        }
        self.episodes += 1;
        self.visited.iter_mut().for_each(|v| *v = false);
        self.visited[start_cell] = true;
    }

    /// Records the attacker's cell after a move (the cell it attacks).
    pub fn observe(&mut self, cell: usize) {
        self.visited[cell] = true;
    }

    /// The heuristic's move from `cell` at step `t` of `episode` in run `seed`.
    pub fn choose(&self, game: &Game, cell: usize, seed: u64, episode: u64, t: usize) -> Move {
        let g = game.grid();
        let mut best = [Move::Stay; 4];
        let mut n_best = 0;
        let mut best_score = f64::NEG_INFINITY;
        let any_fresh = Move::FLEE_ORDER.iter().any(|&m| g.can_move(cell, m) && !self.visited[g.apply(cell, m)]);
        for m in Move::FLEE_ORDER {
            if !g.can_move(cell, m) {
                continue;
            }
            let next = g.apply(cell, m);
            if any_fresh && self.visited[next] {
                continue;
            }
            let s = self.score[next];
            if s > best_score {
                best_score = s;
                best[0] = m;
                n_best = 1;
            } else if s == best_score {
                best[n_best] = m;
                n_best += 1;
            }
        }
        match n_best {
            0 => Move::Stay,
            1 => best[0],
            k => {
                let key =
                    RngKey::new(seed, episode, t as u64, Some(AgentId::attacker(self.index)), Purpose::AttackerTie);
                best[crate::rng::below(&key, k)]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::density::DensityMap;
    use crate::grid::Cell;
    use crate::scenario::Scenario;

    fn flat_game(n: usize) -> std::sync::Arc<Game> {
        let mut s = Scenario::preset("ss-10").unwrap();
        s.park.grid = n;
        s.park.density = crate::scenario::DensityKind::File;
        s.park.density_file = Some("test".into());
        let rows = vec![vec![1.0; n]; n];
        Game::new(s, DensityMap::from_rows(n, &rows).unwrap()).unwrap()
    }

    #[test]
    fn attractiveness_prefers_cells_far_from_defenders() {
        let g = flat_game(5);
        let grid = g.grid();
        let s = attractiveness(&g, &[grid.index(Cell::new(0, 0))]);
        // Flat density: s_av = 0.5 + 0.5 * dr, highest at the far corner, lowest at the defender.
        let far = grid.index(Cell::new(4, 4));
        assert_eq!(s[far], 1.0);
        assert_eq!(s[0], 0.5);
        assert!(s[grid.index(Cell::new(2, 2))] < s[far]);
    }

    #[test]
    fn chooses_the_best_unvisited_neighbour() {
        let g = flat_game(5);
        let grid = g.grid();
        let mut a = AttackerBrain::new(0, 25);
        let mut s = vec![0.0; 25];
        s[grid.index(Cell::new(1, 2))] = 0.9; // up
        s[grid.index(Cell::new(3, 2))] = 0.5; // down
        s[grid.index(Cell::new(2, 1))] = 0.2; // left
        s[grid.index(Cell::new(2, 3))] = 0.7; // right
        let start = grid.index(Cell::new(2, 2));
        a.begin_episode(&s, 0.1, start);
        assert_eq!(a.choose(&g, start, 0, 0, 0), Move::Up);
        a.observe(grid.index(Cell::new(1, 2)));
        assert_eq!(a.choose(&g, start, 0, 0, 1), Move::Right);
        // Everything visited: the best neighbour overall.
        for c in [Cell::new(3, 2), Cell::new(2, 1), Cell::new(2, 3)] {
            a.observe(grid.index(c));
        }
        assert_eq!(a.choose(&g, start, 0, 0, 2), Move::Up);
    }

    #[test]
    fn never_walks_back_to_its_entry_and_never_stays() {
        let g = flat_game(5);
        let grid = g.grid();
        let mut a = AttackerBrain::new(0, 25);
        let mut s = vec![0.0; 25];
        let entry = grid.index(Cell::new(0, 0));
        s[entry] = 1.0;
        s[grid.index(Cell::new(0, 1))] = 0.1;
        s[grid.index(Cell::new(1, 0))] = 0.2;
        a.begin_episode(&s, 0.1, entry);
        assert_eq!(a.choose(&g, entry, 0, 0, 0), Move::Down);
        a.observe(grid.index(Cell::new(1, 0)));
        // From (1,0): up is the entry (score 1.0) but visited, so the best fresh neighbour.
        let m = a.choose(&g, grid.index(Cell::new(1, 0)), 0, 0, 1);
        assert_ne!(m, Move::Up);
        assert_ne!(m, Move::Stay);
    }

    #[test]
    fn ties_are_broken_by_the_episode_stream() {
        let g = flat_game(5);
        let mut a = AttackerBrain::new(0, 25);
        let s = vec![0.3; 25];
        let centre = g.grid().index(Cell::new(2, 2));
        a.begin_episode(&s, 0.1, centre);
        let mut seen = std::collections::HashSet::new();
        for ep in 0..64 {
            let m = a.choose(&g, centre, 9, ep, 0);
            assert_eq!(m, a.choose(&g, centre, 9, ep, 0), "same key, same choice");
            seen.insert(m);
        }
        assert_eq!(seen.len(), 4, "all four tied moves occur");
    }

    #[test]
    fn score_updates_across_episodes() {
        let mut a = AttackerBrain::new(0, 2);
        a.begin_episode(&[1.0, 0.0], 0.1, 0);
        assert_eq!(a.score(), &[1.0, 0.0]);
        a.begin_episode(&[0.0, 1.0], 0.1, 0);
        assert_eq!(a.score(), &[0.9, 0.1]);
        a.begin_episode(&[0.0, 1.0], 0.1, 0);
        assert!((a.score()[0] - 0.81).abs() < 1e-12);
        assert!((a.score()[1] - 0.19).abs() < 1e-12);
        assert_eq!(a.episodes(), 3);
    }
}
