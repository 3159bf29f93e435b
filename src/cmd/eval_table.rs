//! `gsg eval table`: the paper's Tables 1-2 (mean defender utility per setting and algorithm,
//! standard deviation over seeds), our exploitability column, time to converge (Table 3) and
//! the attack heatmaps (Fig. 6), written as Markdown, CSV and PNG.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args as ClapArgs;
use gsg_core::rollout::MeanSd;
use gsg_learn::alloc::{Patrol, PayoffSimulator};
use gsg_learn::alloc_train::{ALLOC_MANIFEST, AllocTrainer};
use gsg_learn::embed::{Side, SideCells};
use gsg_learn::lp::{LP_FILE, LpPolicy};
use gsg_learn::policy::LearnedPatrol;

#[derive(ClapArgs)]
pub struct Args {
    #[arg(long, default_value_t = 15)]
    grid: usize,
    #[arg(long, default_value = "SS,SR,MS,MR")]
    settings: String,
    #[arg(long, default_value = "random,pg,optgradfp,lp,copo")]
    algos: String,
    /// Episodes per seed.
    #[arg(long, default_value_t = 150)]
    episodes: u64,
    /// Number of seeds (1..=N).
    #[arg(long, default_value_t = 5)]
    seeds: u64,
    /// Episodes per candidate attacker allocation in the best-response search (0: skip).
    #[arg(long, default_value_t = 10)]
    exploit_episodes: u64,
    /// Sampled episodes per heatmap.
    #[arg(long, default_value_t = 100)]
    heatmap_episodes: u64,
    /// Folder of allocation policies: <root>/<setting>-<grid>/<algo>/.
    #[arg(long, default_value = "policies/alloc")]
    policies: PathBuf,
    /// Folder of patrol policies: <root>/<setting>-<grid>/.
    #[arg(long, default_value = "policies")]
    patrol_policies: PathBuf,
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Episodes each strategy plays, unmeasured, before its evaluation (attackers adapt).
    #[arg(long, default_value_t = BURN_IN_EPISODES)]
    burn_in: u64,
}

/// A shipped allocation strategy of either kind: a trained policy pair or the LP's mixed strategies.
pub(super) enum Strategy {
    Learned(Box<AllocTrainer>),
    Lp(Box<LpPolicy>),
}

impl Strategy {
    pub(super) fn load(dir: &Path, game: std::sync::Arc<gsg_core::Game>) -> Result<(Strategy, Option<f64>)> {
        if dir.join(LP_FILE).exists() {
            let p = LpPolicy::load(dir)?;
            let t = p.wall_time_s;
            return Ok((Strategy::Lp(Box::new(p)), Some(t)));
        }
        let (t, m) = AllocTrainer::load(dir, game, Patrol::Random)
            .with_context(|| format!("loading {}", dir.join(ALLOC_MANIFEST).display()))?;
        Ok((Strategy::Learned(Box::new(t)), m.training.time_to_converge_s))
    }

    fn sample(&self, side: Side, seed: u64, episode: u64) -> Option<SideCells> {
        match self {
            Strategy::Learned(t) => Some(t.sample_deployment(side, seed, episode)),
            Strategy::Lp(p) => p.sample(side == Side::Defender, seed, episode),
        }
    }
}

/// Burn-in of [`utility_per_seed`]: episodes played and discarded before measuring, 30 per batch
/// slot of 16, so each slot's attacker score map (an average with rate 0.1, SPEC) has forgotten
/// all but 0.9^30 = 4% of its fresh start.
pub const BURN_IN_EPISODES: u64 = 480;

/// Mean defender utility per seed: `episodes` pairs of sampled deployments (defender and its
/// co-trained attacker) per seed, each played through the patrolling stage by `sim`.
///
/// The protocol (docs/allocation.md): restart `sim` (fresh worlds, episode 0), play `burn_in`
/// episodes of this strategy's own deployments (seed 0, not an evaluation seed) so the
/// persistent attackers have adapted to it, then measure seed by seed. Every strategy is
/// measured on the same episode numbers, and the result does not depend on what `sim` played
/// before.
pub(super) fn utility_per_seed(
    strategy: &Strategy,
    sim: &mut PayoffSimulator,
    seeds: &[u64],
    episodes: u64,
    burn_in: u64,
) -> Vec<f64> {
    sim.restart();
    let warm: Vec<(SideCells, SideCells)> = (0..burn_in)
        .filter_map(|e| Some((strategy.sample(Side::Defender, 0, e)?, strategy.sample(Side::Attacker, 0, e)?)))
        .collect();
    sim.play(&warm);
    seeds
        .iter()
        .map(|&seed| {
            let pairs: Vec<(SideCells, SideCells)> = (0..episodes)
                .filter_map(|e| {
                    Some((strategy.sample(Side::Defender, seed, e)?, strategy.sample(Side::Attacker, seed, e)?))
                })
                .collect();
            let r = sim.play(&pairs);
            r.iter().sum::<f64>() / r.len().max(1) as f64
        })
        .collect()
}

struct Row {
    algo: String,
    utility: MeanSd,
    exploit: Option<f64>,
    converge_s: Option<f64>,
    heat: Vec<f64>,
}

pub fn run(a: Args) -> Result<()> {
    // One libtorch thread: with libtorch's default (one per core) two jobs on a 2-core machine
    // spin against each other and run tens of times slower; the timings are "one core".
    gsg_learn::tch::set_num_threads(1);
    let settings: Vec<String> =
        a.settings.split(',').map(|s| s.trim().to_lowercase()).filter(|s| !s.is_empty()).collect();
    let algos: Vec<String> = a.algos.split(',').map(|s| s.trim().to_lowercase()).filter(|s| !s.is_empty()).collect();
    let out = a.out.join(format!("{0}x{0}", a.grid));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut md = format!(
        "# Defender utility, {0}x{0}\n\n`gsg eval table --grid {0} --settings {1} --algos {2} --episodes {3} --seeds {4}`: mean defender utility over {4} seeds x {3} episodes (standard deviation over seeds), each defender against its co-trained attacker, each algorithm measured from a fresh simulator after {5} unmeasured burn-in episodes of its own deployments (docs/allocation.md); *exploit.*: utility against the best-response attacker allocation (see docs/allocation.md); *ratio*: utility / Random's.\n\n",
        a.grid, a.settings, a.algos, a.episodes, a.seeds, a.burn_in
    );
    let mut csv =
        String::from("setting,algo,utility_mean,utility_sd,ratio_to_random,exploitability,time_to_converge_s\n");
    md += "| setting | algo | utility | sd | ratio to random | exploit. | time to converge (s) |\n|---|---|---|---|---|---|---|\n";
    for setting in &settings {
        let name = format!("{setting}-{}", a.grid);
        let l = super::load_scenario(&name, None, None)?;
        let patrol_dir = a.patrol_policies.join(&name);
        let (patrol, _) = LearnedPatrol::load(&patrol_dir, &l.scenario)
            .with_context(|| format!("loading the patrol policy {}", patrol_dir.display()))?;
        let mut sim = PayoffSimulator::new(l.game.clone(), Patrol::Learned(Box::new(patrol)), 7, 16);
        let mut rows = Vec::new();
        for algo in &algos {
            let dir = a.policies.join(&name).join(algo);
            if !dir.exists() {
                eprintln!("{name}: no {algo} policy at {} — skipped", dir.display());
                continue;
            }
            let (strategy, converge_s) = Strategy::load(&dir, l.game.clone())?;
            let seeds: Vec<u64> = (1..=a.seeds).collect();
            let per_seed = utility_per_seed(&strategy, &mut sim, &seeds, a.episodes, a.burn_in);
            let exploit = (a.exploit_episodes > 0).then(|| {
                let draw = |e: u64| strategy.sample(Side::Defender, 9_999, e).unwrap_or_default();
                gsg_learn::exploit::best_response_attacker(&l.game, a.exploit_episodes, &draw, &mut |p| sim.play(p))
                    .value
            });
            sim.attack_counts = Some(vec![0; l.game.cells()]);
            let pairs: Vec<(SideCells, SideCells)> = (0..a.heatmap_episodes)
                .filter_map(|e| {
                    Some((strategy.sample(Side::Defender, 777, e)?, strategy.sample(Side::Attacker, 777, e)?))
                })
                .collect();
            sim.play(&pairs);
            let heat: Vec<f64> = sim.attack_counts.take().unwrap_or_default().into_iter().map(|c| c as f64).collect();
            eprintln!("{name} {algo}: utility {:.3}", MeanSd::of(&per_seed).mean);
            rows.push(Row { algo: algo.clone(), utility: MeanSd::of(&per_seed), exploit, converge_s, heat });
        }
        let random = rows.iter().find(|r| r.algo == "random").map(|r| r.utility.mean);
        for r in &rows {
            let ratio = random.filter(|x| *x != 0.0).map(|x| r.utility.mean / x);
            let f = |x: Option<f64>| x.map(|v| format!("{v:.3}")).unwrap_or_else(|| "-".into());
            writeln!(
                md,
                "| {} | {} | {:.3} | {:.3} | {} | {} | {} |",
                setting.to_uppercase(),
                r.algo,
                r.utility.mean,
                r.utility.sd,
                f(ratio),
                f(r.exploit),
                f(r.converge_s)
            )?;
            writeln!(
                csv,
                "{},{},{},{},{},{},{}",
                setting.to_uppercase(),
                r.algo,
                r.utility.mean,
                r.utility.sd,
                f(ratio),
                f(r.exploit),
                f(r.converge_s)
            )?;
        }
        let mut panels = vec![("animal density".to_string(), l.density.values().to_vec())];
        panels.extend(rows.iter().map(|r| (r.algo.clone(), r.heat.clone())));
        let png = out.join(format!("heatmap_{name}.png"));
        crate::plot::heatmaps(
            &png,
            &format!("{name}: attacks in {} sampled episodes", a.heatmap_episodes),
            l.game.n(),
            &panels,
        )?;
        writeln!(md, "\n![attack heatmaps {name}](heatmap_{name}.png)\n")?;
    }
    std::fs::write(out.join("table.md"), &md)?;
    std::fs::write(out.join("table.csv"), &csv)?;
    print!("{md}");
    eprintln!("results written to {}", out.display());
    Ok(())
}
