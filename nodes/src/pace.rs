//! Paced mode (`gsg launch --rate HZ`): the world starts each step of the run (every step of
//! every episode) no earlier than `1 / HZ` seconds after the previous one started, for live
//! viewing and hardware in the loop: never more than HZ steps in any second, and no burst to
//! catch up after a slow step. Pacing only delays the sensors; it never changes what an agent
//! sees or does, so a paced run's trace equals an unpaced one's.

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
    /// When the previous step started.
    last: Option<Instant>,
}

impl Pace {
    pub fn new(hz: f64) -> Pace {
        Pace { hz, last: None }
    }

    /// When the next step may start: `1 / hz` after the previous one started (the first starts
    /// at once); a step asked for later than that starts when asked. Counts the step as started
    /// then.
    pub fn next_start(&mut self, now: Instant) -> Instant {
        let at = match self.last {
            Some(last) => (last + Duration::from_secs_f64(1.0 / self.hz)).max(now),
            None => now,
        };
        self.last = Some(at);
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
    fn each_step_starts_a_period_after_the_previous_and_never_catches_up() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let mut p = Pace::new(4.0);
        assert_eq!(p.next_start(t0), t0);
        // Asked early: a period after the previous start.
        assert_eq!(p.next_start(t0), t0 + ms(250));
        // Asked late (a slow step): at once, and the next a full period after that, not sooner.
        assert_eq!(p.next_start(t0 + ms(3000)), t0 + ms(3000));
        assert_eq!(p.next_start(t0 + ms(3000)), t0 + ms(3250));
        assert_eq!(p.next_start(t0 + ms(3100)), t0 + ms(3500));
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
