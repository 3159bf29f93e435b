//! `gsg analyze`: the behaviour report of a patrol (gsg_core::behaviour) for the learned policy
//! beside random patrol and the sweep heuristic on the same episodes, or of recorded traces:
//! Markdown, CSV and two pictures.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args as ClapArgs;
use gsg_core::behaviour::{Behaviour, CommCounts, DISTANCE_BINS, NEAR, SINCE_BINS, Share};
use gsg_core::rollout::play_episode;
use gsg_core::trace::TraceLine;
use gsg_core::{Env, PatrolPolicy, RandomPatrol, SweepPatrol};
use gsg_learn::policy::LearnedPatrol;

#[derive(ClapArgs)]
pub struct Args {
    /// A preset (`ss-15`, ...) or a scenario TOML file.
    #[arg(long)]
    scenario: Option<String>,
    #[arg(long)]
    beta: Option<f64>,
    #[arg(long)]
    kappa: Option<f64>,
    /// The learned patrol policy (default: the scenario's shipped one).
    #[arg(long)]
    policy: Option<PathBuf>,
    /// Allocations of both sides from this allocation policy (`gsg train alloc --out`, LP
    /// included) instead of uniform random ones.
    #[arg(long, conflicts_with_all = ["trace", "bag"])]
    alloc_policy: Option<PathBuf>,
    /// Episodes per seed.
    #[arg(long, default_value_t = 200)]
    episodes: u64,
    #[arg(long, default_value = "1,2,3")]
    seeds: String,
    /// Analyse these JSON Lines traces instead (`gsg simulate --trace`, `gsg launch --trace`):
    /// one column per file.
    #[arg(long, num_args = 1.., conflicts_with_all = ["scenario", "policy"])]
    trace: Vec<PathBuf>,
    /// Analyse these recorded bags instead (`gsg launch --record`; folders or .mcap files): one
    /// column per bag, read from its `/gsg/map` and `/gsg/world/state`.
    #[arg(long, num_args = 1.., conflicts_with_all = ["scenario", "policy", "trace"])]
    bag: Vec<PathBuf>,
    /// The folder for behaviour.md, behaviour.csv and the pictures.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    let columns: Vec<(String, Behaviour)> = if !a.trace.is_empty() {
        a.trace.iter().map(|f| Ok((f.display().to_string(), from_trace(f)?))).collect::<Result<_>>()?
    } else if !a.bag.is_empty() {
        a.bag
            .iter()
            .map(|f| {
                let mut b = Behaviour::default();
                for lines in bag_episodes(f)? {
                    b.add_episode(&lines);
                }
                Ok((f.display().to_string(), b))
            })
            .collect::<Result<_>>()?
    } else {
        let Some(scenario) = &a.scenario else {
            bail!("give --scenario (with --policy), or --trace FILE..., or --bag BAG...")
        };
        let l = super::common::load_scenario(scenario, a.beta, a.kappa)?;
        let seeds = super::common::parse_seeds(&a.seeds)?;
        let dir = match &a.policy {
            Some(p) => p.clone(),
            None => gsg_learn::shipped::shipped_patrol(std::path::Path::new("policies"), &l.scenario)
                .with_context(|| format!("no shipped patrol policy for {scenario}: give --policy DIR"))?,
        };
        let (learned, notes) = LearnedPatrol::load(&dir, &l.scenario)
            .with_context(|| format!("loading the patrol policy {}", dir.display()))?;
        for n in notes {
            eprintln!("note: {n}");
        }
        let mut policies: Vec<(String, Box<dyn PatrolPolicy>)> = vec![
            (format!("learned ({})", dir.display()), Box::new(learned)),
            ("random patrol".into(), Box::new(RandomPatrol)),
            ("sweep heuristic".into(), Box::new(SweepPatrol::new(&l.game))),
        ];
        let deploy = super::common::deployments(&l.game, a.alloc_policy.as_deref(), None)?;
        let mut out = Vec::new();
        for (name, p) in policies.iter_mut() {
            let mut b = Behaviour::default();
            for &seed in &seeds {
                let mut env = Env::new(l.game.clone(), seed);
                for ep in 0..a.episodes {
                    let alloc = deploy.allocation(seed, ep);
                    let mut lines = Vec::new();
                    play_episode(&mut env, p.as_mut(), seed, ep, &alloc, |x| lines.push(x))?;
                    b.add_episode(&lines);
                }
                b.tag_moments(seed);
            }
            eprintln!("{name}: {} episodes analysed", b.episodes);
            out.push((name.clone(), b));
        }
        out
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let what = match (&a.scenario, a.trace.is_empty()) {
        (Some(s), true) => format!(
            "`gsg analyze --scenario {s}{}{}{} --episodes {} --seeds {}`: {}, the same episodes for every column",
            a.beta.map(|b| format!(" --beta {b}")).unwrap_or_default(),
            a.kappa.map(|k| format!(" --kappa {k}")).unwrap_or_default(),
            a.alloc_policy.as_ref().map(|d| format!(" --alloc-policy {}", d.display())).unwrap_or_default(),
            a.episodes,
            a.seeds,
            match &a.alloc_policy {
                Some(d) => format!("allocations of both sides from the allocation policy {}", d.display()),
                None => "uniform random allocations of both sides".to_string(),
            }
        ),
        _ if !a.bag.is_empty() => format!(
            "`gsg analyze --bag {}`",
            a.bag.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" ")
        ),
        _ => format!(
            "`gsg analyze --trace {}`",
            a.trace.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" ")
        ),
    };
    let mut md = markdown(&what, &columns);
    md.push_str(&snapshots(&a.out, &columns)?);
    std::fs::write(a.out.join("behaviour.md"), &md).with_context(|| format!("writing {}", a.out.display()))?;
    std::fs::write(a.out.join("behaviour.csv"), csv(&columns))?;
    std::fs::write(a.out.join("claims.json"), serde_json::to_string_pretty(&claims(&columns))?)?;
    pictures(&a.out, &columns)?;
    print!("{md}");
    eprintln!(
        "written {}/behaviour.{{md,csv}}, claims.json, group_distance.png, comm_by_distance.png, snapshots/",
        a.out.display()
    );
    Ok(())
}

/// A recorded bag as trace lines (contract §4), one episode at a time: an episode record (the
/// park from `/gsg/map`, the agent counts from the world states; a bag holds no scenario file, so
/// the record's other scenario fields are zero) and, for every world state after the reset, the
/// step it shows (state `t` follows step `t - 1`: positions, detections, each drone's comm as its
/// action with move 0, statuses, the team reward). What `gsg analyze` reads from it is exactly
/// what it reads from the run's trace (tests/recording.rs).
fn bag_episodes(bag: &std::path::Path) -> Result<Vec<Vec<TraceLine>>> {
    use gsg_core::trace::{AgentMap, EpisodeRecord, StepRecord, TraceScenario};
    let rec = crate::render::load(bag)?;
    let mut episodes: Vec<u64> = rec.states.iter().map(|s| s.episode).collect();
    episodes.sort_unstable();
    episodes.dedup();
    let density: Vec<Vec<f64>> = rec.density.chunks(rec.n).map(|r| r.to_vec()).collect();
    let mut out = Vec::new();
    for e in episodes {
        let states = rec.episode(e)?;
        let first = states[0];
        let (nd, nr, na) = (first.drones.len(), first.rangers.len(), first.attackers.len());
        use gsg_core::AgentId;
        let names: Vec<String> = (0..nd)
            .map(AgentId::drone)
            .chain((0..nr).map(AgentId::ranger))
            .chain((0..na).map(AgentId::attacker))
            .map(|id| id.to_string())
            .collect();
        let cells = |ws: &gsg_msgs::WorldState| -> Result<Vec<[usize; 2]>> {
            let all: Vec<[usize; 2]> = ws
                .drones
                .iter()
                .chain(&ws.rangers)
                .chain(&ws.attackers)
                .map(|c| [usize::from(c.row), usize::from(c.col)])
                .collect();
            if all.len() != names.len() || ws.drone_comm.len() != nd || ws.attacker_status.len() != na {
                bail!(
                    "{}: /gsg/world/state of episode {e} step {} has {} agents, {} comms and {} attacker statuses; \
                     the episode's first state has {nd} drones, {nr} rangers, {na} attackers",
                    bag.display(),
                    ws.t,
                    all.len(),
                    ws.drone_comm.len(),
                    ws.attacker_status.len()
                );
            }
            Ok(all)
        };
        fn map<V>(ks: &[String], vs: Vec<V>) -> AgentMap<V> {
            AgentMap(ks.iter().cloned().zip(vs).collect())
        }
        let mut lines = vec![TraceLine::Episode(EpisodeRecord {
            episode: e,
            scenario: TraceScenario {
                grid: rec.n,
                n_drones: nd,
                n_rangers: nr,
                n_attackers: na,
                horizon: states.last().map(|s| s.t as usize).unwrap_or(0),
                beta: 0.0,
                kappa: 0.0,
                r_capture: 0.0,
                r_attack: 0.0,
                r_comm_hit: 0.0,
                r_comm_miss: 0.0,
            },
            density: density.clone(),
            allocation: map(&names, cells(first)?),
        })];
        for ws in states.iter().filter(|s| s.t >= 1) {
            let pos = cells(ws)?;
            let actions: Vec<usize> =
                (0..names.len()).map(|k| if k < nd { usize::from(ws.drone_comm[k]) } else { 0 }).collect();
            let status = ws
                .attacker_status
                .iter()
                .map(|&s| {
                    gsg_nodes::world::status_of(s).ok_or_else(|| {
                        anyhow::anyhow!(
                            "{}: /gsg/world/state of episode {e} step {}: attacker status {s} is not one of 0-3",
                            bag.display(),
                            ws.t
                        )
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            lines.push(TraceLine::Step(StepRecord {
                episode: e,
                t: ws.t as usize - 1,
                actions: map(&names, actions),
                positions: map(&names, pos),
                detected: map(
                    &names[..nd],
                    (0..nd).map(|k| ws.drone_detected.get(k).copied().unwrap_or(false)).collect(),
                ),
                signal_seen: map(
                    &names[nd + nr..],
                    (0..na).map(|k| ws.signal_seen.get(k).copied().unwrap_or(false)).collect(),
                ),
                status: map(&names[nd + nr..], status),
                rewards: AgentMap(vec![("team".to_string(), ws.team_reward)]),
                done: ws.done,
                missing: Vec::new(),
            }));
        }
        out.push(lines);
    }
    Ok(out)
}

fn from_trace(path: &std::path::Path) -> Result<Behaviour> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut b = Behaviour::default();
    let mut episode: Vec<TraceLine> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let l: TraceLine = serde_json::from_str(line)
            .with_context(|| format!("{}: line {}: not a gsg trace line", path.display(), i + 1))?;
        if matches!(l, TraceLine::Episode(_)) && !episode.is_empty() {
            b.add_episode(&episode);
            episode.clear();
        }
        episode.push(l);
    }
    if !episode.is_empty() {
        b.add_episode(&episode);
    }
    if b.episodes == 0 {
        bail!("{}: no episode in the trace", path.display());
    }
    Ok(b)
}

fn pct(s: &Share) -> String {
    if s.n == 0 {
        "—".into()
    } else {
        format!("{:.1}% [{:.1}, {:.1}] (n {})", 100.0 * s.p, 100.0 * s.lo, 100.0 * s.hi, s.n)
    }
}

fn bin_label(b: (usize, usize)) -> String {
    if b.1 == usize::MAX {
        format!("{}+", b.0)
    } else if b.0 == b.1 {
        b.0.to_string()
    } else {
        format!("{}-{}", b.0, b.1)
    }
}

fn shares(c: &CommCounts) -> (Share, Share) {
    (Share::of(c.signal, c.total()), Share::of(c.notify, c.total()))
}

fn markdown(what: &str, cols: &[(String, Behaviour)]) -> String {
    let mut m = String::new();
    let head = |m: &mut String, first: &str| {
        let _ = writeln!(m, "| {first} | {} |", cols.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>().join(" | "));
        let _ = writeln!(m, "|---|{}", "---|".repeat(cols.len()));
    };
    let _ = writeln!(
        m,
        "# Behaviour of the patrol\n\n{what}; {} episodes per column. Shares with their 95% Wilson interval and count (docs/behaviour.md defines every row).\n",
        cols.first().map_or(0, |c| c.1.episodes)
    );
    let _ = writeln!(m, "## Strategic signalling (the paper's Section 6 claim)\n");
    let _ = writeln!(
        m,
        "After its own detection, a drone's comm in the next step, by the distance from it to the nearest ranger (near: at most {NEAR} cells).\n"
    );
    head(&mut m, "");
    for (label, pick) in [
        ("P(signal | detection, ranger far)", 0usize),
        ("P(signal | detection, ranger near)", 1),
        ("P(notify | detection, ranger near)", 2),
        ("P(notify | detection, ranger far)", 3),
    ] {
        let cells: Vec<String> = cols
            .iter()
            .map(|(_, b)| {
                let (fs, fn_) = shares(&b.after_detection_far);
                let (ns, nn) = shares(&b.after_detection_near);
                pct(&[fs, ns, nn, fn_][pick])
            })
            .collect();
        let _ = writeln!(m, "| {label} | {} |", cells.join(" | "));
    }
    for (label, which) in
        [("signal more when far: one-sided z-test", 0usize), ("notify more when near: one-sided z-test", 1)]
    {
        let cells: Vec<String> = cols
            .iter()
            .map(|(_, b)| {
                let (s, n) = b.strategic_signalling();
                let t = if which == 0 { s } else { n };
                if t.p_value.is_nan() {
                    "no test (a group is empty, or no drone ever uses this comm)".into()
                } else {
                    format!(
                        "**{}** (z {:.2}, p {:.2e})",
                        if t.holds() { "holds" } else { "does not hold" },
                        t.z,
                        t.p_value
                    )
                }
            })
            .collect();
        let _ = writeln!(m, "| {label} | {} |", cells.join(" | "));
    }
    let _ = writeln!(m, "\n### Comm after a detection, by distance to the nearest ranger (signal / notify)\n");
    head(&mut m, "distance");
    for (i, &bin) in DISTANCE_BINS.iter().enumerate() {
        let cells: Vec<String> = cols
            .iter()
            .map(|(_, b)| {
                let (s, n) = shares(&b.after_detection[i]);
                if s.n == 0 { "—".into() } else { format!("{:.1}% / {:.1}% (n {})", 100.0 * s.p, 100.0 * n.p, s.n) }
            })
            .collect();
        let _ = writeln!(m, "| {} | {} |", bin_label(bin), cells.join(" | "));
    }
    let _ = writeln!(m, "\n## Comms without a detection, and against the steps since the team's last detection\n");
    head(&mut m, "");
    let row = |m: &mut String, label: &str, f: &dyn Fn(&Behaviour) -> String| {
        let _ = writeln!(m, "| {label} | {} |", cols.iter().map(|(_, b)| f(b)).collect::<Vec<_>>().join(" | "));
    };
    row(&mut m, "signal without own detection (deceptive)", &|b| pct(&shares(&b.without_detection).0));
    row(&mut m, "notify without own detection", &|b| pct(&shares(&b.without_detection).1));
    row(&mut m, "signal / notify before the team's first detection", &|b| {
        let (s, n) = shares(&b.before_any_detection);
        format!("{:.1}% / {:.1}% (n {})", 100.0 * s.p, 100.0 * n.p, s.n)
    });
    for (i, &bin) in SINCE_BINS.iter().enumerate() {
        let steps = if bin == (1, 1) { "step" } else { "steps" };
        row(&mut m, &format!("signal / notify, {} {steps} since a detection", bin_label(bin)), &|b| {
            let (s, n) = shares(&b.since_detection[i]);
            if s.n == 0 { "—".into() } else { format!("{:.1}% / {:.1}% (n {})", 100.0 * s.p, 100.0 * n.p, s.n) }
        });
    }
    let _ = writeln!(m, "\n## Outcomes\n");
    head(&mut m, "");
    row(&mut m, "signals per episode", &|b| format!("{:.2}", b.signals as f64 / b.episodes.max(1) as f64));
    row(&mut m, "signals on target (an active attacker in the cell)", &|b| {
        pct(&Share::of(b.signals_on_target, b.signals))
    });
    row(&mut m, "of those, an attacker starts to flee", &|b| {
        pct(&Share::of(b.signals_on_target_flee, b.signals_on_target))
    });
    row(&mut m, "flees per episode", &|b| format!("{:.3}", b.flees as f64 / b.episodes.max(1) as f64));
    row(&mut m, "captures per episode", &|b| format!("{:.3}", b.captures as f64 / b.episodes.max(1) as f64));
    row(&mut m, &format!("notify rate in the {} steps up to a capture", gsg_core::behaviour::BEFORE_CAPTURE), &|b| {
        pct(&Share::of(b.notifies_before_capture, b.steps_before_capture))
    });
    row(&mut m, "notify rate over all drone-steps", &|b| pct(&Share::of(b.notifies, b.drone_steps)));
    let _ = writeln!(m, "\n## Group structure (mean Manhattan distance; `group_distance.png` over time)\n");
    head(&mut m, "");
    for (i, label) in ["within drones", "within rangers", "drone to ranger"].iter().enumerate() {
        row(&mut m, label, &|b| {
            let g = b.group_means();
            let mean = g.iter().map(|(_, v)| v[i]).sum::<f64>() / g.len().max(1) as f64;
            format!("{mean:.2}")
        });
    }
    m
}

/// A column's short name for file names: `learned`, `random`, `sweep`, or a trace file's stem.
fn slug(name: &str) -> String {
    let base = std::path::Path::new(name.split_whitespace().next().unwrap_or("column"))
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let s: String = base.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect();
    if s.is_empty() { "column".into() } else { s }
}

/// The first moment of each kind per column (gsg_core::behaviour::Moment: a rule fixed in
/// advance, the first one found), drawn into `snapshots/<column>-<kind>.png`; returns the report's
/// section.
fn snapshots(dir: &std::path::Path, cols: &[(String, Behaviour)]) -> Result<String> {
    use gsg_core::behaviour::MomentKind;
    let sdir = dir.join("snapshots");
    std::fs::create_dir_all(&sdir).with_context(|| format!("creating {}", sdir.display()))?;
    // A report's pictures are only its own: those of an earlier run in this folder go.
    for e in std::fs::read_dir(&sdir).with_context(|| format!("reading {}", sdir.display()))? {
        let p = e?.path();
        if p.extension().is_some_and(|x| x == "png") {
            std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
        }
    }
    let mut m = String::new();
    let _ = writeln!(
        m,
        "\n## Snapshots (the first moment of each kind; boxed: the drones it is about, star: an attacker fleeing now, \
         X: a capture; grey drones signal, yellow notify)\n"
    );
    let _ = writeln!(m, "| moment | {} |", cols.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>().join(" | "));
    let _ = writeln!(m, "|---|{}", "---|".repeat(cols.len()));
    let mut used = std::collections::BTreeSet::new();
    let slugs: Vec<String> = cols
        .iter()
        .enumerate()
        .map(|(i, (n, _))| {
            let s = slug(n);
            if used.insert(s.clone()) { s } else { format!("{s}-{i}") }
        })
        .collect();
    for kind in MomentKind::ALL {
        let mut cells = Vec::new();
        for ((_, b), s) in cols.iter().zip(&slugs) {
            match b.moments.iter().find(|x| x.kind == kind) {
                Some(x) => {
                    let file = format!("{s}-{}.png", kind.name());
                    let drones: Vec<String> = x.drones_of_note.iter().map(|k| format!("drone_{k}")).collect();
                    let dist = x.ranger_distance.map(|d| format!(", nearest ranger {d} cells")).unwrap_or_default();
                    let caption = format!(
                        "{}: episode {} step {} ({}{dist})",
                        kind.describe(),
                        x.episode,
                        x.t,
                        drones.join(", ")
                    );
                    crate::render::snapshot(x, &caption, &sdir.join(&file))?;
                    cells.push(format!("[episode {} step {}](snapshots/{file})", x.episode, x.t));
                }
                None => cells.push(format!("none in {} episodes", b.episodes)),
            }
        }
        let _ = writeln!(m, "| {} | {} |", kind.describe(), cells.join(" | "));
    }
    Ok(m)
}

/// The paper's claims per column, as numbers and verdicts (for summaries across settings).
fn claims(cols: &[(String, Behaviour)]) -> serde_json::Value {
    let test = |t: gsg_core::behaviour::ProportionTest| {
        serde_json::json!({"a": t.a, "b": t.b, "z": t.z, "p_value": t.p_value,
            "verdict": if t.p_value.is_nan() { "no test" } else if t.holds() { "holds" } else { "does not hold" }})
    };
    let mut out = serde_json::Map::new();
    for (name, b) in cols {
        let (s, n) = b.strategic_signalling();
        let g = b.group_means();
        let mean = |i: usize| g.iter().map(|(_, v)| v[i]).sum::<f64>() / g.len().max(1) as f64;
        out.insert(
            name.clone(),
            serde_json::json!({
                "episodes": b.episodes,
                "signal_more_when_ranger_far": test(s),
                "notify_more_when_ranger_near": test(n),
                "signals_per_episode": b.signals as f64 / b.episodes.max(1) as f64,
                "flees_per_episode": b.flees as f64 / b.episodes.max(1) as f64,
                "mean_distance": {"within_drones": mean(0), "within_rangers": mean(1), "drone_to_ranger": mean(2)},
            }),
        );
    }
    serde_json::Value::Object(out)
}

fn csv(cols: &[(String, Behaviour)]) -> String {
    let mut c = String::from("column,measure,bin,k,n,share,lo,hi\n");
    let mut put = |col: &str, measure: &str, bin: &str, s: Share| {
        let _ = writeln!(c, "\"{col}\",{measure},{bin},{},{},{},{},{}", s.k, s.n, s.p, s.lo, s.hi);
    };
    for (name, b) in cols {
        for (tag, counts) in [("near", &b.after_detection_near), ("far", &b.after_detection_far)] {
            let (s, n) = shares(counts);
            put(name, "signal_after_detection", tag, s);
            put(name, "notify_after_detection", tag, n);
        }
        for (i, &bin) in DISTANCE_BINS.iter().enumerate() {
            let (s, n) = shares(&b.after_detection[i]);
            put(name, "signal_after_detection", &bin_label(bin), s);
            put(name, "notify_after_detection", &bin_label(bin), n);
        }
        for (i, &bin) in SINCE_BINS.iter().enumerate() {
            let (s, n) = shares(&b.since_detection[i]);
            put(name, "signal_since_detection", &bin_label(bin), s);
            put(name, "notify_since_detection", &bin_label(bin), n);
        }
        let (s, n) = shares(&b.without_detection);
        put(name, "signal_without_detection", "", s);
        put(name, "notify_without_detection", "", n);
        put(name, "signal_on_target", "", Share::of(b.signals_on_target, b.signals));
        put(name, "flee_after_signal_on_target", "", Share::of(b.signals_on_target_flee, b.signals_on_target));
        put(name, "notify_before_capture", "", Share::of(b.notifies_before_capture, b.steps_before_capture));
        put(name, "notify", "", Share::of(b.notifies, b.drone_steps));
    }
    c
}

fn pictures(dir: &std::path::Path, cols: &[(String, Behaviour)]) -> Result<()> {
    let mut series = Vec::new();
    for (name, b) in cols {
        let g = b.group_means();
        for (i, what) in ["drones", "rangers", "drone-ranger"].iter().enumerate() {
            series.push((format!("{name}: {what}"), g.iter().map(|(t, v)| (*t as f64, v[i])).collect::<Vec<_>>()));
        }
    }
    crate::plot::curves(
        &dir.join("group_distance.png"),
        "Mean distance within drones, within rangers and between them",
        "step",
        "cells",
        &series,
        1,
    )?;
    let groups: Vec<String> =
        ["signal | far", "signal | near", "notify | near", "notify | far"].iter().map(|s| s.to_string()).collect();
    let names: Vec<String> = cols.iter().map(|(n, _)| n.clone()).collect();
    let values: Vec<Vec<Option<(f64, f64)>>> = (0..4)
        .map(|g| {
            cols.iter()
                .map(|(_, b)| {
                    let (fs, fn_) = shares(&b.after_detection_far);
                    let (ns, nn) = shares(&b.after_detection_near);
                    let s = [fs, ns, nn, fn_][g];
                    (s.n > 0).then(|| (100.0 * s.p, 100.0 * (s.hi - s.lo) / 2.0))
                })
                .collect()
        })
        .collect();
    crate::plot::grouped_bars(
        &dir.join("comm_by_distance.png"),
        "Comm after a detection: ranger near or far (95% interval)",
        "% of responses",
        &groups,
        &names,
        &values,
    )
}
