use std::path::PathBuf;

use anyhow::Result;
use clap::{Args as ClapArgs, Subcommand};
use gsg_learn::policy::{self, LearnedPatrol};

#[derive(Subcommand)]
pub enum Command {
    /// Greedy evaluation of a patrol policy against random patrol and the sweep heuristic.
    Patrol(PatrolArgs),
    /// The allocation tables led by each defender's worst case (best response and cross-play),
    /// the paper-comparable co-trained utility, time to converge, cross-play matrices and attack
    /// heatmaps, as Markdown, CSV, JSON and PNG.
    Table(super::eval_table::Args),
    /// A defender allocation policy's or planned deployment's worst case: the best-response
    /// attacker allocation and the attacker's best cells.
    Exploit(super::eval_table::ExploitArgs),
    /// Learning curves side by side: one column of several `alloc_log.csv` (or any CSV with an
    /// `iteration` column), smoothed, as a PNG.
    Curves(CurvesArgs),
    /// The uncertainty sweep (the paper's Fig. 5): utility at beta = kappa in {0, 0.25, 0.75},
    /// as a bar chart, Markdown and CSV.
    Sweep(super::eval_sweep::Args),
    /// Where each allocation algorithm deploys: the attacker's start density and distance to
    /// the defenders, the defenders' grouping and coverage, beside uniform deployments.
    Geometry(super::eval_geometry::Args),
}

#[derive(ClapArgs)]
pub struct PatrolArgs {
    #[command(flatten)]
    scenario: super::common::ScenarioRequired,
    /// A policy folder written by `gsg train patrol`.
    #[arg(long)]
    policy: PathBuf,
    /// Episodes per seed.
    #[arg(long, default_value_t = 150)]
    episodes: u64,
    #[arg(long, default_value = "1,2,3,4,5")]
    seeds: String,
    #[arg(long)]
    json: bool,
    /// Store the figures in the policy's manifest.json (`evaluation`).
    #[arg(long)]
    write_manifest: bool,
}

pub fn run(a: Command) -> Result<()> {
    match a {
        Command::Patrol(p) => eval_patrol(p),
        Command::Table(t) => super::eval_table::run(t),
        Command::Exploit(x) => super::eval_table::run_exploit(x),
        Command::Curves(c) => curves(c),
        Command::Sweep(s) => super::eval_sweep::run(s),
        Command::Geometry(g) => super::eval_geometry::run(g),
    }
}

#[derive(ClapArgs)]
pub struct CurvesArgs {
    /// `LABEL=FILE.csv`, one per series.
    #[arg(required = true)]
    series: Vec<String>,
    /// The column to plot.
    #[arg(long, default_value = "payoff")]
    column: String,
    /// Moving-average window (rows).
    #[arg(long, default_value_t = 100)]
    window: usize,
    #[arg(long, default_value = "")]
    title: String,
    #[arg(long)]
    out: PathBuf,
}

fn curves(a: CurvesArgs) -> Result<()> {
    use anyhow::Context as _;
    let mut series = Vec::new();
    for s in &a.series {
        let (label, file) = s.split_once('=').with_context(|| format!("{s:?}: expected LABEL=FILE.csv"))?;
        let text = std::fs::read_to_string(file).with_context(|| format!("reading {file}"))?;
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
        let col = header
            .iter()
            .position(|h| *h == a.column)
            .with_context(|| format!("{file}: no column {:?} (columns: {})", a.column, header.join(", ")))?;
        let x = header.iter().position(|h| *h == "iteration" || *h == "round" || *h == "episode");
        let mut pts = Vec::new();
        for (i, line) in lines.enumerate() {
            let f: Vec<&str> = line.split(',').collect();
            let y: f64 = f
                .get(col)
                .and_then(|v| v.parse().ok())
                .with_context(|| format!("{file}: row {}: column {:?} is not a number", i + 2, a.column))?;
            let xv = x.and_then(|k| f.get(k)).and_then(|v| v.parse().ok()).unwrap_or(i as f64);
            pts.push((xv, y));
        }
        series.push((label.to_string(), pts));
    }
    crate::plot::curves(&a.out, &a.title, "iteration", &a.column, &series, a.window)?;
    eprintln!("written {}", a.out.display());
    Ok(())
}

fn eval_patrol(a: PatrolArgs) -> Result<()> {
    let l = a.scenario.load()?;
    let seeds = super::common::parse_seeds(&a.seeds)?;
    let (mut learned, notes) = LearnedPatrol::load(&a.policy, &l.scenario)?;
    for n in notes {
        eprintln!("note: {n}");
    }
    let ev = super::common::compare(&l, &mut learned, &seeds, a.episodes)?;
    let j = super::common::evaluation_json(&l.origin, &seeds, a.episodes, &ev);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        println!("scenario {} · {} episodes per seed · seeds {:?}", l.origin, a.episodes, seeds);
        super::common::print_table(&ev);
    }
    if a.write_manifest {
        let mut m = policy::read_manifest(&a.policy)?;
        m.evaluation = Some(j);
        policy::write_manifest(&a.policy, &m)?;
        eprintln!("evaluation written to {}", a.policy.join(policy::MANIFEST).display());
    }
    Ok(())
}
