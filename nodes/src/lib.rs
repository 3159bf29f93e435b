//! gsg-nodes: the ROS 2 runtime of gsg (contract §3). Every node is a ros2-client node on RustDDS
//! in namespace `/gsg`; the `gsg node ...` subcommands run them, one node per process, and
//! `gsg launch` starts the whole graph. See `docs/ros2.md`.
//!
//! This crate does not link libtorch: a defender's patrol network comes in through
//! [`cli::Networks`] from the `gsg` binary, and the light `gsg-node` binary runs every other node
//! (world, clock, attackers, recorder, bridge, the allocator with any allocation policy, random
//! patrol) at a fraction of the memory.
//!
//! - [`world`]: the `world` node. It owns the game core's `World`, asks the allocator for each
//!   episode's cells, runs the lockstep protocol, validates every message, and writes traces.
//! - [`agent`]: `drone_<i>`, `ranger_<i>` (observation from their own sensor and teammates'
//!   team states, a batch-1 policy forward) and `attacker_<i>` (the heuristic, with a score map
//!   that persists across episodes).
//! - [`allocator`]: the `allocator` node serving `/gsg/allocator/get_deployment`.
//! - [`recorder`]: the `recorder` node writing every `/gsg` topic and `/clock` to a rosbag2 bag
//!   (MCAP storage); [`replay`] publishes a recorded bag again.
//! - [`foxglove`]: a live bridge to Foxglove/Lichtblick (the role of foxglove_bridge): every
//!   recorded topic served on the Foxglove SDK's websocket server. [`tap`] feeds both.
//! - [`timing`]: per-step timestamps of every node (`GSG_STEP_TIMING=1`) and where a step's
//!   time goes (`gsg bench dds --phases`).
//!
//! Nothing here panics on network input: every message is checked and, when wrong, logged and
//! counted.

pub mod agent;
pub mod allocator;
pub mod auto_copies;
pub mod cli;
pub mod clock;
pub mod collect;
pub mod common;
pub mod foxglove;
pub mod inject;
pub mod netns;
pub mod observer;
pub mod pace;
pub mod plan;
pub mod protocol;
pub mod recorder;
pub mod relay;
pub mod replay;
pub mod ros_types;
pub mod security;
pub mod supervisor;
pub mod tap;
pub mod timing;
pub mod trace_file;
pub mod world;
