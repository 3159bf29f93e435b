//! `gsg launch`: the whole ROS 2 graph (world, allocator, every drone, ranger and attacker), each
//! node a child process: `gsg node ...` (this binary, which links libtorch) for the nodes that run
//! a network — defenders with a patrol policy, an allocator with an allocation policy — and the
//! light `gsg-node ...` beside it for every other node (no libtorch: about 15 MB instead of
//! 400 MB resident). By default the launcher first re-executes itself inside a private network namespace
//! (loopback only: DDS traffic never leaves the machine); `--host-network` skips that so ROS 2
//! tools on the host see the graph.
//!
//! The children share one process group, which the launcher kills at the end, on Ctrl-C and on
//! SIGTERM; each child also gets `PR_SET_PDEATHSIG` (SIGTERM), so none outlives the launcher.

use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args as ClapArgs;

/// Set in the environment of the re-executed launcher (inside the namespace).
const IN_NETNS: &str = "GSG_LAUNCH_IN_NETNS";

#[derive(ClapArgs)]
pub struct Args {
    /// A preset (`ss-15`, `mr-10`, ...) or a scenario TOML file.
    #[arg(long, default_value = "ss-15")]
    scenario: String,
    #[arg(long, default_value_t = 10)]
    episodes: u64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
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
    /// The world's per-step action timeout.
    #[arg(long, default_value_t = 500)]
    step_timeout_ms: u64,
    /// The world's startup timeout (allocator and agents discovered).
    #[arg(long, default_value_t = 60)]
    startup_timeout_s: u64,
    /// Override the scenario's detection uncertainty (every node gets the same).
    #[arg(long)]
    beta: Option<f64>,
    /// Override the scenario's signal-observation uncertainty (every node gets the same).
    #[arg(long)]
    kappa: Option<f64>,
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
    #[arg(long, value_parser = super::node::parse_service_mapping, default_value = "enhanced")]
    service_mapping: gsg_msgs::ServiceMappingName,
    /// Paced mode for live viewing and hardware in the loop: at most this many steps per
    /// wall-clock second (/clock follows). Default: as fast as the lockstep allows.
    #[arg(long, value_parser = gsg_nodes::pace::parse_rate)]
    rate: Option<f64>,
    /// Also start the Foxglove bridge (`gsg node foxglove`) on this port of 127.0.0.1: a live view in
    /// the Foxglove or Lichtblick app (`ws://localhost:PORT`). Needs --host-network (a private
    /// namespace's port cannot be reached from this host's apps).
    #[arg(long, value_name = "PORT")]
    foxglove: Option<u16>,
    /// Run every node on the full `gsg` binary (libtorch loaded in each), none on the light
    /// `gsg-node`: the layout before the light binary, kept for comparison.
    #[arg(long)]
    full_nodes: bool,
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

    /// The command of node `kind` (`world`, `agent`, ...): on the light binary unless it runs a
    /// `network`.
    fn node(&self, kind: &str, network: bool) -> Command {
        match (&self.light, network) {
            (Some(light), false) => {
                let mut c = Command::new(light);
                c.arg(kind);
                c
            }
            _ => {
                let mut c = Command::new(&self.full);
                c.args(["node", kind]);
                c
            }
        }
    }
}

fn set_pdeathsig(cmd: &mut Command) {
    // SAFETY: prctl is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong, 0, 0, 0);
            Ok(())
        });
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

pub fn run(mut a: Args) -> Result<()> {
    super::node::install_stop_handlers();
    a.policy = absolute(&a.policy);
    a.alloc_policy = absolute(&a.alloc_policy);
    a.deployment = absolute(&a.deployment);
    a.trace = absolute(&a.trace);
    a.record = absolute(&a.record);
    let exe = std::env::current_exe().context("finding the gsg binary")?;
    if a.foxglove.is_some() && !a.plan && !a.host_network && std::env::var(IN_NETNS).as_deref() != Ok("1") {
        bail!(
            "--foxglove needs --host-network: by default the graph runs in a private network namespace, whose port no app on this host can reach"
        );
    }
    if !a.plan && !a.host_network && std::env::var(IN_NETNS).as_deref() != Ok("1") {
        return reexec_in_netns(&exe);
    }
    let l = super::load_scenario(&a.scenario, a.beta, a.kappa)?;
    let g = &l.game;
    let root = std::path::Path::new("policies");
    if is_shipped(&a.policy) {
        let p = gsg_learn::shipped::shipped_patrol(root, &l.scenario).ok_or_else(|| {
            let n = g.n();
            anyhow::anyhow!(
                "--policy shipped: no trained patrol policy for the {n}x{n} grid of {} under policies/ (a folder with \
                 manifest.json; train one: gsg train patrol --scenario {} --out policies/{})",
                a.scenario,
                a.scenario,
                gsg_learn::shipped::shipped_name(&l.scenario)
            )
        })?;
        gsg_nodes::common::say(&format!("launch: patrol policy {} (shipped for {})", p.display(), a.scenario));
        a.policy = absolute(&Some(p));
    }
    if is_shipped(&a.alloc_policy) {
        a.alloc_policy = gsg_learn::shipped::shipped_alloc(root, &l.scenario);
        match &a.alloc_policy {
            Some(p) => gsg_nodes::common::say(&format!(
                "launch: allocation policy {} (shipped for {})",
                p.display(),
                a.scenario
            )),
            None => gsg_nodes::common::say(&format!(
                "launch: no allocation policy shipped for {}: uniform deployments",
                a.scenario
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
    let bins = NodeBins::find(&exe, a.full_nodes);
    let common = |cmd: &mut Command| {
        cmd.args(["--scenario", &a.scenario]);
        if let Some(b) = a.beta {
            cmd.args(["--beta", &b.to_string()]);
        }
        if let Some(k) = a.kappa {
            cmd.args(["--kappa", &k.to_string()]);
        }
    };
    // (name, command) for every node; the recorder first, so it hears everything.
    let mut specs: Vec<(String, Command)> = Vec::new();
    if let Some(bag) = &a.record {
        if bag.exists() && std::fs::read_dir(bag).map(|mut d| d.next().is_some()).unwrap_or(true) {
            bail!("--record {}: the bag folder exists and is not empty (choose a new one)", bag.display());
        }
        let mut rec = bins.node("recorder", false);
        rec.args(["--scenario", &a.scenario, "--episodes", &a.episodes.to_string()]);
        rec.arg("--out").arg(bag);
        specs.push(("recorder".into(), rec));
    }
    if let Some(port) = a.foxglove {
        let mut fox = bins.node("foxglove", false);
        fox.args(["--scenario", &a.scenario, "--port", &port.to_string()]);
        specs.push(("foxglove".into(), fox));
    }
    let mut alloc = bins.node("allocator", a.alloc_policy.is_some());
    common(&mut alloc);
    if let Some(p) = &a.alloc_policy {
        alloc.arg("--alloc-policy").arg(p);
    }
    if let Some(p) = &a.deployment {
        alloc.arg("--deployment").arg(p);
    }
    let mapping = a.service_mapping.name();
    alloc.args(["--service-mapping", mapping]);
    specs.push(("allocator".into(), alloc));
    if !a.no_clock {
        let clock = bins.node("clock", false);
        specs.push(("clock".into(), clock));
    }
    let team_timeout = (a.step_timeout_ms * 3 / 5).max(1);
    for (role, n) in [("drone", g.n_drones()), ("ranger", g.n_rangers()), ("attacker", g.n_attackers())] {
        for i in 0..n {
            let mut c = bins.node("agent", role != "attacker" && a.policy.is_some());
            c.args(["--role", role, "--id", &i.to_string()]);
            common(&mut c);
            if role != "attacker" {
                c.args(["--team-timeout-ms", &team_timeout.to_string()]);
                match &a.policy {
                    Some(p) => {
                        c.arg("--policy").arg(p);
                    }
                    None => {
                        c.arg("--random-patrol");
                    }
                }
            }
            specs.push((format!("{role}_{i}"), c));
        }
    }
    let mut world = bins.node("world", false);
    world.args(["--episodes", &a.episodes.to_string(), "--seed", &a.seed.to_string()]);
    world.args(["--step-timeout-ms", &a.step_timeout_ms.to_string()]);
    world.args(["--startup-timeout-s", &a.startup_timeout_s.to_string()]);
    world.args(["--service-mapping", mapping]);
    common(&mut world);
    if let Some(t) = &a.trace {
        world.arg("--trace").arg(t);
    }
    if a.record.is_some() && !a.without.iter().any(|w| w == "recorder") {
        world.arg("--wait-for-recorder");
    }
    if let Some(hz) = a.rate {
        world.args(["--rate", &hz.to_string()]);
    }
    specs.push(("world".into(), world));
    for (flag, names) in [("--without", &a.without), ("--only", &a.only)] {
        for w in names {
            if !specs.iter().any(|(n, _)| n == w) {
                bail!(
                    "{flag} {w}: no such node (nodes: {})",
                    specs.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>().join(", ")
                );
            }
        }
    }
    specs.retain(|(n, _)| !a.without.contains(n) && (a.only.is_empty() || a.only.contains(n)));
    if a.plan {
        println!("{}", plan_json(&specs)?);
        return Ok(());
    }

    let mut pgid: i32 = 0;
    let mut children: Vec<(String, Child)> = Vec::new();
    let mut world_idx = None;
    let mut recorder_idx = None;
    let mut recipes: Vec<Recipe> = Vec::new();
    for (name, mut cmd) in specs {
        recipes.push(Recipe::of(&cmd));
        cmd.process_group(pgid);
        set_pdeathsig(&mut cmd);
        let child = match cmd.spawn() {
            Ok(c) => c,
            Err(e) => {
                shutdown(pgid, &mut children);
                return Err(anyhow::Error::from(e).context(format!("starting node {name}")));
            }
        };
        if pgid == 0 {
            pgid = child.id() as i32;
        }
        if name == "world" {
            world_idx = Some(children.len());
        }
        if name == "recorder" {
            recorder_idx = Some(children.len());
        }
        children.push((name, child));
    }
    gsg_nodes::common::say(&format!(
        "launch: started {} nodes in process group {pgid}: {}",
        children.len(),
        children.iter().map(|(n, c)| format!("{n}[{}]", c.id())).collect::<Vec<_>>().join(" ")
    ));
    let Some(wi) = world_idx else {
        gsg_nodes::common::say("launch: no world node (--without world); waiting for Ctrl-C");
        while !gsg_nodes::common::STOP.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(50));
        }
        shutdown(pgid, &mut children);
        return Ok(());
    };
    let mut exited = vec![false; children.len()];
    let mut early: Vec<String> = Vec::new();
    let mut respawns = vec![0u32; children.len()];
    let status: Option<ExitStatus> = loop {
        if gsg_nodes::common::STOP.load(Ordering::Relaxed) {
            gsg_nodes::common::say("launch: interrupted; stopping every node");
            break None;
        }
        for (k, (name, child)) in children.iter_mut().enumerate() {
            if exited[k] {
                continue;
            }
            if let Ok(Some(st)) = child.try_wait() {
                exited[k] = true;
                if k == wi {
                    continue;
                }
                gsg_nodes::common::say(&format!("launch: node {name} exited early ({st})"));
                early.push(format!("{name} ({st})"));
                // A failed node comes back (ROS 2 launch's `respawn`), a few times at most; one
                // stopped on purpose (SIGINT/SIGTERM: exit status 0) and the recorder (its bag
                // is already open) stay down.
                if !st.success() && respawnable(name) && respawns[k] < MAX_RESPAWNS {
                    respawns[k] += 1;
                    match recipes[k].spawn(pgid) {
                        Ok(c) => {
                            gsg_nodes::common::say(&format!(
                                "launch: respawned {name} [{}] ({} of {MAX_RESPAWNS})",
                                c.id(),
                                respawns[k]
                            ));
                            *child = c;
                            exited[k] = false;
                        }
                        Err(e) => gsg_nodes::common::say(&format!("launch: respawning {name} failed: {e}")),
                    }
                }
            }
        }
        if exited[wi] {
            break children[wi].1.wait().ok();
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    // The recorder ends by itself after the last episode's summary (then writes the bag's
    // summary and metadata.yaml); give it that time before stopping the group.
    if let (Some(ri), Some(_)) = (recorder_idx, status) {
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline && matches!(children[ri].1.try_wait(), Ok(None)) {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    shutdown(pgid, &mut children);
    if let Some(bag) = &a.record {
        gsg_nodes::common::say(&format!(
            "launch: patrol recorded in {} (gsg bag info {})",
            bag.display(),
            bag.display()
        ));
    }
    if !early.is_empty() {
        // Said again at the end: the episodes ran without these nodes (their actions missing).
        gsg_nodes::common::say(&format!(
            "launch: {} node(s) exited before the world finished: {}",
            early.len(),
            early.join(", ")
        ));
    }
    match status {
        Some(st) if st.success() => {
            gsg_nodes::common::say("launch: world finished; all nodes stopped");
            Ok(())
        }
        Some(st) => bail!("the world node failed ({st})"),
        None => bail!("interrupted"),
    }
}

/// How often `gsg launch` restarts a node that failed.
const MAX_RESPAWNS: u32 = 3;

/// What it takes to start a node again: its command line, environment and folder.
/// Whether a launcher restarts this node when it fails: every node but the world (its exit ends
/// the run) and the recorder (its bag is already open).
fn respawnable(name: &str) -> bool {
    name != "world" && name != "recorder"
}

/// `--plan`: the nodes in start order, each with its full command line and whether a launcher
/// should respawn it when it fails ([`respawnable`]).
fn plan_json(specs: &[(String, Command)]) -> Result<String> {
    let text = |s: &std::ffi::OsStr| {
        s.to_str().map(str::to_string).with_context(|| format!("--plan: a command line word is not UTF-8: {s:?}"))
    };
    let mut nodes = Vec::new();
    for (name, cmd) in specs {
        let mut words = vec![text(cmd.get_program())?];
        for a in cmd.get_args() {
            words.push(text(a)?);
        }
        if cmd.get_envs().next().is_some() || cmd.get_current_dir().is_some() {
            bail!("--plan: node {name} needs an environment or a working directory the plan cannot carry");
        }
        nodes.push(serde_json::json!({
            "name": name,
            "cmd": words,
            "respawn": respawnable(name),
        }));
    }
    Ok(serde_json::json!({ "nodes": nodes }).to_string())
}

struct Recipe {
    program: std::ffi::OsString,
    args: Vec<std::ffi::OsString>,
    envs: Vec<(std::ffi::OsString, Option<std::ffi::OsString>)>,
    dir: Option<PathBuf>,
}

impl Recipe {
    fn of(cmd: &Command) -> Recipe {
        Recipe {
            program: cmd.get_program().to_owned(),
            args: cmd.get_args().map(|a| a.to_owned()).collect(),
            envs: cmd.get_envs().map(|(k, v)| (k.to_owned(), v.map(|v| v.to_owned()))).collect(),
            dir: cmd.get_current_dir().map(|d| d.to_path_buf()),
        }
    }

    fn spawn(&self, pgid: i32) -> std::io::Result<Child> {
        let mut cmd = Command::new(&self.program);
        cmd.args(&self.args);
        for (k, v) in &self.envs {
            match v {
                Some(v) => cmd.env(k, v),
                None => cmd.env_remove(k),
            };
        }
        if let Some(d) = &self.dir {
            cmd.current_dir(d);
        }
        cmd.process_group(pgid);
        set_pdeathsig(&mut cmd);
        cmd.spawn()
    }
}

/// SIGTERM to the whole group, then SIGKILL to whatever is left after 3 s; reaps every child.
fn shutdown(pgid: i32, children: &mut [(String, Child)]) {
    if pgid > 0 {
        // SAFETY: plain syscall.
        unsafe {
            libc::killpg(pgid, libc::SIGTERM);
        }
    }
    let deadline = Instant::now() + Duration::from_secs(3);
    loop {
        let mut alive = 0;
        for (_, c) in children.iter_mut() {
            if matches!(c.try_wait(), Ok(None)) {
                alive += 1;
            }
        }
        if alive == 0 {
            break;
        }
        if Instant::now() >= deadline {
            if pgid > 0 {
                // SAFETY: plain syscall.
                unsafe {
                    libc::killpg(pgid, libc::SIGKILL);
                }
            }
            for (_, c) in children.iter_mut() {
                let _ = c.wait();
            }
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Runs `gsg launch ... --host-network` again inside a fresh network namespace with only a
/// loopback (multicast on, for DDS discovery), and waits for it; Ctrl-C / SIGTERM are passed on.
fn reexec_in_netns(exe: &std::path::Path) -> Result<()> {
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    let mut cmd = Command::new("unshare");
    cmd.arg(if root { "-n" } else { "-rn" });
    cmd.args([
        "sh",
        "-c",
        "ip link set lo up && ip link set lo multicast on && { ip route add 224.0.0.0/4 dev lo 2>/dev/null || true; } && exec \"$0\" \"$@\"",
    ]);
    // The user's own arguments, passed on as given (the working directory is the same), so no
    // option can be lost on the way in.
    cmd.arg(exe).args(std::env::args_os().skip(1)).arg("--host-network").env(IN_NETNS, "1");
    set_pdeathsig(&mut cmd);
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

/// `gsg bench dds`: the same episodes in-process and over the DDS graph; steps per second of each.
/// The graph's rate is timed between the first and the last episode summary the world prints,
/// so startup (discovery) and episode 0 are left out; the in-process rate (episodes 1.. too)
/// decides agent by agent (batch 1) on one libtorch thread, as the agents do.
pub fn bench_dds(
    scenario: &str,
    episodes: u64,
    seed: u64,
    policy: Option<PathBuf>,
    record: bool,
    phases: bool,
    json: bool,
) -> Result<()> {
    use std::io::BufRead;
    let l = super::load_scenario(scenario, None, None)?;
    let policy = policy.or_else(|| gsg_learn::shipped::shipped_patrol(std::path::Path::new("policies"), &l.scenario));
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
                  "processes": 3 + g.n_drones() + g.n_rangers() + g.n_attackers()},
        "in_process": {"steps": steps_in, "seconds": in_secs, "steps_per_s": rate_in,
                       "timed": "episodes 1.., batch-1 decisions, one libtorch thread"},
        "dds": {"steps": dds_steps, "seconds": dds_secs, "steps_per_s": rate_dds,
                "timed": "episodes 1.. (between the first and last episode summary)",
                "missing_actions": missing_actions, "log": kept_log},
        "slowdown": rate_in / rate_dds.max(1e-9),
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
    if json {
        println!("{v}");
    } else {
        println!(
            "{} · policy {policy_name} · in-process {rate_in:.0} steps/s · DDS graph {rate_dds:.1} steps/s ({:.0}x slower)",
            l.origin,
            rate_in / rate_dds.max(1e-9)
        );
        if let Some(p) = &step_phases {
            println!("where a step's time goes ({} steps; µs from the world's step start):", p.steps);
            println!("  {:<13} {:>8} {:>8}", "phase", "median", "p90");
            for k in gsg_nodes::timing::PHASES {
                if let Some((m, q)) = p.us.get(k) {
                    println!("  {k:<13} {m:>8.0} {q:>8.0}");
                }
            }
            if let Some((rx, tx)) = p.datagrams_per_step {
                println!("UDP datagrams per step in the graph's namespace: {tx:.1} sent, {rx:.1} received");
            }
        }
        if let Some(log) = &kept_log {
            println!(
                "warning: {missing_actions} actions timed out (each costs a step timeout): the rate is not the \
                 protocol's; the graph's log is {log}"
            );
        }
        if let Some(r) = &recording {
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
    }
    Ok(())
}
