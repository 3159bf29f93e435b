//! `gsg eval sweep`: the uncertainty sweep (the paper's Fig. 5) — defender utility at
//! beta = kappa in {0, 0.25, 0.75} for each setting, as a grouped bar chart, Markdown and CSV.
//!
//! Per setting and level it plays the shipped patrol policy of that level (`policies/<s>-<N>` at
//! 0, `policies/<s>-<N>-b<L>-k<L>` otherwise) against random patrol and the sweep heuristic, all
//! with uniform random allocations of both sides on the same seeds: the patrolling stage of the
//! sweep. Where allocation policies of the level are shipped (`policies/alloc/<name>/random` and
//! `.../copo`, ..., trained with that level's patrol policy) it also plays the allocation stage:
//! each algorithm's defender allocation (Random, PG, OptGradFP, LP, coPO), against its co-trained
//! attacker allocation, with the level's learned patrol — CombSGPO under uncertainty and its
//! baselines. A level without a shipped policy gets no bar and says so.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args as ClapArgs;
use gsg_core::rollout::{self, MeanSd};
use gsg_learn::alloc::{Patrol, PayoffSimulator};
use gsg_learn::policy::LearnedPatrol;

use super::common::{allocation_policy as load_policy, seed_dirs};
use gsg_learn::embed::Side;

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
    /// Allocation algorithms of the allocation stage (each where its policy of the level is shipped).
    #[arg(long, default_value = "random,pg,optgradfp,lp,copo")]
    alloc_algos: String,
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Episodes each allocation strategy plays, unmeasured, before its evaluation (see
    /// `gsg eval table --burn-in`).
    #[arg(long, default_value_t = gsg_learn::alloc_eval::BURN_IN_PER_SLOT * super::common::EVAL_BATCH as u64)]
    burn_in: u64,
}

/// How the tables name an allocation algorithm.
fn algo_label(algo: &str) -> String {
    match algo {
        "random" => "Random".into(),
        "pg" => "PG".into(),
        "optgradfp" => "OptGradFP".into(),
        "lp" => "LP".into(),
        "copo" => "coPO".into(),
        other => other.to_string(),
    }
}

pub fn run(a: Args) -> Result<()> {
    let seeds = super::common::parse_seeds(&a.seeds)?;
    let levels = super::common::parse_levels(&a.levels)?;
    let settings: Vec<String> = a.settings.split(',').map(|s| s.trim().to_uppercase()).collect();
    let algos: Vec<String> =
        a.alloc_algos.split(',').map(|s| s.trim().to_lowercase()).filter(|s| !s.is_empty()).collect();
    let mut series =
        vec!["random patrol".to_string(), "sweep heuristic".to_string(), "learned patrol (DDQN)".to_string()];
    series.extend(algos.iter().map(|al| match al.as_str() {
        "copo" => "coPO allocation + DDQN (CombSGPO)".to_string(),
        other => format!("{} allocation + DDQN", algo_label(other)),
    }));
    let alloc_header: String = algos.iter().map(|al| format!(" {} allocation |", algo_label(al))).collect();
    let alloc_rule: String = algos.iter().map(|_| "---|").collect();
    let mut groups = Vec::new();
    let mut values = Vec::new();
    let mut md = String::new();
    let mut csv = String::from("setting,beta_kappa,policy,utility_mean,utility_sd,captures,fled\n");
    writeln!(
        md,
        "# Uncertainty sweep, {g}x{g}\n\n`gsg eval sweep --grid {g} --settings {} --levels {} --episodes {} --seeds {}`: mean \
         defender utility over {} seeds x {} episodes (standard deviation over seeds). Patrolling stage: uniform random \
         allocations of both sides, greedy learned patrol; *learned / random*: learned patrol over random patrol. \
         Allocation stage (the level's learned patrol playing): each algorithm's defender allocation policy trained \
         with that patrol policy, against its co-trained attacker allocation, after {} unmeasured burn-in episodes \
         (docs/allocation.md); *coPO / Random*: the paper's ratio.\n\n| setting | beta = kappa | random patrol | \
         sweep heuristic | learned patrol | learned / random |{alloc_header} coPO / Random |\n|---|---|---|---|---|---|{alloc_rule}---|",
        a.settings,
        a.levels,
        a.episodes,
        a.seeds,
        seeds.len(),
        a.episodes,
        a.burn_in,
        g = a.grid
    )?;
    for s in &settings {
        for &level in &levels {
            let preset = format!("{}-{}", s.to_lowercase(), a.grid);
            let l = super::common::load_scenario(&preset, Some(level), Some(level))?;
            let name = gsg_learn::shipped::shipped_name(&l.scenario);
            let dir = a.policies.join(&name);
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
            let alloc_root = a.alloc_policies.join(&name);
            let shipped: Vec<bool> = algos.iter().map(|al| alloc_root.join(al).is_dir()).collect();
            let mut alloc: Vec<Option<MeanSd>> = vec![None; algos.len()];
            match patrol {
                Some(p) if shipped.iter().any(|&x| x) => {
                    let mut sim = PayoffSimulator::new(
                        l.game.clone(),
                        Patrol::Learned(Box::new(p)),
                        7,
                        super::common::EVAL_BATCH,
                    );
                    for (k, al) in algos.iter().enumerate() {
                        if !shipped[k] {
                            eprintln!(
                                "{s} at {level}: no {al} allocation policy {} (no bar)",
                                alloc_root.join(al).display()
                            );
                            continue;
                        }
                        // Mean over training seeds (sd over them); one training seed: sd over
                        // evaluation seeds.
                        let mut means = Vec::new();
                        let mut last = Vec::new();
                        for dir in seed_dirs(&alloc_root.join(al)) {
                            let st = load_policy(&dir, &l.game)?;
                            let (d, at) =
                                (|s, e| st.sample(Side::Defender, s, e), |s, e| st.sample(Side::Attacker, s, e));
                            last = gsg_learn::alloc_eval::utility_per_seed(
                                &mut sim, &d, &at, &seeds, a.episodes, a.burn_in,
                            );
                            means.push(gsg_learn::alloc_eval::mean(&last));
                        }
                        alloc[k] = Some(if means.len() > 1 { MeanSd::of(&means) } else { MeanSd::of(&last) });
                    }
                }
                _ => eprintln!(
                    "{s} at {level}: no allocation policies under {} (no allocation bars)",
                    alloc_root.display()
                ),
            }
            let of = |name: &str| algos.iter().position(|al| al == name).and_then(|k| alloc[k]);
            let alloc_ratio = match (of("random"), of("copo")) {
                (Some(r), Some(c)) => format!("{:.2}", c.mean / r.mean),
                _ => "-".into(),
            };
            let alloc_cells: String = alloc
                .iter()
                .map(|m| m.map_or(" not trained |".into(), |m| format!(" {:.2} ({:.2}) |", m.mean, m.sd)))
                .collect();
            let cell = |e: &Option<rollout::Evaluation>| match e {
                Some(e) => format!("{:.2} ({:.2})", e.utility.mean, e.utility.sd),
                None => "not trained".to_string(),
            };
            let ratio = learned.as_ref().map(|e| format!("{:.2}", e.utility.mean / random.utility.mean));
            writeln!(
                md,
                "| {s} | {level} | {} | {} | {} | {} |{alloc_cells} {alloc_ratio} |",
                cell(&Some(random.clone())),
                cell(&Some(sweep.clone())),
                cell(&learned),
                ratio.unwrap_or_else(|| "-".into()),
            )?;
            for (al, m) in algos.iter().zip(&alloc) {
                if let Some(m) = m {
                    writeln!(csv, "{s},{level},{al}_allocation,{},{},,", m.mean, m.sd)?;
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
            let mut row = vec![v(&random), v(&sweep), learned.as_ref().and_then(v)];
            row.extend(alloc.iter().map(|m| m.map(|x| (x.mean, x.sd))));
            values.push(row);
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
