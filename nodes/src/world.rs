//! The `world` node: the game core's `World` driven by the lockstep protocol of contract §3.
//!
//! Per episode: ask the allocator for both sides' cells (service, retried), reset the world,
//! then for each step `t`: publish every agent's `AgentSensor`, wait for every agent's `Action`
//! of `(episode, t)` until the step timeout (a missing agent stays and does no comm: logged and
//! counted), apply `World::step`, publish `WorldState`; at the end publish `EpisodeSummary`.
//! Every action is validated (sender id, episode, step, index range); a bad one is rejected,
//! logged and counted, never a panic. With a trace file the node writes the same JSON Lines
//! trace as `gsg simulate --trace`.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow, bail};
use futures::StreamExt as _;
use gsg_core::{AgentId, Allocation, AttackerStatus, Comm, DroneAction, Game, JointAction, Move, Role, World, trace};
use gsg_msgs::ros2_client::{Client, MessageTypeName, Publisher, Subscription};
use gsg_msgs::{
    Action, AgentSensor, Deployment, EpisodeSummary, GetDeployment, GetDeployment_Request as Req,
    GetDeployment_Response as Resp, RosService, WorldState, qos, topics,
};

use crate::collect::RequestTimer;
use crate::common::{
    RosNode, count_published, from_msg_cell, header, log, merge, next_before, readers_seen, set_label, sim_time,
    stopping, to_msg_cell, wait_until, writers_seen,
};
use crate::timing::step_timing;

pub struct WorldConfig {
    pub game: Arc<Game>,
    pub episodes: u64,
    pub seed: u64,
    /// How long the world waits for the actions of one step.
    pub step_timeout: Duration,
    /// How long the world waits, before the first episode, for every agent to be discovered
    /// (then it starts anyway; absent agents time out) and for the allocator.
    pub startup_timeout: Duration,
    pub trace: Option<PathBuf>,
    /// Also wait at startup for a recorder (a subscriber of `/gsg/episode/summary`), so that the
    /// bag has the first episode from its first message.
    pub wait_for_recorder: bool,
    /// Also wait at startup for this many more readers of /gsg/episode/summary (dashboards).
    pub wait_for_dashboards: usize,
    /// Send a step's sensors again this long after them while an action is missing.
    pub resend_after: Option<Duration>,
    /// The allocator service's mapping onto DDS topics (the same as the allocator's).
    pub service_mapping: gsg_msgs::ServiceMappingName,
    /// The node's ROS parameters (read-only; `ros2 param list /gsg/world`).
    pub params: crate::common::Params,
    /// Paced mode: at most this many steps per wall-clock second ([`crate::pace`]); `None`: as
    /// fast as the lockstep allows.
    pub rate: Option<f64>,
}

/// One episode's counters, as `EpisodeSummary` reports them.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct EpisodeReport {
    pub episode: u64,
    pub steps: usize,
    pub defender_utility: f64,
    pub captures: usize,
    pub fled: usize,
    pub damage: f64,
    pub missing_actions: u32,
    /// Steps with at least one missing action (the trace lists them: `missing`).
    pub degraded_steps: u32,
    pub rejected_messages: u32,
    /// Sensors sent again because an action was late (`collect`: lost samples repaired).
    pub resent_sensors: u32,
}

pub fn status_code(s: AttackerStatus) -> u8 {
    match s {
        AttackerStatus::Active => AgentSensor::STATUS_ACTIVE,
        AttackerStatus::Fleeing => AgentSensor::STATUS_FLEEING,
        AttackerStatus::Captured => AgentSensor::STATUS_CAPTURED,
        AttackerStatus::Fled => AgentSensor::STATUS_FLED,
    }
}

/// The status a `STATUS_*` code names (the inverse of [`status_code`]); `None` for any other byte.
pub fn status_of(code: u8) -> Option<AttackerStatus> {
    [AttackerStatus::Active, AttackerStatus::Fleeing, AttackerStatus::Captured, AttackerStatus::Fled]
        .into_iter()
        .find(|&s| status_code(s) == code)
}

/// Whose action topic a message came in on.
struct PeerId {
    id: AgentId,
    name: String,
}

struct Peer {
    id: AgentId,
    name: String,
    sensor: Publisher<AgentSensor>,
    action: Subscription<Action>,
}

impl Peer {
    /// Readers of this agent's sensor topic and writers of its action topic the world knows of
    /// (`common::readers_seen`: so an agent does not look absent for the whole startup timeout
    /// should a match event be missed).
    fn seen(&self, node: &gsg_msgs::ros2_client::Node) -> (usize, usize) {
        (
            readers_seen(node, &self.sensor, &topics::sensor(&self.name)),
            writers_seen(node, &self.action, &topics::action(&self.name)),
        )
    }
}

/// The step the world closed last and the action it took from this agent there.
#[derive(Clone, Copy, Debug)]
struct LastStep {
    episode: u64,
    t: usize,
    got: Option<u8>,
}

/// Why an action was rejected (`None`: accepted or a harmless duplicate).
fn check(
    peer: &PeerId,
    known: &[String],
    msg: &Action,
    episode: u64,
    t: usize,
    got: Option<u8>,
    last: Option<LastStep>,
) -> Result<bool, String> {
    if msg.agent_id != peer.name {
        return Err(if known.contains(&msg.agent_id) {
            format!("agent id {:?} does not own /gsg/{}/action", msg.agent_id, peer.name)
        } else {
            format!("unknown agent id {:?} on /gsg/{}/action", msg.agent_id, peer.name)
        });
    }
    if let Some(l) = last
        && (msg.episode, msg.t as usize) == (l.episode, l.t)
        && l.got == Some(msg.action)
    {
        // The answer to a resent sensor that came after the step closed: harmless.
        return Ok(false);
    }
    if msg.episode != episode || msg.t as usize != t {
        let when = if (msg.episode, msg.t as usize) < (episode, t) { "past" } else { "future" };
        return Err(format!(
            "{} sent an action for a {when} step (episode {}, t {}; now episode {episode}, t {t})",
            peer.name, msg.episode, msg.t
        ));
    }
    if msg.action as usize >= peer.id.role.n_actions() {
        return Err(format!(
            "{} sent action {} (a {} has {} actions)",
            peer.name,
            msg.action,
            peer.id.role.name(),
            peer.id.role.n_actions()
        ));
    }
    match got {
        None => Ok(true),
        Some(a) if a == msg.action => Ok(false),
        Some(a) => Err(format!("{} sent a second, different action {} for t {t} (kept {a})", peer.name, msg.action)),
    }
}

/// Asks the allocator for one side's cells, sending the request again on `timer`'s schedule
/// until `deadline` (a request sent before the service matched is lost: its topics are
/// volatile; one lost on the link would wait for the transport's heartbeat).
fn deployment(client: &Client<Req, Resp>, req: Req, deadline: Instant, timer: &mut RequestTimer) -> Result<Resp> {
    let mut tries = 0;
    let start = Instant::now();
    let mut complained = 0u64;
    while Instant::now() < deadline && !stopping() {
        tries += 1;
        let sent = Instant::now();
        let id = match client.send_request(req.clone()) {
            Ok(id) => id,
            Err(e) => {
                log(&format!("request {req:?} failed to send (try {tries}): {e:?}"));
                std::thread::sleep(Duration::from_millis(200));
                continue;
            }
        };
        let wait = (sent + timer.wait(tries)).min(deadline);
        let mut answer = Box::pin(client.async_receive_response(id));
        match wait_until(&mut answer, wait) {
            Some(Ok(resp)) => {
                timer.answered(sent.elapsed());
                return Ok(resp);
            }
            Some(Err(e)) => log(&format!("undecodable response: {e:?}")),
            None => {}
        }
        let waited_s = start.elapsed().as_secs();
        if waited_s >= 5 * (complained + 1) {
            complained = waited_s / 5;
            log(&format!("still no answer from the allocator to {req:?} ({tries} tries, {waited_s} s)"));
        }
    }
    bail!(
        "no allocator: nothing answered {req:?} on /gsg/{} (ROS_DOMAIN_ID {}) after {tries} tries; start `gsg node allocator`",
        topics::GET_DEPLOYMENT,
        crate::common::domain_id().unwrap_or(0)
    )
}

/// The episode's allocation from the allocator (both sides), and where it came from (the
/// defender answer's `message`).
fn allocation(
    game: &Game,
    client: &Client<Req, Resp>,
    seed: u64,
    episode: u64,
    wait: Duration,
    timer: &mut RequestTimer,
) -> Result<(Allocation, String)> {
    let deadline = Instant::now() + wait;
    let g = game.grid();
    let (nd, nr, na) = (game.n_drones(), game.n_rangers(), game.n_attackers());
    let mut sides = Vec::new();
    let mut source = String::new();
    for (side, n) in [(Req::SIDE_DEFENDER, nd + nr), (Req::SIDE_ATTACKER, na)] {
        let resp = deployment(client, Req { side, episode, seed }, deadline, timer)?;
        if !resp.ok {
            bail!("the allocator refused side {side} of episode {episode}: {}", resp.message);
        }
        if resp.cells.len() != n {
            bail!("the allocator gave {} cells for side {side}, the scenario has {n} agents", resp.cells.len());
        }
        let cells =
            resp.cells.iter().map(|c| from_msg_cell(g, c).map(|i| g.cell(i))).collect::<Option<Vec<_>>>().ok_or_else(
                || anyhow!("the allocator gave a cell outside the {0}x{0} grid: {1:?}", g.size(), resp.cells),
            )?;
        if side == Req::SIDE_DEFENDER {
            if episode == 0 {
                log(&format!("allocation source: {}", resp.message));
            }
            source = resp.message.clone();
        }
        sides.push(cells);
    }
    let attackers = sides.pop().unwrap_or_default();
    let mut def = sides.pop().unwrap_or_default();
    let rangers = def.split_off(nd.min(def.len()));
    let a = Allocation { drones: def, rangers, attackers };
    a.validate(game).map_err(|e| anyhow!("the allocator's cells for episode {episode} are invalid: {e}"))?;
    Ok((a, source))
}

/// `/gsg/deployment`: the episode's allocation, every agent's start cell.
fn deployment_msg(game: &Game, ids: &[AgentId], a: &Allocation, seed: u64, episode: u64, source: String) -> Deployment {
    let g = game.grid();
    Deployment {
        header: header(sim_time(game, episode, 0)),
        episode,
        seed,
        source,
        agent_ids: ids.iter().map(|id| id.to_string()).collect(),
        cells: a.drones.iter().chain(&a.rangers).chain(&a.attackers).map(|&c| to_msg_cell(g, g.index(c))).collect(),
    }
}

/// Runs the world until its episodes are played (or a stop); returns how many were. Nothing
/// per episode is kept (a run may go on for days): each summary is published and printed.
pub fn run(cfg: WorldConfig) -> Result<u64> {
    set_label("world");
    let game = Arc::clone(&cfg.game);
    let g = game.grid();
    let mut rn = RosNode::start_with("world", cfg.params.clone())?;
    let ids: Vec<AgentId> = game.agent_ids();
    let mut peers = Vec::new();
    for id in &ids {
        let name = id.to_string();
        peers.push(Peer {
            id: *id,
            sensor: rn.publisher::<AgentSensor>(&topics::sensor(&name))?,
            action: rn.lockstep_subscription::<Action>(&topics::action(&name))?,
            name,
        });
    }
    let known: Vec<String> = peers.iter().map(|p| p.name.clone()).collect();
    let state_pub = rn.publisher::<WorldState>(topics::WORLD_STATE)?;
    let summary_pub = rn.publisher::<EpisodeSummary>(topics::EPISODE_SUMMARY)?;
    // The density map, once, and each episode's deployment: transient local (late joiners get
    // the last one too).
    let latched = qos::latched();
    let deployment_topic = rn
        .node
        .create_topic(
            &topics::name(topics::DEPLOYMENT),
            <Deployment as gsg_msgs::RosMessage>::message_type_name(),
            &latched,
        )
        .map_err(|e| anyhow!("topic /gsg/{}: {e}", topics::DEPLOYMENT))?;
    let deployment_pub = rn
        .node
        .create_publisher::<Deployment>(&deployment_topic, Some(qos::typed::<Deployment>(latched.clone())?))
        .map_err(|e| anyhow!("publisher /gsg/{}: {e}", topics::DEPLOYMENT))?;
    let map_topic = rn
        .node
        .create_topic(&topics::name("map"), MessageTypeName::new("nav_msgs", "OccupancyGrid"), &latched)
        .map_err(|e| anyhow!("topic /gsg/map: {e}"))?;
    let map_pub = rn
        .node
        .create_publisher::<crate::ros_types::OccupancyGrid>(
            &map_topic,
            Some(qos::typed::<crate::ros_types::OccupancyGrid>(latched)?),
        )
        .map_err(|e| anyhow!("publisher /gsg/map: {e}"))?;
    let marker_topic = rn
        .node
        .create_topic(
            &topics::name("markers"),
            MessageTypeName::new("visualization_msgs", "MarkerArray"),
            &qos::reliable(),
        )
        .map_err(|e| anyhow!("topic /gsg/markers: {e}"))?;
    let marker_pub = rn
        .node
        .create_publisher::<crate::ros_types::MarkerArray>(
            &marker_topic,
            Some(qos::typed::<crate::ros_types::MarkerArray>(qos::reliable())?),
        )
        .map_err(|e| anyhow!("publisher /gsg/markers: {e}"))?;
    match map_pub.publish(crate::ros_types::density_map(&game, sim_time(&game, 0, 0))) {
        Ok(()) => count_published("map"),
        Err(e) => log(&format!("publishing the map failed: {e:?}")),
    }
    let client = rn
        .node
        .create_client::<Req, Resp>(
            cfg.service_mapping.mapping(),
            &topics::name(topics::GET_DEPLOYMENT),
            &GetDeployment::service_type_name(),
            qos::service(),
            qos::service(),
        )
        .map_err(|e| anyhow!("service client /gsg/{}: {e}", topics::GET_DEPLOYMENT))?;
    let mut tracer = cfg.trace.as_ref().map(crate::trace_file::TraceWriter::create).transpose()?;

    // Startup: every agent (sensor subscribed, action publisher matched); the allocator is
    // awaited by the first request.
    let deadline = Instant::now() + cfg.startup_timeout;
    let summary_readers = usize::from(cfg.wait_for_recorder) + cfg.wait_for_dashboards;
    let listeners = match (cfg.wait_for_recorder, cfg.wait_for_dashboards) {
        (true, 0) => "the recorder".to_string(),
        (true, n) => format!("the recorder and {n} dashboard(s)"),
        (false, n) => format!("{n} dashboard(s)"),
    };
    loop {
        let mut absent: Vec<String> = peers
            .iter()
            .filter(|p| {
                let (readers, writers) = p.seen(&rn.node);
                readers == 0 || writers == 0
            })
            .map(|p| p.name.clone())
            .collect();
        let readers = readers_seen(&rn.node, &summary_pub, topics::EPISODE_SUMMARY);
        if readers < summary_readers {
            absent.push(format!("{} of {summary_readers} readers of /gsg/episode/summary ({listeners})", readers));
        }
        if absent.is_empty() {
            log(&format!(
                "all {} agents discovered{}",
                peers.len(),
                if summary_readers > 0 { format!(", and {listeners}") } else { String::new() }
            ));
            break;
        }
        if Instant::now() >= deadline || stopping() {
            log(&format!("starting without {absent:?}: not discovered after the startup timeout"));
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // No wait for team/state: a defender announces its action topic only once it sees its
    // teammates there (agent::await_team), so the loop above covered that too.

    let mut world = World::new(Arc::clone(&game), cfg.seed);
    let mut played = 0u64;
    let (nd, nr) = (game.n_drones(), game.n_rangers());
    let mut drones = vec![DroneAction::STAY; nd];
    let mut rangers = vec![Move::Stay; nr];
    let mut attackers = vec![Move::Stay; game.n_attackers()];
    let mut read_errors = 0u32;
    let defenders: Vec<bool> = peers.iter().map(|p| p.id.role != Role::Attacker).collect();
    let mut collector = crate::collect::ActionCollector::new(defenders, cfg.step_timeout, cfg.resend_after);
    let mut request_timer = RequestTimer::new(cfg.resend_after);
    // Every agent's action topic as one stream of (peer index, sample).
    let mut actions = merge(
        peers.iter().enumerate().map(|(k, p)| p.action.async_stream().map(move |r| (k, r)).boxed_local()).collect(),
    );
    let mut pace = cfg.rate.map(crate::pace::Pace::new);
    // The step closed last: a repeat of its action (an answer to a resend) is not a rejection.
    let mut last_step: Option<(u64, usize)> = None;
    let mut last_got: Vec<Option<u8>> = vec![None; peers.len()];
    // `--copies auto`'s evidence: gaps in the agents' action samples, and this step's resends.
    let mut auto = crate::common::auto_copies_from_env();
    let mut gaps = crate::auto_copies::SeqGaps::default();
    for episode in 0..cfg.episodes {
        if stopping() {
            break;
        }
        let wait = if episode == 0 { cfg.startup_timeout } else { Duration::from_secs(10) };
        let (alloc, source) = allocation(&game, &client, cfg.seed, episode, wait, &mut request_timer)?;
        world.reset(episode, &alloc).map_err(|e| anyhow!("episode {episode}: {e}"))?;
        match deployment_pub.publish(deployment_msg(&game, &ids, &alloc, cfg.seed, episode, source)) {
            Ok(()) => count_published(topics::DEPLOYMENT),
            Err(e) => log(&format!("publishing the deployment failed: {e:?}")),
        }
        if let Some(t) = tracer.as_mut() {
            t.line(&trace::episode_record(&world))?;
        }
        let mut missing = 0u32;
        let mut degraded = 0u32;
        let mut rejected = 0u32;
        let mut resent = 0u32;
        publish_state(&world, &state_pub, &marker_pub, missing, rejected);
        let defender_allocation: Vec<gsg_msgs::Cell> =
            world.drones().iter().chain(world.rangers()).map(|&c| to_msg_cell(g, c)).collect();
        loop {
            let t = world.t();
            if let Some(p) = pace.as_mut() {
                p.wait(stopping);
            }
            step_timing("step", episode, t as u32);
            for p in &peers {
                let msg = sensor(&world, p.id, episode, cfg.seed, false, &defender_allocation);
                match p.sensor.publish(msg) {
                    Ok(()) => count_published(&topics::sensor(&p.name)),
                    Err(e) => log(&format!("publishing {}'s sensor failed: {e:?}", p.name)),
                }
            }
            let mut step = collector.begin(Instant::now());
            // Wait on the samples themselves; once every action is in, take what else is already
            // waiting (duplicates, strays) without sleeping, so it counts against this step.
            loop {
                for k in collector.resend_due(&mut step, Instant::now()) {
                    let p = &peers[k];
                    if p.sensor.publish(sensor(&world, p.id, episode, cfg.seed, false, &defender_allocation)).is_ok() {
                        count_published(&topics::sensor(&p.name));
                    }
                }
                let until = collector.wait_until(&mut step, Instant::now());
                let Some((k, sample)) = next_before(&mut actions, until) else {
                    // An exact lockstep may hold a step for long: Ctrl-C still ends it.
                    if collector.over(&step, Instant::now()) || stopping() {
                        break;
                    }
                    continue;
                };
                let p = &peers[k];
                match sample {
                    Ok((msg, info)) => {
                        crate::common::sample_seen(&mut gaps, &info);
                        if msg.agent_id == p.name {
                            collector.heard(k);
                        }
                        let last = last_step.map(|(e, lt)| LastStep { episode: e, t: lt, got: last_got[k] });
                        match check(
                            &PeerId { id: p.id, name: p.name.clone() },
                            &known,
                            &msg,
                            episode,
                            t,
                            step.got[k],
                            last,
                        ) {
                            Ok(true) => step.take(k, msg.action, Instant::now()),
                            Ok(false) => {}
                            Err(why) => {
                                rejected += 1;
                                log(&format!("rejected: {why}"));
                            }
                        }
                    }
                    Err(e) => {
                        read_errors += 1;
                        log(&format!("undecodable sample on {}: {e:?}", p.name));
                    }
                }
            }
            step_timing("actions", episode, t as u32);
            last_step = Some((episode, t));
            last_got.clone_from(&step.got);
            if read_errors > 0 {
                rejected += read_errors;
                read_errors = 0;
            }
            if step.got.iter().all(Option::is_none) {
                // Nobody acted: say what the world sees of its readers, to tell a lost graph
                // (discovery) from lost samples.
                let seen: Vec<String> = peers
                    .iter()
                    .map(|p| {
                        let (readers, writers) = p.seen(&rn.node);
                        format!("{} {readers}/{writers}", p.name)
                    })
                    .collect();
                log(&format!(
                    "episode {episode} t {t}: no agent acted; sensor readers/action writers seen: {}",
                    seen.join(", ")
                ));
            }
            let mut missing_now = Vec::new();
            for m in collector.finish(&step) {
                let p = &peers[m.agent];
                missing += 1;
                missing_now.push(p.name.clone());
                if m.now_silent {
                    log(&format!(
                        "{}: silent for {} steps; waiting at most {} ms for it until it is heard again",
                        p.name,
                        crate::collect::SILENT_AFTER,
                        collector.grace().as_millis()
                    ));
                }
                log(&format!(
                    "{}: no action for episode {episode} t {t} within {} ms: it stays, no comm",
                    p.name,
                    m.waited.as_millis()
                ));
                let line = crate::protocol::Missing {
                    agent: p.name.clone(),
                    episode,
                    t: t as u64,
                    waited_ms: m.waited.as_millis() as u64,
                    now_silent: m.now_silent,
                };
                crate::protocol::emit(crate::protocol::MISSING, &serde_json::to_string(&line)?);
            }
            for (k, p) in peers.iter().enumerate() {
                let a = step.got[k].map_or_else(|| p.id.role.stay_action(), usize::from);
                match p.id.role {
                    Role::Drone => drones[p.id.index] = DroneAction::from_index(a).unwrap_or(DroneAction::STAY),
                    Role::Ranger => rangers[p.id.index] = Move::from_index(a).unwrap_or(Move::Stay),
                    Role::Attacker => attackers[p.id.index] = Move::from_index(a).unwrap_or(Move::Stay),
                }
            }
            let done = world
                .step(JointAction { drones: &drones, rangers: &rangers, attackers: &attackers })
                .map_err(|e| anyhow!("episode {episode} t {t}: {e}"))?
                .done();
            degraded += u32::from(!missing_now.is_empty());
            resent += step.resent;
            crate::common::auto_copies_step(&mut auto, gaps.take_lost() > 0, step.resent > 0);
            if let Some(tr) = tracer.as_mut() {
                let mut line = trace::step_record(&world);
                if let trace::TraceLine::Step(s) = &mut line {
                    s.missing = missing_now;
                }
                tr.line(&line)?;
            }
            publish_state(&world, &state_pub, &marker_pub, missing, rejected);
            if done || stopping() {
                break;
            }
        }
        for p in &peers {
            if p.sensor.publish(sensor(&world, p.id, episode, cfg.seed, true, &[])).is_ok() {
                count_published(&topics::sensor(&p.name));
            }
        }
        if let Some(t) = tracer.as_mut() {
            t.line(&trace::summary_record(&world))?;
            t.flush()?;
        }
        let tot = world.totals();
        let r = EpisodeReport {
            episode,
            steps: tot.steps,
            defender_utility: tot.defender_utility,
            captures: tot.captures,
            fled: tot.fled,
            damage: tot.damage,
            missing_actions: missing,
            degraded_steps: degraded,
            resent_sensors: resent,
            rejected_messages: rejected,
        };
        let summary = EpisodeSummary {
            header: header(sim_time(&game, episode, tot.steps)),
            episode,
            steps: tot.steps as u32,
            defender_utility: tot.defender_utility,
            captures: tot.captures as u32,
            fled: tot.fled as u32,
            damage: tot.damage,
            missing_actions: missing,
            rejected_messages: rejected,
        };
        match summary_pub.publish(summary) {
            Ok(()) => count_published(topics::EPISODE_SUMMARY),
            Err(e) => log(&format!("publishing the episode summary failed: {e:?}")),
        }
        crate::protocol::emit(crate::protocol::SUMMARY, &serde_json::to_string(&r)?);
        crate::timing::udp_totals(episode);
        played += 1;
    }
    // Give the last messages time to leave before the node goes.
    std::thread::sleep(Duration::from_millis(300));
    Ok(played)
}

fn sensor(world: &World, id: AgentId, episode: u64, seed: u64, done: bool, alloc: &[gsg_msgs::Cell]) -> AgentSensor {
    let game = world.game();
    let g = game.grid();
    let t = world.t();
    let (cell, detected, status) = match id.role {
        Role::Drone => (world.drones()[id.index], world.drone_detected()[id.index], 0),
        Role::Ranger => (world.rangers()[id.index], false, 0),
        Role::Attacker => (world.attackers()[id.index], false, status_code(world.status()[id.index])),
    };
    AgentSensor {
        header: header(sim_time(game, episode, t)),
        seed,
        episode,
        t: t as u32,
        agent_id: id.to_string(),
        position: to_msg_cell(g, cell),
        detected,
        status,
        defender_allocation: if id.role == Role::Attacker && t == 0 && !done { alloc.to_vec() } else { vec![] },
        episode_start: t == 0 && !done,
        done,
    }
}

pub fn comm_code(c: Comm) -> u8 {
    c as u8
}

fn publish_state(
    world: &World,
    p: &Publisher<WorldState>,
    markers: &Publisher<crate::ros_types::MarkerArray>,
    missing: u32,
    rejected: u32,
) {
    let game = world.game();
    let g = game.grid();
    let o = world.last_outcome();
    let tot = world.totals();
    let cells = |v: &[usize]| v.iter().map(|&c| to_msg_cell(g, c)).collect::<Vec<_>>();
    let msg = WorldState {
        header: header(sim_time(game, world.episode(), world.t())),
        episode: world.episode(),
        t: world.t() as u32,
        drones: cells(world.drones()),
        rangers: cells(world.rangers()),
        attackers: cells(world.attackers()),
        attacker_status: world.status().iter().map(|&s| status_code(s)).collect(),
        drone_detected: world.drone_detected().to_vec(),
        drone_comm: world.drone_comm().iter().map(|&c| comm_code(c)).collect(),
        signal_seen: o.signal_seen.clone(),
        team_reward: if world.t() == 0 { 0.0 } else { o.team_reward },
        defender_utility: tot.defender_utility,
        captures: tot.captures as u32,
        fled: tot.fled as u32,
        done: world.is_done(),
        missing_actions: missing,
        rejected_messages: rejected,
    };
    match markers.publish(crate::ros_types::markers(&msg)) {
        Ok(()) => count_published("markers"),
        Err(e) => log(&format!("publishing the markers failed: {e:?}")),
    }
    match p.publish(msg) {
        Ok(()) => count_published(topics::WORLD_STATE),
        Err(e) => log(&format!("publishing the world state failed: {e:?}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gsg_msgs::Time;

    fn action(id: &str, episode: u64, t: u32, action: u8) -> Action {
        Action { header: header(Time::default()), episode, t, agent_id: id.into(), action }
    }

    #[test]
    fn every_bad_action_is_named() {
        let known: Vec<String> = ["drone_0", "ranger_0", "attacker_0"].iter().map(|s| s.to_string()).collect();
        let peer = PeerId { id: AgentId::drone(0), name: "drone_0".into() };
        assert_eq!(check(&peer, &known, &action("drone_0", 2, 5, 14), 2, 5, None, None), Ok(true));
        assert_eq!(check(&peer, &known, &action("drone_0", 2, 5, 14), 2, 5, Some(14), None), Ok(false));
        // The last step's action again (the answer to a resend): harmless; a different one or
        // one the world did not take there is still a past step's.
        let last = Some(LastStep { episode: 2, t: 4, got: Some(7) });
        assert_eq!(check(&peer, &known, &action("drone_0", 2, 4, 7), 2, 5, None, last), Ok(false));
        assert!(check(&peer, &known, &action("drone_0", 2, 4, 8), 2, 5, None, last).unwrap_err().contains("past step"));
        let missed = Some(LastStep { episode: 2, t: 4, got: None });
        assert!(
            check(&peer, &known, &action("drone_0", 2, 4, 7), 2, 5, None, missed).unwrap_err().contains("past step")
        );
        let err = |a: Action, got| check(&peer, &known, &a, 2, 5, got, None).unwrap_err();
        assert!(err(action("drone_9", 2, 5, 0), None).contains("unknown agent id"));
        assert!(err(action("ranger_0", 2, 5, 0), None).contains("does not own"));
        assert!(err(action("drone_0", 2, 4, 0), None).contains("past step"));
        assert!(err(action("drone_0", 1, 9, 0), None).contains("past step"));
        assert!(err(action("drone_0", 2, 6, 0), None).contains("future step"));
        assert!(err(action("drone_0", 2, 5, 15), None).contains("15 actions"));
        assert!(err(action("drone_0", 2, 5, 3), Some(14)).contains("second, different action"));
    }
}
