//! The allocation stage's training loop, shared by coPO, PG, OptGradFP and Random (the update
//! rules live in `copo`, `pg` and `optgradfp`): sample embeddings from both actors, map them to
//! allocations, play the pairs through the patrolling stage, update critic and actors.

use std::sync::Arc;

use gsg_core::Game;
use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::alloc::{AllocConfig, Critic, GaussianActor, Patrol, PayoffSimulator, density_input, stream};
use crate::copo::{OneShot, copo_step};
use crate::embed::{AllocationSpace, EmbedConfig, Side, SideCells};
use crate::optgradfp::{StrategyMemory, reinforce, step_size};
use crate::pg::pg_step;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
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
}

impl AllocAlgo {
    pub fn name(self) -> &'static str {
        match self {
            AllocAlgo::Copo => "copo",
            AllocAlgo::Pg => "pg",
            AllocAlgo::Optgradfp => "optgradfp",
            AllocAlgo::Random => "random",
        }
    }
}

/// One iteration's record.
#[derive(Clone, Debug, Serialize)]
pub struct IterLog {
    pub iteration: u64,
    /// Mean defender payoff of the iteration's sampled pairs.
    pub payoff: f64,
    pub baseline: f64,
    /// Norm of each side's parameter step.
    pub step_defender: f64,
    pub step_attacker: f64,
    pub cg_iterations: usize,
}

pub struct AllocTrainer {
    pub game: Arc<Game>,
    pub algo: AllocAlgo,
    pub config: AllocConfig,
    pub seed: u64,
    pub defender_space: AllocationSpace,
    pub attacker_space: AllocationSpace,
    pub defender: GaussianActor,
    pub attacker: GaussianActor,
    pub critic: Critic,
    pub sim: PayoffSimulator,
    x: Tensor,
    memory_d: StrategyMemory,
    memory_a: StrategyMemory,
    pub iteration: u64,
    pub payoffs: Vec<f64>,
    /// Autoencoder losses per epoch (defender, attacker).
    pub embed_losses: (Vec<f64>, Vec<f64>),
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

impl AllocTrainer {
    /// Builds both sides' embeddings (trains the autoencoders), actors, critic and simulator.
    pub fn new(
        game: Arc<Game>,
        algo: AllocAlgo,
        config: AllocConfig,
        embed: EmbedConfig,
        patrol: Patrol,
        seed: u64,
    ) -> Result<Self, tch::TchError> {
        Self::build(game, algo, config, embed, patrol, seed, true)
    }

    fn build(
        game: Arc<Game>,
        algo: AllocAlgo,
        config: AllocConfig,
        embed: EmbedConfig,
        patrol: Patrol,
        seed: u64,
        train_embeddings: bool,
    ) -> Result<Self, tch::TchError> {
        let mut defender_space = AllocationSpace::new(Arc::clone(&game), Side::Defender, embed.clone());
        let mut attacker_space = AllocationSpace::new(Arc::clone(&game), Side::Attacker, embed);
        let (ld, la) =
            if train_embeddings { (defender_space.train(), attacker_space.train()) } else { (vec![], vec![]) };
        tch::manual_seed(seed as i64);
        let cells = game.cells();
        let defender = GaussianActor::new(
            cells,
            config.hidden_defender(&game),
            defender_space.embedding_size(),
            config.min_variance,
        );
        let attacker =
            GaussianActor::new(cells, config.hidden_attacker, attacker_space.embedding_size(), config.min_variance);
        let critic = Critic::new(cells, config.hidden_defender(&game), config.critic_lr)?;
        let sim = PayoffSimulator::new(Arc::clone(&game), patrol, seed, config.samples);
        Ok(AllocTrainer {
            x: density_input(&game),
            memory_d: StrategyMemory::new(10_000),
            memory_a: StrategyMemory::new(10_000),
            game,
            algo,
            config,
            seed,
            defender_space,
            attacker_space,
            defender,
            attacker,
            critic,
            sim,
            iteration: 0,
            payoffs: Vec::new(),
            embed_losses: (ld, la),
        })
    }

    fn lookup(&self, side: Side, e: &[Vec<f32>]) -> Vec<SideCells> {
        let space = match side {
            Side::Defender => &self.defender_space,
            Side::Attacker => &self.attacker_space,
        };
        let k = space.embedding_size() as i64;
        let flat: Vec<f32> = e.iter().flatten().copied().collect();
        space
            .nearest(&Tensor::from_slice(&flat).view([-1, k]))
            .into_iter()
            .map(|i| space.allocations[i].clone())
            .collect()
    }

    /// Uniform defender allocations (the Random baseline's defender).
    fn uniform_defender(&self, n: usize, it: u64) -> Vec<SideCells> {
        let mut s = stream(self.seed, it, 9);
        (0..n)
            .map(|_| self.defender_space.allocations[s.below(self.defender_space.allocations.len())].clone())
            .collect()
    }

    /// One training iteration.
    pub fn step(&mut self) -> IterLog {
        let it = self.iteration;
        let n = self.config.samples;
        let alpha = self.config.actor_lr(&self.game);
        let mut s = stream(self.seed, it, 0);
        let e_d = self.defender.sample(&self.x, n, &mut s);
        let e_a = self.attacker.sample(&self.x, n, &mut s);
        let d_cells = if self.algo == AllocAlgo::Random {
            self.uniform_defender(n, it)
        } else {
            self.lookup(Side::Defender, &e_d)
        };
        let a_cells = self.lookup(Side::Attacker, &e_a);
        let baseline = self.critic.value(&self.x);
        let (step_d, step_a, cg, payoff) = if self.algo == AllocAlgo::Optgradfp {
            // Fictitious play: each side against the opponent's memory (own current samples the
            // first time).
            let mut sm = stream(self.seed, it, 1);
            let opp_a = if self.memory_a.is_empty() { a_cells.clone() } else { self.memory_a.sample(n, &mut sm) };
            let opp_d = if self.memory_d.is_empty() { d_cells.clone() } else { self.memory_d.sample(n, &mut sm) };
            let mut pairs: Vec<(SideCells, SideCells)> = d_cells.iter().cloned().zip(opp_a).collect();
            pairs.extend(opp_d.into_iter().zip(a_cells.iter().cloned()));
            let r = self.sim.play(&pairs);
            let (r_d, r_a) = r.split_at(n);
            let adv_d: Vec<f64> = r_d.iter().map(|x| x - baseline).collect();
            let adv_a: Vec<f64> = r_a.iter().map(|x| x - baseline).collect();
            self.critic.fit(&self.x, &r);
            let a_t = step_size(alpha, it, 500.0);
            let dd: Vec<f64> =
                reinforce(&self.defender.score_vectors(&self.x, &e_d), &adv_d).iter().map(|g| a_t * g).collect();
            let da: Vec<f64> =
                reinforce(&self.attacker.score_vectors(&self.x, &e_a), &adv_a).iter().map(|g| -a_t * g).collect();
            self.defender.apply_delta(&dd);
            self.attacker.apply_delta(&da);
            for c in d_cells {
                self.memory_d.push(c);
            }
            for c in a_cells {
                self.memory_a.push(c);
            }
            (norm(&dd), norm(&da), 0, r_d.iter().sum::<f64>() / n as f64)
        } else {
            let pairs: Vec<(SideCells, SideCells)> = d_cells.into_iter().zip(a_cells).collect();
            let r = self.sim.play(&pairs);
            let adv: Vec<f64> = r.iter().map(|x| x - baseline).collect();
            self.critic.fit(&self.x, &r);
            let s_d = self.defender.score_vectors(&self.x, &e_d);
            let s_a = self.attacker.score_vectors(&self.x, &e_a);
            let est = OneShot { s_d: &s_d, s_a: &s_a, advantage: &adv };
            let (dd, da, cg) = match self.algo {
                AllocAlgo::Copo => copo_step(&est, alpha, None),
                AllocAlgo::Pg => {
                    let (dd, da) = pg_step(&est, alpha);
                    (dd, da, 0)
                }
                _ => {
                    let (_, da) = pg_step(&est, alpha);
                    (vec![0.0; s_d.first().map_or(0, Vec::len)], da, 0)
                }
            };
            if self.algo != AllocAlgo::Random {
                self.defender.apply_delta(&dd);
            }
            self.attacker.apply_delta(&da);
            (norm(&dd), norm(&da), cg, r.iter().sum::<f64>() / n as f64)
        };
        self.payoffs.push(payoff);
        self.iteration += 1;
        IterLog { iteration: it, payoff, baseline, step_defender: step_d, step_attacker: step_a, cg_iterations: cg }
    }

    /// The convergence criterion of `AllocConfig` (`window`, `tolerance`) on the payoffs.
    pub fn converged(&self) -> bool {
        let w = self.config.window as usize;
        let n = self.payoffs.len();
        if w == 0 || n < 2 * w {
            return false;
        }
        let mean = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len() as f64;
        let (m0, m1) = (mean(&self.payoffs[n - 2 * w..n - w]), mean(&self.payoffs[n - w..]));
        (m1 - m0).abs() <= self.config.tolerance * m0.abs().max(1.0)
    }

    /// A deployment of `side` drawn from its learned policy (the Random baseline's defender:
    /// uniform), keyed by `(seed, episode)` so that any process draws the same one.
    pub fn sample_deployment(&self, side: Side, seed: u64, episode: u64) -> SideCells {
        let mut s =
            gsg_core::rng::RngKey::new(seed, episode, 0, None, gsg_core::rng::Purpose::Custom(300 + side as u32))
                .stream();
        match side {
            Side::Defender if self.algo == AllocAlgo::Random => {
                self.defender_space.allocations[s.below(self.defender_space.allocations.len())].clone()
            }
            Side::Defender => {
                let e = self.defender.sample(&self.x, 1, &mut s);
                self.lookup(Side::Defender, &e).remove(0)
            }
            Side::Attacker => {
                let e = self.attacker.sample(&self.x, 1, &mut s);
                self.lookup(Side::Attacker, &e).remove(0)
            }
        }
    }

    /// Plays `episodes` pairs drawn from both learned policies (seeded), returning `R_d` of each.
    pub fn evaluate(&mut self, seed: u64, episodes: u64) -> Vec<f64> {
        let pairs: Vec<(SideCells, SideCells)> = (0..episodes)
            .map(|e| (self.sample_deployment(Side::Defender, seed, e), self.sample_deployment(Side::Attacker, seed, e)))
            .collect();
        self.sim.play(&pairs)
    }
}

pub const ALLOC_MANIFEST: &str = "alloc_manifest.json";
pub const ALLOC_FORMAT: &str = "gsg-alloc-policy";

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WeightFile {
    pub name: String,
    pub file: String,
    pub bytes: u64,
    pub fnv1a64: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AllocTrainingInfo {
    pub iterations: u64,
    /// The iteration at which the convergence criterion first held.
    pub converged_at: Option<u64>,
    pub wall_time_s: f64,
    /// Seconds until `converged_at` (time to converge, one core).
    pub time_to_converge_s: Option<f64>,
    pub embed_losses_defender: Vec<f64>,
    pub embed_losses_attacker: Vec<f64>,
}

/// `alloc_manifest.json` of an allocation policy folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AllocManifest {
    pub format: String,
    pub format_version: u32,
    pub algo: AllocAlgo,
    pub scenario: gsg_core::Scenario,
    pub config: AllocConfig,
    pub embed: EmbedConfig,
    pub seed: u64,
    pub files: Vec<WeightFile>,
    pub training: AllocTrainingInfo,
    /// The patrol policy folder the payoffs were simulated with (`null`: random patrol).
    pub patrol_policy: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluation: Option<serde_json::Value>,
    pub code_version: String,
}

impl AllocTrainer {
    fn stores(&self) -> [(&'static str, &tch::nn::VarStore); 5] {
        [
            ("defender_actor", &self.defender.vs),
            ("attacker_actor", &self.attacker.vs),
            ("critic", &self.critic.vs),
            ("defender_embedding", &self.defender_space.vs),
            ("attacker_embedding", &self.attacker_space.vs),
        ]
    }

    /// Writes the policy folder: five safetensors files and `alloc_manifest.json`.
    pub fn save(
        &self,
        dir: &std::path::Path,
        training: AllocTrainingInfo,
        patrol_policy: Option<String>,
        code_version: &str,
    ) -> Result<AllocManifest, crate::policy::PolicyError> {
        std::fs::create_dir_all(dir).map_err(|e| crate::policy::file_err(dir, e.to_string()))?;
        let mut files = Vec::new();
        for (name, vs) in self.stores() {
            let file = format!("{name}.safetensors");
            let (bytes, fnv1a64) = crate::policy::save_checked(&dir.join(&file), vs)?;
            files.push(WeightFile { name: name.into(), file, bytes, fnv1a64 });
        }
        let m = AllocManifest {
            format: ALLOC_FORMAT.into(),
            format_version: 1,
            algo: self.algo,
            scenario: self.game.scenario().clone(),
            config: self.config.clone(),
            embed: self.defender_space.config.clone(),
            seed: self.seed,
            files,
            training,
            patrol_policy,
            evaluation: None,
            code_version: code_version.into(),
        };
        write_alloc_manifest(dir, &m)?;
        Ok(m)
    }

    /// Loads a policy folder for `game` (its scenario must be the one trained on).
    pub fn load(
        dir: &std::path::Path,
        game: Arc<Game>,
        patrol: Patrol,
    ) -> Result<(AllocTrainer, AllocManifest), crate::policy::PolicyError> {
        use crate::policy::{PolicyError, file_err};
        let m = read_alloc_manifest(dir)?;
        let mpath = dir.join(ALLOC_MANIFEST);
        if m.scenario.park.grid != game.n() || m.scenario.agents != game.scenario().agents {
            return Err(PolicyError::Mismatch {
                path: mpath,
                message: format!(
                    "trained on {} ({}x{}, {:?}), the scenario is {} ({}x{})",
                    m.scenario.name,
                    m.scenario.park.grid,
                    m.scenario.park.grid,
                    m.scenario.agents,
                    game.scenario().name,
                    game.n(),
                    game.n()
                ),
            });
        }
        let mut t = Self::build(game, m.algo, m.config.clone(), m.embed.clone(), patrol, m.seed, false)
            .map_err(|e| file_err(&mpath, e.to_string()))?;
        for (name, vs) in t.stores() {
            let wf = m
                .files
                .iter()
                .find(|f| f.name == name)
                .ok_or_else(|| file_err(&mpath, format!("no {name} weights listed")))?;
            crate::policy::load_checked(&dir.join(&wf.file), wf.bytes, &wf.fnv1a64, vs, &format!("the {name}"))?;
        }
        t.defender_space.build_index();
        t.attacker_space.build_index();
        t.iteration = m.training.iterations;
        Ok((t, m))
    }
}

pub fn write_alloc_manifest(dir: &std::path::Path, m: &AllocManifest) -> Result<(), crate::policy::PolicyError> {
    let path = dir.join(ALLOC_MANIFEST);
    let text = serde_json::to_string_pretty(m).map_err(|e| crate::policy::file_err(&path, e.to_string()))?;
    let tmp = dir.join(format!("{ALLOC_MANIFEST}.tmp"));
    std::fs::write(&tmp, text + "\n").map_err(|e| crate::policy::file_err(&tmp, e.to_string()))?;
    std::fs::rename(&tmp, &path).map_err(|e| crate::policy::file_err(&path, e.to_string()))
}

pub fn read_alloc_manifest(dir: &std::path::Path) -> Result<AllocManifest, crate::policy::PolicyError> {
    let path = dir.join(ALLOC_MANIFEST);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| crate::policy::file_err(&path, format!("cannot read the allocation manifest: {e}")))?;
    let m: AllocManifest = serde_json::from_str(&text)
        .map_err(|e| crate::policy::file_err(&path, format!("not a valid allocation manifest: {e}")))?;
    if m.format != ALLOC_FORMAT {
        return Err(crate::policy::file_err(&path, format!("format {:?}, expected {ALLOC_FORMAT:?}", m.format)));
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoke_every_algorithm() {
        let game =
            Game::new(gsg_core::Scenario::preset("ms-10").unwrap(), gsg_core::DensityMap::random(10, 0)).unwrap();
        for algo in [AllocAlgo::Copo, AllocAlgo::Pg, AllocAlgo::Optgradfp, AllocAlgo::Random] {
            let cfg = AllocConfig { samples: 4, ..AllocConfig::default() };
            let embed = EmbedConfig { samples: 2000, epochs: 2, ..EmbedConfig::default() };
            let mut t = AllocTrainer::new(game.clone(), algo, cfg, embed, Patrol::Random, 1).unwrap();
            let before = t.attacker.mean_embedding(&density_input(&game));
            for _ in 0..5 {
                let l = t.step();
                assert!(l.payoff.is_finite());
            }
            assert_eq!(t.iteration, 5);
            let after = t.attacker.mean_embedding(&density_input(&game));
            assert_ne!(before, after, "{algo:?}: the attacker learnt nothing");
            let d = t.sample_deployment(Side::Defender, 3, 0);
            assert_eq!(d.len(), 5);
            assert_eq!(d, t.sample_deployment(Side::Defender, 3, 0), "deterministic per (seed, episode)");
            assert_eq!(t.evaluate(2, 6).len(), 6);
        }
    }

    #[test]
    fn save_and_load_serve_the_same_deployments() {
        let game =
            Game::new(gsg_core::Scenario::preset("ss-10").unwrap(), gsg_core::DensityMap::random(10, 0)).unwrap();
        let cfg = AllocConfig { samples: 4, ..AllocConfig::default() };
        let embed = EmbedConfig { samples: 1500, epochs: 2, ..EmbedConfig::default() };
        let mut t = AllocTrainer::new(game.clone(), AllocAlgo::Copo, cfg, embed, Patrol::Random, 2).unwrap();
        t.step();
        let dir = std::env::temp_dir().join(format!("gsg-alloc-{}", std::process::id()));
        t.save(&dir, AllocTrainingInfo { iterations: 1, ..Default::default() }, None, "test").unwrap();
        let (u, m) = AllocTrainer::load(&dir, game.clone(), Patrol::Random).unwrap();
        assert_eq!(m.algo, AllocAlgo::Copo);
        for e in 0..5 {
            assert_eq!(t.sample_deployment(Side::Defender, 1, e), u.sample_deployment(Side::Defender, 1, e));
            assert_eq!(t.sample_deployment(Side::Attacker, 1, e), u.sample_deployment(Side::Attacker, 1, e));
        }
        // A corrupt file is named.
        std::fs::write(dir.join("critic.safetensors"), b"garbage").unwrap();
        let e = AllocTrainer::load(&dir, game, Patrol::Random).err().unwrap().to_string();
        assert!(e.contains("critic.safetensors"), "{e}");
    }
}
