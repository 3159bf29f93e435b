//! Recording (rosbag2, MCAP storage), end to end over DDS, each test in a private network
//! namespace (see tests/common): a recorded patrol read by the independent Python readers
//! (`tests/peers/bag_check.py`: mcap + mcap-ros2-support, rosbags with its RIHS01 check), the golden
//! file, published == recorded, rendering, replay round trip, Ctrl-C and kill -9.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::{GSG, in_netns, ok, run, tmpdir};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The Python of the test peers (tests/peers/setup.sh installs it once).
fn python() -> String {
    let o = Command::new(repo().join("tests/peers/setup.sh")).output().expect("run tests/peers/setup.sh");
    assert!(o.status.success(), "tests/peers/setup.sh failed: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).trim().to_string()
}

/// `bag_check.py --json` on a bag: the independent readers' verdict.
fn bag_check(bag: &Path) -> serde_json::Value {
    let o = Command::new(python())
        .arg(repo().join("tests/peers/bag_check.py"))
        .arg(bag)
        .arg("--msgs")
        .arg(repo().join("msgs"))
        .arg("--json")
        .output()
        .expect("run bag_check.py");
    let out = String::from_utf8_lossy(&o.stdout);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_else(|e| {
        panic!("bag_check.py printed no JSON ({e}):\n{out}\n{}", String::from_utf8_lossy(&o.stderr))
    });
    assert!(o.status.success() && v["ok"] == true, "bag_check.py rejected {}:\n{v:#}", bag.display());
    v
}

/// Per topic, what each process said it published (`published {...}` lines) and what the recorder
/// wrote (`recorded {...}`).
fn published_and_recorded(stdout: &str) -> (BTreeMap<String, u64>, BTreeMap<String, u64>) {
    let mut published = BTreeMap::new();
    let mut recorded = BTreeMap::new();
    for line in stdout.lines() {
        if let Some(j) = line.strip_prefix("published ") {
            let m: BTreeMap<String, u64> = serde_json::from_str(j).unwrap();
            for (k, v) in m {
                *published.entry(k).or_insert(0) += v;
            }
        }
        if let Some(j) = line.strip_prefix("recorded ") {
            let v: serde_json::Value = serde_json::from_str(j).unwrap();
            for (k, n) in v["topics"].as_object().unwrap() {
                recorded.insert(k.clone(), n.as_u64().unwrap());
            }
        }
    }
    (published, recorded)
}

/// `gsg bag dump` as `(topic, message JSON)` pairs in file order.
fn dump(bag: &Path) -> Vec<(String, serde_json::Value)> {
    let out = ok(&run(&["bag", "dump", bag.to_str().unwrap()]), "gsg bag dump");
    out.lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            (v["topic"].as_str().unwrap().to_string(), v["msg"].clone())
        })
        .collect()
}

/// Topics several processes publish on: their interleaving depends on DDS timing, not on the game.
const MULTI_PUBLISHER: [&str; 3] = ["/gsg/team/state", "/gsg/drones/signal", "/gsg/drones/notify"];

/// A recording with timing taken out, message by message: per topic, in topic order, the
/// messages in recorded order; on multi-publisher topics sorted; and on `/gsg/team/state`, the
/// sensors and the actions without repeats (a defender re-sends its last state every 100 ms
/// until the next step, and the world re-sends a step's sensors while an action is late, which
/// the agents answer with the same team state and action: as often as timing allows).
fn normalized(messages: &[(String, serde_json::Value)]) -> Vec<String> {
    let mut per: BTreeMap<&str, Vec<String>> = BTreeMap::new();
    for (t, m) in messages {
        per.entry(t.as_str()).or_default().push(serde_json::json!({"topic": t, "msg": m}).to_string());
    }
    let mut out = Vec::new();
    for (t, mut v) in per {
        if MULTI_PUBLISHER.contains(&t) {
            v.sort();
        }
        if t == "/gsg/team/state" || t.ends_with("/sensor") || t.ends_with("/action") {
            v.dedup();
        }
        out.extend(v);
    }
    out
}

fn golden_path() -> PathBuf {
    repo().join("tests/golden/patrol-ss10-seed7.jsonl")
}

/// `gsg launch` of ss-10 (in this namespace) recording `episodes` of run seed `seed` into `bag`.
fn recorded_launch_args<'a>(bag: &'a Path, episodes: &'a str, seed: &'a str) -> Vec<&'a str> {
    let words = "launch --host-network --scenario ss-10 --episodes";
    let mut args: Vec<&str> = words.split(' ').collect();
    args.extend([episodes, "--seed", seed, "--record", bag.to_str().unwrap()]);
    args
}

fn launch_recorded(bag: &Path, episodes: &str, extra: &[&str]) -> std::process::Output {
    let mut args = recorded_launch_args(bag, episodes, "7");
    args.extend_from_slice(&["--step-timeout-ms", "3000"]);
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn a_recorded_patrol_is_readable_complete_golden_renderable_and_replays() {
    if !in_netns("a_recorded_patrol_is_readable_complete_golden_renderable_and_replays") {
        return;
    }
    let dir = tmpdir("recorded");
    let bag = dir.join("patrol");
    let policy = repo().join("policies/ss-10");
    let trace = dir.join("trace.jsonl");
    let o = launch_recorded(&bag, "2", &["--policy", policy.to_str().unwrap(), "--trace", trace.to_str().unwrap()]);
    let out = ok(&o, "gsg launch --record");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(&format!("patrol recorded in {}", bag.display())), "{err}");
    for s in out.lines().filter_map(|l| l.strip_prefix("summary ")) {
        let v: serde_json::Value = serde_json::from_str(s).unwrap();
        assert_eq!(v["missing_actions"], 0, "a slow step changes the patrol: {s}");
    }

    // The independent readers open it, decode every message and accept every type hash.
    let check = bag_check(&bag);
    assert!(check["messages"].as_u64().unwrap() > 100, "{check:#}");
    for t in ["/gsg/world/state", "/gsg/map", "/gsg/markers", "/clock", "/gsg/drone_0/action", "/gsg/ranger_1/sensor"] {
        assert!(check["topics"][t]["count"].as_u64().unwrap() > 0, "{t}: {check:#}");
    }

    // Nothing dropped: every message any node published is in the bag.
    let (published, recorded) = published_and_recorded(&out);
    assert!(!published.is_empty());
    for (topic, n) in &published {
        assert_eq!(recorded.get(topic), Some(n), "{topic}: published {n}, recorded {:?}", recorded.get(topic));
    }

    // The golden file: the same fixed-seed patrol, message by message (timestamps excepted).
    let got = normalized(&dump(&bag));
    if std::env::var("GSG_BLESS").as_deref() == Ok("1") {
        std::fs::create_dir_all(golden_path().parent().unwrap()).unwrap();
        std::fs::write(golden_path(), got.join("\n") + "\n").unwrap();
    }
    let want: Vec<String> =
        std::fs::read_to_string(golden_path()).expect("tests/golden file").lines().map(str::to_string).collect();
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_eq!(g, w, "line {} of {} differs", i + 1, golden_path().display());
    }
    assert_eq!(
        got.len(),
        want.len(),
        "the recording has {} normalized messages, the golden file {}",
        got.len(),
        want.len()
    );

    // gsg analyze reads the same behaviour from the bag as from the run's trace.
    let (from_bag, from_trace) = (dir.join("analyze-bag"), dir.join("analyze-trace"));
    ok(&run(&["analyze", "--bag", bag.to_str().unwrap(), "--out", from_bag.to_str().unwrap()]), "analyze --bag");
    ok(
        &run(&["analyze", "--trace", trace.to_str().unwrap(), "--out", from_trace.to_str().unwrap()]),
        "analyze --trace",
    );
    let rows = |d: &Path| -> Vec<String> {
        let csv = std::fs::read_to_string(d.join("behaviour.csv")).unwrap();
        csv.lines().skip(1).map(|l| l.split_once(',').unwrap().1.to_string()).collect()
    };
    let (b, t) = (rows(&from_bag), rows(&from_trace));
    assert!(b.len() > 20, "{b:?}");
    assert_eq!(b, t, "analyze --bag vs --trace of the same run");

    // gsg bag info.
    let info = ok(&run(&["bag", "info", bag.to_str().unwrap()]), "gsg bag info");
    assert!(info.contains("Topic: /gsg/world/state"), "{info}");
    assert!(info.contains("Type: visualization_msgs/msg/MarkerArray"), "{info}");

    // Pictures: a GIF with one frame per step of episode 0, a PNG sheet, the attack heatmap.
    let steps0 = out
        .lines()
        .filter_map(|l| l.strip_prefix("summary "))
        .map(|s| serde_json::from_str::<serde_json::Value>(s).unwrap())
        .find(|v| v["episode"] == 0)
        .unwrap()["steps"]
        .as_u64()
        .unwrap();
    let gif = dir.join("e0.gif");
    let r =
        ok(&run(&["render", bag.to_str().unwrap(), "--episode", "0", "--out", gif.to_str().unwrap()]), "render gif");
    assert!(r.contains(&format!("({} frames of episode 0)", steps0 + 1)), "{r}");
    assert!(std::fs::read(&gif).unwrap().starts_with(b"GIF89a"));
    let png = dir.join("e1.png");
    ok(&run(&["render", bag.to_str().unwrap(), "--episode", "1", "--out", png.to_str().unwrap()]), "render png");
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    let heat = dir.join("heat.png");
    ok(&run(&["render", bag.to_str().unwrap(), "--heatmap", "--out", heat.to_str().unwrap()]), "heatmap");
    let e = run(&["render", bag.to_str().unwrap(), "--episode", "9", "--out", gif.to_str().unwrap()]);
    assert!(!e.status.success() && String::from_utf8_lossy(&e.stderr).contains("episode 9 is not in the bag"));

    // Round trip: replay the bag into a second recorder; the same messages, byte for byte.
    let again = dir.join("again");
    let mut rec = Command::new(GSG)
        .args(["node", "recorder", "--scenario", "ss-10", "--episodes", "2", "--out", again.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let replay = run(&["bag", "replay", bag.to_str().unwrap(), "--rate", "4", "--wait-s", "20"]);
    ok(&replay, "gsg bag replay");
    let deadline = Instant::now() + Duration::from_secs(30);
    while rec.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "the second recorder did not stop after 2 episode summaries");
        std::thread::sleep(Duration::from_millis(50));
    }
    let a = gsg_bag_messages(&bag);
    let b = gsg_bag_messages(&again);
    for (topic, msgs) in &a {
        assert_eq!(b.get(topic).map(Vec::len), Some(msgs.len()), "{topic}: replayed and recorded again, counts differ");
        assert_eq!(b.get(topic), Some(msgs), "{topic}: replayed and recorded again, messages differ");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Per topic, the decoded messages in recorded order.
fn gsg_bag_messages(bag: &Path) -> BTreeMap<String, Vec<serde_json::Value>> {
    let mut out: BTreeMap<String, Vec<serde_json::Value>> = BTreeMap::new();
    for (t, m) in dump(bag) {
        out.entry(t).or_default().push(m);
    }
    out
}

/// Starts `gsg launch --record` with piped output; returns the child and its stdout lines as they
/// come, and its stderr lines.
/// A recorded `gsg launch` (ss-10, seed 3) running in the background, its stdout and stderr
/// lines arriving on `out` and `err`.
struct Recording {
    dir: PathBuf,
    bag: PathBuf,
    child: std::process::Child,
    out: std::sync::mpsc::Receiver<String>,
    err: std::sync::mpsc::Receiver<String>,
}

/// Starts [`Recording`] of `episodes` into a fresh `<folder>/bag` when `test` runs inside its
/// network namespace ([`in_netns`]); `None` in the outer run.
fn start_recording(test: &str, folder: &str, episodes: &str) -> Option<Recording> {
    if !in_netns(test) {
        return None;
    }
    let dir = tmpdir(folder);
    let bag = dir.join("bag");
    let mut child = Command::new(GSG)
        .args(recorded_launch_args(&bag, episodes, "3"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pipe = |r: Box<dyn std::io::Read + Send>| {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(r).lines().map_while(Result::ok) {
                let _ = tx.send(l);
            }
        });
        rx
    };
    let out = pipe(Box::new(child.stdout.take().unwrap()));
    let err = pipe(Box::new(child.stderr.take().unwrap()));
    Some(Recording { dir, bag, child, out, err })
}

fn wait_for_line(rx: &std::sync::mpsc::Receiver<String>, seen: &mut Vec<String>, prefix: &str, n: usize) {
    let deadline = Instant::now() + Duration::from_secs(120);
    while seen.iter().filter(|l| l.starts_with(prefix)).count() < n {
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(!left.is_zero(), "no {n} `{prefix}` lines in time; got:\n{}", seen.join("\n"));
        if let Ok(l) = rx.recv_timeout(left) {
            seen.push(l);
        }
    }
}

#[test]
fn ctrl_c_on_the_launcher_leaves_a_complete_bag() {
    let Some(Recording { dir, bag, mut child, out, .. }) =
        start_recording("ctrl_c_on_the_launcher_leaves_a_complete_bag", "ctrl-c", "500")
    else {
        return;
    };
    let mut seen = Vec::new();
    wait_for_line(&out, &mut seen, "summary ", 1);
    // SAFETY: a signal to our own child.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let st = child.wait().unwrap();
    assert!(!st.success(), "an interrupted launch reports it");
    assert!(bag.join("metadata.yaml").is_file(), "no metadata.yaml after Ctrl-C");
    let info = ok(&run(&["bag", "info", bag.to_str().unwrap(), "--json"]), "gsg bag info");
    let v: serde_json::Value = serde_json::from_str(&info).unwrap();
    assert_eq!(v["has_summary"], true, "{v:#}");
    let summaries =
        v["topics"].as_array().unwrap().iter().find(|t| t[0] == "/gsg/episode/summary").unwrap()[2].as_u64();
    assert!(summaries >= Some(1), "{v:#}");
    bag_check(&bag);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_recorder_killed_with_sigkill_leaves_a_repairable_bag() {
    let Some(Recording { dir, bag, mut child, out, err }) =
        start_recording("a_recorder_killed_with_sigkill_leaves_a_repairable_bag", "kill-9", "4")
    else {
        return;
    };
    let mut seen_err = Vec::new();
    wait_for_line(&err, &mut seen_err, "launch: started", 1);
    let started = seen_err.iter().find(|l| l.starts_with("launch: started")).unwrap();
    let pid: i32 = started
        .split_whitespace()
        .find_map(|w| w.strip_prefix("recorder[").and_then(|p| p.strip_suffix(']')))
        .unwrap_or_else(|| panic!("no recorder pid in {started:?}"))
        .parse()
        .unwrap();
    let mut seen = Vec::new();
    wait_for_line(&out, &mut seen, "summary ", 2);
    // Let the recorder take the second summary and flush; then kill it outright.
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: a signal to a process of our launch.
    unsafe {
        libc::kill(pid, libc::SIGKILL);
    }
    let st = child.wait().unwrap();
    assert!(st.success(), "the patrol goes on without its recorder");
    assert!(!bag.join("metadata.yaml").exists(), "a killed recorder cannot have written metadata.yaml");
    let e = run(&["bag", "info", bag.to_str().unwrap()]);
    assert!(!e.status.success());
    assert!(String::from_utf8_lossy(&e.stderr).contains("gsg bag repair"), "{}", String::from_utf8_lossy(&e.stderr));
    let r = ok(&run(&["bag", "repair", bag.to_str().unwrap()]), "gsg bag repair");
    assert!(r.contains("repaired"), "{r}");
    let check = bag_check(&bag);
    // Every episode whose summary was flushed is there, from t = 0 to its end.
    assert!(check["topics"]["/gsg/episode/summary"]["count"].as_u64() >= Some(2), "{check:#}");
    let states = dump(&bag);
    let ts: Vec<u64> = states
        .iter()
        .filter(|(t, m)| t == "/gsg/world/state" && m["episode"] == 0)
        .map(|(_, m)| m["t"].as_u64().unwrap())
        .collect();
    assert_eq!(ts, (0..ts.len() as u64).collect::<Vec<_>>(), "episode 0's states are complete and in order");
    std::fs::remove_dir_all(&dir).ok();
}

/// The Foxglove layout (docs/foxglove) plots and shows topics and fields the runtime really has.
#[test]
fn the_foxglove_layout_refers_to_real_topics_and_fields() {
    let text = std::fs::read_to_string(repo().join("docs/foxglove/gsg-patrol-layout.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let fields = |ty: &str| -> Vec<String> {
        let parts: Vec<&str> = ty.split('/').collect();
        let spec = gsg_msgs::idl::parse_msg(parts[0], parts[2], gsg_msgs::definition(ty).unwrap()).unwrap();
        spec.fields.iter().map(|f| f.name.clone()).collect()
    };
    let types: BTreeMap<&str, &str> = BTreeMap::from([
        ("/gsg/episode/summary", "gsg_msgs/msg/EpisodeSummary"),
        ("/gsg/world/state", "gsg_msgs/msg/WorldState"),
        ("/gsg/map", "nav_msgs/msg/OccupancyGrid"),
        ("/gsg/markers", "visualization_msgs/msg/MarkerArray"),
    ]);
    let mut checked = 0;
    for (id, panel) in v["configById"].as_object().unwrap() {
        for p in panel["paths"].as_array().into_iter().flatten() {
            let path = p["value"].as_str().unwrap();
            let (topic, field) = path.split_once('.').unwrap();
            let ty = types.get(topic).unwrap_or_else(|| panic!("{id}: unknown topic {topic}"));
            assert!(fields(ty).iter().any(|f| f == field), "{id}: {ty} has no field {field}");
            checked += 1;
        }
        if let Some(t) = panel["topicPath"].as_str() {
            assert!(types.contains_key(t), "{id}: unknown topic {t}");
            checked += 1;
        }
        for t in panel["topics"].as_object().into_iter().flatten().map(|(k, _)| k) {
            assert!(types.contains_key(t.as_str()), "{id}: unknown topic {t}");
            checked += 1;
        }
    }
    assert!(checked >= 8, "only {checked} references checked");
}

/// Our RIHS01 hashes equal the ones `rosbags` computes: `std_msgs/msg/String` from its ROS 2
/// Jazzy type store, and every gsg_msgs type from the `.msg` files.
#[test]
fn type_hashes_equal_rosbags() {
    let script = r#"
import sys
from pathlib import Path
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
msgs = Path(sys.argv[1])
print("std_msgs/msg/String", get_typestore(Stores.ROS2_JAZZY).hash_rihs01("std_msgs/msg/String"))
types = {}
for p in sorted((msgs / "ros_deps").glob("*/msg/*.msg")):
    types.update(get_types_from_msg(p.read_text(), f"{p.parent.parent.name}/msg/{p.stem}"))
for p in sorted((msgs / "msg").glob("*.msg")):
    types.update(get_types_from_msg(p.read_text(), f"gsg_msgs/msg/{p.stem}"))
store = get_typestore(Stores.EMPTY)
store.register(types)
for p in sorted((msgs / "msg").glob("*.msg")):
    print(f"gsg_msgs/msg/{p.stem}", store.hash_rihs01(f"gsg_msgs/msg/{p.stem}"))
"#;
    let o = Command::new(python()).arg("-c").arg(script).arg(repo().join("msgs")).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
    let mut n = 0;
    for line in out.lines() {
        let (ty, theirs) = line.split_once(' ').unwrap();
        assert_eq!(gsg_msgs::rihs01::type_hash(ty).unwrap(), theirs, "{ty}");
        n += 1;
    }
    assert_eq!(n, 1 + gsg_msgs::msg::ALL.len(), "{out}");
}

/// A malformed sample on every kind of topic the nodes read — truncated, with a string length of
/// about 2 GiB, noise; sent under each topic's own type name by `gsg node garble` — is dropped
/// and counted: no node crashes, the run is still the in-process one, and the recorder's bag
/// passes the independent readers.
#[test]
fn malformed_samples_on_every_topic_are_dropped() {
    if !in_netns("malformed_samples_on_every_topic_are_dropped") {
        return;
    }
    let dir = tmpdir("garbled");
    let (bag, dds, sim) = (dir.join("bag"), dir.join("dds.jsonl"), dir.join("sim.jsonl"));
    let launch = Command::new(GSG)
        .args(["launch", "--host-network", "--scenario", "ss-10", "--episodes", "4", "--seed", "3"])
        .args(["--trace", dds.to_str().unwrap(), "--record", bag.to_str().unwrap()])
        .args(["--step-timeout-ms", "20000", "--lockstep", "exact"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start gsg launch");
    let topics = [
        "/gsg/drone_0/action",
        "/gsg/ranger_0/sensor",
        "/gsg/attacker_0/sensor",
        "/gsg/team/state",
        "/gsg/drones/signal",
        "/gsg/drones/notify",
        "/gsg/world/state",
        "/gsg/episode/summary",
    ];
    let garblers: Vec<_> = topics
        .iter()
        .map(|t| {
            Command::new(GSG)
                .args(["node", "garble", "--scenario", "ss-10", "--topic", t, "--count", "6", "--timeout-s", "90"])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("start a garbler")
        })
        .collect();
    let o = launch.wait_with_output().unwrap();
    let out = ok(&o, "gsg launch");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    for (t, g) in topics.iter().zip(garblers) {
        let go = g.wait_with_output().unwrap();
        let s = ok(&go, "gsg node garble");
        let sent: u64 = s.trim().strip_prefix("garbled ").and_then(|n| n.parse().ok()).unwrap_or(0);
        assert!(sent >= 3, "{t}: the garbler sent {sent}:\n{}", String::from_utf8_lossy(&go.stderr));
    }
    let summaries = out.lines().filter(|l| l.starts_with("summary ")).count();
    assert_eq!(summaries, 4, "every episode completes:\n{out}\n{err}");
    assert!(!err.contains("panicked") && !err.contains("respawn"), "a node failed:\n{err}");
    let dropped: Vec<&str> = err.lines().filter(|l| l.contains("undecodable sample on")).collect();
    eprintln!("{} samples reported dropped, e.g. {:?}", dropped.len(), dropped.iter().take(3).collect::<Vec<_>>());
    assert!(!dropped.is_empty(), "no node reported a dropped sample:\n{err}");
    ok(
        &run(&["simulate", "--scenario", "ss-10", "--episodes", "4", "--seed", "3", "--trace", sim.to_str().unwrap()]),
        "gsg simulate",
    );
    let (a, b) = (std::fs::read_to_string(&dds).unwrap(), std::fs::read_to_string(&sim).unwrap());
    assert!(!b.is_empty() && a == b, "the garbled run differs from in-process");
    bag_check(&bag);
    std::fs::remove_dir_all(&dir).ok();
}
