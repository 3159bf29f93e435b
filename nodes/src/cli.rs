//! The node command line, shared by `gsg node ...` and the light `gsg-node ...` binary: one ROS 2
//! node of the runtime per process (docs/ros2.md). What needs libtorch — a defender's patrol
//! network — comes through [`Networks`], which only the `gsg` binary supplies; `gsg-node` runs
//! every other node without loading libtorch, the allocator with a learned or LP allocation
//! policy included (`gsg_scenario::alloc_policy`).

use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args as ClapArgs, Subcommand, ValueEnum};
use gsg_core::{AgentId, DeploymentPolicy, Deployments, Game, SideSource};

use crate::agent::PatrolNet;

/// The pieces of a node that run a network (libtorch), loaded by the binary that links it.
pub trait Networks {
    /// A patrol policy folder for `game`'s scenario (notes on differences are logged).
    fn patrol(&self, dir: &Path, game: &Game) -> Result<Box<dyn PatrolNet>>;
}

/// Where the light binary says a network needs the full one.
fn needs_full(what: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "{what} runs a network: this is the light node binary `gsg-node`, which does not load libtorch; run `gsg node ...` instead (the same arguments)"
    )
}

/// A command's result as its exit status: an error is printed with its causes, one per line.
pub fn exit_code(result: Result<()>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            for cause in e.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            std::process::ExitCode::FAILURE
        }
    }
}

/// The scenario options of every node and of `gsg launch`/`gsg simulate`, declared once.
#[derive(ClapArgs, Clone, Debug)]
pub struct ScenarioArgs {
    /// A preset (`ss-15`, `mr-10`, ...) or a scenario TOML file.
    #[arg(long, default_value = "ss-15")]
    pub scenario: String,
    /// Override the scenario's detection uncertainty (beta; every node of a graph gets the same).
    #[arg(long)]
    pub beta: Option<f64>,
    /// Override the scenario's signal-observation uncertainty (kappa; every node of a graph gets the same).
    #[arg(long)]
    pub kappa: Option<f64>,
}

impl ScenarioArgs {
    pub fn load(&self) -> Result<gsg_scenario::Loaded> {
        load_scenario(&self.scenario, self.beta, self.kappa)
    }
}

/// What every command that plays episodes takes: the scenario, how many episodes and the run
/// seed (the world node, `gsg launch`, `gsg simulate`; the same seed gives the same episodes).
#[derive(ClapArgs, Clone, Debug)]
pub struct EpisodeArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[arg(long, default_value_t = 10)]
    pub episodes: u64,
    /// Run seed: the same seed gives the same episodes, in-process and over DDS.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Loads a scenario (preset or file) with optional beta/kappa overrides.
pub fn load_scenario(arg: &str, beta: Option<f64>, kappa: Option<f64>) -> Result<gsg_scenario::Loaded> {
    let mut src = gsg_scenario::read(arg).with_context(|| format!("loading scenario {arg:?}"))?;
    if let Some(b) = beta {
        src.scenario.patrol.beta = b;
    }
    if let Some(k) = kappa {
        src.scenario.patrol.kappa = k;
    }
    gsg_scenario::build(src).with_context(|| format!("loading scenario {arg:?}"))
}

/// Where each side's deployments come from: a planned deployment file's sides, else the
/// allocation policy, else uniform.
pub fn deployments(
    game: &Arc<Game>,
    policy: Option<Rc<dyn DeploymentPolicy>>,
    plan: Option<&Path>,
) -> Result<Deployments> {
    let mut d = Deployments::uniform(game);
    if let Some(p) = policy {
        d.defender = SideSource::Policy(p.clone());
        d.attacker = SideSource::Policy(p);
    }
    if let Some(path) = plan {
        let plan = gsg_scenario::deployment::load(path, game)?;
        if let Some(c) = plan.defender {
            d.defender = SideSource::Fixed(c);
        }
        if let Some(c) = plan.attacker {
            d.attacker = SideSource::Fixed(c);
        }
    }
    Ok(d)
}

#[derive(ClapArgs)]
pub struct Args {
    #[command(subcommand)]
    node: Node,
}

impl Args {
    /// Whether this node runs a network (a defender with `--policy`): only the `gsg` binary can
    /// run it.
    pub fn needs_networks(&self) -> bool {
        match &self.node {
            Node::Agent(g) => g.policy.is_some(),
            _ => false,
        }
    }
}

#[derive(Subcommand)]
enum Node {
    /// The world node `/gsg/world`: owns the game, runs the lockstep protocol, writes traces.
    World(WorldArgs),
    /// An agent node `/gsg/<role>_<id>`: a drone or ranger (patrol policy) or an attacker (heuristic).
    Agent(AgentArgs),
    /// The allocator node `/gsg/allocator`: serves `/gsg/allocator/get_deployment`.
    Allocator(AllocatorArgs),
    /// The clock node `/gsg/clock`: `/clock` (rosgraph_msgs/msg/Clock, sim time) from the world's states.
    Clock,
    /// The team relay `/gsg/team_relay` (`gsg launch --team relay`): the defenders' team/state in,
    /// one team/states sample per step out.
    TeamRelay(TeamRelayArgs),
    /// The recorder node `/gsg/recorder`: every `/gsg` topic and `/clock` into a rosbag2 bag (MCAP).
    Recorder(RecorderArgs),
    /// The Foxglove bridge `/gsg/foxglove`: every recorded topic live on a Foxglove websocket server
    /// (`ws://HOST:PORT`; open it in the Foxglove or Lichtblick app, docs/recording.md).
    Foxglove(FoxgloveArgs),
    /// A misbehaving peer (tests): one bad action per world step on `/gsg/<target>/action`.
    #[command(hide = true)]
    Inject(InjectArgs),
    /// A misbehaving peer (tests): one malformed sample per world step on a topic, under its type.
    #[command(hide = true)]
    Garble(GarbleArgs),
    /// An eavesdropper (tests): subscribes to topics for a while, prints what it heard (JSON lines).
    #[command(hide = true)]
    Listen(ListenArgs),
}

#[derive(ClapArgs)]
pub struct ListenArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The node's name (`/gsg/<name>`; with DDS Security, the enclave it uses by default).
    #[arg(long, default_value = "listener")]
    name: String,
    /// A topic to listen to (absolute; repeatable); default: every topic the graph records.
    #[arg(long)]
    topic: Vec<String>,
    /// How long to listen.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
}

#[derive(ClapArgs)]
pub struct GarbleArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The topic (absolute, e.g. `/gsg/team/state`): one the graph of the scenario records.
    #[arg(long)]
    topic: String,
    #[arg(long, default_value_t = 6)]
    count: u32,
    #[arg(long, default_value_t = 60)]
    timeout_s: u64,
}

/// `--service-mapping enhanced|cyclone`: how the allocator service maps onto DDS topics, as its
/// clients' RMW expects (see `gsg_msgs::ServiceMappingName`).
pub fn parse_service_mapping(s: &str) -> Result<gsg_msgs::ServiceMappingName, String> {
    gsg_msgs::ServiceMappingName::parse(s).ok_or_else(|| {
        let names: Vec<&str> = gsg_msgs::ServiceMappingName::ALL.iter().map(|m| m.name()).collect();
        format!("unknown service mapping {s:?} (one of: {})", names.join(", "))
    })
}

#[derive(Clone, Copy, ValueEnum)]
enum FaultArg {
    UnknownAgent,
    PastStep,
    BadIndex,
}

#[derive(ClapArgs)]
pub struct InjectArgs {
    /// The agent whose action topic gets the bad messages.
    #[arg(long, default_value = "drone_0")]
    target: String,
    /// The injector's node name (a secured test poses as the node whose enclave it has).
    #[arg(long, default_value = "injector")]
    name: String,
    /// Read no world state: once a reader of the target's action topic is matched, send one bad
    /// action every 50 ms (none if no reader is matched within --timeout-s).
    #[arg(long)]
    blind: bool,
    #[arg(long, value_enum)]
    fault: FaultArg,
    #[arg(long, default_value_t = 3)]
    count: u32,
    #[arg(long, default_value_t = 60)]
    timeout_s: u64,
}

#[derive(ClapArgs)]
pub struct WorldArgs {
    #[command(flatten)]
    run: EpisodeArgs,
    /// How long the world waits for the actions of one step; a late agent stays, no comm.
    #[arg(long, default_value_t = 500)]
    step_timeout_ms: u64,
    /// How long the world waits at startup for the allocator and the agents.
    #[arg(long, default_value_t = 60)]
    startup_timeout_s: u64,
    /// Write the JSON Lines trace (the same as `gsg simulate --trace`) here.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Also wait at startup for a recorder (a subscriber of /gsg/episode/summary).
    #[arg(long)]
    wait_for_recorder: bool,
    /// Also wait at startup for this many more subscribers of /gsg/episode/summary (dashboards
    /// started before the graph, so they see its first episode).
    #[arg(long, default_value_t = 0)]
    wait_for_dashboards: usize,
    /// While an action is missing, send the step's sensors again every this many ms (to the
    /// agents whose action is missing, and every defender while a defender's is), so a lost
    /// sample is repaired at once; 0: never.
    #[arg(long, default_value_t = crate::collect::RESEND_MS)]
    resend_ms: u64,
    /// The allocator service's mapping onto DDS, the same as the allocator's: enhanced (Fast DDS) or cyclone.
    #[arg(long, value_parser = parse_service_mapping, default_value = "enhanced")]
    service_mapping: gsg_msgs::ServiceMappingName,
    /// Paced mode: at most this many steps per wall-clock second (default: as fast as the lockstep allows).
    #[arg(long, value_parser = crate::pace::parse_rate)]
    rate: Option<f64>,
}

#[derive(ClapArgs)]
pub struct RecorderArgs {
    /// The scenario (for the agents' topic names: one sensor and action topic per agent).
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The bag folder to create (it must not exist, or be empty).
    #[arg(long)]
    out: PathBuf,
    /// Stop by itself after this many episode summaries (else at SIGINT/SIGTERM).
    #[arg(long)]
    episodes: Option<u64>,
}

#[derive(ClapArgs)]
pub struct FoxgloveArgs {
    /// The scenario (for the agents' topic names: one sensor and action topic per agent).
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The address to listen on (`0.0.0.0`: every interface).
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// The port (0: a free one, printed).
    #[arg(long, default_value_t = 8765)]
    port: u16,
}

#[derive(Clone, Copy, ValueEnum)]
enum RoleArg {
    Drone,
    Ranger,
    Attacker,
}

#[derive(ClapArgs)]
pub struct AgentArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[arg(long, value_enum)]
    role: RoleArg,
    /// The agent's number: `--role drone --id 1` is `drone_1`.
    #[arg(long)]
    id: usize,
    /// Patrol policy folder (drones and rangers; `gsg train patrol --out`).
    #[arg(long)]
    policy: Option<PathBuf>,
    /// Drones and rangers without a policy: play the uniform random patrol instead.
    #[arg(long)]
    random_patrol: bool,
    /// How long a defender waits for its teammates' team states of a step.
    #[arg(long, default_value_t = 300)]
    team_timeout_ms: u64,
    /// Where a defender hears its teammates: `direct` (each other's /gsg/team/state) or `relay`
    /// (the team relay's /gsg/team/states; docs/ros2.md, "The team relay").
    #[arg(long, value_enum, default_value = "direct")]
    team: crate::agent::TeamMode,
}

#[derive(ClapArgs)]
pub struct TeamRelayArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The defenders' team timeout: the relay sends a step with the states heard so far after
    /// 0.8 of it.
    #[arg(long, default_value_t = 300)]
    team_timeout_ms: u64,
}

#[derive(ClapArgs)]
pub struct AllocatorArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// An allocation policy folder (learned or LP); without one: `Allocation::uniform(game, seed, episode)`.
    #[arg(long)]
    alloc_policy: Option<PathBuf>,
    /// A planned deployment (TOML/JSON): fixed cells for the sides it names (docs/allocation.md).
    #[arg(long)]
    deployment: Option<PathBuf>,
    /// How the service maps onto DDS, as the clients' RMW expects: enhanced (Fast DDS) or cyclone (Cyclone DDS).
    #[arg(long, value_parser = parse_service_mapping, default_value = "enhanced")]
    service_mapping: gsg_msgs::ServiceMappingName,
}

use gsg_msgs::ros2_client::ParameterValue as PV;

/// A path option as a string parameter ("" when not given).
fn path_param(p: &Option<PathBuf>) -> String {
    p.as_ref().map(|p| p.display().to_string()).unwrap_or_default()
}

extern "C" fn on_signal(_: libc::c_int) {
    crate::common::STOP.store(true, Ordering::Relaxed);
}

/// SIGINT and SIGTERM end the node's loop (it then drops its DDS entities and exits).
pub fn install_stop_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

/// A panic on any thread of a node ends the process (exit status 101) after the usual message.
/// A node whose RustDDS event-loop or discovery thread died would otherwise live on deaf and
/// mute: never discovered, never acting, holding the graph up. Dead, it is reported by the
/// launcher, respawned (`gsg launch`), and waited for only briefly by the world.
pub fn exit_on_any_panic() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        default(info);
        let thread = std::thread::current();
        eprintln!("a panic on thread {:?} ends this node", thread.name().unwrap_or("unnamed"));
        std::process::exit(101);
    }));
}

/// Runs the node; `networks` is `None` in the light binary.
pub fn run(a: Args, networks: Option<&dyn Networks>) -> Result<()> {
    install_stop_handlers();
    exit_on_any_panic();
    match a.node {
        Node::World(w) => {
            let l = w.run.scenario.load()?;
            let mut params = crate::common::scenario_params(&w.run.scenario.scenario, &l.game);
            params.extend([
                ("seed".to_string(), PV::Integer(w.run.seed as i64)),
                ("episodes".to_string(), PV::Integer(w.run.episodes as i64)),
                ("step_timeout_ms".to_string(), PV::Integer(w.step_timeout_ms as i64)),
                ("startup_timeout_s".to_string(), PV::Integer(w.startup_timeout_s as i64)),
                ("trace".to_string(), PV::String(path_param(&w.trace))),
                ("wait_for_recorder".to_string(), PV::Boolean(w.wait_for_recorder)),
                ("wait_for_dashboards".to_string(), PV::Integer(w.wait_for_dashboards as i64)),
                ("resend_ms".to_string(), PV::Integer(w.resend_ms as i64)),
                ("service_mapping".to_string(), PV::String(w.service_mapping.name().to_string())),
                ("rate_hz".to_string(), PV::Double(w.rate.unwrap_or(0.0))),
            ]);
            crate::world::run(crate::world::WorldConfig {
                params,
                game: l.game,
                episodes: w.run.episodes,
                seed: w.run.seed,
                step_timeout: Duration::from_millis(w.step_timeout_ms),
                startup_timeout: Duration::from_secs(w.startup_timeout_s),
                trace: w.trace,
                wait_for_recorder: w.wait_for_recorder,
                wait_for_dashboards: w.wait_for_dashboards,
                resend_after: (w.resend_ms > 0).then(|| Duration::from_millis(w.resend_ms)),
                service_mapping: w.service_mapping,
                rate: w.rate,
            })?;
            crate::common::print_published();
            Ok(())
        }
        Node::Recorder(r) => {
            let l = r.scenario.load()?;
            crate::recorder::run(crate::recorder::RecorderConfig { game: l.game, out: r.out, episodes: r.episodes })
        }
        Node::Foxglove(f) => {
            let l = f.scenario.load()?;
            crate::foxglove::run(crate::foxglove::FoxgloveConfig { game: l.game, host: f.host, port: f.port })
        }
        Node::Agent(g) => {
            let l = g.scenario.load()?;
            let id = match g.role {
                RoleArg::Drone => AgentId::drone(g.id),
                RoleArg::Ranger => AgentId::ranger(g.id),
                RoleArg::Attacker => AgentId::attacker(g.id),
            };
            if !matches!(g.role, RoleArg::Attacker) && g.policy.is_none() && !g.random_patrol {
                bail!("{id} needs a patrol policy: --policy DIR (a `gsg train patrol` folder), or --random-patrol");
            }
            let mut params = crate::common::scenario_params(&g.scenario.scenario, &l.game);
            params.extend([
                ("role".to_string(), PV::String(id.role.name().to_string())),
                ("id".to_string(), PV::Integer(g.id as i64)),
                ("policy".to_string(), PV::String(path_param(&g.policy))),
                ("team_timeout_ms".to_string(), PV::Integer(g.team_timeout_ms as i64)),
                ("team".to_string(), PV::String(g.team.name().to_string())),
            ]);
            let policy = match (&g.policy, networks) {
                (None, _) => None,
                (Some(dir), Some(n)) => Some(n.patrol(dir, &l.game)?),
                (Some(_), None) => return Err(needs_full(&format!("{id} with --policy"))),
            };
            let r = crate::agent::run(crate::agent::AgentConfig {
                params,
                game: l.game,
                id,
                policy,
                team_timeout: Duration::from_millis(g.team_timeout_ms),
                team: g.team,
            });
            crate::common::print_published();
            r
        }
        Node::TeamRelay(r) => {
            let l = r.scenario.load()?;
            let mut params = crate::common::scenario_params(&r.scenario.scenario, &l.game);
            params.push(("team_timeout_ms".to_string(), PV::Integer(r.team_timeout_ms as i64)));
            let res = crate::relay::run(crate::relay::RelayConfig {
                params,
                game: l.game,
                team_timeout: Duration::from_millis(r.team_timeout_ms),
            });
            crate::common::print_published();
            res
        }
        Node::Clock => {
            let r = crate::clock::run();
            crate::common::print_published();
            r
        }
        Node::Inject(i) => {
            use crate::inject::Fault;
            let fault = match i.fault {
                FaultArg::UnknownAgent => Fault::UnknownAgent,
                FaultArg::PastStep => Fault::PastStep,
                FaultArg::BadIndex => Fault::BadIndex,
            };
            let sent =
                crate::inject::run(&i.name, &i.target, fault, i.count, Duration::from_secs(i.timeout_s), i.blind)?;
            println!("injected {sent}");
            Ok(())
        }
        Node::Listen(a) => {
            let l = a.scenario.load()?;
            anyhow::ensure!(
                a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 3600.0,
                "--seconds {}: in (0, 3600]",
                a.seconds
            );
            crate::inject::listen(&a.name, &l.game, &a.topic, Duration::from_secs_f64(a.seconds))?;
            Ok(())
        }
        Node::Garble(g) => {
            let l = g.scenario.load()?;
            let topics = crate::recorder::recorded_topics(&l.game);
            let spec = topics.iter().find(|t| t.name == g.topic).ok_or_else(|| {
                let names: Vec<&str> = topics.iter().map(|t| t.name.as_str()).collect();
                anyhow::anyhow!("--topic {:?} is not a topic of this graph (one of: {})", g.topic, names.join(", "))
            })?;
            let sent = crate::inject::garble(&spec.name, &spec.ros_type, g.count, Duration::from_secs(g.timeout_s))?;
            println!("garbled {sent}");
            Ok(())
        }
        Node::Allocator(al) => {
            let l = al.scenario.load()?;
            let mut params = crate::common::scenario_params(&al.scenario.scenario, &l.game);
            params.push(("alloc_policy".to_string(), PV::String(path_param(&al.alloc_policy))));
            params.push(("deployment".to_string(), PV::String(path_param(&al.deployment))));
            params.push(("service_mapping".to_string(), PV::String(al.service_mapping.name().to_string())));
            // Learned and LP policies alike are served without libtorch, on either binary.
            let policy = match &al.alloc_policy {
                None => None,
                Some(dir) => {
                    let (p, notes) = gsg_scenario::alloc_policy::load(dir, &l.game)
                        .with_context(|| format!("loading the allocation policy {}", dir.display()))?;
                    for n in notes {
                        crate::common::log(&format!("note: {n}"));
                    }
                    Some(p)
                }
            };
            let deployments = deployments(&l.game, policy, al.deployment.as_deref())?;
            crate::allocator::run(crate::allocator::AllocatorConfig {
                params,
                game: l.game,
                deployments,
                service_mapping: al.service_mapping,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{CommandFactory, Parser};

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        node: Args,
    }

    /// clap's own checks of every node subcommand (unique names, valid defaults); in a release
    /// build clap skips them.
    #[test]
    fn the_node_command_line_is_well_formed() {
        Cli::command().debug_assert();
        let a = Cli::try_parse_from(["gsg-node", "agent", "--role", "drone", "--id", "1", "--kappa", "0.25"]).unwrap();
        assert!(!a.node.needs_networks());
        let a = Cli::try_parse_from(["gsg-node", "agent", "--role", "ranger", "--id", "0", "--policy", "p"]).unwrap();
        assert!(a.node.needs_networks());
        let a = Cli::try_parse_from(["gsg-node", "allocator", "--alloc-policy", "p", "--scenario", "ms-10"]).unwrap();
        assert!(!a.node.needs_networks());
    }
}
