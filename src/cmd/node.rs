//! `gsg node world|agent|allocator|...`: one ROS 2 node of the runtime per process (see
//! docs/ros2.md). The command line is gsg-nodes' (`gsg_nodes::cli`, shared with the light
//! `gsg-node` binary); this binary adds the networks, which need libtorch.

use std::path::Path;

use anyhow::{Result, anyhow};
use gsg_core::{Game, Role};
use gsg_learn::policy::LearnedPatrol;
use gsg_nodes::agent::PatrolNet;
pub use gsg_nodes::cli::Args;

/// The patrol networks and allocation policies of gsg-learn.
struct Torch;

struct Patrol(LearnedPatrol);

impl PatrolNet for Patrol {
    fn greedy(&self, role: Role, obs: &[f32]) -> Option<usize> {
        let net = if role == Role::Drone { &self.0.drone } else { &self.0.ranger };
        net.greedy(obs).first().copied()
    }
    fn describe(&self) -> String {
        self.0.dir.display().to_string()
    }
}

impl gsg_nodes::cli::Networks for Torch {
    fn patrol(&self, dir: &Path, game: &Game) -> Result<Box<dyn PatrolNet>> {
        let (p, notes) = LearnedPatrol::load(dir, game.scenario())
            .map_err(|e| anyhow!("loading the patrol policy {}: {e}", dir.display()))?;
        for n in notes {
            gsg_nodes::common::log(&format!("note: {n}"));
        }
        Ok(Box::new(Patrol(p)))
    }
}

pub fn run(a: Args) -> Result<()> {
    gsg_nodes::cli::run(a, Some(&Torch))
}
