//! The agent nodes: `drone_<i>` and `ranger_<i>` (defenders) and `attacker_<i>`.
//!
//! A defender, on its sensor message for `(episode, t)`: publishes its `TeamState` (position,
//! detector, last comm), waits (team timeout) for its teammates' team states of the same step,
//! builds its 9-channel observation with the game core's `TeamView` + `write_observation` from
//! those messages only (visit counts accumulated from the team's positions, its own visited
//! cells, the density of its own loaded scenario), runs its policy with a batch-1 forward and
//! publishes its `Action` (a drone also a `Signal` or `Notify` when its comm says so).
//!
//! An attacker keeps an `AttackerBrain` across episodes: at `t = 0` it sees the defenders'
//! allocation in its sensor and updates its score map, then moves by the heuristic. It never
//! subscribes `drones/notify`.

use std::collections::{HashMap, VecDeque};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use futures::StreamExt as _;
use gsg_core::attacker::{AttackerBrain, attractiveness};
use gsg_core::{AgentId, Comm, Game, Move, PolicyContext, RandomPatrol, Role};
use gsg_msgs::ros2_client::{Publisher, Subscription};
use gsg_msgs::{Action, AgentSensor, Notify, Signal, TeamState, TeamStates, topics};

use crate::common::{
    RosNode, count_published, from_msg_cell, header, log, merge, next_before, readers_seen, set_label, stopping,
    writers_seen,
};
use crate::observer::{Heard, TeamObserver, Teammate, team_slot};
use crate::timing::step_timing;

/// Steps in a row a teammate may miss the team timeout before it is no longer waited for.
pub const SILENT_AFTER: u32 = 3;

/// Which teammates a defender waits for: a teammate that sent no team state in time for
/// [`SILENT_AFTER`] steps in a row (not running, or tele-operated by a peer that sends only
/// actions) is not waited for until it speaks again, in this episode or a later one; then it is
/// waited for as before. A live teammate speaks within the timeout, so the rule never changes a
/// healthy run; a silent one costs [`SILENT_AFTER`] team timeouts once, not every step.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TeamWait {
    misses: Vec<u32>,
}

impl TeamWait {
    pub fn new(team: usize) -> TeamWait {
        TeamWait { misses: vec![0; team] }
    }

    /// Whether teammate `k` is still waited for.
    pub fn waits_for(&self, k: usize) -> bool {
        self.misses.get(k).is_none_or(|&m| m < SILENT_AFTER)
    }

    /// The step is complete once every waited-for teammate other than `me` has been heard.
    pub fn complete(&self, me: usize, heard: &[bool]) -> bool {
        (0..self.misses.len()).all(|k| k == me || !self.waits_for(k) || heard.get(k).copied().unwrap_or(false))
    }

    /// Records a finished step: who was heard in time. Hearing a teammate, late or not, resets it.
    pub fn record(&mut self, me: usize, heard: &[bool]) {
        for (k, m) in self.misses.iter_mut().enumerate() {
            if k == me || heard.get(k).copied().unwrap_or(false) {
                *m = 0;
            } else {
                *m = m.saturating_add(1);
            }
        }
    }

    /// A team state from `k` arrived (at any time): it is waited for again.
    pub fn heard(&mut self, k: usize) {
        if let Some(m) = self.misses.get_mut(k) {
            *m = 0;
        }
    }
}

/// A defender's patrol networks, loaded by the caller: this crate does not link libtorch (the
/// light `gsg-node` binary runs every node that needs none), the `gsg` binary supplies this.
pub trait PatrolNet {
    /// The greedy action of `role` for one observation (`CHANNELS * cells` floats); `None`
    /// when the network gives none (the agent then stays).
    fn greedy(&self, role: Role, obs: &[f32]) -> Option<usize>;
    /// The policy in words (its folder).
    fn describe(&self) -> String;
}

pub struct AgentConfig {
    pub game: Arc<Game>,
    pub id: AgentId,
    /// The patrol policy (drones and rangers); `None`: uniform random patrol (the counter-based
    /// `RandomPatrol`, the same draws as `gsg simulate --defender random`).
    pub policy: Option<Box<dyn PatrolNet>>,
    /// How long a defender waits for its teammates' team states of a step.
    pub team_timeout: Duration,
    /// Where a defender hears its teammates: each other's team/state, or the team relay's
    /// team/states ([`crate::relay`]).
    pub team: TeamMode,
    /// The node's ROS parameters (read-only).
    pub params: crate::common::Params,
}

pub fn run(cfg: AgentConfig) -> Result<()> {
    let id = cfg.id;
    let name = id.to_string();
    set_label(&name);
    let g = &cfg.game;
    let limit = match id.role {
        Role::Drone => g.n_drones(),
        Role::Ranger => g.n_rangers(),
        Role::Attacker => g.n_attackers(),
    };
    if id.index >= limit {
        bail!(
            "{name}: the scenario has {limit} {}s ({}_0..{})",
            id.role.name(),
            id.role.name(),
            limit.saturating_sub(1)
        );
    }
    match id.role {
        Role::Attacker => run_attacker(cfg),
        _ => run_defender(cfg),
    }
}

fn comm_of(code: u8) -> Option<Comm> {
    Comm::ALL.get(code as usize).copied()
}

/// Where the defenders hear each other (docs/ros2.md, "The team relay"); also the `--team` flag.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum TeamMode {
    /// Every defender reads every teammate's team/state (the contract's topic): n(n-1)
    /// deliveries a step among n defenders.
    #[default]
    Direct,
    /// Every defender writes team/state to the relay node and reads the relay's team/states, one
    /// sample a step with the whole team's states: 2n deliveries a step.
    Relay,
}

/// The drones' comm topics an agent reads, `(drones/signal, drones/notify)`. Direct: the
/// contract's readers (signal: attackers and defenders; notify: defenders). Relay: the attackers'
/// signal only, since the relay's team/states carries every drone's comm (`last_comm`) to every
/// defender; that takes the defenders' share of the comm fan-out off each step (docs/ros2.md,
/// "The team relay"). No agent acts on these samples: the world decides who saw a signal.
pub fn comm_readers(role: Role, team: TeamMode) -> (bool, bool) {
    match (role, team) {
        (Role::Attacker, _) => (true, false),
        (_, TeamMode::Direct) => (true, true),
        (_, TeamMode::Relay) => (false, false),
    }
}

impl TeamMode {
    pub fn name(self) -> &'static str {
        match self {
            TeamMode::Direct => "direct",
            TeamMode::Relay => "relay",
        }
    }
}

/// What an agent hears, merged from its subscriptions into one stream that it waits on.
enum Inbound {
    Sensor(AgentSensor),
    /// Team states: one teammate's (`team/state`) or the relay's step (`team/states`, the
    /// defender's own among them).
    Team(Vec<TeamState>),
    /// A drone's signal or notify: heard (the subscriptions exist, so the graph shows them and
    /// the samples are taken), not used by the learned patrol's observation.
    Comm,
    /// An undecodable sample (logged and counted, never fatal).
    Bad(String),
}

fn inbound<'a, M: 'static + serde::de::DeserializeOwned>(
    sub: &'a Subscription<M>,
    what: &'static str,
    wrap: fn(M) -> Inbound,
    gaps: &Gaps,
) -> futures::stream::LocalBoxStream<'a, Inbound> {
    let gaps = gaps.clone();
    sub.async_stream()
        .map(move |r| match r {
            Ok((m, info)) => {
                crate::common::sample_seen(&mut gaps.borrow_mut(), &info);
                wrap(m)
            }
            Err(e) => Inbound::Bad(format!("undecodable sample on {what}: {e:?}")),
        })
        .boxed_local()
}

/// The sequence-number gaps of the samples an agent reads (`--copies auto`'s loss evidence).
type Gaps = std::rc::Rc<std::cell::RefCell<crate::auto_copies::SeqGaps>>;

/// Publishes `last` again (a repeated sensor's answer: the same sample, so idempotent).
fn repeat<M: gsg_msgs::RosMessage>(publisher: &Publisher<M>, last: &Option<M>, relative: &str) {
    if let Some(m) = last
        && publisher.publish(m.clone()).is_ok()
    {
        count_published(relative);
    }
}

/// How long a defender waits at start for its teammates on team/state (a teammate that never
/// comes up, or a restart beside a dead one, costs this once).
pub const TEAM_DISCOVERY_LIMIT: Duration = Duration::from_secs(2);

/// Waits (up to [`TEAM_DISCOVERY_LIMIT`]) until `seen` (writers heard from, readers of this
/// defender's team state) reaches `others` each — the teammates, or the relay — so its first team
/// state reaches them and theirs reach it. A teammate matched later still gets the periodic
/// resend (`RESEND` below).
fn await_team(seen: impl Fn() -> (usize, usize), others: usize, whom: &str) {
    let start = Instant::now();
    loop {
        let (writers, readers) = seen();
        if writers >= others && readers >= others {
            return;
        }
        if start.elapsed() >= TEAM_DISCOVERY_LIMIT || stopping() {
            log(&format!(
                "going on after {} ms seeing {writers} of {others} {whom} writers and {readers} readers",
                start.elapsed().as_millis()
            ));
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn run_defender(cfg: AgentConfig) -> Result<()> {
    let id = cfg.id;
    let name = id.to_string();
    let game = Arc::clone(&cfg.game);
    let grid = game.grid();
    let (nd, nr) = (game.n_drones(), game.n_rangers());
    let brain = cfg.policy.as_deref();
    let mut rn = RosNode::start_with(&name, cfg.params.clone())?;
    let sensor_sub: Subscription<AgentSensor> = rn.lockstep_subscription(&topics::sensor(&name))?;
    let team_pub: Publisher<TeamState> = rn.publisher(topics::TEAM_STATE)?;
    // Direct: every teammate's team/state; relay: the relay's team/states only.
    let (team_sub, relay_sub): (Option<Subscription<TeamState>>, Option<Subscription<TeamStates>>) = match cfg.team {
        TeamMode::Direct => (Some(rn.lockstep_subscription(topics::TEAM_STATE)?), None),
        TeamMode::Relay => (None, Some(rn.lockstep_subscription(topics::TEAM_STATES)?)),
    };
    match (&team_sub, &relay_sub) {
        (Some(sub), _) => await_team(
            || (writers_seen(&rn.node, sub, topics::TEAM_STATE), readers_seen(&rn.node, &team_pub, topics::TEAM_STATE)),
            nd + nr - 1,
            "teammates' team-state",
        ),
        (None, Some(sub)) => await_team(
            || {
                (
                    writers_seen(&rn.node, sub, topics::TEAM_STATES),
                    readers_seen(&rn.node, &team_pub, topics::TEAM_STATE),
                )
            },
            1,
            "team-relay",
        ),
        (None, None) => unreachable!("one of the two is subscribed"),
    }
    // Announced only now: the world starts once it sees every action topic (world::run).
    let action_pub: Publisher<Action> = rn.publisher(&topics::action(&name))?;
    let (reads_signal, reads_notify) = comm_readers(id.role, cfg.team);
    let signal_sub: Option<Subscription<Signal>> =
        if reads_signal { Some(rn.lockstep_subscription(topics::DRONES_SIGNAL)?) } else { None };
    let notify_sub: Option<Subscription<Notify>> =
        if reads_notify { Some(rn.lockstep_subscription(topics::DRONES_NOTIFY)?) } else { None };
    let signal_pub: Option<Publisher<Signal>> =
        if id.role == Role::Drone { Some(rn.publisher(topics::DRONES_SIGNAL)?) } else { None };
    let notify_pub: Option<Publisher<Notify>> =
        if id.role == Role::Drone { Some(rn.publisher(topics::DRONES_NOTIFY)?) } else { None };
    log(&format!(
        "ready ({}; team timeout {} ms; team {})",
        match brain {
            Some(p) => format!("learned policy {}", p.describe()),
            None => "random patrol".into(),
        },
        cfg.team_timeout.as_millis(),
        cfg.team.name()
    ));

    let mut observer = TeamObserver::new(Arc::clone(&game), id);
    // Defender k: drones 0..nd, then rangers.
    let me_k = observer.slot();
    let slot = |a: AgentId| team_slot(&game, a);
    let mut acted: Option<(u64, u32)> = None;
    let mut inbox: HashMap<(u64, u32), Vec<Option<TeamState>>> = HashMap::new();
    // Teammates whose team state was filed since the last look (any step).
    let mut spoke: Vec<usize> = Vec::new();
    let mut errors = 0u32;

    let mut team_wait = TeamWait::new(nd + nr);
    let file_team = |inbox: &mut HashMap<(u64, u32), Vec<Option<TeamState>>>, spoke: &mut Vec<usize>, m: TeamState| {
        let Some(k) = AgentId::parse(&m.agent_id).and_then(slot) else {
            log(&format!("ignored a team state from unknown agent {:?}", m.agent_id));
            return;
        };
        if k == me_k {
            return;
        }
        let row = inbox.entry((m.episode, m.t)).or_insert_with(|| (0..nd + nr).map(|_| None).collect());
        row[k] = Some(m);
        spoke.push(k);
        // Bounded, whatever peers send: keep the earliest steps.
        while inbox.len() > 64 {
            let Some(&last) = inbox.keys().max() else { break };
            inbox.remove(&last);
        }
    };
    let gaps = Gaps::default();
    let mut streams = vec![inbound(&sensor_sub, "sensor", Inbound::Sensor, &gaps)];
    if let Some(sub) = &signal_sub {
        streams.push(inbound(sub, "drones/signal", |_| Inbound::Comm, &gaps));
    }
    if let Some(sub) = &notify_sub {
        streams.push(inbound(sub, "drones/notify", |_| Inbound::Comm, &gaps));
    }
    if let Some(sub) = &team_sub {
        streams.push(inbound(sub, "team/state", |m| Inbound::Team(vec![m]), &gaps));
    }
    if let Some(sub) = &relay_sub {
        streams.push(inbound(sub, "team/states", |m: TeamStates| Inbound::Team(m.states), &gaps));
    }
    let mut events = merge(streams);
    // Sensor messages that arrived while this agent waited for its team.
    let mut pending: VecDeque<AgentSensor> = VecDeque::new();

    // The last team state is sent again every RESEND until the next sensor message: a teammate
    // whose subscription matched late (discovery at startup, a restart) still gets it. Receivers
    // keep one state per (episode, t, agent), so repeats are harmless.
    const RESEND: Duration = Duration::from_millis(100);
    let mut last_ts: Option<TeamState> = None;
    let mut last_action: Option<Action> = None;
    let mut last_sent = Instant::now();
    let resend = |last_ts: &Option<TeamState>, last_sent: &mut Instant| {
        if let Some(ts) = last_ts
            && last_sent.elapsed() >= RESEND
        {
            if team_pub.publish(ts.clone()).is_ok() {
                count_published(topics::TEAM_STATE);
            }
            *last_sent = Instant::now();
        }
    };

    // `--copies auto`'s evidence: gaps in the samples read, and this step's sensor again.
    let mut auto = crate::common::auto_copies_from_env();
    let mut resent = false;
    while !stopping() {
        let s = match pending.pop_front() {
            Some(s) => s,
            None => {
                let until = if last_ts.is_some() { last_sent + RESEND } else { Instant::now() + RESEND };
                match next_before(&mut events, until) {
                    Some(Inbound::Sensor(s)) => s,
                    Some(Inbound::Team(ms)) => {
                        for m in ms {
                            file_team(&mut inbox, &mut spoke, m);
                        }
                        continue;
                    }
                    Some(Inbound::Comm) => continue,
                    Some(Inbound::Bad(why)) => {
                        errors += 1;
                        log(&why);
                        continue;
                    }
                    None => {
                        resend(&last_ts, &mut last_sent);
                        continue;
                    }
                }
            }
        };
        let Some(pos) = sensor_position(&s, &name, grid).map_err(|why| log(&why)).ok() else { continue };
        if s.done {
            // The episode is over: nothing left to tell the team.
            last_ts = None;
            continue;
        }
        if acted == Some((s.episode, s.t)) {
            // The world sent this step's sensor again (an action or a team state was late):
            // the same team state and action again; receivers keep the first of each.
            repeat(&team_pub, &last_ts, topics::TEAM_STATE);
            repeat(&action_pub, &last_action, &topics::action(&name));
            resent = true;
            continue;
        }
        if acted.is_some() {
            let gap = gaps.borrow_mut().take_lost() > 0;
            crate::common::auto_copies_step(&mut auto, gap, std::mem::take(&mut resent));
        }
        if observer.episode() != Some(s.episode) || s.episode_start {
            observer.begin(s.episode);
            inbox.retain(|(e, _), _| *e >= s.episode);
        }
        step_timing("sensor", s.episode, s.t);
        let stamp = s.header.stamp;
        let detected = id.role == Role::Drone && s.detected;
        let ts = TeamState {
            header: header(stamp),
            episode: s.episode,
            t: s.t,
            agent_id: name.clone(),
            position: s.position.clone(),
            detected,
            last_comm: observer.my_comm() as u8,
        };
        match team_pub.publish(ts.clone()) {
            Ok(()) => count_published(topics::TEAM_STATE),
            Err(e) => log(&format!("publishing the team state failed: {e:?}")),
        }
        last_ts = Some(ts);
        last_sent = Instant::now();
        // Wait for the teammates of this step.
        let deadline = Instant::now() + cfg.team_timeout;
        loop {
            for k in spoke.drain(..) {
                team_wait.heard(k);
            }
            let heard: Vec<bool> = inbox
                .get(&(s.episode, s.t))
                .map_or_else(|| vec![false; nd + nr], |r| r.iter().map(Option::is_some).collect());
            if team_wait.complete(me_k, &heard) || Instant::now() >= deadline || stopping() {
                break;
            }
            match next_before(&mut events, deadline.min(last_sent + RESEND)) {
                Some(Inbound::Team(ms)) => {
                    for m in ms {
                        file_team(&mut inbox, &mut spoke, m);
                    }
                }
                // This step's sensor again: a teammate may have lost my team state.
                Some(Inbound::Sensor(again)) if (again.episode, again.t) == (s.episode, s.t) && !again.done => {
                    repeat(&team_pub, &last_ts, topics::TEAM_STATE);
                    last_sent = Instant::now();
                    resent = true;
                }
                Some(Inbound::Sensor(next)) => pending.push_back(next),
                Some(Inbound::Comm) => {}
                Some(Inbound::Bad(why)) => {
                    errors += 1;
                    log(&why);
                }
                None => resend(&last_ts, &mut last_sent),
            }
        }
        step_timing("team", s.episode, s.t);
        let row = inbox.remove(&(s.episode, s.t)).unwrap_or_default();
        let heard: Vec<bool> = (0..nd + nr).map(|k| row.get(k).is_some_and(Option::is_some)).collect();
        let was_waited: Vec<bool> = (0..nd + nr).map(|k| team_wait.waits_for(k)).collect();
        team_wait.record(me_k, &heard);
        for (k, &waited) in was_waited.iter().enumerate() {
            if waited && !team_wait.waits_for(k) {
                log(&format!(
                    "episode {} t {}: teammate {k} sent no team state for {SILENT_AFTER} steps; not waited for until it speaks",
                    s.episode, s.t
                ));
            }
        }
        inbox.retain(|&(e, t), _| (e, t) > (s.episode, s.t));
        let team: Vec<Teammate> = (0..nd + nr)
            .map(|k| match row.get(k).and_then(Option::as_ref) {
                Some(m) => match from_msg_cell(grid, &m.position) {
                    Some(p) => Teammate::Heard(Heard {
                        pos: p,
                        detected: m.detected,
                        comm: comm_of(m.last_comm).unwrap_or(Comm::None),
                    }),
                    None => {
                        log(&format!("ignored {}'s off-grid team state {:?}", m.agent_id, m.position));
                        Teammate::Ignored
                    }
                },
                None => Teammate::Silent,
            })
            .collect();
        let (obs, absent) = observer.observe(pos, detected, &team);
        let waited_absent = absent.iter().filter(|&&k| was_waited[k]).count();
        if waited_absent > 0 && s.t > 0 {
            log(&format!("episode {} t {}: no team state from {waited_absent} teammate(s) in time", s.episode, s.t));
        }
        let ctx = PolicyContext { seed: s.seed, episode: s.episode, t: s.t as usize };
        let action: usize = match (brain, id.role) {
            (Some(p), role) => p.greedy(role, obs).unwrap_or(role.stay_action()),
            (None, Role::Drone) => RandomPatrol::drone_action(&ctx, id.index).index(),
            (None, _) => RandomPatrol::ranger_move(&ctx, id.index).index(),
        };
        step_timing("decided", s.episode, s.t);
        let msg =
            Action { header: header(stamp), episode: s.episode, t: s.t, agent_id: name.clone(), action: action as u8 };
        last_action = Some(send_action(&action_pub, msg));
        acted = Some((s.episode, s.t));
        observer.acted(action);
        if id.role == Role::Drone {
            // Signal and Notify carry the same fields.
            macro_rules! comm {
                ($publisher:expr, $msg:ident, $topic:expr) => {
                    if let Some(p) = &$publisher {
                        let m = $msg {
                            header: header(stamp),
                            episode: s.episode,
                            t: s.t,
                            drone_id: name.clone(),
                            cell: s.position.clone(),
                        };
                        if p.publish(m).is_ok() {
                            count_published($topic);
                        }
                    }
                };
            }
            match observer.my_comm() {
                Comm::Signal => comm!(signal_pub, Signal, topics::DRONES_SIGNAL),
                Comm::Notify => comm!(notify_pub, Notify, topics::DRONES_NOTIFY),
                Comm::None => {}
            }
        }
    }
    if errors > 0 {
        log(&format!("stopping ({errors} undecodable samples dropped)"));
    }
    Ok(())
}

fn run_attacker(cfg: AgentConfig) -> Result<()> {
    let id = cfg.id;
    let name = id.to_string();
    let game = Arc::clone(&cfg.game);
    let grid = game.grid();
    let mut brain = AttackerBrain::new(id.index, game.cells());
    let mut rn = RosNode::start_with(&name, cfg.params.clone())?;
    let sensor_sub: Subscription<AgentSensor> = rn.lockstep_subscription(&topics::sensor(&name))?;
    let action_pub: Publisher<Action> = rn.publisher(&topics::action(&name))?;
    let signal_sub: Option<Subscription<Signal>> =
        if comm_readers(id.role, cfg.team).0 { Some(rn.lockstep_subscription(topics::DRONES_SIGNAL)?) } else { None };
    log("ready (heuristic attacker)");
    let mut episode: Option<u64> = None;
    let mut acted: Option<(u64, u32)> = None;
    let mut last_action: Option<Action> = None;
    let mut errors = 0u32;
    let mut signals = 0usize;
    let gaps = Gaps::default();
    let mut streams = vec![inbound(&sensor_sub, "sensor", Inbound::Sensor, &gaps)];
    if let Some(sub) = &signal_sub {
        streams.push(inbound(sub, "drones/signal", |_| Inbound::Comm, &gaps));
    }
    let mut events = merge(streams);
    // `--copies auto`'s evidence: gaps in the samples read, and this step's sensor again.
    let mut auto = crate::common::auto_copies_from_env();
    let mut resent = false;
    while !stopping() {
        let s = match next_before(&mut events, Instant::now() + Duration::from_millis(100)) {
            Some(Inbound::Sensor(s)) => s,
            Some(Inbound::Comm) => {
                signals += 1;
                continue;
            }
            Some(Inbound::Bad(why)) => {
                errors += 1;
                log(&why);
                continue;
            }
            Some(Inbound::Team(_)) | None => continue,
        };
        let Some(pos) = sensor_position(&s, &name, grid).map_err(|why| log(&why)).ok() else { continue };
        if s.done {
            continue;
        }
        if acted == Some((s.episode, s.t)) {
            // This step's sensor again: the same action again (the world keeps the first).
            repeat(&action_pub, &last_action, &topics::action(&name));
            resent = true;
            continue;
        }
        if acted.is_some() {
            let gap = gaps.borrow_mut().take_lost() > 0;
            crate::common::auto_copies_step(&mut auto, gap, std::mem::take(&mut resent));
        }
        if s.episode_start || episode != Some(s.episode) {
            episode = Some(s.episode);
            let cells: Option<Vec<usize>> = s.defender_allocation.iter().map(|c| from_msg_cell(grid, c)).collect();
            match cells {
                Some(c) if s.episode_start && c.len() == game.n_defenders() => {
                    let s_av = attractiveness(&game, &c);
                    brain.begin_episode(&s_av, game.scenario().attacker.score_rate, pos);
                }
                _ => log(&format!(
                    "episode {}: joined without the defenders' allocation (t {}); keeping the old score map",
                    s.episode, s.t
                )),
            }
        }
        step_timing("sensor", s.episode, s.t);
        if s.t > 0 {
            brain.observe(pos);
        }
        let mv = if s.status == AgentSensor::STATUS_ACTIVE {
            brain.choose(&game, pos, s.seed, s.episode, s.t as usize)
        } else {
            Move::Stay
        };
        let msg = Action {
            header: header(s.header.stamp),
            episode: s.episode,
            t: s.t,
            agent_id: name.clone(),
            action: mv.index() as u8,
        };
        last_action = Some(send_action(&action_pub, msg));
        acted = Some((s.episode, s.t));
    }
    log(&format!("stopping ({signals} drone signals seen, {errors} undecodable samples dropped)"));
    Ok(())
}

/// The agent's cell from a sensor message addressed to `name`; why it is ignored otherwise.
fn sensor_position(s: &AgentSensor, name: &str, grid: gsg_core::Grid) -> Result<usize, String> {
    if s.agent_id != name {
        return Err(format!("ignored a sensor message addressed to {:?}", s.agent_id));
    }
    from_msg_cell(grid, &s.position)
        .ok_or_else(|| format!("ignored a sensor message with an off-grid position {:?}", s.position))
}

/// Publishes a step's action (counted for the `published` report; a failure is logged, not
/// fatal: the world's resend asks again) and returns it, kept to answer a repeated sensor.
fn send_action(publisher: &Publisher<Action>, msg: Action) -> Action {
    match publisher.publish(msg.clone()) {
        Ok(()) => count_published(&topics::action(&msg.agent_id)),
        Err(e) => log(&format!("publishing the action failed: {e:?}")),
    }
    step_timing("acted", msg.episode, msg.t);
    msg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn comm_readers_are_the_contracts_direct_and_only_the_attackers_signal_with_the_relay() {
        for team in [TeamMode::Direct, TeamMode::Relay] {
            assert_eq!(comm_readers(Role::Attacker, team), (true, false), "attackers never read notify");
        }
        for role in [Role::Drone, Role::Ranger] {
            assert_eq!(comm_readers(role, TeamMode::Direct), (true, true));
            assert_eq!(comm_readers(role, TeamMode::Relay), (false, false), "the relay's team/states carries comms");
        }
    }

    #[test]
    fn a_teammate_silent_for_three_steps_is_not_waited_for_until_it_speaks() {
        // Me = 0; teammates 1 and 2; teammate 2 never speaks.
        let mut w = TeamWait::new(3);
        let heard_1 = [false, true, false];
        for _ in 0..SILENT_AFTER {
            assert!(!w.complete(0, &heard_1), "still waiting for 2");
            w.record(0, &heard_1);
        }
        assert!(!w.waits_for(2) && w.waits_for(1) && w.complete(0, &heard_1));
        // Teammate 1 is still waited for.
        assert!(!w.complete(0, &[false, false, false]));
        // 2 speaks (late, any step): waited for again.
        w.heard(2);
        assert!(w.waits_for(2) && !w.complete(0, &heard_1));
        // Two misses are not enough.
        w.record(0, &heard_1);
        w.record(0, &heard_1);
        assert!(w.waits_for(2));
        // Silent again: not waited for, across episodes too (there is no per-episode reset).
        w.record(0, &heard_1);
        assert!(!w.waits_for(2));
    }

    #[test]
    fn a_healthy_team_is_always_waited_for() {
        let mut w = TeamWait::new(5);
        let all = [true; 5];
        for _ in 0..100 {
            w.record(2, &all);
        }
        assert!((0..5).all(|k| w.waits_for(k)));
        assert!(!w.complete(2, &[true, true, true, true, false]));
        assert!(w.complete(2, &all));
    }
}
