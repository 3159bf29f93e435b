//! Allocation embeddings (CombSGPO, AAMAS 2021, §4.3 "learnt embeddings" after Chandak et al.
//! 2019): the space in which an allocation policy's Gaussian lives, and the map from a point of
//! that space back to an allocation. Two representations per side:
//!
//! - `autoencoder` (the paper): 100,000 sampled allocations encoded as occupancy vectors, an
//!   autoencoder `e = tanh(W1 x + b1)`, `x' = W2 e + b2` (MSE), and the nearest sampled
//!   allocation by L2 distance between codes (one matrix product `|q|^2 - 2 q E^T + |E|^2`).
//!   With `scale = "spread"` (our default) each code dimension is mapped affinely onto
//!   `(-1, 1)` (`u = (c - mid) / (1.05 half_range)`), so the actor's tanh mean reaches every code
//!   and its noise is measured against the codes' own spread; `raw` is the paper's raw code.
//! - `coordinates` (beyond the paper, the default for the attacker): each agent's cell as two
//!   numbers in `(-1, 1)`, the cell centres `-1 + (2 i + 1) / N`; a point maps to the cell it
//!   falls in, and an agent whose cell an earlier agent of the side took gets the free cell
//!   nearest its point. Every allocation is reachable and neighbouring cells are neighbours.

use std::sync::Arc;

use gsg_core::rng::{Purpose, RngKey};
use gsg_core::{Cell, Game};
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module, OptimizerConfig};
use tch::{Device, Kind, Reduction, Tensor};

pub use gsg_core::deploy::{Side, SideCells, side_cells};
pub use gsg_core::policy_space::{
    CodeScale, Representation, centre, coordinate_index, decode_cells, decode_coordinates, input_indices, input_len,
    sample_allocations,
};

/// Embedding settings of both sides (saved with every embedding and allocation policy).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EmbedConfig {
    /// Sampled allocations per autoencoder side.
    pub samples: usize,
    /// Autoencoder embedding size; `None`: defender 30 (N < 15) / 50 (N >= 15), attacker 2 per
    /// attacker.
    pub size: Option<usize>,
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    /// Seeds the dataset, the autoencoder's initial weights and its batch order.
    pub seed: u64,
    pub defender: Representation,
    pub attacker: Representation,
    pub scale: CodeScale,
}

impl Default for EmbedConfig {
    fn default() -> Self {
        EmbedConfig {
            samples: 100_000,
            size: None,
            epochs: 10,
            batch_size: 256,
            lr: 1e-3,
            seed: 0,
            defender: Representation::Autoencoder,
            attacker: Representation::Coordinates,
            scale: CodeScale::Spread,
        }
    }
}

impl EmbedConfig {
    /// The paper's embeddings: raw autoencoder codes on both sides.
    pub fn paper() -> Self {
        EmbedConfig {
            defender: Representation::Autoencoder,
            attacker: Representation::Autoencoder,
            scale: CodeScale::Raw,
            ..EmbedConfig::default()
        }
    }

    pub fn representation(&self, side: Side) -> Representation {
        match side {
            Side::Defender => self.defender,
            Side::Attacker => self.attacker,
        }
    }

    pub fn embedding_size(&self, game: &Game, side: Side) -> usize {
        match self.representation(side) {
            Representation::Coordinates => 2 * side.agents(game),
            Representation::Cells => side.agents(game),
            Representation::Autoencoder => self.size.unwrap_or(match side {
                Side::Defender if game.n() >= 15 => 50,
                Side::Defender => 30,
                Side::Attacker => 2 * game.n_attackers(),
            }),
        }
    }
}

/// Writes a side's allocation vector (`policy_space::input_indices`) into `out`.
pub fn encode_input(game: &Game, side: Side, cells: &[Cell], out: &mut [f32]) {
    out.fill(0.0);
    for i in input_indices(game, side, cells) {
        out[i] += 1.0;
    }
}

/// The paper's autoencoder with its dataset and nearest-allocation index.
pub struct Autoencoder {
    pub vs: nn::VarStore,
    enc: nn::Linear,
    dec: nn::Linear,
    pub allocations: Vec<SideCells>,
    scale: CodeScale,
    /// Policy-space codes of every sampled allocation `[M, k]` and their squared norms `[M]`.
    codes: Tensor,
    norms: Tensor,
    /// `u = (c - mid) / half` per dimension (`Raw`: 0 and 1).
    mid: Tensor,
    half: Tensor,
}

/// The embedding of one side: the policy's space and the map back to allocations.
pub struct AllocationSpace {
    pub side: Side,
    pub game: Arc<Game>,
    pub representation: Representation,
    k: usize,
    pub ae: Option<Autoencoder>,
}

/// Distinct seeds of the two sides' autoencoders.
fn torch_seed(seed: u64, side: Side) -> i64 {
    (RngKey::new(seed, 0, 0, None, Purpose::Custom(side.code() + 20)).hash() >> 1) as i64
}

impl AllocationSpace {
    /// Builds the space; an autoencoder is initialised (untrained, seeded by `config.seed`) and
    /// its dataset sampled.
    pub fn new(game: Arc<Game>, side: Side, config: &EmbedConfig) -> AllocationSpace {
        let representation = config.representation(side);
        let k = config.embedding_size(&game, side);
        let ae = (representation == Representation::Autoencoder).then(|| {
            let _rng = crate::torch_rng::seeded(torch_seed(config.seed, side));
            let vs = nn::VarStore::new(Device::Cpu);
            let d = input_len(&game, side) as i64;
            let enc = nn::linear(vs.root() / "encoder", d, k as i64, Default::default());
            let dec = nn::linear(vs.root() / "decoder", k as i64, d, Default::default());
            let empty = || Tensor::zeros([0], (Kind::Float, Device::Cpu));
            Autoencoder {
                vs,
                enc,
                dec,
                allocations: sample_allocations(&game, side, config.samples, config.seed),
                scale: config.scale,
                codes: empty(),
                norms: empty(),
                mid: empty(),
                half: empty(),
            }
        });
        AllocationSpace { side, game, representation, k, ae }
    }

    pub fn embedding_size(&self) -> usize {
        self.k
    }

    /// Sampled allocations the nearest lookup searches (autoencoder; 0 for coordinates).
    pub fn dataset_len(&self) -> usize {
        self.ae.as_ref().map_or(0, |ae| ae.allocations.len())
    }

    /// Trains the autoencoder (if any); returns the mean reconstruction loss of each epoch, then
    /// builds the index.
    pub fn train(&mut self, config: &EmbedConfig) -> Vec<f64> {
        let (game, side) = (Arc::clone(&self.game), self.side);
        let Some(ae) = self.ae.as_mut() else { return vec![] };
        let m = ae.allocations.len();
        let mut opt = match nn::Adam::default().build(&ae.vs, config.lr) {
            Ok(o) => o,
            Err(_) => return vec![],
        };
        let bs = config.batch_size.max(1);
        let mut losses = Vec::new();
        for epoch in 0..config.epochs {
            // A deterministic shuffle of batch order.
            let mut starts: Vec<usize> = (0..m).step_by(bs).collect();
            let mut s = RngKey::new(config.seed, epoch as u64, 0, None, Purpose::Custom(side.code() + 10)).stream();
            for i in (1..starts.len()).rev() {
                starts.swap(i, s.below(i + 1));
            }
            let (mut sum, mut count) = (0.0, 0usize);
            for st in starts {
                let x = inputs(&game, side, &ae.allocations[st..(st + bs).min(m)]);
                let y = ae.dec.forward(&ae.enc.forward(&x).tanh());
                let loss = y.mse_loss(&x, Reduction::Mean);
                opt.backward_step(&loss);
                sum += loss.double_value(&[]) * x.size()[0] as f64;
                count += x.size()[0] as usize;
            }
            losses.push(sum / count.max(1) as f64);
        }
        self.build_index();
        losses
    }

    /// Encodes every sampled allocation into policy space (after training or loading).
    pub fn build_index(&mut self) {
        let (game, side, k) = (Arc::clone(&self.game), self.side, self.k as i64);
        let Some(ae) = self.ae.as_mut() else { return };
        let m = ae.allocations.len();
        let mut parts = Vec::new();
        tch::no_grad(|| {
            for st in (0..m).step_by(4096) {
                parts.push(ae.enc.forward(&inputs(&game, side, &ae.allocations[st..(st + 4096).min(m)])).tanh());
            }
        });
        let raw =
            if parts.is_empty() { Tensor::zeros([0, k], (Kind::Float, Device::Cpu)) } else { Tensor::cat(&parts, 0) };
        (ae.mid, ae.half) = match ae.scale {
            CodeScale::Spread if m > 0 => {
                let (hi, lo) = (raw.amax([0i64].as_slice(), false), raw.amin([0i64].as_slice(), false));
                let mid = (&hi + &lo) * 0.5;
                let half = ((hi - lo) * 0.5 * 1.05).clamp_min(1e-6);
                (mid, half)
            }
            _ => (Tensor::zeros([k], (Kind::Float, Device::Cpu)), Tensor::ones([k], (Kind::Float, Device::Cpu))),
        };
        ae.codes = (raw - ae.mid.unsqueeze(0)) / ae.half.unsqueeze(0);
        ae.norms = ae.codes.pow_tensor_scalar(2).sum_dim_intlist([1i64].as_slice(), false, Kind::Float);
    }

    /// Allocations for policy-space points `[B][k]`.
    pub fn decode(&self, e: &[Vec<f32>]) -> Vec<SideCells> {
        let n = self.game.n();
        if self.representation == Representation::Cells {
            return e.iter().map(|p| decode_cells(n, p)).collect();
        }
        match &self.ae {
            None => e.iter().map(|p| decode_coordinates(self.game.n(), p)).collect(),
            Some(ae) => {
                if e.is_empty() {
                    return vec![];
                }
                let flat: Vec<f32> = e.iter().flatten().copied().collect();
                self.nearest(&Tensor::from_slice(&flat).view([-1, self.k as i64]))
                    .into_iter()
                    .map(|i| ae.allocations[i].clone())
                    .collect()
            }
        }
    }

    /// Policy-space points of allocations of this side `[B][k]` (autoencoder: the normalised
    /// code; coordinates: the cell centres).
    pub fn encode(&self, allocations: &[SideCells]) -> Vec<Vec<f32>> {
        let n = self.game.n();
        if self.representation == Representation::Cells {
            return allocations.iter().map(|a| a.iter().map(|c| (c.row * n + c.col) as f32).collect()).collect();
        }
        match &self.ae {
            None => allocations
                .iter()
                .map(|a| a.iter().flat_map(|c| [centre(c.row, n), centre(c.col, n)]).collect())
                .collect(),
            Some(ae) => {
                if allocations.is_empty() {
                    return vec![];
                }
                let x = inputs(&self.game, self.side, allocations);
                let u = tch::no_grad(|| (ae.enc.forward(&x).tanh() - ae.mid.unsqueeze(0)) / ae.half.unsqueeze(0));
                let flat: Vec<f32> = Vec::try_from(u.flatten(0, -1)).unwrap_or_default();
                flat.chunks(self.k).map(<[f32]>::to_vec).collect()
            }
        }
    }

    /// Indices of the nearest sampled allocations to policy-space points `[B, k]` (autoencoder
    /// only; one matrix product).
    pub fn nearest(&self, queries: &Tensor) -> Vec<usize> {
        let Some(ae) = &self.ae else { return vec![] };
        tch::no_grad(|| {
            let q = queries.to_kind(Kind::Float);
            let d: Tensor = ae.norms.unsqueeze(0) - q.matmul(&ae.codes.tr()) * 2.0;
            Vec::<i64>::try_from(d.argmin(1, false)).unwrap_or_default().into_iter().map(|i| i as usize).collect()
        })
    }

    /// The same lookup by brute force (a loop over the dataset), for tests.
    pub fn nearest_brute(&self, query: &[f32]) -> usize {
        let Some(ae) = &self.ae else { return 0 };
        let codes: Vec<f32> = Vec::try_from(ae.codes.flatten(0, -1)).unwrap_or_default();
        let mut best = (f32::INFINITY, 0);
        for (i, c) in codes.chunks(self.k).enumerate() {
            let d: f32 = c.iter().zip(query).map(|(a, b)| (a - b) * (a - b)).sum();
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    /// The policy-space code of dataset entry `i` (autoencoder).
    pub fn code(&self, i: usize) -> Vec<f32> {
        self.ae.as_ref().map(|ae| Vec::try_from(ae.codes.get(i as i64)).unwrap_or_default()).unwrap_or_default()
    }

    /// Per dimension, the standard deviation of the policy-space codes (autoencoder; empty
    /// otherwise): how wide the cloud is that the policy searches.
    pub fn code_spread(&self) -> Vec<f32> {
        self.ae
            .as_ref()
            .filter(|ae| ae.allocations.len() > 1)
            .map(|ae| Vec::try_from(ae.codes.std_dim([0i64].as_slice(), true, false)).unwrap_or_default())
            .unwrap_or_default()
    }

    /// The share of the dataset's distinct allocations that are the nearest neighbour of at
    /// least one of `queries` (autoencoder; coordinates reach every allocation: 1).
    pub fn nearest_share(&self, queries: &[Vec<f32>]) -> f64 {
        let Some(ae) = &self.ae else { return 1.0 };
        let mut hit = vec![false; ae.allocations.len()];
        for chunk in queries.chunks(512) {
            let flat: Vec<f32> = chunk.iter().flatten().copied().collect();
            for i in self.nearest(&Tensor::from_slice(&flat).view([-1, self.k as i64])) {
                hit[i] = true;
            }
        }
        let distinct: std::collections::HashSet<&SideCells> = ae.allocations.iter().collect();
        let reached: std::collections::HashSet<&SideCells> =
            ae.allocations.iter().zip(&hit).filter(|(_, h)| **h).map(|(a, _)| a).collect();
        reached.len() as f64 / distinct.len().max(1) as f64
    }

    /// The share of dataset allocations that map back to themselves through encode + nearest
    /// (on the first `n`; autoencoder).
    pub fn self_recovery(&self, n: usize) -> f64 {
        let Some(ae) = &self.ae else { return 1.0 };
        let n = n.min(ae.allocations.len());
        // 200 queries at a time: a lookup's distance matrix is [queries, dataset] (2000 x 100,000
        // floats would be 0.8 GB, twice over while it is formed).
        let mut hits = 0;
        for st in (0..n).step_by(200) {
            let q = ae.codes.narrow(0, st as i64, (n - st).min(200) as i64);
            hits += self
                .nearest(&q)
                .iter()
                .enumerate()
                .filter(|(i, j)| ae.allocations[st + *i] == ae.allocations[**j])
                .count();
        }
        hits as f64 / n.max(1) as f64
    }

    /// The variance floor of a policy over this space: `base`, and for coordinates at most
    /// `(0.4 / N)^2`, so that a policy at its floor centred on a cell lands in it with probability
    /// at least 0.97 (a half cell is at least 2.5 standard deviations in each coordinate).
    pub fn min_variance(&self, base: f64) -> f64 {
        self.representation.min_variance(base, self.game.n())
    }

    /// The autoencoder's weights, if any.
    pub fn var_store(&self) -> Option<&nn::VarStore> {
        self.ae.as_ref().map(|ae| &ae.vs)
    }
}

fn inputs(game: &Game, side: Side, allocations: &[SideCells]) -> Tensor {
    let d = input_len(game, side);
    let mut buf = vec![0.0f32; allocations.len() * d];
    for (row, a) in allocations.iter().enumerate() {
        encode_input(game, side, a, &mut buf[row * d..(row + 1) * d]);
    }
    Tensor::from_slice(&buf).view([-1, d as i64])
}

/// Both sides' spaces, trained together from one config: what every algorithm of a setting
/// shares.
pub struct Embedding {
    pub config: EmbedConfig,
    pub defender: AllocationSpace,
    pub attacker: AllocationSpace,
    /// Autoencoder losses per epoch (defender, attacker; empty for coordinates).
    pub losses: (Vec<f64>, Vec<f64>),
}

impl Embedding {
    /// Builds and trains both sides (deterministic in `config.seed`).
    pub fn train(game: &Arc<Game>, config: &EmbedConfig) -> Embedding {
        let mut e = Embedding::untrained(game, config);
        e.losses = (e.defender.train(config), e.attacker.train(config));
        e
    }

    /// Both sides with untrained autoencoders (to load weights into, then `build_index`).
    pub fn untrained(game: &Arc<Game>, config: &EmbedConfig) -> Embedding {
        Embedding {
            config: config.clone(),
            defender: AllocationSpace::new(Arc::clone(game), Side::Defender, config),
            attacker: AllocationSpace::new(Arc::clone(game), Side::Attacker, config),
            losses: (vec![], vec![]),
        }
    }

    pub fn side(&self, side: Side) -> &AllocationSpace {
        match side {
            Side::Defender => &self.defender,
            Side::Attacker => &self.attacker,
        }
    }

    pub fn build_index(&mut self) {
        self.defender.build_index();
        self.attacker.build_index();
    }
}

/// Per cell, the probability that a draw of an isotropic Gaussian with standard deviation `sd`
/// centred on the policy-space point of "attacker `k` at that cell" lands on that cell for
/// attacker `k` (the other attackers at fixed far cells), estimated from `draws` draws. Row-major,
/// one vector per attacker.
pub fn attacker_reach(space: &AllocationSpace, sd: f32, draws: usize, seed: u64) -> Vec<Vec<f64>> {
    let game = &space.game;
    let (g, na) = (game.grid(), game.n_attackers());
    let mut out = Vec::new();
    for k in 0..na {
        let mut per_cell = Vec::with_capacity(g.cells());
        for i in 0..g.cells() {
            let target = g.cell(i);
            // Other attackers on distinct cells away from the target: the cells after it.
            let mut cells: SideCells = Vec::with_capacity(na);
            let mut next = i;
            for j in 0..na {
                if j == k {
                    cells.push(target);
                } else {
                    next = (next + g.cells() / 2 + 1) % g.cells();
                    while next == i || cells.contains(&g.cell(next)) {
                        next = (next + 1) % g.cells();
                    }
                    cells.push(g.cell(next));
                }
            }
            let mean = space.encode(std::slice::from_ref(&cells)).remove(0);
            let mut s = RngKey::new(seed, i as u64, k as u64, None, Purpose::Custom(110)).stream();
            let points: Vec<Vec<f32>> = (0..draws)
                .map(|_| mean.iter().map(|m| m + sd * crate::alloc::normal(&mut s) as f32).collect())
                .collect();
            let hits = space.decode(&points).iter().filter(|a| a[k] == target).count();
            per_cell.push(hits as f64 / draws.max(1) as f64);
        }
        out.push(per_cell);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn game(preset: &str, n: usize) -> Arc<Game> {
        Game::new(gsg_core::Scenario::preset(preset).unwrap(), gsg_core::DensityMap::random(n, 0)).unwrap()
    }

    fn space(side: Side, samples: usize, scale: CodeScale) -> AllocationSpace {
        let cfg = EmbedConfig {
            samples,
            epochs: 3,
            defender: Representation::Autoencoder,
            attacker: Representation::Autoencoder,
            scale,
            ..EmbedConfig::default()
        };
        let mut s = AllocationSpace::new(game("ms-10", 10), side, &cfg);
        s.train(&cfg);
        s
    }

    #[test]
    fn nearest_agrees_with_brute_force() {
        let s = space(Side::Defender, 3000, CodeScale::Spread);
        let k = s.embedding_size();
        assert_eq!(k, 30);
        let q = {
            let _rng = crate::torch_rng::hold();
            Tensor::randn([64, k as i64], (Kind::Float, Device::Cpu)).tanh()
        };
        let fast = s.nearest(&q);
        let qv: Vec<f32> = Vec::try_from(q.flatten(0, -1)).unwrap();
        let mut disagreements = 0;
        for (i, &j) in fast.iter().enumerate() {
            let b = s.nearest_brute(&qv[i * k..(i + 1) * k]);
            if b != j {
                // Only a float tie may differ: both must be equally near.
                let d = |x: usize| -> f32 {
                    s.code(x).iter().zip(&qv[i * k..(i + 1) * k]).map(|(a, b)| (a - b) * (a - b)).sum()
                };
                assert!((d(b) - d(j)).abs() < 1e-4, "query {i}: fast {j} ({}) vs brute {b} ({})", d(j), d(b));
                disagreements += 1;
            }
        }
        assert!(disagreements <= 2);
    }

    #[test]
    fn samples_are_valid_allocations_and_training_reduces_loss() {
        let g = game("ms-10", 10);
        let cfg = EmbedConfig { samples: 4000, epochs: 4, attacker: Representation::Autoencoder, ..Default::default() };
        let mut s = AllocationSpace::new(g.clone(), Side::Attacker, &cfg);
        assert_eq!(s.embedding_size(), 4);
        for a in &s.ae.as_ref().unwrap().allocations[..50] {
            assert_eq!(a.len(), 2);
            assert_ne!(a[0], a[1]);
        }
        let losses = s.train(&cfg);
        assert!(losses.last().unwrap() < &losses[0], "{losses:?}");
        let d = space(Side::Defender, 4000, CodeScale::Spread);
        for a in &d.ae.as_ref().unwrap().allocations[..50] {
            let mut cells = a.clone();
            cells.sort();
            cells.dedup();
            assert_eq!(cells.len(), 5, "defender cells distinct");
        }
    }

    #[test]
    fn spread_codes_fill_the_policy_box_and_encode_is_the_index() {
        let s = space(Side::Defender, 3000, CodeScale::Spread);
        let ae = s.ae.as_ref().unwrap();
        let (hi, lo) = (ae.codes.max().double_value(&[]), ae.codes.min().double_value(&[]));
        assert!(hi < 1.0 && lo > -1.0 && hi > 0.9 && lo < -0.9, "codes in [{lo}, {hi}]");
        // encode() of a dataset allocation is its index code, so it maps back to itself.
        let a = ae.allocations[..20].to_vec();
        let e = s.encode(&a);
        for (i, p) in e.iter().enumerate() {
            let c = s.code(i);
            assert!(p.iter().zip(&c).all(|(x, y)| (x - y).abs() < 1e-5));
        }
        assert!(s.self_recovery(500) > 0.99, "{}", s.self_recovery(500));
    }

    /// A broad policy's draws (as many as the dataset holds, `N(0, 0.5 I)`: the actor's initial
    /// variance) reach at least 40% of the distinct sampled defender allocations with spread
    /// codes (draws of the dataset itself would reach 1 - 1/e = 63%); raw codes reach fewer
    /// (their draws land on the hull of a small cloud). Measured 0.60 and 0.50.
    #[test]
    fn spread_codes_reach_a_broad_share_of_the_dataset() {
        let share = |scale| {
            let s = space(Side::Defender, 5000, scale);
            let mut st = RngKey::new(7, 0, 0, None, Purpose::Custom(130)).stream();
            let q: Vec<Vec<f32>> = (0..5000)
                .map(|_| {
                    (0..s.embedding_size()).map(|_| 0.5f32.sqrt() * crate::alloc::normal(&mut st) as f32).collect()
                })
                .collect();
            s.nearest_share(&q)
        };
        let (spread, raw) = (share(CodeScale::Spread), share(CodeScale::Raw));
        assert!(spread >= 0.4 && spread > raw + 0.05, "spread {spread}, raw {raw}");
    }

    #[test]
    fn coordinates_round_trip_and_stay_distinct() {
        for n in [10, 15] {
            for i in 0..n {
                assert_eq!(coordinate_index(centre(i, n), n), i);
            }
            assert_eq!(coordinate_index(-3.0, n), 0);
            assert_eq!(coordinate_index(3.0, n), n - 1);
            assert_eq!(coordinate_index(f32::NAN, n), 0);
        }
        // Two agents on one point: the second gets the nearest free cell.
        let c = decode_coordinates(10, &[centre(4, 10), centre(4, 10), centre(4, 10), centre(4, 10) + 0.05]);
        assert_eq!(c[0], Cell::new(4, 4));
        assert_eq!(c[1], Cell::new(4, 5));
        let g = game("ss-15", 15);
        let s = AllocationSpace::new(
            g.clone(),
            Side::Defender,
            &EmbedConfig { defender: Representation::Coordinates, ..Default::default() },
        );
        assert_eq!(s.embedding_size(), 10);
        let a = sample_allocations(&g, Side::Defender, 50, 3);
        assert_eq!(s.decode(&s.encode(&a)), a);
    }

    /// Every attacker start cell is reachable: at the policy's variance floor, centred on a
    /// cell, the attacker lands on it with probability at least 0.9 (coordinates, both grids,
    /// one and two attackers).
    #[test]
    fn every_attacker_cell_is_reachable_at_the_minimum_std() {
        let floor = crate::alloc::AllocConfig::default().min_variance;
        for (preset, n) in [("ss-10", 10), ("ms-15", 15)] {
            let g = game(preset, n);
            let s = AllocationSpace::new(g.clone(), Side::Attacker, &EmbedConfig::default());
            let sd = s.min_variance(floor).sqrt() as f32;
            for (k, reach) in attacker_reach(&s, sd, 1000, 1).iter().enumerate() {
                let (worst, at) =
                    reach.iter().enumerate().map(|(i, &p)| (p, i)).fold((2.0, 0), |a, b| if b.0 < a.0 { b } else { a });
                assert!(worst >= 0.9, "{preset}: attacker {k} reaches cell {at} with p = {worst}");
            }
        }
    }
}
