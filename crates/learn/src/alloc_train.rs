//! The allocation stage's training loop (CombSGPO, AAMAS 2021, Algorithm 1, lines 9-15), shared
//! by coPO, PG, OptGradFP and Random (the update rules live in `copo`, `pg` and `optgradfp`):
//! sample embeddings from both actors, map them to allocations, play the pairs through the
//! patrolling stage, update critic and actors. A run is a function of its seeds: the embedding
//! (`EmbedConfig::seed`), the actors' and critic's initial weights and every draw (`seed`).

use std::sync::Arc;

use gsg_core::Game;
use serde::Serialize;

use crate::alloc::{AllocConfig, Critic, Patrol, PayoffSimulator, stream};
use crate::alloc_policy::{
    ALLOC_FORMAT, ALLOC_FORMAT_VERSION, AllocAlgo, AllocManifest, AllocTrainingInfo, LearnedAllocation, WeightFile,
    write_alloc_manifest, write_embedding_files,
};
use crate::copo::{OneShot, Regularised, copo_step, correction_ratios};
use crate::embed::{Embedding, Side, SideCells, side_cells};
use crate::optgradfp::{StrategyMemory, reinforce, step_size};
use crate::pg::pg_step;
use crate::policy::{PolicyError, file_err, save_sha256};

/// One iteration's record (a row of `alloc_log.csv`).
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
    /// coPO's correction relative to the plain gradient, `alpha |D_da g_a| / |g_d|` and
    /// `alpha |D_ad g_d| / |g_a|`, from this iteration's pairs (every algorithm but OptGradFP,
    /// whose pairs are not on-policy for both sides: NaN).
    pub ratio_defender: f64,
    pub ratio_attacker: f64,
    /// How spread each policy is: a Gaussian's mean variance, a categorical's normalised
    /// entropy (agent 0) — how far it has committed.
    pub var_defender: f64,
    pub var_attacker: f64,
    /// Where the attacker policy stands: a Gaussian's mean, first two dimensions
    /// (coordinates: attacker 0's row and column in (-1, 1)), or a categorical's expected cell
    /// centre of attacker 0: its path shows whether the attacker settles or cycles.
    pub attacker_mean_0: f64,
    pub attacker_mean_1: f64,
    /// How far the defender policy's mean moved this iteration (L2, policy space).
    pub defender_mean_change: f64,
}

impl IterLog {
    pub const CSV_HEADER: &'static str = "iteration,payoff,baseline,step_defender,step_attacker,cg_iterations,ratio_defender,ratio_attacker,var_defender,var_attacker,attacker_mean_0,attacker_mean_1,defender_mean_change";
    pub fn csv_row(&self) -> String {
        format!(
            "{},{:.6},{:.6},{:.6e},{:.6e},{},{:.6e},{:.6e},{:.6e},{:.6e},{:.6},{:.6},{:.6e}",
            self.iteration,
            self.payoff,
            self.baseline,
            self.step_defender,
            self.step_attacker,
            self.cg_iterations,
            self.ratio_defender,
            self.ratio_attacker,
            self.var_defender,
            self.var_attacker,
            self.attacker_mean_0,
            self.attacker_mean_1,
            self.defender_mean_change
        )
    }
}

pub struct AllocTrainer {
    pub game: Arc<Game>,
    pub algo: AllocAlgo,
    pub config: AllocConfig,
    pub seed: u64,
    pub policy: LearnedAllocation,
    pub critic: Critic,
    pub sim: PayoffSimulator,
    memory_d: StrategyMemory,
    memory_a: StrategyMemory,
    pub iteration: u64,
    pub payoffs: Vec<f64>,
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("{0} is not trained by this loop (LP: lp::double_oracle)")]
    NotGradient(AllocAlgo),
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

impl AllocTrainer {
    /// Actors, critic and simulator over `embedding` (trained or loaded by the caller, shared by
    /// every algorithm of a setting).
    pub fn new(
        game: Arc<Game>,
        algo: AllocAlgo,
        config: AllocConfig,
        embedding: Embedding,
        patrol: Patrol,
        seed: u64,
    ) -> Result<Self, TrainError> {
        if algo == AllocAlgo::Lp {
            return Err(TrainError::NotGradient(algo));
        }
        // The actors' seed reaches the critic's weights too.
        let rng = crate::torch_rng::hold();
        let policy = LearnedAllocation::new(Arc::clone(&game), &config, embedding, algo == AllocAlgo::Random, seed);
        let critic = Critic::new(game.cells(), config.hidden_defender(&game), config.critic_lr)?;
        drop(rng);
        let sim = PayoffSimulator::new(Arc::clone(&game), patrol, seed, config.samples);
        Ok(AllocTrainer {
            memory_d: StrategyMemory::new(10_000),
            memory_a: StrategyMemory::new(10_000),
            game,
            algo,
            config,
            seed,
            policy,
            critic,
            sim,
            iteration: 0,
            payoffs: Vec::new(),
        })
    }

    /// Uniform defender allocations (the Random baseline's defender).
    fn uniform_defender(&self, n: usize, it: u64) -> Vec<SideCells> {
        let mut s = stream(self.seed, it, 9);
        (0..n)
            .map(|_| side_cells(gsg_core::Allocation::uniform(&self.game, s.next_u64(), it), Side::Defender))
            .collect()
    }

    /// One training iteration.
    pub fn step(&mut self) -> IterLog {
        let it = self.iteration;
        let n = self.config.samples;
        let (alpha, alpha_a) = (self.config.actor_lr(&self.game), self.config.attacker_lr(&self.game));
        let x = self.policy.x.shallow_clone();
        let mean_before = self.policy.defender.location(&x);
        let mut s = stream(self.seed, it, 0);
        let e_d = self.policy.defender.sample(&x, n, &mut s);
        let e_a = self.policy.attacker.sample(&x, n, &mut s);
        let d_cells = if self.algo == AllocAlgo::Random {
            self.uniform_defender(n, it)
        } else {
            self.policy.space(Side::Defender).decode(&e_d)
        };
        let a_cells = self.policy.space(Side::Attacker).decode(&e_a);
        let baseline = self.critic.value(&x);
        let (step_d, step_a, cg, payoff, ratios) = if self.algo == AllocAlgo::Optgradfp {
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
            self.critic.fit(&x, &r);
            let (a_t, a_t_a) = (step_size(alpha, it, 500.0), step_size(alpha_a, it, 500.0));
            let dd: Vec<f64> =
                reinforce(&self.policy.defender.score_vectors(&x, &e_d), &adv_d).iter().map(|g| a_t * g).collect();
            let da: Vec<f64> =
                reinforce(&self.policy.attacker.score_vectors(&x, &e_a), &adv_a).iter().map(|g| -a_t_a * g).collect();
            self.policy.defender.apply_delta(&dd);
            self.policy.attacker.apply_delta(&da);
            for c in d_cells {
                self.memory_d.push(c);
            }
            for c in a_cells {
                self.memory_a.push(c);
            }
            (norm(&dd), norm(&da), 0, r_d.iter().sum::<f64>() / n as f64, (f64::NAN, f64::NAN))
        } else {
            let pairs: Vec<(SideCells, SideCells)> = d_cells.into_iter().zip(a_cells).collect();
            let r = self.sim.play(&pairs);
            let adv: Vec<f64> = r.iter().map(|x| x - baseline).collect();
            self.critic.fit(&x, &r);
            let s_d = self.policy.defender.score_vectors(&x, &e_d);
            let s_a = self.policy.attacker.score_vectors(&x, &e_a);
            let one = OneShot { s_d: &s_d, s_a: &s_a, advantage: &adv };
            // The entropy bonus: the defender (maximiser) seeks +entropy H_d, the attacker
            // (minimiser of the payoff) -entropy H_a.
            let b = self.config.entropy;
            let est = Regularised {
                inner: &one,
                add_d: self.policy.defender.entropy_gradient(&x).iter().map(|g| b * g).collect(),
                add_a: self.policy.attacker.entropy_gradient(&x).iter().map(|g| -b * g).collect(),
            };
            let ratios = correction_ratios(&est, alpha, alpha_a);
            let (dd, da, cg) = match self.algo {
                AllocAlgo::Copo => copo_step(&est, alpha, alpha_a, None),
                _ => {
                    let (dd, da) = pg_step(&est, alpha, alpha_a);
                    (dd, da, 0)
                }
            };
            let dd = if self.algo == AllocAlgo::Random { vec![0.0; dd.len()] } else { dd };
            self.policy.defender.apply_delta(&dd);
            self.policy.attacker.apply_delta(&da);
            (norm(&dd), norm(&da), cg, r.iter().sum::<f64>() / n as f64, ratios)
        };
        self.payoffs.push(payoff);
        self.iteration += 1;
        let mean_after = self.policy.defender.location(&x);
        let change = mean_before.iter().zip(&mean_after).map(|(a, b)| ((a - b) as f64).powi(2)).sum::<f64>().sqrt();
        let att = self.policy.attacker.first_point(&x, self.game.n());
        IterLog {
            iteration: it,
            payoff,
            baseline,
            step_defender: step_d,
            step_attacker: step_a,
            cg_iterations: cg,
            ratio_defender: ratios.0,
            ratio_attacker: ratios.1,
            var_defender: self.policy.defender.spread(&x),
            var_attacker: self.policy.attacker.spread(&x),
            attacker_mean_0: att.0,
            attacker_mean_1: att.1,
            defender_mean_change: change,
        }
    }

    /// A deployment of `side` drawn from the current policies, keyed by `(seed, episode)`.
    pub fn sample_deployment(&self, side: Side, seed: u64, episode: u64) -> SideCells {
        self.policy.sample(side, seed, episode)
    }

    /// Plays `episodes` pairs drawn from both learned policies (seeded), returning `R_d` of each.
    pub fn evaluate(&mut self, seed: u64, episodes: u64) -> Vec<f64> {
        let pairs: Vec<(SideCells, SideCells)> = (0..episodes)
            .map(|e| (self.sample_deployment(Side::Defender, seed, e), self.sample_deployment(Side::Attacker, seed, e)))
            .collect();
        self.sim.play(&pairs)
    }

    /// Writes the policy folder (format 2): actors', critic's and embedding's weights and
    /// `alloc_manifest.json`.
    pub fn save(
        &self,
        dir: &std::path::Path,
        training: AllocTrainingInfo,
        patrol_policy: Option<String>,
        code_version: &str,
    ) -> Result<AllocManifest, PolicyError> {
        std::fs::create_dir_all(dir).map_err(|e| file_err(dir, e.to_string()))?;
        let mut files = Vec::new();
        for (name, vs) in [
            ("defender_actor", self.policy.defender.vs()),
            ("attacker_actor", self.policy.attacker.vs()),
            ("critic", &self.critic.vs),
        ] {
            let file = format!("{name}.safetensors");
            let (bytes, sha) = save_sha256(&dir.join(&file), vs)?;
            files.push(WeightFile { name: name.into(), file, bytes, fnv1a64: None, sha256: Some(sha) });
        }
        let embedding = write_embedding_files(&self.policy.embedding, &self.game, dir)?;
        let m = AllocManifest {
            format: ALLOC_FORMAT.into(),
            format_version: ALLOC_FORMAT_VERSION,
            algo: self.algo,
            scenario: self.game.scenario().clone(),
            config: self.config.clone(),
            embed: self.policy.embedding.config.clone(),
            embedding: Some(embedding),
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
}

/// Time to converge, judged after the whole budget has run (so it never stops a run early): the
/// first iteration from which the `window`-iteration moving mean of the payoff stays, to the end
/// of the run, within a band of its final value — the band is `tolerance` times the final value's
/// magnitude, or three standard errors of the final window's mean when the payoff is noisier than
/// that. `None` when the run is shorter than two windows.
pub fn converged_at(payoffs: &[f64], window: usize, tolerance: f64) -> Option<u64> {
    let (n, w) = (payoffs.len(), window.max(1));
    if n < 2 * w {
        return None;
    }
    let mut sums = vec![0.0; n + 1];
    for (i, p) in payoffs.iter().enumerate() {
        sums[i + 1] = sums[i] + p;
    }
    let mean = |end: usize| (sums[end] - sums[end - w]) / w as f64;
    let last = &payoffs[n - w..];
    let fin = mean(n);
    let sd = (last.iter().map(|p| (p - fin).powi(2)).sum::<f64>() / (w - 1).max(1) as f64).sqrt();
    let band = (tolerance * fin.abs()).max(3.0 * sd / (w as f64).sqrt());
    let mut first = n;
    for end in (w..=n).rev() {
        if (mean(end) - fin).abs() > band {
            break;
        }
        first = end;
    }
    Some(first as u64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alloc::density_input;
    use crate::alloc_policy::AllocationPolicy;
    use crate::embed::EmbedConfig;

    fn embedding(game: &Arc<Game>, samples: usize) -> Embedding {
        Embedding::train(game, &EmbedConfig { samples, epochs: 2, ..EmbedConfig::default() })
    }

    #[test]
    fn a_categorical_attacker_trains_and_serves_distinct_cells() {
        let game =
            Game::new(gsg_core::Scenario::preset("ms-10").unwrap(), gsg_core::DensityMap::random(10, 0)).unwrap();
        let cfg = EmbedConfig {
            samples: 500,
            epochs: 1,
            attacker: crate::embed::Representation::Cells,
            ..Default::default()
        };
        let e = Embedding::train(&game, &cfg);
        let acfg = AllocConfig { samples: 4, ..AllocConfig::default() };
        let mut t = AllocTrainer::new(game.clone(), AllocAlgo::Copo, acfg, e, Patrol::Random, 1).unwrap();
        let before = t.policy.attacker.location(&density_input(&game));
        for _ in 0..3 {
            assert!(t.step().ratio_attacker.is_finite());
        }
        assert_ne!(before, t.policy.attacker.location(&density_input(&game)));
        for ep in 0..20 {
            let a = t.sample_deployment(Side::Attacker, 2, ep);
            assert_eq!(a.len(), 2);
            assert_ne!(a[0], a[1]);
        }
        let dir = std::env::temp_dir().join(format!("gsg-alloc-cells-{}", std::process::id()));
        t.save(&dir, AllocTrainingInfo { iterations: 3, ..Default::default() }, None, "test").unwrap();
        let (u, _) = AllocationPolicy::load(&dir, &game).unwrap();
        for ep in 0..5 {
            assert_eq!(u.sample(Side::Attacker, 2, ep), t.sample_deployment(Side::Attacker, 2, ep));
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn smoke_every_algorithm() {
        let game =
            Game::new(gsg_core::Scenario::preset("ms-10").unwrap(), gsg_core::DensityMap::random(10, 0)).unwrap();
        for algo in [AllocAlgo::Copo, AllocAlgo::Pg, AllocAlgo::Optgradfp, AllocAlgo::Random] {
            let cfg = AllocConfig { samples: 4, ..AllocConfig::default() };
            let mut t = AllocTrainer::new(game.clone(), algo, cfg, embedding(&game, 2000), Patrol::Random, 1).unwrap();
            let before = t.policy.attacker.location(&density_input(&game));
            for _ in 0..5 {
                let l = t.step();
                assert!(l.payoff.is_finite());
                if algo != AllocAlgo::Optgradfp {
                    assert!(l.ratio_defender.is_finite() && l.ratio_attacker.is_finite(), "{algo}: {l:?}");
                }
            }
            assert_eq!(t.iteration, 5);
            let after = t.policy.attacker.location(&density_input(&game));
            assert_ne!(before, after, "{algo:?}: the attacker learnt nothing");
            let d = t.sample_deployment(Side::Defender, 3, 0);
            assert_eq!(d.len(), 5);
            assert_eq!(d, t.sample_deployment(Side::Defender, 3, 0), "deterministic per (seed, episode)");
            assert_eq!(t.evaluate(2, 6).len(), 6);
        }
        assert!(matches!(
            AllocTrainer::new(
                game.clone(),
                AllocAlgo::Lp,
                AllocConfig::default(),
                embedding(&game, 100),
                Patrol::Random,
                1
            ),
            Err(TrainError::NotGradient(AllocAlgo::Lp))
        ));
    }

    #[test]
    fn save_and_load_serve_the_same_deployments() {
        let game =
            Game::new(gsg_core::Scenario::preset("ss-10").unwrap(), gsg_core::DensityMap::random(10, 0)).unwrap();
        let cfg = AllocConfig { samples: 4, ..AllocConfig::default() };
        let mut t =
            AllocTrainer::new(game.clone(), AllocAlgo::Copo, cfg, embedding(&game, 1500), Patrol::Random, 2).unwrap();
        t.step();
        let dir = std::env::temp_dir().join(format!("gsg-alloc-{}", std::process::id()));
        let m = t.save(&dir, AllocTrainingInfo { iterations: 1, ..Default::default() }, None, "test").unwrap();
        let (u, _) = AllocationPolicy::load(&dir, &game).unwrap();
        assert_eq!(u.algo, AllocAlgo::Copo);
        assert_eq!(u.embedding_id.as_deref(), m.embedding.as_ref().map(|e| e.id.as_str()));
        for e in 0..5 {
            assert_eq!(t.sample_deployment(Side::Defender, 1, e), u.sample(Side::Defender, 1, e));
            assert_eq!(t.sample_deployment(Side::Attacker, 1, e), u.sample(Side::Attacker, 1, e));
        }
        // Another grid or other agents: refused, naming the manifest.
        let other =
            Game::new(gsg_core::Scenario::preset("ms-10").unwrap(), gsg_core::DensityMap::random(10, 0)).unwrap();
        let e = AllocationPolicy::load(&dir, &other).err().unwrap().to_string();
        assert!(e.contains("alloc_manifest.json") && e.contains("trained on ss-10"), "{e}");
        // A corrupt or truncated file is named.
        for name in ["critic.safetensors", "defender_actor.safetensors", "defender_embedding.safetensors"] {
            let d2 = dir.with_extension(name);
            let _ = std::fs::remove_dir_all(&d2);
            std::fs::create_dir_all(&d2).unwrap();
            for f in std::fs::read_dir(&dir).unwrap().flatten() {
                std::fs::copy(f.path(), d2.join(f.file_name())).unwrap();
            }
            let bytes = std::fs::read(d2.join(name)).unwrap();
            std::fs::write(d2.join(name), &bytes[..bytes.len() / 2]).unwrap();
            // The critic is not needed to serve; the actors and the embedding are.
            if name != "critic.safetensors" {
                let e = AllocationPolicy::load(&d2, &game).err().unwrap().to_string();
                assert!(e.contains(name) && e.contains("truncated"), "{e}");
            }
            let _ = std::fs::remove_dir_all(&d2);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn convergence_is_judged_on_the_whole_run() {
        // A ramp from -20 to -10 over 1000 iterations, then flat: converged near 1000 plus a window.
        let p: Vec<f64> = (0..3000).map(|i| if i < 1000 { -20.0 + i as f64 / 100.0 } else { -10.0 }).collect();
        let c = converged_at(&p, 200, 0.02).unwrap();
        assert!((1000..=1200).contains(&c), "{c}");
        // Improving to the very end: converged only at the end.
        let q: Vec<f64> = (0..3000).map(|i| -30.0 + i as f64 / 100.0).collect();
        let c = converged_at(&q, 200, 0.02).unwrap();
        assert!(c >= 2950, "{c}");
        assert_eq!(converged_at(&q[..300], 200, 0.02), None);
    }
}
