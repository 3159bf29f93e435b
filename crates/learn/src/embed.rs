//! Allocation embeddings (CombSGPO, AAMAS 2021, §4.3 and supplementary): a side's allocations
//! are sampled (100,000 by default), encoded as occupancy vectors, and compressed by an
//! autoencoder of two dense layers, `e = tanh(W1 x + b1)`, `x' = W2 e + b2` (MSE). An embedding
//! maps back to the nearest sampled allocation by L2 distance between encoded vectors; the
//! lookup is one batched matrix product (`|q|^2 - 2 q E^T + |E|^2`), not a loop.

use std::sync::Arc;

use gsg_core::rng::{Purpose, RngKey};
use gsg_core::{Allocation, Cell, Game};
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module, OptimizerConfig};
use tch::{Device, Kind, Reduction, Tensor};

/// Which side an allocation belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Defender,
    Attacker,
}

impl Side {
    pub const fn name(self) -> &'static str {
        match self {
            Side::Defender => "defender",
            Side::Attacker => "attacker",
        }
    }
    const fn code(self) -> u32 {
        match self {
            Side::Defender => 101,
            Side::Attacker => 102,
        }
    }
}

/// Autoencoder and dataset settings of one side (saved with every allocation policy).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EmbedConfig {
    /// Sampled allocations.
    pub samples: usize,
    /// Embedding size; `None`: defender 30 (N < 15) / 50 (N >= 15), attacker 2 per attacker.
    pub size: Option<usize>,
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    pub seed: u64,
}

impl Default for EmbedConfig {
    fn default() -> Self {
        EmbedConfig { samples: 100_000, size: None, epochs: 10, batch_size: 256, lr: 1e-3, seed: 0 }
    }
}

impl EmbedConfig {
    pub fn embedding_size(&self, game: &Game, side: Side) -> usize {
        self.size.unwrap_or(match side {
            Side::Defender if game.n() >= 15 => 50,
            Side::Defender => 30,
            Side::Attacker => 2 * game.n_attackers(),
        })
    }
}

/// One side's cells of an allocation: drones then rangers, or attackers.
pub type SideCells = Vec<Cell>;

/// The input vector of a side's allocation: defender `[drone occupancy; ranger occupancy]`
/// (`2 N^2`), attacker occupancy (`N^2`).
pub fn input_len(game: &Game, side: Side) -> usize {
    match side {
        Side::Defender => 2 * game.cells(),
        Side::Attacker => game.cells(),
    }
}

pub fn encode_input(game: &Game, side: Side, cells: &[Cell], out: &mut [f32]) {
    out.fill(0.0);
    let g = game.grid();
    for (k, c) in cells.iter().enumerate() {
        let offset = if side == Side::Defender && k >= game.n_drones() { game.cells() } else { 0 };
        out[offset + g.index(*c)] += 1.0;
    }
}

/// Uniformly sampled allocations of one side (deterministic in `seed`).
pub fn sample_allocations(game: &Game, side: Side, samples: usize, seed: u64) -> Vec<SideCells> {
    (0..samples as u64)
        .map(|i| {
            let a = Allocation::uniform(game, RngKey::new(seed, i, 0, None, Purpose::Custom(side.code())).hash(), 0);
            match side {
                Side::Defender => a.drones.into_iter().chain(a.rangers).collect(),
                Side::Attacker => a.attackers,
            }
        })
        .collect()
}

/// The trained autoencoder of one side with its nearest-allocation index.
pub struct AllocationSpace {
    pub side: Side,
    pub game: Arc<Game>,
    pub config: EmbedConfig,
    pub vs: nn::VarStore,
    enc: nn::Linear,
    dec: nn::Linear,
    pub allocations: Vec<SideCells>,
    /// Encoded vectors of every sampled allocation `[M, k]` and their squared norms `[M]`.
    codes: Tensor,
    norms: Tensor,
}

impl AllocationSpace {
    /// Builds the layers (untrained) and samples the dataset.
    pub fn new(game: Arc<Game>, side: Side, config: EmbedConfig) -> AllocationSpace {
        let vs = nn::VarStore::new(Device::Cpu);
        let k = config.embedding_size(&game, side) as i64;
        let d = input_len(&game, side) as i64;
        let enc = nn::linear(vs.root() / "encoder", d, k, Default::default());
        let dec = nn::linear(vs.root() / "decoder", k, d, Default::default());
        let allocations = sample_allocations(&game, side, config.samples, config.seed);
        AllocationSpace {
            side,
            game,
            config,
            vs,
            enc,
            dec,
            allocations,
            codes: Tensor::zeros([0], (Kind::Float, Device::Cpu)),
            norms: Tensor::zeros([0], (Kind::Float, Device::Cpu)),
        }
    }

    pub fn embedding_size(&self) -> usize {
        self.config.embedding_size(&self.game, self.side)
    }

    fn inputs(&self, range: std::ops::Range<usize>) -> Tensor {
        let d = input_len(&self.game, self.side);
        let mut buf = vec![0.0f32; range.len() * d];
        for (row, i) in range.enumerate() {
            encode_input(&self.game, self.side, &self.allocations[i], &mut buf[row * d..(row + 1) * d]);
        }
        Tensor::from_slice(&buf).view([-1, d as i64])
    }

    /// `tanh(W1 x + b1)` for inputs `[B, d]`.
    pub fn encode(&self, x: &Tensor) -> Tensor {
        self.enc.forward(x).tanh()
    }

    /// Trains the autoencoder; returns the mean reconstruction loss of each epoch. Then builds
    /// the index.
    pub fn train(&mut self) -> Vec<f64> {
        let m = self.allocations.len();
        let mut opt = match nn::Adam::default().build(&self.vs, self.config.lr) {
            Ok(o) => o,
            Err(_) => return vec![],
        };
        let bs = self.config.batch_size.max(1);
        let mut losses = Vec::new();
        for epoch in 0..self.config.epochs {
            // A deterministic shuffle of batch order.
            let mut starts: Vec<usize> = (0..m).step_by(bs).collect();
            let mut s =
                RngKey::new(self.config.seed, epoch as u64, 0, None, Purpose::Custom(self.side.code() + 10)).stream();
            for i in (1..starts.len()).rev() {
                starts.swap(i, s.below(i + 1));
            }
            let (mut sum, mut count) = (0.0, 0usize);
            for st in starts {
                let x = self.inputs(st..(st + bs).min(m));
                let y = self.dec.forward(&self.encode(&x));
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

    /// Encodes every sampled allocation (after training or loading).
    pub fn build_index(&mut self) {
        let m = self.allocations.len();
        let mut parts = Vec::new();
        tch::no_grad(|| {
            for st in (0..m).step_by(4096) {
                parts.push(self.encode(&self.inputs(st..(st + 4096).min(m))));
            }
        });
        self.codes = if parts.is_empty() {
            Tensor::zeros([0, self.embedding_size() as i64], (Kind::Float, Device::Cpu))
        } else {
            Tensor::cat(&parts, 0)
        };
        self.norms = self.codes.pow_tensor_scalar(2).sum_dim_intlist([1i64].as_slice(), false, Kind::Float);
    }

    /// Indices of the nearest sampled allocations to embeddings `[B, k]` (one matrix product).
    pub fn nearest(&self, queries: &Tensor) -> Vec<usize> {
        tch::no_grad(|| {
            let q = queries.to_kind(Kind::Float);
            let d: Tensor = self.norms.unsqueeze(0) - q.matmul(&self.codes.tr()) * 2.0;
            Vec::<i64>::try_from(d.argmin(1, false)).unwrap_or_default().into_iter().map(|i| i as usize).collect()
        })
    }

    /// The same lookup by brute force (a loop over the dataset), for tests.
    pub fn nearest_brute(&self, query: &[f32]) -> usize {
        let codes: Vec<f32> = Vec::try_from(self.codes.flatten(0, -1)).unwrap_or_default();
        let k = query.len();
        let mut best = (f32::INFINITY, 0);
        for (i, c) in codes.chunks(k).enumerate() {
            let d: f32 = c.iter().zip(query).map(|(a, b)| (a - b) * (a - b)).sum();
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    /// The encoded vector of dataset entry `i`.
    pub fn code(&self, i: usize) -> Vec<f32> {
        Vec::try_from(self.codes.get(i as i64)).unwrap_or_default()
    }

    /// Encodes arbitrary allocations of this side `[B, k]`.
    pub fn embed(&self, allocations: &[SideCells]) -> Tensor {
        let d = input_len(&self.game, self.side);
        let mut buf = vec![0.0f32; allocations.len() * d];
        for (row, a) in allocations.iter().enumerate() {
            encode_input(&self.game, self.side, a, &mut buf[row * d..(row + 1) * d]);
        }
        tch::no_grad(|| self.encode(&Tensor::from_slice(&buf).view([-1, d as i64])))
    }

    /// Mean reconstruction error and the share of dataset allocations that map back to
    /// themselves through encode + nearest (on the first `n`).
    pub fn self_recovery(&self, n: usize) -> f64 {
        let n = n.min(self.allocations.len());
        let q = self.codes.narrow(0, 0, n as i64);
        let hits =
            self.nearest(&q).iter().enumerate().filter(|(i, j)| self.allocations[*i] == self.allocations[**j]).count();
        hits as f64 / n.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn space(side: Side, samples: usize) -> AllocationSpace {
        let game =
            Game::new(gsg_core::Scenario::preset("ms-10").unwrap(), gsg_core::DensityMap::random(10, 0)).unwrap();
        let cfg = EmbedConfig { samples, epochs: 3, ..EmbedConfig::default() };
        let mut s = AllocationSpace::new(game, side, cfg);
        s.train();
        s
    }

    #[test]
    fn nearest_agrees_with_brute_force() {
        let s = space(Side::Defender, 3000);
        let k = s.embedding_size();
        assert_eq!(k, 30);
        let q = Tensor::randn([64, k as i64], (Kind::Float, Device::Cpu)).tanh();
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
        let game =
            Game::new(gsg_core::Scenario::preset("ms-10").unwrap(), gsg_core::DensityMap::random(10, 0)).unwrap();
        let cfg = EmbedConfig { samples: 4000, epochs: 4, ..EmbedConfig::default() };
        let mut s = AllocationSpace::new(game.clone(), Side::Attacker, cfg);
        assert_eq!(s.embedding_size(), 4);
        for a in &s.allocations[..50] {
            assert_eq!(a.len(), 2);
            assert_ne!(a[0], a[1]);
        }
        let losses = s.train();
        assert!(losses.last().unwrap() < &losses[0], "{losses:?}");
        let d = space(Side::Defender, 4000);
        for a in &d.allocations[..50] {
            let mut cells = a.clone();
            cells.sort();
            cells.dedup();
            assert_eq!(cells.len(), 5, "defender cells distinct");
        }
    }
}
