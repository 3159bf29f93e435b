//! Runs a graph's nodes as one process group: starts them in order, restarts a failed node a few
//! times (ROS 2 launch's `respawn`), ends when the world ends, and stops every node at the end,
//! on Ctrl-C and on SIGTERM (SIGTERM to the group, SIGKILL after 3 s). Each child also gets
//! `PR_SET_PDEATHSIG` (SIGTERM), so none outlives its launcher.

use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use crate::common::{STOP, say};

/// The pause between two nodes' starts.
pub const START_GAP: Duration = Duration::from_millis(150);

/// How often a node that failed is started again.
pub const MAX_RESPAWNS: u32 = 3;

/// One node to run: its name, command, and whether it is restarted when it fails.
pub struct Process {
    pub name: String,
    pub command: Command,
    pub respawn: bool,
}

/// SIGTERM to this child when its parent dies.
pub fn set_pdeathsig(cmd: &mut Command) {
    // SAFETY: prctl is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong, 0, 0, 0);
            Ok(())
        });
    }
}

/// What it takes to start a node again: its command line, environment and folder.
struct Recipe {
    program: std::ffi::OsString,
    args: Vec<std::ffi::OsString>,
    envs: Vec<(std::ffi::OsString, Option<std::ffi::OsString>)>,
    dir: Option<PathBuf>,
}

impl Recipe {
    fn of(cmd: &Command) -> Recipe {
        Recipe {
            program: cmd.get_program().to_owned(),
            args: cmd.get_args().map(|a| a.to_owned()).collect(),
            envs: cmd.get_envs().map(|(k, v)| (k.to_owned(), v.map(|v| v.to_owned()))).collect(),
            dir: cmd.get_current_dir().map(|d| d.to_path_buf()),
        }
    }

    fn spawn(&self, pgid: i32) -> std::io::Result<Child> {
        let mut cmd = Command::new(&self.program);
        cmd.args(&self.args);
        for (k, v) in &self.envs {
            match v {
                Some(v) => cmd.env(k, v),
                None => cmd.env_remove(k),
            };
        }
        if let Some(d) = &self.dir {
            cmd.current_dir(d);
        }
        cmd.process_group(pgid);
        set_pdeathsig(&mut cmd);
        cmd.spawn()
    }
}

/// How a supervised run ended.
pub struct Ended {
    /// The world's exit status; `None` when interrupted (or no world ran).
    pub world: Option<ExitStatus>,
    /// Nodes that exited before the world, with their status.
    pub early: Vec<String>,
}

/// Starts `processes` in order in one new process group and supervises them until the node
/// named `world` exits (or, without one, until [`STOP`]); then gives `linger` (the recorder)
/// up to 10 s to finish by itself and stops the group. A start failure stops what was started.
pub fn run(processes: Vec<Process>, linger: Option<&str>) -> std::io::Result<Ended> {
    let mut pgid: i32 = 0;
    let mut children: Vec<(String, Child)> = Vec::new();
    let mut recipes: Vec<(Recipe, bool)> = Vec::new();
    for (i, Process { name, mut command, respawn }) in processes.into_iter().enumerate() {
        if i > 0 {
            // Nodes that start in milliseconds all announce themselves at once; a ROS 2 peer on
            // Fast DDS (rclpy) then missed some participants' discovery (tests/peers/rclpy_graph.sh,
            // docs/ros2.md "Light nodes"): start them a little apart.
            std::thread::sleep(START_GAP);
        }
        recipes.push((Recipe::of(&command), respawn));
        command.process_group(pgid);
        set_pdeathsig(&mut command);
        let child = match command.spawn() {
            Ok(c) => c,
            Err(e) => {
                shutdown(pgid, &mut children);
                return Err(std::io::Error::new(e.kind(), format!("starting node {name}: {e}")));
            }
        };
        if pgid == 0 {
            pgid = child.id() as i32;
        }
        children.push((name, child));
    }
    say(&format!(
        "launch: started {} nodes in process group {pgid}: {}",
        children.len(),
        children.iter().map(|(n, c)| format!("{n}[{}]", c.id())).collect::<Vec<_>>().join(" ")
    ));
    let Some(wi) = children.iter().position(|(n, _)| n == "world") else {
        say("launch: no world node (--without world); waiting for Ctrl-C");
        while !STOP.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(50));
        }
        shutdown(pgid, &mut children);
        return Ok(Ended { world: None, early: Vec::new() });
    };
    let mut exited = vec![false; children.len()];
    let mut early: Vec<String> = Vec::new();
    let mut respawns = vec![0u32; children.len()];
    let status: Option<ExitStatus> = loop {
        if STOP.load(Ordering::Relaxed) {
            say("launch: interrupted; stopping every node");
            break None;
        }
        for (k, (name, child)) in children.iter_mut().enumerate() {
            if exited[k] {
                continue;
            }
            if let Ok(Some(st)) = child.try_wait() {
                exited[k] = true;
                if k == wi {
                    continue;
                }
                say(&format!("launch: node {name} exited early ({st})"));
                early.push(format!("{name} ({st})"));
                // A failed node comes back, a few times at most; one stopped on purpose
                // (SIGINT/SIGTERM: exit status 0) and one not respawnable stay down.
                let (recipe, respawn) = &recipes[k];
                if !st.success() && *respawn && respawns[k] < MAX_RESPAWNS {
                    respawns[k] += 1;
                    match recipe.spawn(pgid) {
                        Ok(c) => {
                            say(&format!("launch: respawned {name} [{}] ({} of {MAX_RESPAWNS})", c.id(), respawns[k]));
                            *child = c;
                            exited[k] = false;
                        }
                        Err(e) => say(&format!("launch: respawning {name} failed: {e}")),
                    }
                }
            }
        }
        if exited[wi] {
            break children[wi].1.wait().ok();
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    // The recorder ends by itself after the last episode's summary (then writes the bag's
    // summary and metadata.yaml); give it that time before stopping the group.
    if let (Some(li), Some(_)) = (linger.and_then(|l| children.iter().position(|(n, _)| n == l)), status) {
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline && matches!(children[li].1.try_wait(), Ok(None)) {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    shutdown(pgid, &mut children);
    Ok(Ended { world: status, early })
}

/// SIGTERM to the whole group, then SIGKILL to whatever is left after 3 s; reaps every child.
fn shutdown(pgid: i32, children: &mut [(String, Child)]) {
    if pgid > 0 {
        // SAFETY: plain syscall.
        unsafe {
            libc::killpg(pgid, libc::SIGTERM);
        }
    }
    let deadline = Instant::now() + Duration::from_secs(3);
    loop {
        let alive = children.iter_mut().map(|(_, c)| matches!(c.try_wait(), Ok(None))).filter(|&a| a).count();
        if alive == 0 {
            break;
        }
        if Instant::now() >= deadline {
            if pgid > 0 {
                // SAFETY: plain syscall.
                unsafe {
                    libc::killpg(pgid, libc::SIGKILL);
                }
            }
            for (_, c) in children.iter_mut() {
                let _ = c.wait();
            }
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
