use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Subcommand;
use gsg_core::{DroneAction, Env, Move, PatrolPolicy, PolicyContext, RandomPatrol};
use gsg_nodes::agent::TeamMode;
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum Command {
    /// Environment steps per second: random-action episodes, every defender's observation
    /// built every step, one thread.
    Env {
        #[arg(long, default_value = "ms-15")]
        scenario: String,
        /// Seconds to measure (after a short warm-up).
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print one JSON object as the last line.
        #[arg(long)]
        json: bool,
    },
    /// Patrol training speed: env steps and gradient updates per second.
    Train {
        #[arg(long, default_value = "ms-15")]
        scenario: String,
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        #[arg(long, default_value_t = 8)]
        parallel: usize,
        /// A DDQN config TOML (as `gsg train patrol --config`, e.g. a crop view); its
        /// `parallel_episodes` and `learning_starts` are the bench's.
        #[arg(long)]
        config: Option<std::path::PathBuf>,
        #[command(flatten)]
        device: super::common::DeviceArg,
        #[arg(long)]
        json: bool,
    },
    /// Steps per second of the full ROS 2 graph (`gsg launch`: world, allocator, every agent a
    /// process, in a private network namespace) vs the in-process rate of the same episodes.
    Dds {
        #[arg(long, default_value = "ms-10")]
        scenario: String,
        #[arg(long, default_value_t = 6)]
        episodes: u64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Patrol policy folder; default: policies/<scenario>, else the first policies/* of the
        /// scenario's grid, else the random patrol.
        #[arg(long)]
        policy: Option<std::path::PathBuf>,
        /// Also record the run (the recorder node) and count, per topic, the messages published
        /// versus recorded.
        #[arg(long)]
        record: bool,
        /// Also stamp every node's part of each step (`GSG_STEP_TIMING=1`) and report where a
        /// step's time goes: sensor hop, team exchange, decision, action hop (medians, p90).
        /// The stamps cost a write per event, so the rate of such a run is a little lower.
        #[arg(long)]
        phases: bool,
        /// Run the graph under DDS Security on this keystore (`gsg security keystore DIR
        /// --scenario S`), as `gsg launch --secure`.
        #[arg(long, value_name = "KEYSTORE")]
        secure: Option<std::path::PathBuf>,
        /// How the defenders hear each other, as `gsg launch --team`.
        #[arg(long, value_enum, default_value = "direct")]
        team: TeamMode,
        #[arg(long)]
        json: bool,
    },
    /// Memory and start-up of the graph's nodes: `gsg launch` with the light node binary (the
    /// default) and with `--full-nodes` (libtorch in every node), alternating, side by side.
    /// Per node: peak resident set (RSS) and proportional set (PSS: shared pages divided among
    /// the processes sharing them), sampled from /proc every 50 ms; per run: launch to the end of
    /// episode 0 (discovery included).
    Nodes {
        #[arg(long, default_value = "ss-15")]
        scenario: String,
        #[arg(long, default_value_t = 5)]
        episodes: u64,
        /// Runs of each layout (alternating light, full, light, ...).
        #[arg(long, default_value_t = 2)]
        rounds: usize,
        #[arg(long)]
        json: bool,
    },
    /// Decision latency of the patrol network: one agent (batch 1), and all agents of 32
    /// parallel episodes (one forward per role). One thread, CPU.
    Infer {
        #[arg(long, default_value = "ms-15")]
        scenario: String,
        #[arg(long, default_value_t = 2000)]
        iterations: usize,
        #[arg(long)]
        json: bool,
    },
    /// The allocation stage's payoff simulator: episodes per second with the shipped patrol
    /// policy playing uniform allocation pairs, at several batch sizes side by side (what
    /// training, `gsg eval table` and the best-response search cost). One thread.
    Payoff {
        #[arg(long, default_value = "ss-15")]
        scenario: String,
        #[arg(long, default_value_t = 2000)]
        episodes: u64,
        #[arg(long, default_value = "10,16,64")]
        batches: String,
        #[arg(long)]
        json: bool,
    },
    /// How the cost grows with the park and the number of agents: for each grid size and agent
    /// count, random-patrol episodes in-process and over the `gsg launch` graph (one process per
    /// agent), side by side, with the graph's UDP datagrams per step. Agents are split as the
    /// 8/5/4 park splits its 17 (drones, rangers, attackers: at least 1 ranger and 1 attacker).
    /// Prints a Markdown table; with `--out DIR` also writes scale.md, scale.json and scale.png
    /// (steps/s against agents, one line per grid and transport).
    Scale {
        #[arg(long, value_delimiter = ',', default_value = "10,15,25,50")]
        grids: Vec<usize>,
        #[arg(long, value_delimiter = ',', default_value = "5,10,17,30")]
        agents: Vec<usize>,
        /// The team modes to run each configuration with (`gsg launch --team`), in turn:
        /// `direct,relay` measures both side by side.
        #[arg(long, value_enum, value_delimiter = ',', default_value = "direct")]
        teams: Vec<TeamMode>,
        /// Episodes per configuration (episode 0 is the warm-up on both sides).
        #[arg(long, default_value_t = 4)]
        episodes: u64,
        #[arg(long)]
        out: Option<PathBuf>,
        /// Measure nothing: write scale.md and scale.png again from `--out`'s scale.json
        /// (e.g. after a change to the plot).
        #[arg(long, requires = "out")]
        replot: bool,
        #[arg(long)]
        json: bool,
    },
    /// The nearest-allocation lookup of an embedding (the defender's decoding): time per query,
    /// one query at a time and in batches, with its agreement with a brute-force scan. One
    /// thread.
    Nearest {
        /// An embedding folder (`gsg train embed --out`).
        #[arg(long, default_value = "policies/alloc/ss-15/embedding")]
        embedding: std::path::PathBuf,
        #[arg(long, default_value = "ss-15")]
        scenario: String,
        #[arg(long, default_value_t = 2000)]
        queries: usize,
        #[arg(long)]
        json: bool,
    },
}

pub fn run(a: Command) -> Result<()> {
    match a {
        Command::Env { scenario, seconds, seed, json } => bench_env(&scenario, seconds, seed, json),
        Command::Train { scenario, seconds, parallel, config, device, json } => {
            let base = super::train::read_ddqn_config(config.as_deref())?;
            bench_train(&scenario, seconds, parallel, base, (device.checked()?, device.role_threads), json)
        }
        Command::Infer { scenario, iterations, json } => bench_infer(&scenario, iterations, json),
        Command::Payoff { scenario, episodes, batches, json } => bench_payoff(&scenario, episodes, &batches, json),
        Command::Nodes { scenario, episodes, rounds, json } => bench_nodes(&scenario, episodes, rounds, json),
        Command::Nearest { embedding, scenario, queries, json } => bench_nearest(&embedding, &scenario, queries, json),
        Command::Dds { scenario, episodes, seed, policy, record, phases, secure, team, json } => {
            bench_dds(DdsRun { scenario: &scenario, episodes, seed, policy, record, phases, secure, team }, json)
        }
        Command::Scale { out: Some(out), replot: true, json, .. } => {
            let path = out.join("scale.json");
            let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
            let report: serde_json::Value =
                serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
            write_scale(&report, &out, json).with_context(|| format!("re-plotting {}", path.display()))
        }
        Command::Scale { grids, agents, teams, episodes, out, json, .. } => {
            bench_scale(&grids, &agents, &teams, episodes, out, json)
        }
    }
}

fn bench_train(
    scenario: &str,
    seconds: f64,
    parallel: usize,
    base: gsg_learn::ddqn::DdqnConfig,
    (device, role_threads): (gsg_learn::tch::Device, u8),
    json: bool,
) -> Result<()> {
    use gsg_learn::ddqn::{DdqnConfig, PatrolTrainer};
    let l = super::common::load_scenario(scenario, None, None)?;
    let cfg = DdqnConfig { parallel_episodes: parallel, learning_starts: 256, ..base };
    let view = cfg.view;
    let mut t = PatrolTrainer::new_on(l.game.clone(), cfg, 0, device)?;
    t.set_role_threads(role_threads == 2);
    // Fill past learning_starts so every measured step also updates both networks.
    while t.drones.replay.len() < 256 || t.rangers.replay.len() < 256 {
        t.step()?;
    }
    let (s0, u0) = (t.env_steps, t.drones.updates + t.rangers.updates);
    let start = Instant::now();
    let mut iters = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        t.step()?;
        iters += 1;
    }
    let secs = start.elapsed().as_secs_f64();
    let steps = t.env_steps - s0;
    let updates = t.drones.updates + t.rangers.updates - u0;
    let out = serde_json::json!({
        "scenario": l.origin,
        "parallel_episodes": parallel,
        "view": view.describe(),
        "observation_floats": view.len(l.game.n()),
        "device": format!("{device:?}"),
        "env_steps_per_s": (steps as f64 / secs).round(),
        "updates_per_s": (updates as f64 / secs).round(),
        "vectorised_steps_per_s": (iters as f64 / secs).round(),
        "ms_per_vectorised_step": 1e3 * secs / iters.max(1) as f64,
        "seconds": secs,
        "threads": gsg_learn::tch::get_num_threads(),
        "role_threads": role_threads,
    });
    if json {
        println!("{out}");
    } else {
        println!("{}", serde_json::to_string_pretty(&out)?);
    }
    Ok(())
}

fn bench_infer(scenario: &str, iterations: usize, json: bool) -> Result<()> {
    use gsg_learn::policy::RoleNet;
    use gsg_learn::qnet::QNetConfig;
    let l = super::common::load_scenario(scenario, None, None)?;
    let n = l.game.n();
    let drone = RoleNet::new(QNetConfig::drone(n))?;
    let ranger = RoleNet::new(QNetConfig::ranger(n))?;
    let block = gsg_core::CHANNELS * l.game.cells();
    let mut env = Env::new(l.game.clone(), 0);
    env.reset(0);
    let one = env.observation(gsg_core::AgentId::drone(0)).unwrap_or_default().to_vec();
    let time = |f: &mut dyn FnMut()| {
        for _ in 0..20 {
            f();
        }
        let start = Instant::now();
        for _ in 0..iterations {
            f();
        }
        start.elapsed().as_secs_f64() / iterations as f64
    };
    let mut sink = 0usize;
    let single = time(&mut || sink += drone.greedy(&one)[0]);
    // All agents of 32 parallel episodes: one forward per role.
    let (nd, nr) = (l.game.n_drones(), l.game.n_rangers());
    let drones32: Vec<f32> = one.iter().copied().cycle().take(32 * nd * block).collect();
    let rangers32: Vec<f32> = one.iter().copied().cycle().take(32 * nr * block).collect();
    let batched = time(&mut || {
        sink += drone.greedy(&drones32)[0];
        sink += ranger.greedy(&rangers32)[0];
    });
    let out = serde_json::json!({
        "scenario": l.origin,
        "decision_batch1_ms": single * 1e3,
        "decision_all_agents_32_episodes_ms": batched * 1e3,
        "agents_per_batched_decision": 32 * (nd + nr),
        "per_agent_in_batch_us": batched * 1e6 / (32 * (nd + nr)) as f64,
        "iterations": iterations,
        "threads": 1,
        "sink": sink,
    });
    if json {
        println!("{out}");
    } else {
        println!("{}", serde_json::to_string_pretty(&out)?);
    }
    Ok(())
}

fn bench_env(scenario: &str, seconds: f64, seed: u64, json: bool) -> Result<()> {
    anyhow::ensure!(seconds > 0.0 && seconds.is_finite(), "--seconds must be positive");
    let l = super::common::load_scenario(scenario, None, None)?;
    let game = l.game.clone();
    let mut env = Env::new(game.clone(), seed);
    let mut policy = RandomPatrol;
    let mut drones = vec![DroneAction::STAY; game.n_drones()];
    let mut rangers = vec![Move::Stay; game.n_rangers()];
    let mut checksum = 0.0f64;
    let mut run = |budget: f64, episode0: u64| -> Result<(u64, u64, f64)> {
        let start = Instant::now();
        let (mut steps, mut episodes) = (0u64, 0u64);
        let mut ep = episode0;
        while start.elapsed().as_secs_f64() < budget {
            // Check the clock once per episode only.
            env.reset(ep);
            loop {
                let ctx = PolicyContext { seed, episode: ep, t: env.world().t() };
                policy.act(&ctx, env.drone_observations(), env.ranger_observations(), &mut drones, &mut rangers);
                let r = env.step(&drones, &rangers)?;
                steps += 1;
                checksum += r.rewards[0];
                if r.terminated || r.truncated {
                    break;
                }
            }
            // Touch the observations so the writes cannot be optimised away.
            checksum += env.drone_observations()[0] as f64;
            episodes += 1;
            ep += 1;
        }
        Ok((steps, episodes, start.elapsed().as_secs_f64()))
    };
    run(0.3, 1 << 40)?;
    let (steps, episodes, secs) = run(seconds, 0)?;
    let rate = steps as f64 / secs;
    let out = serde_json::json!({
        "env_steps_per_s": rate.round(),
        "scenario": l.origin,
        "steps": steps,
        "episodes": episodes,
        "seconds": secs,
        "threads": 1,
        "observations_per_step": game.n_defenders(),
        "observation_floats_per_step": game.n_defenders() * gsg_core::CHANNELS * game.cells(),
        "checksum": checksum,
    });
    if json {
        println!("{out}");
    } else {
        println!(
            "{}: {:.0} env steps/s ({steps} steps, {episodes} episodes in {secs:.2} s, one thread, {} observations per step)",
            l.origin,
            rate,
            game.n_defenders()
        );
    }
    Ok(())
}

fn bench_payoff(scenario: &str, episodes: u64, batches: &str, json: bool) -> Result<()> {
    use anyhow::Context as _;
    use gsg_learn::alloc::{Patrol, PayoffSimulator};
    use gsg_learn::embed::{Side, side_cells};
    let l = super::common::load_scenario(scenario, None, None)?;
    let dir = std::path::PathBuf::from("policies").join(&l.scenario.name);
    let mut rows = Vec::new();
    for b in super::common::parse_seeds(batches)? {
        let (p, _) = gsg_learn::policy::LearnedPatrol::load(&dir, &l.scenario)
            .with_context(|| format!("loading the patrol policy {}", dir.display()))?;
        let mut sim = PayoffSimulator::new(l.game.clone(), Patrol::Learned(Box::new(p)), 0, b as usize);
        let pairs: Vec<_> = (0..episodes)
            .map(|e| {
                let a = gsg_core::Allocation::uniform(&l.game, 1, e);
                (side_cells(a.clone(), Side::Defender), side_cells(a, Side::Attacker))
            })
            .collect();
        sim.play(&pairs[..(b as usize).min(pairs.len())]);
        let t = Instant::now();
        let r = sim.play(&pairs);
        let s = t.elapsed().as_secs_f64();
        let rate = episodes as f64 / s;
        eprintln!(
            "{}: batch {b}: {rate:.0} episodes/s (mean utility {:.2})",
            l.scenario.name,
            r.iter().sum::<f64>() / r.len().max(1) as f64
        );
        rows.push(serde_json::json!({"batch": b, "episodes_per_s": rate, "seconds": s}));
    }
    if json {
        println!(
            "{}",
            serde_json::json!({"scenario": l.scenario.name, "episodes": episodes, "threads": 1, "runs": rows})
        );
    }
    Ok(())
}

fn bench_nearest(dir: &std::path::Path, scenario: &str, queries: usize, json: bool) -> Result<()> {
    use gsg_learn::tch::{Device, Kind, Tensor};
    let l = super::common::load_scenario(scenario, None, None)?;
    let (emb, _) = gsg_learn::alloc_policy::load_embedding(dir, &l.game)
        .map_err(|e| anyhow::anyhow!("loading the embedding {}: {e}", dir.display()))?;
    let space = &emb.defender;
    let (k, size) = (space.embedding_size(), space.dataset_len());
    if size == 0 {
        anyhow::bail!("{}: the defender side has no sampled allocations to search", dir.display());
    }
    let q = {
        let _rng = gsg_learn::torch_rng::seeded(0);
        Tensor::randn([queries as i64, k as i64], (Kind::Float, Device::Cpu)).tanh()
    };
    let one = |i: usize| q.get(i as i64).unsqueeze(0);
    let _ = space.nearest(&one(0));
    let t = Instant::now();
    let singles: Vec<usize> = (0..queries).map(|i| space.nearest(&one(i))[0]).collect();
    let single_us = t.elapsed().as_secs_f64() * 1e6 / queries as f64;
    let t = Instant::now();
    let batched = space.nearest(&q);
    let batch_us = t.elapsed().as_secs_f64() * 1e6 / queries as f64;
    let qv: Vec<f32> = Vec::try_from(q.flatten(0, -1)).unwrap_or_default();
    let checked = queries.min(200);
    let t = Instant::now();
    let agree = (0..checked).filter(|&i| space.nearest_brute(&qv[i * k..(i + 1) * k]) == singles[i]).count();
    let brute_us = t.elapsed().as_secs_f64() * 1e6 / checked as f64;
    let same = singles == batched;
    // The served lookup (no libtorch, exact in f64: `policy_space::nearest`) on the same codes.
    let rows: Vec<f32> = (0..size).flat_map(|i| space.code(i)).collect();
    let codes = gsg_core::policy_space::dimension_major(&rows, k);
    let t = Instant::now();
    let served: Vec<usize> =
        (0..queries).map(|i| gsg_core::policy_space::nearest(&codes, size, &qv[i * k..(i + 1) * k])).collect();
    let served_us = t.elapsed().as_secs_f64() * 1e6 / queries as f64;
    let served_agree = served.iter().zip(&singles).filter(|(a, b)| a == b).count();
    // The byte index (`policy_space::CodeIndex`), candidates re-summed from the same codes.
    let index = gsg_core::policy_space::CodeIndex::new(&codes, size, k);
    let mut rechecked = 0usize;
    let t = Instant::now();
    let indexed: Vec<usize> = (0..queries)
        .map(|i| {
            index.nearest(&qv[i * k..(i + 1) * k], |j, out| {
                rechecked += 1;
                for (o, v) in out.iter_mut().enumerate() {
                    *v = codes[o * size + j];
                }
            })
        })
        .collect();
    let index_us = t.elapsed().as_secs_f64() * 1e6 / queries as f64;
    let index_agree = indexed.iter().zip(&served).filter(|(a, b)| a == b).count();
    let rechecked = rechecked as f64 / queries as f64;
    eprintln!(
        "{}: {size} allocations, {k}-d codes: one query {single_us:.0} us, batched {batch_us:.1} us per query, \
         brute-force scan {brute_us:.0} us; brute force agrees on {agree} of {checked}; single = batched: {same}; \
         served (exact, no libtorch) {served_us:.0} us per query, the same answer on {served_agree} of {queries}; \
         byte index {index_us:.0} us per query ({rechecked:.1} codes re-summed, {} MB), the served answer on {index_agree} of {queries}",
        dir.display(),
        index.bytes() / 1_000_000
    );
    if json {
        println!(
            "{}",
            serde_json::json!({"embedding": dir.display().to_string(), "allocations": size, "dims": k,
                "queries": queries, "single_us": single_us, "batched_us": batch_us, "brute_us": brute_us,
                "brute_agree": agree, "brute_checked": checked, "single_equals_batched": same, "threads": 1,
                "served_us": served_us, "served_agree": served_agree, "index_us": index_us,
                "index_agree": index_agree, "index_rechecked": rechecked, "index_bytes": index.bytes()})
        );
    }
    Ok(())
}

/// Peak memory of one node over a run (kB).
#[derive(Default, Clone, Copy)]
struct NodeMemory {
    rss_kb: u64,
    pss_kb: u64,
}

/// `Rss:`/`Pss:` of a live process from /proc (kB); `None` once it is gone.
fn memory_of(pid: u32) -> Option<NodeMemory> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
    let field = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse::<u64>().ok())
    };
    Some(NodeMemory { rss_kb: field("Rss:")?, pss_kb: field("Pss:")? })
}

/// One `gsg launch` of the main job's graph (shipped policies); peak memory per node and the time
/// from the launch to the first episode summary.
fn launch_memory(scenario: &str, episodes: u64, full: bool) -> Result<(f64, Vec<(String, NodeMemory)>)> {
    use std::io::BufRead;
    use std::sync::{Arc, Mutex};
    let exe = std::env::current_exe()?;
    let mut cmd = std::process::Command::new(&exe);
    cmd.args(["launch", "--scenario", scenario, "--episodes", &episodes.to_string()]);
    cmd.args(["--policy", "shipped", "--alloc-policy", "shipped"]);
    if full {
        cmd.arg("--full-nodes");
    }
    let start = Instant::now();
    let mut child = cmd.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn()?;
    let nodes: Arc<Mutex<Vec<(String, u32)>>> = Arc::default();
    let err = child.stderr.take().ok_or_else(|| anyhow::anyhow!("launch stderr"))?;
    let pids = Arc::clone(&nodes);
    let log = std::thread::spawn(move || {
        let mut kept = Vec::new();
        for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
            // "launch: started N nodes in process group G: world[123] drone_0[124] ..."
            if let Some(list) = line.strip_prefix("launch: started ").and_then(|l| l.split_once(": ").map(|x| x.1)) {
                let parsed = list.split_whitespace().filter_map(|w| {
                    let (name, pid) = w.strip_suffix(']')?.split_once('[')?;
                    Some((name.to_string(), pid.parse().ok()?))
                });
                pids.lock().map(|mut v| v.extend(parsed)).ok();
            }
            kept.push(line);
        }
        kept
    });
    let out = child.stdout.take().ok_or_else(|| anyhow::anyhow!("launch stdout"))?;
    let first_summary: Arc<Mutex<Option<f64>>> = Arc::default();
    let first = Arc::clone(&first_summary);
    let reader = std::thread::spawn(move || {
        for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
            if gsg_nodes::protocol::parse(gsg_nodes::protocol::SUMMARY, &line).is_some() {
                first.lock().map(|mut f| *f = f.or(Some(start.elapsed().as_secs_f64()))).ok();
            }
        }
    });
    let mut peak: std::collections::BTreeMap<String, NodeMemory> = Default::default();
    while child.try_wait()?.is_none() {
        let list = nodes.lock().map(|v| v.clone()).unwrap_or_default();
        for (name, pid) in list {
            if let Some(m) = memory_of(pid) {
                let p = peak.entry(name).or_default();
                p.rss_kb = p.rss_kb.max(m.rss_kb);
                p.pss_kb = p.pss_kb.max(m.pss_kb);
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let st = child.wait()?;
    let _ = reader.join();
    let kept = log.join().unwrap_or_default();
    let startup = first_summary.lock().ok().and_then(|f| *f);
    match (st.success(), startup) {
        (true, Some(s)) => Ok((s, peak.into_iter().collect())),
        _ => anyhow::bail!(
            "gsg launch failed ({st}); its last lines:\n{}",
            kept[kept.len().saturating_sub(15)..].join("\n")
        ),
    }
}

fn bench_nodes(scenario: &str, episodes: u64, rounds: usize, json: bool) -> Result<()> {
    let mut runs = Vec::new();
    for round in 0..rounds.max(1) {
        for full in [false, true] {
            let (startup, nodes) = launch_memory(scenario, episodes, full)?;
            let layout = if full { "full" } else { "light" };
            if !json {
                eprintln!("round {round}: {layout}: first summary after {startup:.2} s");
            }
            runs.push((layout, startup, nodes));
        }
    }
    let mb = |kb: u64| kb as f64 / 1024.0;
    let mut v = Vec::new();
    for (layout, startup, nodes) in &runs {
        let (rss, pss): (u64, u64) = nodes.iter().fold((0, 0), |(r, p), (_, m)| (r + m.rss_kb, p + m.pss_kb));
        v.push(serde_json::json!({
            "layout": layout,
            "startup_s": startup,
            "nodes": nodes.iter().map(|(n, m)| serde_json::json!({"node": n, "rss_mb": mb(m.rss_kb), "pss_mb": mb(m.pss_kb)})).collect::<Vec<_>>(),
            "sum_rss_mb": mb(rss),
            "sum_pss_mb": mb(pss),
        }));
    }
    if json {
        println!("{}", serde_json::json!({"scenario": scenario, "episodes": episodes, "runs": v}));
        return Ok(());
    }
    println!(
        "{scenario}, {episodes} episodes, shipped policies; peak per node (MB), launch to first episode summary (s)"
    );
    println!("| layout | start-up (s) | node | RSS | PSS |");
    println!("|---|---|---|---|---|");
    for (layout, startup, nodes) in &runs {
        for (n, m) in nodes {
            println!("| {layout} | {startup:.2} | {n} | {:.1} | {:.1} |", mb(m.rss_kb), mb(m.pss_kb));
        }
        let (rss, pss): (u64, u64) = nodes.iter().fold((0, 0), |(r, p), (_, m)| (r + m.rss_kb, p + m.pss_kb));
        println!("| {layout} | {startup:.2} | **all {}** | {:.1} | {:.1} |", nodes.len(), mb(rss), mb(pss));
    }
    Ok(())
}

/// `gsg bench dds`: the same episodes in-process and over the DDS graph; steps per second of each.
/// The graph's rate is timed between the first and the last episode summary the world prints,
/// so startup (discovery) and episode 0 are left out; the in-process rate (episodes 1.. too)
/// decides agent by agent (batch 1) on one libtorch thread, as the agents do.
fn bench_dds(mut run: DdsRun<'_>, json: bool) -> Result<()> {
    let l = super::common::load_scenario(run.scenario, None, None)?;
    run.policy =
        run.policy.or_else(|| gsg_learn::shipped::shipped_patrol(std::path::Path::new("policies"), &l.scenario));
    let v = measure_dds(run)?;
    if json {
        println!("{v}");
        return Ok(());
    }
    let rate = |k: &str| v[k]["steps_per_s"].as_f64().unwrap_or(0.0);
    println!(
        "{} · policy {} · in-process {:.0} steps/s · DDS graph {:.1} steps/s ({:.0}x slower)",
        l.origin,
        v["policy"].as_str().unwrap_or(""),
        rate("in_process"),
        rate("dds"),
        v["slowdown"].as_f64().unwrap_or(0.0)
    );
    if let Some(p) = v.get("phases") {
        println!("where a step's time goes ({} steps; µs from the world's step start):", p["steps"]);
        println!("  {:<13} {:>8} {:>8}", "phase", "median", "p90");
        for k in gsg_nodes::timing::PHASES {
            if let Some(x) = p["us_from_step_start"].get(k) {
                let f = |q: &str| x[q].as_f64().unwrap_or(0.0);
                println!("  {k:<13} {:>8.0} {:>8.0}", f("median"), f("p90"));
            }
        }
        if let Some(d) = p["udp_datagrams_per_step"].as_object() {
            let f = |q: &str| d.get(q).and_then(|x| x.as_f64()).unwrap_or(0.0);
            println!(
                "UDP datagrams per step in the graph's namespace: {:.1} sent, {:.1} received",
                f("sent"),
                f("received")
            );
        }
    }
    if let Some(log) = v["dds"]["log"].as_str() {
        println!(
            "warning: {} actions timed out (each costs a step timeout): the rate is not the protocol's; the graph's log is {log}",
            v["dds"]["missing_actions"]
        );
    }
    if let Some(r) = v.get("recording") {
        println!(
            "recorder: {} messages published, {} recorded, {} missing",
            r["published"], r["recorded"], r["missing"]
        );
        for t in r["topics"].as_array().into_iter().flatten() {
            println!(
                "  {:<28} published {:>6}  recorded {:>6}",
                t["topic"].as_str().unwrap_or(""),
                t["published"],
                t["recorded"]
            );
        }
    }
    Ok(())
}

/// `n` agents as drones, rangers and attackers in the 8/5/4 proportions of 17 (each role at least
/// one; 5 -> 3/1/1, 10 -> 5/3/2, 17 -> 8/5/4, 30 -> 14/9/7).
fn agent_split(n: usize) -> Result<(usize, usize, usize)> {
    if n < 3 {
        bail!("{n} agents: a park needs at least a drone, a ranger and an attacker");
    }
    let share = |k: f64| ((n as f64 * k / 17.0).round() as usize).max(1);
    let (rangers, attackers) = (share(5.0), share(4.0));
    Ok((n - rangers - attackers, rangers, attackers))
}

fn bench_scale(
    grids: &[usize],
    agents: &[usize],
    teams: &[TeamMode],
    episodes: u64,
    out: Option<PathBuf>,
    json: bool,
) -> Result<()> {
    let dir = std::env::temp_dir().join(format!("gsg-bench-scale-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut rows = Vec::new();
    for &grid in grids {
        for &n in agents {
            let (drones, rangers, attackers) = agent_split(n)?;
            let mut sc = gsg_core::Scenario::preset("ms-10").context("the ms-10 preset")?;
            sc.name = format!("scale-{grid}-{n}");
            sc.park.grid = grid;
            (sc.agents.drones, sc.agents.rangers, sc.agents.attackers) = (drones, rangers, attackers);
            sc.validate().with_context(|| format!("grid {grid}, {n} agents"))?;
            let path = dir.join(format!("{}.toml", sc.name));
            std::fs::write(&path, toml::to_string(&sc)?).with_context(|| format!("writing {}", path.display()))?;
            let scenario = path.display().to_string();
            for &team in teams {
                eprintln!("bench scale: grid {grid}, {drones}/{rangers}/{attackers} agents, team {} ...", team.name());
                let v = measure_dds(DdsRun {
                    scenario: &scenario,
                    episodes,
                    seed: 0,
                    policy: None,
                    record: false,
                    phases: true,
                    secure: None,
                    team,
                })?;
                let rate = |k: &str| v[k]["steps_per_s"].as_f64().unwrap_or(0.0);
                let sent = v["phases"]["udp_datagrams_per_step"]["sent"].as_f64();
                rows.push(serde_json::json!({
                    "grid": grid, "agents": n, "drones": drones, "rangers": rangers, "attackers": attackers,
                    "team": team.name(),
                    "processes": v["graph"]["processes"], "in_process_steps_per_s": rate("in_process"),
                    "dds_steps_per_s": rate("dds"), "datagrams_sent_per_step": sent,
                    "missing_actions": v["dds"]["missing_actions"],
                }));
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let report = serde_json::json!({
        "episodes": episodes, "seed": 0, "patrol": "random", "base": "ms-10 (rules, rewards, density kind)",
        "rows": rows,
    });
    match &out {
        Some(out) => {
            std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
            std::fs::write(out.join("scale.json"), serde_json::to_string_pretty(&report)?)
                .with_context(|| format!("writing {}", out.display()))?;
            write_scale(&report, out, json)
        }
        None => {
            if json {
                println!("{report}");
            } else {
                print!("{}", scale_table(&rows));
            }
            Ok(())
        }
    }
}

/// The scale table, one row per measured configuration.
fn scale_table(rows: &[serde_json::Value]) -> String {
    let mut md = String::from(
        "| grid | agents (drones/rangers/attackers) | team | processes | in-process steps/s | DDS graph steps/s | in-process / DDS | UDP datagrams sent per step | missing actions |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let (a, b) =
            (r["in_process_steps_per_s"].as_f64().unwrap_or(0.0), r["dds_steps_per_s"].as_f64().unwrap_or(0.0));
        let sent = r["datagrams_sent_per_step"].as_f64().map(|x| format!("{x:.1}")).unwrap_or_else(|| "-".into());
        md.push_str(&format!(
            "| {} | {} ({}/{}/{}) | {} | {} | {a:.0} | {b:.1} | {:.0}x | {sent} | {} |\n",
            r["grid"],
            r["agents"],
            r["drones"],
            r["rangers"],
            r["attackers"],
            r["team"].as_str().unwrap_or("direct"),
            r["processes"],
            a / b.max(1e-9),
            r["missing_actions"]
        ));
    }
    md
}

/// Writes `out`/scale.md and scale.png from a scale report (`gsg bench scale`'s JSON): one line
/// per grid and transport, and for each team mode a dashed linear-cost reference (steps/s
/// proportional to 1/agents) through that mode's first grid at its fewest agents.
fn write_scale(report: &serde_json::Value, out: &std::path::Path, json: bool) -> Result<()> {
    let rows = report["rows"].as_array().context("the scale report has no rows")?;
    let md = scale_table(rows);
    std::fs::write(out.join("scale.md"), &md).with_context(|| format!("writing {}", out.display()))?;
    let mut grids: Vec<u64> = Vec::new();
    let mut teams: Vec<String> = Vec::new();
    for r in rows {
        let grid = r["grid"].as_u64().context("a scale row without its grid")?;
        let team = r["team"].as_str().unwrap_or("direct").to_string();
        if !grids.contains(&grid) {
            grids.push(grid);
        }
        if !teams.contains(&team) {
            teams.push(team);
        }
    }
    let team_of = |r: &serde_json::Value| r["team"].as_str().unwrap_or("direct").to_string();
    let point = |r: &serde_json::Value, key: &str| {
        (r["agents"].as_f64().unwrap_or(0.0), r[key].as_f64().unwrap_or(0.0).max(1e-3).log10())
    };
    let mut series = Vec::new();
    for &grid in &grids {
        // In-process does not depend on the team mode: its first mode's rows.
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r["grid"] == grid && team_of(r) == teams[0])
            .map(|r| point(r, "in_process_steps_per_s"))
            .collect();
        series.push((format!("{grid}x{grid} in-process"), pts));
        for team in &teams {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r["grid"] == grid && team_of(r) == *team)
                .map(|r| point(r, "dds_steps_per_s"))
                .collect();
            series.push((format!("{grid}x{grid} DDS, team {team}"), pts));
        }
    }
    let mut references = Vec::new();
    for team in &teams {
        let mine: Vec<&serde_json::Value> =
            rows.iter().filter(|r| r["grid"] == grids[0] && team_of(r) == *team).collect();
        let Some(first) = mine.iter().min_by_key(|r| r["agents"].as_u64().unwrap_or(u64::MAX)) else { continue };
        let (n0, r0) = (first["agents"].as_f64().unwrap_or(1.0), first["dds_steps_per_s"].as_f64().unwrap_or(0.0));
        if r0 <= 0.0 {
            continue;
        }
        let pts = mine.iter().map(|r| r["agents"].as_f64().unwrap_or(n0)).map(|n| (n, (r0 * n0 / n).log10())).collect();
        references.push((format!("linear cost from {0}x{0} {team} at {n0} agents", grids[0]), pts));
    }
    let title = "Cost growth: steps per second (log10)";
    crate::plot::curves_with_references(
        &out.join("scale.png"),
        [title, "agents", "log10 steps/s"],
        (&series, 1),
        &references,
        plotters::prelude::SeriesLabelPosition::MiddleRight,
    )?;
    if json {
        println!("{report}");
    } else {
        print!("{md}");
    }
    Ok(())
}

/// One side-by-side run: `episodes` of `scenario` (run seed `seed`) in-process and as the
/// `gsg launch` graph, with patrol `policy` (`None`: the random patrol), optionally recorded
/// and with the step phases stamped.
struct DdsRun<'a> {
    scenario: &'a str,
    episodes: u64,
    seed: u64,
    policy: Option<PathBuf>,
    record: bool,
    phases: bool,
    /// A DDS Security keystore (`gsg launch --secure`).
    secure: Option<PathBuf>,
    /// How the defenders hear each other (`gsg launch --team`).
    team: TeamMode,
}

/// Plays `run`; the report as JSON (`gsg bench dds --json`).
fn measure_dds(run: DdsRun<'_>) -> Result<serde_json::Value> {
    let DdsRun { scenario, episodes, seed, policy, record, phases, secure, team } = run;
    use std::io::BufRead;
    use std::process::Command;
    use std::time::Instant;
    let l = super::common::load_scenario(scenario, None, None)?;
    let episodes = episodes.max(2);
    // In-process (one libtorch thread, as every agent node). Episode 0 is the warm-up on both sides.
    let mut env = gsg_core::Env::new(l.game.clone(), seed);
    let mut p: Box<dyn gsg_core::PatrolPolicy> = match &policy {
        Some(dir) => {
            let (mut p, _) = gsg_learn::policy::LearnedPatrol::load(dir, &l.scenario)
                .with_context(|| format!("loading patrol policy {}", dir.display()))?;
            p.per_agent = true;
            Box::new(p)
        }
        None => Box::new(gsg_core::RandomPatrol),
    };
    let mut start = Instant::now();
    let mut steps_in = 0usize;
    for ep in 0..episodes {
        let alloc = gsg_core::Allocation::uniform(&l.game, seed, ep);
        let steps = gsg_core::rollout::play_episode(&mut env, p.as_mut(), seed, ep, &alloc, |_| {})?.steps;
        if ep == 0 {
            start = Instant::now();
        } else {
            steps_in += steps;
        }
    }
    let in_secs = start.elapsed().as_secs_f64();
    // Over DDS.
    let exe = std::env::current_exe()?;
    let mut cmd = Command::new(&exe);
    cmd.args(["launch", "--scenario", scenario, "--episodes", &episodes.to_string(), "--seed", &seed.to_string()]);
    if let Some(d) = &policy {
        cmd.arg("--policy").arg(d);
    }
    if let Some(k) = &secure {
        cmd.arg("--secure").arg(k);
    }
    cmd.args(["--team", team.name()]);
    let bag_dir = std::env::temp_dir().join(format!("gsg-bench-record-{}", std::process::id()));
    if record {
        let _ = std::fs::remove_dir_all(&bag_dir);
        cmd.arg("--record").arg(&bag_dir);
    }
    let mut published: std::collections::BTreeMap<String, u64> = Default::default();
    let mut recorded: std::collections::BTreeMap<String, u64> = Default::default();
    if record {
        cmd.env("GSG_REPORT_PUBLISHED", "1");
    }
    if phases {
        cmd.env(gsg_nodes::timing::STEP_TIMING_ENV, "1");
    }
    // The graph's log is kept only when a step timed out, so a slow run explains itself.
    let log_path = std::env::temp_dir().join(format!("gsg-bench-dds-{}.log", std::process::id()));
    let log_file = std::fs::File::create(&log_path).with_context(|| format!("creating {}", log_path.display()))?;
    let mut child = cmd.stdout(std::process::Stdio::piped()).stderr(log_file).spawn()?;
    let out = child.stdout.take().context("launch stdout")?;
    let mut stamps: Vec<(Instant, usize)> = Vec::new();
    let mut missing_actions = 0u64;
    for line in std::io::BufReader::new(out).lines() {
        let line = line?;
        if let Some(j) = gsg_nodes::protocol::parse(gsg_nodes::protocol::SUMMARY, &line) {
            let v: serde_json::Value = serde_json::from_str(j)?;
            stamps.push((Instant::now(), v["steps"].as_u64().unwrap_or(0) as usize));
            missing_actions += v["missing_actions"].as_u64().unwrap_or(0);
        }
        if let Some(j) = gsg_nodes::protocol::parse(gsg_nodes::protocol::PUBLISHED, &line) {
            let m: std::collections::BTreeMap<String, u64> = serde_json::from_str(j)?;
            for (k, n) in m {
                *published.entry(k).or_insert(0) += n;
            }
        }
        if let Some(j) = gsg_nodes::protocol::parse(gsg_nodes::protocol::RECORDED, &line) {
            let v: serde_json::Value = serde_json::from_str(j)?;
            for (k, n) in v["topics"].as_object().into_iter().flatten() {
                recorded.insert(k.clone(), n.as_u64().unwrap_or(0));
            }
        }
    }
    let st = child.wait()?;
    if !st.success() || stamps.len() < 2 {
        bail!("gsg launch failed ({st}; {} summaries); its log: {}", stamps.len(), log_path.display());
    }
    let dds_secs = stamps.last().map(|s| s.0).unwrap_or_else(Instant::now).duration_since(stamps[0].0).as_secs_f64();
    let dds_steps: usize = stamps[1..].iter().map(|s| s.1).sum();
    let (rate_in, rate_dds) = (steps_in as f64 / in_secs.max(1e-9), dds_steps as f64 / dds_secs.max(1e-9));
    let policy_name = policy.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "random".into());
    let g = &l.game;
    let recording = record.then(|| {
        let topics: Vec<serde_json::Value> = published
            .keys()
            .chain(recorded.keys())
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .map(|t| {
                let (p, r) = (published.get(t).copied().unwrap_or(0), recorded.get(t).copied().unwrap_or(0));
                serde_json::json!({"topic": t, "published": p, "recorded": r, "missing": p.saturating_sub(r)})
            })
            .collect();
        let (p, r): (u64, u64) = (published.values().sum(), recorded.values().sum());
        serde_json::json!({"published": p, "recorded": r, "missing": p.saturating_sub(r), "topics": topics})
    });
    let _ = std::fs::remove_dir_all(&bag_dir);
    let step_phases = if phases {
        let log = std::fs::read_to_string(&log_path).with_context(|| format!("reading {}", log_path.display()))?;
        let agents: Vec<String> = g.agent_ids().iter().map(ToString::to_string).collect();
        Some(gsg_nodes::timing::phases(&log, &agents, 1))
    } else {
        None
    };
    let kept_log = if missing_actions > 0 {
        Some(log_path.display().to_string())
    } else {
        let _ = std::fs::remove_file(&log_path);
        None
    };
    let mut v = serde_json::json!({
        "scenario": l.origin,
        "policy": policy_name,
        "episodes": episodes,
        "graph": {"drones": g.n_drones(), "rangers": g.n_rangers(), "attackers": g.n_attackers(),
                  "processes": 3 + usize::from(team == TeamMode::Relay) + g.n_drones() + g.n_rangers() + g.n_attackers(),
                  "team": team.name()},
        "in_process": {"steps": steps_in, "seconds": in_secs, "steps_per_s": rate_in,
                       "timed": "episodes 1.., batch-1 decisions, one libtorch thread"},
        "dds": {"steps": dds_steps, "seconds": dds_secs, "steps_per_s": rate_dds,
                "timed": "episodes 1.. (between the first and last episode summary)",
                "missing_actions": missing_actions, "log": kept_log},
        "slowdown": rate_in / rate_dds.max(1e-9),
        "secured": secure.is_some(),
    });
    if let Some(r) = &recording {
        v["recording"] = r.clone();
    }
    if let Some(p) = &step_phases {
        let us: serde_json::Map<String, serde_json::Value> =
            p.us.iter().map(|(k, (m, q))| (k.clone(), serde_json::json!({"median": m, "p90": q}))).collect();
        v["phases"] = serde_json::json!({
            "steps": p.steps, "incomplete": p.incomplete, "us_from_step_start": us,
            "udp_datagrams_per_step": p.datagrams_per_step.map(|(rx, tx)| serde_json::json!({"received": rx, "sent": tx})),
            "stamps": "GSG_STEP_TIMING=1: world step/actions; agents sensor, team, decided, acted"
        });
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::agent_split;

    #[test]
    fn agents_are_split_as_the_8_5_4_park() {
        assert_eq!(agent_split(17).unwrap(), (8, 5, 4));
        assert_eq!(agent_split(5).unwrap(), (3, 1, 1));
        assert_eq!(agent_split(10).unwrap(), (5, 3, 2));
        assert_eq!(agent_split(30).unwrap(), (14, 9, 7));
        assert_eq!(agent_split(3).unwrap(), (1, 1, 1));
        assert!(agent_split(2).unwrap_err().to_string().contains("2 agents"));
    }
}
