//! Private network namespaces for a graph: a fresh namespace with only a loopback, multicast on
//! and `224.0.0.0/4` routed to it (DDS discovery), so no DDS traffic leaves the machine. One
//! place for `gsg launch`'s re-exec and the tests' namespaces.

use std::ffi::OsStr;
use std::process::Command;

/// Set in the environment of a process re-executed inside a namespace.
pub const IN_NETNS: &str = "GSG_LAUNCH_IN_NETNS";

/// Whether this process runs inside a namespace made by [`command`].
pub fn inside() -> bool {
    std::env::var(IN_NETNS).as_deref() == Ok("1")
}

/// `unshare` running `program args...` in a new network namespace (as root `-n`, else `-rn`)
/// after bringing its loopback up for DDS; the program sees [`IN_NETNS`] = 1.
pub fn command<I, S>(program: impl AsRef<OsStr>, args: I) -> Command
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    let mut cmd = Command::new("unshare");
    cmd.arg(if root { "-n" } else { "-rn" });
    cmd.args([
        "sh",
        "-c",
        "ip link set lo up && ip link set lo multicast on && { ip route add 224.0.0.0/4 dev lo 2>/dev/null || true; } && exec \"$0\" \"$@\"",
    ]);
    cmd.arg(program).args(args).env(IN_NETNS, "1");
    cmd
}
