//! Where a lockstep step's time goes over DDS: each node stamps its part of every step
//! (`GSG_STEP_TIMING=1`), and [`phases`] turns the stamps of a run into per-phase medians
//! (`gsg bench dds --phases`). Wall-clock stamps, so they compare across the processes of one
//! machine; off by default (one cached environment check per call).
//!
//! Events, per `(episode, t)`: the world's `step` (before it publishes the sensors) and
//! `actions` (every action in, or the step timed out); each agent's `sensor` (its sensor
//! received), a defender's `team` (its teammates' team states in, or the team timeout) and
//! `decided` (observation built, forward done), and each agent's `acted` (action published).

use std::collections::BTreeMap;

/// The environment variable that turns the stamps on.
pub const STEP_TIMING_ENV: &str = "GSG_STEP_TIMING";

/// Whether `GSG_STEP_TIMING=1` (read once per process).
fn enabled() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| std::env::var(STEP_TIMING_ENV).as_deref() == Ok("1"))
}

/// `line` on stderr as a single write, so that lines of processes sharing the launcher's stderr
/// do not interleave.
fn emit(line: &str) {
    use std::io::Write as _;
    let _ = std::io::stderr().write_all(line.as_bytes());
}

/// With stamps on: one line `timing <node> <event> <episode> <t> <unix ns>` on stderr.
pub fn step_timing(event: &str, episode: u64, t: u32) {
    if !enabled() {
        return;
    }
    let ns = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    emit(&format!("timing {} {event} {episode} {t} {ns}\n", crate::common::label()));
}

/// With stamps on: one line `udp <episode> <in datagrams> <out datagrams>` on stderr, the UDP
/// totals of this process's network namespace (`/proc/self/net/snmp`) at the end of `episode`.
/// In the launcher's private namespace they count the whole graph's traffic.
pub fn udp_totals(episode: u64) {
    if !enabled() {
        return;
    }
    if let Some((rx, tx)) = std::fs::read_to_string("/proc/self/net/snmp").ok().and_then(|s| parse_udp(&s)) {
        emit(&format!("udp {episode} {rx} {tx}\n"));
    }
}

/// `(InDatagrams, OutDatagrams)` from the `Udp:` header and value lines of `/proc/net/snmp`.
fn parse_udp(snmp: &str) -> Option<(u64, u64)> {
    let mut rows = snmp.lines().filter(|l| l.starts_with("Udp: "));
    let (names, values) = (rows.next()?, rows.next()?);
    let field = |name: &str| {
        let i = names.split_whitespace().position(|w| w == name)?;
        values.split_whitespace().nth(i)?.parse::<u64>().ok()
    };
    Some((field("InDatagrams")?, field("OutDatagrams")?))
}

/// The phases of a step, in µs from the world's `step` stamp (`decide`: the slowest defender's
/// observation + forward, from its `team` to its `decided`).
pub const PHASES: [&str; 7] =
    ["sensor_first", "sensor_last", "team_last", "decide", "acted_last", "actions_in", "cycle"];

/// Median and 90th percentile of each phase, in µs, over the steps whose every stamp is present.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Phases {
    /// Steps summarised (episode >= `from_episode`, every agent stamped).
    pub steps: usize,
    /// Steps left out because a stamp was missing (a timed-out agent, the run's last step...).
    pub incomplete: usize,
    /// Phase name -> (median, p90) in µs.
    pub us: BTreeMap<String, (f64, f64)>,
    /// UDP datagrams (received, sent) per step in the graph's namespace, between the end of
    /// episode `from_episode - 1` and the end of the last episode (the world's `udp` lines).
    pub datagrams_per_step: Option<(f64, f64)>,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Summarises the `timing` lines in `log` (other lines are skipped) for the steps of episodes
/// `from_episode..`, `agents` being every agent node's name (a step counts only when each of them
/// stamped `sensor` and `acted`). Defenders are the agents that stamped `team`.
pub fn phases(log: &str, agents: &[String], from_episode: u64) -> Phases {
    type Step = BTreeMap<(String, String), u128>;
    let mut steps: BTreeMap<(u64, u32), Step> = BTreeMap::new();
    // The world's `udp` totals by episode.
    let mut udp: BTreeMap<u64, (u64, u64)> = BTreeMap::new();
    for line in log.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w[..] {
            ["timing", node, event, ep, t, ns] => {
                if let (Ok(ep), Ok(t), Ok(ns)) = (ep.parse::<u64>(), t.parse::<u32>(), ns.parse::<u128>())
                    && ep >= from_episode
                {
                    steps.entry((ep, t)).or_default().insert((node.to_string(), event.to_string()), ns);
                }
            }
            ["udp", ep, rx, tx] => {
                if let (Ok(ep), Ok(rx), Ok(tx)) = (ep.parse::<u64>(), rx.parse::<u64>(), tx.parse::<u64>()) {
                    udp.insert(ep, (rx, tx));
                }
            }
            _ => {}
        }
    }
    let mut samples: BTreeMap<&str, Vec<f64>> = PHASES.iter().map(|p| (*p, Vec::new())).collect();
    let (mut done, mut incomplete) = (0, 0);
    for (&(ep, t), s) in &steps {
        let get = |node: &str, ev: &str| s.get(&(node.to_string(), ev.to_string())).copied();
        let Some(start) = get("world", "step") else {
            incomplete += 1;
            continue;
        };
        let us = |ns: u128| ns.saturating_sub(start) as f64 / 1000.0;
        let sensors: Option<Vec<u128>> = agents.iter().map(|a| get(a, "sensor")).collect();
        let acted: Option<Vec<u128>> = agents.iter().map(|a| get(a, "acted")).collect();
        let (Some(sensors), Some(acted), Some(actions)) = (sensors, acted, get("world", "actions")) else {
            incomplete += 1;
            continue;
        };
        let defenders: Vec<&String> = agents.iter().filter(|a| get(a, "team").is_some()).collect();
        let team: Vec<u128> = defenders.iter().filter_map(|a| get(a, "team")).collect();
        let decide: Vec<f64> = defenders
            .iter()
            .filter_map(|a| Some(get(a, "decided")?.saturating_sub(get(a, "team")?) as f64 / 1000.0))
            .collect();
        done += 1;
        let mut put = |k: &str, v: Option<f64>| {
            if let (Some(v), Some(list)) = (v, samples.get_mut(k)) {
                list.push(v);
            }
        };
        put("sensor_first", sensors.iter().min().map(|&x| us(x)));
        put("sensor_last", sensors.iter().max().map(|&x| us(x)));
        put("team_last", team.iter().max().map(|&x| us(x)));
        put("decide", decide.iter().copied().reduce(f64::max));
        put("acted_last", acted.iter().max().map(|&x| us(x)));
        put("actions_in", Some(us(actions)));
        let next = steps.get(&(ep, t + 1)).and_then(|n| n.get(&("world".to_string(), "step".to_string())));
        put("cycle", next.map(|&n| us(n)));
    }
    let us = samples
        .into_iter()
        .filter(|(_, v)| !v.is_empty())
        .map(|(k, mut v)| {
            v.sort_by(f64::total_cmp);
            (k.to_string(), (percentile(&v, 0.5), percentile(&v, 0.9)))
        })
        .collect();
    // Datagrams: from the `udp` line of the episode before the first summarised one to the last.
    let played = steps
        .iter()
        .filter(|((ep, _), s)| *ep >= from_episode && s.contains_key(&("world".into(), "step".into())))
        .count();
    let datagrams_per_step = match (from_episode.checked_sub(1).and_then(|e| udp.get(&e)), udp.last_key_value()) {
        (Some(&(rx0, tx0)), Some((&last, &(rx1, tx1)))) if last >= from_episode && played > 0 => {
            Some((rx1.saturating_sub(rx0) as f64 / played as f64, tx1.saturating_sub(tx0) as f64 / played as f64))
        }
        _ => None,
    };
    Phases { steps: done, incomplete, us, datagrams_per_step }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(node: &str, ev: &str, ep: u64, t: u32, us: u128) -> String {
        format!("timing {node} {ev} {ep} {t} {}\n", 1_000_000_000_000 + us * 1000)
    }

    #[test]
    fn udp_totals_come_from_the_snmp_table() {
        let snmp = "Ip: Forwarding DefaultTTL\nIp: 1 64\nUdp: InDatagrams NoPorts InErrors OutDatagrams\nUdp: 571494 231 0 375126\nUdpLite: InDatagrams\nUdpLite: 0\n";
        assert_eq!(parse_udp(snmp), Some((571494, 375126)));
        assert_eq!(parse_udp("Udp: InDatagrams\n"), None);
    }

    #[test]
    fn phases_are_measured_from_the_worlds_step_stamp() {
        let agents = vec!["drone_0".to_string(), "attacker_0".to_string()];
        let mut log = String::from("[world] unrelated line\ntiming garbage\n");
        for t in 0..3u32 {
            let base = 10_000 * t as u128;
            log += &line("world", "step", 1, t, base);
            log += &line("drone_0", "sensor", 1, t, base + 100);
            log += &line("attacker_0", "sensor", 1, t, base + 300);
            log += &line("drone_0", "team", 1, t, base + 500);
            log += &line("drone_0", "decided", 1, t, base + 540 + 10 * t as u128);
            log += &line("drone_0", "acted", 1, t, base + 600);
            log += &line("attacker_0", "acted", 1, t, base + 350);
            log += &line("world", "actions", 1, t, base + 700);
        }
        // Episode 0 is left out; a step without the attacker's action is incomplete.
        log += &line("world", "step", 0, 0, 0);
        log += &line("world", "step", 2, 0, 0);
        log += &line("drone_0", "sensor", 2, 0, 5);
        log += "udp 0 1000 700\nudp 1 1330 900\nudp 2 1400 980\n";
        let p = phases(&log, &agents, 1);
        assert_eq!((p.steps, p.incomplete), (3, 1));
        // 4 steps played in episodes 1.. (3 complete, 1 not): (1400 - 1000) / 4, (980 - 700) / 4.
        assert_eq!(p.datagrams_per_step, Some((100.0, 70.0)));
        assert_eq!(p.us["sensor_first"], (100.0, 100.0));
        assert_eq!(p.us["sensor_last"], (300.0, 300.0));
        assert_eq!(p.us["team_last"], (500.0, 500.0));
        assert_eq!(p.us["decide"], (50.0, 60.0));
        assert_eq!(p.us["acted_last"], (600.0, 600.0));
        assert_eq!(p.us["actions_in"], (700.0, 700.0));
        // Two steps have a next step in the same episode.
        assert_eq!(p.us["cycle"], (10_000.0, 10_000.0));
    }
}
