//! What several commands share: scenario and policy loading, seed lists, the code version, the
//! patrol evaluation table. Commands import this, never each other.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use gsg_core::rollout::{self, Evaluation};
use gsg_core::{PatrolPolicy, RandomPatrol, SweepPatrol};
use gsg_learn::alloc_policy::{ALLOC_MANIFEST, AllocationPolicy};
use gsg_learn::lp::LP_FILE;

pub use gsg_nodes::cli::load_scenario;

/// Loads an allocation policy folder (learned or LP) for `game`; prints the loader's notes.
pub fn allocation_policy(dir: &Path, game: &Arc<gsg_core::Game>) -> Result<AllocationPolicy> {
    let (p, notes) = AllocationPolicy::load(dir, game)
        .with_context(|| format!("loading the allocation policy {}", dir.display()))?;
    for n in notes {
        eprintln!("note: {n}");
    }
    Ok(p)
}

/// The patrol that plays the allocation stage's payoffs: random patrol, or a patrol policy folder
/// (default: the shipped policy of the scenario); returns it and the folder it came from.
pub fn payoff_patrol(
    random: bool,
    dir: Option<&Path>,
    l: &gsg_scenario::Loaded,
) -> Result<(gsg_learn::alloc::Patrol, Option<String>)> {
    use gsg_learn::alloc::Patrol;
    if random {
        return Ok((Patrol::Random, None));
    }
    let dir = dir
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("policies").join(gsg_learn::shipped::shipped_name(&l.scenario)));
    let (p, notes) = gsg_learn::policy::LearnedPatrol::load(&dir, &l.scenario)
        .with_context(|| format!("loading the patrol policy {} (or pass --random-patrol)", dir.display()))?;
    for n in notes {
        eprintln!("note: {n}");
    }
    Ok((Patrol::Learned(Box::new(p)), Some(dir.display().to_string())))
}

/// Where each side's deployments come from: a planned deployment file's sides, else the
/// allocation policy (learned or LP), else uniform. Prints the loader's notes.
pub fn deployments(
    game: &std::sync::Arc<gsg_core::Game>,
    alloc_policy: Option<&std::path::Path>,
    deployment: Option<&std::path::Path>,
) -> Result<gsg_core::Deployments> {
    let policy = match alloc_policy {
        Some(dir) => {
            Some(std::rc::Rc::new(allocation_policy(dir, game)?) as std::rc::Rc<dyn gsg_core::DeploymentPolicy>)
        }
        None => None,
    };
    gsg_nodes::cli::deployments(game, policy, deployment)
}

/// The scenario options of the training and evaluation commands, declared once: as
/// `gsg_nodes::cli::ScenarioArgs`, but the scenario must be named.
#[derive(clap::Args, Clone, Debug)]
pub struct ScenarioRequired {
    /// A preset (`ss-15`, `mr-10`, ...) or a scenario TOML file.
    #[arg(long)]
    pub scenario: String,
    /// Override the scenario's detection uncertainty (beta).
    #[arg(long)]
    pub beta: Option<f64>,
    /// Override the scenario's signal-observation uncertainty (kappa).
    #[arg(long)]
    pub kappa: Option<f64>,
}

impl ScenarioRequired {
    pub fn load(&self) -> Result<gsg_scenario::Loaded> {
        load_scenario(&self.scenario, self.beta, self.kappa)
    }
}

/// Where patrol training runs (declared once for `gsg train patrol` and `gsg bench train`).
#[derive(clap::Args, Clone, Debug)]
pub struct DeviceArg {
    /// `cpu`, or `cuda` / `cuda:N` where libtorch sees a GPU (CUDA runs are not bit-reproducible;
    /// the weights start the same and the policy files are written from CPU copies).
    #[arg(long, default_value = "cpu", value_parser = parse_device)]
    pub device: gsg_learn::tch::Device,
    /// 2: the drones' and the rangers' forwards and updates run side by side on two threads (on
    /// the CPU, where both roles have agents); 1: one after the other. The same policy to the
    /// bit either way; 1 where another job holds the second core.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub role_threads: u8,
}

impl DeviceArg {
    /// The device, after checking libtorch can use it (`gsg_learn::cuda::check_device`).
    pub fn checked(&self) -> Result<gsg_learn::tch::Device> {
        if let Err(why) = gsg_learn::cuda::check_device(self.device) {
            let gsg_learn::tch::Device::Cuda(i) = self.device else { bail!("--device: {why}") };
            bail!("--device cuda:{i}: {why}; use --device cpu");
        }
        Ok(self.device)
    }
}

/// `cpu`, `cuda` or `cuda:N`.
pub fn parse_device(s: &str) -> std::result::Result<gsg_learn::tch::Device, String> {
    use gsg_learn::tch::Device;
    match s.trim() {
        "cpu" => Ok(Device::Cpu),
        "cuda" => Ok(Device::Cuda(0)),
        other => other
            .strip_prefix("cuda:")
            .and_then(|n| n.parse::<usize>().ok())
            .map(Device::Cuda)
            .ok_or_else(|| format!("{other:?} is not a device: cpu, cuda or cuda:N")),
    }
}

/// The code version recorded in every policy manifest.
pub fn code_version() -> String {
    format!("gsg {} ({})", env!("CARGO_PKG_VERSION"), env!("GSG_GIT_HASH"))
}

/// A comma-separated seed list (`101,102,103`).
pub fn parse_seeds(s: &str) -> Result<Vec<u64>> {
    s.split(',')
        .filter(|t| !t.trim().is_empty())
        .map(|t| t.trim().parse::<u64>().with_context(|| format!("seed {t:?} is not a non-negative integer")))
        .collect()
}

/// The allocation settings and algorithms a results command covers (`<setting>-<grid>`).
#[derive(clap::Args)]
pub struct SettingsArgs {
    #[arg(long, default_value_t = 15)]
    pub grid: usize,
    #[arg(long, default_value = "SS,SR,MS,MR")]
    pub settings: String,
    #[arg(long, default_value = "random,pg,optgradfp,lp,copo")]
    pub algos: String,
}

/// A comma-separated list of allocation algorithms (`random,pg,copo`), as `flag` names it.
pub fn parse_algos(flag: &str, s: &str) -> Result<Vec<gsg_learn::alloc_policy::AllocAlgo>> {
    s.split(',')
        .map(|t| t.trim().to_lowercase())
        .filter(|t| !t.is_empty())
        .map(|t| {
            gsg_learn::alloc_policy::AllocAlgo::parse(&t).with_context(|| format!("{flag}: unknown algorithm {t:?}"))
        })
        .collect()
}

/// A comma-separated list of beta = kappa levels (`0,0.25,0.75`).
pub fn parse_levels(s: &str) -> Result<Vec<f64>> {
    s.split(',').map(|t| t.trim().parse::<f64>().with_context(|| format!("--levels: {t:?} is not a number"))).collect()
}

/// Parallel episodes of one allocation-stage measurement (the payoff simulator's batch).
pub const EVAL_BATCH: usize = 16;

/// The training-seed folders of an algorithm's folder (`seed-<k>`, in order), or the folder itself
/// when it is one policy.
pub fn seed_dirs(dir: &Path) -> Vec<PathBuf> {
    if dir.join(ALLOC_MANIFEST).exists() || dir.join(LP_FILE).exists() {
        return vec![dir.to_path_buf()];
    }
    let mut out: Vec<(u64, PathBuf)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            let k = name.strip_prefix("seed-")?.parse().ok()?;
            Some((k, e.path()))
        })
        .collect();
    out.sort();
    out.into_iter().map(|(_, p)| p).collect()
}

/// The learned policy, random patrol and the sweep heuristic on the same seeds.
pub fn compare(
    l: &gsg_scenario::Loaded,
    learned: &mut dyn PatrolPolicy,
    seeds: &[u64],
    episodes: u64,
) -> Result<Vec<Evaluation>> {
    let mut out = vec![rollout::evaluate(&l.game, learned, seeds, episodes)?];
    out.push(rollout::evaluate(&l.game, &mut RandomPatrol, seeds, episodes)?);
    out.push(rollout::evaluate(&l.game, &mut SweepPatrol::new(&l.game), seeds, episodes)?);
    Ok(out)
}

pub fn print_table(ev: &[Evaluation]) {
    println!("{:<44} {:>18} {:>9} {:>7} {:>8}", "policy", "utility (sd seeds)", "captures", "fled", "damage");
    for e in ev {
        let name =
            if e.policy.len() > 44 { format!("…{}", &e.policy[e.policy.len() - 43..]) } else { e.policy.clone() };
        println!(
            "{:<44} {:>10.3} ({:>5.3}) {:>9.3} {:>7.3} {:>8.3}",
            name, e.utility.mean, e.utility.sd, e.captures.mean, e.fled.mean, e.damage.mean
        );
    }
}

pub fn evaluation_json(origin: &str, seeds: &[u64], episodes: u64, ev: &[Evaluation]) -> serde_json::Value {
    serde_json::json!({
        "scenario": origin,
        "episodes_per_seed": episodes,
        "seeds": seeds,
        "greedy": true,
        "allocation": "uniform random, both sides",
        "results": ev,
    })
}
