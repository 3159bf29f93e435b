//! The allocation stage from the command line, on tiny budgets: every trainer (the CI smoke runs),
//! `gsg eval table` with its worst-case columns and cross-play, `gsg eval exploit`, a whole run
//! as a function of its seed, planned deployments, and LP policies served like learned ones.

mod common;

use std::path::{Path, PathBuf};

use common::{ok, run, run_words, tmpdir};

/// A tiny `gsg train alloc` into `out`.
fn train(algo: &str, scenario: &str, out: &Path, extra: &[&str]) -> String {
    let out_s = out.display().to_string();
    let mut args = vec![
        "train",
        "alloc",
        "--algo",
        algo,
        "--scenario",
        scenario,
        "--iterations",
        "3",
        "--lp-rounds",
        "1",
        "--embed-samples",
        "1500",
        "--eval-episodes",
        "4",
        "--eval-seeds",
        "1",
        "--quiet",
        "--out",
        &out_s,
    ];
    args.extend_from_slice(extra);
    ok(&run(&args), &format!("gsg train alloc --algo {algo}"))
}

/// Small settings of the best-response search, for smoke runs.
/// `gsg eval table` on 10x10 with these settings, algorithms, episodes and evaluation seeds.
fn table_args<'a>(settings: &'a str, algos: &'a str, episodes: &'a str, seeds: &'a str) -> Vec<&'a str> {
    vec![
        "eval",
        "table",
        "--grid",
        "10",
        "--settings",
        settings,
        "--algos",
        algos,
        "--episodes",
        episodes,
        "--seeds",
        seeds,
    ]
}

const TINY_BR: [&str; 8] =
    ["--exploit-episodes", "1", "--exploit-finalists", "2", "--exploit-remeasure", "2", "--exploit-final", "3"];

#[test]
fn every_allocation_trainer_and_the_table() {
    let root = tmpdir("alloc-cli");
    let policies: PathBuf = root.join("alloc");
    for algo in ["copo", "pg", "optgradfp", "random", "lp"] {
        let out = policies.join("ss-10").join(algo);
        let text = train(algo, "ss-10", &out, &[]);
        assert!(text.contains("defender utility"), "{algo}: {text}");
        let manifest = if algo == "lp" { "lp_policy.json" } else { "alloc_manifest.json" };
        let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join(manifest)).unwrap()).unwrap();
        assert!(m["evaluation"]["utility"]["mean"].as_f64().unwrap().is_finite(), "{algo}");
        assert!(out.join("learning_curve.png").exists() && out.join("timing.json").exists(), "{algo}");
        if algo != "lp" {
            // coPO's correction ratios are logged for every on-policy algorithm.
            let log = std::fs::read_to_string(out.join("alloc_log.csv")).unwrap();
            assert!(log.lines().next().unwrap().contains("ratio_defender,ratio_attacker"), "{log}");
            assert_eq!(log.lines().count(), 4, "{log}");
        }
    }
    let results = root.join("results");
    let p = policies.display().to_string();
    let r = results.display().to_string();
    let mut args = table_args("SS", "random,pg,optgradfp,lp,copo", "2", "2");
    args.extend(["--heatmap-episodes", "4", "--burn-in", "16", "--policies", &p, "--out", &r]);
    args.extend_from_slice(&TINY_BR);
    let md = ok(&run(&args), "gsg eval table");
    assert!(md.contains("every start cell screened on 1 fresh episodes"), "{md}");
    for algo in ["random", "pg", "optgradfp", "lp", "copo"] {
        assert!(md.contains(&format!("| SS | {algo} | 1 |")), "{algo} missing:\n{md}");
    }
    let csv = std::fs::read_to_string(results.join("10x10/table.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert!(header.iter().any(|h| h.contains("worst")), "{csv}");
    assert_eq!(csv.lines().count(), 6, "{csv}");
    // Random's ratios to itself are exactly 1; every worst case is at most the co-trained figure's
    // cross-play entry (its own attacker is one of the columns).
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let worst: f64 = f[col("worst_case_mean")].parse().unwrap();
        let xmin: f64 = f[col("crossplay_min_mean")].parse().unwrap();
        let co: f64 = f[col("cotrained_mean")].parse().unwrap();
        assert!(worst <= xmin + 1e-9 && xmin <= co + 1e-9, "{line}");
        if f[1] == "random" {
            assert_eq!(f[col("ratio_to_random")], "1.000", "{line}");
            assert_eq!(f[col("worst_ratio_to_random")], "1.000", "{line}");
        }
    }
    let x = std::fs::read_to_string(results.join("10x10/crossplay.csv")).unwrap();
    assert_eq!(x.lines().filter(|l| l.starts_with("SS,")).count(), 25 + 5, "{x}");
    assert!(results.join("10x10/crossplay.png").exists() && results.join("10x10/crossplay.md").exists());
    assert!(results.join("10x10/heatmap_ss-10.png").exists());
    let ex: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(results.join("10x10/exploit.json")).unwrap()).unwrap();
    assert_eq!(ex.as_object().unwrap().len(), 5);
}

#[test]
fn a_missing_patrol_policy_is_a_clear_error() {
    let o =
        run_words("train alloc --algo copo --scenario ss-10 --patrol-policy /nonexistent/policy --out /tmp/never", &[]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("/nonexistent/policy") && e.contains("--random-patrol"), "{e}");
}

/// Every file of a run but `timing.json` is a function of the seeds: two runs give the same
/// bytes; a shared embedding folder (`gsg train embed`) gives the embedding in-place training
/// with the same embedding seed gives; another seed gives other actors.
#[test]
fn a_training_run_is_a_function_of_its_seed() {
    let root = tmpdir("alloc-repro");
    let files = |d: &Path| {
        let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(d)
            .unwrap()
            .flatten()
            .map(|e| (e.file_name().to_string_lossy().to_string(), std::fs::read(e.path()).unwrap()))
            .filter(|(n, _)| n != "timing.json")
            .collect();
        v.sort();
        v
    };
    for algo in ["copo", "lp"] {
        let (a, b) = (root.join(format!("{algo}-a")), root.join(format!("{algo}-b")));
        train(algo, "ss-10", &a, &["--random-patrol", "--seed", "1"]);
        train(algo, "ss-10", &b, &["--random-patrol", "--seed", "1"]);
        let (fa, fb) = (files(&a), files(&b));
        assert!(fa.len() >= 3, "{algo}: {:?}", fa.iter().map(|f| &f.0).collect::<Vec<_>>());
        for ((na, ba), (nb, bb)) in fa.iter().zip(&fb) {
            assert_eq!(na, nb);
            assert!(ba == bb, "{algo}: {na} differs between two runs of seed 1");
        }
    }
    let emb = root.join("embedding");
    let e = emb.display().to_string();
    ok(&run(&["train", "embed", "--scenario", "ss-10", "--embed-samples", "1500", "--out", &e]), "gsg train embed");
    let shared = root.join("shared");
    train("pg", "ss-10", &shared, &["--random-patrol", "--seed", "1", "--embedding", &e]);
    let in_place = std::fs::read(root.join("copo-a/defender_embedding.safetensors")).unwrap();
    assert_eq!(std::fs::read(shared.join("defender_embedding.safetensors")).unwrap(), in_place);
    let id = |d: &Path| {
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("alloc_manifest.json")).unwrap()).unwrap();
        m["embedding"]["id"].as_str().unwrap().to_string()
    };
    assert_eq!(id(&shared), id(&root.join("copo-a")), "one embedding, shared by coPO and PG");
    let other = root.join("copo-seed2");
    train("copo", "ss-10", &other, &["--random-patrol", "--seed", "2"]);
    assert_ne!(
        std::fs::read(other.join("defender_actor.safetensors")).unwrap(),
        std::fs::read(root.join("copo-a/defender_actor.safetensors")).unwrap()
    );
}

/// `gsg eval table` measures each algorithm from a restart of the simulator (fresh worlds, a
/// burn-in on that algorithm's own deployments): a row does not depend on which algorithms were
/// evaluated before it (it did, before the restart: ss-15 coPO -21.76 alone vs -22.23 after four
/// others).
#[test]
fn a_table_row_does_not_depend_on_the_rows_before_it() {
    let root = tmpdir("alloc-order");
    let row = |algos: &str, out: &str| {
        let results = root.join(out);
        let args = ["eval", "table", "--grid", "10", "--settings", "MR", "--algos", algos, "--episodes", "8"];
        let rest =
            ["--seeds", "2", "--exploit-episodes", "0", "--no-crossplay", "--heatmap-episodes", "2", "--burn-in", "48"];
        let mut all: Vec<&str> = args.iter().chain(rest.iter()).copied().collect();
        all.extend(["--out", results.to_str().unwrap()]);
        ok(&run(&all), "gsg eval table");
        let md = std::fs::read_to_string(results.join("10x10/table.md")).unwrap();
        assert!(md.contains("no best-response search"), "the header must say no best response was searched:\n{md}");
        let csv = std::fs::read_to_string(results.join("10x10/table.csv")).unwrap();
        // Up to the co-trained utility's sd (the ratio to Random needs the Random row).
        csv.lines()
            .find(|l| l.starts_with("MR,copo,"))
            .map(|l| l.split(',').take(12).collect::<Vec<_>>().join(","))
            .unwrap()
    };
    let alone = row("copo", "alone");
    let after = row("random,pg,copo", "after");
    assert_eq!(alone, after, "the coPO row changed with the rows evaluated before it");
}

/// A planned deployment: played by `gsg simulate` exactly as written (the trace's allocation),
/// the other side from a policy (LP here, served like a learned one) or uniform; its worst case
/// from `gsg eval exploit`; bad files are clear errors naming the file.
#[test]
fn planned_deployments_and_lp_policies_are_played_and_judged() {
    let root = tmpdir("alloc-plan");
    let plan = root.join("plan.toml");
    std::fs::write(
        &plan,
        "[defender]\ndrone_0 = [0, 0]\ndrone_1 = [4, 5]\ndrone_2 = [9, 9]\nranger_0 = [2, 7]\nranger_1 = [7, 2]\n",
    )
    .unwrap();
    let lp = root.join("lp");
    train("lp", "ss-10", &lp, &["--random-patrol"]);
    let trace = root.join("trace.jsonl");
    let (pl, l, t) = (plan.display().to_string(), lp.display().to_string(), trace.display().to_string());
    let sim = |extra: &[&str]| {
        let mut a = vec!["simulate", "--scenario", "ss-10", "--episodes", "4", "--seed", "3", "--trace", &t, "--json"];
        a.extend_from_slice(extra);
        ok(&run(&a), "gsg simulate");
        std::fs::read_to_string(&trace).unwrap()
    };
    let allocations = |text: &str| -> Vec<serde_json::Value> {
        text.lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
            .filter_map(|v| v.get("allocation").cloned())
            .collect()
    };
    let fixed = allocations(&sim(&["--deployment", &pl, "--alloc-policy", &l]));
    assert_eq!(fixed.len(), 4);
    for a in &fixed {
        assert_eq!(a["drone_1"], serde_json::json!([4, 5]), "{a}");
        assert_eq!(a["ranger_1"], serde_json::json!([7, 2]), "{a}");
    }
    // The attacker side came from the LP policy: the cells its mixed strategy supports.
    let p: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(lp.join("lp_policy.json")).unwrap()).unwrap();
    let support: Vec<serde_json::Value> = p["oracle"]["attackers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| serde_json::json!([a[0]["row"], a[0]["col"]]))
        .collect();
    for a in &fixed {
        assert!(support.contains(&a["attacker_0"]), "{a} not in {support:?}");
    }
    let lp_only = allocations(&sim(&["--alloc-policy", &l]));
    assert_ne!(lp_only, fixed);
    // Its worst case, with the attacker's best cells.
    let out = ok(
        &run(&[
            "eval",
            "exploit",
            "--scenario",
            "ss-10",
            "--deployment",
            &pl,
            "--random-patrol",
            "--burn-in",
            "16",
            "--exploit-episodes",
            "2",
            "--exploit-finalists",
            "3",
            "--exploit-remeasure",
            "4",
            "--exploit-final",
            "6",
        ]),
        "gsg eval exploit",
    );
    assert!(out.contains("worst case:") && out.contains("the attacker's best cells"), "{out}");
    assert_eq!(out.lines().filter(|l| l.starts_with("  [")).count(), 3, "{out}");
    // Bad input: named, nothing played.
    for (text, want) in [
        ("[defender]\ndrone_0 = [0, 0]\n", "lacks drone_1"),
        (
            "[defender]\ndrone_0 = [0, 0]\ndrone_1 = [0, 0]\ndrone_2 = [1, 1]\nranger_0 = [2, 2]\nranger_1 = [3, 3]\n",
            "share cell [0, 0]",
        ),
        ("[attacker]\nattacker_0 = [10, 0]\n", "outside the 10x10 park"),
    ] {
        std::fs::write(&plan, text).unwrap();
        let o = run(&["simulate", "--scenario", "ss-10", "--episodes", "1", "--deployment", &pl]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && e.contains("plan.toml") && e.contains(want), "{text}: {e}");
    }
    let o = run(&["eval", "exploit", "--scenario", "ss-10", "--random-patrol"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("no defender"));
    // A policy of another grid, and a tampered LP file, are refused naming the file.
    let o = run(&["simulate", "--scenario", "ss-15", "--episodes", "1", "--alloc-policy", &l]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("lp_policy.json") && e.contains("trained on ss-10"), "{e}");
    // The light binary's allocator reads LP files with the same checks.
    let light = |scenario: &str| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_gsg-node"))
            .args(["allocator", "--scenario", scenario, "--alloc-policy", &l])
            .output()
            .unwrap();
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let e = light("ss-15");
    assert!(e.contains("lp_policy.json") && e.contains("trained on ss-10"), "{e}");
    let text = std::fs::read_to_string(lp.join("lp_policy.json")).unwrap();
    // Probabilities that do not sum to 1.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let row = v["oracle"]["solution"]["row"].as_array_mut().unwrap();
    row[0] = serde_json::json!(row[0].as_f64().unwrap() + 0.5);
    std::fs::write(lp.join("lp_policy.json"), v.to_string()).unwrap();
    let o = run(&["simulate", "--scenario", "ss-10", "--episodes", "1", "--alloc-policy", &l]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("lp_policy.json") && e.contains("not a probability distribution"), "{e}");
    assert!(light("ss-10").contains("not a probability distribution"));
    std::fs::write(lp.join("lp_policy.json"), &text[..text.len() / 2]).unwrap();
    let o = run(&["simulate", "--scenario", "ss-10", "--episodes", "1", "--alloc-policy", &l]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("lp_policy.json") && e.contains("not a valid LP policy"), "{e}");
    assert!(light("ss-10").contains("not a valid LP policy"));
}

/// `--jobs` evaluates settings on several threads (2: one per setting; 4: two per setting,
/// sharing its measurements), `--cache` keeps every measurement for the next run: every file is
/// the same as one uncached thread's, and a second cached run measures nothing new.
#[test]
fn a_table_does_not_depend_on_its_jobs_or_its_cache() {
    let root = tmpdir("alloc-jobs");
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let (p, pp) = (repo.join("policies/alloc").display().to_string(), repo.join("policies").display().to_string());
    let cache = root.join("cache");
    let c = cache.display().to_string();
    let files = |tag: &str, extra: &[&str]| {
        let results = root.join(tag);
        let r = results.display().to_string();
        let mut args = table_args("SS,MS", "random,copo", "2", "1");
        let rest = ["--heatmap-episodes", "2", "--burn-in", "4", "--policies", &p, "--patrol-policies", &pp];
        args.extend(rest.iter().copied().chain(["--out", &r]).chain(extra.iter().copied()));
        args.extend_from_slice(&TINY_BR);
        ok(&run(&args), "gsg eval table");
        ["table.md", "table.csv", "crossplay.csv", "exploit.json", "crossplay.png", "heatmap_ms-10.png"]
            .map(|f| std::fs::read(results.join("10x10").join(f)).unwrap())
    };
    let one = files("one", &["--jobs", "1"]);
    assert!(String::from_utf8_lossy(&one[0]).contains("| MS | copo |"));
    assert!(one == files("two", &["--jobs", "2"]), "--jobs 2 wrote different files from --jobs 1");
    assert!(one == files("cached", &["--jobs", "4", "--cache", &c]), "a cached run on 4 threads wrote different files");
    // Per setting: 6 co-trained figures (2 algorithms x 3 training seeds), 4 best responses (one
    // to Random's uniform defender, 3 to coPO's), 6 cross-play pairs (2 per training seed).
    let entries = || std::fs::read_dir(&cache).unwrap().count();
    assert_eq!(entries(), 2 * (6 + 4 + 6));
    assert!(one == files("again", &["--cache", &c]), "a run from the cache wrote different files");
    assert_eq!(entries(), 32, "the second run measured again");
    // --prune-cache removes a setting's entries this run did not ask for, and only that setting's.
    let (stale, foreign) =
        (cache.join(format!("ss-10-{}.json", "0".repeat(32))), cache.join(format!("sr-10-{}.json", "0".repeat(32))));
    std::fs::write(&stale, "{}").unwrap();
    std::fs::write(&foreign, "{}").unwrap();
    assert!(one == files("pruned", &["--cache", &c, "--prune-cache"]), "a pruning run wrote different files");
    assert!(!stale.exists() && foreign.exists(), "pruned the wrong entries");
    assert_eq!(entries(), 33, "pruning removed a used entry or measured again");
}

/// `gsg eval geometry` on the shipped 10x10 policies: a row per algorithm and the uniform
/// control, whose attacker starts at the median density percentile (uniform starts), maps and
/// a verdict on the paper's claim for each learned algorithm.
#[test]
fn allocation_geometry_of_the_shipped_policies() {
    let root = tmpdir("alloc-geometry");
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/alloc").display().to_string();
    let r = root.display().to_string();
    let args =
        ["eval", "geometry", "--grid", "10", "--settings", "SS", "--draws", "400", "--policies", &p, "--out", &r];
    let md = ok(&run(&args), "gsg eval geometry");
    for algo in ["uniform (both sides)", "random", "pg", "optgradfp", "lp", "copo"] {
        assert!(md.contains(&format!("| {algo} |")), "{algo} missing:\n{md}");
    }
    assert_eq!(md.matches(" training seeds) |").count(), 8, "two verdicts per learned algorithm: {md}");
    let csv = std::fs::read_to_string(root.join("10x10/geometry.csv")).unwrap();
    let rank = csv
        .lines()
        .find(|l| l.starts_with("SS,0,uniform (both sides),1,400,attacker_density_rank,"))
        .unwrap_or_else(|| panic!("{csv}"));
    let mean: f64 = rank.split(',').nth(6).unwrap().parse().unwrap();
    assert!((mean - 0.5).abs() < 0.05, "uniform attackers at percentile {mean}");
    assert_eq!(csv.lines().count(), 1 + 6 * 8, "{csv}");
    for png in ["geometry_ss-10_defenders.png", "geometry_ss-10_attackers.png"] {
        assert!(std::fs::metadata(root.join("10x10").join(png)).unwrap().len() > 1000, "{png}");
    }
}

/// `gsg bench nearest`: the shipped 15x15 embedding's lookup, timed, agrees with a brute-force
/// scan and gives the same answer one query at a time as in a batch.
#[test]
fn the_nearest_lookup_bench_checks_what_it_times() {
    let e = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/alloc/ss-15/embedding");
    let out = ok(&run(&["bench", "nearest", "--embedding", e.to_str().unwrap(), "--queries", "30", "--json"]), "bench");
    let v: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(v["allocations"], 100_000, "{v}");
    assert_eq!(v["single_equals_batched"], true, "{v}");
    // Only a float tie may differ from the scan.
    assert!(v["brute_agree"].as_u64().unwrap() + 1 >= v["brute_checked"].as_u64().unwrap(), "{v}");
}

#[test]
fn retrain_alloc_stages_the_runs_and_replaces_the_shipped_ones_when_complete() {
    // scripts/retrain_alloc.sh: runs on the current patrol go to a staging folder with the shipped
    // embedding copied in, and replace the shipped algorithm folders only once all are there.
    let d = tmpdir("retrain-alloc");
    let (shipped, stage) = (d.join("shipped"), d.join("stage"));
    let emb = Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/alloc/ss-10/embedding");
    std::fs::create_dir_all(shipped.join("ss-10/embedding")).unwrap();
    for f in std::fs::read_dir(&emb).unwrap() {
        let f = f.unwrap();
        std::fs::copy(f.path(), shipped.join("ss-10/embedding").join(f.file_name())).unwrap();
    }
    let stale = shipped.join("ss-10/random/seed-0/stale.txt");
    std::fs::create_dir_all(stale.parent().unwrap()).unwrap();
    std::fs::write(&stale, "trained on the old patrol").unwrap();
    let retrain = || {
        std::process::Command::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/retrain_alloc.sh"))
            .arg("ss-10")
            .env("GSG_BIN", env!("CARGO_BIN_EXE_gsg"))
            .env("GSG_ALLOC_SHIPPED", &shipped)
            .env("GSG_ALLOC_STAGE", &stage)
            .env("GSG_ALLOC_SEEDS", "0")
            .env("GSG_ALLOC_ALGOS", "random")
            .env("GSG_ALLOC_ITERATIONS", "2")
            .output()
            .unwrap()
    };
    let o = retrain();
    assert!(o.status.success(), "{}", common::stderr(&o));
    let run = shipped.join("ss-10/random/seed-0");
    assert!(!stale.exists() && run.join("timing.json").exists(), "the shipped folder was not replaced");
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("alloc_manifest.json")).unwrap()).unwrap();
    assert_eq!(m["patrol_policy"], "policies/ss-10");
    let weights = std::fs::read(run.join("defender_actor.safetensors")).unwrap();
    // Again: nothing is retrained, the same files are shipped.
    let o = retrain();
    assert!(o.status.success(), "{}", common::stderr(&o));
    assert_eq!(std::fs::read(run.join("defender_actor.safetensors")).unwrap(), weights);
    // A staged embedding that is not the shipped one is refused before anything runs.
    std::fs::write(stage.join("ss-10/embedding/defender_embedding.safetensors"), b"other").unwrap();
    let o = retrain();
    assert!(!o.status.success() && common::stderr(&o).contains("is not the shipped one"), "{}", common::stderr(&o));
}
