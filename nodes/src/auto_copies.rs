//! `--copies auto` (docs/ros2.md, "Loss and partitions"): a node picks how many copies of its
//! per-step samples it sends to best-effort readers from the losses it sees. Two kinds of
//! evidence, per step: a *gap* in the sequence numbers of a writer it reads on a per-step topic
//! ([`SeqGaps`]: a sample whose every copy was lost), and a *resend* (the world sent a step's
//! sensor again: for the world, it did; for an agent, it got one). A gap proves loss but
//! measures the senders' copies, not the link (with two copies a 10% link shows 1%); a resend
//! tracks the whole step's losses but also comes from mere slowness (a busy lossless graph of
//! 30 agents resends a few sensors every step). So a step is *lossy* when it shows a gap, or a
//! resend while a gap was seen in the last [`LINK_MEMORY`] steps (the link is lossy at all).
//! Over each window of [`WINDOW`] steps: more than [`UP`] of them lossy adds a copy (up to the
//! node's maximum; decided as soon as that many are, so a very lossy link does not wait a whole
//! slow window per copy); [`CLEAN_WINDOWS`] windows in a row without one remove a copy (down
//! to 1). A loss costs a resend round, several steps' worth, while a copy costs a fraction of a
//! step, so a copy pays where it removes a good share of the losses: with independent losses
//! `p` a sample is lost with `p^copies`. Copies never change what a reader keeps (it drops them
//! by sequence number), so traces do not depend on this choice.

use std::collections::HashMap;

/// Steps after a gap during which resends count as losses.
pub const LINK_MEMORY: u32 = 200;
/// Steps per decision.
pub const WINDOW: u32 = 50;
/// The share of a window's steps lossy above which a copy is added (an attacker reads one
/// sample a step: at 10% loss about 10% of its steps show a gap and as many a repeat).
pub const UP: f64 = 0.1;
/// Windows in a row with no lossy step before a copy is removed.
pub const CLEAN_WINDOWS: u32 = 4;
/// The most copies `auto` sends (the 30%-loss runs of 2026-12-24 peaked at 3: BENCHMARKS.md).
pub const AUTO_MAX: u8 = 3;

/// The adaptive copy count of one node.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AutoCopies {
    max: u8,
    current: u8,
    steps: u32,
    /// Lossy steps in this window.
    lossy: u32,
    clean: u32,
    /// Steps since the last gap (`None`: none seen yet).
    since_gap: Option<u32>,
}

impl AutoCopies {
    /// Starts at one copy; never above `max` (at least 1).
    pub fn new(max: u8) -> Self {
        Self { max: max.max(1), current: 1, steps: 0, lossy: 0, clean: 0, since_gap: None }
    }

    /// The copies now.
    pub fn copies(&self) -> u8 {
        self.current
    }

    /// One step ended, with a `gap` and a `resend` or not: the new copy count when it changes.
    pub fn step(&mut self, gap: bool, resend: bool) -> Option<u8> {
        self.since_gap = if gap { Some(0) } else { self.since_gap.map(|s| s.saturating_add(1)) };
        let lossy = gap || (resend && self.since_gap.is_some_and(|s| s <= LINK_MEMORY));
        self.steps += 1;
        self.lossy += u32::from(lossy);
        let over = f64::from(self.lossy) > UP * f64::from(WINDOW);
        if self.steps < WINDOW && !(over && self.current < self.max) {
            return None;
        }
        let clean = self.lossy == 0;
        (self.steps, self.lossy) = (0, 0);
        let before = self.current;
        if over {
            self.clean = 0;
            self.current = (self.current + 1).min(self.max);
        } else if clean {
            self.clean += 1;
            if self.clean >= CLEAN_WINDOWS {
                self.clean = 0;
                self.current = self.current.saturating_sub(1).max(1);
            }
        } else {
            self.clean = 0;
        }
        (self.current != before).then_some(self.current)
    }
}

/// The writers [`SeqGaps`] tracks at most; past that it starts over (a peer that makes many
/// writers cannot grow a node's memory).
pub const MAX_WRITERS: usize = 1024;

/// Lost samples found as gaps in each writer's sequence numbers (RTPS numbers a writer's samples
/// 1, 2, 3, ...; a best-effort reader that gets 7 after 5 lost 6, and drops a sample older than
/// the last one it got).
#[derive(Clone, Debug, Default)]
pub struct SeqGaps {
    last: HashMap<[u8; 16], i64>,
    lost: u64,
}

impl SeqGaps {
    /// A sample numbered `sn` from `writer` arrived: the samples missed just before it (0 for a
    /// writer's first sample, a repeat or an older one).
    pub fn seen(&mut self, writer: [u8; 16], sn: i64) -> u64 {
        if self.last.len() >= MAX_WRITERS && !self.last.contains_key(&writer) {
            self.last.clear();
        }
        let missed = match self.last.get(&writer) {
            Some(&l) if sn > l => u64::try_from(i128::from(sn) - i128::from(l) - 1).unwrap_or(u64::MAX),
            Some(_) => return 0,
            None => 0,
        };
        self.last.insert(writer, sn);
        self.lost = self.lost.saturating_add(missed);
        missed
    }

    /// The samples found lost since the last call.
    pub fn take_lost(&mut self) -> u64 {
        std::mem::take(&mut self.lost)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_count_the_samples_missing_between_a_writers_numbers() {
        let mut g = SeqGaps::default();
        let (a, b) = ([1u8; 16], [2u8; 16]);
        assert_eq!([g.seen(a, 5), g.seen(a, 6), g.seen(b, 1), g.seen(a, 9)], [0, 0, 0, 2]);
        // A repeat or an older sample is no loss, and does not move the writer back.
        assert_eq!([g.seen(a, 9), g.seen(a, 3), g.seen(a, 10), g.seen(b, 2)], [0, 0, 0, 0]);
        assert_eq!(g.take_lost(), 2);
        assert_eq!(g.take_lost(), 0);
        assert_eq!(g.seen(b, 4), 1);
        // Nonsense numbers from a peer neither panic nor count.
        assert_eq!([g.seen(a, i64::MIN), g.seen(b, i64::MAX)], [0, u64::try_from(i64::MAX - 5).unwrap()]);
        let c = [3u8; 16];
        assert_eq!([g.seen(c, i64::MIN), g.seen(c, i64::MAX)], [0, u64::MAX - 1]);
        assert_eq!(g.take_lost(), u64::MAX);
        let mut many = SeqGaps::default();
        for k in 0..3 * MAX_WRITERS {
            let mut w = [0u8; 16];
            w[..8].copy_from_slice(&(k as u64).to_le_bytes());
            many.seen(w, 1);
        }
        assert!(many.last.len() <= MAX_WRITERS);
    }

    /// Plays `windows` windows with `lossy` of each window's steps lossy; the copies after each.
    fn play(a: &mut AutoCopies, windows: u32, lossy: u32) -> Vec<u8> {
        (0..windows)
            .map(|_| {
                for s in 0..WINDOW {
                    a.step(s < lossy, false);
                }
                a.copies()
            })
            .collect()
    }

    #[test]
    fn resends_count_only_on_a_link_that_showed_a_gap_lately() {
        // A slow lossless graph: every step resent, no gap: one copy.
        let mut slow = AutoCopies::new(AUTO_MAX);
        assert!((0..10 * WINDOW).all(|_| slow.step(false, true).is_none()));
        // One gap, then resends: they count for LINK_MEMORY steps.
        let mut lossy = AutoCopies::new(AUTO_MAX);
        lossy.step(true, false);
        let ups = (1..=3 * WINDOW).filter(|_| lossy.step(false, true).is_some()).count();
        assert_eq!((ups, lossy.copies()), (2, 3));
        let mut stale = AutoCopies::new(AUTO_MAX);
        stale.step(true, false);
        for _ in 0..LINK_MEMORY {
            stale.step(false, false);
        }
        assert!((0..10 * WINDOW).all(|_| stale.step(false, true).is_none()));
    }

    #[test]
    fn a_clean_link_stays_at_one_copy() {
        let mut a = AutoCopies::new(AUTO_MAX);
        assert_eq!(play(&mut a, 20, 0), vec![1; 20]);
        // Occasional lossy steps stay below the threshold.
        assert_eq!(play(&mut a, 20, (UP * WINDOW as f64) as u32), vec![1; 20]);
    }

    #[test]
    fn frequent_losses_add_copies_up_to_the_maximum_and_a_clean_stretch_removes_them() {
        let mut a = AutoCopies::new(AUTO_MAX);
        let busy = (UP * WINDOW as f64) as u32 + 1;
        assert_eq!(play(&mut a, 4, busy), vec![2, 3, 3, 3]);
        // Some lossy steps, below the threshold: kept.
        assert_eq!(play(&mut a, 6, 2), vec![3; 6]);
        // A copy goes after each CLEAN_WINDOWS clean windows, down to one.
        let want: Vec<u8> = (1..=3 * CLEAN_WINDOWS).map(|w| 3 - (w / CLEAN_WINDOWS).min(2) as u8).collect();
        assert_eq!(play(&mut a, 3 * CLEAN_WINDOWS, 0), want);
        // One lossy step restarts the clean count.
        let mut b = AutoCopies::new(2);
        play(&mut b, 1, busy);
        assert_eq!(b.copies(), 2);
        play(&mut b, CLEAN_WINDOWS - 1, 0);
        play(&mut b, 1, 1);
        assert_eq!(play(&mut b, CLEAN_WINDOWS - 1, 0), vec![2; CLEAN_WINDOWS as usize - 1]);
        assert_eq!(play(&mut b, 1, 0), vec![1]);
    }

    #[test]
    fn a_copy_is_added_as_soon_as_the_window_is_over_the_threshold_and_reported_once() {
        let mut a = AutoCopies::new(2);
        let first = (UP * WINDOW as f64) as u32 + 1;
        let changes: Vec<(u32, u8)> = (0..3 * WINDOW).filter_map(|s| a.step(true, false).map(|c| (s, c))).collect();
        assert_eq!(changes, vec![(first - 1, 2)]);
        // At the maximum the window runs its length; then clean windows take the copy away.
        let mut b = AutoCopies::new(3);
        let changes: Vec<(u32, u8)> = (0..3 * first).filter_map(|s| b.step(true, false).map(|c| (s, c))).collect();
        assert_eq!(changes, vec![(first - 1, 2), (2 * first - 1, 3)]);
        let down = (0..(CLEAN_WINDOWS + 1) * WINDOW).position(|_| b.step(false, false).is_some());
        // What was left of the busy window, then CLEAN_WINDOWS clean ones.
        assert_eq!(down, Some(((CLEAN_WINDOWS + 1) * WINDOW - first - 1) as usize));
        assert_eq!(AutoCopies::new(0).copies(), 1);
        let mut one = AutoCopies::new(1);
        assert!((0..3 * WINDOW).all(|_| one.step(true, true).is_none()));
    }
}
