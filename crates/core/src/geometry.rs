//! Allocation geometry (the paper's Section 6 on the first stage): where deployments put the
//! attacker relative to the animals and the defenders, and how the defenders group. Measured on
//! allocations alone (no patrol), so every allocation algorithm is compared on the same footing.
//!
//! Distances are Manhattan (a ranger covers that many cells in as many steps), as in
//! [`crate::behaviour`]. A deployment's *coverage* is the density-weighted mean distance from a
//! cell to its nearest defender: lower means the animals are closer to help.

use serde::Serialize;

use crate::behaviour::erfc;
use crate::game::{Allocation, Game};
use crate::rollout::MeanSd;

/// The per-allocation figures, in [`Geometry::METRICS`] order.
const N_METRICS: usize = 8;

/// Figures of many allocations of one game.
#[derive(Clone, Debug)]
pub struct Geometry {
    /// Per metric, one value per allocation (NaN where undefined, e.g. one ranger's spread).
    values: [Vec<f64>; N_METRICS],
    defender_deployments: std::collections::HashSet<Vec<usize>>,
    attacker_deployments: std::collections::HashSet<Vec<usize>>,
    /// Per cell, how many allocations start a defender (drone or ranger) there, and an attacker.
    defender_starts: Vec<u64>,
    attacker_starts: Vec<u64>,
    /// Each cell's density percentile: the share of cells with lower density, ties half.
    rank: Vec<f64>,
}

impl Geometry {
    /// Names of the figures (CSV columns).
    pub const METRICS: [&'static str; N_METRICS] = [
        "attacker_density",
        "attacker_density_rank",
        "attacker_to_defender",
        "attacker_to_ranger",
        "coverage",
        "within_drones",
        "within_rangers",
        "drone_to_ranger",
    ];

    pub fn new(game: &Game) -> Geometry {
        let d = game.density();
        let n = d.len().max(1) as f64;
        let rank = d
            .iter()
            .map(|&x| {
                let below = d.iter().filter(|&&y| y < x).count() as f64;
                let ties = d.iter().filter(|&&y| y == x).count() as f64 - 1.0;
                (below + 0.5 * ties) / (n - 1.0).max(1.0)
            })
            .collect();
        Geometry {
            values: Default::default(),
            defender_deployments: Default::default(),
            attacker_deployments: Default::default(),
            defender_starts: vec![0; d.len()],
            attacker_starts: vec![0; d.len()],
            rank,
        }
    }

    /// Adds one allocation (valid for `game`).
    pub fn add(&mut self, game: &Game, a: &Allocation) {
        let g = game.grid();
        let idx = |c: &crate::Cell| g.index(*c);
        let (drones, rangers, attackers): (Vec<usize>, Vec<usize>, Vec<usize>) = (
            a.drones.iter().map(idx).collect(),
            a.rangers.iter().map(idx).collect(),
            a.attackers.iter().map(idx).collect(),
        );
        let defenders: Vec<usize> = drones.iter().chain(&rangers).copied().collect();
        let nearest = |i: usize, to: &[usize]| to.iter().map(|&d| g.manhattan(i, d)).min().map(|x| x as f64);
        let mean = |xs: &[f64]| if xs.is_empty() { f64::NAN } else { xs.iter().sum::<f64>() / xs.len() as f64 };
        let density = game.density();
        let att_density: Vec<f64> = attackers.iter().map(|&i| density[i]).collect();
        let att_rank: Vec<f64> = attackers.iter().map(|&i| self.rank[i]).collect();
        let to_def: Vec<f64> = attackers.iter().filter_map(|&i| nearest(i, &defenders)).collect();
        let to_ranger: Vec<f64> = attackers.iter().filter_map(|&i| nearest(i, &rangers)).collect();
        let total: f64 = density.iter().sum();
        let coverage = if total > 0.0 && !defenders.is_empty() {
            (0..g.cells()).map(|i| density[i] * nearest(i, &defenders).unwrap_or(0.0)).sum::<f64>() / total
        } else {
            f64::NAN
        };
        let pairs = |xs: &[usize]| -> Vec<f64> {
            let mut v = Vec::new();
            for i in 0..xs.len() {
                for j in i + 1..xs.len() {
                    v.push(g.manhattan(xs[i], xs[j]) as f64);
                }
            }
            v
        };
        let across: Vec<f64> =
            drones.iter().flat_map(|&d| rangers.iter().map(move |&r| g.manhattan(d, r) as f64)).collect();
        let row = [
            mean(&att_density),
            mean(&att_rank),
            mean(&to_def),
            mean(&to_ranger),
            coverage,
            mean(&pairs(&drones)),
            mean(&pairs(&rangers)),
            mean(&across),
        ];
        for (v, x) in self.values.iter_mut().zip(row) {
            v.push(x);
        }
        for &i in &defenders {
            self.defender_starts[i] += 1;
        }
        for &i in &attackers {
            self.attacker_starts[i] += 1;
        }
        self.defender_deployments.insert(defenders);
        self.attacker_deployments.insert(attackers);
    }

    pub fn len(&self) -> usize {
        self.values[0].len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The values of one metric ([`Geometry::METRICS`]), NaN left out.
    pub fn metric(&self, name: &str) -> Vec<f64> {
        Geometry::METRICS
            .iter()
            .position(|m| *m == name)
            .map(|k| self.values[k].iter().copied().filter(|x| x.is_finite()).collect())
            .unwrap_or_default()
    }

    /// Mean and sd of every metric, in [`Geometry::METRICS`] order.
    pub fn summary(&self) -> Vec<(&'static str, MeanSd)> {
        Geometry::METRICS.iter().map(|&m| (m, MeanSd::of(&self.metric(m)))).collect()
    }

    /// Per cell (row-major), the allocations that start a defender there, and an attacker.
    pub fn starts(&self) -> (&[u64], &[u64]) {
        (&self.defender_starts, &self.attacker_starts)
    }

    /// Distinct defender and attacker deployments among the allocations.
    pub fn distinct(&self) -> (usize, usize) {
        (self.defender_deployments.len(), self.attacker_deployments.len())
    }
}

/// One-sided Welch z-test of `mean(a) < mean(b)` (large samples).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MeanTest {
    pub a: MeanSd,
    pub b: MeanSd,
    pub n_a: usize,
    pub n_b: usize,
    pub z: f64,
    /// One-sided p-value; NaN when a sample has fewer than 2 values or no spread.
    pub p_value: f64,
}

impl MeanTest {
    pub fn less(a: &[f64], b: &[f64]) -> MeanTest {
        let (ma, mb) = (MeanSd::of(a), MeanSd::of(b));
        let var = |xs: &[f64], m: f64| xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() as f64 - 1.0);
        let (z, p_value) = if a.len() < 2 || b.len() < 2 {
            (f64::NAN, f64::NAN)
        } else {
            let se = (var(a, ma.mean) / a.len() as f64 + var(b, mb.mean) / b.len() as f64).sqrt();
            if se > 0.0 && se.is_finite() {
                let z = (ma.mean - mb.mean) / se;
                (z, 0.5 * erfc(-z / std::f64::consts::SQRT_2))
            } else {
                (f64::NAN, f64::NAN)
            }
        };
        MeanTest { a: ma, b: mb, n_a: a.len(), n_b: b.len(), z, p_value }
    }

    /// Holds at the 5% level.
    pub fn holds(&self) -> bool {
        self.p_value < 0.05
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Cell, DensityMap, Scenario};
    use std::sync::Arc;

    fn game() -> Arc<Game> {
        // 5x5, density rising with the row: rows 0..4 have densities 0, 1, 2, 3, 4.
        let mut s = Scenario::preset("ss-10").unwrap();
        s.park.grid = 5;
        s.park.density = crate::scenario::DensityKind::File;
        s.park.density_file = Some("test".into());
        let rows: Vec<Vec<f64>> = (0..5).map(|r| vec![r as f64; 5]).collect();
        Game::new(s, DensityMap::from_rows(5, &rows).unwrap()).unwrap()
    }

    #[test]
    fn figures_of_one_allocation_by_hand() {
        let g = game();
        let a = Allocation {
            drones: vec![Cell::new(0, 0), Cell::new(0, 3), Cell::new(3, 0)],
            rangers: vec![Cell::new(1, 1), Cell::new(2, 2)],
            attackers: vec![Cell::new(3, 3)],
        };
        let mut geo = Geometry::new(&g);
        geo.add(&g, &a);
        let s: std::collections::HashMap<_, _> = geo.summary().into_iter().collect();
        assert_eq!(s["attacker_density"].mean, 0.75); // 3 of the maximum 4 (the map is scaled to 1)
        // Row 3: 15 cells below, 4 ties, of 24 others.
        assert!((s["attacker_density_rank"].mean - (15.0 + 2.0) / 24.0).abs() < 1e-12);
        assert_eq!(s["attacker_to_defender"].mean, 2.0); // (2, 2)
        assert_eq!(s["attacker_to_ranger"].mean, 2.0);
        assert_eq!(s["within_drones"].mean, (3.0 + 3.0 + 6.0) / 3.0);
        assert_eq!(s["within_rangers"].mean, 2.0);
        // Drone-ranger: (0,0): 2, 4; (0,3): 3, 3; (3,0): 3, 3.
        assert_eq!(s["drone_to_ranger"].mean, 18.0 / 6.0);
        assert_eq!(geo.distinct(), (1, 1));
        let (d, at) = geo.starts();
        assert_eq!((d.iter().sum::<u64>(), d[0], d[6], at[18]), (5, 1, 1, 1));
    }

    #[test]
    fn coverage_is_the_density_weighted_distance_to_help() {
        let g = game();
        let row = |r: usize| {
            let mut geo = Geometry::new(&g);
            let a = Allocation {
                drones: (0..3).map(|c| Cell::new(r, c)).collect(),
                rangers: vec![Cell::new(r, 3), Cell::new(r, 4)],
                attackers: vec![Cell::new(1, 2)],
            };
            geo.add(&g, &a);
            geo.metric("coverage")[0]
        };
        // Defenders on the densest row: cell (r, c) is 4 - r away, sum 5 r (4 - r) = 50 of 50.
        assert!((row(4) - 1.0).abs() < 1e-12, "{}", row(4));
        // On the emptiest row: r away, 5 r^2 sums to 150.
        assert!((row(0) - 3.0).abs() < 1e-12, "{}", row(0));
    }

    #[test]
    fn the_mean_test_finds_a_shift_and_not_noise() {
        let a: Vec<f64> = (0..200).map(|i| (i % 10) as f64).collect();
        let b: Vec<f64> = a.iter().map(|x| x + 1.0).collect();
        assert!(MeanTest::less(&a, &b).holds());
        assert!(!MeanTest::less(&b, &a).holds());
        assert!(!MeanTest::less(&a, &a).holds());
        assert!(MeanTest::less(&[1.0], &b).p_value.is_nan());
    }
}
