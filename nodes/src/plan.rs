//! The graph as data (contract §3): which nodes a run starts, in which order, with which node
//! arguments, whether each runs a network (so needs the libtorch binary) and whether a
//! launcher restarts it when it fails. Pure: `gsg launch` turns it into processes, `--plan`
//! prints it (what `launch_scripts/patrol.launch.py` starts), `gsg bench dds` runs it through
//! `gsg launch`.

use std::ffi::OsString;
use std::path::PathBuf;

use gsg_core::Game;

/// What a run asks for (the launcher's options, policies already resolved to folders).
#[derive(Clone, Debug, Default)]
pub struct GraphOptions {
    /// The scenario argument every node gets (a preset name or a file).
    pub scenario: String,
    pub beta: Option<f64>,
    pub kappa: Option<f64>,
    pub episodes: u64,
    pub seed: u64,
    /// Patrol policy of the drones and rangers; `None`: random patrol.
    pub policy: Option<PathBuf>,
    /// Allocation policy of the allocator; `None`: uniform (or the plan's sides).
    pub alloc_policy: Option<PathBuf>,
    /// A planned deployment file for the allocator.
    pub deployment: Option<PathBuf>,
    pub trace: Option<PathBuf>,
    pub step_timeout_ms: u64,
    pub startup_timeout_s: u64,
    /// Record into this bag (the recorder node, started first).
    pub record: Option<PathBuf>,
    /// The Foxglove bridge on this port.
    pub foxglove: Option<u16>,
    pub no_clock: bool,
    /// The allocator service's DDS mapping (`enhanced`, `cyclone`).
    pub service_mapping: String,
    pub rate: Option<f64>,
    /// The world also waits at startup for this many dashboards (summary subscribers).
    pub wait_for_dashboards: usize,
    /// How a late action is handled ([`Lockstep`]).
    pub lockstep: Lockstep,
    /// The world's resend period (ms; 0: never).
    pub resend_ms: u64,
    /// Run every node with DDS Security on this keystore (`gsg security keystore`): each node
    /// gets ROS 2's security variables for its enclave `/gsg/<name>` ([`crate::security::launch_env`]).
    pub secure: Option<PathBuf>,
    /// Every node sends each fresh sample this many times (or `auto`) to best-effort readers (the
    /// per-step topics), set through [`crate::common::DDS_COPIES_VAR`]; `None`: the nodes inherit
    /// the launcher's environment (unset: `auto`).
    pub copies: Option<crate::common::Copies>,
    /// Whether every node joins the user-traffic multicast group, set through
    /// [`crate::common::DDS_USER_MULTICAST_VAR`]; `None`: the nodes inherit the launcher's
    /// environment.
    pub user_multicast: Option<bool>,
    /// Where the defenders hear each other: directly, or through the `team_relay` node.
    pub team: crate::agent::TeamMode,
}

/// What the world does when an agent's action is late (docs/ros2.md, "Loss and partitions").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Lockstep {
    /// The agent stays at the step timeout (the step is marked degraded); the graph keeps its pace.
    #[default]
    Realtime,
    /// The world holds the step (and the defenders their team wait) up to this many seconds, so
    /// lost samples and short partitions do not change the episode: the trace equals in-process.
    Exact { hold_s: u64 },
}

impl Lockstep {
    /// The world's step timeout and a defender's team timeout (ms).
    pub fn timeouts_ms(self, step_timeout_ms: u64) -> (u64, u64) {
        match self {
            Lockstep::Realtime => (step_timeout_ms, team_timeout_ms(step_timeout_ms)),
            Lockstep::Exact { hold_s } => (hold_s * 1000, hold_s * 1000),
        }
    }
}

/// One node of the graph.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedNode {
    /// The node's name (`world`, `drone_0`, ...), as `--only`/`--without` name it.
    pub name: String,
    /// The node kind: the first word after `gsg node` (`world`, `agent`, ...).
    pub kind: &'static str,
    /// Its arguments after the kind.
    pub args: Vec<OsString>,
    /// It runs a network (a patrol policy, an allocation policy): it needs libtorch.
    pub network: bool,
    /// A launcher restarts it when it fails: every node but the world (its exit ends the run)
    /// and the recorder (its bag is already open).
    pub respawn: bool,
    /// Environment variables it is started with (DDS Security's, with `secure`).
    pub env: Vec<(String, String)>,
}

fn node(name: impl Into<String>, kind: &'static str, network: bool) -> PlannedNode {
    let name = name.into();
    let respawn = name != "world" && name != "recorder";
    PlannedNode { name, kind, args: Vec::new(), network, respawn, env: Vec::new() }
}

impl PlannedNode {
    fn arg(&mut self, a: impl Into<OsString>) -> &mut Self {
        self.args.push(a.into());
        self
    }
    fn opt(&mut self, flag: &str, v: impl Into<OsString>) -> &mut Self {
        self.arg(flag).arg(v)
    }
}

/// The team relay's node name (`gsg launch --team relay`).
pub const RELAY: &str = "team_relay";

/// The team timeout a defender gets for a world step timeout: 0.6 of it, at least 1 ms.
pub fn team_timeout_ms(step_timeout_ms: u64) -> u64 {
    (step_timeout_ms * 3 / 5).max(1)
}

/// Every node of a run of `game`, in start order: the recorder first (so it hears everything),
/// then the bridge, the allocator, the clock, the agents, and the world last.
pub fn graph(game: &Game, o: &GraphOptions) -> Vec<PlannedNode> {
    let scenario = |n: &mut PlannedNode| {
        n.opt("--scenario", &o.scenario);
        if let Some(b) = o.beta {
            n.opt("--beta", b.to_string());
        }
        if let Some(k) = o.kappa {
            n.opt("--kappa", k.to_string());
        }
    };
    let mut nodes = Vec::new();
    if let Some(bag) = &o.record {
        let mut n = node("recorder", "recorder", false);
        n.opt("--scenario", &o.scenario).opt("--episodes", o.episodes.to_string()).opt("--out", bag);
        nodes.push(n);
    }
    if let Some(port) = o.foxglove {
        let mut n = node("foxglove", "foxglove", false);
        n.opt("--scenario", &o.scenario).opt("--port", port.to_string());
        nodes.push(n);
    }
    let mut alloc = node("allocator", "allocator", false);
    scenario(&mut alloc);
    if let Some(p) = &o.alloc_policy {
        alloc.opt("--alloc-policy", p);
    }
    if let Some(p) = &o.deployment {
        alloc.opt("--deployment", p);
    }
    alloc.opt("--service-mapping", &o.service_mapping);
    nodes.push(alloc);
    if !o.no_clock {
        nodes.push(node("clock", "clock", false));
    }
    let team_timeout_ms = o.lockstep.timeouts_ms(o.step_timeout_ms).1.to_string();
    if o.team == crate::agent::TeamMode::Relay {
        let mut n = node(RELAY, "team-relay", false);
        scenario(&mut n);
        n.opt("--team-timeout-ms", &team_timeout_ms);
        nodes.push(n);
    }
    for id in game.agent_ids() {
        let defender = id.role != gsg_core::Role::Attacker;
        let mut n = node(id.to_string(), "agent", defender && o.policy.is_some());
        n.opt("--role", id.role.name()).opt("--id", id.index.to_string());
        scenario(&mut n);
        if defender {
            n.opt("--team-timeout-ms", &team_timeout_ms);
            if o.team == crate::agent::TeamMode::Relay {
                n.opt("--team", "relay");
            }
            match &o.policy {
                Some(p) => n.opt("--policy", p),
                None => n.arg("--random-patrol"),
            };
        }
        nodes.push(n);
    }
    let mut world = node("world", "world", false);
    world.opt("--episodes", o.episodes.to_string()).opt("--seed", o.seed.to_string());
    world.opt("--step-timeout-ms", o.lockstep.timeouts_ms(o.step_timeout_ms).0.to_string());
    world.opt("--resend-ms", o.resend_ms.to_string());
    world.opt("--startup-timeout-s", o.startup_timeout_s.to_string());
    world.opt("--service-mapping", &o.service_mapping);
    scenario(&mut world);
    if let Some(t) = &o.trace {
        world.opt("--trace", t);
    }
    if o.record.is_some() {
        world.arg("--wait-for-recorder");
    }
    if o.wait_for_dashboards > 0 {
        world.opt("--wait-for-dashboards", o.wait_for_dashboards.to_string());
    }
    if let Some(hz) = o.rate {
        world.opt("--rate", hz.to_string());
    }
    nodes.push(world);
    if let Some(keystore) = &o.secure {
        for n in &mut nodes {
            n.env = crate::security::launch_env(keystore, &n.name);
        }
    }
    if let Some(c) = o.copies {
        for n in &mut nodes {
            n.env.push((crate::common::DDS_COPIES_VAR.to_string(), c.to_string()));
        }
    }
    if let Some(on) = o.user_multicast {
        for n in &mut nodes {
            n.env.push((crate::common::DDS_USER_MULTICAST_VAR.to_string(), if on { "on" } else { "off" }.to_string()));
        }
    }
    nodes
}

/// Keeps the nodes `only` names (all when empty) minus those `without` names; a name that is
/// not a node of the graph is an error naming the flag and the nodes there are. A world
/// waiting for a recorder that is left out no longer waits.
pub fn select(mut nodes: Vec<PlannedNode>, only: &[String], without: &[String]) -> Result<Vec<PlannedNode>, String> {
    for (flag, names) in [("--without", without), ("--only", only)] {
        for w in names {
            if !nodes.iter().any(|n| &n.name == w) {
                let all: Vec<&str> = nodes.iter().map(|n| n.name.as_str()).collect();
                return Err(format!("{flag} {w}: no such node (nodes: {})", all.join(", ")));
            }
        }
    }
    let keep = |n: &str| !without.iter().any(|w| w == n) && (only.is_empty() || only.iter().any(|o| o == n));
    if without.iter().any(|w| w == "recorder")
        && let Some(w) = nodes.iter_mut().find(|n| n.name == "world")
    {
        w.args.retain(|a| a != "--wait-for-recorder");
    }
    nodes.retain(|n| keep(&n.name));
    Ok(nodes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::Copies;

    fn opts() -> GraphOptions {
        GraphOptions {
            scenario: "ms-10".into(),
            episodes: 3,
            seed: 7,
            step_timeout_ms: 500,
            startup_timeout_s: 60,
            resend_ms: 5,
            service_mapping: "enhanced".into(),
            ..GraphOptions::default()
        }
    }

    #[test]
    fn exact_lockstep_holds_the_step_and_the_team_wait() {
        let game = gsg_scenario::load("ms-10").unwrap().game;
        let flag = |nodes: &[PlannedNode], node: &str, f: &str| {
            let w = words(nodes.iter().find(|n| n.name == node).unwrap());
            w[w.iter().position(|a| a == f).unwrap() + 1].clone()
        };
        let mut o = opts();
        let real = graph(&game, &o);
        assert_eq!(flag(&real, "world", "--step-timeout-ms"), "500");
        assert_eq!(flag(&real, "drone_0", "--team-timeout-ms"), "300");
        assert_eq!(flag(&real, "world", "--resend-ms"), "5");
        o.lockstep = Lockstep::Exact { hold_s: 30 };
        let exact = graph(&game, &o);
        assert_eq!(flag(&exact, "world", "--step-timeout-ms"), "30000");
        assert_eq!(flag(&exact, "ranger_1", "--team-timeout-ms"), "30000");
    }

    #[test]
    fn the_team_relay_starts_before_the_agents_and_only_defenders_use_it() {
        let game = gsg_scenario::load("ms-10").unwrap().game;
        let mut o = opts();
        assert!(!graph(&game, &o).iter().any(|n| n.name == RELAY || words(n).contains(&"--team".to_string())));
        o.team = crate::agent::TeamMode::Relay;
        let plan = graph(&game, &o);
        let at = |name: &str| plan.iter().position(|n| n.name == name).unwrap();
        assert!(at("clock") < at(RELAY) && at(RELAY) < at("drone_0"));
        let relay = &plan[at(RELAY)];
        assert_eq!((relay.kind, relay.network, relay.respawn), ("team-relay", false, true));
        assert!(words(relay).windows(2).any(|w| w == ["--team-timeout-ms", "300"]));
        for n in &plan {
            let relayed = words(n).windows(2).any(|w| w == ["--team", "relay"]);
            assert_eq!(relayed, n.name.starts_with("drone") || n.name.starts_with("ranger"), "{}", n.name);
        }
    }

    #[test]
    fn copies_and_user_multicast_reach_every_node_and_only_when_asked() {
        let game = gsg_scenario::load("ms-10").unwrap().game;
        let (copies, multicast) = (crate::common::DDS_COPIES_VAR, crate::common::DDS_USER_MULTICAST_VAR);
        let mut o = opts();
        assert!(graph(&game, &o).iter().all(|n| n.env.iter().all(|(k, _)| k != copies && k != multicast)));
        o.record = Some("bag".into());
        // Every node has `var` set to `v`, once.
        let set_everywhere = |nodes: &[PlannedNode], var: &str, v: &str| {
            nodes.len() > game.agent_ids().len() + 2
                && nodes.iter().all(|n| n.env.iter().filter(|(k, x)| k == var && x == v).count() == 1)
        };
        // An explicit 1 is set too: it overrides a GSG_DDS_COPIES in the launcher's environment.
        for c in [Copies::Fixed(3), Copies::Fixed(1), Copies::Auto] {
            o.copies = Some(c);
            assert!(set_everywhere(&graph(&game, &o), copies, &c.to_string()), "copies {c}");
        }
        for (on, v) in [(false, "off"), (true, "on")] {
            o.user_multicast = Some(on);
            assert!(set_everywhere(&graph(&game, &o), multicast, v), "user multicast {v}");
            assert_eq!(crate::common::dds_user_multicast(Some(v)).unwrap(), on);
        }
    }

    #[test]
    fn the_world_waits_for_dashboards_only_when_asked() {
        let game = gsg_scenario::load("ms-10").unwrap().game;
        let world_words = |o: &GraphOptions| words(graph(&game, o).iter().find(|n| n.name == "world").unwrap());
        let mut o = opts();
        assert!(!world_words(&o).contains(&"--wait-for-dashboards".to_string()));
        o.wait_for_dashboards = 2;
        let w = world_words(&o);
        let at = w.iter().position(|a| a == "--wait-for-dashboards").expect("the flag");
        assert_eq!(w[at + 1], "2");
    }

    fn words(n: &PlannedNode) -> Vec<String> {
        n.args.iter().map(|a| a.to_string_lossy().into_owned()).collect()
    }

    #[test]
    fn the_graph_has_every_node_in_start_order_and_only_defenders_with_a_policy_run_a_network() {
        let game = gsg_scenario::load("ms-10").unwrap().game;
        let mut o = opts();
        o.record = Some("bag".into());
        let plan = graph(&game, &o);
        let names: Vec<&str> = plan.iter().map(|n| n.name.as_str()).collect();
        let want = [
            "recorder",
            "allocator",
            "clock",
            "drone_0",
            "drone_1",
            "drone_2",
            "ranger_0",
            "ranger_1",
            "attacker_0",
            "attacker_1",
            "world",
        ];
        assert_eq!(names, want);
        assert!(plan.iter().all(|n| !n.network), "random patrol, uniform allocator: no network");
        assert!(plan.iter().all(|n| n.respawn == (n.name != "world" && n.name != "recorder")));
        let world = plan.last().unwrap();
        assert!(words(world).windows(2).any(|w| w == ["--seed", "7"]));
        assert!(words(world).contains(&"--wait-for-recorder".to_string()));
        assert!(words(&plan[3]).windows(2).any(|w| w == ["--team-timeout-ms", "300"]));
        assert!(words(&plan[3]).contains(&"--random-patrol".to_string()));
        o.policy = Some("p".into());
        o.alloc_policy = Some("a".into());
        o.no_clock = true;
        let plan = graph(&game, &o);
        for n in &plan {
            let network = n.name.starts_with("drone") || n.name.starts_with("ranger");
            assert_eq!(n.network, network, "{}", n.name);
        }
        assert!(!plan.iter().any(|n| n.name == "clock"));
        assert!(words(&plan[2]).windows(2).any(|w| w == ["--policy", "p"]));
        assert!(!words(plan.iter().find(|n| n.name == "attacker_0").unwrap()).contains(&"--policy".to_string()));
        // An allocation policy, learned or LP, runs no network: the allocator is a light node.
        let allocator = graph(&game, &o).into_iter().find(|n| n.name == "allocator").unwrap();
        assert!(!allocator.network && words(&allocator).windows(2).any(|w| w == ["--alloc-policy", "a"]));
    }

    #[test]
    fn only_and_without_keep_the_order_and_name_unknown_nodes() {
        let game = gsg_scenario::load("ms-10").unwrap().game;
        let mut o = opts();
        o.record = Some("bag".into());
        let plan = graph(&game, &o);
        let only = select(plan.clone(), &["world".into(), "drone_1".into(), "clock".into()], &[]).unwrap();
        assert_eq!(only.iter().map(|n| n.name.as_str()).collect::<Vec<_>>(), ["clock", "drone_1", "world"]);
        let e = select(plan.clone(), &["drone_9".into()], &[]).unwrap_err();
        assert!(e.starts_with("--only drone_9: no such node (nodes: recorder, allocator"), "{e}");
        let without = select(plan, &[], &["recorder".into()]).unwrap();
        let world = without.last().unwrap();
        assert!(!words(world).contains(&"--wait-for-recorder".to_string()), "nobody to wait for");
    }
}
