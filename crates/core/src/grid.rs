//! The park's square grid: cells, moves, edges (contract §1 "Park").

use serde::{Deserialize, Serialize};

/// A cell `(row, col)`, row 0 at the top.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    pub row: usize,
    pub col: usize,
}

impl Cell {
    pub const fn new(row: usize, col: usize) -> Self {
        Cell { row, col }
    }
}

/// A 4-neighbourhood move. The index is the action index of rangers and attackers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Move {
    Up = 0,
    Down = 1,
    Left = 2,
    Right = 3,
    Stay = 4,
}

impl Move {
    pub const ALL: [Move; 5] = [Move::Up, Move::Down, Move::Left, Move::Right, Move::Stay];
    /// The order in which a fleeing attacker breaks ties (contract: up, down, left, right).
    pub const FLEE_ORDER: [Move; 4] = [Move::Up, Move::Down, Move::Left, Move::Right];
    pub const COUNT: usize = 5;

    pub fn from_index(i: usize) -> Option<Move> {
        Move::ALL.get(i).copied()
    }

    pub const fn index(self) -> usize {
        self as usize
    }
}

/// An `N x N` grid. Cells are also addressed by their row-major index `row * N + col`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Grid {
    n: usize,
}

impl Grid {
    pub const fn new(n: usize) -> Self {
        Grid { n }
    }

    pub const fn size(&self) -> usize {
        self.n
    }

    pub const fn cells(&self) -> usize {
        self.n * self.n
    }

    #[inline]
    pub const fn index(&self, c: Cell) -> usize {
        c.row * self.n + c.col
    }

    #[inline]
    pub const fn cell(&self, i: usize) -> Cell {
        Cell { row: i / self.n, col: i % self.n }
    }

    pub const fn contains(&self, c: Cell) -> bool {
        c.row < self.n && c.col < self.n
    }

    /// The cell reached by `m` from `i`; a move off the grid is a stay.
    #[inline]
    pub fn apply(&self, i: usize, m: Move) -> usize {
        let (r, c) = (i / self.n, i % self.n);
        match m {
            Move::Up if r > 0 => i - self.n,
            Move::Down if r + 1 < self.n => i + self.n,
            Move::Left if c > 0 => i - 1,
            Move::Right if c + 1 < self.n => i + 1,
            _ => i,
        }
    }

    /// True if `m` from `i` stays on the grid and changes cell.
    #[inline]
    pub fn can_move(&self, i: usize, m: Move) -> bool {
        m != Move::Stay && self.apply(i, m) != i
    }

    #[inline]
    pub fn is_edge(&self, i: usize) -> bool {
        let (r, c) = (i / self.n, i % self.n);
        r == 0 || c == 0 || r + 1 == self.n || c + 1 == self.n
    }

    /// Manhattan distance to the nearest edge cell.
    #[inline]
    pub fn edge_distance(&self, i: usize) -> usize {
        let (r, c) = (i / self.n, i % self.n);
        r.min(c).min(self.n - 1 - r).min(self.n - 1 - c)
    }

    #[inline]
    pub fn manhattan(&self, a: usize, b: usize) -> usize {
        let (ra, ca) = (a / self.n, a % self.n);
        let (rb, cb) = (b / self.n, b % self.n);
        ra.abs_diff(rb) + ca.abs_diff(cb)
    }

    /// The move of a fleeing attacker: one cell along a shortest path to the nearest edge, ties
    /// broken up, down, left, right. On an edge cell: stay (it has fled already).
    #[inline]
    pub fn flee_move(&self, i: usize) -> Move {
        let d = self.edge_distance(i);
        if d == 0 {
            return Move::Stay;
        }
        for m in Move::FLEE_ORDER {
            if self.edge_distance(self.apply(i, m)) < d {
                return m;
            }
        }
        Move::Stay
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_off_the_grid_is_a_stay() {
        let g = Grid::new(5);
        let corner = g.index(Cell::new(0, 0));
        assert_eq!(g.apply(corner, Move::Up), corner);
        assert_eq!(g.apply(corner, Move::Left), corner);
        assert_eq!(g.apply(corner, Move::Down), g.index(Cell::new(1, 0)));
        assert_eq!(g.apply(corner, Move::Right), g.index(Cell::new(0, 1)));
        let far = g.index(Cell::new(4, 4));
        assert_eq!(g.apply(far, Move::Down), far);
        assert_eq!(g.apply(far, Move::Right), far);
        assert_eq!(g.apply(far, Move::Stay), far);
    }

    #[test]
    fn flee_goes_to_the_nearest_edge_with_tie_order() {
        let g = Grid::new(7);
        // Centre of an odd grid: all four directions tie, so up.
        assert_eq!(g.flee_move(g.index(Cell::new(3, 3))), Move::Up);
        // Nearer the bottom: down.
        assert_eq!(g.flee_move(g.index(Cell::new(4, 3))), Move::Down);
        // Nearer the left than top/bottom: left.
        assert_eq!(g.flee_move(g.index(Cell::new(3, 1))), Move::Left);
        // Right edge nearest.
        assert_eq!(g.flee_move(g.index(Cell::new(3, 5))), Move::Right);
        // Tie between down and right: down comes first.
        assert_eq!(g.flee_move(g.index(Cell::new(5, 5))), Move::Down);
        // Tie between left and down at (5,1): down first.
        assert_eq!(g.flee_move(g.index(Cell::new(5, 1))), Move::Down);
        // On an edge: stay.
        assert_eq!(g.flee_move(g.index(Cell::new(0, 3))), Move::Stay);
    }

    #[test]
    fn edges_and_distances() {
        let g = Grid::new(5);
        assert!(g.is_edge(g.index(Cell::new(0, 2))));
        assert!(g.is_edge(g.index(Cell::new(2, 4))));
        assert!(!g.is_edge(g.index(Cell::new(2, 2))));
        assert_eq!(g.edge_distance(g.index(Cell::new(2, 2))), 2);
        assert_eq!(g.manhattan(g.index(Cell::new(0, 0)), g.index(Cell::new(4, 3))), 7);
    }
}
