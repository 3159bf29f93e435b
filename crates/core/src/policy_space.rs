//! The allocation stage's policy space without a network (CombSGPO §4.1): how an allocation
//! becomes a point an actor can move in and back, and how a served policy's draws are keyed.
//! Training (gsg-learn, libtorch) and serving (`gsg_scenario::learned_policy`, no libtorch)
//! both call these, so a rule exists once.

use serde::{Deserialize, Serialize};

use crate::deploy::{Side, SideCells, side_cells};
use crate::game::{Allocation, Game};
use crate::grid::Cell;
use crate::rng::{Purpose, RngKey, Stream};

/// How a side's allocations are embedded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Representation {
    /// The paper's autoencoder codes with a nearest-allocation lookup.
    Autoencoder,
    /// Two coordinates per agent (its cell), rounded back to cells.
    Coordinates,
    /// No embedding: a categorical policy over each agent's cell.
    Cells,
}

impl Representation {
    /// The floor of a Gaussian actor's variance: `base`, and for coordinates at most (0.4
    /// cells)^2 so a converged policy can stay on one cell.
    pub fn min_variance(self, base: f64, n: usize) -> f64 {
        match self {
            Representation::Autoencoder | Representation::Cells => base,
            Representation::Coordinates => base.min((0.4 / n as f64).powi(2)),
        }
    }
}

/// How autoencoder codes are presented to the policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CodeScale {
    /// The raw code (the paper).
    Raw,
    /// Each dimension mapped affinely onto the codes' spread in `(-1, 1)`.
    Spread,
}

/// A standard normal from a counter-based stream (Box-Muller).
pub fn normal(s: &mut Stream) -> f64 {
    let (u1, u2) = (s.next_f64().max(1e-300), s.next_f64());
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// A Gaussian actor's draw: `mean + sd * z` per dimension, `z` the stream's standard normals.
pub fn draw_gaussian(mean: &[f32], sd: &[f32], s: &mut Stream) -> Vec<f32> {
    mean.iter().zip(sd).map(|(mu, sd)| mu + sd * normal(s) as f32).collect()
}

/// A categorical actor's draw for each of `agents` agents: the cell index (as `f32`) where the
/// cumulative probability of its row of `probs` (agent-major, rows of `cells`) first exceeds a
/// uniform from the stream; the last cell if rounding leaves the sum short.
pub fn draw_cells(probs: &[f32], agents: usize, cells: usize, s: &mut Stream) -> Vec<f32> {
    (0..agents)
        .map(|a| {
            let u = s.next_f64();
            let mut acc = 0.0f64;
            probs[a * cells..(a + 1) * cells]
                .iter()
                .position(|&q| {
                    acc += q as f64;
                    u < acc
                })
                .unwrap_or(cells - 1) as f32
        })
        .collect()
}

/// The stream a served policy draws `side`'s deployment of `(seed, episode)` from.
pub fn serving_stream(seed: u64, episode: u64, side: Side) -> Stream {
    RngKey::new(seed, episode, 0, None, Purpose::Custom(300 + side as u32)).stream()
}

/// One side of `Allocation::uniform`-style draws: the autoencoder's dataset (deterministic in
/// `seed`).
pub fn sample_allocations(game: &Game, side: Side, samples: usize, seed: u64) -> Vec<SideCells> {
    (0..samples as u64).map(|i| sample_allocation(game, side, seed, i)).collect()
}

/// Entry `i` of [`sample_allocations`].
pub fn sample_allocation(game: &Game, side: Side, seed: u64, i: u64) -> SideCells {
    let a = Allocation::uniform(game, RngKey::new(seed, i, 0, None, Purpose::Custom(side.code())).hash(), 0);
    side_cells(a, side)
}

/// The length of a side's allocation vector: defender `[drone occupancy; ranger occupancy]`
/// (`2 N^2`), attacker occupancy (`N^2`).
pub fn input_len(game: &Game, side: Side) -> usize {
    match side {
        Side::Defender => 2 * game.cells(),
        Side::Attacker => game.cells(),
    }
}

/// The entries of the allocation vector that `cells` set to one (each agent adds 1 there).
pub fn input_indices<'a>(game: &'a Game, side: Side, cells: &'a [Cell]) -> impl Iterator<Item = usize> + 'a {
    let g = game.grid();
    cells.iter().enumerate().map(move |(k, c)| {
        let offset = if side == Side::Defender && k >= game.n_drones() { game.cells() } else { 0 };
        offset + g.index(*c)
    })
}

/// The centre of row/column `i` of `n` in coordinates.
pub fn centre(i: usize, n: usize) -> f32 {
    -1.0 + (2 * i + 1) as f32 / n as f32
}

/// The row/column a coordinate falls in (outside `(-1, 1)`: the nearest edge).
pub fn coordinate_index(x: f32, n: usize) -> usize {
    if !x.is_finite() {
        return 0;
    }
    (((x + 1.0) * 0.5 * n as f32).floor().max(0.0) as usize).min(n - 1)
}

/// Decodes coordinates `[row_0, col_0, row_1, col_1, ...]` into distinct cells.
pub fn decode_coordinates(n: usize, e: &[f32]) -> SideCells {
    let mut out: SideCells = Vec::with_capacity(e.len() / 2);
    for p in e.chunks_exact(2) {
        let c = Cell::new(coordinate_index(p[0], n), coordinate_index(p[1], n));
        if !out.contains(&c) {
            out.push(c);
            continue;
        }
        // The free cell nearest the point (in cell units), lowest index on a tie.
        let (y, x) = ((p[0] + 1.0) * 0.5 * n as f32 - 0.5, (p[1] + 1.0) * 0.5 * n as f32 - 0.5);
        let mut best = (f32::INFINITY, Cell::new(0, 0));
        for i in 0..n * n {
            let cand = Cell::new(i / n, i % n);
            if out.contains(&cand) {
                continue;
            }
            let d = (cand.row as f32 - y).powi(2) + (cand.col as f32 - x).powi(2);
            if d < best.0 {
                best = (d, cand);
            }
        }
        out.push(best.1);
    }
    out
}

/// Decodes one cell index per agent (as `f32`) into distinct cells: an agent whose cell an
/// earlier one took gets the nearest free cell.
pub fn decode_cells(n: usize, e: &[f32]) -> SideCells {
    let pts: Vec<f32> = e
        .iter()
        .flat_map(|&i| {
            let i = (i.max(0.0) as usize).min(n * n - 1);
            [centre(i / n, n), centre(i % n, n)]
        })
        .collect();
    decode_coordinates(n, &pts)
}

/// The index of the code nearest `query` in Euclidean distance among `m` codes stored
/// dimension-major (`codes[o * m + i]` is dimension `o` of code `i`): the distance summed
/// exactly in `f64` in dimension order, the lowest index on a tie, so every process gets the
/// same answer on every machine. A first pass sums every code's distance in `f32` (sixteen codes
/// at a time: independent sums the compiler vectorises) and keeps the least; only the codes
/// whose `f32` distance could still be the exact least (within [`slack`] of it) are summed
/// again in `f64`, so the answer is the exact scan's.
pub fn nearest(codes: &[f32], m: usize, query: &[f32]) -> usize {
    const L: usize = 16;
    debug_assert_eq!(codes.len(), m * query.len());
    let mut d32 = vec![0.0f32; m];
    let full = m / L * L;
    for start in (0..full).step_by(L) {
        let mut acc = [0.0f32; L];
        for (o, &q) in query.iter().enumerate() {
            let row: &[f32; L] = codes[o * m + start..o * m + start + L].try_into().expect("a block of L codes");
            for l in 0..L {
                let x = row[l] - q;
                acc[l] += x * x;
            }
        }
        d32[start..start + L].copy_from_slice(&acc);
    }
    for (i, d) in d32.iter_mut().enumerate().skip(full) {
        *d = query.iter().enumerate().map(|(o, &q)| (codes[o * m + i] - q) * (codes[o * m + i] - q)).sum();
    }
    let least = d32.iter().copied().fold(f32::INFINITY, f32::min);
    let bound = least as f64 * (1.0 + slack(query.len())) + tiny(query.len());
    let mut best = (f64::INFINITY, 0);
    for (i, &d) in d32.iter().enumerate() {
        if (d as f64) <= bound {
            let exact = distance_f64(codes, m, query, i);
            if exact < best.0 {
                best = (exact, i);
            }
        }
    }
    best.1
}

/// The unit roundoff of `f32`, `2^-24`.
const U: f64 = f32::EPSILON as f64 / 2.0;

/// A safe relative bound on how far an `f32` sum of `k` squared `f32` differences may be from
/// the exact distance: `(k + 3) u` either way (each difference, square and addition rounds once;
/// every term is non-negative), doubled for the two codes compared, and four times that margin.
fn slack(k: usize) -> f64 {
    8.0 * (k as f64 + 3.0) * U
}

/// The absolute part of the bound: `f32` rounding near zero is in steps of the least subnormal.
fn tiny(k: usize) -> f64 {
    8.0 * (k as f64 + 3.0) * f64::from(f32::from_bits(1))
}

/// Code `i`'s squared distance to `query`, summed in `f64` in dimension order.
fn distance_f64(codes: &[f32], m: usize, query: &[f32], i: usize) -> f64 {
    let mut d = 0.0f64;
    for (o, &q) in query.iter().enumerate() {
        let x = codes[o * m + i] as f64 - q as f64;
        d += x * x;
    }
    d
}

/// An exact nearest-code index that reads one byte per dimension: the codes rounded to
/// multiples of one step `s` (`max |c| / 127`), the query rounded to the same grid, and the
/// squared distance between the two summed exactly in integers (AVX2 where the CPU has it, the
/// same integers without). Rounding moves each point by at most `s sqrt(k) / 2`, so the exact
/// nearest code is within `2 s sqrt(k)` of the least integer distance (triangle inequality);
/// only the codes inside that bound are summed again in `f64` as [`nearest`] sums them, so the
/// answer is the exact scan's, lowest index on a tie. A quarter of the bytes of the `f32` scan.
pub struct CodeIndex {
    m: usize,
    k: usize,
    /// Dimension pairs (the last one padded with a zero dimension when `k` is odd).
    pairs: usize,
    step: f64,
    /// Blocks of 8 codes (the last padded): per block, per dimension pair, per code, the pair.
    q: Vec<i8>,
}

/// Codes per block of [`CodeIndex`].
const BLOCK: usize = 8;

impl CodeIndex {
    /// The index of `m` codes stored dimension-major (`codes[o * m + i]`).
    pub fn new(codes: &[f32], m: usize, k: usize) -> CodeIndex {
        debug_assert_eq!(codes.len(), m * k);
        let top = codes.iter().fold(0.0f32, |t, &c| t.max(c.abs()));
        let mut index = CodeIndex::empty(m, k, top);
        let mut code = vec![0.0f32; k];
        for i in 0..m {
            for (o, c) in code.iter_mut().enumerate() {
                *c = codes[o * m + i];
            }
            index.put(i, &code);
        }
        index
    }

    /// An index of `m` codes of `k` dimensions, each `|c| <= top`, all zero until [`Self::put`].
    pub fn empty(m: usize, k: usize, top: f32) -> CodeIndex {
        let top = top as f64;
        let step = if top > 0.0 && top.is_finite() { top / 127.0 } else { 1.0 };
        let pairs = k.div_ceil(2);
        CodeIndex { m, k, pairs, step, q: vec![0i8; m.div_ceil(BLOCK) * pairs * BLOCK * 2] }
    }

    /// Stores code `i` (`k` values, each within the `top` the index was made for).
    pub fn put(&mut self, i: usize, code: &[f32]) {
        let (b, l) = (i / BLOCK, i % BLOCK);
        for (o, &c) in code.iter().enumerate().take(self.k) {
            let v = (c as f64 / self.step).round().clamp(-127.0, 127.0) as i8;
            self.q[((b * self.pairs + o / 2) * BLOCK + l) * 2 + o % 2] = v;
        }
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.q.len()
    }

    /// The nearest of the codes to `query`, exactly as [`nearest`] finds it; `code(i, out)`
    /// writes code `i`'s `f32` values (the same ones the index was built from) into `out`.
    pub fn nearest(&self, query: &[f32], mut code: impl FnMut(usize, &mut [f32])) -> usize {
        debug_assert_eq!(query.len(), self.k);
        let mut exact = |i: usize, buf: &mut [f32]| {
            code(i, buf);
            buf.iter().zip(query).fold(0.0f64, |d, (&c, &x)| {
                let e = c as f64 - x as f64;
                d + e * e
            })
        };
        let mut buf = vec![0.0f32; self.k];
        let mut xq = vec![0i16; self.pairs * 2];
        // Integer sums stay below 2^31 while every rounded difference is at most `limit`.
        let limit = (i32::MAX as f64 / (self.pairs * 2) as f64).sqrt() - 128.0;
        let mut fits = true;
        for (o, &x) in query.iter().enumerate() {
            let r = (x as f64 / self.step).round();
            fits &= r.abs() <= limit;
            xq[o] = if fits { r as i16 } else { 0 };
        }
        if !fits || self.m == 0 {
            // A query far off the codes' grid: the plain exact scan.
            let mut best = (f64::INFINITY, 0);
            for i in 0..self.m {
                let d = exact(i, &mut buf);
                if d < best.0 {
                    best = (d, i);
                }
            }
            return best.1;
        }
        let mut d = vec![0i32; self.m.div_ceil(BLOCK) * BLOCK];
        self.distances(&xq, &mut d);
        let least = d[..self.m].iter().copied().min().unwrap_or(0);
        // In steps: sqrt(d) of a candidate may exceed sqrt(least) by 2 sqrt(k) (both roundings),
        // plus a margin for the f64 sums and square roots.
        let reach = (least as f64).sqrt() + 2.0 * (self.k as f64).sqrt();
        let bound = reach * reach * (1.0 + 1e-9) + 1e-6;
        let mut best = (f64::INFINITY, 0);
        for (i, &di) in d[..self.m].iter().enumerate() {
            if (di as f64) <= bound {
                let e = exact(i, &mut buf);
                if e < best.0 {
                    best = (e, i);
                }
            }
        }
        best.1
    }

    /// Every code's squared distance to the rounded query `xq`, in steps squared.
    fn distances(&self, xq: &[i16], d: &mut [i32]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked above).
            unsafe { self.distances_avx2(xq, d) };
            return;
        }
        for (b, out) in d.chunks_exact_mut(BLOCK).enumerate() {
            out.fill(0);
            for p in 0..self.pairs {
                let row = &self.q[(b * self.pairs + p) * BLOCK * 2..][..BLOCK * 2];
                for (l, o) in out.iter_mut().enumerate() {
                    let e0 = row[2 * l] as i32 - xq[2 * p] as i32;
                    let e1 = row[2 * l + 1] as i32 - xq[2 * p + 1] as i32;
                    *o += e0 * e0 + e1 * e1;
                }
            }
        }
    }

    /// [`Self::distances`] eight codes at a time: bytes widened to 16 bits, the query pair
    /// subtracted, `vpmaddwd` squaring and adding each pair into a code's 32-bit sum.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn distances_avx2(&self, xq: &[i16], d: &mut [i32]) {
        use std::arch::x86_64::*;
        let pair: Vec<__m256i> = (0..self.pairs)
            .map(|p| _mm256_set1_epi32(((xq[2 * p + 1] as i32) << 16) | (xq[2 * p] as u16 as i32)))
            .collect();
        for (b, out) in d.chunks_exact_mut(BLOCK).enumerate() {
            let base = self.q[b * self.pairs * BLOCK * 2..].as_ptr();
            let mut acc = _mm256_setzero_si256();
            for (p, qp) in pair.iter().enumerate() {
                // SAFETY: block b holds `pairs` rows of 16 bytes.
                let bytes = unsafe { _mm_loadu_si128(base.add(p * BLOCK * 2) as *const __m128i) };
                let e = _mm256_sub_epi16(_mm256_cvtepi8_epi16(bytes), *qp);
                acc = _mm256_add_epi32(acc, _mm256_madd_epi16(e, e));
            }
            // SAFETY: `out` is 8 i32s.
            unsafe { _mm256_storeu_si256(out.as_mut_ptr() as *mut __m256i, acc) };
        }
    }
}

/// Codes stored code-major (`[M][k]`) rearranged dimension-major, as [`nearest`] reads them.
pub fn dimension_major(codes: &[f32], k: usize) -> Vec<f32> {
    let m = codes.len() / k.max(1);
    let mut out = vec![0.0f32; m * k];
    for (i, c) in codes.chunks_exact(k.max(1)).enumerate() {
        for (o, &v) in c.iter().enumerate() {
            out[o * m + i] = v;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Codes a few f32 steps apart, so their f32 distances tie or change order where the f64
    /// ones do not: the f32 first pass must keep every code that may be the exact nearest.
    #[test]
    fn nearest_agrees_with_the_f64_scan_on_near_ties() {
        let mut s = RngKey::new(5, 0, 0, None, Purpose::Exploration).stream();
        for (m, k, scale) in [(15, 3, 1.0f32), (16, 50, 1.0), (17, 50, 1e3), (33, 7, 1e-3), (1000, 50, 1.0)] {
            let base: Vec<f32> = (0..k).map(|_| (s.next_f64() as f32 * 2.0 - 1.0) * scale).collect();
            let rows: Vec<f32> = (0..m * k)
                .map(|j| {
                    let steps = s.below(5) as i32 - 2;
                    let b = base[j % k];
                    f32::from_bits((b.to_bits() as i32 + steps) as u32)
                })
                .collect();
            let t = dimension_major(&rows, k);
            for _ in 0..50 {
                // Far from the codes: each difference and square rounds, and the codes' exact
                // distances differ by about as much as f32 rounding moves them.
                let q: Vec<f32> = (0..k).map(|_| (s.next_f64() as f32 * 2.0 - 1.0) * scale).collect();
                let d = |c: &[f32]| c.iter().zip(&q).map(|(a, b)| (*a as f64 - *b as f64).powi(2)).sum::<f64>();
                let mut want = (f64::INFINITY, 0);
                for (i, c) in rows.chunks(k).enumerate() {
                    if d(c) < want.0 {
                        want = (d(c), i);
                    }
                }
                assert_eq!(nearest(&t, m, &q), want.1, "m {m}, k {k}, scale {scale}");
            }
        }
    }

    /// The byte index finds what the exact scan finds: near ties a few f32 steps apart, codes
    /// far apart, queries off the codes' grid (the fallback) and sizes off the block edge; on
    /// AVX2 machines its integer sums equal the portable ones.
    #[test]
    fn the_byte_index_agrees_with_the_exact_scan() {
        let mut s = RngKey::new(9, 0, 0, None, Purpose::Exploration).stream();
        for (m, k, spread, far) in [
            (1, 1, 1.0f32, 1.0f32),
            (7, 3, 1.0, 1.0),
            (9, 50, 1e-6, 1.0),
            (33, 7, 1.0, 3.0),
            (2000, 50, 1.0, 1.0),
            (100, 5, 1.0, 1e6),
        ] {
            let base: Vec<f32> = (0..k).map(|_| s.next_f64() as f32 * 2.0 - 1.0).collect();
            let rows: Vec<f32> = (0..m * k).map(|j| base[j % k] + spread * (s.next_f64() as f32 * 2.0 - 1.0)).collect();
            let t = dimension_major(&rows, k);
            let index = CodeIndex::new(&t, m, k);
            assert_eq!(index.bytes(), m.div_ceil(BLOCK) * BLOCK * k.div_ceil(2) * 2);
            let code = |i: usize, out: &mut [f32]| out.copy_from_slice(&rows[i * k..(i + 1) * k]);
            for _ in 0..40 {
                let q: Vec<f32> = (0..k).map(|_| (s.next_f64() as f32 * 2.0 - 1.0) * far).collect();
                assert_eq!(index.nearest(&q, code), nearest(&t, m, &q), "m {m}, k {k}, spread {spread}, far {far}");
                let xq: Vec<i16> = (0..index.pairs * 2)
                    .map(|o| q.get(o).map_or(0, |&x| (x as f64 / index.step).round().clamp(-4000.0, 4000.0) as i16))
                    .collect();
                let mut fast = vec![0i32; m.div_ceil(BLOCK) * BLOCK];
                index.distances(&xq, &mut fast);
                let mut plain = vec![0i32; fast.len()];
                for (i, p) in plain.iter_mut().enumerate() {
                    let (b, l) = (i / BLOCK, i % BLOCK);
                    *p = (0..index.pairs * 2)
                        .map(|o| {
                            let v = index.q[((b * index.pairs + o / 2) * BLOCK + l) * 2 + o % 2] as i32 - xq[o] as i32;
                            v * v
                        })
                        .sum();
                }
                assert_eq!(fast, plain);
            }
        }
        // Equal codes: the first wins, as in the exact scan.
        let rows = [0.5f32, 0.5, 0.5, 0.5, -1.0, 1.0];
        let t = dimension_major(&rows, 2);
        let index = CodeIndex::new(&t, 3, 2);
        assert_eq!(index.nearest(&[0.4, 0.6], |i, out| out.copy_from_slice(&rows[i * 2..i * 2 + 2])), 0);
    }

    #[test]
    fn nearest_is_exact_and_takes_the_lowest_index_on_a_tie() {
        let codes = dimension_major(&[0.0, 0.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0], 2);
        assert_eq!(nearest(&codes, 4, &[0.9, 1.2]), 1);
        assert_eq!(nearest(&codes, 4, &[0.0, 0.0]), 0);
        // Rows 1 and 3 are the same point: the first wins.
        assert_eq!(nearest(&codes, 4, &[5.0, 5.0]), 1);
        // Points one f32 step apart.
        let close = dimension_major(&[1.0f32, 1.0, 1.0 + 1.2e-7, 1.0], 2);
        assert_eq!(nearest(&close, 2, &[1.0 + 1.0e-7, 1.0]), 1);
        // Against a plain scan, across block edges (m not a multiple of 8).
        let mut s = RngKey::new(3, 0, 0, None, Purpose::Exploration).stream();
        for m in [1, 7, 8, 9, 100] {
            let k = 5;
            let rows: Vec<f32> = (0..m * k).map(|_| s.next_f64() as f32 * 2.0 - 1.0).collect();
            let t = dimension_major(&rows, k);
            for _ in 0..20 {
                let q: Vec<f32> = (0..k).map(|_| s.next_f64() as f32 * 2.0 - 1.0).collect();
                let d = |c: &[f32]| c.iter().zip(&q).map(|(a, b)| (*a as f64 - *b as f64).powi(2)).sum::<f64>();
                let want = (0..m)
                    .fold(0, |b, i| if d(&rows[i * k..(i + 1) * k]) < d(&rows[b * k..(b + 1) * k]) { i } else { b });
                assert_eq!(nearest(&t, m, &q), want, "m {m}");
            }
        }
    }

    #[test]
    fn decoded_cells_are_distinct_and_inside() {
        for e in [vec![0.0f32, 0.0, 0.0, 0.0, 0.0, 0.0], vec![9.0, 9.0, -3.0, 9.0], vec![f32::NAN, 2.0]] {
            let cells = decode_coordinates(3, &e);
            assert_eq!(cells.len(), e.len() / 2);
            let set: std::collections::HashSet<_> = cells.iter().collect();
            assert_eq!(set.len(), cells.len());
            assert!(cells.iter().all(|c| c.row < 3 && c.col < 3));
        }
        assert_eq!(decode_cells(3, &[4.0, 4.0]), vec![Cell::new(1, 1), Cell::new(0, 1)]);
    }
}
