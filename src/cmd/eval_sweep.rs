//! `gsg eval sweep`: the uncertainty sweep (the paper's Fig. 5) — defender utility at
//! beta = kappa in {0, 0.25, 0.75} for each setting, as a grouped bar chart, Markdown and CSV.
//!
//! Per setting and level it plays the shipped patrol policy of that level (`policies/<s>-<N>` at
//! 0, `policies/<s>-<N>-b<L>-k<L>` otherwise) against random patrol and the sweep heuristic, all
//! with uniform random allocations of both sides on the same seeds: the patrolling stage of the
//! sweep. (The paper's full figure also varies the allocation algorithm; that needs allocation
//! policies trained at every level, which are not shipped yet.) A level without a shipped patrol
//! policy gets no learned bar and says so.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args as ClapArgs;
use gsg_core::rollout;
use gsg_learn::policy::LearnedPatrol;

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
    let series = ["random patrol".to_string(), "sweep heuristic".to_string(), "learned patrol (DDQN)".to_string()];
    let mut groups = Vec::new();
    let mut values = Vec::new();
    let mut md = String::new();
    let mut csv = String::from("setting,beta_kappa,policy,utility_mean,utility_sd,captures,fled\n");
    writeln!(
        md,
        "# Uncertainty sweep, {g}x{g}\n\n`gsg eval sweep --grid {g} --settings {} --levels {} --episodes {} --seeds {}`: mean \
         defender utility over {} seeds x {} episodes (standard deviation over seeds), uniform random allocations of \
         both sides, greedy learned patrol.\n\n| setting | beta = kappa | random patrol | sweep heuristic | learned patrol \
         | learned / random |\n|---|---|---|---|---|---|",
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
            let learned = if dir.join(gsg_learn::policy::MANIFEST).is_file() {
                let (mut p, _) = LearnedPatrol::load(&dir, &l.scenario)
                    .with_context(|| format!("loading patrol policy {}", dir.display()))?;
                Some(rollout::evaluate(&l.game, &mut p, &seeds, a.episodes)?)
            } else {
                eprintln!("{s} at {level}: no patrol policy {} (no learned bar)", dir.display());
                None
            };
            let cell = |e: &Option<rollout::Evaluation>| match e {
                Some(e) => format!("{:.2} ({:.2})", e.utility.mean, e.utility.sd),
                None => "not trained".to_string(),
            };
            let ratio = learned.as_ref().map(|e| format!("{:.2}", e.utility.mean / random.utility.mean));
            writeln!(
                md,
                "| {s} | {level} | {} | {} | {} | {} |",
                cell(&Some(random.clone())),
                cell(&Some(sweep.clone())),
                cell(&learned),
                ratio.unwrap_or_else(|| "-".into())
            )?;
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
            values.push(vec![v(&random), v(&sweep), learned.as_ref().and_then(v)]);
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
