//! The team relay `/gsg/team_relay` (`gsg launch --team relay`, docs/ros2.md, "The team
//! relay"): it reads every defender's `TeamState` on `/gsg/team/state` and publishes, per step,
//! one `TeamStates` on `/gsg/team/states` carrying all of them, which the defenders read instead
//! of each other's. A step then costs 2n deliveries among n defenders instead of n(n-1).
//!
//! Invariant: a defender hears, through the relay, exactly the team states it would have heard
//! directly (the same samples, unchanged), so with every defender alive the observations, the
//! actions and the trace are those of the direct graph and of in-process play. The rules of
//! when a step's states go out are [`TeamRelay`], pure and tested here; the node is its adapter.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Result;
use gsg_core::{AgentId, Game};
use gsg_msgs::ros2_client::{Publisher, Subscription};
use gsg_msgs::{TeamState, TeamStates, topics};

use crate::agent::TeamWait;
use crate::common::{RosNode, count_published, log, next_before, set_label, stopping};
use crate::observer::team_slot;

/// Steps the relay keeps open at once, whatever peers send (the earliest kept).
pub const MAX_OPEN_STEPS: usize = 64;

/// A sent step goes out again on a repeated state at most this often: the defenders that repeat
/// their state together (the world's resend, their periodic resend) get one sample, not one each.
pub const REPEAT_GAP: Duration = Duration::from_millis(3);

/// How long the relay waits for a step's silent defenders before it sends those heard: 0.8 of
/// the defenders' team timeout, so the partial step reaches them before they give up waiting.
pub fn relay_timeout(team_timeout: Duration) -> Duration {
    (team_timeout * 4 / 5).max(Duration::from_millis(1))
}

struct Row {
    states: Vec<Option<TeamState>>,
    opened: Instant,
    /// When the step last went out (`None`: not yet).
    sent: Option<Instant>,
}

/// The relay's state: the open steps' team states, and which defenders it waits for
/// ([`TeamWait`]: one silent for [`crate::agent::SILENT_AFTER`] steps is not waited for until it
/// speaks again, as a defender does).
pub struct TeamRelay {
    team: usize,
    timeout: Duration,
    wait: TeamWait,
    rows: BTreeMap<(u64, u32), Row>,
    /// Steps first sent since [`TeamRelay::take_ended`] last reported.
    ended: u64,
    /// Whether a defender repeated its state of a step already sent since then.
    repeated: bool,
}

/// No defender is "me" for the relay: it waits for all of them.
const NOBODY: usize = usize::MAX;

impl TeamRelay {
    pub fn new(team: usize, timeout: Duration) -> TeamRelay {
        TeamRelay { team, timeout, wait: TeamWait::new(team), rows: BTreeMap::new(), ended: 0, repeated: false }
    }

    fn heard(row: &Row) -> Vec<bool> {
        row.states.iter().map(Option::is_some).collect()
    }

    /// Files defender `k`'s state `m` (arrived at `now`); returns the sample to publish now, if
    /// any: the step once every waited-for defender is heard, and a step already sent again when a
    /// state of it arrives late, or is repeated (a defender missed the relay's sample) at least
    /// [`REPEAT_GAP`] after the step last went out.
    pub fn offer(&mut self, k: usize, m: TeamState, now: Instant) -> Option<TeamStates> {
        if k >= self.team {
            return None;
        }
        self.wait.heard(k);
        let key = (m.episode, m.t);
        if !self.rows.contains_key(&key) {
            // Bounded: keep the earliest steps (a far-future key from a bad peer goes first).
            while self.rows.len() >= MAX_OPEN_STEPS {
                let Some(&last) = self.rows.keys().next_back() else { break };
                if last < key {
                    return None;
                }
                self.rows.remove(&last);
            }
            self.rows.insert(key, Row { states: (0..self.team).map(|_| None).collect(), opened: now, sent: None });
        }
        let row = self.rows.get_mut(&key).expect("inserted above");
        let fresh = row.states[k].is_none();
        if fresh {
            row.states[k] = Some(m);
        }
        if let Some(at) = row.sent {
            // A repeat after the step went out: that defender may have lost the relay's sample.
            self.repeated |= !fresh;
            if fresh || now.saturating_duration_since(at) >= REPEAT_GAP {
                row.sent = Some(now);
                return self.sample(key);
            }
            return None;
        }
        if self.wait.complete(NOBODY, &Self::heard(row)) {
            return self.sent(key, now);
        }
        None
    }

    /// The samples of the steps whose wait ran out by `now` (with the states heard so far),
    /// earliest first.
    pub fn expired(&mut self, now: Instant) -> Vec<TeamStates> {
        let due: Vec<(u64, u32)> = self
            .rows
            .iter()
            .filter(|(_, r)| r.sent.is_none() && now.saturating_duration_since(r.opened) >= self.timeout)
            .map(|(&k, _)| k)
            .collect();
        due.into_iter().filter_map(|k| self.sent(k, now)).collect()
    }

    /// When the next unsent step's wait runs out.
    pub fn next_deadline(&self) -> Option<Instant> {
        self.rows.values().filter(|r| r.sent.is_none()).map(|r| r.opened + self.timeout).min()
    }

    /// Marks `key` sent for the first time and returns its sample: its defenders' attendance
    /// counts for [`TeamWait`], and the steps sent before it are over (a defender got this step's
    /// sensor, so the world has finished every earlier step). An earlier step not yet sent waits
    /// for its own timeout.
    fn sent(&mut self, key: (u64, u32), now: Instant) -> Option<TeamStates> {
        let row = self.rows.get_mut(&key)?;
        row.sent = Some(now);
        self.ended += 1;
        let heard = Self::heard(row);
        self.wait.record(NOBODY, &heard);
        let sample = self.sample(key);
        self.rows.retain(|&k, r| k >= key || r.sent.is_none());
        sample
    }

    /// The sample of step `key` (open or sent, not yet closed): the states heard, in defender order.
    pub fn sample(&self, key: (u64, u32)) -> Option<TeamStates> {
        let row = self.rows.get(&key)?;
        let states: Vec<TeamState> = row.states.iter().flatten().cloned().collect();
        let first = states.first()?;
        Some(TeamStates { header: first.header.clone(), episode: key.0, t: key.1, states })
    }

    /// `--copies auto`'s per-step report: once a step has gone out since the last report, whether
    /// a defender repeated its state of a step already sent meanwhile (`None` while no step has:
    /// the repeat is kept for the next report).
    pub fn take_ended(&mut self) -> Option<bool> {
        (self.ended > 0).then(|| {
            self.ended = 0;
            std::mem::take(&mut self.repeated)
        })
    }

    /// Whether defender `k` is still waited for.
    pub fn waits_for(&self, k: usize) -> bool {
        self.wait.waits_for(k)
    }
}

pub struct RelayConfig {
    pub game: Arc<Game>,
    /// The defenders' team timeout (the relay waits [`relay_timeout`] of it).
    pub team_timeout: Duration,
    pub params: crate::common::Params,
}

pub fn run(cfg: RelayConfig) -> Result<()> {
    let name = "team_relay";
    set_label(name);
    let game = Arc::clone(&cfg.game);
    let team = game.n_drones() + game.n_rangers();
    let mut rn = RosNode::start_with(name, cfg.params.clone())?;
    let states_sub: Subscription<TeamState> = rn.lockstep_subscription(topics::TEAM_STATE)?;
    let relay_pub: Publisher<TeamStates> = rn.publisher(topics::TEAM_STATES)?;
    let timeout = relay_timeout(cfg.team_timeout);
    log(&format!("relaying team/state to team/states for {team} defenders (wait {} ms)", timeout.as_millis()));
    let mut relay = TeamRelay::new(team, timeout);
    // `--copies auto`: the relay sends the defenders' per-step input, so it judges its copies
    // as they do (gaps in what it reads; repeats of a sent step).
    let mut auto = crate::common::auto_copies_from_env();
    let mut gaps = crate::auto_copies::SeqGaps::default();
    let mut stream = Box::pin(states_sub.async_stream());
    let publish = |s: TeamStates| match relay_pub.publish(s) {
        Ok(()) => count_published(topics::TEAM_STATES),
        Err(e) => log(&format!("publishing team/states failed: {e:?}")),
    };
    while !stopping() {
        let until = relay.next_deadline().unwrap_or_else(|| Instant::now() + Duration::from_millis(100));
        match next_before(&mut stream, until) {
            Some(Ok((m, info))) => {
                crate::common::sample_seen(&mut gaps, &info);
                let Some(k) = AgentId::parse(&m.agent_id).and_then(|a| team_slot(&game, a)) else {
                    log(&format!("ignored a team state from unknown agent {:?}", m.agent_id));
                    continue;
                };
                if let Some(s) = relay.offer(k, m, Instant::now()) {
                    publish(s);
                }
            }
            Some(Err(e)) => log(&format!("undecodable sample on team/state: {e:?}")),
            None => {}
        }
        for s in relay.expired(Instant::now()) {
            publish(s);
        }
        if let Some(repeated) = relay.take_ended() {
            crate::common::auto_copies_step(&mut auto, gaps.take_lost() > 0, repeated);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(k: usize, episode: u64, t: u32) -> TeamState {
        TeamState { episode, t, agent_id: format!("drone_{k}"), ..TeamState::default() }
    }

    const MS: Duration = Duration::from_millis(1);

    /// The step of a sample.
    fn key(s: Option<TeamStates>) -> Option<(u64, u32)> {
        s.map(|s| (s.episode, s.t))
    }

    fn keys(v: Vec<TeamStates>) -> Vec<(u64, u32)> {
        v.into_iter().map(|s| (s.episode, s.t)).collect()
    }

    #[test]
    fn a_step_goes_out_once_every_defender_is_heard_and_again_on_a_repeat() {
        let t0 = Instant::now();
        let mut r = TeamRelay::new(3, 100 * MS);
        assert_eq!(key(r.offer(0, state(0, 0, 0), t0)), None);
        assert_eq!(key(r.offer(2, state(2, 0, 0), t0)), None);
        assert_eq!(key(r.offer(1, state(1, 0, 0), t0)), Some((0, 0)));
        let s = r.sample((0, 0)).unwrap();
        assert_eq!(s.states.iter().map(|m| m.agent_id.as_str()).collect::<Vec<_>>(), ["drone_0", "drone_1", "drone_2"]);
        // A repeated state (a defender lost the relay's sample): the same sample again, once for
        // the repeats that come together.
        assert_eq!(key(r.offer(1, state(1, 0, 0), t0)), None, "within REPEAT_GAP of the first");
        let later = t0 + REPEAT_GAP;
        assert_eq!(key(r.offer(1, state(1, 0, 0), later)), Some((0, 0)));
        assert_eq!(key(r.offer(0, state(0, 0, 0), later)), None);
        assert_eq!(r.sample((0, 0)).unwrap(), s);
        assert!(r.expired(t0 + 1000 * MS).is_empty(), "nothing left unsent");
    }

    /// The per-step report for `--copies auto`: one per step sent, with the repeats of sent steps
    /// (not a defender's repeat before its step went out).
    #[test]
    fn each_sent_step_is_reported_once_with_the_repeats_after_it() {
        let t0 = Instant::now();
        let mut r = TeamRelay::new(2, 100 * MS);
        assert_eq!(r.take_ended(), None);
        r.offer(0, state(0, 0, 0), t0);
        r.offer(0, state(0, 0, 0), t0);
        assert_eq!(r.take_ended(), None, "not sent yet: nothing to report");
        r.offer(1, state(1, 0, 0), t0);
        assert_eq!(r.take_ended(), Some(false), "a repeat before the step went out is no evidence");
        assert_eq!(r.take_ended(), None);
        r.offer(1, state(1, 0, 0), t0 + REPEAT_GAP);
        assert_eq!(r.take_ended(), None, "the repeat waits for the next step");
        r.offer(0, state(0, 0, 1), t0);
        r.offer(1, state(1, 0, 1), t0);
        assert_eq!(r.take_ended(), Some(true));
        r.offer(0, state(0, 0, 2), t0);
        assert_eq!(keys(r.expired(t0 + 100 * MS)), vec![(0, 2)]);
        assert_eq!(r.take_ended(), Some(false), "a step sent on its timeout counts too");
    }

    #[test]
    fn a_silent_defender_is_waited_for_up_to_the_timeout_then_not_until_it_speaks() {
        let t0 = Instant::now();
        let timeout = 100 * MS;
        let mut r = TeamRelay::new(2, timeout);
        let mut now = t0;
        for t in 0..crate::agent::SILENT_AFTER {
            assert_eq!(key(r.offer(0, state(0, 0, t), now)), None);
            assert_eq!(r.next_deadline(), Some(now + timeout));
            assert!(r.expired(now + timeout - MS).is_empty());
            now += timeout;
            assert_eq!(keys(r.expired(now)), vec![(0, t)]);
            assert_eq!(r.sample((0, t)).unwrap().states.len(), 1, "the partial step");
        }
        assert!(!r.waits_for(1));
        let t = crate::agent::SILENT_AFTER;
        assert_eq!(key(r.offer(0, state(0, 0, t), now)), Some((0, t)), "not waited for: at once");
        // It speaks again (late for step t: the step goes out again with it), and is waited for.
        assert_eq!(key(r.offer(1, state(1, 0, t), now)), Some((0, t)));
        assert_eq!(r.sample((0, t)).unwrap().states.len(), 2);
        assert!(r.waits_for(1));
        assert_eq!(key(r.offer(0, state(0, 0, t + 1), now)), None);
    }

    #[test]
    fn steps_whose_wait_runs_out_together_all_go_out() {
        let t0 = Instant::now();
        let mut r = TeamRelay::new(2, 100 * MS);
        assert_eq!(key(r.offer(0, state(0, 0, 1), t0)), None);
        assert_eq!(key(r.offer(0, state(0, 0, 2), t0 + MS)), None);
        let out = r.expired(t0 + 101 * MS);
        assert_eq!(keys(out.clone()), vec![(0, 1), (0, 2)], "the later one does not close the earlier one first");
        assert!(out.iter().all(|s| s.states.len() == 1 && s.states[0].agent_id == "drone_0"));
    }

    #[test]
    fn a_sent_step_closes_the_earlier_ones_and_bad_input_is_bounded() {
        let t0 = Instant::now();
        let mut r = TeamRelay::new(2, 100 * MS);
        assert_eq!(key(r.offer(0, state(0, 0, 4), t0)), None);
        assert_eq!(key(r.offer(0, state(0, 0, 5), t0)), None);
        assert_eq!(key(r.offer(1, state(1, 0, 5), t0)), Some((0, 5)));
        assert!(r.sample((0, 4)).is_some(), "step 4 was not sent: it waits for its timeout");
        assert_eq!(key(r.offer(0, state(0, 0, 6), t0)), None);
        assert_eq!(key(r.offer(1, state(1, 0, 6), t0)), Some((0, 6)));
        assert!(r.sample((0, 5)).is_none(), "step 5 is over once step 6 went out");
        assert_eq!(keys(r.expired(t0 + 100 * MS)), vec![(0, 4)]);
        assert_eq!(key(r.offer(7, state(7, 0, 6), t0)), None, "no such defender");
        // A flood of far-future steps keeps at most MAX_OPEN_STEPS open, the earliest first.
        for t in 0..(2 * MAX_OPEN_STEPS as u32) {
            r.offer(0, state(0, 1_000_000, t), t0);
        }
        assert!(r.rows.len() <= MAX_OPEN_STEPS);
        assert!(r.sample((0, 6)).is_some(), "the real step is kept");
        assert_eq!(key(r.offer(1, state(1, 0, 7), t0)), None);
        assert!(r.rows.contains_key(&(0, 7)), "an earlier step still gets in");
    }
}
