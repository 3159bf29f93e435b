//! `gsg eval geometry`: where each allocation algorithm deploys (gsg_core::geometry) — the
//! attacker's start density and distance to the defenders, the defenders' grouping and coverage —
//! for every training seed, beside uniform deployments, at each beta = kappa level, as Markdown,
//! CSV and start-cell maps. The paper's claim that learned deployments push the attacker away
//! from high density is tested against the attacker co-trained with the uniform defender (the
//! Random algorithm).

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args as ClapArgs;
use gsg_core::geometry::{Geometry, MeanTest};
use gsg_core::rollout::MeanSd;
use gsg_core::{Allocation, Game};
use gsg_learn::alloc_policy::AllocAlgo;

#[derive(ClapArgs)]
pub struct Args {
    #[command(flatten)]
    sel: super::common::SettingsArgs,
    /// beta = kappa levels; a level's policies are `<root>/<setting>-<grid>-b<L>-k<L>/`.
    #[arg(long, default_value = "0")]
    levels: String,
    /// Allocations drawn per training seed (and for the uniform row).
    #[arg(long, default_value_t = 2000)]
    draws: u64,
    /// The draws' seed (episode numbers 0..draws of it).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Folder of allocation policies, as for `gsg eval table`.
    #[arg(long, default_value = "policies/alloc")]
    policies: PathBuf,
    /// Writes `<out>/<N>x<N>/geometry.{md,csv}` and `geometry_<setting>.png`.
    #[arg(long, default_value = "results")]
    out: PathBuf,
}

/// The figures shown in the Markdown table (the CSV has every metric).
const SHOWN: [(&str, &str); 7] = [
    ("attacker_density", "attacker start density"),
    ("attacker_density_rank", "density percentile"),
    ("attacker_to_defender", "attacker to nearest defender"),
    ("attacker_to_ranger", "attacker to nearest ranger"),
    ("coverage", "coverage (density-weighted distance to a defender)"),
    ("within_drones", "within drones"),
    ("drone_to_ranger", "drone to ranger"),
];

struct Row {
    label: String,
    /// Per training seed.
    seeds: Vec<Geometry>,
}

impl Row {
    /// Mean over training seeds of each seed's mean, and the sd over training seeds.
    fn over_seeds(&self, metric: &str) -> MeanSd {
        let means: Vec<f64> = self.seeds.iter().map(|g| MeanSd::of(&g.metric(metric)).mean).collect();
        MeanSd::of(&means)
    }
    fn pooled(&self, metric: &str) -> Vec<f64> {
        self.seeds.iter().flat_map(|g| g.metric(metric)).collect()
    }
}

/// A claim that `metric` is lower under this row than in `base`: it holds when the pooled
/// one-sided Welch test holds at 5% and most training seeds' means are lower too.
fn claim(r: &Row, metric: &str, base: &[f64]) -> String {
    let t = MeanTest::less(&r.pooled(metric), base);
    let k = r.seeds.len();
    let below = r.seeds.iter().filter(|g| MeanSd::of(&g.metric(metric)).mean < t.b.mean).count();
    format!(
        "{} ({:.3} vs {:.3}, p {:.2}; lower in {below} of {k} training seeds)",
        if t.holds() && 2 * below > k { "holds" } else { "**does not hold**" },
        t.a.mean,
        t.b.mean,
        t.p_value
    )
}

fn draws(game: &std::sync::Arc<Game>, n: u64, mut f: impl FnMut(u64) -> Allocation) -> Geometry {
    let mut g = Geometry::new(game);
    for ep in 0..n {
        g.add(game, &f(ep));
    }
    g
}

pub fn run(a: Args) -> Result<()> {
    let levels = super::common::parse_levels(&a.levels)?;
    let algos = super::common::parse_algos("--algos", &a.sel.algos)?;
    let out = a.out.join(format!("{0}x{0}", a.sel.grid));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut md = format!(
        "# Allocation geometry, {g}x{g}\n\n`gsg eval geometry --grid {g} --settings {} --levels {} --algos {} --draws {} --seed {}`: \
         {} deployments of both sides drawn from each allocation policy per training seed (its defender with its \
         co-trained attacker), and {} uniform ones. Mean over training seeds (± sd over training seeds); Manhattan \
         distances in cells; *density percentile*: the share of cells with less density than the attacker's start; \
         *coverage*: the density-weighted mean distance from a cell to its nearest defender (lower: the animals are \
         nearer help). **pushed away** tests the paper's claim that learned deployments push the attacker away \
         from high density: the algorithm's attacker starts at lower density than the attacker co-trained against the \
         uniform defender (Random); **drones grouped** its claim that the drones deploy as one group: a lower mean \
         distance within drones than uniform deployments'. Each holds when a one-sided Welch test over the pooled draws \
         holds at 5% and most training seeds' means are lower too (the draws of one seed share its policy, so the \
         p-value alone overstates the evidence).\n\n",
        a.sel.settings,
        a.levels,
        a.sel.algos,
        a.draws,
        a.seed,
        a.draws,
        a.draws,
        g = a.sel.grid
    );
    let mut csv =
        String::from("setting,beta_kappa,algo,training_seeds,draws,metric,mean,sd_over_training_seeds,pooled_sd\n");
    let mut distinct_csv = String::new();
    for setting in a.sel.settings.split(',').map(|s| s.trim().to_lowercase()).filter(|s| !s.is_empty()) {
        for &level in &levels {
            let preset = format!("{setting}-{}", a.sel.grid);
            let l = super::common::load_scenario(&preset, Some(level), Some(level))?;
            let name = gsg_learn::shipped::shipped_name(&l.scenario);
            let game = &l.game;
            let mut rows = vec![Row {
                label: "uniform (both sides)".into(),
                seeds: vec![draws(game, a.draws, |ep| Allocation::uniform(game, a.seed, ep))],
            }];
            for &algo in &algos {
                let dirs = super::common::seed_dirs(&a.policies.join(&name).join(algo.name()));
                if dirs.is_empty() {
                    continue;
                }
                let mut seeds = Vec::new();
                for d in dirs {
                    let deploy = super::common::deployments(game, Some(&d), None)?;
                    seeds.push(draws(game, a.draws, |ep| deploy.allocation(a.seed, ep)));
                }
                rows.push(Row { label: algo.name().to_string(), seeds });
            }
            if rows.len() == 1 {
                eprintln!("{name}: no allocation policy under {} — no section", a.policies.join(&name).display());
                continue;
            }
            let random =
                rows.iter().find(|r| r.label == AllocAlgo::Random.name()).map(|r| r.pooled("attacker_density"));
            writeln!(
                md,
                "## {} (beta = kappa = {level})\n\n| algo | training seeds | {} | distinct defender / attacker deployments per seed | pushed away | drones grouped |\n|---|---|{}---|---|---|",
                setting.to_uppercase(),
                SHOWN.iter().map(|(_, h)| *h).collect::<Vec<_>>().join(" | "),
                "---|".repeat(SHOWN.len())
            )?;
            for r in &rows {
                let k = r.seeds.len();
                let cells: Vec<String> = SHOWN
                    .iter()
                    .map(|(m, _)| {
                        let s = r.over_seeds(m);
                        if k > 1 { format!("{:.3} ± {:.3}", s.mean, s.sd) } else { format!("{:.3}", s.mean) }
                    })
                    .collect();
                let distinct: Vec<String> = r
                    .seeds
                    .iter()
                    .map(|g| {
                        let (d, at) = g.distinct();
                        format!("{d}/{at}")
                    })
                    .collect();
                let learned = r.label != AllocAlgo::Random.name() && !r.label.starts_with("uniform");
                let pushed = match &random {
                    Some(base) if learned => claim(r, "attacker_density", base),
                    _ => "-".into(),
                };
                let grouped =
                    if learned { claim(r, "within_drones", &rows[0].pooled("within_drones")) } else { "-".into() };
                writeln!(
                    md,
                    "| {} | {k} | {} | {} | {pushed} | {grouped} |",
                    r.label,
                    cells.join(" | "),
                    distinct.join(", ")
                )?;
                for m in Geometry::METRICS {
                    let s = r.over_seeds(m);
                    let pooled = MeanSd::of(&r.pooled(m));
                    writeln!(
                        csv,
                        "{},{level},{},{k},{},{m},{:.4},{:.4},{:.4}",
                        setting.to_uppercase(),
                        r.label,
                        r.seeds.iter().map(|g| g.len()).sum::<usize>(),
                        s.mean,
                        s.sd,
                        pooled.sd
                    )?;
                }
                for (i, g) in r.seeds.iter().enumerate() {
                    let (d, at) = g.distinct();
                    writeln!(distinct_csv, "{},{level},{},{i},{d},{at}", setting.to_uppercase(), r.label)?;
                }
            }
            md.push('\n');
            // Start-cell maps of the first training seed: defenders, then attackers.
            let mut def_panels = vec![("animal density".to_string(), l.density.values().to_vec())];
            let mut att_panels = def_panels.clone();
            for r in rows.iter().skip(1) {
                let (dc, ac) = r.seeds[0].starts();
                let f = |c: &[u64]| c.iter().map(|&x| x as f64).collect::<Vec<f64>>();
                def_panels.push((format!("{} defenders", r.label), f(dc)));
                att_panels.push((format!("{} attackers", r.label), f(ac)));
            }
            if def_panels.len() > 1 {
                for (who, panels) in [("defenders", &def_panels), ("attackers", &att_panels)] {
                    let png = out.join(format!("geometry_{name}_{who}.png"));
                    crate::plot::heatmaps(
                        &png,
                        &format!("{name}: {who}' start cells in {} draws (training seed 0)", a.draws),
                        game.n(),
                        panels,
                    )?;
                    writeln!(md, "![{name} {who}](geometry_{name}_{who}.png)\n")?;
                }
            }
        }
    }
    std::fs::write(out.join("geometry.md"), &md).with_context(|| format!("writing {}", out.display()))?;
    std::fs::write(out.join("geometry.csv"), &csv)?;
    std::fs::write(
        out.join("geometry_distinct.csv"),
        String::from("setting,beta_kappa,algo,training_seed,distinct_defender,distinct_attacker\n") + &distinct_csv,
    )?;
    print!("{md}");
    eprintln!("written {}/geometry.{{md,csv}}, geometry_distinct.csv, geometry_*.png", out.display());
    Ok(())
}
