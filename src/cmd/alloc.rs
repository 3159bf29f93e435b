//! `gsg train alloc`: the allocation stage (coPO, PG, OptGradFP, Random) over learned
//! embeddings, with the shipped patrol policies playing every sampled pair.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args as ClapArgs, ValueEnum};
use gsg_core::rollout::MeanSd;
use gsg_learn::alloc::{AllocConfig, Patrol};
use gsg_learn::alloc_train::{AllocAlgo, AllocTrainer, AllocTrainingInfo, write_alloc_manifest};
use gsg_learn::embed::EmbedConfig;
use gsg_learn::policy::LearnedPatrol;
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
            Algo::Random | Algo::Lp => AllocAlgo::Random,
        }
    }
}

#[derive(ClapArgs)]
pub struct Args {
    #[arg(long, value_enum)]
    algo: Algo,
    /// A preset or scenario file.
    #[arg(long)]
    scenario: String,
    #[arg(long)]
    beta: Option<f64>,
    #[arg(long)]
    kappa: Option<f64>,
    /// The patrol policy folder that plays each pair (default: policies/<scenario name>).
    #[arg(long)]
    patrol_policy: Option<PathBuf>,
    /// Use random patrol instead of a trained one (for experiments and smoke runs).
    #[arg(long)]
    random_patrol: bool,
    /// Maximum iterations (gradient algorithms).
    #[arg(long, default_value_t = 3000)]
    iterations: u64,
    /// `--algo lp`: maximum double-oracle rounds (each adds a row and a column, simulated against
    /// every opposing strategy, so rounds get slower as the game grows).
    #[arg(long, default_value_t = 20)]
    lp_rounds: usize,
    /// Keep going after the convergence criterion holds.
    #[arg(long)]
    no_stop: bool,
    /// Sampled allocations per side for the embeddings.
    #[arg(long, default_value_t = 100_000)]
    embed_samples: usize,
    /// Hyper-parameters (TOML with any fields of the allocation config).
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long)]
    out: PathBuf,
    /// Evaluation episodes per seed at the end (both learned policies sampled), 0: skip.
    #[arg(long, default_value_t = 150)]
    eval_episodes: u64,
    #[arg(long, default_value = "101,102,103")]
    eval_seeds: String,
    #[arg(long)]
    quiet: bool,
}

pub fn run(a: Args) -> Result<()> {
    // One libtorch thread: with libtorch's default (one per core) two jobs on a 2-core machine
    // spin against each other and run tens of times slower; the timings are "one core".
    gsg_learn::tch::set_num_threads(1);
    let l = super::load_scenario(&a.scenario, a.beta, a.kappa)?;
    let mut config = match &a.config {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            toml::from_str::<AllocConfig>(&text)
                .with_context(|| format!("{}: not a valid allocation config", p.display()))?
        }
        None => AllocConfig::default(),
    };
    config.max_iterations = a.iterations;
    let (patrol, patrol_dir) = if a.random_patrol {
        (Patrol::Random, None)
    } else {
        let dir = a.patrol_policy.clone().unwrap_or_else(|| PathBuf::from("policies").join(&l.scenario.name));
        let (p, notes) = LearnedPatrol::load(&dir, &l.scenario)
            .with_context(|| format!("loading the patrol policy {} (or pass --random-patrol)", dir.display()))?;
        for n in notes {
            eprintln!("note: {n}");
        }
        (Patrol::Learned(Box::new(p)), Some(dir.display().to_string()))
    };
    let seeds = super::train::parse_seeds(&a.eval_seeds)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    if matches!(a.algo, Algo::Lp) {
        return run_lp(&a, &l, patrol, patrol_dir, &seeds);
    }
    let embed = EmbedConfig { samples: a.embed_samples, ..EmbedConfig::default() };
    let start = Instant::now();
    eprintln!("training the allocation embeddings ({} samples per side)...", embed.samples);
    let mut t = AllocTrainer::new(l.game.clone(), a.algo.into(), config.clone(), embed, patrol, a.seed)?;
    let embed_s = start.elapsed().as_secs_f64();
    let csv_path = a.out.join("alloc_log.csv");
    let mut csv = std::fs::File::create(&csv_path).with_context(|| format!("creating {}", csv_path.display()))?;
    writeln!(csv, "iteration,payoff,baseline,step_defender,step_attacker,cg_iterations,wall_s")?;
    let bar = if a.quiet { ProgressBar::hidden() } else { ProgressBar::new(a.iterations) };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} iterations · {per_sec} · {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let mut converged_at = None;
    let mut time_to_converge = None;
    while t.iteration < a.iterations {
        let log = t.step();
        let wall = start.elapsed().as_secs_f64();
        writeln!(
            csv,
            "{},{:.6},{:.6},{:.6e},{:.6e},{},{:.3}",
            log.iteration, log.payoff, log.baseline, log.step_defender, log.step_attacker, log.cg_iterations, wall
        )?;
        let recent = &t.payoffs[t.payoffs.len().saturating_sub(100)..];
        bar.set_message(format!(
            "payoff(100) {:.2} · baseline {:.2}",
            recent.iter().sum::<f64>() / recent.len() as f64,
            log.baseline
        ));
        bar.inc(1);
        if converged_at.is_none() && t.converged() {
            converged_at = Some(t.iteration);
            time_to_converge = Some(wall);
            if !a.no_stop {
                break;
            }
        }
    }
    bar.finish();
    csv.flush()?;
    let wall = start.elapsed().as_secs_f64();
    let info = AllocTrainingInfo {
        iterations: t.iteration,
        converged_at,
        wall_time_s: wall,
        time_to_converge_s: time_to_converge,
        embed_losses_defender: t.embed_losses.0.clone(),
        embed_losses_attacker: t.embed_losses.1.clone(),
    };
    let mut m = t.save(&a.out, info, patrol_dir, &super::train::code_version())?;
    let pts: Vec<(f64, f64)> = t.payoffs.iter().enumerate().map(|(i, &p)| (i as f64, p)).collect();
    if !pts.is_empty() {
        crate::plot::learning_curve(
            &a.out.join("learning_curve.png"),
            &format!("{}: allocation ({})", l.scenario.name, m.algo.name()),
            "iteration",
            "defender payoff (mean of the iteration's pairs)",
            &pts,
            50,
        )?;
    }
    eprintln!(
        "{} after {} iterations ({:.0} s, embeddings {:.0} s){}",
        m.algo.name(),
        t.iteration,
        wall,
        embed_s,
        converged_at.map(|c| format!(", converged at iteration {c}")).unwrap_or_else(|| ", not converged".into())
    );
    if a.eval_episodes > 0 {
        let per_seed: Vec<f64> = seeds
            .iter()
            .map(|&s| {
                let r = t.evaluate(s, a.eval_episodes);
                r.iter().sum::<f64>() / r.len().max(1) as f64
            })
            .collect();
        let u = MeanSd::of(&per_seed);
        println!(
            "{} {}: defender utility {:.3} (sd over seeds {:.3}), {} episodes x seeds {:?}",
            l.scenario.name,
            m.algo.name(),
            u.mean,
            u.sd,
            a.eval_episodes,
            seeds
        );
        m.evaluation = Some(serde_json::json!({
            "episodes_per_seed": a.eval_episodes,
            "seeds": seeds,
            "per_seed_utility": per_seed,
            "utility": u,
            "against": "its co-trained attacker allocation policy",
        }));
        write_alloc_manifest(&a.out, &m)?;
    }
    if t.iteration == 0 {
        bail!("no iteration ran (--iterations 0)");
    }
    Ok(())
}

fn run_lp(a: &Args, l: &gsg_scenario::Loaded, patrol: Patrol, patrol_dir: Option<String>, seeds: &[u64]) -> Result<()> {
    use gsg_learn::alloc::PayoffSimulator;
    use gsg_learn::lp::{LpConfig, LpPolicy, double_oracle};
    let start = Instant::now();
    let cfg = LpConfig { max_rounds: a.lp_rounds.min(a.iterations.max(1) as usize), ..LpConfig::default() };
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
    writeln!(log, "round,value,defenders,attackers,added_defender,added_attacker,wall_s")?;
    let mut values = Vec::new();
    let oracle = double_oracle(&cfg, &mut |p| sim.play(p), &mut draw, &mut |r| {
        let _ = writeln!(
            log,
            "{},{:.6},{},{},{},{},{:.3}",
            r.round,
            r.value,
            r.defenders,
            r.attackers,
            r.added_defender,
            r.added_attacker,
            start.elapsed().as_secs_f64()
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
        wall_time_s: start.elapsed().as_secs_f64(),
        patrol_policy: patrol_dir,
        evaluation: None,
        code_version: super::train::code_version(),
    };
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
        let per_seed: Vec<f64> = seeds
            .iter()
            .map(|&s| {
                let pairs: Vec<_> = (0..a.eval_episodes)
                    .filter_map(|e| Some((p.sample(true, s, e)?, p.sample(false, s, e)?)))
                    .collect();
                let r = sim.play(&pairs);
                r.iter().sum::<f64>() / r.len().max(1) as f64
            })
            .collect();
        let u = MeanSd::of(&per_seed);
        println!(
            "{} lp: defender utility {:.3} (sd over seeds {:.3}); game value {:.3} after {} rounds",
            l.scenario.name,
            u.mean,
            u.sd,
            p.oracle.solution.as_ref().map_or(f64::NAN, |s| s.value),
            p.oracle.rounds
        );
        p.evaluation = Some(
            serde_json::json!({"episodes_per_seed": a.eval_episodes, "seeds": seeds, "per_seed_utility": per_seed, "utility": u, "against": "the LP attacker mixed strategy"}),
        );
    }
    p.save(&a.out)?;
    eprintln!("LP policy written to {} ({:.0} s)", a.out.join(gsg_learn::lp::LP_FILE).display(), p.wall_time_s);
    Ok(())
}
