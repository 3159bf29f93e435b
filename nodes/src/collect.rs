//! The world's rule for collecting one step's actions (contract §3, the lockstep protocol): it
//! waits for every agent up to the step timeout; an agent that missed [`SILENT_AFTER`] steps in
//! a row (dead, never discovered) is waited for only a tenth of the timeout once everyone else
//! has acted, so one lost node does not slow the whole graph to a step per timeout; any message
//! on its action topic under its own name makes it a full member again. Pure: the world node
//! feeds it the clock and the samples.

use std::time::{Duration, Instant};

/// Steps in a row an agent may miss before it is waited for only briefly.
pub const SILENT_AFTER: u32 = 3;

/// Who is silent, across steps and episodes.
#[derive(Clone, Debug)]
pub struct ActionCollector {
    step_timeout: Duration,
    /// Consecutive steps each agent missed.
    missed: Vec<u32>,
}

/// One step's collection.
#[derive(Clone, Debug)]
pub struct StepActions {
    pub got: Vec<Option<u8>>,
    deadline: Instant,
    grace: Option<Instant>,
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
    pub fn new(agents: usize, step_timeout: Duration) -> ActionCollector {
        ActionCollector { step_timeout, missed: vec![0; agents] }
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
        StepActions { got: vec![None; self.missed.len()], deadline: now + self.step_timeout, grace: None }
    }

    /// Until when the world waits for the next sample at `now`: `now` itself once every action
    /// is in (take what is already queued, no sleep); the grace's end once only silent agents
    /// are missing; else the step's deadline.
    pub fn wait_until(&self, step: &mut StepActions, now: Instant) -> Instant {
        if step.got.iter().all(Option::is_some) {
            now
        } else if step.got.iter().enumerate().all(|(k, g)| g.is_some() || self.silent(k)) {
            *step.grace.get_or_insert_with(|| (now + self.grace()).min(step.deadline))
        } else {
            step.deadline
        }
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
            let mut c = ActionCollector::new(4, T);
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

    #[test]
    fn a_dead_agent_costs_the_timeout_three_times_then_a_tenth() {
        let mut c = ActionCollector::new(2, T);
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
