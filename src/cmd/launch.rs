//! `gsg launch`: the whole ROS 2 graph (world, allocator, every drone, ranger and attacker), each
//! node a child process: `gsg node ...` (this binary, which links libtorch) for the nodes that run
//! a network — defenders with a patrol policy, an allocator with an allocation policy — and the
//! light `gsg-node ...` beside it for every other node (no libtorch). The graph is data
//! (`gsg_nodes::plan`), supervised by `gsg_nodes::supervisor`. By default the launcher first
//! re-executes itself inside a private network namespace (`gsg_nodes::netns`: loopback only, DDS
//! traffic never leaves the machine); `--host-network` skips that so ROS 2 tools on the host see
//! the graph.

use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args as ClapArgs;
use gsg_nodes::common::say;
use gsg_nodes::plan::{GraphOptions, PlannedNode};
use gsg_nodes::{netns, supervisor};

#[derive(ClapArgs)]
pub struct Args {
    #[command(flatten)]
    run: gsg_nodes::cli::EpisodeArgs,
    /// Patrol policy folder for the drones and rangers, or `shipped` (the scenario's shipped policy,
    /// policies/<name>[-b<beta>-k<kappa>], else the first policies/* of its grid); without one they
    /// play the uniform random patrol.
    #[arg(long)]
    policy: Option<PathBuf>,
    /// Allocation policy folder (learned or LP) for the allocator, or `shipped` (policies/alloc/<name>/copo/seed-0
    /// or .../copo, uniform when neither exists); without one it serves uniform allocations.
    #[arg(long)]
    alloc_policy: Option<PathBuf>,
    /// A planned deployment (TOML/JSON) the allocator serves for the sides it names.
    #[arg(long)]
    deployment: Option<PathBuf>,
    /// Write the world's JSON Lines trace here.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// The world's per-step action timeout (realtime lockstep).
    #[arg(long, default_value_t = 500)]
    step_timeout_ms: u64,
    /// What a late action does: `realtime` (the agent stays at the step timeout; the step is
    /// marked degraded) or `exact` (the world holds the step up to --hold-limit-s, so lost
    /// samples and short partitions leave the trace equal to in-process).
    #[arg(long, value_enum, default_value = "realtime")]
    lockstep: LockstepArg,
    /// Exact lockstep: how long the world holds a step (and a defender its team wait) for a
    /// late agent before it stays.
    #[arg(long, default_value_t = 30, value_name = "S")]
    hold_limit_s: u64,
    /// While an action is missing the world sends the step's sensors again every this many ms
    /// (the agents answer with the same decision), so a lost sample is repaired at once; 0: never.
    #[arg(long, default_value_t = gsg_nodes::collect::RESEND_MS, value_name = "MS")]
    resend_ms: u64,
    /// Every node sends each fresh per-step sample (sensor, action, team state: the topics whose
    /// gsg readers are best effort) this many times, so on a lossy link a sample is lost only if
    /// every copy is; 1: once; `auto` (the default): each node from one up to 3 as it finds
    /// samples lost, back to one on a clean link. Sets GSG_DDS_COPIES for every node; without
    /// the flag the nodes inherit the launcher's GSG_DDS_COPIES (unset: auto). docs/ros2.md,
    /// "Loss and partitions".
    #[arg(long, value_name = "N|auto")]
    copies: Option<gsg_nodes::common::Copies>,
    /// Whether every node's DDS participant joins the user-traffic multicast group: `off`, its
    /// readers are sent to by unicast only and it receives no multicast user traffic (on one host
    /// each multicast datagram reaches every node, reader or not); `on`, the RTPS behaviour. Sets
    /// GSG_DDS_USER_MULTICAST for every node; without the flag the nodes inherit the launcher's
    /// (unset: on; docs/ros2.md "Multicast").
    #[arg(long, value_name = "on|off", value_parser = parse_on_off)]
    user_multicast: Option<bool>,
    /// Where the defenders hear each other: `direct` (every defender reads every teammate's
    /// /gsg/team/state, n(n-1) deliveries a step) or `relay` (a `team_relay` node gathers them
    /// and sends one /gsg/team/states sample a step, 2n deliveries; docs/ros2.md, "The team relay").
    #[arg(long, value_enum, default_value = "direct")]
    team: gsg_nodes::agent::TeamMode,
    /// The world's startup timeout (allocator and agents discovered).
    #[arg(long, default_value_t = 60)]
    startup_timeout_s: u64,
    /// Do not start these nodes (e.g. `--without ranger_1`, to run it yourself or tele-operate it).
    #[arg(long, value_delimiter = ',', conflicts_with = "only")]
    without: Vec<String>,
    /// Start only these nodes: this host's part of a graph spread over several hosts (e.g. `--only
    /// world,allocator,clock` on one, `--only drone_0,drone_1,drone_2` on another; docs/ros2.md).
    /// Without the world the launcher runs until Ctrl-C / SIGTERM.
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Do not start the clock node (`/clock`, rosgraph_msgs/msg/Clock).
    #[arg(long)]
    no_clock: bool,
    /// Run on the host's network (visible to ROS 2 tools) instead of a private network namespace.
    #[arg(long)]
    host_network: bool,
    /// Record every /gsg topic and /clock into this new rosbag2 folder (MCAP storage).
    #[arg(long)]
    record: Option<PathBuf>,
    /// The allocator service's mapping onto DDS, as its clients' RMW expects: `enhanced` (Fast
    /// DDS, ROS 2 Jazzy's default) or `cyclone` (`rmw_cyclonedds_cpp`). World and allocator get it.
    #[arg(long, value_parser = gsg_nodes::cli::parse_service_mapping, default_value = "enhanced")]
    service_mapping: gsg_msgs::ServiceMappingName,
    /// Paced mode for live viewing and hardware in the loop: at most this many steps per
    /// wall-clock second (/clock follows). Default: as fast as the lockstep allows.
    #[arg(long, value_parser = gsg_nodes::pace::parse_rate)]
    rate: Option<f64>,
    /// The world waits at startup for this many dashboards (subscribers of /gsg/episode/summary
    /// other than the recorder) before the first episode, so a dashboard started before the
    /// graph sees every episode. Default 0: the world does not wait for viewers.
    #[arg(long, default_value_t = 0, value_name = "N")]
    wait_for_dashboards: usize,
    /// Also start the Foxglove bridge (`gsg node foxglove`) on this port of 127.0.0.1: a live view in
    /// the Foxglove or Lichtblick app (`ws://localhost:PORT`). Needs --host-network (a private
    /// namespace's port cannot be reached from this host's apps).
    #[arg(long, value_name = "PORT")]
    foxglove: Option<u16>,
    /// Run every node on the full `gsg` binary (libtorch loaded in each), none on the light
    /// `gsg-node`: the layout before the light binary, kept for comparison.
    #[arg(long)]
    full_nodes: bool,
    /// Run the graph with DDS Security on this keystore (`gsg security keystore DIR` makes it):
    /// every node authenticates with its enclave `enclaves/gsg/<node>`, discovery and data are
    /// encrypted, and each node may write and read only its own topics (docs/ros2.md, "Security").
    #[arg(long, value_name = "KEYSTORE")]
    secure: Option<PathBuf>,
    /// Print every node's command line as JSON (`{"nodes": [{"name", "cmd", "respawn"}]}`) and start
    /// nothing: the ROS 2 launch file `launch_scripts/patrol.launch.py` starts what this prints.
    #[arg(long)]
    plan: bool,
}

/// The binaries that run nodes: the full `gsg` (every node; links libtorch) and the light
/// `gsg-node` beside it (every node that runs no network), when it is there.
struct NodeBins {
    full: PathBuf,
    light: Option<PathBuf>,
}

impl NodeBins {
    fn find(exe: &std::path::Path, full_nodes: bool) -> NodeBins {
        let light = exe.with_file_name("gsg-node");
        let light = (!full_nodes && light.is_file()).then_some(light);
        if !full_nodes && light.is_none() {
            gsg_nodes::common::say(&format!(
                "launch: no light node binary beside {} (gsg-node): every node loads libtorch",
                exe.display()
            ));
        }
        NodeBins { full: exe.to_path_buf(), light }
    }

    /// The command of a planned node: on the light binary unless it runs a network.
    fn command(&self, n: &PlannedNode) -> Command {
        let mut c = match (&self.light, n.network) {
            (Some(light), false) => Command::new(light),
            _ => {
                let mut c = Command::new(&self.full);
                c.arg("node");
                c
            }
        };
        c.arg(n.kind).args(&n.args);
        c.envs(n.env.iter().map(|(k, v)| (k, v)));
        c
    }
}

/// Makes a path absolute (children and the namespace keep the same working directory, but be safe).
/// `--policy shipped`, `--alloc-policy shipped`: the scenario's shipped policies (gsg_learn::shipped).
const SHIPPED: &str = "shipped";

fn is_shipped(p: &Option<PathBuf>) -> bool {
    p.as_deref() == Some(std::path::Path::new(SHIPPED))
}

fn absolute(p: &Option<PathBuf>) -> Option<PathBuf> {
    if is_shipped(p) {
        return p.clone();
    }
    p.as_ref().map(|p| std::path::absolute(p).unwrap_or_else(|_| p.clone()))
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum LockstepArg {
    Realtime,
    Exact,
}

pub fn run(mut a: Args) -> Result<()> {
    gsg_nodes::cli::install_stop_handlers();
    a.policy = absolute(&a.policy);
    a.alloc_policy = absolute(&a.alloc_policy);
    a.deployment = absolute(&a.deployment);
    a.trace = absolute(&a.trace);
    a.record = absolute(&a.record);
    a.secure = absolute(&a.secure);
    let exe = std::env::current_exe().context("finding the gsg binary")?;
    if a.foxglove.is_some() && !a.plan && !a.host_network && !netns::inside() {
        bail!(
            "--foxglove needs --host-network: by default the graph runs in a private network namespace, whose port no app on this host can reach"
        );
    }
    if !a.plan && !a.host_network && !netns::inside() {
        return reexec_in_netns(&exe);
    }
    let l = a.run.scenario.load()?;
    let g = &l.game;
    let root = std::path::Path::new("policies");
    if is_shipped(&a.policy) {
        let p = gsg_learn::shipped::shipped_patrol(root, &l.scenario).ok_or_else(|| {
            let n = g.n();
            anyhow::anyhow!(
                "--policy shipped: no trained patrol policy for the {n}x{n} grid of {} under policies/ (a folder with \
                 manifest.json; train one: gsg train patrol --scenario {} --out policies/{})",
                a.run.scenario.scenario,
                a.run.scenario.scenario,
                gsg_learn::shipped::shipped_name(&l.scenario)
            )
        })?;
        gsg_nodes::common::say(&format!(
            "launch: patrol policy {} (shipped for {})",
            p.display(),
            a.run.scenario.scenario
        ));
        a.policy = absolute(&Some(p));
    }
    if is_shipped(&a.alloc_policy) {
        a.alloc_policy = gsg_learn::shipped::shipped_alloc(root, &l.scenario);
        match &a.alloc_policy {
            Some(p) => gsg_nodes::common::say(&format!(
                "launch: allocation policy {} (shipped for {})",
                p.display(),
                a.run.scenario.scenario
            )),
            None => gsg_nodes::common::say(&format!(
                "launch: no allocation policy shipped for {}: uniform deployments",
                a.run.scenario.scenario
            )),
        }
        a.alloc_policy = absolute(&a.alloc_policy);
    }
    if let Some(p) = &a.deployment {
        // A bad file is an error here, before any node starts.
        gsg_scenario::deployment::load(p, g)?;
    }
    if let Some(p) = &a.policy
        && !p.join(gsg_learn::policy::MANIFEST).is_file()
    {
        bail!("--policy {}: not a patrol policy folder (no {})", p.display(), gsg_learn::policy::MANIFEST);
    }
    if let Some(bag) = &a.record
        && bag.exists()
        && std::fs::read_dir(bag).map(|mut d| d.next().is_some()).unwrap_or(true)
    {
        bail!("--record {}: the bag folder exists and is not empty (choose a new one)", bag.display());
    }
    let options = GraphOptions {
        scenario: a.run.scenario.scenario.clone(),
        beta: a.run.scenario.beta,
        kappa: a.run.scenario.kappa,
        episodes: a.run.episodes,
        seed: a.run.seed,
        policy: a.policy.clone(),
        alloc_policy: a.alloc_policy.clone(),
        deployment: a.deployment.clone(),
        trace: a.trace.clone(),
        step_timeout_ms: a.step_timeout_ms,
        startup_timeout_s: a.startup_timeout_s,
        record: a.record.clone(),
        foxglove: a.foxglove,
        no_clock: a.no_clock,
        service_mapping: a.service_mapping.name().to_string(),
        rate: a.rate,
        wait_for_dashboards: a.wait_for_dashboards,
        lockstep: match a.lockstep {
            LockstepArg::Realtime => gsg_nodes::plan::Lockstep::Realtime,
            LockstepArg::Exact => gsg_nodes::plan::Lockstep::Exact { hold_s: a.hold_limit_s.max(1) },
        },
        resend_ms: a.resend_ms,
        copies: a.copies,
        user_multicast: a.user_multicast,
        secure: a.secure.clone(),
        team: a.team,
    };
    let nodes = gsg_nodes::plan::select(gsg_nodes::plan::graph(g, &options), &a.only, &a.without)
        .map_err(anyhow::Error::msg)?;
    if let Some(keystore) = &a.secure {
        // Every node's enclave complete before any starts (an error names the first missing file).
        for n in &nodes {
            let get = |k: &str| n.env.iter().find(|(name, _)| name == k).map(|(_, v)| v.clone());
            gsg_nodes::security::enclave_from_env(&n.name, get, |p| p.is_file()).with_context(|| {
                format!(
                    "--secure {}: node {} (make the keystore for this scenario: gsg security keystore {} --scenario {})",
                    keystore.display(),
                    n.name,
                    keystore.display(),
                    a.run.scenario.scenario
                )
            })?;
        }
    }
    let bins = NodeBins::find(&exe, a.full_nodes);
    if a.plan {
        // The launcher keeps SIGPIPE ignored (nodes' sockets): a reader that closes the pipe
        // early (`gsg launch --plan | head`) ends the output, not the process with a panic.
        use std::io::Write as _;
        let json = plan_json(&bins, &nodes)?;
        return match writeln!(std::io::stdout().lock(), "{json}") {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
            r => r.context("writing the plan"),
        };
    }
    let processes = nodes
        .iter()
        .map(|n| supervisor::Process { name: n.name.clone(), command: bins.command(n), respawn: n.respawn })
        .collect();
    let ended = supervisor::run(processes, Some("recorder")).context("starting the graph")?;
    if ended.world.is_none() && !nodes.iter().any(|n| n.name == "world") {
        return Ok(());
    }
    if let Some(bag) = &a.record {
        say(&format!("launch: patrol recorded in {} (gsg bag info {})", bag.display(), bag.display()));
    }
    if !ended.early.is_empty() {
        // Said again at the end: the episodes ran without these nodes (their actions missing).
        say(&format!(
            "launch: {} node(s) exited before the world finished: {}",
            ended.early.len(),
            ended.early.join(", ")
        ));
    }
    match ended.world {
        Some(st) if st.success() => {
            say("launch: world finished; all nodes stopped");
            Ok(())
        }
        Some(st) => bail!("the world node failed ({st})"),
        None => bail!("interrupted"),
    }
}

/// `--plan`: the nodes in start order, each with its full command line and whether a launcher
/// should respawn it when it fails.
fn plan_json(bins: &NodeBins, nodes: &[PlannedNode]) -> Result<String> {
    let text = |s: &std::ffi::OsStr| {
        s.to_str().map(str::to_string).with_context(|| format!("--plan: a command line word is not UTF-8: {s:?}"))
    };
    let mut out = Vec::new();
    for n in nodes {
        let cmd = bins.command(n);
        let mut words = vec![text(cmd.get_program())?];
        for a in cmd.get_args() {
            words.push(text(a)?);
        }
        let env: serde_json::Map<String, serde_json::Value> =
            n.env.iter().map(|(k, v)| (k.clone(), serde_json::Value::String(v.clone()))).collect();
        out.push(serde_json::json!({ "name": n.name, "cmd": words, "respawn": n.respawn, "env": env }));
    }
    Ok(serde_json::json!({ "nodes": out }).to_string())
}

/// Runs `gsg launch ... --host-network` again inside a fresh network namespace and waits for
/// it; Ctrl-C / SIGTERM are passed on.
fn reexec_in_netns(exe: &std::path::Path) -> Result<()> {
    // The user's own arguments, passed on as given (the working directory is the same), so no
    // option can be lost on the way in.
    let mut cmd = netns::command(exe, std::env::args_os().skip(1).chain(["--host-network".into()]));
    supervisor::set_pdeathsig(&mut cmd);
    let mut child =
        cmd.spawn().context("starting `unshare` for a private network namespace (or pass --host-network)")?;
    let mut forwarded = false;
    let st = loop {
        if let Some(st) = child.try_wait()? {
            break st;
        }
        if !forwarded && gsg_nodes::common::STOP.load(Ordering::Relaxed) {
            forwarded = true;
            // SAFETY: plain syscall to our own child (exec'd into the inner launcher).
            unsafe {
                libc::kill(child.id() as i32, libc::SIGTERM);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    if st.success() { Ok(()) } else { bail!("the launcher in the network namespace failed ({st})") }
}

/// `on` or `off` (`--user-multicast`).
fn parse_on_off(v: &str) -> Result<bool, String> {
    gsg_nodes::common::dds_user_multicast(Some(v)).map_err(|e| e.to_string())
}
