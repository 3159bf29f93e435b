//! The graph under DDS Security (`gsg security keystore`, `gsg launch --secure`), in a private
//! network namespace: the secured episodes equal in-process; a participant without credentials
//! hears nothing; an attacker's own credentials cannot read notify or team state; a participant
//! with an attacker's certificate and a grant signed by another CA is neither heard nor hears.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

mod common;

use common::{GSG, in_netns, ok, run, run_words, tmpdir};

fn summaries(stdout: &str) -> Vec<serde_json::Value> {
    stdout.lines().filter_map(|l| l.strip_prefix("summary ")).map(|j| serde_json::from_str(j).unwrap()).collect()
}

/// `gsg node listen` lines: topic -> (samples, writers seen, refused).
fn heard(stdout: &str) -> Vec<serde_json::Value> {
    stdout.lines().filter_map(|l| l.strip_prefix("heard ")).map(|j| serde_json::from_str(j).unwrap()).collect()
}

fn topic<'a>(h: &'a [serde_json::Value], name: &str) -> &'a serde_json::Value {
    h.iter().find(|x| x["topic"] == name).unwrap_or_else(|| panic!("no line for {name}: {h:?}"))
}

/// `gsg ARGS` in the background, with DDS Security on `keystore` as `enclave` (none: unsecured).
fn spawn(args: &[&str], keystore: Option<(&Path, &str)>) -> Child {
    let mut c = Command::new(GSG);
    c.args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
    if let Some((k, enclave)) = keystore {
        c.env("ROS_SECURITY_KEYSTORE", k)
            .env("ROS_SECURITY_ENABLE", "true")
            .env("ROS_SECURITY_STRATEGY", "Enforce")
            .env("ROS_SECURITY_ENCLAVE_OVERRIDE", enclave);
    }
    c.spawn().expect("start gsg")
}

fn finish(c: Child, what: &str) -> String {
    let o = c.wait_with_output().expect("wait");
    ok(&o, what)
}

/// A fresh folder `name` with a keystore for ss-10 in it: (folder, keystore).
fn keystore(name: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let d = tmpdir(name);
    let ks = d.join("keystore");
    let made = ok(
        &run(&["security", "keystore", &ks.display().to_string(), "--scenario", "ss-10", "--days", "30"]),
        "keystore",
    );
    assert!(made.contains("attacker_0") && made.contains("world"), "{made}");
    (d, ks)
}

/// A paced secured ss-10 graph (15 steps/s, so listeners started after it overlap most of it).
fn secured_launch(ks: &Path, episodes: &str, seed: &str, extra: &[&str]) -> Child {
    let k = ks.display().to_string();
    let mut args = vec!["launch", "--host-network", "--scenario", "ss-10", "--episodes", episodes, "--seed", seed];
    args.extend(["--rate", "15", "--secure", &k]);
    args.extend_from_slice(extra);
    spawn(&args, None)
}

/// `gsg node inject` posing as node `name` with `enclave`: 150 bad actions on drone_0's action
/// topic, one every 50 ms, within `seconds`, reading nothing.
fn blind_injector(name: &str, seconds: u32, enclave: (&Path, &str)) -> Child {
    let s = seconds.to_string();
    let words = ["node", "inject", "--name", name, "--target", "drone_0", "--fault", "bad-index", "--blind"];
    let args: Vec<&str> = words.into_iter().chain(["--count", "150", "--timeout-s", &s]).collect();
    spawn(&args, Some(enclave))
}

/// A keystore holding only attacker_0's enclave with its real certificate and key, but a grant
/// of every topic signed by a permissions CA of its own (not the graph's).
fn forged_attacker(keystore: &Path, out: &Path) {
    let src = keystore.join("enclaves/gsg/attacker_0");
    let dst = out.join("enclaves/gsg/attacker_0");
    std::fs::create_dir_all(&dst).unwrap();
    for f in std::fs::read_dir(&src).unwrap() {
        let f = f.unwrap();
        std::fs::copy(f.path(), dst.join(f.file_name())).unwrap();
    }
    let all = gsg_nodes::security::Access { publish: vec!["*".into()], subscribe: vec!["*".into()] };
    let xml =
        gsg_nodes::security::permissions_xml("/gsg/attacker_0", &all, "2000-01-01T00:00:00", "2100-01-01T00:00:00");
    std::fs::write(dst.join("permissions.xml"), xml).unwrap();
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs() as i64;
    gsg_nodes::security::resign_permissions(&dst, &out.join("rogue-ca"), now).unwrap();
}

#[test]
fn a_secured_graph_equals_in_process_and_keeps_notify_from_attackers() {
    if !in_netns("a_secured_graph_equals_in_process_and_keeps_notify_from_attackers") {
        return;
    }
    let (d, ks) = keystore("secured");
    let forged = d.join("forged");
    forged_attacker(&ks, &forged);
    let trace = d.join("secured.jsonl");
    let t = trace.display().to_string();
    let policy = ["--policy", "policies/ss-10", "--trace", &t, "--step-timeout-ms", "20000"];
    let launch = secured_launch(&ks, "8", "11", &policy);
    std::thread::sleep(Duration::from_secs(1));
    let listen = |name: &str, topics: &[&str], keystore: Option<(&Path, &str)>| {
        let mut args = vec!["node", "listen", "--scenario", "ss-10", "--name", name, "--seconds", "10"];
        for t in topics {
            args.extend(["--topic", t]);
        }
        spawn(&args, keystore)
    };
    let plain = listen("listener", &[], None);
    let own = listen(
        "attacker_0",
        &["/gsg/drones/notify", "/gsg/team/state", "/gsg/drones/signal"],
        Some((&ks, "/gsg/attacker_0")),
    );
    let fake = listen(
        "attacker_0",
        &["/gsg/drones/notify", "/gsg/team/state", "/gsg/world/state"],
        Some((&forged, "/gsg/attacker_0")),
    );
    let recorder = listen("recorder", &["/gsg/team/state"], Some((&ks, "/gsg/recorder")));
    let inject = blind_injector("attacker_0", 10, (&forged, "/gsg/attacker_0"));

    let out = finish(launch, "gsg launch --secure");
    let s = summaries(&out);
    assert_eq!(s.len(), 8, "{out}");
    for x in &s {
        assert_eq!(x["missing_actions"], 0, "{x}");
        // The forged actions never reached the world (it counts every one it refuses).
        assert_eq!(x["rejected_messages"], 0, "{x}");
    }
    let sim = d.join("sim.jsonl");
    ok(
        &run_words(
            "simulate --scenario ss-10 --episodes 8 --seed 11 --defender learned --policy policies/ss-10 --trace",
            &[&sim.display().to_string()],
        ),
        "gsg simulate",
    );
    assert_eq!(
        std::fs::read_to_string(&trace).unwrap(),
        std::fs::read_to_string(&sim).unwrap(),
        "secured trace != in-process"
    );

    // No credentials: no gsg writer discovered, no sample on any topic.
    let p = heard(&finish(plain, "unsecured listener"));
    assert!(p.len() > 10, "{p:?}");
    for h in &p {
        assert_eq!(h["samples"], 0, "an unsecured participant heard {h}");
        assert_eq!(h["writers_seen"], 0, "an unsecured participant discovered {h}");
    }
    // The attacker's own enclave: notify and team state refused at once, the signal allowed.
    let a = heard(&finish(own, "attacker listener"));
    for t in ["/gsg/drones/notify", "/gsg/team/state"] {
        let r = topic(&a, t)["refused"].as_str().unwrap_or_default().to_string();
        assert!(r.contains("not allowed by security"), "{t}: {r}");
    }
    assert!(topic(&a, "/gsg/drones/signal")["refused"].is_null());
    // The forged grant: its readers are made (its own CA says yes) but no writer delivers to it.
    for h in heard(&finish(fake, "forged listener")) {
        assert!(h["refused"].is_null(), "{h}");
        assert_eq!(h["samples"], 0, "a forged grant heard {h}");
    }
    let injected = finish(inject, "forged injector");
    assert!(injected.contains("injected "), "{injected}");
    // The control: the recorder's real enclave, started at the same time, hears team state in
    // the same run (the forged grant's readers heard none). A late joiner authenticates with each
    // node in turn, so under load the world (started last) may not have matched it within 10 s:
    // the world's state is not required here.
    let r = heard(&finish(recorder, "recorder listener"));
    assert!(topic(&r, "/gsg/team/state")["samples"].as_u64().unwrap() > 0, "{r:?}");
}

#[test]
fn an_action_from_a_real_enclave_reaches_the_world_and_a_missing_enclave_is_named() {
    if !in_netns("an_action_from_a_real_enclave_reaches_the_world_and_a_missing_enclave_is_named") {
        return;
    }
    let (_d, ks) = keystore("control");
    let k = ks.display().to_string();
    // The injector test above can fail: drone_0's own credentials do get bad actions to the world.
    // The injector sends once it has matched the world's reader (its 150 actions take 7.5 s; the
    // 8 paced episodes about 16 s), so a slow handshake under load delays it but does not void it.
    let launch = secured_launch(&ks, "8", "2", &[]);
    std::thread::sleep(Duration::from_secs(1));
    let inject = blind_injector("drone_0", 60, (&ks, "/gsg/drone_0"));
    let o = launch.wait_with_output().expect("wait");
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "gsg launch --secure failed:\n{out}\n{err}");
    let injected = finish(inject, "injector");
    let rejected: u64 = summaries(&out).iter().map(|x| x["rejected_messages"].as_u64().unwrap()).sum();
    assert!(rejected > 0, "drone_0's credentials should deliver its (bad) actions ({injected}):\n{out}\n{err}");
    // A keystore made for another scenario lacks this one's agents: refused before any node starts.
    std::fs::remove_dir_all(ks.join("enclaves/gsg/ranger_1")).unwrap();
    let o = run(&["launch", "--host-network", "--scenario", "ss-10", "--episodes", "1", "--secure", &k]);
    assert!(!o.status.success());
    let e = common::stderr(&o);
    assert!(e.contains("ranger_1") && e.contains("gsg security keystore"), "{e}");
}

/// `--secure` with `--team relay`: the team relay authenticates on its own enclave (the keystore
/// always has it), only it may write /gsg/team/states, and the secured relay graph plays
/// exactly the in-process episodes.
#[test]
fn a_secured_graph_with_the_team_relay_equals_in_process() {
    if !in_netns("a_secured_graph_with_the_team_relay_equals_in_process") {
        return;
    }
    let (d, ks) = keystore("secured-relay");
    assert!(ks.join("enclaves/gsg/team_relay/permissions.p7s").is_file(), "the relay's enclave");
    let trace = d.join("relay.jsonl");
    let t = trace.display().to_string();
    let extra = ["--policy", "policies/ss-10", "--trace", &t, "--step-timeout-ms", "20000", "--team", "relay"];
    let c = spawn(
        &[
            ["launch", "--host-network", "--scenario", "ss-10", "--episodes", "3", "--seed", "6"].as_slice(),
            ["--secure", &ks.display().to_string()].as_slice(),
            extra.as_slice(),
        ]
        .concat(),
        None,
    );
    let o = c.wait_with_output().expect("wait");
    let out = ok(&o, "gsg launch --secure --team relay");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("[team_relay] DDS Security on"), "{err}");
    let s = summaries(&out);
    assert_eq!(s.len(), 3, "{out}\n{err}");
    assert!(s.iter().all(|x| x["missing_actions"] == 0), "{out}");
    let sim = d.join("sim.jsonl");
    ok(
        &run_words(
            "simulate --scenario ss-10 --episodes 3 --seed 6 --defender learned --policy policies/ss-10 --trace",
            &[&sim.display().to_string()],
        ),
        "gsg simulate",
    );
    assert_eq!(std::fs::read_to_string(&trace).unwrap(), std::fs::read_to_string(&sim).unwrap(), "secured relay trace");
}
