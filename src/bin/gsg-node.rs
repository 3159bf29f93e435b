//! `gsg-node`: the light node binary. The same node command line as `gsg node ...`, without
//! libtorch: world, clock, attackers, recorder, the Foxglove bridge, the allocator (uniform,
//! planned, learned or LP deployments), and random-patrol defenders. A node that runs a network
//! (a defender's `--policy`) is refused with the command that runs it.
//! `gsg launch` starts every node it can with this binary (docs/ros2.md, "Light nodes").

use std::process::ExitCode;

use clap::Parser;

#[derive(Parser)]
#[command(name = "gsg-node", version, about = "One gsg ROS 2 node without libtorch (the light node binary)")]
struct Cli {
    #[command(flatten)]
    node: gsg_nodes::cli::Args,
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("off")).init();
    let cli = Cli::parse();
    gsg_nodes::cli::exit_code(gsg_nodes::cli::run(cli.node, None))
}
