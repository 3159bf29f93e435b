//! What a patrol does, measured from its trace (the paper's Section 6 analysis made
//! quantitative): how drones answer a detection (signal or notify) as a function of the distance
//! to the nearest ranger, signalling without a detection, comms against the steps since the
//! team's last detection, notifies before a capture, the outcome of a signal, and the group
//! structure (distances within drones, within rangers, between the two) over time.
//!
//! Everything is read from trace lines (contract §4), so in-process runs, DDS runs and files
//! are analysed alike. Timing: the comm a drone chooses at step `t` answers what its observation
//! at `t` shows, which is the detection of step `t - 1`; distances are measured where the
//! detection happened (the positions of step `t - 1`).

use serde::Serialize;

use crate::trace::{StepRecord, TraceLine};
use crate::world::AttackerStatus;

/// Distance bins (Manhattan, drone to its nearest ranger) of the detection-response table.
pub const DISTANCE_BINS: [(usize, usize); 5] = [(0, 1), (2, 3), (4, 6), (7, 10), (11, usize::MAX)];
/// "Near": a ranger within this many cells of the detecting drone (it can be there in as many
/// steps); "far": farther. Fixed before looking at any data.
pub const NEAR: usize = 3;
/// Bins of the steps since the team's last detection.
pub const SINCE_BINS: [(usize, usize); 5] = [(1, 1), (2, 3), (4, 6), (7, 15), (16, usize::MAX)];
/// The window before a capture in which notifies are counted.
pub const BEFORE_CAPTURE: usize = 5;

const SIGNAL: usize = 0;
const NOTIFY: usize = 1;

/// Counts of comms: signal, notify, no-op.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct CommCounts {
    pub signal: u64,
    pub notify: u64,
    pub none: u64,
}

impl CommCounts {
    fn add(&mut self, comm: usize) {
        match comm {
            SIGNAL => self.signal += 1,
            NOTIFY => self.notify += 1,
            _ => self.none += 1,
        }
    }
    pub fn total(&self) -> u64 {
        self.signal + self.notify + self.none
    }
    fn merge(&mut self, o: &CommCounts) {
        self.signal += o.signal;
        self.notify += o.notify;
        self.none += o.none;
    }
}

/// The kinds of moment the report shows a picture of, each for a claim of the paper's Section 6.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum MomentKind {
    /// A drone signals in answer to its own detection while the nearest ranger is far (> NEAR).
    StrategicSignal,
    /// A drone notifies in answer to its own detection while a ranger is near (<= NEAR).
    NearNotify,
    /// A drone signals without a detection of its own in the step before (a deceptive signal).
    DeceptiveSignal,
    /// An attacker starts to flee while a drone signals on its cell.
    FleeAfterSignal,
    /// A capture with a notify in the `BEFORE_CAPTURE` steps up to it.
    CaptureAfterNotify,
}

impl MomentKind {
    pub const ALL: [MomentKind; 5] = [
        MomentKind::StrategicSignal,
        MomentKind::NearNotify,
        MomentKind::DeceptiveSignal,
        MomentKind::FleeAfterSignal,
        MomentKind::CaptureAfterNotify,
    ];
    /// `strategic-signal`, ... (file names).
    pub fn name(self) -> &'static str {
        match self {
            MomentKind::StrategicSignal => "strategic-signal",
            MomentKind::NearNotify => "near-notify",
            MomentKind::DeceptiveSignal => "deceptive-signal",
            MomentKind::FleeAfterSignal => "flee-after-signal",
            MomentKind::CaptureAfterNotify => "capture-after-notify",
        }
    }
    pub fn describe(self) -> &'static str {
        match self {
            MomentKind::StrategicSignal => "signal after its own detection, nearest ranger far",
            MomentKind::NearNotify => "notify after its own detection, a ranger near",
            MomentKind::DeceptiveSignal => "signal without a detection",
            MomentKind::FleeAfterSignal => "an attacker flees from a signal",
            MomentKind::CaptureAfterNotify => "a capture after a notify",
        }
    }
}

/// One moment of a run, as a picture needs it: the park after step `t`'s moves.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Moment {
    pub kind: MomentKind,
    /// The seed of the run it came from, where the caller knows it ([`Behaviour::tag_moments`]).
    pub seed: Option<u64>,
    pub episode: u64,
    pub t: usize,
    pub density: Vec<Vec<f64>>,
    pub drones: Vec<[usize; 2]>,
    pub rangers: Vec<[usize; 2]>,
    pub attackers: Vec<[usize; 2]>,
    /// Each drone's comm at `t`: 0 signal, 1 notify, 2 none.
    pub comm: Vec<usize>,
    pub status: Vec<AttackerStatus>,
    /// The drones the moment is about (drawn boxed).
    pub drones_of_note: Vec<usize>,
    /// The attackers that start to flee at `t` (drawn with a star).
    pub fleeing_now: Vec<usize>,
    /// Manhattan distance from the drone of note to its nearest ranger where it detected (the
    /// detection-response kinds).
    pub ranger_distance: Option<usize>,
}

/// A moment found in an episode: kind, step, drones of note, attackers fleeing now, distance.
type Found = (MomentKind, usize, Vec<usize>, Vec<usize>, Option<usize>);

/// Accumulates the statistics of many episodes.
#[derive(Clone, Debug, Default)]
pub struct Behaviour {
    pub episodes: u64,
    /// Drones' comms in the step after their own detection, by distance bin.
    pub after_detection: [CommCounts; DISTANCE_BINS.len()],
    pub after_detection_near: CommCounts,
    pub after_detection_far: CommCounts,
    /// Drones' comms in steps after no detection of their own.
    pub without_detection: CommCounts,
    /// Drones' comms by steps since any drone's last detection (steps before any detection of
    /// the episode: `before_any`).
    pub since_detection: [CommCounts; SINCE_BINS.len()],
    pub before_any_detection: CommCounts,
    /// Notifies (of all drones) in the `BEFORE_CAPTURE` steps up to a capture, and those steps.
    pub notifies_before_capture: u64,
    pub steps_before_capture: u64,
    pub captures: u64,
    /// Notifies and drone-steps over the whole run (the baseline rate).
    pub notifies: u64,
    pub drone_steps: u64,
    /// Signals with an active attacker in the drone's cell after the move, and of those, how
    /// many made an attacker start fleeing in that step.
    pub signals_on_target: u64,
    pub signals_on_target_flee: u64,
    pub signals: u64,
    pub flees: u64,
    /// Per step t: sums over episodes of mean distances within drones, within rangers, and
    /// drone to ranger, and how many episodes reached t.
    pub group_sums: Vec<[f64; 3]>,
    pub group_n: Vec<u64>,
    /// The first moment of each kind, in the order episodes were added (a rule fixed in
    /// advance: the first one, not the most telling one).
    pub moments: Vec<Moment>,
}

fn manhattan(a: [usize; 2], b: [usize; 2]) -> usize {
    a[0].abs_diff(b[0]) + a[1].abs_diff(b[1])
}

fn bin_of(bins: &[(usize, usize)], x: usize) -> Option<usize> {
    bins.iter().position(|&(lo, hi)| x >= lo && x <= hi)
}

fn mean_pairwise(a: &[[usize; 2]], b: Option<&[[usize; 2]]>) -> Option<f64> {
    let mut sum = 0usize;
    let mut n = 0usize;
    match b {
        // A group of one is at distance 0 from itself.
        None if a.len() == 1 => return Some(0.0),
        None => {
            for i in 0..a.len() {
                for j in i + 1..a.len() {
                    sum += manhattan(a[i], a[j]);
                    n += 1;
                }
            }
        }
        Some(b) => {
            for x in a {
                for y in b {
                    sum += manhattan(*x, *y);
                    n += 1;
                }
            }
        }
    }
    (n > 0).then(|| sum as f64 / n as f64)
}

/// The positions (drones, rangers) and the drones' comms and detections of a step.
struct Step<'a> {
    drones: Vec<[usize; 2]>,
    rangers: Vec<[usize; 2]>,
    comm: Vec<usize>,
    detected: Vec<bool>,
    rec: &'a StepRecord,
}

fn split<'a>(rec: &'a StepRecord, nd: usize, nr: usize) -> Step<'a> {
    let pos: Vec<[usize; 2]> = rec.positions.0.iter().map(|(_, p)| *p).collect();
    let acts: Vec<usize> = rec.actions.0.iter().map(|(_, a)| *a).collect();
    let det: Vec<bool> = rec.detected.0.iter().map(|(_, d)| *d).collect();
    Step {
        drones: pos.iter().take(nd).copied().collect(),
        rangers: pos.iter().skip(nd).take(nr).copied().collect(),
        comm: acts.iter().take(nd).map(|a| if *a < 15 { a % 3 } else { 2 }).collect(),
        detected: (0..nd).map(|k| det.get(k).copied().unwrap_or(false)).collect(),
        rec,
    }
}

impl Behaviour {
    /// Adds one episode: its trace lines (an episode record, its steps, optionally a summary).
    /// Lines of other episodes or kinds are ignored.
    pub fn add_episode(&mut self, lines: &[TraceLine]) {
        let Some(ep) = lines.iter().find_map(|l| if let TraceLine::Episode(e) = l { Some(e) } else { None }) else {
            return;
        };
        let (nd, nr) = (ep.scenario.n_drones, ep.scenario.n_rangers);
        let steps: Vec<Step> = lines
            .iter()
            .filter_map(|l| match l {
                TraceLine::Step(s) if s.episode == ep.episode => Some(split(s, nd, nr)),
                _ => None,
            })
            .collect();
        self.episodes += 1;
        let mut last_detection: Option<usize> = None;
        let mut found: Vec<Found> = Vec::new();
        for (t, s) in steps.iter().enumerate() {
            self.drone_steps += nd as u64;
            self.notifies += s.comm.iter().filter(|&&c| c == NOTIFY).count() as u64;
            // Group structure after this step's moves.
            if self.group_sums.len() <= t {
                self.group_sums.resize(t + 1, [0.0; 3]);
                self.group_n.resize(t + 1, 0);
            }
            if let (Some(d), Some(r), Some(x)) = (
                mean_pairwise(&s.drones, None),
                mean_pairwise(&s.rangers, None),
                mean_pairwise(&s.drones, Some(&s.rangers)),
            ) {
                let g = &mut self.group_sums[t];
                g[0] += d;
                g[1] += r;
                g[2] += x;
                self.group_n[t] += 1;
            }
            // Responses to the previous step's detections.
            if t >= 1 {
                let prev = &steps[t - 1];
                for k in 0..nd {
                    let comm = s.comm[k];
                    if prev.detected[k] {
                        let dist =
                            prev.rangers.iter().map(|&r| manhattan(prev.drones[k], r)).min().unwrap_or(usize::MAX);
                        if comm == SIGNAL && dist > NEAR {
                            found.push((MomentKind::StrategicSignal, t, vec![k], vec![], Some(dist)));
                        }
                        if comm == NOTIFY && dist <= NEAR {
                            found.push((MomentKind::NearNotify, t, vec![k], vec![], Some(dist)));
                        }
                        if let Some(b) = bin_of(&DISTANCE_BINS, dist) {
                            self.after_detection[b].add(comm);
                        }
                        if dist <= NEAR {
                            self.after_detection_near.add(comm);
                        } else {
                            self.after_detection_far.add(comm);
                        }
                    } else {
                        self.without_detection.add(comm);
                        if comm == SIGNAL {
                            found.push((MomentKind::DeceptiveSignal, t, vec![k], vec![], None));
                        }
                    }
                    match last_detection {
                        Some(l) => {
                            if let Some(b) = bin_of(&SINCE_BINS, t - l) {
                                self.since_detection[b].add(comm);
                            }
                        }
                        None => self.before_any_detection.add(comm),
                    }
                }
            }
            if s.detected.iter().any(|&d| d) {
                last_detection = Some(t);
            }
            // Signals: on target (an active attacker in the drone's cell after the move) and
            // whether an attacker started to flee in this step.
            let before: Vec<AttackerStatus> = match t {
                0 => s.rec.status.0.iter().map(|_| AttackerStatus::Active).collect(),
                _ => steps[t - 1].rec.status.0.iter().map(|(_, x)| *x).collect(),
            };
            let after: Vec<AttackerStatus> = s.rec.status.0.iter().map(|(_, x)| *x).collect();
            let attackers: Vec<[usize; 2]> = s.rec.positions.0.iter().skip(nd + nr).map(|(_, p)| *p).collect();
            // The active attackers that flee (or, on an edge, have fled at once) in this step.
            let fleeing_now: Vec<usize> = before
                .iter()
                .zip(&after)
                .enumerate()
                .filter(|(_, (b, a))| {
                    **b == AttackerStatus::Active && matches!(a, AttackerStatus::Fleeing | AttackerStatus::Fled)
                })
                .map(|(i, _)| i)
                .collect();
            let started_flee = !fleeing_now.is_empty();
            self.flees += fleeing_now.len() as u64;
            let mut signalling_on_target = Vec::new();
            for k in 0..nd {
                if s.comm[k] == SIGNAL {
                    self.signals += 1;
                    let on_target =
                        attackers.iter().zip(&before).any(|(p, st)| *p == s.drones[k] && *st == AttackerStatus::Active);
                    if on_target {
                        self.signals_on_target += 1;
                        signalling_on_target.push(k);
                        if started_flee {
                            self.signals_on_target_flee += 1;
                        }
                    }
                }
            }
            if started_flee && !signalling_on_target.is_empty() {
                found.push((MomentKind::FleeAfterSignal, t, signalling_on_target, fleeing_now, None));
            }
            // Captures: notifies in the window up to and including this step.
            let captured = before
                .iter()
                .zip(&after)
                .filter(|(b, a)| **b != AttackerStatus::Captured && **a == AttackerStatus::Captured)
                .count();
            if captured > 0 {
                self.captures += captured as u64;
                let lo = t.saturating_sub(BEFORE_CAPTURE - 1);
                let mut notifiers = Vec::new();
                for w in &steps[lo..=t] {
                    self.notifies_before_capture += w.comm.iter().filter(|&&c| c == NOTIFY).count() as u64;
                    self.steps_before_capture += nd as u64;
                    notifiers.extend((0..nd).filter(|&k| w.comm[k] == NOTIFY));
                }
                notifiers.sort_unstable();
                notifiers.dedup();
                if !notifiers.is_empty() {
                    found.push((MomentKind::CaptureAfterNotify, t, notifiers, vec![], None));
                }
            }
        }
        for (kind, t, of_note, fleeing, dist) in found {
            if self.moments.iter().any(|m| m.kind == kind) {
                continue;
            }
            let s = &steps[t];
            self.moments.push(Moment {
                kind,
                seed: None,
                episode: ep.episode,
                t,
                density: ep.density.clone(),
                drones: s.drones.clone(),
                rangers: s.rangers.clone(),
                attackers: s.rec.positions.0.iter().skip(nd + nr).map(|(_, p)| *p).collect(),
                comm: s.comm.clone(),
                status: s.rec.status.0.iter().map(|(_, x)| *x).collect(),
                drones_of_note: of_note,
                fleeing_now: fleeing,
                ranger_distance: dist,
            });
        }
        self.moments.sort_by_key(|m| m.kind);
    }

    /// Marks the moments found so far without a seed as coming from the run of `seed`.
    pub fn tag_moments(&mut self, seed: u64) {
        for m in self.moments.iter_mut().filter(|m| m.seed.is_none()) {
            m.seed = Some(seed);
        }
    }

    pub fn merge(&mut self, o: &Behaviour) {
        self.episodes += o.episodes;
        for m in &o.moments {
            if !self.moments.iter().any(|x| x.kind == m.kind) {
                self.moments.push(m.clone());
            }
        }
        self.moments.sort_by_key(|m| m.kind);
        for (a, b) in self.after_detection.iter_mut().zip(&o.after_detection) {
            a.merge(b);
        }
        self.after_detection_near.merge(&o.after_detection_near);
        self.after_detection_far.merge(&o.after_detection_far);
        self.without_detection.merge(&o.without_detection);
        for (a, b) in self.since_detection.iter_mut().zip(&o.since_detection) {
            a.merge(b);
        }
        self.before_any_detection.merge(&o.before_any_detection);
        self.notifies_before_capture += o.notifies_before_capture;
        self.steps_before_capture += o.steps_before_capture;
        self.captures += o.captures;
        self.notifies += o.notifies;
        self.drone_steps += o.drone_steps;
        self.signals_on_target += o.signals_on_target;
        self.signals_on_target_flee += o.signals_on_target_flee;
        self.signals += o.signals;
        self.flees += o.flees;
        if self.group_sums.len() < o.group_sums.len() {
            self.group_sums.resize(o.group_sums.len(), [0.0; 3]);
            self.group_n.resize(o.group_n.len(), 0);
        }
        for (t, g) in o.group_sums.iter().enumerate() {
            for (sum, x) in self.group_sums[t].iter_mut().zip(g) {
                *sum += x;
            }
            self.group_n[t] += o.group_n[t];
        }
    }

    /// Mean distances (within drones, within rangers, drone to ranger) at each step.
    pub fn group_means(&self) -> Vec<(usize, [f64; 3])> {
        self.group_sums
            .iter()
            .zip(&self.group_n)
            .enumerate()
            .filter(|(_, (_, n))| **n > 0)
            .map(|(t, (g, n))| (t, [g[0] / *n as f64, g[1] / *n as f64, g[2] / *n as f64]))
            .collect()
    }

    /// The paper's strategic-signalling claim as two one-sided tests: after a detection, drones
    /// signal more when the nearest ranger is far, and notify more when it is near.
    pub fn strategic_signalling(&self) -> (ProportionTest, ProportionTest) {
        let (n, f) = (&self.after_detection_near, &self.after_detection_far);
        (
            ProportionTest::greater(f.signal, f.total(), n.signal, n.total()),
            ProportionTest::greater(n.notify, n.total(), f.notify, f.total()),
        )
    }
}

/// A share with its 95% Wilson interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Share {
    pub k: u64,
    pub n: u64,
    pub p: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Share {
    pub fn of(k: u64, n: u64) -> Share {
        if n == 0 {
            return Share { k, n, p: f64::NAN, lo: f64::NAN, hi: f64::NAN };
        }
        let (kf, nf, z) = (k as f64, n as f64, 1.959_963_984_540_054);
        let p = kf / nf;
        let d = 1.0 + z * z / nf;
        let c = (p + z * z / (2.0 * nf)) / d;
        let h = z * (p * (1.0 - p) / nf + z * z / (4.0 * nf * nf)).sqrt() / d;
        Share { k, n, p, lo: (c - h).max(0.0), hi: (c + h).min(1.0) }
    }
}

/// One-sided two-proportion z-test of `p_a > p_b` (pooled standard error).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ProportionTest {
    pub a: Share,
    pub b: Share,
    pub z: f64,
    /// One-sided p-value; NaN when a group is empty or the pooled share is 0 or 1.
    pub p_value: f64,
}

impl ProportionTest {
    pub fn greater(ka: u64, na: u64, kb: u64, nb: u64) -> ProportionTest {
        let (a, b) = (Share::of(ka, na), Share::of(kb, nb));
        let pooled = (ka + kb) as f64 / (na + nb) as f64;
        let se = (pooled * (1.0 - pooled) * (1.0 / na as f64 + 1.0 / nb as f64)).sqrt();
        let (z, p_value) = if na == 0 || nb == 0 || se == 0.0 || !se.is_finite() {
            (f64::NAN, f64::NAN)
        } else {
            let z = (a.p - b.p) / se;
            (z, 0.5 * erfc(z / std::f64::consts::SQRT_2))
        };
        ProportionTest { a, b, z, p_value }
    }

    /// Holds at the 5% level.
    pub fn holds(&self) -> bool {
        self.p_value < 0.05
    }
}

/// The complementary error function (W. J. Cody's rational Chebyshev fit as in Numerical
/// Recipes' `erfcc`, fractional error below 1.2e-7 everywhere).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trace::{AgentMap, EpisodeRecord, StepRecord, TraceScenario};

    fn am<V: Clone>(names: &[&str], v: &[V]) -> AgentMap<V> {
        AgentMap(names.iter().map(|s| s.to_string()).zip(v.iter().cloned()).collect())
    }

    const NAMES: [&str; 4] = ["drone_0", "drone_1", "ranger_0", "attacker_0"];

    fn episode() -> TraceLine {
        TraceLine::Episode(EpisodeRecord {
            episode: 0,
            scenario: TraceScenario {
                grid: 10,
                n_drones: 2,
                n_rangers: 1,
                n_attackers: 1,
                horizon: 30,
                beta: 0.0,
                kappa: 0.0,
                r_capture: 5.0,
                r_attack: 1.0,
                r_comm_hit: 0.1,
                r_comm_miss: -0.1,
            },
            density: vec![vec![0.5; 10]; 10],
            allocation: am(&NAMES, &[[0, 0], [9, 9], [0, 1], [5, 5]]),
        })
    }

    fn step(t: usize, actions: [usize; 4], pos: [[usize; 2]; 4], det: [bool; 2], st: AttackerStatus) -> TraceLine {
        TraceLine::Step(StepRecord {
            episode: 0,
            t,
            actions: am(&NAMES, &actions),
            positions: am(&NAMES, &pos),
            detected: am(&NAMES[..2], &det),
            signal_seen: am(&NAMES[3..], &[false]),
            status: am(&NAMES[3..], &[st]),
            rewards: am(&NAMES[..3], &[0.0, 0.0, 0.0]),
            done: false,
            missing: Vec::new(),
        })
    }

    #[test]
    fn detections_are_answered_by_distance_and_outcomes_counted() {
        use AttackerStatus::*;
        // drone_0 (near the ranger) and drone_1 (far) both detect at t = 0; at t = 1 drone_0
        // notifies (action 4*3+1) and drone_1 signals on the attacker's cell (4*3+0), which
        // flees; at t = 2 the ranger captures it.
        let lines = vec![
            episode(),
            step(0, [14, 14, 4, 4], [[0, 0], [5, 5], [0, 1], [5, 5]], [true, true], Active),
            step(1, [13, 12, 4, 4], [[0, 0], [5, 5], [0, 1], [5, 5]], [false, true], Fleeing),
            step(2, [14, 14, 4, 4], [[0, 0], [5, 5], [5, 5], [5, 5]], [false, false], Captured),
        ];
        let mut b = Behaviour::default();
        b.add_episode(&lines);
        assert_eq!(b.episodes, 1);
        assert_eq!(b.after_detection_near, CommCounts { signal: 0, notify: 1, none: 0 });
        // drone_1 detected at t = 0 (distance 9 to the ranger: far, signal) and t = 1
        // (distance 0 after... the ranger is still at (0,1): far again, no-op at t = 2).
        assert_eq!(b.after_detection_far, CommCounts { signal: 1, notify: 0, none: 1 });
        assert_eq!(b.after_detection[0].notify, 1);
        assert_eq!(b.after_detection[3].signal, 1, "distance 9 is in the 7-10 bin");
        assert_eq!((b.signals, b.signals_on_target, b.signals_on_target_flee, b.flees), (1, 1, 1, 1));
        assert_eq!(b.captures, 1);
        // The window before the capture holds steps 0..=2: one notify.
        assert_eq!((b.notifies_before_capture, b.steps_before_capture), (1, 6));
        // Steps since the last detection: at t = 1 and t = 2 one step.
        assert_eq!(b.since_detection[0].total(), 4);
        let g = b.group_means();
        assert_eq!(g[0], (0, [10.0, 0.0, (1.0 + 9.0) / 2.0]));
        // The first moment of each kind, with the park after that step.
        let got: Vec<Found> = b
            .moments
            .iter()
            .map(|m| (m.kind, m.t, m.drones_of_note.clone(), m.fleeing_now.clone(), m.ranger_distance))
            .collect();
        assert_eq!(
            got,
            [
                (MomentKind::StrategicSignal, 1, vec![1], vec![], Some(9)),
                (MomentKind::NearNotify, 1, vec![0], vec![], Some(1)),
                (MomentKind::FleeAfterSignal, 1, vec![1], vec![0], None),
                (MomentKind::CaptureAfterNotify, 2, vec![0], vec![], None),
            ]
        );
        let capture = &b.moments[3];
        assert_eq!((capture.rangers.clone(), capture.status.clone()), (vec![[5, 5]], vec![Captured]));
        assert_eq!(b.moments[0].comm, [1, 0], "drone_0 notifies, drone_1 signals at t = 1");
        // A signal without a detection is deceptive; only the first of a kind is kept.
        let mut d = Behaviour::default();
        d.add_episode(&[
            episode(),
            step(0, [14, 14, 4, 4], [[0, 0], [9, 9], [0, 1], [5, 5]], [false, false], Active),
            step(1, [12, 12, 4, 4], [[0, 0], [9, 9], [0, 1], [5, 5]], [false, false], Active),
        ]);
        let kinds: Vec<(MomentKind, Vec<usize>)> =
            d.moments.iter().map(|m| (m.kind, m.drones_of_note.clone())).collect();
        assert_eq!(kinds, [(MomentKind::DeceptiveSignal, vec![0])]);
        // Merging is adding.
        let mut two = b.clone();
        two.merge(&b);
        assert_eq!(two.moments, b.moments, "merging keeps the first of each kind");
        assert_eq!(two.after_detection_far.signal, 2);
        assert_eq!(two.group_means(), b.group_means());
    }

    #[test]
    fn the_proportion_test_and_intervals_match_known_values() {
        // 30/100 vs 15/100: pooled 0.225, z = 2.540, one-sided p = 0.00554.
        let t = ProportionTest::greater(30, 100, 15, 100);
        assert!((t.z - 2.540).abs() < 1e-3, "{t:?}");
        assert!((t.p_value - 0.005_54).abs() < 1e-5, "{t:?}");
        assert!(t.holds());
        assert!(!ProportionTest::greater(15, 100, 30, 100).holds());
        assert!(ProportionTest::greater(1, 0, 3, 10).p_value.is_nan());
        // Wilson interval of 30/100: [0.2189, 0.3958].
        let s = Share::of(30, 100);
        assert!((s.lo - 0.2189).abs() < 1e-3 && (s.hi - 0.3958).abs() < 1e-3, "{s:?}");
        assert!((erfc(0.0) - 1.0).abs() < 1e-7 && (erfc(1.0) - 0.157_299_207).abs() < 1e-6);
        assert!((erfc(-1.0) - 1.842_700_793).abs() < 1e-6);
    }
}
