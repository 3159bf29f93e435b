//! `gsg eval table` and `gsg eval exploit`: the allocation tables led by each defender's worst
//! case (against a best-response attacker and the cross-play minimum), the paper-comparable
//! co-trained utility (its Tables 1-2), time to converge (Table 3), the cross-play matrices and
//! the attack heatmaps (Fig. 6), as Markdown, CSV, JSON and PNG. The protocol is
//! `gsg_learn::alloc_eval`'s (docs/allocation.md).

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args as ClapArgs;
use gsg_core::rollout::MeanSd;
use gsg_learn::alloc::{Patrol, PayoffSimulator};
use gsg_learn::alloc_eval::{self, BURN_IN_PER_SLOT, Draw};
use gsg_learn::alloc_policy::{AllocAlgo, AllocationPolicy, PolicySource, read_timing};
use gsg_learn::embed::{Side, SideCells};
use gsg_learn::exploit::{BestResponse, BestResponseConfig};
use gsg_learn::policy::LearnedPatrol;

use super::measure_cache::{MEASUREMENT, MeasureCache};

/// The best-response search's settings (`gsg_learn::exploit`).
#[derive(ClapArgs, Clone)]
pub struct BrArgs {
    /// Screening episodes per candidate attacker allocation (fresh defender draws each; 0: no
    /// best response).
    #[arg(long, default_value_t = 100)]
    exploit_episodes: u64,
    /// Candidates re-measured on held-out episodes.
    #[arg(long, default_value_t = 8)]
    exploit_finalists: usize,
    #[arg(long, default_value_t = 300)]
    exploit_remeasure: u64,
    /// Episodes of the final, independent measurement of the best response (the value reported).
    #[arg(long, default_value_t = 500)]
    exploit_final: u64,
    /// Several attackers: cells of the marginal screen searched by the coordinate sweeps.
    #[arg(long, default_value_t = 40)]
    exploit_pool: usize,
    /// Several attackers: best cells whose every combination is screened.
    #[arg(long, default_value_t = 12)]
    exploit_pair_top: usize,
    /// Several attackers: coordinate sweeps, each from one of the best combinations.
    #[arg(long, default_value_t = 2)]
    exploit_restarts: usize,
}

impl BrArgs {
    pub(super) fn config(&self) -> BestResponseConfig {
        BestResponseConfig {
            screen_episodes: self.exploit_episodes,
            finalists: self.exploit_finalists,
            remeasure_episodes: self.exploit_remeasure,
            final_episodes: self.exploit_final,
            pool: self.exploit_pool,
            pair_top: self.exploit_pair_top,
            restarts: self.exploit_restarts,
            ..BestResponseConfig::default()
        }
    }
}

#[derive(ClapArgs)]
pub struct Args {
    #[command(flatten)]
    sel: super::common::SettingsArgs,
    /// Episodes per evaluation seed (co-trained utility and each cross-play entry).
    #[arg(long, default_value_t = 150)]
    episodes: u64,
    /// Number of evaluation seeds (1..=N).
    #[arg(long, default_value_t = 5)]
    seeds: u64,
    #[command(flatten)]
    br: BrArgs,
    /// Skip the cross-play matrices.
    #[arg(long)]
    no_crossplay: bool,
    /// Sampled episodes per heatmap.
    #[arg(long, default_value_t = 100)]
    heatmap_episodes: u64,
    /// Folder of allocation policies: <root>/<setting>-<grid>/<algo>/ (one training seed) or
    /// <root>/<setting>-<grid>/<algo>/seed-<k>/ (several).
    #[arg(long, default_value = "policies/alloc")]
    policies: PathBuf,
    /// Folder of patrol policies: <root>/<setting>-<grid>/.
    #[arg(long, default_value = "policies")]
    patrol_policies: PathBuf,
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Episodes each measurement plays, unmeasured, before it starts (attackers adapt); default
    /// 30 per batch slot.
    #[arg(long)]
    burn_in: Option<u64>,
    /// Keep every measurement in this folder and reuse it: a stopped table resumes (entries are
    /// keyed by the settings, the policies' files and the measuring code's version).
    #[arg(long)]
    cache: Option<PathBuf>,
    /// After each setting's table is complete, delete that setting's cache entries this run did
    /// not use (measurements of policies since replaced).
    #[arg(long, requires = "cache")]
    prune_cache: bool,
    /// Threads: settings evaluated at once (up to their number), and the rest shared out among
    /// them for each setting's measurements; each thread has its own simulator and networks
    /// (the files do not depend on it).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
}

fn draw(p: &AllocationPolicy, side: Side) -> impl Fn(u64, u64) -> SideCells + '_ {
    move |s, e| p.sample(side, s, e)
}

struct Entry<'p> {
    policy: &'p AllocationPolicy,
    /// The policy files' sha256 (`MeasureCache::digest`).
    digest: String,
    cotrained: Vec<f64>,
    br: Option<BestResponse>,
    converge_s: Option<f64>,
}

/// Mean and sd over training seeds (sd 0 with one seed).
fn over(xs: &[f64]) -> MeanSd {
    MeanSd::of(xs)
}

fn f3(x: Option<f64>) -> String {
    x.filter(|v| v.is_finite()).map(|v| format!("{v:.3}")).unwrap_or_else(|| "-".into())
}

fn pm(m: Option<MeanSd>, n: usize) -> String {
    match m {
        Some(m) if n > 1 => format!("{:.2} ± {:.2}", m.mean, m.sd),
        Some(m) => format!("{:.2}", m.mean),
        None => "-".into(),
    }
}

pub fn run(a: Args) -> Result<()> {
    let settings: Vec<String> =
        a.sel.settings.split(',').map(|s| s.trim().to_lowercase()).filter(|s| !s.is_empty()).collect();
    let algos = super::common::parse_algos("--algos", &a.sel.algos)?;
    let out = a.out.join(format!("{0}x{0}", a.sel.grid));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let burn_in = a.burn_in.unwrap_or(BURN_IN_PER_SLOT * super::common::EVAL_BATCH as u64);
    let seeds: Vec<u64> = (1..=a.seeds).collect();
    let brc = a.br.config();
    let strongest = if brc.screen_episodes > 0 {
        format!(
            "the lower of (a) a best-response attacker allocation (every start cell screened on {} fresh episodes, the {} best re-measured on {} held-out episodes, the winner measured on {} new ones; docs/allocation.md) and (b) the cross-play minimum over every algorithm's attacker policy",
            brc.screen_episodes, brc.finalists, brc.remeasure_episodes, brc.final_episodes
        )
    } else {
        "the cross-play minimum over every algorithm's attacker policy (no best-response search: `--exploit-episodes 0`, so the true worst case may be lower)".to_string()
    };
    let mut md = format!(
        "# Allocation strategies, {0}x{0}\n\n`gsg eval table --grid {0} --settings {1} --algos {2} --episodes {3} --seeds {4} --exploit-episodes {5}`.\n\n\
         **worst case**: the defender's utility against the strongest attacker we found — {strongest}. \
         **co-trained** (the paper's Tables 1-2): against its own co-trained attacker policy. Mean ± sd over training seeds (no sd: one training seed). Every measurement restarts the simulator and plays {6} unmeasured burn-in episodes of that defender first. *worst / random*: worst case relative to Random's (below 1 is better than uniform).\n\n",
        a.sel.grid, a.sel.settings, a.sel.algos, a.episodes, a.seeds, brc.screen_episodes, burn_in
    );
    md += "| setting | algo | training seeds | **worst case** | vs best response | cross-play min | worst / random | co-trained | co-trained / random | time to converge (s) |\n|---|---|---|---|---|---|---|---|---|---|\n";
    let mut csv = String::from(
        "setting,algo,training_seeds,worst_case_mean,worst_case_sd,best_response_mean,best_response_sd,crossplay_min_mean,crossplay_min_sd,worst_ratio_to_random,cotrained_mean,cotrained_sd,ratio_to_random,time_to_converge_s\n",
    );
    let mut xmd = format!(
        "# Cross-play, {0}x{0}\n\nRow: the defender of an algorithm; column: the attacker policy of an algorithm (same training seed), and the best-response attacker allocation. Mean over training seeds of the defender's utility ({1} episodes x {2} seeds per entry, each after a restart and {3} burn-in episodes).\n\n",
        a.sel.grid, a.episodes, a.seeds, burn_in
    );
    let mut xcsv = String::from("setting,defender,attacker,utility_mean,utility_sd,training_seeds\n");
    // Settings at once, and threads per setting for its measurements.
    let outer = a.jobs.clamp(1, settings.len().max(1));
    let inner = (a.jobs / outer).max(1);
    let sections = par_map(&settings, outer, &|| Ok(()), |(), setting| {
        section(&a, &algos, setting, &out, burn_in, &seeds, &brc, inner)
    })?;
    let mut panels = Vec::new();
    let mut notes = String::new();
    let mut exploit_json = serde_json::Map::new();
    for sec in sections {
        md += &sec.md;
        csv += &sec.csv;
        xmd += &sec.xmd;
        xcsv += &sec.xcsv;
        panels.extend(sec.panel);
        notes += &sec.notes;
        exploit_json.extend(sec.exploit);
    }
    md += &notes;
    std::fs::write(out.join("table.md"), &md)?;
    std::fs::write(out.join("table.csv"), &csv)?;
    if !a.no_crossplay {
        std::fs::write(out.join("crossplay.md"), xmd + "![cross-play](crossplay.png)\n")?;
        std::fs::write(out.join("crossplay.csv"), &xcsv)?;
        crate::plot::matrices(
            &out.join("crossplay.png"),
            &format!("Cross-play, {0}x{0}: defender utility", a.sel.grid),
            &panels,
        )?;
    }
    if !exploit_json.is_empty() {
        std::fs::write(out.join("exploit.json"), serde_json::to_string_pretty(&exploit_json)? + "\n")?;
    }
    print!("{md}");
    eprintln!("results written to {}", out.display());
    Ok(())
}

/// One setting's part of every output file.
#[derive(Default)]
struct Section {
    md: String,
    csv: String,
    xmd: String,
    xcsv: String,
    panel: Option<crate::plot::MatrixPanel>,
    notes: String,
    exploit: Vec<(String, serde_json::Value)>,
}

/// A policy folder of a setting: where it is, the policy, its files' digest.
type Loaded = (PathBuf, AllocationPolicy, String);

/// One measurement of a setting's table; the string names it in the progress lines.
enum Job<'p> {
    /// A defender against its co-trained attacker, per evaluation seed.
    Cotrained(&'p AllocationPolicy, String),
    /// The best-response search against a defender (`alloc_eval::worst_case`).
    BestResponse(&'p AllocationPolicy, String),
    /// One policy's defender against another's attacker, the mean over evaluation seeds.
    Cross(&'p AllocationPolicy, &'p AllocationPolicy, String),
}

/// What a [`Job`] measured.
enum Measured {
    PerSeed(Vec<f64>),
    BestResponse(BestResponse),
    Mean(f64),
}

impl Job<'_> {
    fn what(&self) -> &str {
        match self {
            Job::Cotrained(_, w) | Job::BestResponse(_, w) | Job::Cross(_, _, w) => w,
        }
    }

    /// Measures on `sim` (each measurement restarts it and burns in first, so the value does
    /// not depend on what `sim` played before), or reads the value kept under `key`.
    #[allow(clippy::too_many_arguments)]
    fn measure(
        &self,
        sim: &mut PayoffSimulator,
        cache: &MeasureCache,
        key: &str,
        seeds: &[u64],
        episodes: u64,
        burn_in: u64,
        brc: &BestResponseConfig,
    ) -> Result<Measured> {
        Ok(match self {
            Job::Cotrained(p, _) => Measured::PerSeed(cache.get_or(key, || {
                let (dd, aa) = (draw(p, Side::Defender), draw(p, Side::Attacker));
                alloc_eval::utility_per_seed(sim, &dd, &aa, seeds, episodes, burn_in)
            })?),
            Job::BestResponse(p, tag) => Measured::BestResponse(cache.get_or(key, || {
                let dd = draw(p, Side::Defender);
                alloc_eval::worst_case(sim, &dd, brc, burn_in, &mut |m| eprintln!("{tag}: {m}"))
            })?),
            Job::Cross(d, at, _) => Measured::Mean(cache.get_or(key, || {
                let (dd, aa) = (draw(d, Side::Defender), draw(at, Side::Attacker));
                alloc_eval::mean(&alloc_eval::utility_per_seed(sim, &dd, &aa, seeds, episodes, burn_in))
            })?),
        })
    }
}

impl Measured {
    fn describe(&self) -> String {
        match self {
            Measured::PerSeed(v) => format!("co-trained {:.3}", alloc_eval::mean(v)),
            Measured::BestResponse(b) => {
                format!("best response {:?} {:.3} ± {:.3}", b.attackers, b.value, b.value_se)
            }
            Measured::Mean(m) => format!("{m:.3}"),
        }
    }

    fn per_seed(&self) -> Result<Vec<f64>> {
        match self {
            Measured::PerSeed(v) => Ok(v.clone()),
            _ => bail!("a co-trained measurement came back as another kind"),
        }
    }

    fn best_response(&self) -> Result<BestResponse> {
        match self {
            Measured::BestResponse(b) => Ok(b.clone()),
            _ => bail!("a best-response measurement came back as another kind"),
        }
    }

    fn mean(&self) -> Result<f64> {
        match self {
            Measured::Mean(m) => Ok(*m),
            _ => bail!("a cross-play measurement came back as another kind"),
        }
    }
}

/// `f` of every item on up to `threads` threads, each with its own state from `init` (made on
/// the thread, at its first item); the results in the items' order, so nothing written depends
/// on `threads`. The first error in that order is returned.
fn par_map<I, S, T, G, F>(items: &[I], threads: usize, init: &G, f: F) -> Result<Vec<T>>
where
    I: Sync,
    T: Send,
    G: Fn() -> Result<S> + Sync,
    F: Fn(&mut S, &I) -> Result<T> + Sync,
{
    let next = std::sync::atomic::AtomicUsize::new(0);
    let slots: Vec<std::sync::Mutex<Option<Result<T>>>> = items.iter().map(|_| std::sync::Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, items.len().max(1)) {
            scope.spawn(|| {
                let mut state: Option<S> = None;
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let Some(item) = items.get(i) else { break };
                    let r = match &mut state {
                        Some(s) => f(s, item),
                        None => match init() {
                            Ok(s) => f(state.insert(s), item),
                            Err(e) => Err(e),
                        },
                    };
                    *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
                }
            });
        }
    });
    slots
        .into_iter()
        .enumerate()
        .map(|(i, slot)| {
            slot.into_inner()
                .unwrap_or_else(|e| e.into_inner())
                .unwrap_or_else(|| Err(anyhow::anyhow!("item {i}: its thread stopped")))
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn section(
    a: &Args,
    algos: &[AllocAlgo],
    setting: &str,
    out: &std::path::Path,
    burn_in: u64,
    seeds: &[u64],
    brc: &BestResponseConfig,
    threads: usize,
) -> Result<Section> {
    let mut sec = Section::default();
    let name = format!("{setting}-{}", a.sel.grid);
    let l = super::common::load_scenario(&name, None, None)?;
    let patrol_dir = a.patrol_policies.join(&name);
    let load_patrol = || -> Result<PayoffSimulator> {
        let (patrol, _) = LearnedPatrol::load(&patrol_dir, &l.scenario)
            .with_context(|| format!("loading the patrol policy {}", patrol_dir.display()))?;
        Ok(PayoffSimulator::new(l.game.clone(), Patrol::Learned(Box::new(patrol)), 7, super::common::EVAL_BATCH))
    };
    let mut sim = load_patrol()?;
    let cache = MeasureCache::scoped(a.cache.as_deref(), &name)?;
    // What every measurement of this setting shares; each key adds the policies' digests.
    let common = format!(
        "{MEASUREMENT}|{name}|patrol {}|episodes {}|seeds {seeds:?}|burn-in {burn_in}|batch {}|sim seed 7",
        MeasureCache::digest(&patrol_dir)?,
        a.episodes,
        super::common::EVAL_BATCH
    );
    // The policies, by algorithm and training seed.
    let mut loaded: Vec<(AllocAlgo, Vec<Loaded>)> = Vec::new();
    for &algo in algos {
        let dir = a.policies.join(&name).join(algo.name());
        let dirs = super::common::seed_dirs(&dir);
        if dirs.is_empty() {
            eprintln!("{name}: no {algo} policy at {} — skipped", dir.display());
            continue;
        }
        let mut policies = Vec::new();
        for d in dirs {
            let policy = super::common::allocation_policy(&d, &l.game)?;
            if policy.algo != algo {
                bail!("{}: the policy is {}, the folder says {algo}", d.display(), policy.algo);
            }
            let digest = MeasureCache::digest(&d)?;
            policies.push((d, policy, digest));
        }
        loaded.push((algo, policies));
    }
    // Every measurement of the table, each distinct key once, the long searches first.
    let cotrained_key = |digest: &str| format!("{common}|policy {digest}");
    let br_key = |p: &AllocationPolicy, digest: &str| {
        // The best response depends on the defender only: Random's defender is uniform
        // whatever its training seed, so its search runs once.
        let uniform = matches!(&p.source, PolicySource::Learned(l) if l.uniform_defender());
        let defender = if uniform { "uniform" } else { digest };
        format!("{common}|best response to {defender}|{brc:?}")
    };
    let cross_key = |d: &str, at: &str| format!("{common}|defender {d}|attacker {at}");
    let mut jobs: Vec<(String, Job<'_>)> = Vec::new();
    if brc.screen_episodes > 0 {
        for (algo, ps) in &loaded {
            for (d, p, digest) in ps {
                jobs.push((br_key(p, digest), Job::BestResponse(p, format!("{name} {algo} {}", d.display()))));
            }
        }
    }
    for (algo, ps) in &loaded {
        for (d, p, digest) in ps {
            jobs.push((cotrained_key(digest), Job::Cotrained(p, format!("{name} {algo} {}", d.display()))));
        }
    }
    let k_max = loaded.iter().map(|(_, e)| e.len()).max().unwrap_or(0);
    let n = loaded.len();
    if !a.no_crossplay {
        for k in 0..k_max {
            for (i, (ai, di)) in loaded.iter().enumerate() {
                let Some((_, dp, dd)) = di.get(k) else { continue };
                for (j, (aj, at)) in loaded.iter().enumerate() {
                    let Some((_, ap, ad)) = at.get(k) else { continue };
                    if i != j {
                        let what = format!("{name} training seed {k}: {ai} defender vs {aj} attacker");
                        jobs.push((cross_key(dd, ad), Job::Cross(dp, ap, what)));
                    }
                }
            }
        }
    }
    let mut seen = std::collections::HashSet::new();
    jobs.retain(|(key, _)| seen.insert(key.clone()));
    let total = jobs.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let measured = par_map(&jobs, threads, &load_patrol, |sim, (key, job)| {
        let m = job.measure(sim, &cache, key, seeds, a.episodes, burn_in, brc)?;
        let n = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
        eprintln!("[{n}/{total}] {}: {}", job.what(), m.describe());
        Ok(m)
    })?;
    let values: std::collections::HashMap<&str, &Measured> =
        jobs.iter().map(|(k, _)| k.as_str()).zip(measured.iter()).collect();
    let get = |key: &str| values.get(key).copied().with_context(|| format!("{name}: a measurement is missing"));
    let mut table: Vec<(AllocAlgo, Vec<Entry<'_>>)> = Vec::new();
    for (algo, ps) in &loaded {
        let mut entries = Vec::new();
        for (d, policy, digest) in ps {
            let cotrained = get(&cotrained_key(digest))?.per_seed()?;
            let br = if brc.screen_episodes > 0 { Some(get(&br_key(policy, digest))?.best_response()?) } else { None };
            if let Some(b) = &br {
                sec.exploit.push((format!("{name}/{algo}/{}", d.display()), serde_json::to_value(b)?));
            }
            let converge_s = read_timing(d).and_then(|t| t.time_to_converge_s);
            entries.push(Entry { policy, digest: digest.clone(), cotrained, br, converge_s });
        }
        table.push((*algo, entries));
    }
    // Cross-play per training seed: every defender against every attacker of that seed.
    let mut cross: Vec<Vec<Vec<f64>>> = vec![vec![vec![]; n]; n];
    if !a.no_crossplay {
        for k in 0..k_max {
            for i in 0..n {
                let Some(di) = table[i].1.get(k) else { continue };
                for j in 0..n {
                    let Some(aj) = table[j].1.get(k) else { continue };
                    let v = if i == j {
                        alloc_eval::mean(&di.cotrained)
                    } else {
                        get(&cross_key(&di.digest, &aj.digest))?.mean()?
                    };
                    cross[i][j].push(v);
                }
            }
        }
    }
    // Rows.
    struct Row {
        algo: AllocAlgo,
        k: usize,
        worst: Option<MeanSd>,
        br: Option<MeanSd>,
        xmin: Option<MeanSd>,
        co: MeanSd,
        converge: Option<f64>,
    }
    let mut rows = Vec::new();
    for (i, (algo, entries)) in table.iter().enumerate() {
        let k = entries.len();
        let co = over(&entries.iter().map(|e| alloc_eval::mean(&e.cotrained)).collect::<Vec<_>>());
        let brs: Vec<f64> = entries.iter().filter_map(|e| e.br.as_ref().map(|b| b.value)).collect();
        let xmins: Vec<f64> = (0..k)
            .filter_map(|s| {
                let vals: Vec<f64> = (0..n).filter_map(|j| cross[i][j].get(s).copied()).collect();
                (!vals.is_empty()).then(|| vals.iter().copied().fold(f64::INFINITY, f64::min))
            })
            .collect();
        let worsts: Vec<f64> = (0..k)
            .filter_map(|s| {
                let b = entries[s].br.as_ref().map(|b| b.value);
                let x = xmins.get(s).copied();
                match (b, x) {
                    (Some(b), Some(x)) => Some(b.min(x)),
                    (b, x) => b.or(x),
                }
            })
            .collect();
        let conv: Vec<f64> = entries.iter().filter_map(|e| e.converge_s).collect();
        rows.push(Row {
            algo: *algo,
            k,
            worst: (!worsts.is_empty()).then(|| over(&worsts)),
            br: (!brs.is_empty()).then(|| over(&brs)),
            xmin: (!xmins.is_empty()).then(|| over(&xmins)),
            co,
            converge: (!conv.is_empty()).then(|| alloc_eval::mean(&conv)),
        });
    }
    let random = rows.iter().find(|r| r.algo == AllocAlgo::Random);
    let (random_co, random_worst) = (random.map(|r| r.co.mean), random.and_then(|r| r.worst.map(|w| w.mean)));
    let best_worst = rows.iter().filter_map(|r| r.worst.map(|w| w.mean)).fold(f64::NEG_INFINITY, f64::max);
    for r in &rows {
        let ratio = random_co.filter(|x| *x != 0.0).map(|x| r.co.mean / x);
        let wratio = random_worst.zip(r.worst).filter(|(x, _)| *x != 0.0).map(|(x, w)| w.mean / x);
        let worst = pm(r.worst, r.k);
        let worst = if r.worst.is_some_and(|w| w.mean == best_worst) { format!("**{worst}**") } else { worst };
        writeln!(
            sec.md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            setting.to_uppercase(),
            r.algo,
            r.k,
            worst,
            pm(r.br, r.k),
            pm(r.xmin, r.k),
            f3(wratio),
            pm(Some(r.co), r.k),
            f3(ratio),
            f3(r.converge)
        )?;
        let ms = |m: Option<MeanSd>| (f3(m.map(|m| m.mean)), f3(m.map(|m| m.sd)));
        let (wm, ws) = ms(r.worst);
        let (bm, bs) = ms(r.br);
        let (xm, xs) = ms(r.xmin);
        writeln!(
            sec.csv,
            "{},{},{},{wm},{ws},{bm},{bs},{xm},{xs},{},{},{},{},{}",
            setting.to_uppercase(),
            r.algo,
            r.k,
            f3(wratio),
            f3(Some(r.co.mean)),
            f3(Some(r.co.sd)),
            f3(ratio),
            f3(r.converge)
        )?;
    }
    // Cross-play matrix with the best-response column and each row's minimum.
    if !a.no_crossplay && n > 0 {
        let mut cols: Vec<String> = table.iter().map(|(al, _)| al.name().to_string()).collect();
        cols.push("best response".into());
        cols.push("row min".into());
        writeln!(
            sec.xmd,
            "## {}\n\n| defender \\ attacker | {} |\n|---|{}",
            setting.to_uppercase(),
            cols.join(" | "),
            "---|".repeat(cols.len())
        )?;
        let mut values = Vec::new();
        for (i, (al, entries)) in table.iter().enumerate() {
            let mut row: Vec<f64> =
                (0..n).map(|j| if cross[i][j].is_empty() { f64::NAN } else { over(&cross[i][j]).mean }).collect();
            for (j, (aj, _)) in table.iter().enumerate() {
                if !cross[i][j].is_empty() {
                    let m = over(&cross[i][j]);
                    writeln!(
                        sec.xcsv,
                        "{},{al},{aj},{:.3},{:.3},{}",
                        setting.to_uppercase(),
                        m.mean,
                        m.sd,
                        cross[i][j].len()
                    )?;
                }
            }
            let brs: Vec<f64> = entries.iter().filter_map(|e| e.br.as_ref().map(|b| b.value)).collect();
            let brm = if brs.is_empty() { f64::NAN } else { over(&brs).mean };
            if brm.is_finite() {
                writeln!(
                    sec.xcsv,
                    "{},{al},best-response,{brm:.3},{:.3},{}",
                    setting.to_uppercase(),
                    over(&brs).sd,
                    brs.len()
                )?;
            }
            row.push(brm);
            let min = row.iter().copied().filter(|v| v.is_finite()).fold(f64::INFINITY, f64::min);
            row.push(min);
            writeln!(sec.xmd, "| {al} | {} |", row.iter().map(|v| f3(Some(*v))).collect::<Vec<_>>().join(" | "))?;
            values.push(row);
        }
        sec.xmd.push('\n');
        sec.panel = Some(crate::plot::MatrixPanel {
            title: format!("{}: defender (row) vs attacker (column)", setting.to_uppercase()),
            rows: table.iter().map(|(al, _)| al.name().to_string()).collect(),
            cols,
            values,
        });
    }
    // Heatmaps: where each algorithm's co-trained attackers attack (first training seed).
    let mut panels_h = vec![("animal density".to_string(), l.density.values().to_vec())];
    for (algo, entries) in &table {
        let Some(e) = entries.first() else { continue };
        sim.attack_counts = Some(vec![0; l.game.cells()]);
        let pairs: Vec<(SideCells, SideCells)> = (0..a.heatmap_episodes)
            .map(|ep| (e.policy.sample(Side::Defender, 777, ep), e.policy.sample(Side::Attacker, 777, ep)))
            .collect();
        sim.restart();
        sim.play(&pairs);
        panels_h.push((
            algo.name().to_string(),
            sim.attack_counts.take().unwrap_or_default().into_iter().map(|c| c as f64).collect(),
        ));
    }
    // Which embeddings the learned policies searched: one per setting when they share it.
    let mut ids: Vec<String> =
        table.iter().flat_map(|(_, e)| e.iter().filter_map(|e| e.policy.embedding_id.clone())).collect();
    ids.sort();
    ids.dedup();
    match ids.len() {
        0 => {}
        1 => {
            writeln!(sec.notes, "\n{}: every learned policy searched embedding `{}`.", setting.to_uppercase(), ids[0])?
        }
        _ => {
            eprintln!("{name}: the learned policies searched {} different embeddings: {ids:?}", ids.len());
            writeln!(
                sec.notes,
                "\n{}: **the learned policies searched {} different embeddings** ({}); their rows compare embeddings as well as algorithms.",
                setting.to_uppercase(),
                ids.len(),
                ids.join(", ")
            )?;
        }
    }
    let png = out.join(format!("heatmap_{name}.png"));
    crate::plot::heatmaps(
        &png,
        &format!("{name}: attacks in {} sampled episodes", a.heatmap_episodes),
        l.game.n(),
        &panels_h,
    )?;
    writeln!(sec.notes, "\n![attack heatmaps {name}](heatmap_{name}.png)")?;
    if a.prune_cache {
        let n = cache.prune()?;
        eprintln!("{name}: {n} unused cache entries removed");
    }
    Ok(sec)
}

#[derive(ClapArgs)]
pub struct ExploitArgs {
    #[command(flatten)]
    scenario: super::common::ScenarioRequired,
    /// The defender's allocation policy (`gsg train alloc --out`, LP included).
    #[arg(long)]
    alloc_policy: Option<PathBuf>,
    /// A planned deployment (TOML/JSON, docs/allocation.md); its [defender] cells are the
    /// defender's (an [attacker] section is ignored: the search picks the attacker).
    #[arg(long)]
    deployment: Option<PathBuf>,
    /// The patrol policy that plays (default: the scenario's shipped one, policies/<name>[-b<beta>-k<kappa>]).
    #[arg(long)]
    patrol_policy: Option<PathBuf>,
    /// Random patrol instead of a trained one.
    #[arg(long)]
    random_patrol: bool,
    #[command(flatten)]
    br: BrArgs,
    /// Burn-in episodes before the search (default 30 per batch slot).
    #[arg(long)]
    burn_in: Option<u64>,
    /// Write the whole result (finalists, per-cell values) as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// One attacker: a map of every start cell's value beside the density (PNG).
    #[arg(long)]
    map: Option<PathBuf>,
}

/// `gsg eval exploit`: a defender strategy's worst case and the attacker's best cells.
pub fn run_exploit(a: ExploitArgs) -> Result<()> {
    let l = a.scenario.load()?;
    let plan = a.deployment.as_ref().map(|p| gsg_scenario::deployment::load(p, &l.game)).transpose()?;
    let fixed = plan.as_ref().and_then(|p| p.defender.clone());
    let policy = match (&a.alloc_policy, &fixed) {
        (Some(_), Some(_)) => bail!("--alloc-policy and a deployment with [defender]: give one defender"),
        (None, None) => bail!("no defender: pass --alloc-policy DIR or a --deployment file with a [defender] section"),
        (Some(dir), None) => Some(super::common::allocation_policy(dir, &l.game)?),
        (None, Some(_)) => None,
    };
    let (patrol, _) = super::common::payoff_patrol(a.random_patrol, a.patrol_policy.as_deref(), &l)?;
    let mut sim = PayoffSimulator::new(l.game.clone(), patrol, 7, super::common::EVAL_BATCH);
    let burn_in = a.burn_in.unwrap_or(BURN_IN_PER_SLOT * super::common::EVAL_BATCH as u64);
    let cfg = a.br.config();
    if cfg.screen_episodes == 0 {
        bail!("--exploit-episodes must be at least 1");
    }
    let fixed_draw = |_: u64, _: u64| fixed.clone().unwrap_or_default();
    let policy_draw = |s: u64, e: u64| policy.as_ref().map(|p| p.sample(Side::Defender, s, e)).unwrap_or_default();
    let defender: Draw<'_> = if fixed.is_some() { &fixed_draw } else { &policy_draw };
    let what = match (&policy, &a.deployment) {
        (Some(p), _) => p.describe(),
        (None, Some(d)) => format!("planned deployment {} ({:?})", d.display(), fixed.clone().unwrap_or_default()),
        _ => String::new(),
    };
    let br = alloc_eval::worst_case(&mut sim, defender, &cfg, burn_in, &mut |m| eprintln!("{m}"));
    println!("{}: {what}", l.scenario.name);
    println!(
        "worst case: {:.3} ± {:.3} (defender utility against the best response {}, {} new episodes); screened {:.3}",
        br.value,
        br.value_se,
        cells(&br.attackers),
        cfg.final_episodes,
        br.screen_value
    );
    println!("the attacker's best cells (re-measured on {} held-out episodes each):", cfg.remeasure_episodes);
    let mut fin = br.finalists.clone();
    fin.sort_by(|x, y| x.remeasured.unwrap_or(f64::INFINITY).total_cmp(&y.remeasured.unwrap_or(f64::INFINITY)));
    for f in &fin {
        println!("  {:<22} {:>8.3} (screen {:.3})", cells(&f.attackers), f.remeasured.unwrap_or(f64::NAN), f.screen);
    }
    println!("{} candidates, {} episodes", br.candidates, br.episodes);
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&br)? + "\n")
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(p) = &a.map {
        let per = br.per_cell.clone().context("--map needs a scenario with one attacker")?;
        // Damage to the defender (the negated value), so the attacker's best cells are darkest.
        let damage: Vec<f64> = per.iter().map(|v| -v).collect();
        let lo = damage.iter().copied().fold(f64::INFINITY, f64::min);
        let shifted: Vec<f64> = damage.iter().map(|d| d - lo).collect();
        crate::plot::heatmaps(
            p,
            &format!("{}: the attacker's value of each start cell", l.scenario.name),
            l.game.n(),
            &[
                ("animal density".into(), l.density.values().to_vec()),
                ("attacker's gain (darker: better for it)".into(), shifted),
            ],
        )?;
    }
    Ok(())
}

fn cells(c: &[gsg_core::Cell]) -> String {
    c.iter().map(|c| format!("[{}, {}]", c.row, c.col)).collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::par_map;

    #[test]
    fn par_map_keeps_the_items_order_and_makes_one_state_per_thread() {
        let items: Vec<u64> = (0..200).collect();
        let inits = std::sync::atomic::AtomicUsize::new(0);
        let init = || {
            inits.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            Ok(0u64)
        };
        for threads in [1, 3, 500] {
            inits.store(0, std::sync::atomic::Ordering::SeqCst);
            // Each thread's state counts the items it ran: the values must not depend on it.
            let out = par_map(&items, threads, &init, |seen: &mut u64, &x| {
                *seen += 1;
                Ok(x * x)
            })
            .unwrap();
            assert_eq!(out, items.iter().map(|x| x * x).collect::<Vec<_>>());
            let made = inits.load(std::sync::atomic::Ordering::SeqCst);
            assert!((1..=threads.min(items.len())).contains(&made), "{made} states on {threads} threads");
        }
        // The first failing item in order is the error, whichever thread met it first.
        let e =
            par_map(&items, 4, &init, |_, &x| if x % 50 == 7 { anyhow::bail!("item {x}") } else { Ok(x) }).unwrap_err();
        assert_eq!(e.to_string(), "item 7");
        // A failed state fails its thread's items and names why.
        let e = par_map(&items, 2, &|| -> anyhow::Result<u64> { anyhow::bail!("no simulator") }, |_, &x| Ok(x))
            .unwrap_err();
        assert_eq!(e.to_string(), "no simulator");
        assert!(par_map(&[] as &[u64], 4, &init, |_, &x| Ok(x)).unwrap().is_empty());
    }
}
