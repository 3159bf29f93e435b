//! Paced mode (`gsg launch --rate HZ`): the world starts step `k` of the run (counting every
//! step of every episode from 0) no earlier than `k / HZ` seconds after the first, for live
//! viewing and hardware in the loop. Pacing only delays the sensors; it never changes what an
//! agent sees or does, so a paced run's trace equals an unpaced one's.

use std::time::{Duration, Instant};

/// Checks a `--rate` value: steps per wall-clock second, finite and above zero.
pub fn parse_rate(s: &str) -> Result<f64, String> {
    let hz: f64 = s.trim().parse().map_err(|_| format!("--rate {s:?}: not a number (steps per second, e.g. 10)"))?;
    if !hz.is_finite() || hz <= 0.0 {
        return Err(format!("--rate {s}: must be a positive number of steps per second"));
    }
    Ok(hz)
}

/// The pacing clock of one run.
#[derive(Clone, Debug)]
pub struct Pace {
    hz: f64,
    first: Option<Instant>,
    steps: u64,
}

impl Pace {
    pub fn new(hz: f64) -> Pace {
        Pace { hz, first: None, steps: 0 }
    }

    /// When the next step may start: `first + k / hz` for the run's `k`-th step (the first
    /// step starts at once, at `now`). Counts the step.
    pub fn next_start(&mut self, now: Instant) -> Instant {
        let first = *self.first.get_or_insert(now);
        let at = first + Duration::from_secs_f64(self.steps as f64 / self.hz);
        self.steps += 1;
        at
    }

    /// Sleeps until the next step may start, in slices of at most 50 ms so that a stop request
    /// (`stop()` true) ends the wait early.
    pub fn wait(&mut self, stop: impl Fn() -> bool) {
        let at = self.next_start(Instant::now());
        while !stop() {
            let now = Instant::now();
            if now >= at {
                break;
            }
            std::thread::sleep((at - now).min(Duration::from_millis(50)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_k_starts_k_over_hz_after_the_first() {
        let t0 = Instant::now();
        let mut p = Pace::new(4.0);
        assert_eq!(p.next_start(t0), t0);
        // However late the caller asks, the schedule is anchored at the first step.
        assert_eq!(p.next_start(t0 + Duration::from_secs(3)), t0 + Duration::from_millis(250));
        assert_eq!(p.next_start(t0), t0 + Duration::from_millis(500));
    }

    #[test]
    fn rates_are_checked() {
        assert_eq!(parse_rate("2.5"), Ok(2.5));
        for bad in ["0", "-1", "inf", "NaN", "fast", ""] {
            let e = parse_rate(bad).unwrap_err();
            assert!(e.contains("--rate"), "{bad}: {e}");
        }
    }

    #[test]
    fn a_stop_request_ends_the_wait() {
        let mut p = Pace::new(0.001); // the second step would start after 1000 s
        p.wait(|| false);
        let t = Instant::now();
        p.wait(|| true);
        assert!(t.elapsed() < Duration::from_secs(1));
    }
}
