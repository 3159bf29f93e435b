//! `gsg train embed` and `gsg train alloc`: the allocation stage (coPO, PG, OptGradFP, Random
//! over one shared embedding; the LP baseline by double oracle), with a patrol policy playing
//! every sampled pair. Everything a run writes except `timing.json` is a function of its seeds.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args as ClapArgs, ValueEnum};
use gsg_core::rollout::MeanSd;
use gsg_learn::alloc::{AllocConfig, Patrol, PayoffSimulator};
use gsg_learn::alloc_eval::{BURN_IN_PER_SLOT, utility_per_seed};
use gsg_learn::alloc_policy::{
    AllocAlgo, AllocTrainingInfo, TIMING_FILE, Timing, load_embedding, save_embedding, write_alloc_manifest,
};
use gsg_learn::alloc_train::{AllocTrainer, IterLog, converged_at};
use gsg_learn::embed::{EmbedConfig, Embedding, Side};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Clone, Copy, ValueEnum)]
pub enum Algo {
    Copo,
    Pg,
    Optgradfp,
    Random,
    /// The LP baseline: a sampled matrix game solved by LP, grown by double oracle.
    Lp,
}

impl From<Algo> for AllocAlgo {
    fn from(a: Algo) -> Self {
        match a {
            Algo::Copo => AllocAlgo::Copo,
            Algo::Pg => AllocAlgo::Pg,
            Algo::Optgradfp => AllocAlgo::Optgradfp,
            Algo::Random => AllocAlgo::Random,
            Algo::Lp => AllocAlgo::Lp,
        }
    }
}

/// How the embedding is chosen (shared by `train embed` and `train alloc`).
#[derive(ClapArgs, Clone)]
pub struct EmbedArgs {
    /// Sampled allocations per autoencoder side.
    #[arg(long, default_value_t = 100_000)]
    embed_samples: usize,
    /// Seeds the embedding (dataset, autoencoder weights, batch order).
    #[arg(long, default_value_t = 0)]
    embed_seed: u64,
    /// Embedding settings (TOML with any fields of the embedding config, e.g. `attacker =
    /// "autoencoder"`, `scale = "raw"`).
    #[arg(long)]
    embed_config: Option<PathBuf>,
    /// The paper's embeddings: raw autoencoder codes on both sides.
    #[arg(long, conflicts_with = "embed_config")]
    paper_embedding: bool,
}

impl EmbedArgs {
    fn config(&self) -> Result<EmbedConfig> {
        let mut c = match &self.embed_config {
            Some(p) => {
                let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
                toml::from_str::<EmbedConfig>(&text)
                    .with_context(|| format!("{}: not a valid embedding config", p.display()))?
            }
            None if self.paper_embedding => EmbedConfig::paper(),
            None => EmbedConfig::default(),
        };
        c.samples = self.embed_samples;
        c.seed = self.embed_seed;
        Ok(c)
    }
}

#[derive(ClapArgs)]
pub struct EmbedCmd {
    /// A preset or scenario file.
    #[arg(long)]
    scenario: String,
    #[command(flatten)]
    embed: EmbedArgs,
    #[arg(long)]
    out: PathBuf,
    /// Also report how far a broad policy reaches (as many draws as the dataset holds; slow:
    /// minutes at 100,000 allocations).
    #[arg(long)]
    reach: bool,
}

/// `gsg train embed`: one embedding for a setting, to be shared by every algorithm.
pub fn run_embed(a: EmbedCmd) -> Result<()> {
    let l = super::common::load_scenario(&a.scenario, None, None)?;
    let cfg = a.embed.config()?;
    let start = Instant::now();
    let e = Embedding::train(&l.game, &cfg);
    let m = save_embedding(&e, &l.game, &a.out)?;
    report_embedding(&e);
    if a.reach {
        report_reach(&e);
    }
    eprintln!("embedding {} written to {} ({:.0} s)", m.id, a.out.display(), start.elapsed().as_secs_f64());
    Ok(())
}

/// How far each side's policy space reaches (docs/allocation.md, "Embeddings").
fn report_embedding(e: &Embedding) {
    for side in Side::BOTH {
        let s = e.side(side);
        let spread = s.code_spread();
        let reach = if spread.is_empty() {
            format!("every allocation ({:?})", s.representation).to_lowercase()
        } else {
            let m = spread.iter().sum::<f32>() / spread.len() as f32;
            format!("code sd per dimension {m:.3}, self-recovery {:.3}", s.self_recovery(2000))
        };
        eprintln!("{} embedding: {:?}, {} dimensions, {reach}", side.name(), s.representation, s.embedding_size());
    }
}

/// The share of each autoencoder side's dataset that a broad policy reaches: as many draws as
/// the dataset holds from `N(0, v I)` in policy space, for the actor's initial variance 0.5 and
/// for 0.1, and the share of dataset allocations that are the nearest neighbour of some draw.
fn report_reach(e: &Embedding) {
    let floor = AllocConfig::default().min_variance;
    let att = e.side(Side::Attacker);
    let sd = att.min_variance(floor).sqrt() as f32;
    let reach = gsg_learn::embed::attacker_reach(att, sd, 200, 1);
    for (k, r) in reach.iter().enumerate() {
        let ok = r.iter().filter(|&&p| p >= 0.9).count();
        let worst = r.iter().copied().fold(1.0, f64::min);
        eprintln!(
            "attacker embedding: at the variance floor (sd {sd:.4}), attacker {k} lands on its target cell with p >= 0.9 for {ok} of {} cells (lowest p {worst:.2})",
            r.len()
        );
    }
    for side in Side::BOTH {
        let s = e.side(side);
        let Some(ae) = s.ae.as_ref() else { continue };
        let (m, k) = (ae.allocations.len(), s.embedding_size());
        for var in [0.5f32, 0.1] {
            let mut st = gsg_core::rng::RngKey::new(7, 0, 0, None, gsg_core::rng::Purpose::Custom(130)).stream();
            let q: Vec<Vec<f32>> = (0..m)
                .map(|_| (0..k).map(|_| var.sqrt() * gsg_learn::alloc::normal(&mut st) as f32).collect())
                .collect();
            eprintln!(
                "{} embedding: {m} draws of N(0, {var} I) reach {:.1}% of the distinct sampled allocations",
                side.name(),
                100.0 * s.nearest_share(&q)
            );
        }
    }
}

#[derive(ClapArgs)]
pub struct Args {
    #[arg(long, value_enum)]
    algo: Algo,
    #[command(flatten)]
    scenario: super::common::ScenarioRequired,
    /// The patrol policy folder that plays each pair (default: the scenario's shipped one, policies/<name>[-b<beta>-k<kappa>]).
    #[arg(long)]
    patrol_policy: Option<PathBuf>,
    /// Use random patrol instead of a trained one (for experiments and smoke runs).
    #[arg(long)]
    random_patrol: bool,
    /// Iterations (gradient algorithms; the whole budget always runs, and the time to converge
    /// is judged afterwards).
    #[arg(long, default_value_t = 3000)]
    iterations: u64,
    /// `--algo lp`: maximum double-oracle rounds (each adds a row and a column, simulated against
    /// every opposing strategy, so rounds get slower as the game grows).
    #[arg(long, default_value_t = 20)]
    lp_rounds: usize,
    /// A shared embedding folder (`gsg train embed`); without one the embedding is trained from
    /// the embedding options (the same seed gives the same embedding).
    #[arg(long)]
    embedding: Option<PathBuf>,
    #[command(flatten)]
    embed: EmbedArgs,
    /// Hyper-parameters (TOML with any fields of the allocation config).
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long)]
    out: PathBuf,
    /// Evaluation episodes per seed at the end (against the co-trained attacker, after a
    /// restart and burn-in), 0: skip.
    #[arg(long, default_value_t = 150)]
    eval_episodes: u64,
    #[arg(long, default_value = "101,102,103")]
    eval_seeds: String,
    #[arg(long)]
    quiet: bool,
}

/// The evaluation batch (and so its burn-in, [`BURN_IN_PER_SLOT`] episodes per slot).
const EVAL_BATCH: usize = 16;

pub fn run(a: Args) -> Result<()> {
    let l = a.scenario.load()?;
    let mut config = match &a.config {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            toml::from_str::<AllocConfig>(&text)
                .with_context(|| format!("{}: not a valid allocation config", p.display()))?
        }
        None => AllocConfig::default(),
    };
    config.max_iterations = a.iterations;
    let (patrol, patrol_dir) = super::common::payoff_patrol(a.random_patrol, a.patrol_policy.as_deref(), &l)?;
    let seeds = super::common::parse_seeds(&a.eval_seeds)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    if matches!(a.algo, Algo::Lp) {
        return run_lp(&a, &l, patrol, patrol_dir, &seeds);
    }
    let start = Instant::now();
    let embedding = match &a.embedding {
        Some(dir) => {
            let (e, m) = load_embedding(dir, &l.game)?;
            eprintln!("embedding {} from {}", m.id, dir.display());
            e
        }
        None => {
            let cfg = a.embed.config()?;
            eprintln!(
                "training the allocation embedding (seed {}, {} samples per autoencoder side)...",
                cfg.seed, cfg.samples
            );
            Embedding::train(&l.game, &cfg)
        }
    };
    if !a.quiet {
        report_embedding(&embedding);
    }
    let embed_s = start.elapsed().as_secs_f64();
    let mut t = AllocTrainer::new(l.game.clone(), a.algo.into(), config.clone(), embedding, patrol, a.seed)?;
    let csv_path = a.out.join("alloc_log.csv");
    let mut csv = std::fs::File::create(&csv_path).with_context(|| format!("creating {}", csv_path.display()))?;
    writeln!(csv, "{}", IterLog::CSV_HEADER)?;
    let bar = if a.quiet { ProgressBar::hidden() } else { ProgressBar::new(a.iterations) };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} iterations · {per_sec} · {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let train_start = Instant::now();
    let mut walls = Vec::with_capacity(a.iterations as usize);
    while t.iteration < a.iterations {
        let log = t.step();
        walls.push(train_start.elapsed().as_secs_f64());
        writeln!(csv, "{}", log.csv_row())?;
        let recent = &t.payoffs[t.payoffs.len().saturating_sub(100)..];
        bar.set_message(format!(
            "payoff(100) {:.2} · coPO correction d {:.3} a {:.3}",
            recent.iter().sum::<f64>() / recent.len() as f64,
            log.ratio_defender,
            log.ratio_attacker
        ));
        bar.inc(1);
    }
    bar.finish();
    csv.flush()?;
    if t.iteration == 0 {
        bail!("no iteration ran (--iterations 0)");
    }
    let converged = converged_at(&t.payoffs, config.window as usize, config.tolerance);
    let info = AllocTrainingInfo {
        iterations: t.iteration,
        converged_at: converged,
        wall_time_s: None,
        time_to_converge_s: None,
        embed_losses_defender: t.policy.embedding.losses.0.clone(),
        embed_losses_attacker: t.policy.embedding.losses.1.clone(),
    };
    let mut m = t.save(&a.out, info, patrol_dir, &super::common::code_version())?;
    let pts: Vec<(f64, f64)> = t.payoffs.iter().enumerate().map(|(i, &p)| (i as f64, p)).collect();
    crate::plot::learning_curve(
        &a.out.join("learning_curve.png"),
        &format!("{}: allocation ({})", l.scenario.name, m.algo.name()),
        "iteration",
        "defender payoff (mean of the iteration's pairs)",
        &pts,
        50,
    )?;
    let train_s = train_start.elapsed().as_secs_f64();
    let timing = Timing {
        wall_time_s: start.elapsed().as_secs_f64(),
        embedding_s: embed_s,
        time_to_converge_s: converged.and_then(|c| walls.get(c.saturating_sub(1) as usize).copied()),
        iterations_per_s: t.iteration as f64 / train_s.max(1e-9),
    };
    eprintln!(
        "{} after {} iterations ({:.0} s, embedding {:.0} s){}",
        m.algo.name(),
        t.iteration,
        train_s,
        embed_s,
        converged.map(|c| format!(", converged at iteration {c}")).unwrap_or_default()
    );
    if a.eval_episodes > 0 {
        let patrol = std::mem::replace(&mut t.sim.patrol, Patrol::Random);
        let mut sim = PayoffSimulator::new(l.game.clone(), patrol, 7, EVAL_BATCH);
        let d = |s, e| t.sample_deployment(Side::Defender, s, e);
        let att = |s, e| t.sample_deployment(Side::Attacker, s, e);
        let per_seed =
            utility_per_seed(&mut sim, &d, &att, &seeds, a.eval_episodes, BURN_IN_PER_SLOT * EVAL_BATCH as u64);
        report_eval(&l.scenario.name, m.algo, &per_seed, a.eval_episodes, &seeds);
        m.evaluation = Some(eval_json(&per_seed, a.eval_episodes, &seeds, "its co-trained attacker allocation policy"));
        write_alloc_manifest(&a.out, &m)?;
    }
    // Last: scripts/train_alloc.sh takes a folder with its timing file as a finished run.
    write_timing(&a.out, &timing)
}

fn write_timing(dir: &Path, t: &Timing) -> Result<()> {
    let path = dir.join(TIMING_FILE);
    std::fs::write(&path, serde_json::to_string_pretty(t)? + "\n")
        .with_context(|| format!("writing {}", path.display()))
}

fn report_eval(scenario: &str, algo: AllocAlgo, per_seed: &[f64], episodes: u64, seeds: &[u64]) {
    let u = MeanSd::of(per_seed);
    println!(
        "{scenario} {algo}: defender utility {:.3} (sd over seeds {:.3}), {episodes} episodes x seeds {seeds:?}",
        u.mean, u.sd
    );
}

fn eval_json(per_seed: &[f64], episodes: u64, seeds: &[u64], against: &str) -> serde_json::Value {
    serde_json::json!({
        "episodes_per_seed": episodes,
        "seeds": seeds,
        "per_seed_utility": per_seed,
        "utility": MeanSd::of(per_seed),
        "against": against,
        "protocol": format!("restart, {} burn-in episodes of its own deployments, then each seed", BURN_IN_PER_SLOT * EVAL_BATCH as u64),
    })
}

fn run_lp(a: &Args, l: &gsg_scenario::Loaded, patrol: Patrol, patrol_dir: Option<String>, seeds: &[u64]) -> Result<()> {
    use gsg_learn::lp::{LpConfig, LpPolicy, double_oracle};
    let start = Instant::now();
    let cfg = LpConfig { max_rounds: a.lp_rounds, ..LpConfig::default() };
    let mut sim = PayoffSimulator::new(l.game.clone(), patrol, a.seed, 16);
    let game = l.game.clone();
    let mut drawn = 0u64;
    let mut draw = |defender: bool, n: usize| -> Vec<Vec<gsg_core::Cell>> {
        (0..n)
            .map(|_| {
                drawn += 1;
                let al = gsg_core::Allocation::uniform(&game, a.seed ^ 0x005e_ed1b, drawn);
                if defender { al.drones.into_iter().chain(al.rangers).collect() } else { al.attackers }
            })
            .collect()
    };
    let mut log = std::fs::File::create(a.out.join("lp_log.csv"))?;
    writeln!(log, "round,value,defenders,attackers,added_defender,added_attacker")?;
    let mut values = Vec::new();
    let oracle = double_oracle(&cfg, &mut |p| sim.play(p), &mut draw, &mut |r| {
        let _ = writeln!(
            log,
            "{},{:.6},{},{},{},{}",
            r.round, r.value, r.defenders, r.attackers, r.added_defender, r.added_attacker
        );
        if !a.quiet {
            eprintln!("round {}: value {:.3}, {} x {} allocations", r.round, r.value, r.defenders, r.attackers);
        }
        values.push(r.value);
    })?;
    let mut p = LpPolicy {
        format: "gsg-lp-policy".into(),
        scenario: l.scenario.clone(),
        config: cfg,
        seed: a.seed,
        oracle,
        wall_time_s: None,
        patrol_policy: patrol_dir,
        evaluation: None,
        code_version: super::common::code_version(),
    };
    let wall = start.elapsed().as_secs_f64();
    let pts: Vec<(f64, f64)> = values.iter().enumerate().map(|(i, &v)| (i as f64, v)).collect();
    if !pts.is_empty() {
        crate::plot::learning_curve(
            &a.out.join("learning_curve.png"),
            &format!("{}: LP double oracle", l.scenario.name),
            "round",
            "game value (defender)",
            &pts,
            1,
        )?;
    }
    if a.eval_episodes > 0 {
        let mut eval =
            PayoffSimulator::new(l.game.clone(), std::mem::replace(&mut sim.patrol, Patrol::Random), 7, EVAL_BATCH);
        let d = |s, e| p.sample(true, s, e).unwrap_or_default();
        let att = |s, e| p.sample(false, s, e).unwrap_or_default();
        let per_seed =
            utility_per_seed(&mut eval, &d, &att, seeds, a.eval_episodes, BURN_IN_PER_SLOT * EVAL_BATCH as u64);
        report_eval(&l.scenario.name, AllocAlgo::Lp, &per_seed, a.eval_episodes, seeds);
        println!(
            "{} lp: game value {:.3} after {} rounds",
            l.scenario.name,
            p.oracle.solution.as_ref().map_or(f64::NAN, |s| s.value),
            p.oracle.rounds
        );
        p.evaluation = Some(eval_json(&per_seed, a.eval_episodes, seeds, "the LP attacker mixed strategy"));
    }
    p.save(&a.out)?;
    eprintln!("LP policy written to {} ({:.0} s)", a.out.join(gsg_learn::lp::LP_FILE).display(), wall);
    // Last, as for the gradient algorithms: its presence marks a finished run.
    write_timing(
        &a.out,
        &Timing { wall_time_s: wall, embedding_s: 0.0, time_to_converge_s: Some(wall), iterations_per_s: 0.0 },
    )
}
