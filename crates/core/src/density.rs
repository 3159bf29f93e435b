//! Animal density maps (contract §1 "Park"): random, spatial (river, road, boundary ranks, from the
//! supplementary material's "Animal Densities"), or given values (a real park's map).

use thiserror::Error;

use crate::grid::Grid;
use crate::rng::{Purpose, RngKey};

/// A max-normalised density in `[0, 1]` per cell, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct DensityMap {
    n: usize,
    values: Vec<f64>,
}

/// The river and road of a spatial park (row-major masks), kept for pictures.
#[derive(Clone, Debug, PartialEq)]
pub struct Terrain {
    pub river: Vec<bool>,
    pub road: Vec<bool>,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum DensityError {
    #[error("density map has {rows} rows, but the park is {n}x{n}")]
    Rows { rows: usize, n: usize },
    #[error("density map row {row} has {cols} values, but the park is {n}x{n}")]
    Cols { row: usize, cols: usize, n: usize },
    #[error("density at row {row}, column {col} is {value}: densities must be finite and >= 0")]
    Value { row: usize, col: usize, value: f64 },
    #[error("density map is all zeros: there is nothing to protect")]
    AllZero,
}

impl DensityMap {
    /// Builds a map from rows of non-negative values, then max-normalises it.
    pub fn from_rows(n: usize, rows: &[Vec<f64>]) -> Result<DensityMap, DensityError> {
        if rows.len() != n {
            return Err(DensityError::Rows { rows: rows.len(), n });
        }
        let mut values = Vec::with_capacity(n * n);
        for (r, row) in rows.iter().enumerate() {
            if row.len() != n {
                return Err(DensityError::Cols { row: r, cols: row.len(), n });
            }
            for (c, &v) in row.iter().enumerate() {
                if !v.is_finite() || v < 0.0 {
                    return Err(DensityError::Value { row: r, col: c, value: v });
                }
                values.push(v);
            }
        }
        Self::normalised(n, values)
    }

    fn normalised(n: usize, mut values: Vec<f64>) -> Result<DensityMap, DensityError> {
        let max = values.iter().copied().fold(0.0, f64::max);
        if max <= 0.0 {
            return Err(DensityError::AllZero);
        }
        for v in &mut values {
            *v /= max;
        }
        Ok(DensityMap { n, values })
    }

    /// i.i.d. uniform values from the park seed, max-normalised.
    pub fn random(n: usize, park_seed: u64) -> DensityMap {
        let mut s = RngKey::new(park_seed, 0, 0, None, Purpose::Density).stream();
        let values: Vec<f64> = (0..n * n).map(|_| s.next_f64()).collect();
        // A uniform draw of all zeros has probability 0; fall back to a flat map.
        Self::normalised(n, values).unwrap_or_else(|_| DensityMap { n, values: vec![1.0; n * n] })
    }

    /// The spatial density: a meandering top-to-bottom river and a straight or one-bend
    /// left-to-right road from the park seed, all four edges as boundary. Each feature ranks
    /// the cells by distance (farther = higher, scaled to [0, 1]);
    /// `animal = 0.1 boundary + 0.1 road + 0.8 river`,
    /// `density = 0.7 animal + 0.05 river + 0.15 road + 0.1 boundary`, max-normalised.
    pub fn spatial(n: usize, park_seed: u64) -> (DensityMap, Terrain) {
        let g = Grid::new(n);
        let terrain = Terrain::generate(n, park_seed);
        let river = distance_ranks(&distances_to(&g, &terrain.river));
        let road = distance_ranks(&distances_to(&g, &terrain.road));
        let boundary_d: Vec<f64> = (0..n * n).map(|i| g.edge_distance(i) as f64).collect();
        let boundary = distance_ranks(&boundary_d);
        let values: Vec<f64> = (0..n * n)
            .map(|i| {
                let animal = 0.1 * boundary[i] + 0.1 * road[i] + 0.8 * river[i];
                0.7 * animal + 0.05 * river[i] + 0.15 * road[i] + 0.1 * boundary[i]
            })
            .collect();
        let map = Self::normalised(n, values).unwrap_or_else(|_| DensityMap { n, values: vec![1.0; n * n] });
        (map, terrain)
    }

    pub fn grid(&self) -> usize {
        self.n
    }

    /// Row-major values.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    pub fn rows(&self) -> Vec<Vec<f64>> {
        self.values.chunks(self.n).map(<[f64]>::to_vec).collect()
    }
}

impl Terrain {
    fn generate(n: usize, park_seed: u64) -> Terrain {
        let g = Grid::new(n);
        let mut s = RngKey::new(park_seed, 0, 0, None, Purpose::Terrain).stream();
        let mut river = vec![false; n * n];
        // River: from a random top cell, each row steps down and drifts left, right or straight;
        // a drift cell is added so the path stays 4-connected.
        let mut col = s.below(n);
        for row in 0..n {
            river[g.index(crate::grid::Cell::new(row, col))] = true;
            if row + 1 < n {
                let drift = s.below(3) as isize - 1;
                let next = (col as isize + drift).clamp(0, n as isize - 1) as usize;
                river[g.index(crate::grid::Cell::new(row, next))] = true;
                col = next;
            }
        }
        // Road: straight at a random row, or one bend at a random column to another row.
        let mut road = vec![false; n * n];
        let r0 = s.below(n);
        let bend = s.below(2) == 1;
        let (bend_col, r1) = if bend { (s.below(n), s.below(n)) } else { (n, r0) };
        for c in 0..n {
            let r = if c < bend_col { r0 } else { r1 };
            road[g.index(crate::grid::Cell::new(r, c))] = true;
        }
        if bend && bend_col < n {
            for r in r0.min(r1)..=r0.max(r1) {
                road[g.index(crate::grid::Cell::new(r, bend_col))] = true;
            }
        }
        Terrain { river, road }
    }
}

/// Manhattan distance of every cell to the nearest feature cell.
fn distances_to(g: &Grid, feature: &[bool]) -> Vec<f64> {
    let cells: Vec<usize> = (0..g.cells()).filter(|&i| feature[i]).collect();
    (0..g.cells()).map(|i| cells.iter().map(|&f| g.manhattan(i, f)).min().unwrap_or(0) as f64).collect()
}

/// Contract ranks: 1-based, ascending (so farther = higher), ties share the average rank, scaled
/// `(rank - 1) / (n - 1)`.
pub fn distance_ranks(values: &[f64]) -> Vec<f64> {
    let n = values.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let mut ranks = vec![0.0; n];
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && values[order[j + 1]] == values[order[i]] {
            j += 1;
        }
        // Positions i..=j hold 1-based ranks i+1..=j+1; their average:
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &order[i..=j] {
            ranks[k] = avg;
        }
        i = j + 1;
    }
    let scale = if n > 1 { (n - 1) as f64 } else { 1.0 };
    ranks.iter().map(|r| (r - 1.0) / scale).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_share_ties_and_scale_to_unit() {
        let r = distance_ranks(&[0.0, 2.0, 1.0, 1.0]);
        // ranks: 1, 4, 2.5, 2.5 -> (r-1)/3
        assert_eq!(r, vec![0.0, 1.0, 0.5, 0.5]);
        assert_eq!(distance_ranks(&[3.0, 3.0]), vec![0.5, 0.5]);
    }

    #[test]
    fn random_is_max_normalised_and_seeded() {
        let a = DensityMap::random(10, 3);
        assert_eq!(a, DensityMap::random(10, 3));
        assert_ne!(a, DensityMap::random(10, 4));
        let max = a.values().iter().copied().fold(0.0, f64::max);
        assert_eq!(max, 1.0);
        assert!(a.values().iter().all(|v| (0.0..=1.0).contains(v)));
    }

    #[test]
    fn spatial_has_a_connected_river_and_a_road_across() {
        for seed in 0..20 {
            let (d, t) = DensityMap::spatial(15, seed);
            let g = Grid::new(15);
            // River touches every row and the road every column.
            for row in 0..15 {
                assert!((0..15).any(|c| t.river[row * 15 + c]), "seed {seed} row {row}");
            }
            for col in 0..15 {
                assert!((0..15).any(|r| t.road[r * 15 + col]), "seed {seed} col {col}");
            }
            // River cells are 4-connected: every river cell but one has a river neighbour.
            let cells: Vec<usize> = (0..225).filter(|&i| t.river[i]).collect();
            for &i in &cells {
                let has_neighbour =
                    crate::grid::Move::FLEE_ORDER.iter().any(|&m| g.apply(i, m) != i && t.river[g.apply(i, m)]);
                assert!(has_neighbour || cells.len() == 1);
            }
            assert_eq!(d.values().iter().copied().fold(0.0, f64::max), 1.0);
            // Density is lowest on the river (its rank is 0 there) among cells of equal
            // boundary distance: check that the densest cell is off the river.
            let densest = (0..225).max_by(|&a, &b| d.values()[a].total_cmp(&d.values()[b])).unwrap();
            assert!(!t.river[densest]);
        }
    }

    #[test]
    fn from_rows_checks_shape_and_values() {
        assert_eq!(DensityMap::from_rows(2, &[vec![1.0, 2.0]]), Err(DensityError::Rows { rows: 1, n: 2 }));
        assert_eq!(
            DensityMap::from_rows(2, &[vec![1.0, 2.0], vec![1.0]]),
            Err(DensityError::Cols { row: 1, cols: 1, n: 2 })
        );
        assert!(matches!(
            DensityMap::from_rows(2, &[vec![1.0, -2.0], vec![1.0, 1.0]]),
            Err(DensityError::Value { row: 0, col: 1, .. })
        ));
        assert_eq!(DensityMap::from_rows(2, &[vec![0.0, 0.0], vec![0.0, 0.0]]), Err(DensityError::AllZero));
        let m = DensityMap::from_rows(2, &[vec![1.0, 2.0], vec![4.0, 0.0]]).unwrap();
        assert_eq!(m.values(), &[0.25, 0.5, 1.0, 0.0]);
    }
}
