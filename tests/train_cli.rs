//! `gsg train patrol` and `gsg eval patrol` end to end on a tiny budget (the CI smoke run of
//! the patrol trainer), `--resume`, and clear errors for bad policy folders.

use std::process::Output;

mod common;

use common::{gsg, run_words, tmpdir};

fn ok(o: &Output) -> String {
    common::ok(o, "gsg")
}

#[test]
fn smoke_train_eval_and_resume() {
    let dir = tmpdir("smoke");
    let out = dir.join("policy");
    let o = run_words(
        "train patrol --scenario ms-10 --steps 1600 --parallel 4 --checkpoint-every 800 --eval-episodes 3 --eval-seeds 7 --quiet --out",
        &[out.to_str().unwrap()],
    );
    ok(&o);
    for f in [
        "drone.safetensors",
        "ranger.safetensors",
        "manifest.json",
        "train_log.csv",
        "learning_curve.png",
        "run.json",
        "checkpoint/manifest.json",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["training"]["env_steps"], 1600);
    assert_eq!(m["scenario"]["name"], "ms-10");
    assert_eq!(m["config"]["gamma"], 0.99);
    let recorded = m["evaluation"]["results"][0]["utility"]["mean"].as_f64().unwrap();
    let csv = std::fs::read_to_string(out.join("train_log.csv")).unwrap();
    let rows = csv.lines().count() - 1;
    assert!(rows >= 40, "{rows} episodes logged");

    // Eval reproduces the manifest's figure exactly (greedy, counter-based randomness).
    let o = run_words(
        "eval patrol --scenario ms-10 --policy",
        &[out.to_str().unwrap(), "--episodes", "3", "--seeds", "7", "--json"],
    );
    let v: serde_json::Value = serde_json::from_str(&ok(&o)).unwrap();
    assert_eq!(v["results"][0]["utility"]["mean"].as_f64().unwrap(), recorded);
    assert_eq!(v["results"][1]["policy"], "random");
    assert_eq!(v["results"][2]["policy"], "sweep");

    // Resume continues the counters and appends to the log.
    let o = run_words(
        "train patrol --scenario ms-10 --steps 2400 --parallel 4 --resume --eval-episodes 0 --quiet --out",
        &[out.to_str().unwrap()],
    );
    ok(&o);
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["training"]["env_steps"], 2400);
    let rows2 = std::fs::read_to_string(out.join("train_log.csv")).unwrap().lines().count() - 1;
    assert!(rows2 > rows, "resume appended episodes ({rows} -> {rows2})");

    // A 10x10 policy on a 15x15 scenario is refused, naming the manifest.
    let o = gsg(&["eval", "patrol", "--scenario", "ms-15", "--policy", out.to_str().unwrap(), "--episodes", "1"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("manifest.json") && e.contains("10x10") && e.contains("15x15"), "{e}");

    // A truncated weight file is refused, naming the file.
    let f = out.join("ranger.safetensors");
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..100]).unwrap();
    let o = gsg(&["eval", "patrol", "--scenario", "ms-10", "--policy", out.to_str().unwrap(), "--episodes", "1"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("ranger.safetensors") && !e.contains("panicked"), "{e}");
}

#[test]
fn bad_training_config_is_named() {
    let dir = tmpdir("badcfg");
    let cfg = dir.join("ddqn.toml");
    let (c, out) = (cfg.to_str().unwrap(), dir.join("p"));
    let refused = |text: &str| {
        std::fs::write(&cfg, text).unwrap();
        let args = ["--scenario", "ss-10", "--steps", "10", "--config", c, "--out", out.to_str().unwrap()];
        let o = gsg(&[["train", "patrol"].as_slice(), &args].concat());
        assert!(!o.status.success(), "{text}");
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let e = refused("gamma = 1.5\n");
    assert!(e.contains("gamma"), "{e}");
    let e = refused("gama = 0.5\n");
    assert!(e.contains("ddqn.toml") && e.contains("gama"), "{e}");
}

#[test]
fn bench_infer_reports_latency() {
    let o = gsg(&["bench", "infer", "--scenario", "ss-10", "--iterations", "50", "--json"]);
    let v: serde_json::Value = serde_json::from_str(ok(&o).lines().last().unwrap()).unwrap();
    // 32 episodes x 5 defenders per batched decision; the per-agent figure is the batch's time
    // over its agents.
    assert_eq!(v["agents_per_batched_decision"].as_u64(), Some(160), "{v}");
    assert_eq!(v["iterations"].as_u64(), Some(50), "{v}");
    let (one, all, per) = (
        v["decision_batch1_ms"].as_f64().unwrap(),
        v["decision_all_agents_32_episodes_ms"].as_f64().unwrap(),
        v["per_agent_in_batch_us"].as_f64().unwrap(),
    );
    assert!(one.is_finite() && one > 0.0 && all.is_finite() && all > 0.0, "{v}");
    assert!((per - all * 1000.0 / 160.0).abs() <= 1e-6 * per.max(1.0), "{v}");
}

#[test]
fn fine_tuning_starts_from_a_policy_and_an_allocation_policy() {
    let dir = tmpdir("finetune");
    let out = dir.join("policy");
    let args = |alloc: &str, share: &str| {
        vec![
            "train".to_string(),
            "patrol".into(),
            "--scenario".into(),
            "ss-10".into(),
            "--init".into(),
            "policies/ss-10".into(),
            "--alloc-policy".into(),
            alloc.into(),
            "--uniform-attacker".into(),
            share.into(),
            "--config".into(),
            "scripts/finetune.toml".into(),
            "--steps".into(),
            "200".into(),
            "--parallel".into(),
            "4".into(),
            "--eval-episodes".into(),
            "0".into(),
            "--quiet".into(),
            "--out".into(),
            out.to_str().unwrap().into(),
        ]
    };
    let run = |a: Vec<String>| gsg(&a.iter().map(String::as_str).collect::<Vec<_>>());
    ok(&run(args("policies/alloc/ss-10/copo/seed-0", "0.25")));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let f = &m["training"]["fine_tuned"];
    assert_eq!(f["init"], "policies/ss-10", "{m}");
    assert_eq!(f["alloc_policy"], "policies/alloc/ss-10/copo/seed-0");
    assert_eq!(f["uniform_attacker"], 0.25);
    assert_eq!(m["config"]["epsilon_start"], 0.05);
    // 200 steps (600 drone transitions) is below learning_starts: no update yet, so the weights are the initial policy's.
    assert_eq!(m["training"]["drone_updates"], 0);
    for role in ["drone", "ranger"] {
        let got = std::fs::read(out.join(format!("{role}.safetensors"))).unwrap();
        let want = std::fs::read(format!("policies/ss-10/{role}.safetensors")).unwrap();
        assert!(got == want, "{role} weights are not the initial policy's");
    }

    // An allocation policy of another park, and a share outside [0, 1], are refused by name.
    let o = run(args("policies/alloc/ss-15/copo", "0.5"));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("policies/alloc/ss-15/copo") && !e.contains("panicked"), "{e}");
    let o = run(args("policies/alloc/ss-10/copo/seed-0", "1.5"));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("--uniform-attacker"), "{e}");
}

/// The dueling head (`dueling = true` in the training config): trained, saved with its head in
/// the manifest, loaded and played by `gsg eval patrol`; the default policy's files do not
/// mention it.
#[test]
fn a_dueling_policy_trains_saves_and_plays() {
    let dir = tmpdir("dueling");
    let cfg = dir.join("dueling.toml");
    std::fs::write(&cfg, "dueling = true\n").unwrap();
    let (duel, plain) = (dir.join("duel"), dir.join("plain"));
    for (out, extra) in [(&duel, vec!["--config", cfg.to_str().unwrap()]), (&plain, vec![])] {
        let mut args = vec!["train", "patrol", "--scenario", "ss-10", "--steps", "200", "--parallel", "4"];
        args.extend(["--eval-episodes", "0", "--quiet", "--out", out.to_str().unwrap()]);
        args.extend(extra);
        ok(&gsg(&args));
    }
    let manifest = |d: &std::path::Path| std::fs::read_to_string(d.join("manifest.json")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&manifest(&duel)).unwrap();
    assert!(m["networks"].as_array().unwrap().iter().all(|n| n["qnet"]["dueling"] == true), "{m:#}");
    assert!(!manifest(&plain).contains("dueling"), "the default policy's manifest names the option");
    let o = gsg(&["eval", "patrol", "--scenario", "ss-10", "--policy", duel.to_str().unwrap(), "--episodes", "2"]);
    let text = ok(&o);
    assert!(text.lines().any(|l| l.contains("/duel ") && l.contains('(')), "{text}");
}

/// The crop view (`view = { kind = "crop", radius = R }` in the training config): trained on a
/// `19 x (2R + 1)^2` input, saved with the view in each network's manifest entry, played by `gsg
/// eval patrol` and `gsg simulate` (which build the full observation and project it); a radius
/// too large for the park is refused before training, naming the view.
#[test]
fn a_crop_view_policy_trains_saves_and_plays() {
    let dir = tmpdir("crop");
    let cfg = dir.join("crop.toml");
    std::fs::write(&cfg, "view = { kind = \"crop\", radius = 3 }\n").unwrap();
    let out = dir.join("crop");
    let o = run_words(
        "train patrol --scenario ms-10 --steps 400 --parallel 4 --eval-episodes 0 --quiet --config",
        &[cfg.to_str().unwrap(), "--out", out.to_str().unwrap()],
    );
    ok(&o);
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    for n in m["networks"].as_array().unwrap() {
        assert_eq!(n["qnet"]["view"], serde_json::json!({"kind": "crop", "radius": 3}), "{m:#}");
    }
    assert_eq!(m["config"]["view"]["radius"], 3, "{m:#}");
    let o = gsg(&["eval", "patrol", "--scenario", "ms-10", "--policy", out.to_str().unwrap(), "--episodes", "2"]);
    ok(&o);
    let trace = |name: &str| {
        let t = dir.join(name);
        ok(&gsg(&[
            "simulate",
            "--scenario",
            "ms-10",
            "--defender",
            "learned",
            "--policy",
            out.to_str().unwrap(),
            "--episodes",
            "3",
            "--seed",
            "5",
            "--trace",
            t.to_str().unwrap(),
        ]));
        std::fs::read(&t).unwrap()
    };
    let first = trace("a.jsonl");
    assert!(!first.is_empty());
    assert_eq!(first, trace("b.jsonl"), "the same seed plays the same episodes");
    // Fine-tuning it under a config without the view is refused, naming both.
    let o = run_words(
        "train patrol --scenario ms-10 --steps 200 --parallel 4 --eval-episodes 0 --quiet --init",
        &[out.to_str().unwrap(), "--out", dir.join("tuned").to_str().unwrap()],
    );
    let e = common::stderr(&o);
    assert!(!o.status.success() && e.contains("crop radius 3") && e.contains("full") && e.contains("view"), "{e}");
    std::fs::write(&cfg, "view = { kind = \"crop\", radius = 6 }\n").unwrap();
    let bad = dir.join("bad");
    let o = run_words(
        "train patrol --scenario ms-10 --steps 400 --parallel 4 --eval-episodes 0 --quiet --config",
        &[cfg.to_str().unwrap(), "--out", bad.to_str().unwrap()],
    );
    let e = common::stderr(&o);
    assert!(!o.status.success() && e.contains("view") && e.contains("13x13") && e.contains("10x10"), "{e}");
    assert!(!e.contains("panicked"), "{e}");
}

/// `--role-threads 2` (the default: drones and rangers on two threads) writes the same policy
/// files as `--role-threads 1`; other counts are refused by the parser.
#[test]
fn two_role_threads_write_the_same_policy_as_one() {
    let dir = tmpdir("role-threads");
    let train = |r: &str| {
        let out = dir.join(format!("r{r}"));
        ok(&run_words(
            "train patrol --scenario ms-10 --steps 1600 --parallel 4 --eval-episodes 2 --eval-seeds 7 --quiet --seed 4 --out",
            &[out.to_str().unwrap(), "--role-threads", r],
        ));
        let run: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
        assert_eq!(run["role_threads"].as_u64(), r.parse().ok(), "{run}");
        out
    };
    let (one, two) = (train("1"), train("2"));
    for f in ["drone.safetensors", "ranger.safetensors", "train_log.csv"] {
        let read = |d: &std::path::Path| std::fs::read(d.join(f)).unwrap();
        let (a, b) = (read(&one), read(&two));
        let a = if f.ends_with(".csv") { strip_rate(&a) } else { a };
        let b = if f.ends_with(".csv") { strip_rate(&b) } else { b };
        assert!(a == b, "{f} differs between one and two role threads");
    }
    let e = common::stderr(&gsg(&["bench", "train", "--scenario", "ss-10", "--seconds", "0.1", "--role-threads", "3"]));
    assert!(e.contains("--role-threads") && e.contains("3"), "{e}");
}

/// A training log without its wall-clock column (`env_steps_per_s`, the last).
fn strip_rate(csv: &[u8]) -> Vec<u8> {
    let text = String::from_utf8_lossy(csv);
    text.lines()
        .map(|l| l.rsplit_once(',').map_or(l, |(head, _)| head).to_string() + "\n")
        .collect::<String>()
        .into_bytes()
}

/// `--device cuda` trains on the GPU where libtorch sees one (the policy written from CPU
/// copies loads and plays like any other); elsewhere it is refused up front with the count of
/// devices libtorch sees, and a malformed device is refused by the parser.
#[test]
fn training_on_cuda_where_there_is_one_else_a_clear_error() {
    let dir = tmpdir("cuda");
    let out = dir.join("policy");
    let o = run_words(
        "train patrol --scenario ss-10 --steps 1200 --parallel 4 --eval-episodes 2 --eval-seeds 7 --quiet --device cuda --out",
        &[out.to_str().unwrap()],
    );
    if o.status.success() {
        let run: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
        assert_eq!(run["device"], "Cuda(0)", "{run}");
        ok(&gsg(&["eval", "patrol", "--scenario", "ss-10", "--policy", out.to_str().unwrap(), "--episodes", "2"]));
    } else {
        let e = common::stderr(&o);
        assert!(e.contains("--device cuda:0: libtorch sees 0 CUDA device(s)"), "{e}");
        assert!(!out.join("manifest.json").exists(), "nothing written before the refusal");
    }
    let e = common::stderr(&gsg(&["bench", "train", "--scenario", "ss-10", "--seconds", "0.1", "--device", "gpu"]));
    assert!(e.contains("\"gpu\" is not a device: cpu, cuda or cuda:N"), "{e}");
}
