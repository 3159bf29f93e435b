//! The ROS 2 graph (`gsg launch`, `gsg node ...`), end to end over DDS.
//!
//! Every test runs its processes inside a private network namespace (loopback only): the test
//! re-runs its own test binary, filtered to itself, under `unshare -n` (root) or `unshare -rn`,
//! brings the loopback up with multicast, and only then starts DDS participants. So no DDS
//! traffic ever leaves the machine, and tests running side by side cannot see each other.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::{GSG, in_netns, ok, run, run_words, tmpdir};

fn lines(p: &Path) -> Vec<String> {
    std::fs::read_to_string(p).unwrap_or_default().lines().map(str::to_string).collect()
}

/// The world's `summary {...}` lines.
fn summaries(stdout: &str) -> Vec<serde_json::Value> {
    stdout.lines().filter_map(|l| l.strip_prefix("summary ")).map(|j| serde_json::from_str(j).unwrap()).collect()
}

fn assert_same_trace(dds: &Path, sim: &Path) {
    let (a, b) = (lines(dds), lines(sim));
    assert!(!b.is_empty(), "empty in-process trace");
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "trace line {} differs (DDS graph vs in-process)", i + 1);
    }
    assert_eq!(a.len(), b.len(), "trace lengths differ");
}

fn simulate(extra: &[&str], trace: &Path) {
    let mut args = vec!["simulate"];
    args.extend_from_slice(extra);
    let t = trace.display().to_string();
    args.extend_from_slice(&["--trace", &t]);
    ok(&run(&args), "gsg simulate");
}

/// `gsg launch` of 3 ss-10 episodes of `seed` with the patrol `policy`, traced, with a generous
/// step timeout (on a busy machine nobody may time out, or the run differs from in-process).
fn launch_three_episodes(seed: &str, policy: &str, trace: &str, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["launch", "--host-network", "--scenario", "ss-10", "--episodes", "3", "--seed", seed];
    args.extend(["--policy", policy, "--trace", trace, "--step-timeout-ms", "20000"]);
    args.extend_from_slice(extra);
    run(&args)
}

/// `gsg launch` of `episodes` of `scenario` (seed `seed`) with the shipped patrol `policy`
/// (a folder under policies/), traced into `trace`, with a generous step timeout, the
/// summaries checked (one per episode, no missing action), then the same episodes in-process:
/// the two traces must be equal. Returns the launch's stderr.
fn shipped_graph_equals_in_process(scenario: &str, episodes: &str, seed: &str, policy: &str, extra: &[&str]) -> String {
    let d = tmpdir(&format!("{scenario}-{policy}-{seed}"));
    let (dds, sim) = (d.join("dds.jsonl"), d.join("sim.jsonl"));
    let policy = Path::new(env!("CARGO_MANIFEST_DIR")).join("policies").join(policy).display().to_string();
    let t = dds.display().to_string();
    let mut args = vec!["launch", "--host-network", "--scenario", scenario, "--episodes", episodes, "--seed", seed];
    args.extend(["--policy", &policy, "--trace", &t, "--step-timeout-ms", "20000"]);
    args.extend_from_slice(extra);
    let o = run(&args);
    let out = ok(&o, &format!("gsg launch {}", extra.join(" ")));
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    let s = summaries(&out);
    assert_eq!(s.len().to_string(), episodes, "one summary per episode:\n{out}");
    assert!(s.iter().all(|x| x["missing_actions"] == 0 && x["rejected_messages"] == 0), "{out}");
    simulate(
        &["--scenario", scenario, "--episodes", episodes, "--seed", seed, "--defender", "learned", "--policy", &policy],
        &sim,
    );
    assert_same_trace(&dds, &sim);
    err
}

#[test]
fn launch_equals_in_process_with_a_learned_policy() {
    if !in_netns("launch_equals_in_process_with_a_learned_policy") {
        return;
    }
    learned_policy_graph_equals_in_process("equivalence", None);
}

/// The same with a crop-view policy: each agent node projects its full observation, built from
/// its teammates' messages, as training did.
#[test]
fn launch_equals_in_process_with_a_crop_view_policy() {
    if !in_netns("launch_equals_in_process_with_a_crop_view_policy") {
        return;
    }
    learned_policy_graph_equals_in_process("equivalence-crop", Some("view = { kind = \"crop\", radius = 3 }\n"));
}

/// The large park: big-25's 20 processes (8 drones, 5 rangers, 4 attackers) with its shipped
/// crop-view policy play exactly the in-process episodes.
#[test]
fn the_big_25_graph_plays_its_shipped_policy_as_in_process() {
    if !in_netns("the_big_25_graph_plays_its_shipped_policy_as_in_process") {
        return;
    }
    shipped_graph_equals_in_process("big-25", "2", "7", "big-25", &[]);
}

fn learned_policy_graph_equals_in_process(name: &str, config: Option<&str>) {
    let d = tmpdir(name);
    let pol = d.join("policy");
    let p = pol.display().to_string();
    let cfg = d.join("config.toml");
    let c = cfg.display().to_string();
    let mut extra = vec![p.as_str(), "--quiet"];
    if let Some(text) = config {
        std::fs::write(&cfg, text).unwrap();
        extra.extend(["--config", c.as_str()]);
    }
    ok(
        &run_words("train patrol --scenario ss-10 --steps 800 --parallel 4 --eval-episodes 0 --out", &extra),
        "gsg train patrol",
    );
    let (dds, sim) = (d.join("dds.jsonl"), d.join("sim.jsonl"));
    let t = dds.display().to_string();
    let o = launch_three_episodes("11", &p, &t, &[]);
    let out = ok(&o, "gsg launch");
    let s = summaries(&out);
    assert_eq!(s.len(), 3, "one summary per episode:\n{out}");
    for x in &s {
        assert_eq!(x["missing_actions"], 0, "{x}");
        assert_eq!(x["rejected_messages"], 0, "{x}");
    }
    simulate(
        &["--scenario", "ss-10", "--episodes", "3", "--seed", "11", "--defender", "learned", "--policy", &p],
        &sim,
    );
    assert_same_trace(&dds, &sim);
}

/// With and without the user-traffic multicast group (`--user-multicast`: a reader reached by
/// multicast or by unicast only) the graph plays exactly the in-process episodes.
#[test]
fn the_graph_plays_as_in_process_with_and_without_user_multicast() {
    if !in_netns("the_graph_plays_as_in_process_with_and_without_user_multicast") {
        return;
    }
    for mode in ["off", "on"] {
        shipped_graph_equals_in_process("ms-10", "3", "5", "ms-10", &["--user-multicast", mode]);
    }
    let o = run_words("launch --host-network --scenario ss-10 --episodes 1 --user-multicast sometimes", &[]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("--user-multicast") && e.contains("sometimes"), "{e}");
}

#[test]
fn launch_equals_in_process_with_random_patrol_two_attackers() {
    if !in_netns("launch_equals_in_process_with_random_patrol_two_attackers") {
        return;
    }
    let d = tmpdir("equivalence-random");
    let (dds, sim) = (d.join("dds.jsonl"), d.join("sim.jsonl"));
    let t = dds.display().to_string();
    let o = run_words(
        "launch --host-network --scenario mr-10 --episodes 3 --seed 4 --trace",
        &[&t, "--step-timeout-ms", "20000"],
    );
    ok(&o, "gsg launch");
    simulate(&["--scenario", "mr-10", "--episodes", "3", "--seed", "4", "--defender", "random"], &sim);
    assert_same_trace(&dds, &sim);
}

#[test]
fn the_allocator_serves_learned_deployments_as_in_process() {
    if !in_netns("the_allocator_serves_learned_deployments_as_in_process") {
        return;
    }
    let d = tmpdir("learned-deployments");
    let alloc = d.join("alloc");
    let a = alloc.display().to_string();
    // A tiny coPO allocation policy (the wiring, not its quality, is under test here).
    let o = run_words(
        "train alloc --algo copo --scenario ss-10 --random-patrol --iterations 3 --embed-samples 1500 --eval-episodes 2 --eval-seeds 1 --quiet --out",
        &[&a],
    );
    ok(&o, "gsg train alloc");
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("policies/ss-10").display().to_string();
    let base = ["--scenario", "ss-10", "--episodes", "3", "--seed", "5", "--defender", "learned", "--policy", &p];
    // The graph serving `policy` plays what `gsg simulate --alloc-policy` plays; its trace.
    let served = |policy: &str, tag: &str, source: &str| {
        let (dds, sim) = (d.join(format!("dds-{tag}.jsonl")), d.join(format!("sim-{tag}.jsonl")));
        let t = dds.display().to_string();
        let o = launch_three_episodes("5", &p, &t, &["--alloc-policy", policy]);
        ok(&o, &format!("gsg launch --alloc-policy ({tag})"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(&format!("allocation source: {source}")), "{err}");
        let mut args = base.to_vec();
        args.extend(["--alloc-policy", policy]);
        simulate(&args, &sim);
        assert_same_trace(&dds, &sim);
        dds
    };
    let dds = served(&a, "copo", "learned allocation policy");
    // And the learned deployments are not the uniform ones.
    let uni = d.join("uniform.jsonl");
    simulate(&base, &uni);
    assert_ne!(lines(&dds), lines(&uni), "the learned policy served the uniform allocations");
    // The LP baseline's policy is served the same way (one serving type for every algorithm).
    let lp = d.join("lp").display().to_string();
    let o = run_words(
        "train alloc --algo lp --scenario ss-10 --random-patrol --lp-rounds 1 --eval-episodes 0 --quiet --out",
        &[&lp],
    );
    ok(&o, "gsg train alloc --algo lp");
    served(&lp, "lp", "LP allocation policy");
}

/// The world's `missing` lines (docs/ros2.md, "Stdout protocol").
fn missing_lines(out: &str) -> Vec<gsg_nodes::protocol::Missing> {
    out.lines()
        .filter_map(|l| gsg_nodes::protocol::parse(gsg_nodes::protocol::MISSING, l))
        .map(|j| serde_json::from_str(j).unwrap_or_else(|e| panic!("a bad missing line {j:?}: {e}")))
        .collect()
}

/// `gsg ARGS` with its stdout as given and its stderr collected by [`collect_stderr`].
fn spawn_logged(args: &[&str], stdout: Stdio) -> (Child, std::sync::Arc<std::sync::Mutex<Vec<String>>>) {
    let mut child = Command::new(GSG).args(args).stdout(stdout).stderr(Stdio::piped()).spawn().expect("start gsg");
    let log = collect_stderr(&mut child);
    (child, log)
}

/// Reads a child's stderr on a thread, keeping every line.
fn collect_stderr(child: &mut Child) -> std::sync::Arc<std::sync::Mutex<Vec<String>>> {
    let store = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let err = child.stderr.take().expect("piped stderr");
    let s = std::sync::Arc::clone(&store);
    std::thread::spawn(move || {
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            s.lock().unwrap().push(line);
        }
    });
    store
}

/// Waits for `f`; on timeout fails with the graph's log so far.
fn wait_until(what: &str, timeout: Duration, log: &std::sync::Mutex<Vec<String>>, mut f: impl FnMut() -> bool) {
    let end = Instant::now() + timeout;
    while !f() {
        if Instant::now() >= end {
            let log = log.lock().map(|l| l.join("\n")).unwrap_or_default();
            panic!("timed out waiting for {what}; the log so far:\n{log}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn steps_in(trace: &Path) -> usize {
    lines(trace).iter().filter(|l| l.starts_with("{\"type\":\"step\"")).count()
}

/// A child killed (and reaped) when dropped, so a failing test leaves no node behind.
struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn ranger_1() -> Child {
    Command::new(GSG)
        .args(["node", "agent", "--role", "ranger", "--id", "1", "--scenario", "ss-10", "--random-patrol"])
        .args(["--team-timeout-ms", "150"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start ranger_1")
}

#[test]
fn a_killed_ranger_is_missed_and_acts_again_after_a_restart() {
    if !in_netns("a_killed_ranger_is_missed_and_acts_again_after_a_restart") {
        return;
    }
    let d = tmpdir("faults");
    let trace = d.join("dds.jsonl");
    let t = trace.display().to_string();
    let r1 = KillOnDrop(ranger_1());
    let (mut launch, log) = spawn_logged(
        &[
            ["launch", "--host-network", "--scenario", "ss-10", "--episodes", "6", "--seed", "3", "--trace", &t]
                .as_slice(),
            ["--step-timeout-ms", "300", "--without", "ranger_1"].as_slice(),
        ]
        .concat(),
        Stdio::piped(),
    );
    wait_until("5 steps", Duration::from_secs(120), &log, || steps_in(&trace) >= 5);
    drop(r1);
    let killed_at = steps_in(&trace);
    wait_until("missing actions", Duration::from_secs(60), &log, || {
        log.lock().unwrap().iter().any(|l| l.contains("ranger_1: no action"))
    });
    wait_until("4 more steps", Duration::from_secs(60), &log, || steps_in(&trace) >= killed_at + 4);
    let r1 = KillOnDrop(ranger_1());
    let restarted_at = steps_in(&trace);
    let mut out = String::new();
    std::io::Read::read_to_string(launch.stdout.as_mut().unwrap(), &mut out).unwrap();
    let st = launch.wait().unwrap();
    drop(r1);
    let log = log.lock().unwrap().join("\n");
    assert!(st.success(), "gsg launch failed:\n{out}\n{log}");
    let s = summaries(&out);
    assert_eq!(s.len(), 6, "every episode completes:\n{out}\n{log}");
    let missing: u64 = s.iter().map(|x| x["missing_actions"].as_u64().unwrap()).sum();
    assert!(missing >= 4, "the world reports the killed ranger's missing actions: {missing}\n{out}");
    // After the restart, ranger_1 acts again: the last missing action is well before the end.
    let total = steps_in(&trace);
    let misses = missing_lines(&out).iter().filter(|m| m.agent == "ranger_1").count();
    assert!(
        misses < total - killed_at,
        "ranger_1 never acted again after its restart at step {restarted_at} ({misses} misses, {total} steps)\n{log}"
    );
    assert!(total > restarted_at + 5, "too few steps after the restart to tell ({total})");
}

#[test]
fn bad_actions_are_rejected_and_counted() {
    if !in_netns("bad_actions_are_rejected_and_counted") {
        return;
    }
    let d = tmpdir("bad-input");
    let (dds, sim) = (d.join("dds.jsonl"), d.join("sim.jsonl"));
    let t = dds.display().to_string();
    let launch = Command::new(GSG)
        .args(["launch", "--host-network", "--scenario", "ss-10", "--episodes", "4", "--seed", "2", "--trace", &t])
        .args(["--step-timeout-ms", "20000"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start gsg launch");
    let injectors: Vec<Child> = [("unknown-agent", "drone_0"), ("past-step", "ranger_0"), ("bad-index", "attacker_0")]
        .iter()
        .map(|(fault, target)| {
            Command::new(GSG)
                .args(["node", "inject", "--fault", fault, "--target", target, "--count", "3", "--timeout-s", "60"])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("start an injector")
        })
        .collect();
    let o = launch.wait_with_output().unwrap();
    let out = ok(&o, "gsg launch");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    let mut sent = 0;
    let mut injector_log = String::new();
    for i in injectors {
        let io = i.wait_with_output().unwrap();
        let s = ok(&io, "gsg node inject");
        injector_log.push_str(&String::from_utf8_lossy(&io.stderr));
        sent += s.trim().strip_prefix("injected ").and_then(|n| n.parse::<u64>().ok()).unwrap_or(0);
    }
    let s = summaries(&out);
    assert_eq!(s.len(), 4, "every episode completes:\n{out}\n{err}");
    let rejected: u64 = s.iter().map(|x| x["rejected_messages"].as_u64().unwrap()).sum();
    assert!(sent >= 3, "the injectors sent too little ({sent}):\n{injector_log}\n{out}\n{err}");
    assert!(rejected >= 3, "rejected {rejected} of {sent} bad actions\n{err}");
    for what in ["unknown agent id \"drone_99\"", "for a past step", "sent action 200"] {
        assert!(err.contains(what), "no rejection logged for {what:?}:\n{err}");
    }
    // And they changed nothing: the run is still the in-process one.
    simulate(&["--scenario", "ss-10", "--episodes", "4", "--seed", "2", "--defender", "random"], &sim);
    assert_same_trace(&dds, &sim);
}

#[test]
fn a_lost_agent_is_waited_for_only_briefly() {
    if !in_netns("a_lost_agent_is_waited_for_only_briefly") {
        return;
    }
    // drone_2 never comes up: after three full step timeouts the world waits a tenth of one for
    // it, once the others have acted (it would be heard again at once: see the restart test).
    let timeout_ms = 1000u64;
    let d = tmpdir("lost-agent");
    let trace = d.join("dds.jsonl");
    let o = Command::new(GSG)
        .args(["launch", "--host-network", "--scenario", "ss-10", "--episodes", "1", "--seed", "4"])
        .args(["--trace", trace.to_str().unwrap()])
        .args(["--step-timeout-ms", &timeout_ms.to_string(), "--startup-timeout-s", "5", "--without", "drone_2"])
        .output()
        .expect("run gsg launch");
    let out = ok(&o, "gsg launch");
    let err = String::from_utf8_lossy(&o.stderr);
    let s = summaries(&out);
    assert_eq!(s.len(), 1, "{out}\n{err}");
    let steps = s[0]["steps"].as_u64().unwrap() as usize;
    assert!(steps > 3, "a short episode ({steps} steps) cannot show it:\n{err}");
    let misses = missing_lines(&out);
    assert!(misses.iter().all(|m| m.agent == "drone_2" && m.episode == 0), "{misses:?}");
    assert_eq!(misses.iter().map(|m| m.t).collect::<Vec<_>>(), (0..steps as u64).collect::<Vec<_>>(), "{out}");
    // How long the world waited at each miss: the full timeout three times, then a tenth; the
    // third miss makes it silent.
    let waited: Vec<u64> = misses.iter().map(|m| m.waited_ms).collect();
    assert!(waited[..3].iter().all(|&w| w == timeout_ms), "{waited:?}\n{err}");
    assert!(waited[3..].iter().all(|&w| w == timeout_ms / 10), "{waited:?}\n{err}");
    let silent: Vec<u64> = misses.iter().filter(|m| m.now_silent).map(|m| m.t).collect();
    assert_eq!(silent, [2], "{misses:?}");
    // The trace marks every degraded step with the agent that was missing.
    let marked: Vec<Vec<String>> = lines(&trace)
        .iter()
        .filter_map(|l| match serde_json::from_str::<gsg_core::trace::TraceLine>(l).unwrap() {
            gsg_core::trace::TraceLine::Step(s) => Some(s.missing),
            _ => None,
        })
        .collect();
    assert_eq!(marked, vec![vec!["drone_2".to_string()]; steps], "{marked:?}");
    assert_eq!(s[0]["degraded_steps"].as_u64(), Some(steps as u64), "{out}");
    // The independent checker accepts the marks (and that each missing agent stayed).
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let c = Command::new("python3").arg(repo.join("tests/trace_check.py")).arg(&trace).output().expect("python3");
    assert!(c.status.success(), "{}{}", String::from_utf8_lossy(&c.stdout), String::from_utf8_lossy(&c.stderr));
    assert_eq!(s[0]["missing_actions"].as_u64().unwrap() as usize, steps, "{out}");
}

#[test]
fn the_launcher_respawns_a_node_that_was_killed() {
    if !in_netns("the_launcher_respawns_a_node_that_was_killed") {
        return;
    }
    let d = tmpdir("respawn");
    let trace = d.join("dds.jsonl");
    let t = trace.display().to_string();
    let (mut launch, log) = spawn_logged(
        &[
            ["launch", "--host-network", "--scenario", "ss-10", "--episodes", "4", "--seed", "5", "--trace", &t]
                .as_slice(),
            ["--step-timeout-ms", "300"].as_slice(),
        ]
        .concat(),
        Stdio::piped(),
    );
    wait_until("5 steps", Duration::from_secs(120), &log, || steps_in(&trace) >= 5);
    let started = started_nodes(&log.lock().unwrap());
    let pid = started
        .iter()
        .find(|(name, _)| name == "drone_1")
        .map(|&(_, pid)| pid)
        .unwrap_or_else(|| panic!("no drone_1 pid in {started:?}"));
    // SAFETY: plain syscall to a node this test's launcher started (SIGKILL: as the OOM killer).
    unsafe { libc_kill(pid as i32, 9) };
    let killed_at = steps_in(&trace);
    wait_until("the respawn", Duration::from_secs(30), &log, || {
        log.lock().unwrap().iter().any(|l| l.starts_with("launch: respawned drone_1"))
    });
    let mut out = String::new();
    std::io::Read::read_to_string(launch.stdout.as_mut().unwrap(), &mut out).unwrap();
    let st = launch.wait().unwrap();
    let log = log.lock().unwrap().join("\n");
    assert!(st.success(), "gsg launch failed:\n{out}\n{log}");
    assert_eq!(summaries(&out).len(), 4, "every episode completes:\n{out}\n{log}");
    assert!(log.contains("launch: node drone_1 exited early (signal: 9"), "{log}");
    // The respawned drone acts again: it misses far fewer steps than the run had after the kill.
    let total = steps_in(&trace);
    let misses = missing_lines(&out).iter().filter(|m| m.agent == "drone_1").count();
    assert!(total > killed_at + 20, "too few steps after the kill to tell ({total})");
    assert!(misses < (total - killed_at) / 2, "drone_1 did not come back ({misses} misses of {total} steps)\n{log}");
}

/// The node pids `gsg launch` reports (`name[pid]`).
fn node_pids(log: &[String]) -> Vec<u32> {
    started_nodes(log).into_iter().map(|(_, pid)| pid).collect()
}

/// The `(name, pid)` of each node in the launcher's `launch: started ... name[pid] ...` line.
fn started_nodes(log: &[String]) -> Vec<(String, u32)> {
    let line = log.iter().find(|l| l.starts_with("launch: started")).cloned().unwrap_or_default();
    line.split_whitespace()
        .filter_map(|w| {
            let (name, p) = w.split_once('[')?;
            Some((name.to_string(), p.strip_suffix(']')?.parse().ok()?))
        })
        .collect()
}

fn alive(pid: u32) -> bool {
    // A reaped process has no /proc entry; a zombie would still be "alive" here.
    Path::new(&format!("/proc/{pid}")).exists()
}

#[test]
fn the_launcher_leaves_no_orphans() {
    if !in_netns("the_launcher_leaves_no_orphans") {
        return;
    }
    // Normal end.
    let (mut l, log) = spawn_logged(
        &["launch", "--host-network", "--scenario", "ss-10", "--episodes", "1", "--seed", "1"],
        Stdio::null(),
    );
    let st = l.wait().unwrap();
    assert!(st.success(), "gsg launch failed: {:?}", log.lock().unwrap());
    // The launcher's stderr is read by a thread: wait for its last line, not a fixed time.
    wait_until("the launcher's last line", Duration::from_secs(10), &log, || {
        log.lock().unwrap().iter().any(|l| l.starts_with("launch: world finished"))
    });
    let pids = node_pids(&log.lock().unwrap());
    assert_eq!(pids.len(), 9, "{:?}", log.lock().unwrap());
    // The launcher reaps every node before it exits: none may be left.
    assert!(pids.iter().all(|&p| !alive(p)), "orphans after a normal end: {pids:?}");

    // SIGINT in the middle of a long run, through the default path (the launcher re-executes
    // itself in a nested private network namespace).
    let (mut l, log) =
        spawn_logged(&["launch", "--scenario", "ss-10", "--episodes", "1000", "--seed", "1"], Stdio::null());
    wait_until("the nodes", Duration::from_secs(60), &log, || node_pids(&log.lock().unwrap()).len() == 9);
    std::thread::sleep(Duration::from_secs(3));
    let pids = node_pids(&log.lock().unwrap());
    assert!(pids.iter().all(|&p| alive(p)), "a node died early: {:?}", log.lock().unwrap());
    // SAFETY: plain syscall to our own child.
    unsafe { libc_kill(l.id() as i32, 2) };
    let end = Instant::now() + Duration::from_secs(15);
    while l.try_wait().unwrap().is_none() {
        assert!(Instant::now() < end, "the launcher did not stop on SIGINT");
        std::thread::sleep(Duration::from_millis(50));
    }
    let left: Vec<u32> = pids.iter().copied().filter(|&p| alive(p)).collect();
    assert!(left.is_empty(), "orphans after SIGINT: {left:?}\n{:?}", log.lock().unwrap());
}

#[test]
fn a_killed_launcher_takes_its_nodes_along() {
    if !in_netns("a_killed_launcher_takes_its_nodes_along") {
        return;
    }
    let (mut l, log) = spawn_logged(
        &["launch", "--host-network", "--scenario", "ss-10", "--episodes", "1000", "--seed", "1"],
        Stdio::null(),
    );
    wait_until("the nodes", Duration::from_secs(60), &log, || node_pids(&log.lock().unwrap()).len() == 9);
    let pids = node_pids(&log.lock().unwrap());
    l.kill().unwrap(); // SIGKILL: no clean-up code runs; PR_SET_PDEATHSIG must do it
    l.wait().unwrap();
    // The nodes are children of the killed launcher, re-parented to this test process's
    // subreaper or init; they must exit (and be reaped by init) within a few seconds.
    wait_until("the nodes to exit", Duration::from_secs(10), &log, || {
        pids.iter().all(|&p| {
            std::fs::read_to_string(format!("/proc/{p}/stat"))
                .map(|s| s.split_whitespace().nth(2) == Some("Z"))
                .unwrap_or(true)
        })
    });
}

#[test]
fn the_world_names_a_missing_allocator() {
    if !in_netns("the_world_names_a_missing_allocator") {
        return;
    }
    let o = run(&["node", "world", "--scenario", "ss-10", "--episodes", "1", "--startup-timeout-s", "3"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "the world ran without an allocator:\n{err}");
    assert!(err.contains("no allocator") && err.contains("/gsg/allocator/get_deployment"), "{err}");
}

unsafe extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

/// The allocator (default "enhanced" mapping) answers a client shaped like ROS 2 Jazzy's default
/// RMW, `rmw_fastrtps_cpp`: its request carries the `related_sample_identity` inline QoS with the
/// client's reply-reader GUID and an unknown sequence number, and the client takes a reply only
/// when the reply's `related_sample_identity` names that reader (or its request writer) and the
/// request's sequence number. Built on RustDDS directly (no ros2-client service code), so it
/// checks the wire, not ros2-client against itself.
#[test]
fn the_allocator_answers_a_fast_dds_shaped_client() {
    use gsg_msgs::ros2_client::dds::rustdds::{
        self, DomainParticipant, QosPolicyBuilder, RTPSEntity as _, SampleIdentity, SequenceNumber, TopicKind,
        WriteOptionsBuilder, policy,
    };
    use gsg_msgs::{GetDeployment_Request as Req, GetDeployment_Response as Resp};
    if !in_netns("the_allocator_answers_a_fast_dds_shaped_client") {
        return;
    }
    let allocator = Command::new(GSG)
        .args(["node", "allocator", "--scenario", "ss-10"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the allocator");
    let mut allocator = KillOnDrop(allocator);
    let log = collect_stderr(&mut allocator.0);
    let dp = DomainParticipant::new(0).expect("participant");
    let qos = QosPolicyBuilder::new()
        .reliability(policy::Reliability::Reliable { max_blocking_time: rustdds::Duration::from_millis(100) })
        .durability(policy::Durability::Volatile)
        .history(policy::History::KeepLast { depth: 10 })
        .build();
    let topic = |name: &str, ty: &str| dp.create_topic(name.into(), ty.into(), &qos, TopicKind::NoKey).unwrap();
    let rq = topic("rq/gsg/allocator/get_deploymentRequest", "gsg_msgs::srv::dds_::GetDeployment_Request_");
    let rr = topic("rr/gsg/allocator/get_deploymentReply", "gsg_msgs::srv::dds_::GetDeployment_Response_");
    let writer = dp.create_publisher(&qos).unwrap().create_datawriter_no_key_cdr::<Req>(&rq, None).unwrap();
    let mut reader = dp.create_subscriber(&qos).unwrap().create_datareader_no_key_cdr::<Resp>(&rr, None).unwrap();
    let reply_reader = reader.guid();
    // rmw_fastrtps_cpp: related_sample_identity = (reply reader GUID, SEQUENCENUMBER_UNKNOWN).
    let shaped = WriteOptionsBuilder::new()
        .related_sample_identity(SampleIdentity { writer_guid: reply_reader, sequence_number: SequenceNumber::UNKNOWN })
        .build();
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut asked: Option<SampleIdentity> = None;
    let mut last_ask = Instant::now() - Duration::from_secs(10);
    let mut got = None;
    while got.is_none() && Instant::now() < deadline {
        // Asked again each second until answered: the allocator may not have matched us yet.
        if last_ask.elapsed() >= Duration::from_secs(1) {
            let req = Req { side: Req::SIDE_DEFENDER, episode: 2, seed: 7 };
            asked = Some(writer.write_with_options(req, shaped.clone()).expect("write the request"));
            last_ask = Instant::now();
        }
        while let Ok(Some(s)) = reader.take_next_sample() {
            let related = s.sample_info().related_sample_identity();
            // What rmw_fastrtps_cpp's client accepts as the reply to its last request.
            let mine = related.is_some_and(|r| {
                (r.writer_guid == reply_reader || r.writer_guid == writer.guid())
                    && Some(r.sequence_number) == asked.map(|a| a.sequence_number)
            });
            if mine {
                got = Some((related, s.into_value()));
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let Some((related, resp)) = got else {
        panic!("no reply a Fast DDS client would take within 60 s; allocator log:\n{}", log.lock().unwrap().join("\n"));
    };
    assert!(resp.ok, "{resp:?}");
    assert_eq!(resp.agent_ids, ["drone_0", "drone_1", "drone_2", "ranger_0", "ranger_1"]);
    assert_eq!(resp.cells.len(), 5);
    assert_ne!(related.unwrap().sequence_number, SequenceNumber::UNKNOWN);
}

/// `gsg bench dds --phases`: the graph's nodes stamp their part of every step and the bench says
/// where a step's time goes.
#[test]
fn the_dds_bench_reports_where_a_steps_time_goes() {
    if !in_netns("the_dds_bench_reports_where_a_steps_time_goes") {
        return;
    }
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("policies/ss-10").display().to_string();
    let o = run(&["bench", "dds", "--scenario", "ss-10", "--episodes", "3", "--policy", &p, "--phases", "--json"]);
    ok(&o, "gsg bench dds --phases");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("bench JSON");
    let ph = &v["phases"];
    let steps = ph["steps"].as_u64().unwrap();
    assert!(steps >= 10, "{ph}");
    let median = |k: &str| ph["us_from_step_start"][k]["median"].as_f64().unwrap_or_else(|| panic!("no {k}: {ph}"));
    for k in gsg_nodes::timing::PHASES {
        assert!(median(k) > 0.0, "{k}: {ph}");
    }
    // Per step: first sensor before the last, a defender's team before its action.
    assert!(median("sensor_first") <= median("sensor_last"), "{ph}");
    assert!(median("team_last") <= median("acted_last"), "{ph}");
    // At least a sensor and an action per agent per step travel over UDP (ss-10: 6 agents).
    let sent = ph["udp_datagrams_per_step"]["sent"].as_f64().unwrap_or_else(|| panic!("no datagram count: {ph}"));
    assert!(sent >= 12.0, "{sent} datagrams per step: {ph}");
}

/// `gsg launch --rate HZ` on the main job's path (its own network namespace, no
/// `--host-network`, so the options must survive the re-exec into it): between the first and
/// the last episode summary the world steps at most HZ steps per second, and the trace equals
/// the unpaced in-process run.
#[test]
fn a_paced_launch_keeps_its_rate_and_its_trace() {
    if !in_netns("a_paced_launch_keeps_its_rate_and_its_trace") {
        return;
    }
    let d = tmpdir("paced");
    let (dds, sim) = (d.join("dds.jsonl"), d.join("sim.jsonl"));
    let t = dds.display().to_string();
    let hz = 40.0;
    let mut child = Command::new(GSG)
        .args(["launch", "--scenario", "ss-10", "--episodes", "3", "--seed", "5", "--rate", "40", "--trace", &t])
        .args(["--step-timeout-ms", "20000"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting gsg launch");
    let stdout = child.stdout.take().unwrap();
    let mut at = Vec::new();
    let mut out = String::new();
    for line in BufReader::new(stdout).lines().map_while(Result::ok) {
        if let Some(j) = line.strip_prefix("summary ") {
            let s: serde_json::Value = serde_json::from_str(j).unwrap();
            at.push((Instant::now(), s["steps"].as_u64().unwrap()));
        }
        out.push_str(&line);
        out.push('\n');
    }
    let st = child.wait().unwrap();
    assert!(st.success(), "gsg launch --rate failed ({st}):\n{out}");
    assert_eq!(at.len(), 3, "one summary per episode:\n{out}");
    // Episodes 2 and 3 ran between the first summary and the last, each step a period after the
    // one before; two periods are left for when this test reads the lines (unpaced, these
    // steps take a tenth of the floor).
    let steps: u64 = at[1..].iter().map(|(_, n)| n).sum();
    let took = at[2].0 - at[0].0;
    let floor = Duration::from_secs_f64((steps as f64 - 2.0) / hz);
    assert!(took >= floor, "{steps} steps in {took:?}: faster than {hz} steps/s (at least {floor:?})");
    simulate(&["--scenario", "ss-10", "--episodes", "3", "--seed", "5", "--defender", "random"], &sim);
    assert_same_trace(&dds, &sim);
}

/// `--team relay`: the defenders hear each other through the `team_relay` node (one
/// team/states sample a step) and play exactly the in-process episodes; with a defender that
/// never comes up, the relay sends the others' states at its own timeout, so only the absent one
/// misses its actions.
#[test]
fn the_team_relay_graph_plays_as_in_process_and_does_not_wait_for_the_absent() {
    if !in_netns("the_team_relay_graph_plays_as_in_process_and_does_not_wait_for_the_absent") {
        return;
    }
    let err = shipped_graph_equals_in_process("ms-10", "3", "5", "ms-10", &["--team", "relay"]);
    assert!(err.contains("[team_relay] relaying team/state to team/states for 5 defenders"), "{err}");
    assert_eq!(err.matches("; team relay)").count(), 5, "every defender uses the relay:\n{err}");

    let d = tmpdir("team-relay-absent");
    let policy = Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/ss-10").display().to_string();
    let trace = d.join("absent.jsonl");
    let o = Command::new(GSG)
        .args(["launch", "--host-network", "--scenario", "ss-10", "--episodes", "1", "--seed", "4", "--team", "relay"])
        .args(["--trace", trace.to_str().unwrap(), "--policy", &policy])
        .args(["--step-timeout-ms", "1000", "--startup-timeout-s", "5", "--without", "drone_2"])
        .output()
        .expect("run gsg launch");
    let out = ok(&o, "gsg launch --team relay --without drone_2");
    let err = String::from_utf8_lossy(&o.stderr);
    let s = summaries(&out);
    assert_eq!(s.len(), 1, "{out}\n{err}");
    let steps = s[0]["steps"].as_u64().unwrap();
    let misses = missing_lines(&out);
    assert!(steps > 3 && misses.iter().all(|m| m.agent == "drone_2"), "only drone_2 misses: {misses:?}\n{err}");
    assert_eq!(misses.len() as u64, steps, "{out}");
}

/// Who reads the drones' comms, from the graph's own discovery (`agent::comm_readers`): with the
/// direct exchange the contract's readers (signal: attackers and defenders; notify: defenders),
/// with the relay the attackers' signal only. ms-10: 3 drones, 2 rangers, 2 attackers; each
/// agent subscribes its comm topics right after announcing its action topic, so once every
/// action writer is seen (and a settle) the counts are final.
#[test]
fn with_the_team_relay_only_the_attackers_read_the_drones_comms() {
    if !in_netns("with_the_team_relay_only_the_attackers_read_the_drones_comms") {
        return;
    }
    let agents = ["drone_0", "drone_1", "drone_2", "ranger_0", "ranger_1", "attacker_0", "attacker_1"];
    for (team, signal_readers, notify_readers) in [("direct", 2 + 5, 5), ("relay", 2, 0)] {
        // A fresh participant per graph: it knows none of the previous graph's endpoints.
        let census =
            gsg_nodes::common::RosNode::start_with(&format!("comm_census_{team}"), Vec::new()).expect("census");
        let node = &census.node;
        let mut child = Command::new(GSG)
            .args(["launch", "--host-network", "--scenario", "ms-10", "--episodes", "1000000", "--team", team])
            .args(["--no-clock", "--step-timeout-ms", "200"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start gsg launch");
        let log = collect_stderr(&mut child);
        let graph = KillOnDrop(child);
        wait_until(
            &format!("every action writer and the drones' comm writers ({team})"),
            Duration::from_secs(90),
            &log,
            || {
                agents.iter().all(|a| node.publisher_count(&format!("/gsg/{a}/action")) == 1)
                    && node.publisher_count("/gsg/drones/signal") == 3
                    && node.publisher_count("/gsg/drones/notify") == 3
            },
        );
        std::thread::sleep(Duration::from_secs(2));
        let seen = (node.subscription_count("/gsg/drones/signal"), node.subscription_count("/gsg/drones/notify"));
        assert_eq!(
            seen,
            (signal_readers, notify_readers),
            "readers of (drones/signal, drones/notify) with --team {team}"
        );
        drop(graph);
        std::thread::sleep(Duration::from_secs(1));
    }
}
