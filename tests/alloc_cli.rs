//! `gsg train alloc` for every algorithm and `gsg eval table` end to end on a tiny budget (the
//! CI smoke runs of the allocation trainers), with the shipped ss-10 patrol policy.

use std::path::PathBuf;
use std::process::{Command, Output};

fn gsg(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gsg"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("run gsg")
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn every_allocation_trainer_and_the_table() {
    let root = std::env::temp_dir().join(format!("gsg-alloc-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let policies: PathBuf = root.join("alloc");
    for algo in ["copo", "pg", "optgradfp", "random", "lp"] {
        let out = policies.join("ss-10").join(algo);
        let o = gsg(&[
            "train",
            "alloc",
            "--algo",
            algo,
            "--scenario",
            "ss-10",
            "--iterations",
            "3",
            "--embed-samples",
            "1500",
            "--eval-episodes",
            "4",
            "--eval-seeds",
            "1",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        let text = ok(&o);
        assert!(text.contains("defender utility"), "{algo}: {text}");
        let manifest = if algo == "lp" { "lp_policy.json" } else { "alloc_manifest.json" };
        let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join(manifest)).unwrap()).unwrap();
        assert!(m["evaluation"]["utility"]["mean"].as_f64().unwrap().is_finite(), "{algo}");
        assert!(out.join("learning_curve.png").exists(), "{algo}");
    }
    let results = root.join("results");
    let o = gsg(&[
        "eval",
        "table",
        "--grid",
        "10",
        "--settings",
        "SS",
        "--algos",
        "random,pg,optgradfp,lp,copo",
        "--episodes",
        "4",
        "--seeds",
        "2",
        "--exploit-episodes",
        "1",
        "--heatmap-episodes",
        "4",
        "--policies",
        policies.to_str().unwrap(),
        "--out",
        results.to_str().unwrap(),
    ]);
    let md = ok(&o);
    for algo in ["random", "pg", "optgradfp", "lp", "copo"] {
        assert!(md.contains(&format!("| SS | {algo} |")), "{algo} missing:\n{md}");
    }
    let csv = std::fs::read_to_string(results.join("10x10/table.csv")).unwrap();
    assert_eq!(csv.lines().count(), 6, "{csv}");
    // Random's ratio to itself is exactly 1.
    assert!(csv.lines().any(|l| l.starts_with("SS,random,") && l.contains(",1.000,")), "{csv}");
    assert!(results.join("10x10/heatmap_ss-10.png").exists());
}

#[test]
fn a_missing_patrol_policy_is_a_clear_error() {
    let o = gsg(&[
        "train",
        "alloc",
        "--algo",
        "copo",
        "--scenario",
        "ss-10",
        "--patrol-policy",
        "/nonexistent/policy",
        "--out",
        "/tmp/never",
    ]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("/nonexistent/policy") && e.contains("--random-patrol"), "{e}");
}

/// `gsg eval table` measures each algorithm from a restart of the simulator (fresh worlds, a
/// burn-in on that algorithm's own deployments): a row does not depend on which algorithms were
/// evaluated before it (it did, before the restart: ss-15 coPO -21.76 alone vs -22.23 after four
/// others).
#[test]
fn a_table_row_does_not_depend_on_the_rows_before_it() {
    let root = std::env::temp_dir().join(format!("gsg-alloc-order-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let row = |algos: &str, out: &str| {
        let results = root.join(out);
        let args = ["eval", "table", "--grid", "10", "--settings", "MR", "--algos", algos, "--episodes", "8"];
        let rest = ["--seeds", "2", "--exploit-episodes", "0", "--heatmap-episodes", "2", "--burn-in", "48"];
        let mut all: Vec<&str> = args.iter().chain(rest.iter()).copied().collect();
        all.extend(["--out", results.to_str().unwrap()]);
        ok(&gsg(&all));
        let csv = std::fs::read_to_string(results.join("10x10/table.csv")).unwrap();
        csv.lines()
            .find(|l| l.starts_with("MR,copo,"))
            .map(|l| l.split(',').take(4).collect::<Vec<_>>().join(","))
            .unwrap()
    };
    let alone = row("copo", "alone");
    let after = row("random,pg,copo", "after");
    assert_eq!(alone, after, "the coPO row changed with the rows evaluated before it");
}
