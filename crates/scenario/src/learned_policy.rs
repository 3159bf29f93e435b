//! Serving a learned allocation policy (`alloc_manifest.json`, format 2, written by `gsg train
//! alloc`) without libtorch: every process that serves one — `gsg simulate`, `gsg eval`, the
//! allocator node on either binary — draws its deployments here (CombSGPO §4.1: a Gaussian
//! actor over the embedding, whose draw maps back to the nearest sampled allocation).
//!
//! The actors' input is the park's density, fixed for a policy, so each actor is computed once
//! at load: a Gaussian's mean and standard deviation, or a categorical actor's probabilities.
//! The autoencoder's codes of its sampled allocations are computed once too (each allocation
//! vector holds a few ones: its code is a sum of encoder columns) and kept as one byte per
//! dimension in an exact index (`policy_space::CodeIndex`), which asks for the full `f32` codes of
//! the few candidates it re-checks: they are computed again from the allocation's cells (5 MB
//! held for 100,000 50-d codes instead of 20 MB). All arithmetic is plain IEEE `f32` in a fixed
//! order and the nearest code is found exactly (the scan `policy_space::nearest` would find),
//! so a draw is the same in every process and on every machine. Only the fields serving needs
//! are read; the file's format is gsg-learn's `AllocManifest`.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use gsg_core::policy_space::{
    CodeIndex, CodeScale, Representation, decode_cells, decode_coordinates, draw_cells, draw_gaussian, input_indices,
    input_len, sample_allocation, serving_stream,
};
use gsg_core::{Allocation, DeploymentPolicy, Game, Scenario, Side, SideCells, side_cells};
use serde::Deserialize;

use crate::deployment::DeploymentError;
use crate::weights::{Digest, Weights, read_checked, take};

/// The manifest of a learned allocation policy folder.
pub const MANIFEST_FILE: &str = "alloc_manifest.json";

#[derive(Deserialize)]
struct Manifest {
    format: String,
    format_version: u32,
    algo: String,
    scenario: Scenario,
    config: Config,
    embed: Embed,
    embedding: Option<EmbeddingSection>,
    files: Vec<WeightFile>,
}

#[derive(Deserialize)]
struct Config {
    min_variance: f64,
}

#[derive(Deserialize)]
struct Embed {
    samples: usize,
    seed: u64,
    defender: Representation,
    attacker: Representation,
    scale: CodeScale,
}

#[derive(Deserialize)]
struct EmbeddingSection {
    files: Vec<WeightFile>,
}

#[derive(Deserialize)]
struct WeightFile {
    name: String,
    file: String,
    bytes: u64,
    sha256: Option<String>,
}

/// A weight file's tensors by name.
type Tensors = BTreeMap<String, Weights>;

/// What an actor is once its fixed input has been through it.
enum Actor {
    Gaussian {
        mean: Vec<f32>,
        sd: Vec<f32>,
    },
    /// Agent-major probabilities over cells.
    Categorical {
        probs: Vec<f32>,
        agents: usize,
        cells: usize,
    },
}

/// Where a draw maps back to cells.
enum Space {
    Coordinates,
    Cells,
    /// The sampled allocations as cell indices (`agents` per allocation), the index of their
    /// codes and the encoder that computes a code again.
    Autoencoder {
        cells: Vec<u32>,
        agents: usize,
        index: CodeIndex,
        encoder: Encoder,
    },
}

/// The encoder of an embedding: an allocation's code `tanh(b + W x)` (the ones' columns of `x`
/// summed in index order), then scaled per dimension (`CodeScale::Spread`: `(c - mid) / half`).
struct Encoder {
    w: Vec<f32>,
    b: Vec<f32>,
    d: usize,
    spread: Option<(Vec<f32>, Vec<f32>)>,
}

impl Encoder {
    fn k(&self) -> usize {
        self.b.len()
    }

    /// `tanh(b + W x)` for the allocation vector whose ones are at the sorted `ones`.
    fn raw(&self, ones: &[usize], out: &mut [f32]) {
        for (o, c) in out.iter_mut().enumerate() {
            let mut acc = 0.0f32;
            for &j in ones {
                acc += self.w[o * self.d + j];
            }
            *c = (self.b[o] + acc).tanh();
        }
    }

    /// A raw code value of dimension `o` as served.
    fn scaled(&self, o: usize, c: f32) -> f32 {
        match &self.spread {
            Some((mid, half)) => (c - mid[o]) / half[o],
            None => c,
        }
    }

    /// The served code of the allocation `cells` (cell indices).
    fn code(&self, game: &Game, side: Side, cells: &[u32], ones: &mut Vec<usize>, out: &mut [f32]) {
        let g = game.grid();
        let a: Vec<_> = cells.iter().map(|&c| g.cell(c as usize)).collect();
        ones.clear();
        ones.extend(input_indices(game, side, &a));
        ones.sort_unstable();
        self.raw(ones, out);
        for (o, c) in out.iter_mut().enumerate() {
            *c = self.scaled(o, *c);
        }
    }
}

struct Served {
    actor: Actor,
    space: Space,
}

/// A learned allocation policy ready to serve.
pub struct LearnedPolicy {
    game: Arc<Game>,
    defender: Served,
    attacker: Served,
    uniform_defender: bool,
    describe: String,
    trained: Scenario,
}

fn dense(w: &[f32], b: &[f32], x: &[f32]) -> Vec<f32> {
    // out[o] = b[o] + sum_i w[o][i] x[i], summed in input order.
    b.iter()
        .enumerate()
        .map(|(o, &bo)| {
            let row = &w[o * x.len()..(o + 1) * x.len()];
            let mut acc = 0.0f32;
            for (wi, xi) in row.iter().zip(x) {
                acc += wi * xi;
            }
            bo + acc
        })
        .collect()
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

impl LearnedPolicy {
    /// Reads and checks `dir` for `game`: every weight file's size and SHA-256, every shape,
    /// the park and agents it was trained for; all or nothing, errors naming the file.
    pub fn load(dir: &Path, game: &Arc<Game>) -> Result<LearnedPolicy, DeploymentError> {
        let mpath = dir.join(MANIFEST_FILE);
        let err = |path: &Path, message: String| DeploymentError { path: path.to_path_buf(), message };
        let text = std::fs::read_to_string(&mpath).map_err(|e| err(&mpath, format!("cannot read: {e}")))?;
        let m: Manifest =
            serde_json::from_str(&text).map_err(|e| err(&mpath, format!("not a valid allocation manifest: {e}")))?;
        if m.format != "gsg-alloc-policy" || m.format_version != 2 {
            return Err(err(
                &mpath,
                format!(
                    "format {:?} version {}: served are format 2 policies (`gsg train alloc` since 2026-12-16)",
                    m.format, m.format_version
                ),
            ));
        }
        if let Some(message) = m.scenario.trained_mismatch(game.scenario()) {
            return Err(err(&mpath, message));
        }
        let section = m.embedding.as_ref().ok_or_else(|| err(&mpath, "no embedding section".into()))?;
        let read = |name: &str| -> Result<Option<(Tensors, std::path::PathBuf)>, DeploymentError> {
            let Some(f) = m.files.iter().chain(&section.files).find(|f| f.name == name) else { return Ok(None) };
            let path = dir.join(&f.file);
            let sha = f.sha256.as_deref().ok_or_else(|| err(&mpath, format!("{}: no sha256 listed", f.file)))?;
            let t = read_checked(&path, f.bytes, Digest::Sha256(sha)).map_err(DeploymentError::from)?;
            Ok(Some((t, path)))
        };
        let need = |name: &str| read(name)?.ok_or_else(|| err(&mpath, format!("no {name} weights listed")));
        let uniform_defender = m.algo == "random";
        let mut sides = Vec::new();
        for side in Side::BOTH {
            let repr = match side {
                Side::Defender => m.embed.defender,
                Side::Attacker => m.embed.attacker,
            };
            let agents = side.agents(game);
            let space = match repr {
                Representation::Coordinates => Space::Coordinates,
                Representation::Cells => Space::Cells,
                Representation::Autoencoder => {
                    let (t, path) = need(&format!("{}_embedding", side.name()))?;
                    let d = input_len(game, side);
                    let k = t.get("encoder.bias").map_or(0, |b| b.values.len());
                    let w = take(&t, "encoder.weight", &[k, d], &path).map_err(DeploymentError::from)?;
                    let b = take(&t, "encoder.bias", &[k], &path).map_err(DeploymentError::from)?;
                    let encoder = Encoder { w: w.to_vec(), b: b.to_vec(), d, spread: None };
                    let (cells, index, encoder) =
                        dataset(game, side, m.embed.samples, m.embed.seed, encoder, m.embed.scale);
                    Space::Autoencoder { cells, agents, index, encoder }
                }
            };
            let k = match &space {
                Space::Coordinates => 2 * agents,
                Space::Cells => agents,
                Space::Autoencoder { encoder, .. } => encoder.k(),
            };
            let (t, path) = need(&format!("{}_actor", side.name()))?;
            let shape = DeploymentError::from;
            let x = game.density_f32();
            let hidden = t.get("fc.bias").map_or(0, |b| b.values.len());
            let h: Vec<f32> = dense(
                take(&t, "fc.weight", &[hidden, x.len()], &path).map_err(shape)?,
                take(&t, "fc.bias", &[hidden], &path).map_err(shape)?,
                x,
            )
            .into_iter()
            .map(f32::tanh)
            .collect();
            let actor = if repr == Representation::Cells {
                let cells = game.cells();
                let logits = dense(
                    take(&t, "logits.weight", &[agents * cells, hidden], &path).map_err(shape)?,
                    take(&t, "logits.bias", &[agents * cells], &path).map_err(shape)?,
                    &h,
                );
                Actor::Categorical { probs: softmax_rows(&logits, cells), agents, cells }
            } else {
                let head = |name: &str| -> Result<Vec<f32>, DeploymentError> {
                    Ok(dense(
                        take(&t, &format!("{name}.weight"), &[k, hidden], &path).map_err(shape)?,
                        take(&t, &format!("{name}.bias"), &[k], &path).map_err(shape)?,
                        &h,
                    ))
                };
                let floor = repr.min_variance(m.config.min_variance, game.n()) as f32;
                let mean = head("mean")?.into_iter().map(f32::tanh).collect();
                let sd = head("var")?.into_iter().map(|v| sigmoid(v).max(floor).sqrt()).collect();
                Actor::Gaussian { mean, sd }
            };
            sides.push(Served { actor, space });
        }
        let attacker = sides.pop().expect("two sides");
        let defender = sides.pop().expect("two sides");
        Ok(LearnedPolicy {
            game: Arc::clone(game),
            defender,
            attacker,
            uniform_defender,
            describe: format!("learned allocation policy {} ({})", dir.display(), m.algo),
            trained: m.scenario,
        })
    }

    /// The scenario the policy was trained on.
    pub fn trained(&self) -> &Scenario {
        &self.trained
    }

    /// The Random baseline: the defender deploys uniformly (its actor is never used).
    pub fn uniform_defender(&self) -> bool {
        self.uniform_defender
    }

    /// The actor's draw for `side`, `(seed, episode)`, in policy space.
    pub fn draw(&self, side: Side, seed: u64, episode: u64) -> Vec<f32> {
        let mut s = serving_stream(seed, episode, side);
        match &self.served(side).actor {
            Actor::Gaussian { mean, sd } => draw_gaussian(mean, sd, &mut s),
            Actor::Categorical { probs, agents, cells } => draw_cells(probs, *agents, *cells, &mut s),
        }
    }

    fn served(&self, side: Side) -> &Served {
        match side {
            Side::Defender => &self.defender,
            Side::Attacker => &self.attacker,
        }
    }
}

impl DeploymentPolicy for LearnedPolicy {
    fn sample(&self, side: Side, seed: u64, episode: u64) -> SideCells {
        if side == Side::Defender && self.uniform_defender {
            let mut s = serving_stream(seed, episode, side);
            return side_cells(Allocation::uniform(&self.game, s.next_u64(), episode), side);
        }
        let e = self.draw(side, seed, episode);
        let n = self.game.n();
        match &self.served(side).space {
            Space::Coordinates => decode_coordinates(n, &e),
            Space::Cells => decode_cells(n, &e),
            Space::Autoencoder { cells, agents, index, encoder } => {
                let mut ones = Vec::new();
                let of = |i: usize| &cells[i * agents..(i + 1) * agents];
                let i = index.nearest(&e, |i, out| encoder.code(&self.game, side, of(i), &mut ones, out));
                let g = self.game.grid();
                cells[i * agents..(i + 1) * agents].iter().map(|&c| g.cell(c as usize)).collect()
            }
        }
    }

    fn describe(&self) -> String {
        self.describe.clone()
    }
}

/// The autoencoder's dataset, `samples` allocations drawn as in training (`sample_allocation`),
/// as cell indices, the index of their policy-space codes (`Encoder`) and the encoder with its
/// per-dimension scale (`CodeScale::Spread`: from each dimension's least and greatest raw code).
/// Two passes, one allocation at a time: the raw codes' ranges, then the scaled codes into the
/// index; no list of allocations or codes is held.
fn dataset(
    game: &Game,
    side: Side,
    samples: usize,
    seed: u64,
    mut encoder: Encoder,
    scale: CodeScale,
) -> (Vec<u32>, CodeIndex, Encoder) {
    let (k, g, m) = (encoder.k(), game.grid(), samples);
    let mut cells = Vec::with_capacity(m * side.agents(game));
    let (mut hi, mut lo) = (vec![f32::NEG_INFINITY; k], vec![f32::INFINITY; k]);
    let (mut ones, mut code) = (Vec::new(), vec![0.0f32; k]);
    for i in 0..m {
        let a = sample_allocation(game, side, seed, i as u64);
        cells.extend(a.iter().map(|c| g.index(*c) as u32));
        ones.clear();
        ones.extend(input_indices(game, side, &a));
        ones.sort_unstable();
        encoder.raw(&ones, &mut code);
        for o in 0..k {
            hi[o] = hi[o].max(code[o]);
            lo[o] = lo[o].min(code[o]);
        }
    }
    if scale == CodeScale::Spread && m > 0 {
        let (mid, half): (Vec<f32>, Vec<f32>) =
            hi.iter().zip(&lo).map(|(&hi, &lo)| ((hi + lo) * 0.5, ((hi - lo) * 0.5 * 1.05).max(1e-6))).unzip();
        encoder.spread = Some((mid, half));
    }
    // Scaling is monotone in each dimension, so the largest |code| is at a range's end.
    let top = (0..k).fold(0.0f32, |t, o| t.max(encoder.scaled(o, hi[o]).abs()).max(encoder.scaled(o, lo[o]).abs()));
    let mut index = CodeIndex::empty(m, k, if m > 0 { top } else { 0.0 });
    let agents = side.agents(game);
    for i in 0..m {
        encoder.code(game, side, &cells[i * agents..(i + 1) * agents], &mut ones, &mut code);
        index.put(i, &code);
    }
    (cells, index, encoder)
}

/// Row-wise `exp(log_softmax)` of `logits` in rows of `cells`.
fn softmax_rows(logits: &[f32], cells: usize) -> Vec<f32> {
    logits
        .chunks_exact(cells)
        .flat_map(|row| {
            let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let sum: f32 = row.iter().map(|&x| (x - max).exp()).sum();
            let log_sum = sum.ln();
            row.iter().map(move |&x| (x - max - log_sum).exp())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn shipped(algo: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies/alloc/ss-10").join(algo).join("seed-0")
    }

    fn game(name: &str) -> Arc<Game> {
        crate::load(name).unwrap().game
    }

    /// A copy of a shipped folder to break.
    fn copy(algo: &str, tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("gsg-learned-policy-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        for f in std::fs::read_dir(shipped(algo)).unwrap().flatten() {
            std::fs::copy(f.path(), d.join(f.file_name())).unwrap();
        }
        d
    }

    #[test]
    fn serves_valid_keyed_deployments() {
        let g = game("ss-10");
        let p = LearnedPolicy::load(&shipped("copo"), &g).unwrap();
        assert!(!p.uniform_defender() && p.describe().contains("(copo)"));
        for side in Side::BOTH {
            let draws: Vec<SideCells> = (0..20).map(|e| p.sample(side, 3, e)).collect();
            for (e, d) in draws.iter().enumerate() {
                assert_eq!(d.len(), side.agents(&g));
                let mut u = d.clone();
                u.sort();
                u.dedup();
                assert_eq!(u.len(), d.len(), "{side:?} episode {e}: two agents on a cell");
                assert_eq!(d, &p.sample(side, 3, e as u64), "not keyed by (seed, episode)");
            }
            // A policy-space draw varies with the episode.
            assert_ne!(p.draw(side, 3, 0), p.draw(side, 3, 1));
        }
        // The Random baseline's defender is uniform; its attacker is learned.
        let r = LearnedPolicy::load(&shipped("random"), &g).unwrap();
        assert!(r.uniform_defender());
        let mut s = serving_stream(3, 4, Side::Defender);
        assert_eq!(
            r.sample(Side::Defender, 3, 4),
            side_cells(Allocation::uniform(&g, s.next_u64(), 4), Side::Defender)
        );
    }

    #[test]
    fn refuses_broken_or_foreign_folders_naming_the_file() {
        let msg = |r: Result<LearnedPolicy, DeploymentError>| r.err().expect("refused").to_string();
        // Another park.
        let e = msg(LearnedPolicy::load(&shipped("copo"), &game("ss-15")));
        assert!(e.contains(MANIFEST_FILE) && e.contains("trained on ss-10"), "{e}");
        // A truncated weight file.
        let d = copy("copo", "truncated");
        let actor = d.join("defender_actor.safetensors");
        let bytes = std::fs::read(&actor).unwrap();
        std::fs::write(&actor, &bytes[..bytes.len() / 2]).unwrap();
        let e = msg(LearnedPolicy::load(&d, &game("ss-10")));
        assert!(e.contains("defender_actor.safetensors") && e.contains("bytes"), "{e}");
        // A format 1 manifest, and one that is not JSON.
        let d = copy("copo", "format");
        let m = d.join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&m).unwrap();
        std::fs::write(&m, text.replace("\"format_version\": 2", "\"format_version\": 1")).unwrap();
        let e = msg(LearnedPolicy::load(&d, &game("ss-10")));
        assert!(e.contains(MANIFEST_FILE) && e.contains("version 1"), "{e}");
        std::fs::write(&m, "{ not json").unwrap();
        let e = msg(LearnedPolicy::load(&d, &game("ss-10")));
        assert!(e.contains(MANIFEST_FILE) && e.contains("not a valid allocation manifest"), "{e}");
        for tag in ["truncated", "format"] {
            let _ = std::fs::remove_dir_all(
                std::env::temp_dir().join(format!("gsg-learned-policy-{tag}-{}", std::process::id())),
            );
        }
    }
}
