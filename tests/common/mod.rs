//! Shared by the integration tests: a private network namespace per test, temp folders,
//! running the `gsg` binary.
#![allow(dead_code)]

use std::os::unix::process::CommandExt as _;
use std::path::PathBuf;
use std::process::{Command, Output};

pub const GSG: &str = env!("CARGO_BIN_EXE_gsg");
pub const IN_NETNS: &str = "GSG_TEST_IN_NETNS";

/// Re-runs test `name` in a fresh network namespace; returns true when the caller is already
/// inside (and must do the work), false when it ran the test there (and checked it passed).
pub fn in_netns(name: &str) -> bool {
    if std::env::var(IN_NETNS).as_deref() == Ok("1") {
        return true;
    }
    // One graph at a time: this machine may have only a couple of cores.
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let exe = std::env::current_exe().expect("test binary");
    // The launcher's own namespace set-up (loopback up, multicast routed); the test's marker,
    // not the launcher's, so a `gsg launch` in the test still takes its default path.
    let child =
        gsg_nodes::netns::command(&exe, ["--exact", name, "--nocapture", "--test-threads", "1", "--include-ignored"])
            .env_remove(gsg_nodes::netns::IN_NETNS)
            .env(IN_NETNS, "1")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .process_group(0)
            .spawn()
            .expect("run unshare (util-linux) for a private network namespace");
    let limit = std::env::var("GSG_TEST_NETNS_TIMEOUT_S").ok().and_then(|v| v.parse().ok()).unwrap_or(900);
    let (o, timed_out) = output_within(child, std::time::Duration::from_secs(limit));
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(!timed_out, "{name} did not finish within {limit} s in its network namespace (killed):\n{out}\n{err}");
    assert!(o.status.success(), "{name} failed in its network namespace:\n{out}\n{err}");
    assert!(out.contains("1 passed"), "{name} did not run in its namespace:\n{out}\n{err}");
    false
}

/// Waits for `child` (the leader of its own process group) at most `limit`; past it, kills the
/// whole group. Returns what it printed and whether it was killed. Whatever the child left
/// running in its group (a `gsg launch` of a test that failed before stopping it) is killed
/// when the child exits, so it does not run on beside the next tests (it used to).
pub fn output_within(mut child: std::process::Child, limit: std::time::Duration) -> (Output, bool) {
    fn drain(mut r: impl std::io::Read + Send + 'static) -> std::thread::JoinHandle<Vec<u8>> {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            let _ = r.read_to_end(&mut buf);
            buf
        })
    }
    let out = child.stdout.take().map(drain);
    let err = child.stderr.take().map(drain);
    let deadline = std::time::Instant::now() + limit;
    let mut timed_out = false;
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait for a child") {
            // SAFETY: signals a process group this test started (ESRCH when it is empty).
            unsafe { libc::killpg(child.id() as i32, libc::SIGKILL) };
            break st;
        }
        if std::time::Instant::now() >= deadline {
            timed_out = true;
            // SAFETY: signals a process group this test started.
            unsafe { libc::killpg(child.id() as i32, libc::SIGKILL) };
            break child.wait().expect("wait for a killed child");
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    let join =
        |h: Option<std::thread::JoinHandle<Vec<u8>>>| h.map(|h| h.join().unwrap_or_default()).unwrap_or_default();
    (Output { status, stdout: join(out), stderr: join(err) }, timed_out)
}

/// A fresh, empty folder for one test: `target/tmp/<test crate>-<name>`, emptied when a test
/// asks for it again (so runs do not pile up folders in /tmp; `cargo clean` removes them).
pub fn tmpdir(name: &str) -> PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{}-{name}", env!("CARGO_CRATE_NAME")));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `gsg ARGS`, its output (no extra environment).
pub fn gsg(args: &[&str]) -> Output {
    Command::new(GSG).args(args).output().expect("run gsg")
}

/// `gsg` with the space-separated words of `words` (no quoting) and then `more` (paths and other
/// values that may hold spaces), with `GSG_REPORT_PUBLISHED=1` as [`run`].
pub fn run_words(words: &str, more: &[&str]) -> Output {
    let args: Vec<&str> = words.split_whitespace().chain(more.iter().copied()).collect();
    run(&args)
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn run(args: &[&str]) -> Output {
    Command::new(GSG).args(args).env("GSG_REPORT_PUBLISHED", "1").output().expect("run gsg")
}

pub fn ok(o: &Output, what: &str) -> String {
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{what} failed:\n{out}\n{err}");
    out.into_owned()
}
