//! `gsg`: the command line of the green security game project.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cmd;
mod plot;
mod render;

#[derive(Parser)]
#[command(name = "gsg", version, about = "Green security games: drones and rangers vs attackers (CombSGPO)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Show, validate or list scenarios.
    #[command(subcommand)]
    Scenario(cmd::scenario::Command),
    /// Play patrolling episodes in-process and print each episode's outcome.
    Simulate(cmd::simulate::Args),
    /// Train policies (patrol: multi-agent Double DQN).
    #[command(subcommand)]
    Train(cmd::train::Command),
    /// Evaluate policies against baselines on fixed seeds.
    #[command(subcommand)]
    Eval(cmd::eval::Command),
    /// Benchmarks (see BENCHMARKS.md).
    #[command(subcommand)]
    Bench(cmd::bench::Command),
    /// Run one node of the ROS 2 graph (world, agent, allocator); see docs/ros2.md.
    Node(cmd::node::Args),
    /// Start the whole ROS 2 graph (world, allocator, agents) as child processes.
    Launch(cmd::launch::Args),
    /// Recorded patrols (rosbag2, MCAP): info, repair, dump, replay.
    #[command(subcommand)]
    Bag(cmd::bag::Command),
    /// Draw a recorded episode (GIF or PNG) or an attack heatmap from a bag.
    Render(cmd::bag::RenderArgs),
    /// What a patrol does (signal or notify by the distance to the rangers, group structure,
    /// outcomes), for the learned policy beside random patrol and the sweep heuristic, or of traces.
    Analyze(cmd::analyze::Args),
    /// DDS Security: `keystore DIR` makes the keystore `gsg launch --secure DIR` runs on.
    #[command(subcommand)]
    Security(cmd::security::Command),
    /// Print the libtorch this binary is linked with.
    Doctor,
}

fn main() -> ExitCode {
    // SAFETY: the first statement of main, before any thread exists.
    unsafe { gsg_learn::pin_cpu_kernels() };
    // Library diagnostics (RustDDS, ros2-client) only when asked for: RUST_LOG=rustdds=warn.
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("off")).init();
    let cli = Cli::parse();
    // Commands whose output goes to a reader (`gsg bag dump | head`) end quietly when the reader
    // closes the pipe, as Unix tools do, instead of panicking in println!. Nodes and the launcher
    // keep Rust's default (SIGPIPE ignored): a closed socket there is an error to handle, not death.
    if !matches!(cli.command, Command::Node(_) | Command::Launch(_)) {
        // SAFETY: called once at start-up, before any thread is spawned.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    // One libtorch thread for every command that runs a network (the only place it is set; a
    // patrol training's `threads` config overrides it for that run): two cores, several
    // processes, and libtorch's default pool would have them spin against each other.
    gsg_learn::tch::set_num_threads(1);
    let result = match cli.command {
        Command::Scenario(a) => cmd::scenario::run(a),
        Command::Simulate(a) => cmd::simulate::run(a),
        Command::Train(a) => cmd::train::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Node(a) => cmd::node::run(a),
        Command::Launch(a) => cmd::launch::run(a),
        Command::Bag(a) => cmd::bag::run(a),
        Command::Render(a) => cmd::bag::render(a),
        Command::Analyze(a) => cmd::analyze::run(a),
        Command::Security(a) => cmd::security::run(a),
        Command::Doctor => cmd::doctor(),
    };
    gsg_nodes::cli::exit_code(result)
}

#[cfg(test)]
mod tests {
    /// clap's own checks of every command (unique names, valid defaults), which a release build
    /// skips.
    #[test]
    fn the_command_line_is_well_formed() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
