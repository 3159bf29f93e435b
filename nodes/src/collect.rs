//! The world's rule for collecting one step's actions (contract §3, the lockstep protocol): it
//! waits for every agent up to the step timeout; an agent that missed [`SILENT_AFTER`] steps in
//! a row (dead, never discovered) is waited for only a tenth of the timeout once everyone else
//! has acted, so one lost node does not slow the whole graph to a step per timeout; any message
//! on its action topic under its own name makes it a full member again. While an action is
//! missing the world sends the step's sensors again every `resend_after` (or, in a graph whose
//! healthy steps take longer, twice its typical time to an action), backing off after
//! [`RESEND_STEADY`] rounds up to [`RESEND_BACKOFF_MAX`] (to the agents whose action is missing,
//! and to every defender while a defender's is, so a lost team state is sent again too): a lost
//! sample is then repaired at once instead of at the transport's next periodic heartbeat. Pure:
//! the world node feeds it the clock and the samples.

use std::time::{Duration, Instant};

/// Steps in a row an agent may miss before it is waited for only briefly.
pub const SILENT_AFTER: u32 = 3;

/// The world's default first resend (ms after the sensors; `gsg node world --resend-ms`).
pub const RESEND_MS: u64 = 5;

/// The first resend rounds of a step come `resend_after` apart (lost samples, even several in a
/// row at 30% loss, are repaired within milliseconds); from this round on each waits twice as
/// long as the one before, up to [`RESEND_BACKOFF_MAX`], so an agent that is merely slow (a
/// human at the controls) is not flooded.
pub const RESEND_STEADY: u32 = 4;
pub const RESEND_BACKOFF_MAX: Duration = Duration::from_millis(50);

/// The first resend of a step comes no earlier than this many times the graph's typical time to
/// a defender's action (the fastest defender's recent fastest answer, see
/// [`ActionCollector::first_resend`]): a big graph whose healthy steps take longer than
/// `resend_after` is then not sent every sensor again each step (each resend makes every
/// defender repeat its team state to every teammate, which slows the step further). Defenders,
/// because they answer only after the team exchange (attackers answer at once); each one's
/// fastest recent answer, not its latest, and the fastest of them, so answers delayed by lost
/// samples (even most of them, at 30% loss) do not lengthen the estimate: an agent's drops to
/// a fast answer at once and rises by [`TYPICAL_RISE`] of the excess per slower one.
pub const RESEND_TYPICAL_FACTOR: u32 = 2;
pub const TYPICAL_RISE: f64 = 1.0 / 16.0;

/// A recent-fastest estimate after one more answer that took `x`: down to a faster answer at
/// once, up by [`TYPICAL_RISE`] of the excess for a slower one.
fn follow_fastest(estimate: Option<Duration>, x: Duration) -> Duration {
    match estimate {
        Some(m) if x > m => m + (x - m).mul_f64(TYPICAL_RISE),
        _ => x,
    }
}

/// Who is silent, across steps and episodes.
#[derive(Clone, Debug)]
pub struct ActionCollector {
    step_timeout: Duration,
    /// Consecutive steps each agent missed.
    missed: Vec<u32>,
    /// Which agents are defenders (they wait for each other's team states).
    defenders: Vec<bool>,
    resend_after: Option<Duration>,
    /// Each agent's recent fastest time from the sensors to its action.
    fastest: Vec<Option<Duration>>,
}

/// One step's collection.
#[derive(Clone, Debug)]
pub struct StepActions {
    pub got: Vec<Option<u8>>,
    deadline: Instant,
    grace: Option<Instant>,
    next_resend: Option<Instant>,
    /// The wait before the next resend after that one.
    resend_gap: Duration,
    /// Resend rounds so far.
    rounds: u32,
    /// Sensors sent again this step.
    pub resent: u32,
    started: Instant,
    /// When each action came in (recorded by [`StepActions::take`]).
    arrived: Vec<Option<Instant>>,
}

impl StepActions {
    /// Agent `k`'s action for this step came in at `now`.
    pub fn take(&mut self, k: usize, action: u8, now: Instant) {
        if let (Some(g), Some(a)) = (self.got.get_mut(k), self.arrived.get_mut(k)) {
            *g = Some(action);
            *a = Some(now);
        }
    }
}

/// An agent whose action did not come in time.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Missed {
    pub agent: usize,
    /// How long the world waited for it.
    pub waited: Duration,
    /// This miss made it silent (from the next step it is waited for only briefly).
    pub now_silent: bool,
}

impl ActionCollector {
    /// `defenders[k]`: agent `k` is a drone or ranger. `resend_after`: how long after the sensors
    /// (and after each resend) a missing action makes the world send the sensors again; `None`:
    /// never.
    pub fn new(defenders: Vec<bool>, step_timeout: Duration, resend_after: Option<Duration>) -> ActionCollector {
        let n = defenders.len();
        ActionCollector { step_timeout, missed: vec![0; n], defenders, resend_after, fastest: vec![None; n] }
    }

    /// When a step's first resend is due after its sensors: `resend_after`, or
    /// [`RESEND_TYPICAL_FACTOR`] times the fastest defender's recent fastest answer (the fastest
    /// agent's without defenders) if that is later (at most half the step timeout); `None`
    /// without resends.
    pub fn first_resend(&self) -> Option<Duration> {
        let r = self.resend_after?;
        let of = |defenders: bool| {
            self.fastest.iter().zip(&self.defenders).filter(|&(_, &d)| d == defenders).filter_map(|(f, _)| *f).min()
        };
        let typical = of(true).or_else(|| of(false)).unwrap_or_default();
        Some(r.max((typical * RESEND_TYPICAL_FACTOR).min(self.step_timeout / 2)))
    }

    /// How long a silent agent is waited for once the others have acted.
    pub fn grace(&self) -> Duration {
        self.step_timeout / 10
    }

    fn silent(&self, k: usize) -> bool {
        self.missed[k] >= SILENT_AFTER
    }

    /// A step whose sensors went out at `now`.
    pub fn begin(&self, now: Instant) -> StepActions {
        let first = self.first_resend();
        StepActions {
            got: vec![None; self.missed.len()],
            deadline: now + self.step_timeout,
            grace: None,
            next_resend: first.map(|r| now + r),
            resend_gap: first.unwrap_or_default(),
            rounds: 0,
            resent: 0,
            started: now,
            arrived: vec![None; self.missed.len()],
        }
    }

    /// Until when the world waits for the next sample at `now`: `now` itself once every action
    /// is in (take what is already queued, no sleep); the grace's end once only silent agents
    /// are missing; else the step's deadline; and no later than the next resend.
    pub fn wait_until(&self, step: &mut StepActions, now: Instant) -> Instant {
        let end = if step.got.iter().all(Option::is_some) {
            return now;
        } else if step.got.iter().enumerate().all(|(k, g)| g.is_some() || self.silent(k)) {
            *step.grace.get_or_insert_with(|| (now + self.grace()).min(step.deadline))
        } else {
            step.deadline
        };
        step.next_resend.map_or(end, |r| r.min(end))
    }

    /// Whether the step is over at `now`: every action in, or its wait (deadline or grace) ended.
    pub fn over(&self, step: &StepActions, now: Instant) -> bool {
        step.got.iter().all(Option::is_some) || now >= step.grace.unwrap_or(step.deadline).min(step.deadline)
    }

    /// The agents whose sensors are to be sent again at `now` (none while the resend is not
    /// due): those whose action is missing, and every defender while a defender's is.
    pub fn resend_due(&self, step: &mut StepActions, now: Instant) -> Vec<usize> {
        let Some(r) = step.next_resend else { return vec![] };
        if now < r || self.over(step, now) {
            return vec![];
        }
        step.rounds += 1;
        if step.rounds >= RESEND_STEADY {
            step.resend_gap = (step.resend_gap * 2).min(RESEND_BACKOFF_MAX.max(step.resend_gap));
        }
        step.next_resend = Some(now + step.resend_gap);
        let defender_missing = step.got.iter().zip(&self.defenders).any(|(g, &d)| d && g.is_none());
        let to: Vec<usize> =
            (0..step.got.len()).filter(|&k| step.got[k].is_none() || (defender_missing && self.defenders[k])).collect();
        step.resent += to.len() as u32;
        to
    }

    /// A message on agent `k`'s action topic under its own name (valid or not, any step): it is a
    /// full member again.
    pub fn heard(&mut self, k: usize) {
        if let Some(m) = self.missed.get_mut(k) {
            *m = 0;
        }
    }

    /// Ends the step: the agents that missed it.
    pub fn finish(&mut self, step: &StepActions) -> Vec<Missed> {
        for (f, a) in self.fastest.iter_mut().zip(&step.arrived) {
            if let Some(a) = a {
                *f = Some(follow_fastest(*f, a.saturating_duration_since(step.started)));
            }
        }
        let mut out = Vec::new();
        for (k, g) in step.got.iter().enumerate() {
            if g.is_some() {
                self.missed[k] = 0;
                continue;
            }
            let briefly = step.grace.is_some() && self.silent(k);
            self.missed[k] += 1;
            out.push(Missed {
                agent: k,
                waited: if briefly { self.grace() } else { self.step_timeout },
                now_silent: self.missed[k] == SILENT_AFTER,
            });
        }
        out
    }
}

/// The longest wait for the allocator's answer before a request is sent again (also the wait
/// without resends, `--resend-ms 0`).
pub const REQUEST_RESEND_MAX: Duration = Duration::from_secs(1);

/// When the world sends a deployment request again (a lost request or answer: the service's
/// reliable QoS repairs it only at the transport's periodic heartbeat, once per episode and side
/// under loss). The first wait is `resend_after` or [`RESEND_TYPICAL_FACTOR`] times the fastest
/// recent answer if longer (as [`ActionCollector::first_resend`]: a slow allocator is not asked
/// twice for each deployment); each later one doubles, up to [`REQUEST_RESEND_MAX`]. A request is
/// idempotent: the same side, episode and seed give the same cells, whichever try is answered.
#[derive(Clone, Debug)]
pub struct RequestTimer {
    resend_after: Option<Duration>,
    fastest: Option<Duration>,
}

impl RequestTimer {
    pub fn new(resend_after: Option<Duration>) -> RequestTimer {
        RequestTimer { resend_after, fastest: None }
    }

    /// How long to wait for an answer after try `tries` (1 for the first request).
    pub fn wait(&self, tries: u32) -> Duration {
        let Some(r) = self.resend_after else { return REQUEST_RESEND_MAX };
        let first = r.max(self.fastest.unwrap_or_default() * RESEND_TYPICAL_FACTOR).min(REQUEST_RESEND_MAX);
        first.saturating_mul(1 << tries.saturating_sub(1).min(16)).min(REQUEST_RESEND_MAX)
    }

    /// A try was answered `latency` after it was sent: the estimate drops to a faster answer at
    /// once and rises by [`TYPICAL_RISE`] of the excess per slower one.
    pub fn answered(&mut self, latency: Duration) {
        self.fastest = Some(follow_fastest(self.fastest, latency));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const T: Duration = Duration::from_millis(500);

    proptest! {
        /// Whatever arrives when: the world never waits past the deadline, waits for the deadline
        /// while a member is missing, waits at most the grace for silent agents once the members
        /// are in, and an agent is silent exactly after SILENT_AFTER misses in a row.
        #[test]
        fn the_world_waits_for_members_fully_and_for_silent_agents_briefly(
            steps in prop::collection::vec(prop::collection::vec(prop::option::of(0u64..600), 4), 1..12),
        ) {
            let mut c = ActionCollector::new(vec![false; 4], T, None);
            let mut misses = [0u32; 4];
            let t0 = Instant::now();
            for (i, arrivals) in steps.iter().enumerate() {
                let start = t0 + Duration::from_secs(i as u64);
                let mut s = c.begin(start);
                let silent: Vec<bool> = misses.iter().map(|&m| m >= SILENT_AFTER).collect();
                // Agents act at their arrival time (ms after the sensors) while the world waits.
                let mut order: Vec<(u64, usize)> = arrivals.iter().enumerate().filter_map(|(k, a)| a.map(|a| (a, k))).collect();
                order.sort();
                let mut now = start;
                let mut next = order.into_iter().peekable();
                // When the last member's action came in (the grace starts there).
                let mut members_in: Option<Instant> = None;
                loop {
                    let until = c.wait_until(&mut s, now);
                    prop_assert!(until <= start + T);
                    let members_missing = (0..4).any(|k| s.got[k].is_none() && !silent[k]);
                    let all_in = s.got.iter().all(Option::is_some);
                    if members_missing {
                        prop_assert_eq!(until, start + T);
                    } else if all_in {
                        prop_assert_eq!(until, now);
                    } else {
                        let from = *members_in.get_or_insert(now);
                        prop_assert_eq!(until, (from + T / 10).min(start + T), "only silent agents missing");
                    }
                    match next.peek() {
                        Some(&(a, k)) if start + Duration::from_millis(a) <= until => {
                            now = start + Duration::from_millis(a);
                            s.got[k] = Some(0);
                            c.heard(k);
                            next.next();
                        }
                        _ => break,
                    }
                }
                let missed = c.finish(&s);
                for k in 0..4 {
                    if s.got[k].is_some() {
                        prop_assert!(arrivals[k].is_some_and(|a| a <= 500));
                        misses[k] = 0;
                    } else {
                        misses[k] += 1;
                        let m = missed.iter().find(|m| m.agent == k).unwrap();
                        prop_assert_eq!(m.now_silent, misses[k] == SILENT_AFTER);
                        let briefly = silent[k] && members_in.is_some();
                        prop_assert_eq!(m.waited, if briefly { T / 10 } else { T });
                    }
                }
                prop_assert_eq!(missed.len(), s.got.iter().filter(|g| g.is_none()).count());
            }
        }
    }

    proptest! {
        /// With resends: never before the (doubling) gap since the sensors or the last resend, only
        /// while the step is not over, always to every agent whose action is missing (and every
        /// defender while a defender's is); the step ends when it would without them.
        #[test]
        fn sensors_are_sent_again_only_while_an_action_is_missing(
            arrivals in prop::collection::vec(prop::option::of(0u64..600), 4),
            defenders in prop::collection::vec(any::<bool>(), 4),
            every_ms in 1u64..200,
        ) {
            let every = Duration::from_millis(every_ms);
            let c = ActionCollector::new(defenders.clone(), T, Some(every));
            let start = Instant::now();
            let mut s = c.begin(start);
            let mut last_send = start;
            let mut gap = every;
            let mut rounds = 0u32;
            let mut now = start;
            let mut events: Vec<(u64, usize)> = arrivals.iter().enumerate().filter_map(|(k, a)| a.map(|a| (a, k))).collect();
            events.sort();
            let mut next = events.into_iter().peekable();
            loop {
                let to = c.resend_due(&mut s, now);
                if !to.is_empty() {
                    prop_assert!(now >= last_send + gap, "resent early");
                    last_send = now;
                    rounds += 1;
                    if rounds >= RESEND_STEADY {
                        gap = (gap * 2).min(RESEND_BACKOFF_MAX.max(gap));
                    }
                    let def_missing = (0..4).any(|k| defenders[k] && s.got[k].is_none());
                    for (k, &defender) in defenders.iter().enumerate() {
                        let want = s.got[k].is_none() || (def_missing && defender);
                        prop_assert_eq!(to.contains(&k), want);
                    }
                }
                let until = c.wait_until(&mut s, now);
                prop_assert!(until <= start + T);
                if s.got.iter().any(Option::is_none) {
                    prop_assert!(until <= last_send + gap || until <= now, "waits past a due resend");
                }
                match next.peek() {
                    Some(&(a, k)) if start + Duration::from_millis(a) <= until => {
                        now = start + Duration::from_millis(a);
                        s.got[k] = Some(1);
                        next.next();
                    }
                    _ => {
                        now = until;
                        if c.over(&s, now) {
                            break;
                        }
                    }
                }
            }
            let all_in = arrivals.iter().all(|a| a.is_some_and(|a| a <= 500));
            if all_in {
                prop_assert!(s.got.iter().all(Option::is_some));
            } else {
                prop_assert_eq!(now, start + T, "a missing member is waited for until the deadline");
            }
        }
    }

    #[test]
    fn resends_back_off_and_stop_once_every_action_is_in_or_without_a_period() {
        let t0 = Instant::now();
        let ms = |m: u64| t0 + Duration::from_millis(m);
        let c = ActionCollector::new(vec![true, false], T, Some(Duration::from_millis(10)));
        let mut s = c.begin(t0);
        assert!(c.resend_due(&mut s, ms(9)).is_empty(), "not due yet");
        s.got[1] = Some(0);
        assert_eq!(c.resend_due(&mut s, ms(10)), vec![0], "the missing defender");
        assert!(c.resend_due(&mut s, ms(15)).is_empty(), "5 ms after the first");
        for at in [20, 30] {
            assert_eq!(c.resend_due(&mut s, ms(at)), vec![0], "steady rounds, 10 ms apart");
        }
        // The fourth round starts the back-off: 20, then 40, then the 50 ms cap.
        assert_eq!(c.resend_due(&mut s, ms(40)), vec![0]);
        assert_eq!(c.wait_until(&mut s, ms(40)), ms(60));
        assert_eq!(c.resend_due(&mut s, ms(60)), vec![0]);
        assert_eq!(c.wait_until(&mut s, ms(60)), ms(100));
        assert_eq!(c.resend_due(&mut s, ms(100)), vec![0]);
        assert_eq!(c.wait_until(&mut s, ms(100)), ms(150));
        s.got[0] = Some(0);
        assert!(c.resend_due(&mut s, ms(150)).is_empty(), "all in");
        assert_eq!(s.resent, 6);
        let c = ActionCollector::new(vec![true, false], T, None);
        let mut s = c.begin(t0);
        assert!(c.resend_due(&mut s, t0 + T / 2).is_empty());
        assert_eq!(c.wait_until(&mut s, t0), t0 + T);
    }

    #[test]
    fn requests_are_sent_again_soon_then_backing_off_and_never_before_the_typical_answer() {
        let ms = Duration::from_millis;
        let mut t = RequestTimer::new(Some(ms(5)));
        assert_eq!([1, 2, 3, 4].map(|k| t.wait(k)), [ms(5), ms(10), ms(20), ms(40)]);
        assert_eq!(t.wait(9), REQUEST_RESEND_MAX);
        assert_eq!(t.wait(u32::MAX), REQUEST_RESEND_MAX);
        // An allocator that answers after 30 ms is asked again only after 60.
        t.answered(ms(30));
        assert_eq!(t.wait(1), ms(60));
        // A slow answer (a lost first try) raises the estimate only a little; a fast one lowers it.
        t.answered(ms(300));
        assert!(t.wait(1) < ms(100), "{:?}", t.wait(1));
        t.answered(ms(1));
        assert_eq!(t.wait(1), ms(5));
        assert_eq!(RequestTimer::new(None).wait(1), REQUEST_RESEND_MAX);
        t.answered(Duration::from_secs(10));
        assert!(t.wait(1) <= REQUEST_RESEND_MAX);
    }

    /// A graph whose defenders answer after 26-35 ms waits 52 ms before its first resend
    /// instead of `resend_after`; one whose steps take 1-2 ms keeps `resend_after`;
    /// answers delayed by lost samples, even most of them, do not move the estimate; it never
    /// exceeds half the timeout.
    #[test]
    fn the_first_resend_follows_the_graphs_typical_step() {
        let t0 = Instant::now();
        let every = Duration::from_millis(5);
        let ms = |m: u64| Duration::from_millis(m);
        let play = |c: &mut ActionCollector, step: u64, arrivals: &[u64]| {
            let start = t0 + Duration::from_secs(step);
            let mut s = c.begin(start);
            for (k, &a) in arrivals.iter().enumerate() {
                s.take(k, 0, start + ms(a));
            }
            c.finish(&s);
        };
        let mut c = ActionCollector::new(vec![true; 6], T, Some(every));
        assert_eq!(c.first_resend(), Some(every), "no estimate yet");
        for step in 0..40 {
            play(&mut c, step, &[26, 28, 30, 31, 33, 35]);
        }
        assert_eq!(c.first_resend(), Some(ms(52)));
        let mut s = c.begin(t0);
        assert!(c.resend_due(&mut s, t0 + ms(51)).is_empty(), "not before the typical step");
        assert!(!c.resend_due(&mut s, t0 + ms(52)).is_empty());
        // A graph that got slower (a storm of resends ending): the estimate follows it up.
        for step in 40..200 {
            play(&mut c, step, &[40, 42, 45, 46, 48, 50]);
        }
        let up = c.first_resend().unwrap();
        assert!(up > ms(78) && up <= ms(80), "{up:?}");
        // Attackers answer at once; only the defenders' answers count while there are any.
        let mut mixed = ActionCollector::new(vec![true, true, false, false], T, Some(every));
        for step in 0..40 {
            play(&mut mixed, step, &[30, 31, 1, 1]);
        }
        assert_eq!(mixed.first_resend(), Some(ms(60)));
        // At heavy loss nearly every answer is late (here 7 steps in 8: repaired by the first
        // resend, 2 ms after it), each agent's fast ones (2 ms) at other steps: the first resend
        // stays near `resend_after`, it does not feed on its own delay.
        let mut lossy = ActionCollector::new(vec![true; 6], T, Some(every));
        let mut worst = Duration::ZERO;
        for step in 0..400u64 {
            let rto = lossy.first_resend().unwrap();
            worst = worst.max(rto);
            let late = rto.as_millis() as u64 + 2;
            let a: Vec<u64> = (0..6u64).map(|k| if (step + k) % 8 == 0 { 2 } else { late }).collect();
            play(&mut lossy, step, &a);
        }
        assert!(worst <= ms(10), "{worst:?}");
        let mut fast = ActionCollector::new(vec![true; 6], T, Some(every));
        for step in 0..40 {
            play(&mut fast, step, &[1, 1, 1, 2, 2, 2]);
        }
        assert_eq!(fast.first_resend(), Some(every));
        let mut slow = ActionCollector::new(vec![true; 2], T, Some(every));
        for step in 0..40 {
            play(&mut slow, step, &[450, 480]);
        }
        assert_eq!(slow.first_resend(), Some(T / 2), "capped at half the step timeout");
        let none = ActionCollector::new(vec![true; 2], T, None);
        assert_eq!(none.first_resend(), None);
    }

    #[test]
    fn a_dead_agent_costs_the_timeout_three_times_then_a_tenth() {
        let mut c = ActionCollector::new(vec![false; 2], T, None);
        let t0 = Instant::now();
        for step in 0..5u32 {
            let start = t0 + Duration::from_secs(step as u64);
            let mut s = c.begin(start);
            // Agent 0 acts at once; agent 1 is dead.
            assert_eq!(c.wait_until(&mut s, start), start + T);
            s.got[0] = Some(4);
            let until = c.wait_until(&mut s, start + Duration::from_millis(1));
            let want = if step < SILENT_AFTER { start + T } else { start + Duration::from_millis(51) };
            assert_eq!(until, want, "step {step}");
            let missed = c.finish(&s);
            assert_eq!(missed.len(), 1);
            assert_eq!(missed[0].waited, if step < SILENT_AFTER { T } else { T / 10 });
            assert_eq!(missed[0].now_silent, step + 1 == SILENT_AFTER);
        }
        // Heard again: a full member from the next step.
        c.heard(1);
        let start = t0 + Duration::from_secs(9);
        let mut s = c.begin(start);
        s.got[0] = Some(0);
        assert_eq!(c.wait_until(&mut s, start), start + T);
    }
}
