//! Shared by the DDS integration tests: a private network namespace per test, temp folders,
//! running the `gsg` binary.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

pub const GSG: &str = env!("CARGO_BIN_EXE_gsg");
pub const IN_NETNS: &str = "GSG_TEST_IN_NETNS";

/// Re-runs test `name` in a fresh network namespace; returns true when the caller is already
/// inside (and must do the work), false when it ran the test there (and checked it passed).
pub fn in_netns(name: &str) -> bool {
    if std::env::var(IN_NETNS).as_deref() == Ok("1") {
        let up = Command::new("sh")
            .args([
                "-c",
                "ip link set lo up && ip link set lo multicast on && { ip route add 224.0.0.0/4 dev lo 2>/dev/null || true; }",
            ])
            .status()
            .expect("run ip");
        assert!(up.success(), "bringing up the namespace's loopback failed");
        return true;
    }
    // One graph at a time: this machine may have only a couple of cores.
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let root = Command::new("id").arg("-u").output().map(|o| o.stdout.starts_with(b"0\n")).unwrap_or(false);
    let exe = std::env::current_exe().expect("test binary");
    let o = Command::new("unshare")
        .arg(if root { "-n" } else { "-rn" })
        .arg(&exe)
        .args(["--exact", name, "--nocapture", "--test-threads", "1", "--include-ignored"])
        .env(IN_NETNS, "1")
        .output()
        .expect("run unshare (util-linux) for a private network namespace");
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{name} failed in its network namespace:\n{out}\n{err}");
    assert!(out.contains("1 passed"), "{name} did not run in its namespace:\n{out}\n{err}");
    false
}

pub fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gsg-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn run(args: &[&str]) -> Output {
    Command::new(GSG).args(args).env("GSG_REPORT_PUBLISHED", "1").output().expect("run gsg")
}

pub fn ok(o: &Output, what: &str) -> String {
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{what} failed:\n{out}\n{err}");
    out.into_owned()
}
