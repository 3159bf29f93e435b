use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args as ClapArgs, ValueEnum};
use gsg_core::{Env, PatrolPolicy, RandomPatrol, StayPatrol, SweepPatrol, rollout};
use serde::Serialize;

#[derive(Clone, Copy, ValueEnum)]
pub enum Defender {
    /// Uniform random allocation, uniform random patrol actions.
    Random,
    /// Uniform random allocation, everyone stays (the allocation alone defends).
    Stay,
    /// Uniform random allocation, the hand-written sweep heuristic (see docs/patrol.md).
    Sweep,
    /// Uniform random allocation, a trained patrol policy (`--policy DIR`), deciding agent by
    /// agent (batch-1 forwards) as the distributed agents of `gsg launch` do.
    Learned,
}

#[derive(ClapArgs)]
pub struct Args {
    #[command(flatten)]
    run: gsg_nodes::cli::EpisodeArgs,
    #[arg(long, value_enum, default_value = "random")]
    defender: Defender,
    /// Patrol policy folder for `--defender learned`.
    #[arg(long)]
    policy: Option<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Write the episode-by-episode JSON Lines trace here.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Draw both sides' allocations from a learned allocation policy (`gsg train alloc --out`),
    /// as the allocator node serves them, instead of uniformly.
    #[arg(long)]
    alloc_policy: Option<PathBuf>,
    /// A planned deployment (TOML/JSON: fixed start cells of either side or both,
    /// docs/allocation.md); the other side comes from `--alloc-policy` or is uniform.
    #[arg(long)]
    deployment: Option<PathBuf>,
}

#[derive(Serialize)]
struct EpisodeRow {
    episode: u64,
    steps: usize,
    defender_utility: f64,
    captures: usize,
    fled: usize,
    damage: f64,
}

pub fn run(a: Args) -> Result<()> {
    let l = a.run.scenario.load()?;
    let mut env = Env::new(l.game.clone(), a.run.seed);
    let mut policy: Box<dyn PatrolPolicy> = match a.defender {
        Defender::Random => Box::new(RandomPatrol),
        Defender::Stay => Box::new(StayPatrol),
        Defender::Sweep => Box::new(SweepPatrol::new(&l.game)),
        Defender::Learned => {
            let dir = a.policy.as_ref().context("--defender learned needs --policy DIR")?;
            let (mut p, notes) = gsg_learn::policy::LearnedPatrol::load(dir, &l.scenario)
                .with_context(|| format!("loading patrol policy {}", dir.display()))?;
            for n in notes {
                eprintln!("note: {n}");
            }
            p.per_agent = true;
            Box::new(p)
        }
    };
    let mut trace = a.trace.as_ref().map(gsg_nodes::trace_file::TraceWriter::create).transpose()?;
    let deployments = super::common::deployments(&l.game, a.alloc_policy.as_deref(), a.deployment.as_deref())?;
    let mut rows = Vec::new();
    let mut write_err: Option<anyhow::Error> = None;
    for ep in 0..a.run.episodes {
        let alloc = deployments.allocation(a.run.seed, ep);
        let totals = rollout::play_episode(&mut env, policy.as_mut(), a.run.seed, ep, &alloc, |line| {
            if let (Some(w), None) = (trace.as_mut(), write_err.as_ref())
                && let Err(e) = w.line(&line)
            {
                write_err = Some(e);
            }
        })?;
        if let Some(e) = write_err.take() {
            return Err(e);
        }
        rows.push(EpisodeRow {
            episode: ep,
            steps: totals.steps,
            defender_utility: totals.defender_utility,
            captures: totals.captures,
            fled: totals.fled,
            damage: totals.damage,
        });
    }
    if let Some(mut w) = trace {
        w.flush()?;
    }
    let n = rows.len().max(1) as f64;
    let mean = |f: fn(&EpisodeRow) -> f64| rows.iter().map(f).sum::<f64>() / n;
    let mean_u = mean(|r| r.defender_utility);
    let sd_u = (rows.iter().map(|r| (r.defender_utility - mean_u).powi(2)).sum::<f64>() / n).sqrt();
    if a.json {
        let out = serde_json::json!({
            "scenario": l.origin,
            "defender": policy.name(),
            "seed": a.run.seed,
            "episodes": rows,
            "mean": {
                "defender_utility": mean_u,
                "defender_utility_sd": sd_u,
                "captures": mean(|r| r.captures as f64),
                "fled": mean(|r| r.fled as f64),
                "damage": mean(|r| r.damage),
                "steps": mean(|r| r.steps as f64),
            }
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!("scenario {} · defender {} · seed {}", l.origin, policy.name(), a.run.seed);
        println!(
            "{:>7} {:>5} {:>16} {:>8} {:>5} {:>8}",
            "episode", "steps", "defender_utility", "captures", "fled", "damage"
        );
        for r in &rows {
            println!(
                "{:>7} {:>5} {:>16.3} {:>8} {:>5} {:>8.3}",
                r.episode, r.steps, r.defender_utility, r.captures, r.fled, r.damage
            );
        }
        println!(
            "mean    {:>5.1} {:>16.3} {:>8.2} {:>5.2} {:>8.3}   (utility sd {:.3})",
            mean(|r| r.steps as f64),
            mean_u,
            mean(|r| r.captures as f64),
            mean(|r| r.fled as f64),
            mean(|r| r.damage),
            sd_u
        );
    }
    if let Some(p) = &a.trace {
        eprintln!("trace written to {}", p.display());
    }
    Ok(())
}
