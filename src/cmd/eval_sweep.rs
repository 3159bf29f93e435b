//! `gsg eval sweep`: the uncertainty sweep (the paper's Fig. 5) — defender utility at
//! beta = kappa in {0, 0.25, 0.75} for each setting, as a grouped bar chart, Markdown and CSV.
//!
//! Per setting and level it plays the shipped patrol policy of that level (`policies/<s>-<N>` at
//! 0, `policies/<s>-<N>-b<L>-k<L>` otherwise) against random patrol and the sweep heuristic, all
//! with uniform random allocations of both sides on the same seeds: the patrolling stage of the
//! sweep. Where allocation policies of the level are shipped (`policies/alloc/<name>/random` and
//! `.../copo`, trained with that level's patrol policy) it also plays the allocation stage: the
//! Random and coPO defender allocations, each against its co-trained attacker allocation, with
//! the level's learned patrol — CombSGPO under uncertainty, the paper's bars. A level without a
//! shipped policy gets no bar and says so.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args as ClapArgs;
use gsg_core::rollout::{self, MeanSd};
use gsg_learn::alloc::{Patrol, PayoffSimulator};
use gsg_learn::policy::LearnedPatrol;

use super::eval_table::{Strategy, utility_per_seed};

#[derive(ClapArgs)]
pub struct Args {
    #[arg(long, default_value_t = 15)]
    grid: usize,
    #[arg(long, default_value = "SS,MS")]
    settings: String,
    /// beta = kappa levels.
    #[arg(long, default_value = "0,0.25,0.75")]
    levels: String,
    /// Episodes per seed.
    #[arg(long, default_value_t = 150)]
    episodes: u64,
    #[arg(long, default_value = "1,2,3,4,5")]
    seeds: String,
    /// Folder of patrol policies.
    #[arg(long, default_value = "policies")]
    policies: PathBuf,
    /// Folder of allocation policies: `<root>/<name>/{random,copo}/`.
    #[arg(long, default_value = "policies/alloc")]
    alloc_policies: PathBuf,
    #[arg(long, default_value = "results")]
    out: PathBuf,
}

fn policy_name(setting: &str, grid: usize, level: f64) -> String {
    let base = format!("{}-{grid}", setting.to_lowercase());
    if level == 0.0 { base } else { format!("{base}-b{level}-k{level}") }
}

pub fn run(a: Args) -> Result<()> {
    // One libtorch thread: with libtorch's default (one per core) two jobs on a 2-core machine
    // spin against each other and run tens of times slower; the timings are "one core".
    gsg_learn::tch::set_num_threads(1);
    let seeds = super::train::parse_seeds(&a.seeds)?;
    let levels: Vec<f64> = a
        .levels
        .split(',')
        .map(|s| s.trim().parse::<f64>().with_context(|| format!("--levels: {s:?} is not a number")))
        .collect::<Result<_>>()?;
    let settings: Vec<String> = a.settings.split(',').map(|s| s.trim().to_uppercase()).collect();
    let series = [
        "random patrol".to_string(),
        "sweep heuristic".to_string(),
        "learned patrol (DDQN)".to_string(),
        "Random allocation + DDQN".to_string(),
        "coPO allocation + DDQN (CombSGPO)".to_string(),
    ];
    let mut groups = Vec::new();
    let mut values = Vec::new();
    let mut md = String::new();
    let mut csv = String::from("setting,beta_kappa,policy,utility_mean,utility_sd,captures,fled\n");
    writeln!(
        md,
        "# Uncertainty sweep, {g}x{g}\n\n`gsg eval sweep --grid {g} --settings {} --levels {} --episodes {} --seeds {}`: mean \
         defender utility over {} seeds x {} episodes (standard deviation over seeds). Patrolling stage: uniform random \
         allocations of both sides, greedy learned patrol; *learned / random*: learned patrol over random patrol. \
         Allocation stage (the level's learned patrol playing): the Random and coPO defender allocation policies, each \
         against its co-trained attacker allocation; *coPO / Random*: the paper's ratio.\n\n| setting | beta = kappa \
         | random patrol | sweep heuristic | learned patrol | learned / random | Random allocation | coPO allocation \
         | coPO / Random |\n|---|---|---|---|---|---|---|---|---|",
        a.settings,
        a.levels,
        a.episodes,
        a.seeds,
        seeds.len(),
        a.episodes,
        g = a.grid
    )?;
    for s in &settings {
        for &level in &levels {
            let preset = format!("{}-{}", s.to_lowercase(), a.grid);
            let l = super::load_scenario(&preset, Some(level), Some(level))?;
            let dir = a.policies.join(policy_name(s, a.grid, level));
            let random = rollout::evaluate(&l.game, &mut gsg_core::RandomPatrol, &seeds, a.episodes)?;
            let sweep = rollout::evaluate(&l.game, &mut gsg_core::SweepPatrol::new(&l.game), &seeds, a.episodes)?;
            // The level's patrol policy, loaded once: evaluated alone, then playing the allocations.
            let mut patrol = if dir.join(gsg_learn::policy::MANIFEST).is_file() {
                let (p, _) = LearnedPatrol::load(&dir, &l.scenario)
                    .with_context(|| format!("loading patrol policy {}", dir.display()))?;
                Some(p)
            } else {
                eprintln!("{s} at {level}: no patrol policy {} (no learned bar)", dir.display());
                None
            };
            let learned = match patrol.as_mut() {
                Some(p) => Some(rollout::evaluate(&l.game, p, &seeds, a.episodes)?),
                None => None,
            };
            // The allocation stage at this level, where both policies are shipped.
            let alloc_root = a.alloc_policies.join(policy_name(s, a.grid, level));
            let alloc = match (patrol, alloc_root.join("random").is_dir() && alloc_root.join("copo").is_dir()) {
                (Some(p), true) => {
                    let mut sim = PayoffSimulator::new(l.game.clone(), Patrol::Learned(Box::new(p)), 7, 16);
                    let mut out = Vec::new();
                    for algo in ["random", "copo"] {
                        let (st, _) = Strategy::load(&alloc_root.join(algo), l.game.clone())?;
                        out.push(MeanSd::of(&utility_per_seed(&st, &mut sim, &seeds, a.episodes)));
                    }
                    Some((out[0], out[1]))
                }
                _ => {
                    eprintln!(
                        "{s} at {level}: no allocation policies {}/{{random,copo}} (no allocation bars)",
                        alloc_root.display()
                    );
                    None
                }
            };
            let cell = |e: &Option<rollout::Evaluation>| match e {
                Some(e) => format!("{:.2} ({:.2})", e.utility.mean, e.utility.sd),
                None => "not trained".to_string(),
            };
            let ratio = learned.as_ref().map(|e| format!("{:.2}", e.utility.mean / random.utility.mean));
            writeln!(
                md,
                "| {s} | {level} | {} | {} | {} | {} | {} | {} | {} |",
                cell(&Some(random.clone())),
                cell(&Some(sweep.clone())),
                cell(&learned),
                ratio.unwrap_or_else(|| "-".into()),
                alloc.as_ref().map_or("not trained".into(), |(r, _)| format!("{:.2} ({:.2})", r.mean, r.sd)),
                alloc.as_ref().map_or("not trained".into(), |(_, c)| format!("{:.2} ({:.2})", c.mean, c.sd)),
                alloc.as_ref().map_or("-".into(), |(r, c)| format!("{:.2}", c.mean / r.mean)),
            )?;
            if let Some((r, c)) = &alloc {
                for (name, m) in [("random_allocation", r), ("copo_allocation", c)] {
                    writeln!(csv, "{s},{level},{name},{},{},,", m.mean, m.sd)?;
                }
            }
            for (name, e) in [("random", Some(&random)), ("sweep", Some(&sweep)), ("learned", learned.as_ref())] {
                if let Some(e) = e {
                    writeln!(
                        csv,
                        "{s},{level},{name},{},{},{},{}",
                        e.utility.mean, e.utility.sd, e.captures.mean, e.fled.mean
                    )?;
                }
            }
            eprintln!(
                "{s} beta=kappa={level}: random {:.2}, sweep {:.2}, learned {}",
                random.utility.mean,
                sweep.utility.mean,
                cell(&learned)
            );
            groups.push(format!("{s} {level}"));
            let v = |e: &rollout::Evaluation| Some((e.utility.mean, e.utility.sd));
            let m = |x: &MeanSd| Some((x.mean, x.sd));
            values.push(vec![
                v(&random),
                v(&sweep),
                learned.as_ref().and_then(v),
                alloc.as_ref().and_then(|(r, _)| m(r)),
                alloc.as_ref().and_then(|(_, c)| m(c)),
            ]);
        }
    }
    let dir = a.out.join(format!("{g}x{g}", g = a.grid));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let png = dir.join("uncertainty_sweep.png");
    crate::plot::grouped_bars(
        &png,
        &format!("Defender utility under uncertainty ({g}x{g}, beta = kappa)", g = a.grid),
        "defender utility",
        &groups,
        &series,
        &values,
    )?;
    writeln!(md, "\n![uncertainty sweep](uncertainty_sweep.png)")?;
    std::fs::write(dir.join("uncertainty_sweep.md"), &md).with_context(|| format!("writing {}", dir.display()))?;
    std::fs::write(dir.join("uncertainty_sweep.csv"), &csv).with_context(|| format!("writing {}", dir.display()))?;
    print!("{md}");
    println!("results written to {}", dir.display());
    Ok(())
}
