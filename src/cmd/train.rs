use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args as ClapArgs, Subcommand};
use gsg_core::Role;
use gsg_learn::alloc_policy::{AllocationPolicy, Deployments, SideSource};
use gsg_learn::ddqn::{DdqnConfig, PatrolTrainer};
use gsg_learn::policy::{self, FineTune, LearnedPatrol, PolicyManifest, TrainingInfo};
use gsg_learn::tch;
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Subcommand)]
pub enum Command {
    /// Train the patrolling stage (multi-agent Double DQN) and write a policy folder.
    Patrol(PatrolArgs),
    /// Train the allocation stage (coPO, PG, OptGradFP, Random or LP) and write a policy folder.
    Alloc(super::alloc::Args),
    /// Train one allocation embedding for a setting, to be shared by every algorithm
    /// (`gsg train alloc --embedding DIR`).
    Embed(super::alloc::EmbedCmd),
    /// Draw a patrol training's learning curve from its `train_log.csv` (as `gsg train patrol`
    /// does at its end), e.g. for a policy shipped from a checkpoint with its log cut there.
    Curve {
        /// The `train_log.csv`.
        log: std::path::PathBuf,
        /// The PNG to write.
        #[arg(long)]
        out: std::path::PathBuf,
        /// The title's scenario name.
        #[arg(long)]
        name: String,
    },
}

#[derive(ClapArgs)]
pub struct PatrolArgs {
    #[command(flatten)]
    scenario: super::common::ScenarioRequired,
    /// Environment steps to train for in all (one step of one episode each).
    #[arg(long, default_value_t = 1_000_000)]
    steps: u64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The policy folder to write (weights, manifest.json, train_log.csv, learning_curve.png).
    #[arg(long)]
    out: PathBuf,
    /// Hyper-parameters (TOML with any fields of the DDQN config; the rest keep their defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override the config's number of parallel episodes.
    #[arg(long)]
    parallel: Option<usize>,
    /// Save a checkpoint every this many environment steps.
    #[arg(long, default_value_t = 100_000)]
    checkpoint_every: u64,
    /// Also keep every checkpoint as a policy folder `OUT/checkpoints/<env steps>` (to pick one on
    /// validation seeds: `scripts/pick_checkpoint.sh`; docs/patrol.md, "Picking a checkpoint").
    #[arg(long)]
    keep_checkpoints: bool,
    /// Continue from OUT/checkpoint (weights and counters; the replay buffer refills and Adam's
    /// moments restart).
    #[arg(long)]
    resume: bool,
    /// Start from this patrol policy's weights (fine-tuning): counters start at zero, exploration
    /// follows the config (set `epsilon_start` low to fine-tune; docs/allocation.md, "Closing the loop").
    #[arg(long, conflicts_with = "resume")]
    init: Option<PathBuf>,
    /// Start each training episode from this allocation policy's deployments (learned or LP)
    /// instead of uniform ones.
    #[arg(long)]
    alloc_policy: Option<PathBuf>,
    /// With --alloc-policy: the share of episodes whose attacker cells stay uniform, so the patrol
    /// still meets an attacker anywhere.
    #[arg(long, default_value_t = 0.5, requires = "alloc_policy")]
    uniform_attacker: f64,
    /// Greedy evaluation episodes per seed at the end (0: skip), against random patrol.
    #[arg(long, default_value_t = 50)]
    eval_episodes: u64,
    /// Seeds of the final evaluation.
    #[arg(long, default_value = "101,102,103")]
    eval_seeds: String,
    /// No progress bar (logs a line per checkpoint instead).
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    device: super::common::DeviceArg,
}

pub fn run(a: Command) -> Result<()> {
    match a {
        Command::Patrol(p) => train_patrol(p),
        Command::Alloc(a) => super::alloc::run(a),
        Command::Embed(e) => super::alloc::run_embed(e),
        Command::Curve { log, out, name } => {
            anyhow::ensure!(plot_log(&log, &out, &name)?, "{}: no episode rows to draw", log.display());
            Ok(())
        }
    }
}

const CSV_HEADER: &str = "episode,env_steps,utility,captures,fled,td_loss,epsilon,env_steps_per_s";

fn save_policy(dir: &Path, t: &PatrolTrainer, info: TrainingInfo) -> Result<PolicyManifest> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let save = |role: Role, l: &gsg_learn::ddqn::RoleLearner| -> Result<policy::NetworkFile> {
        if l.device() == tch::Device::Cpu {
            Ok(policy::save_role(dir, role, &l.vs, &l.net)?)
        } else {
            let (vs, net) = l.cpu_weights()?;
            Ok(policy::save_role(dir, role, &vs, &net)?)
        }
    };
    let networks = vec![save(Role::Drone, &t.drones)?, save(Role::Ranger, &t.rangers)?];
    let m = PolicyManifest {
        format: policy::FORMAT.into(),
        format_version: policy::FORMAT_VERSION,
        scenario: t.game.scenario().clone(),
        networks,
        config: t.config.clone(),
        training: info,
        evaluation: None,
        code_version: super::common::code_version(),
    };
    policy::write_manifest(dir, &m)?;
    Ok(m)
}

/// The DDQN config of a TOML file (any fields; the rest keep their defaults), or the defaults.
pub fn read_ddqn_config(path: Option<&std::path::Path>) -> Result<DdqnConfig> {
    match path {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            toml::from_str::<DdqnConfig>(&text).with_context(|| format!("{}: not a valid DDQN config", p.display()))
        }
        None => Ok(DdqnConfig::default()),
    }
}

fn train_patrol(a: PatrolArgs) -> Result<()> {
    let l = a.scenario.load()?;
    let mut config = read_ddqn_config(a.config.as_deref())?;
    if let Some(e) = a.parallel {
        config.parallel_episodes = e;
    }
    config.validate().map_err(anyhow::Error::msg).context("DDQN config")?;
    let eval_seeds = super::common::parse_seeds(&a.eval_seeds)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let ckpt_dir = a.out.join("checkpoint");
    let csv_path = a.out.join("train_log.csv");

    if !(0.0..=1.0).contains(&a.uniform_attacker) {
        bail!("--uniform-attacker {} is not a share in [0, 1]", a.uniform_attacker);
    }
    let device = a.device.checked()?;
    let mut trainer = PatrolTrainer::new_on(l.game.clone(), config.clone(), a.seed, device)?;
    trainer.set_role_threads(a.device.role_threads == 2);
    if let Some(dir) = &a.alloc_policy {
        let (policy, notes) = AllocationPolicy::load(dir, &l.game)
            .with_context(|| format!("loading the allocation policy {}", dir.display()))?;
        for n in notes {
            eprintln!("note: {}: {n}", dir.display());
        }
        let policy = std::rc::Rc::new(policy);
        let d = Deployments {
            game: l.game.clone(),
            defender: SideSource::Policy(policy.clone()),
            attacker: SideSource::Policy(policy),
        };
        let share = a.uniform_attacker;
        trainer.set_allocations(Box::new(move |seed, ep| d.allocation_mixed(seed, ep, share)))?;
    }
    if let Some(dir) = &a.init {
        let (p, notes) = LearnedPatrol::load(dir, &l.scenario)
            .with_context(|| format!("loading the patrol policy {}", dir.display()))?;
        for n in notes {
            eprintln!("note: {}: {n}", dir.display());
        }
        for (role, theirs, ours) in [
            ("drone", p.drone.net.config(), trainer.drones.net.config()),
            ("ranger", p.ranger.net.config(), trainer.rangers.net.config()),
        ] {
            if theirs != ours {
                bail!(
                    "--init {}: its {role} network ({}, dueling {}) is not the one this config trains ({}, dueling {}); set `view` and `dueling` in --config as the policy's manifest has them",
                    dir.display(),
                    theirs.view.describe(),
                    theirs.dueling,
                    ours.view.describe(),
                    ours.dueling
                );
            }
        }
        trainer.drones.vs.copy(&p.drone.vs)?;
        trainer.rangers.vs.copy(&p.ranger.vs)?;
        trainer.drones.sync_target()?;
        trainer.rangers.sync_target()?;
    }
    let fine_tuned = (a.init.is_some() || a.alloc_policy.is_some()).then(|| FineTune {
        init: a.init.as_ref().map(|p| p.display().to_string()).unwrap_or_default(),
        alloc_policy: a.alloc_policy.as_ref().map(|p| p.display().to_string()),
        uniform_attacker: if a.alloc_policy.is_some() { a.uniform_attacker } else { 1.0 },
    });
    let mut wall_before = 0.0;
    if a.resume {
        let (p, _) = LearnedPatrol::load(&ckpt_dir, &l.scenario)
            .with_context(|| format!("resuming from {}", ckpt_dir.display()))?;
        if p.manifest.scenario != l.scenario {
            bail!(
                "{}: the checkpoint was trained on another scenario ({})",
                ckpt_dir.display(),
                p.manifest.scenario.name
            );
        }
        trainer.drones.vs.copy(&p.drone.vs)?;
        trainer.rangers.vs.copy(&p.ranger.vs)?;
        let tr = &p.manifest.training;
        trainer.restore_counters(tr.env_steps, tr.episodes, tr.drone_updates, tr.ranger_updates)?;
        wall_before = tr.wall_time_s;
        eprintln!("resuming at {} env steps, {} episodes", tr.env_steps, tr.episodes);
    } else {
        let mut f = std::fs::File::create(&csv_path).with_context(|| format!("creating {}", csv_path.display()))?;
        writeln!(f, "{CSV_HEADER}")?;
    }
    std::fs::write(
        a.out.join("run.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "command": std::env::args().collect::<Vec<_>>(),
            "scenario": l.scenario,
            "config": config,
            "seed": a.seed,
            "steps": a.steps,
            "device": format!("{device:?}"),
            "role_threads": a.device.role_threads,
            "fine_tuned": fine_tuned,
            "code_version": super::common::code_version(),
        }))?,
    )?;
    let mut csv =
        OpenOptions::new().append(true).open(&csv_path).with_context(|| format!("opening {}", csv_path.display()))?;

    let bar = if a.quiet { ProgressBar::hidden() } else { ProgressBar::new(a.steps) };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} steps · {per_sec} · {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_position(trainer.env_steps);
    let start = Instant::now();
    let mut recent: std::collections::VecDeque<f64> = std::collections::VecDeque::new();
    let mut last_ckpt = trainer.env_steps;
    let mut last_loss = f64::NAN;
    let steps_at_start = trainer.env_steps;
    let info = |t: &PatrolTrainer, wall: f64, recent: &std::collections::VecDeque<f64>| TrainingInfo {
        seed: a.seed,
        env_steps: t.env_steps,
        episodes: t.episodes,
        drone_updates: t.drones.updates,
        ranger_updates: t.rangers.updates,
        wall_time_s: wall,
        threads: t.config.threads,
        final_train_utility: (!recent.is_empty()).then(|| recent.iter().sum::<f64>() / recent.len() as f64),
        fine_tuned: fine_tuned.clone(),
    };
    while trainer.env_steps < a.steps {
        trainer.step()?;
        let eps_done = trainer.drain_episodes();
        if !eps_done.is_empty() {
            if let Some(l) = trainer.take_mean_loss() {
                last_loss = l;
            }
            let rate = (trainer.env_steps - steps_at_start) as f64 / start.elapsed().as_secs_f64().max(1e-9);
            for e in &eps_done {
                writeln!(
                    csv,
                    "{},{},{:.6},{},{},{:.6},{:.4},{:.1}",
                    e.episode, e.env_steps, e.utility, e.captures, e.fled, last_loss, e.epsilon, rate
                )?;
                recent.push_back(e.utility);
                if recent.len() > 200 {
                    recent.pop_front();
                }
            }
            let mean = recent.iter().sum::<f64>() / recent.len() as f64;
            bar.set_message(format!(
                "{} episodes · eps {:.3} · return(200) {:.2} · loss {:.4}",
                trainer.episodes,
                trainer.epsilon(),
                mean,
                last_loss
            ));
        }
        bar.set_position(trainer.env_steps);
        if trainer.env_steps - last_ckpt >= a.checkpoint_every {
            last_ckpt = trainer.env_steps;
            csv.flush()?;
            let at = info(&trainer, wall_before + start.elapsed().as_secs_f64(), &recent);
            if a.keep_checkpoints {
                save_policy(&a.out.join("checkpoints").join(trainer.env_steps.to_string()), &trainer, at.clone())?;
            }
            save_policy(&ckpt_dir, &trainer, at)?;
            if a.quiet {
                let mean = recent.iter().sum::<f64>() / recent.len().max(1) as f64;
                eprintln!(
                    "checkpoint at {} steps: {} episodes, return(200) {:.2}, {:.0} s",
                    trainer.env_steps,
                    trainer.episodes,
                    mean,
                    start.elapsed().as_secs_f64()
                );
            }
        }
    }
    bar.finish();
    csv.flush()?;
    let wall = wall_before + start.elapsed().as_secs_f64();
    let mut manifest = save_policy(&a.out, &trainer, info(&trainer, wall, &recent))?;
    save_policy(&ckpt_dir, &trainer, info(&trainer, wall, &recent))?;
    plot_log(&csv_path, &a.out.join("learning_curve.png"), &l.scenario.name)?;
    eprintln!(
        "policy written to {} ({} env steps, {} episodes, {:.0} s)",
        a.out.display(),
        trainer.env_steps,
        trainer.episodes,
        wall
    );

    if a.eval_episodes > 0 {
        let (mut learned, _) = LearnedPatrol::load(&a.out, &l.scenario)?;
        let ev = super::common::compare(&l, &mut learned, &eval_seeds, a.eval_episodes)?;
        super::common::print_table(&ev);
        manifest.evaluation = Some(super::common::evaluation_json(&l.origin, &eval_seeds, a.eval_episodes, &ev));
        policy::write_manifest(&a.out, &manifest)?;
    }
    Ok(())
}

/// Draws the learning curve of a `train_log.csv`; `false` (nothing written) when it has no rows.
pub fn plot_log(csv: &Path, png: &Path, name: &str) -> Result<bool> {
    let text = std::fs::read_to_string(csv).with_context(|| format!("reading {}", csv.display()))?;
    let pts: Vec<(f64, f64)> = text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((f.get(1)?.parse().ok()?, f.get(2)?.parse().ok()?))
        })
        .collect();
    if pts.is_empty() {
        return Ok(false);
    }
    crate::plot::learning_curve(
        png,
        &format!("{name}: patrol training (DDQN)"),
        "environment steps",
        "defender utility per episode",
        &pts,
        200,
    )?;
    Ok(true)
}
