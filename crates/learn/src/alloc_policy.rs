//! Allocation policies as files, and the one inference-only type that serves them
//! ([`AllocationPolicy`]): `gsg simulate --alloc-policy`, the allocator node and `gsg eval` all
//! load a policy folder through it — a learned pair of Gaussian actors over a shared embedding
//! (coPO, PG, OptGradFP, Random) or the LP baseline's mixed strategies.
//!
//! A learned folder (format 2): `alloc_manifest.json`, the actors' and critic's weights, the
//! embedding's autoencoder weights (if any; the manifest's `embedding` lists them with its id),
//! `alloc_log.csv`, `learning_curve.png`, and `timing.json`, the only file that depends on the
//! wall clock. Every other file is a function of the run's seeds. Format 1 (before 2026-12-16):
//! the paper's raw autoencoders on both sides, FNV-1a checksums, wall times in the manifest.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use gsg_core::{Allocation, Game, Scenario};
use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::alloc::{Actor, AllocConfig, CategoricalActor, GaussianActor, density_input};
use crate::embed::{AllocationSpace, CodeScale, EmbedConfig, Embedding, Representation, Side, SideCells, side_cells};
use crate::lp::{LP_FILE, LpPolicy};
use crate::policy::{Digest, PolicyError, file_err, load_with_digest, save_sha256, sha256_hex};

/// The algorithm that produced an allocation policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AllocAlgo {
    /// Competitive policy optimisation (CombSGPO).
    Copo,
    /// Independent simultaneous REINFORCE best responses.
    Pg,
    /// Fictitious play with policy gradients and strategy memories.
    Optgradfp,
    /// Uniform defender allocation; the attacker learns a best response (REINFORCE).
    Random,
    /// The LP baseline: a sampled matrix game solved by LP, grown by double oracle.
    Lp,
}

impl AllocAlgo {
    pub const ALL: [AllocAlgo; 5] =
        [AllocAlgo::Random, AllocAlgo::Pg, AllocAlgo::Optgradfp, AllocAlgo::Lp, AllocAlgo::Copo];
    pub fn name(self) -> &'static str {
        match self {
            AllocAlgo::Copo => "copo",
            AllocAlgo::Pg => "pg",
            AllocAlgo::Optgradfp => "optgradfp",
            AllocAlgo::Random => "random",
            AllocAlgo::Lp => "lp",
        }
    }
    pub fn parse(s: &str) -> Option<AllocAlgo> {
        AllocAlgo::ALL.into_iter().find(|a| a.name() == s)
    }
}

impl std::fmt::Display for AllocAlgo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

pub const ALLOC_MANIFEST: &str = "alloc_manifest.json";
pub const ALLOC_FORMAT: &str = "gsg-alloc-policy";
pub const ALLOC_FORMAT_VERSION: u32 = 2;
pub const EMBEDDING_MANIFEST: &str = "embedding.json";
pub const EMBEDDING_FORMAT: &str = "gsg-alloc-embedding";
pub const TIMING_FILE: &str = "timing.json";

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WeightFile {
    pub name: String,
    pub file: String,
    pub bytes: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fnv1a64: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sha256: Option<String>,
}

impl WeightFile {
    fn digest(&self, manifest: &Path) -> Result<Digest<'_>, PolicyError> {
        match (&self.sha256, &self.fnv1a64) {
            (Some(h), _) => Ok(Digest::Sha256(h)),
            (None, Some(h)) => Ok(Digest::Fnv1a64(h)),
            (None, None) => Err(file_err(manifest, format!("{}: no checksum listed", self.file))),
        }
    }
}

/// What an embedding is: its config, the park it was built for, its weight files and an id
/// (SHA-256 over all of them): two policies with the same id search the same space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EmbeddingManifest {
    pub format: String,
    pub config: EmbedConfig,
    pub grid: usize,
    pub agents: gsg_core::scenario::AgentsConfig,
    pub files: Vec<WeightFile>,
    pub losses_defender: Vec<f64>,
    pub losses_attacker: Vec<f64>,
    pub id: String,
}

fn embedding_id(
    config: &EmbedConfig,
    grid: usize,
    agents: &gsg_core::scenario::AgentsConfig,
    files: &[WeightFile],
) -> String {
    let mut text = serde_json::json!({ "config": config, "grid": grid, "agents": agents }).to_string();
    for f in files {
        text.push_str(&format!("|{}:{}", f.name, f.sha256.as_deref().or(f.fnv1a64.as_deref()).unwrap_or("")));
    }
    sha256_hex(text.as_bytes())[..16].to_string()
}

/// Writes an embedding's weight files into `dir` and describes them.
pub fn write_embedding_files(e: &Embedding, game: &Game, dir: &Path) -> Result<EmbeddingManifest, PolicyError> {
    std::fs::create_dir_all(dir).map_err(|err| file_err(dir, err.to_string()))?;
    let mut files = Vec::new();
    for side in Side::BOTH {
        if let Some(vs) = e.side(side).var_store() {
            let name = format!("{}_embedding", side.name());
            let file = format!("{name}.safetensors");
            let (bytes, sha) = save_sha256(&dir.join(&file), vs)?;
            files.push(WeightFile { name, file, bytes, fnv1a64: None, sha256: Some(sha) });
        }
    }
    let agents = game.scenario().agents.clone();
    Ok(EmbeddingManifest {
        format: EMBEDDING_FORMAT.into(),
        id: embedding_id(&e.config, game.n(), &agents, &files),
        config: e.config.clone(),
        grid: game.n(),
        agents,
        files,
        losses_defender: e.losses.0.clone(),
        losses_attacker: e.losses.1.clone(),
    })
}

/// Writes a standalone embedding folder (`gsg train embed`): weights and `embedding.json`.
pub fn save_embedding(e: &Embedding, game: &Game, dir: &Path) -> Result<EmbeddingManifest, PolicyError> {
    let m = write_embedding_files(e, game, dir)?;
    write_json(&dir.join(EMBEDDING_MANIFEST), &m)?;
    Ok(m)
}

/// Loads the embedding `m` describes from the weight files in `dir`, for `game`.
pub fn load_embedding_files(
    m: &EmbeddingManifest,
    dir: &Path,
    manifest_path: &Path,
    game: &Arc<Game>,
) -> Result<Embedding, PolicyError> {
    if m.grid != game.n() || m.agents != game.scenario().agents {
        return Err(PolicyError::Mismatch {
            path: manifest_path.to_path_buf(),
            message: format!(
                "the embedding is for a {}x{} park with {:?}, the scenario {} is {}x{} with {:?}",
                m.grid,
                m.grid,
                m.agents,
                game.scenario().name,
                game.n(),
                game.n(),
                game.scenario().agents
            ),
        });
    }
    let mut e = Embedding::untrained(game, &m.config);
    for side in Side::BOTH {
        let Some(vs) = e.side(side).var_store() else { continue };
        let name = format!("{}_embedding", side.name());
        let wf = m
            .files
            .iter()
            .find(|f| f.name == name)
            .ok_or_else(|| file_err(manifest_path, format!("no {name} weights listed")))?;
        load_with_digest(&dir.join(&wf.file), wf.bytes, wf.digest(manifest_path)?, vs, &format!("the {name}"))?;
    }
    e.build_index();
    e.losses = (m.losses_defender.clone(), m.losses_attacker.clone());
    Ok(e)
}

/// Loads a standalone embedding folder.
pub fn load_embedding(dir: &Path, game: &Arc<Game>) -> Result<(Embedding, EmbeddingManifest), PolicyError> {
    let path = dir.join(EMBEDDING_MANIFEST);
    let m: EmbeddingManifest = read_json(&path, "embedding manifest")?;
    if m.format != EMBEDDING_FORMAT {
        return Err(file_err(&path, format!("format {:?}, expected {EMBEDDING_FORMAT:?}", m.format)));
    }
    let e = load_embedding_files(&m, dir, &path, game)?;
    Ok((e, m))
}

/// Training facts that do not depend on the wall clock.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AllocTrainingInfo {
    pub iterations: u64,
    /// The first iteration from which the payoff stayed within the convergence band of its
    /// final level (`alloc_train::converged_at`); format 1: the old stopping rule's iteration.
    pub converged_at: Option<u64>,
    /// Format 1 only (format 2 keeps wall times in `timing.json`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_time_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_to_converge_s: Option<f64>,
    #[serde(default)]
    pub embed_losses_defender: Vec<f64>,
    #[serde(default)]
    pub embed_losses_attacker: Vec<f64>,
}

/// `timing.json`: the wall-clock facts of a run (the one file two runs of a seed differ in).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    pub wall_time_s: f64,
    pub embedding_s: f64,
    /// Seconds of training until `converged_at` (embedding not counted), one libtorch thread.
    pub time_to_converge_s: Option<f64>,
    pub iterations_per_s: f64,
}

/// `alloc_manifest.json` of a learned allocation policy folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AllocManifest {
    pub format: String,
    pub format_version: u32,
    pub algo: AllocAlgo,
    pub scenario: Scenario,
    pub config: AllocConfig,
    pub embed: EmbedConfig,
    /// Format 2: the embedding (its files lie in the policy folder).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub embedding: Option<EmbeddingManifest>,
    pub seed: u64,
    pub files: Vec<WeightFile>,
    pub training: AllocTrainingInfo,
    /// The patrol policy folder the payoffs were simulated with (`null`: random patrol).
    pub patrol_policy: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluation: Option<serde_json::Value>,
    pub code_version: String,
}

pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), PolicyError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| file_err(path, e.to_string()))?;
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text + "\n").map_err(|e| file_err(&tmp, e.to_string()))?;
    std::fs::rename(&tmp, path).map_err(|e| file_err(path, e.to_string()))
}

pub(crate) fn read_json<T: serde::de::DeserializeOwned>(path: &Path, what: &str) -> Result<T, PolicyError> {
    let text = std::fs::read_to_string(path).map_err(|e| file_err(path, format!("cannot read the {what}: {e}")))?;
    serde_json::from_str(&text).map_err(|e| file_err(path, format!("not a valid {what}: {e}")))
}

pub fn write_alloc_manifest(dir: &Path, m: &AllocManifest) -> Result<(), PolicyError> {
    write_json(&dir.join(ALLOC_MANIFEST), m)
}

/// Reads and checks `alloc_manifest.json`; a format-1 manifest gets the paper's embedding
/// settings it was trained with.
pub fn read_alloc_manifest(dir: &Path) -> Result<AllocManifest, PolicyError> {
    let path = dir.join(ALLOC_MANIFEST);
    let mut m: AllocManifest = read_json(&path, "allocation manifest")?;
    if m.format != ALLOC_FORMAT {
        return Err(file_err(&path, format!("format {:?}, expected {ALLOC_FORMAT:?}", m.format)));
    }
    match m.format_version {
        1 => {
            // Format 1 was trained with the paper's single alpha and its raw autoencoders.
            m.config.attacker_lr = None;
            m.embed.defender = Representation::Autoencoder;
            m.embed.attacker = Representation::Autoencoder;
            m.embed.scale = CodeScale::Raw;
        }
        2 => {
            let e = m.embedding.as_ref().ok_or_else(|| file_err(&path, "format 2 without an embedding section"))?;
            if e.config != m.embed {
                return Err(file_err(&path, "the embedding section's config differs from `embed`"));
            }
        }
        v => return Err(file_err(&path, format!("format version {v}, expected 1 or {ALLOC_FORMAT_VERSION}"))),
    }
    if m.algo == AllocAlgo::Lp {
        return Err(file_err(&path, "an LP policy is an lp_policy.json, not an allocation manifest"));
    }
    Ok(m)
}

/// Reads a folder's `timing.json` (format 2) or the manifest's wall times (format 1).
pub fn read_timing(dir: &Path) -> Option<Timing> {
    if let Ok(t) = read_json::<Timing>(&dir.join(TIMING_FILE), "timing file") {
        return Some(t);
    }
    let m = read_alloc_manifest(dir).ok()?;
    Some(Timing {
        wall_time_s: m.training.wall_time_s?,
        embedding_s: 0.0,
        time_to_converge_s: m.training.time_to_converge_s,
        iterations_per_s: 0.0,
    })
}

/// Both sides' actors over one embedding: what a learned allocation policy is.
pub struct LearnedAllocation {
    pub game: Arc<Game>,
    /// The density map, the actors' input `[1, N^2]`.
    pub x: Tensor,
    pub embedding: Embedding,
    pub defender: Actor,
    pub attacker: Actor,
    /// The Random baseline: the defender deploys uniformly; its actor is never used.
    pub uniform_defender: bool,
}

impl LearnedAllocation {
    /// Fresh actors (initial weights seeded by `seed`) over `embedding`.
    pub fn new(
        game: Arc<Game>,
        config: &AllocConfig,
        embedding: Embedding,
        uniform_defender: bool,
        seed: u64,
    ) -> LearnedAllocation {
        let _rng = crate::torch_rng::seeded(seed as i64);
        let cells = game.cells();
        let actor = |space: &AllocationSpace, hidden: usize| match space.representation {
            Representation::Cells => {
                Actor::Categorical(CategoricalActor::new(cells, hidden, space.embedding_size(), cells))
            }
            _ => Actor::Gaussian(GaussianActor::new(
                cells,
                hidden,
                space.embedding_size(),
                space.min_variance(config.min_variance),
            )),
        };
        let defender = actor(&embedding.defender, config.hidden_defender(&game));
        let attacker = actor(&embedding.attacker, config.hidden_attacker);
        LearnedAllocation { x: density_input(&game), game, embedding, defender, attacker, uniform_defender }
    }

    pub fn actor(&self, side: Side) -> &Actor {
        match side {
            Side::Defender => &self.defender,
            Side::Attacker => &self.attacker,
        }
    }

    pub fn space(&self, side: Side) -> &AllocationSpace {
        self.embedding.side(side)
    }

    /// A deployment of `side` keyed by `(seed, episode)`, so that any process draws the same one.
    pub fn sample(&self, side: Side, seed: u64, episode: u64) -> SideCells {
        let mut s = gsg_core::policy_space::serving_stream(seed, episode, side);
        if side == Side::Defender && self.uniform_defender {
            return side_cells(Allocation::uniform(&self.game, s.next_u64(), episode), side);
        }
        let e = self.actor(side).sample(&self.x, 1, &mut s);
        self.space(side).decode(&e).pop().unwrap_or_default()
    }
}

/// Where a served policy's deployments come from.
pub enum PolicySource {
    /// The actors and embedding computed without libtorch (`gsg_scenario::learned_policy`, what
    /// the light node binary serves too).
    Learned(Box<gsg_scenario::learned_policy::LearnedPolicy>),
    /// The LP baseline's mixed strategies (`gsg_scenario::lp_policy`, the light binary's reader).
    Lp(Box<gsg_core::MixedDeployment>),
}

/// An allocation policy folder loaded for serving (inference only): what `gsg simulate`, the
/// allocator node and `gsg eval` use.
pub struct AllocationPolicy {
    pub dir: PathBuf,
    pub algo: AllocAlgo,
    pub scenario: Scenario,
    pub patrol_policy: Option<String>,
    /// The embedding's id (learned format 2), shared by every algorithm of a setting.
    pub embedding_id: Option<String>,
    pub training_seed: u64,
    pub source: PolicySource,
}

/// Refuses a policy trained for another park or other agents; other differences (beta, kappa,
/// rewards, the attacker's heuristic) are returned as notes.
pub fn check_scenario(path: &Path, trained: &Scenario, game: &Game) -> Result<Vec<String>, PolicyError> {
    let s = game.scenario();
    if let Some(message) = trained.trained_mismatch(s) {
        return Err(PolicyError::Mismatch { path: path.to_path_buf(), message });
    }
    Ok(gsg_scenario::alloc_policy::scenario_notes(path, trained, s))
}

impl AllocationPolicy {
    /// Loads a policy folder (learned or LP) for `game`; all or nothing. Returns the policy and
    /// notes on scenario differences that still let it run.
    pub fn load(dir: &Path, game: &Arc<Game>) -> Result<(AllocationPolicy, Vec<String>), PolicyError> {
        if dir.join(LP_FILE).exists() {
            let p = LpPolicy::load(dir)?;
            let notes = check_scenario(&dir.join(LP_FILE), &p.scenario, game)?;
            let mixed = gsg_scenario::lp_policy::load(dir, game)
                .map_err(|e| PolicyError::File { path: e.path, message: e.message })?;
            let policy = AllocationPolicy {
                dir: dir.to_path_buf(),
                algo: AllocAlgo::Lp,
                scenario: p.scenario.clone(),
                patrol_policy: p.patrol_policy.clone(),
                embedding_id: None,
                training_seed: p.seed,
                source: PolicySource::Lp(Box::new(mixed)),
            };
            return Ok((policy, notes));
        }
        let m = read_alloc_manifest(dir)?;
        let notes = check_scenario(&dir.join(ALLOC_MANIFEST), &m.scenario, game)?;
        let learned = gsg_scenario::learned_policy::LearnedPolicy::load(dir, game)
            .map_err(|e| PolicyError::File { path: e.path, message: e.message })?;
        let policy = AllocationPolicy {
            dir: dir.to_path_buf(),
            algo: m.algo,
            scenario: m.scenario.clone(),
            patrol_policy: m.patrol_policy.clone(),
            embedding_id: m.embedding.as_ref().map(|e| e.id.clone()),
            training_seed: m.seed,
            source: PolicySource::Learned(Box::new(learned)),
        };
        Ok((policy, notes))
    }

    /// A deployment of `side` keyed by `(seed, episode)`.
    pub fn sample(&self, side: Side, seed: u64, episode: u64) -> SideCells {
        match &self.source {
            PolicySource::Learned(l) => gsg_core::DeploymentPolicy::sample(l.as_ref(), side, seed, episode),
            PolicySource::Lp(p) => gsg_core::DeploymentPolicy::sample(p.as_ref(), side, seed, episode),
        }
    }

    pub fn describe(&self) -> String {
        match self.source {
            PolicySource::Learned(_) => format!("learned allocation policy {} ({})", self.dir.display(), self.algo),
            PolicySource::Lp(_) => format!("LP allocation policy {}", self.dir.display()),
        }
    }
}

/// Loads a learned folder's embedding and actors into libtorch (the critic is the trainer's):
/// what training resumes from; serving reads the same files without libtorch.
pub fn load_learned(
    dir: &Path,
    game: &Arc<Game>,
) -> Result<(LearnedAllocation, AllocManifest, Vec<String>), PolicyError> {
    let m = read_alloc_manifest(dir)?;
    let mpath = dir.join(ALLOC_MANIFEST);
    let notes = check_scenario(&mpath, &m.scenario, game)?;
    let embedding = match &m.embedding {
        Some(e) => load_embedding_files(e, dir, &mpath, game)?,
        None => {
            // Format 1: the embedding's weights are listed with the actors'.
            let legacy = EmbeddingManifest {
                format: EMBEDDING_FORMAT.into(),
                config: m.embed.clone(),
                grid: game.n(),
                agents: game.scenario().agents.clone(),
                files: m.files.iter().filter(|f| f.name.ends_with("_embedding")).cloned().collect(),
                losses_defender: m.training.embed_losses_defender.clone(),
                losses_attacker: m.training.embed_losses_attacker.clone(),
                id: String::new(),
            };
            load_embedding_files(&legacy, dir, &mpath, game)?
        }
    };
    let learned = LearnedAllocation::new(Arc::clone(game), &m.config, embedding, m.algo == AllocAlgo::Random, m.seed);
    for (name, vs) in [("defender_actor", learned.defender.vs()), ("attacker_actor", learned.attacker.vs())] {
        let wf = m
            .files
            .iter()
            .find(|f| f.name == name)
            .ok_or_else(|| file_err(&mpath, format!("no {name} weights listed")))?;
        load_with_digest(&dir.join(&wf.file), wf.bytes, wf.digest(&mpath)?, vs, &format!("the {name}"))?;
    }
    Ok((learned, m, notes))
}

pub use gsg_core::deploy::{DeploymentPolicy, Deployments, SideSource};

impl DeploymentPolicy for AllocationPolicy {
    fn sample(&self, side: Side, seed: u64, episode: u64) -> SideCells {
        AllocationPolicy::sample(self, side, seed, episode)
    }
    fn describe(&self) -> String {
        AllocationPolicy::describe(self)
    }
}
