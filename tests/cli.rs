//! The `gsg` command line, end to end: traces follow the contract for every preset (checked
//! by the independent Python checker), are deterministic, and bad input gives clear errors.

use std::path::{Path, PathBuf};
use std::process::Command;

use gsg_core::trace::TraceLine;

mod common;

use common::{gsg, stderr, tmpdir};

fn simulate_trace(scenario: &str, seed: u64, episodes: u64, extra: &[&str], out: &Path) {
    let mut args = vec![
        "simulate".to_string(),
        "--scenario".into(),
        scenario.into(),
        "--episodes".into(),
        episodes.to_string(),
        "--seed".into(),
        seed.to_string(),
        "--json".into(),
        "--trace".into(),
        out.display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = gsg(&refs);
    assert!(o.status.success(), "gsg simulate failed: {}", stderr(&o));
}

fn check_with_python(traces: &[PathBuf]) {
    let checker = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/trace_check.py");
    let o = Command::new("python3").arg(&checker).args(traces).output().expect("python3 on PATH");
    assert!(
        o.status.success(),
        "trace checker rejected the traces:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        stderr(&o)
    );
}

#[test]
fn every_preset_writes_traces_that_follow_the_contract() {
    let dir = tmpdir("presets");
    let mut files = Vec::new();
    for preset in gsg_core::Scenario::PRESETS {
        for (defender, uncertainty) in [("random", ["0", "0"]), ("random", ["0.25", "0.75"]), ("stay", ["1", "1"])] {
            let f = dir.join(format!("{preset}-{defender}-{}-{}.jsonl", uncertainty[0], uncertainty[1]));
            let extra = ["--defender", defender, "--beta", uncertainty[0], "--kappa", uncertainty[1]];
            simulate_trace(preset, 11, 12, &extra, &f);
            // Every line is a record of the schema.
            let text = std::fs::read_to_string(&f).unwrap();
            let lines: Vec<TraceLine> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
            assert!(matches!(lines.first(), Some(TraceLine::Episode(_))));
            assert!(matches!(lines.last(), Some(TraceLine::Summary(_))));
            files.push(f);
        }
    }
    check_with_python(&files);
}

#[test]
fn traces_are_deterministic_per_seed() {
    let dir = tmpdir("determinism");
    let (a, b, c) = (dir.join("a.jsonl"), dir.join("b.jsonl"), dir.join("c.jsonl"));
    simulate_trace("mr-10", 5, 8, &["--beta", "0.25", "--kappa", "0.25"], &a);
    simulate_trace("mr-10", 5, 8, &["--beta", "0.25", "--kappa", "0.25"], &b);
    simulate_trace("mr-10", 6, 8, &["--beta", "0.25", "--kappa", "0.25"], &c);
    let (ta, tb, tc) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap(), std::fs::read(&c).unwrap());
    assert_eq!(ta, tb, "same seed, same trace, byte for byte");
    assert_ne!(ta, tc, "another seed, another trace");
}

#[test]
fn simulate_json_summary_matches_the_trace() {
    let dir = tmpdir("summary");
    let f = dir.join("t.jsonl");
    let o = gsg(&["simulate", "--scenario", "ss-10", "--episodes", "4", "--seed", "2", "--json", "--trace"]
        .iter()
        .copied()
        .chain([f.to_str().unwrap()])
        .collect::<Vec<_>>());
    assert!(o.status.success(), "{}", stderr(&o));
    let out: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let text = std::fs::read_to_string(&f).unwrap();
    let summaries: Vec<f64> = text
        .lines()
        .filter_map(|l| match serde_json::from_str::<TraceLine>(l).unwrap() {
            TraceLine::Summary(s) => Some(s.defender_utility),
            _ => None,
        })
        .collect();
    let printed: Vec<f64> =
        out["episodes"].as_array().unwrap().iter().map(|e| e["defender_utility"].as_f64().unwrap()).collect();
    assert_eq!(summaries, printed);
    assert_eq!(printed.len(), 4);
}

fn expect_error(file_name: &str, toml: &str, must_contain: &[&str]) {
    expect_error_in(&tmpdir(&format!("bad-{file_name}")), file_name, toml, must_contain);
}

fn expect_error_in(dir: &Path, file_name: &str, toml: &str, must_contain: &[&str]) {
    let p = dir.join(file_name);
    std::fs::write(&p, toml).unwrap();
    let o = gsg(&["scenario", "validate", p.to_str().unwrap()]);
    assert!(!o.status.success(), "{file_name} was accepted");
    let e = stderr(&o);
    assert!(e.contains(file_name), "error does not name the file: {e}");
    for s in must_contain {
        assert!(e.contains(s), "error for {file_name} lacks {s:?}: {e}");
    }
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn bad_scenarios_are_clear_errors() {
    expect_error("malformed.toml", "[park\ngrid = 10\n", &["line 1"]);
    expect_error("unknown.toml", "[patrol]\nbetta = 0.5\n", &["betta"]);
    expect_error("beta.toml", "[patrol]\nbeta = 1.25\n", &["patrol.beta", "outside [0, 1]"]);
    expect_error("kappa.toml", "[patrol]\nkappa = -0.5\n", &["patrol.kappa"]);
    expect_error("crowded.toml", "[park]\ngrid = 5\n[agents]\ndrones = 20\nrangers = 10\n", &["agents", "25"]);
    expect_error("tiny.toml", "[park]\ngrid = 4\n", &["park.grid", "N >= 5"]);
    expect_error("type.toml", "[park]\ngrid = \"ten\"\n", &["grid"]);
    let dir = tmpdir("bad-density-files");
    std::fs::write(dir.join("shape.csv"), "1,2,3\n4,5,6\n").unwrap();
    expect_error_in(
        &dir,
        "shape.toml",
        "[park]\ngrid = 5\ndensity = \"file\"\ndensity_file = \"shape.csv\"\n",
        &["shape.csv", "2 rows"],
    );
    std::fs::write(dir.join("negative.csv"), "1 1 1 1 1\n1 1 1 1 1\n1 1 1 -3 1\n1 1 1 1 1\n1 1 1 1 1\n").unwrap();
    expect_error_in(
        &dir,
        "negative.toml",
        "[park]\ngrid = 5\ndensity = \"file\"\ndensity_file = \"negative.csv\"\n",
        &["negative.csv", "row 2, column 3", "-3"],
    );
}

#[test]
fn good_scenario_file_validates_and_shows() {
    let dir = tmpdir("good");
    std::fs::write(dir.join("park.csv"), "0 1 0 1 0\n1 2 1 2 1\n0 1 4 1 0\n1 2 1 2 1\n0 1 0 1 0\n").unwrap();
    let p = dir.join("good.toml");
    std::fs::write(&p, "name = \"tiny\"\n[park]\ngrid = 5\ndensity = \"file\"\ndensity_file = \"park.csv\"\n").unwrap();
    let o = gsg(&["scenario", "validate", p.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = gsg(&["scenario", "show", p.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("steps = 15"), "{text}");
    assert!(text.contains("# 0.00 0.25 0.00 0.25 0.00"), "{text}");
}

#[test]
fn bench_env_prints_json_last() {
    let o = gsg(&["bench", "env", "--scenario", "ss-10", "--seconds", "0.2", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let last = String::from_utf8_lossy(&o.stdout).lines().last().unwrap().to_string();
    let v: serde_json::Value = serde_json::from_str(&last).unwrap();
    assert_eq!(v["scenario"], "ss-10");
    // The rate is the steps it counts over the time it measured, and every step built the
    // 5 defenders' observations of 9 x 10 x 10 floats.
    let (steps, secs, rate) =
        (v["steps"].as_f64().unwrap(), v["seconds"].as_f64().unwrap(), v["env_steps_per_s"].as_f64().unwrap());
    assert!(steps >= 1.0 && secs >= 0.2, "{v}");
    assert!((rate - steps / secs).abs() <= 0.01 * rate, "{v}");
    assert!(v["episodes"].as_u64().unwrap() >= 1 && v["episodes"].as_f64().unwrap() <= steps / 1.0, "{v}");
    assert_eq!((v["observations_per_step"].as_u64(), v["observation_floats_per_step"].as_u64()), (Some(5), Some(4500)));
}

/// `gsg bench scale` on the smallest park: one graph per configuration and team mode (its own
/// network namespace, as `gsg launch` makes it), the table, JSON and plot written.
#[test]
fn bench_scale_runs_each_configuration_side_by_side() {
    let dir = tmpdir("bench-scale");
    let o = gsg(&[
        "bench",
        "scale",
        "--grids",
        "5",
        "--agents",
        "3",
        "--teams",
        "direct,relay",
        "--episodes",
        "2",
        "--json",
        "--out",
    ]
    .iter()
    .copied()
    .chain([dir.to_str().unwrap()])
    .collect::<Vec<_>>());
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().last().unwrap()).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "one row per team mode: {v:#}");
    for (r, (team, processes)) in rows.iter().zip([("direct", 6), ("relay", 7)]) {
        assert_eq!(
            (r["grid"].as_u64(), r["drones"].as_u64(), r["rangers"].as_u64(), r["attackers"].as_u64()),
            (Some(5), Some(1), Some(1), Some(1))
        );
        // World, allocator, clock, one process per agent (and the relay).
        assert_eq!((r["team"].as_str(), r["processes"].as_u64()), (Some(team), Some(processes)), "{r}");
        assert!(r["dds_steps_per_s"].is_f64() && r["in_process_steps_per_s"].is_f64(), "{r}");
        assert!(r["datagrams_sent_per_step"].is_f64(), "the graph's datagrams are counted: {r}");
    }
    let md = std::fs::read_to_string(dir.join("scale.md")).unwrap();
    for row in ["| 5 | 3 (1/1/1) | direct | 6 |", "| 5 | 3 (1/1/1) | relay | 7 |"] {
        assert_eq!(md.lines().filter(|l| l.starts_with(row)).count(), 1, "{md}");
    }
    assert!(dir.join("scale.png").is_file() && dir.join("scale.json").is_file());
    // `--replot` measures nothing: the same table and a plot again from scale.json alone.
    std::fs::remove_file(dir.join("scale.md")).unwrap();
    std::fs::remove_file(dir.join("scale.png")).unwrap();
    let r = gsg(&["bench", "scale", "--replot", "--out", dir.to_str().unwrap()]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert_eq!(std::fs::read_to_string(dir.join("scale.md")).unwrap(), md);
    assert!(dir.join("scale.png").is_file());
    std::fs::write(dir.join("scale.json"), "{\"rows\": 3}").unwrap();
    let r = gsg(&["bench", "scale", "--replot", "--out", dir.to_str().unwrap()]);
    assert!(!r.status.success() && stderr(&r).contains("no rows"), "{}", stderr(&r));
    let e = gsg(&["bench", "scale", "--agents", "2"]);
    assert!(!e.status.success() && stderr(&e).contains("2 agents"), "{}", stderr(&e));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn eval_sweep_writes_the_uncertainty_chart() {
    let out = std::env::temp_dir().join(format!("gsg-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_gsg"))
        .args(["eval", "sweep", "--grid", "10", "--settings", "SS", "--levels", "0,0.25", "--episodes", "3"])
        .args(["--seeds", "1,2", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}\n{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("10x10/uncertainty_sweep.md")).unwrap();
    // The shipped ss-10 patrol and allocation policies give learned and allocation columns at 0;
    // no 10x10 policy at 0.25.
    let row0 = md.lines().find(|l| l.starts_with("| SS | 0 |")).unwrap();
    assert!(!row0.contains("not trained"), "{md}");
    assert!(md.lines().any(|l| l.starts_with("| SS | 0.25 |") && l.contains("not trained")), "{md}");
    let csv = std::fs::read_to_string(out.join("10x10/uncertainty_sweep.csv")).unwrap();
    // Header, three patrol rows at 0, two at 0.25 (no learned patrol), and one allocation row per
    // shipped ss-10 allocation algorithm.
    assert_eq!(csv.lines().count(), 1 + 3 + 2 + 5, "{csv}");
    for name in ["random_allocation", "pg_allocation", "optgradfp_allocation", "lp_allocation", "copo_allocation"] {
        let line = csv.lines().find(|l| l.starts_with(&format!("SS,0,{name},"))).unwrap_or_else(|| panic!("{csv}"));
        let mean: f64 = line.split(',').nth(3).unwrap().parse().unwrap();
        assert!(mean < 0.0 && mean.is_finite(), "{line}");
    }
    assert!(std::fs::read(out.join("10x10/uncertainty_sweep.png")).unwrap().starts_with(b"\x89PNG"));
    std::fs::remove_dir_all(&out).ok();
}

/// `gsg launch --plan` (what launch_scripts/patrol.launch.py starts): every node of the scenario,
/// in start order, the service mapping given to world and allocator only, nothing started.
#[test]
fn the_launch_plan_lists_every_node_with_its_command() {
    let bag = tmpdir("plan").join("bag");
    let b = bag.display().to_string();
    let o = gsg(&["launch", "--plan", "--scenario", "ms-10", "--service-mapping", "cyclone", "--record", &b]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).expect("plan JSON");
    let nodes = plan["nodes"].as_array().unwrap();
    let names: Vec<&str> = nodes.iter().map(|n| n["name"].as_str().unwrap()).collect();
    let want = "recorder allocator clock drone_0 drone_1 drone_2 ranger_0 ranger_1 attacker_0 attacker_1 world";
    assert_eq!(names, want.split(' ').collect::<Vec<_>>());
    for n in nodes {
        let cmd: Vec<&str> = n["cmd"].as_array().unwrap().iter().map(|w| w.as_str().unwrap()).collect();
        let name = n["name"].as_str().unwrap();
        // No network in this graph (random patrol, uniform allocator): every node is light.
        assert_eq!(cmd[0], env!("CARGO_BIN_EXE_gsg-node"), "{name}: {cmd:?}");
        let kind = if name.contains('_') { "agent" } else { name };
        assert_eq!(cmd[1], kind, "{name}: {cmd:?}");
        let mapped = cmd.windows(2).any(|w| w == ["--service-mapping", "cyclone"]);
        assert_eq!(mapped, name == "world" || name == "allocator", "{name}: {cmd:?}");
        assert_eq!(n["respawn"].as_bool(), Some(name != "world" && name != "recorder"), "{name}");
    }
    assert!(!bag.exists(), "--plan created the bag folder");
    let only = gsg(&["launch", "--plan", "--scenario", "ms-10", "--only", "world,drone_1,clock"]);
    let plan: serde_json::Value = serde_json::from_slice(&only.stdout).expect("plan JSON");
    let names: Vec<&str> = plan["nodes"].as_array().unwrap().iter().map(|n| n["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["clock", "drone_1", "world"], "--only keeps the start order");
    let bad = gsg(&["launch", "--plan", "--scenario", "ms-10", "--only", "drone_9"]);
    assert!(!bad.status.success() && stderr(&bad).contains("--only drone_9: no such node"), "{}", stderr(&bad));
    let bad = gsg(&["launch", "--plan", "--scenario", "ms-10", "--without", "ranger_7"]);
    assert!(!bad.status.success() && stderr(&bad).contains("--without ranger_7: no such node"), "{}", stderr(&bad));
}

/// The nodes that run a network (defenders with a patrol policy, an allocator with a learned
/// allocation policy) start on the full `gsg` binary, every other (an LP allocator too) on the
/// light `gsg-node`; `--full-nodes` puts all on `gsg`. The light binary refuses a network with
/// the command that runs it.
#[test]
fn only_the_nodes_that_run_a_network_load_libtorch() {
    let bins = |extra: &[&str]| -> Vec<(String, String)> {
        let mut args = vec!["launch", "--plan", "--scenario", "ss-10", "--policy", "shipped"];
        args.extend_from_slice(if extra.contains(&"--alloc-policy") { &[] } else { &["--alloc-policy", "shipped"] });
        args.extend_from_slice(extra);
        let o = gsg(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let plan: serde_json::Value = serde_json::from_slice(&o.stdout).expect("plan JSON");
        plan["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| {
                let cmd = n["cmd"].as_array().unwrap();
                let bin = if cmd[0] == env!("CARGO_BIN_EXE_gsg") {
                    assert_eq!(cmd[1], "node");
                    "gsg"
                } else {
                    assert_eq!(cmd[0], env!("CARGO_BIN_EXE_gsg-node"));
                    "gsg-node"
                };
                (n["name"].as_str().unwrap().to_string(), bin.to_string())
            })
            .collect()
    };
    // Allocation policies, learned or LP, are served without libtorch: the allocator is light.
    let lp = Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/alloc/ss-10/lp/seed-0");
    for extra in [vec![], vec!["--alloc-policy", lp.to_str().unwrap()]] {
        for (name, bin) in bins(&extra) {
            let network = name.starts_with("drone") || name.starts_with("ranger");
            assert_eq!(bin, if network { "gsg" } else { "gsg-node" }, "{name}");
        }
    }
    assert!(bins(&["--full-nodes"]).iter().all(|(_, b)| b == "gsg"));
    // The light binary serves a learned policy's deployments (its allocator answers the world
    // in tests/ros2_graph.rs); a broken one is refused naming the file.
    let copo = Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/alloc/ss-10/copo/seed-0");
    let broken = tmpdir("broken-alloc");
    for f in std::fs::read_dir(&copo).unwrap().flatten() {
        std::fs::copy(f.path(), broken.join(f.file_name())).unwrap();
    }
    let actor = broken.join("defender_actor.safetensors");
    let mut bytes = std::fs::read(&actor).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&actor, bytes).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_gsg-node"))
        .args(["allocator", "--scenario", "ss-10", "--alloc-policy", broken.to_str().unwrap()])
        .output()
        .unwrap();
    let e = stderr(&o);
    assert!(
        !o.status.success()
            && e.contains("defender_actor.safetensors")
            && e.contains("hash")
            && !e.contains("panicked"),
        "{e}"
    );
    std::fs::remove_dir_all(&broken).ok();
    let o = Command::new(env!("CARGO_BIN_EXE_gsg-node"))
        .args(["agent", "--role", "drone", "--id", "0", "--scenario", "ss-10", "--policy", "policies/ss-10"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains("does not load libtorch") && e.contains("gsg node"), "{e}");
}

/// `--foxglove PORT` adds the bridge node (`gsg node foxglove --port PORT`) to the graph; outside
/// `--host-network` (and `--plan`) it is refused, naming why, before anything starts.
#[test]
fn the_foxglove_bridge_joins_the_graph_only_on_the_host_network() {
    let o = gsg(&["launch", "--plan", "--scenario", "ss-10", "--foxglove", "9123"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).expect("plan JSON");
    let fox = plan["nodes"].as_array().unwrap().iter().find(|n| n["name"] == "foxglove").expect("a foxglove node");
    let cmd: Vec<&str> = fox["cmd"].as_array().unwrap().iter().map(|w| w.as_str().unwrap()).collect();
    assert_eq!(cmd[0], env!("CARGO_BIN_EXE_gsg-node"));
    assert_eq!(&cmd[1..], ["foxglove", "--scenario", "ss-10", "--port", "9123"]);
    let bad = gsg(&["launch", "--scenario", "ss-10", "--episodes", "1", "--foxglove", "9123"]);
    assert!(!bad.status.success() && stderr(&bad).contains("--foxglove needs --host-network"), "{}", stderr(&bad));
}

/// `--policy shipped` / `--alloc-policy shipped` (what patrol.sh and patrol.launch.py pass): the
/// scenario's shipped folders, the uncertainty level included, by the one rule of
/// gsg_learn::shipped; without shipped policies a clear error (patrol) or uniform (allocation).
#[test]
fn the_shipped_policies_are_resolved_by_one_rule() {
    let arg_after = |plan: &serde_json::Value, node: &str, opt: &str| -> Option<String> {
        let n = plan["nodes"].as_array().unwrap().iter().find(|n| n["name"] == node)?;
        let cmd: Vec<&str> = n["cmd"].as_array().unwrap().iter().map(|w| w.as_str().unwrap()).collect();
        cmd.windows(2).find(|w| w[0] == opt).map(|w| w[1].to_string())
    };
    let plan = |extra: &[&str]| {
        let mut args = vec!["launch", "--plan", "--policy", "shipped", "--alloc-policy", "shipped"];
        args.extend_from_slice(extra);
        let o = gsg(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).expect("plan JSON")
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let p = plan(&["--scenario", "ss-10"]);
    assert_eq!(arg_after(&p, "drone_0", "--policy").map(PathBuf::from), Some(root.join("policies/ss-10")));
    assert_eq!(
        arg_after(&p, "allocator", "--alloc-policy").map(PathBuf::from),
        Some(root.join("policies/alloc/ss-10/copo/seed-0"))
    );
    let p = plan(&["--scenario", "ss-15", "--beta", "0.25", "--kappa", "0.25"]);
    assert_eq!(arg_after(&p, "ranger_1", "--policy").map(PathBuf::from), Some(root.join("policies/ss-15-b0.25-k0.25")));
    // Outside the repository: no policies/ at all.
    let away = tmpdir("shipped-away");
    let o = Command::new(env!("CARGO_BIN_EXE_gsg"))
        .args(["launch", "--plan", "--scenario", "ss-10", "--policy", "shipped"])
        .current_dir(&away)
        .output()
        .unwrap();
    assert!(!o.status.success(), "no policy should be found in {}", away.display());
    let e = stderr(&o);
    assert!(e.contains("--policy shipped") && e.contains("gsg train patrol --scenario ss-10"), "{e}");
    let o = Command::new(env!("CARGO_BIN_EXE_gsg"))
        .args(["launch", "--plan", "--scenario", "ss-10", "--alloc-policy", "shipped"])
        .current_dir(&away)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("uniform deployments"), "{}", stderr(&o));
}

/// The rows of one column of `gsg analyze`'s behaviour.csv, the column name left out.
fn behaviour_rows(dir: &Path, column: &str) -> Vec<String> {
    std::fs::read_to_string(dir.join("behaviour.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .filter(|l| l.starts_with(&format!("\"{column}")))
        .map(|l| l.split_once(',').unwrap().1.to_string())
        .collect()
}

/// `gsg analyze`: the behaviour of random patrol measured in-process equals the same measure
/// read back from `gsg simulate`'s trace of the same episodes (the report is a function of
/// the trace), and the report has its sections and pictures.
#[test]
fn analyze_reads_the_same_behaviour_from_a_trace_as_in_process() {
    let d = tmpdir("analyze");
    let trace = d.join("random.jsonl");
    simulate_trace("ss-10", 4, 12, &["--defender", "random"], &trace);
    let (live, from_trace) = (d.join("live"), d.join("trace"));
    let o =
        gsg(&["analyze", "--scenario", "ss-10", "--episodes", "12", "--seeds", "4", "--out", live.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = gsg(&["analyze", "--trace", trace.to_str().unwrap(), "--out", from_trace.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (a, b) = (behaviour_rows(&live, "random patrol"), behaviour_rows(&from_trace, trace.to_str().unwrap()));
    assert!(a.len() > 20, "{a:?}");
    assert_eq!(a, b, "random patrol in-process vs its trace");
    let md = std::fs::read_to_string(live.join("behaviour.md")).unwrap();
    for section in ["## Strategic signalling", "## Outcomes", "## Group structure", "sweep heuristic", "learned ("] {
        assert!(md.contains(section), "{section}: {md}");
    }
    for png in ["group_distance.png", "comm_by_distance.png"] {
        assert!(std::fs::metadata(live.join(png)).unwrap().len() > 1000, "{png}");
    }
    // Snapshots: every picture the report links exists; random patrol signals without detections
    // at some point in 12 episodes (its comm is uniform), so that one is always there.
    assert!(md.contains("## Snapshots"), "{md}");
    let linked: Vec<&str> = md.split("](snapshots/").skip(1).map(|r| r.split(')').next().unwrap()).collect();
    assert!(linked.contains(&"random-deceptive-signal.png"), "{linked:?}");
    for png in &linked {
        assert!(std::fs::metadata(live.join("snapshots").join(png)).unwrap().len() > 1000, "{png}");
    }
    let pictures = std::fs::read_dir(live.join("snapshots")).unwrap().count();
    assert_eq!(pictures, linked.len(), "one picture per linked moment");
    // A file that is not a trace: a clear error naming it and the line.
    let bad = d.join("bad.jsonl");
    std::fs::write(&bad, "{\"type\": \"nonsense\"}\n").unwrap();
    let o = gsg(&["analyze", "--trace", bad.to_str().unwrap(), "--out", d.join("x").to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("bad.jsonl: line 1"), "{}", stderr(&o));
}

/// A reader that stops early (`| head -n 1`) ends the command quietly, as with Unix tools: no
/// panic from a closed stdout.
#[test]
fn a_closed_pipe_ends_a_command_without_a_panic() {
    let o = Command::new("sh")
        .args(["-c", &format!("'{}' simulate --scenario ss-10 --episodes 3000 --seed 1 | head -n 1", common::GSG)])
        .output()
        .expect("sh");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 1);
    assert!(!err.contains("panicked"), "{err}");
    // The launcher keeps SIGPIPE ignored (its nodes' sockets); its plan output still ends quietly.
    let o = Command::new("sh")
        .args(["-c", &format!("'{}' launch --plan --scenario mr-15 | true", common::GSG)])
        .output()
        .expect("sh");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
}

/// `gsg analyze --alloc-policy`: episodes start where the allocation policy deploys, the same
/// episodes `gsg simulate --alloc-policy` plays (its trace analysed gives the same figures).
#[test]
fn analyze_plays_the_allocation_policy_simulate_plays() {
    let d = tmpdir("analyze-alloc");
    let policy = Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/alloc/ss-10/lp/seed-0");
    let p = policy.to_str().unwrap();
    let trace = d.join("random.jsonl");
    simulate_trace("ss-10", 5, 10, &["--defender", "random", "--alloc-policy", p], &trace);
    let (live, from_trace, uniform) = (d.join("live"), d.join("trace"), d.join("uniform"));
    let analyze = |out: &Path, extra: &[&str]| {
        let mut args = vec!["analyze", "--scenario", "ss-10", "--episodes", "10", "--seeds", "5"];
        args.extend_from_slice(extra);
        args.extend(["--out", out.to_str().unwrap()]);
        let o = gsg(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    analyze(&live, &["--alloc-policy", p]);
    analyze(&uniform, &[]);
    let o = gsg(&["analyze", "--trace", trace.to_str().unwrap(), "--out", from_trace.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = behaviour_rows(&live, "random patrol");
    assert!(a.len() > 20, "{a:?}");
    assert_eq!(a, behaviour_rows(&from_trace, trace.to_str().unwrap()), "analyze vs simulate's trace");
    assert_ne!(a, behaviour_rows(&uniform, "random patrol"), "the allocation policy changed nothing");
    let md = std::fs::read_to_string(live.join("behaviour.md")).unwrap();
    assert!(md.contains("from the allocation policy"), "{md}");
}

#[test]
fn a_keystore_is_made_for_a_scenario_and_launch_secure_checks_it_first() {
    let d = tmpdir("keystore");
    let ks = d.join("ks");
    let k = ks.display().to_string();
    let o = gsg(&["security", "keystore", &k, "--scenario", "no-such-scenario"]);
    assert!(!o.status.success() && stderr(&o).contains("no-such-scenario"), "{}", stderr(&o));
    let o = gsg(&["security", "keystore", &k, "--days", "0"]);
    assert!(!o.status.success() && stderr(&o).contains("--days"), "{}", stderr(&o));
    // Without a keystore: the first missing file, named, before anything starts.
    let o = gsg(&["launch", "--scenario", "ss-10", "--plan", "--secure", &k]);
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains("identity_ca.cert.pem") && e.contains("gsg security keystore"), "{e}");
    let o = gsg(&["security", "keystore", &k, "--scenario", "ss-10"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(out.contains("created CA") && out.contains("12 enclaves"), "{out}");
    // The plan carries each node's enclave; a second run keeps the CAs.
    let o = gsg(&["launch", "--scenario", "ss-10", "--plan", "--secure", &k]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for n in plan["nodes"].as_array().unwrap() {
        assert_eq!(n["env"]["ROS_SECURITY_ENCLAVE_OVERRIDE"], format!("/gsg/{}", n["name"].as_str().unwrap()));
        assert_eq!(n["env"]["ROS_SECURITY_KEYSTORE"], k);
    }
    let again = gsg(&["security", "keystore", &k, "--scenario", "ss-10"]);
    assert!(String::from_utf8_lossy(&again.stdout).contains("CAs kept"));
}

#[test]
fn kept_checkpoints_are_policy_folders_at_each_interval() {
    let d = tmpdir("keep-checkpoints");
    let out = d.join("run");
    let o = gsg(&[
        "train",
        "patrol",
        "--scenario",
        "ss-10",
        "--steps",
        "800",
        "--parallel",
        "4",
        "--eval-episodes",
        "0",
        "--checkpoint-every",
        "400",
        "--keep-checkpoints",
        "--quiet",
        "--out",
        &out.display().to_string(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for steps in ["400", "800"] {
        let m: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("checkpoints").join(steps).join("manifest.json")).unwrap())
                .unwrap();
        assert_eq!(m["training"]["env_steps"].to_string(), steps);
        // Each is a policy folder: gsg eval patrol loads it.
        let p = out.join("checkpoints").join(steps).display().to_string();
        let e = gsg(&["eval", "patrol", "--scenario", "ss-10", "--policy", &p, "--episodes", "2", "--seeds", "1"]);
        assert!(e.status.success(), "{}", stderr(&e));
    }
    // The run's log cut at a checkpoint draws again; a log without rows is an error naming it.
    let log = out.join("train_log.csv");
    let text = std::fs::read_to_string(&log).unwrap();
    let cut = d.join("cut.csv");
    std::fs::write(&cut, text.lines().take(5).collect::<Vec<_>>().join("\n")).unwrap();
    let png = d.join("curve.png");
    let (c, p) = (cut.display().to_string(), png.display().to_string());
    let o = gsg(&["train", "curve", &c, "--out", &p, "--name", "ss-10"]);
    assert!(o.status.success() && std::fs::metadata(&png).unwrap().len() > 1000, "{}", stderr(&o));
    std::fs::write(&cut, text.lines().next().unwrap()).unwrap();
    let o = gsg(&["train", "curve", &c, "--out", &p, "--name", "ss-10"]);
    assert!(!o.status.success() && stderr(&o).contains("no episode rows"), "{}", stderr(&o));

    // scripts/ship_checkpoint.sh makes a policy folder of a checkpoint: its weights, the log cut
    // there, a curve and the manifest's evaluation; a missing checkpoint is named.
    let ship = |steps: &str| {
        std::process::Command::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/ship_checkpoint.sh"))
            .args([&out.display().to_string(), steps, "picked", "ss-10"])
            .env("GSG", env!("CARGO_BIN_EXE_gsg"))
            .env("GSG_POLICIES", d.join("policies"))
            .output()
            .unwrap()
    };
    let o = ship("400");
    assert!(o.status.success(), "{}", stderr(&o));
    let shipped = d.join("policies").join("picked");
    let same = |f: &str| {
        std::fs::read(shipped.join(f)).unwrap() == std::fs::read(out.join("checkpoints/400").join(f)).unwrap()
    };
    assert!(same("drone.safetensors") && same("ranger.safetensors"));
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(shipped.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["training"]["env_steps"], 400);
    assert_eq!(m["evaluation"]["episodes_per_seed"], 50, "{}", m["evaluation"]);
    let log = std::fs::read_to_string(shipped.join("train_log.csv")).unwrap();
    let rows: Vec<u64> = log.lines().skip(1).map(|l| l.split(',').nth(1).unwrap().parse().unwrap()).collect();
    assert!(!rows.is_empty() && rows.iter().all(|&s| s <= 400), "{rows:?}");
    assert!(text.lines().count() > rows.len() + 1, "the log was cut");
    assert!(shipped.join("learning_curve.png").exists() && shipped.join("run.json").exists());
    let o = ship("999");
    assert!(!o.status.success() && stderr(&o).contains("checkpoints/999/manifest.json"), "{}", stderr(&o));
}
