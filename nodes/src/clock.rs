//! The `clock` node: publishes the simulation time on `/clock` as `rosgraph_msgs/msg/Clock`.
//!
//! The contract §3 pitfall: ros2-client 0.12.1's spinner subscribes `/clock` itself with the type
//! `builtin_interfaces/msg/Time`, and a participant that also publishes `/clock` as
//! `rosgraph_msgs/msg/Clock` gets "inconsistent topic". So this node runs in its own process and
//! never creates a spinner (ros2-client creates its `/clock` topic only in `Node::spinner`): it
//! follows `/gsg/world/state` and republishes each state's stamp (one simulated second per step).
//! It still appears in `ros_discovery_info` (tests/peers/graph_peer.py lists it), but it has no
//! parameter services (those come with the spinner).

use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use gsg_msgs::ros2_client::{MessageTypeName, Name, NodeName, NodeOptions};
pub use gsg_msgs::std_types::Clock;
use gsg_msgs::{WorldState, qos, topics};

use crate::common::{log, set_label, stopping};

pub fn run() -> Result<()> {
    set_label("clock");
    let context = crate::common::new_context("clock")?;
    let mut node = context
        .new_node(NodeName::new(topics::NAMESPACE, "clock").map_err(|e| anyhow!("{e}"))?, NodeOptions::new())
        .map_err(|e| anyhow!("creating node clock: {e}"))?;
    let q = qos::reliable();
    let ws_topic = node
        .create_topic(&topics::name(topics::WORLD_STATE), <WorldState as gsg_msgs::RosMessage>::message_type_name(), &q)
        .map_err(|e| anyhow!("topic: {e}"))?;
    let states = node
        .create_subscription::<WorldState>(&ws_topic, Some(qos::typed::<WorldState>(q.clone())?))
        .map_err(|e| anyhow!("{e}"))?;
    let clock_topic = node
        .create_topic(
            &Name::new("/", "clock").map_err(|e| anyhow!("{e}"))?,
            MessageTypeName::new("rosgraph_msgs", "Clock"),
            &q,
        )
        .map_err(|e| anyhow!("topic /clock: {e}"))?;
    let clock = node
        .create_publisher::<Clock>(&clock_topic, Some(qos::typed::<Clock>(q)?))
        .map_err(|e| anyhow!("publisher /clock: {e}"))?;
    log("publishing /clock (rosgraph_msgs/msg/Clock) from /gsg/world/state stamps; no spinner");
    let mut stamps = Box::pin(states.async_stream());
    while !stopping() {
        let s = match crate::common::next_before(&mut stamps, Instant::now() + Duration::from_millis(100)) {
            Some(Ok((s, _))) => s,
            Some(Err(e)) => {
                log(&format!("undecodable sample on world/state: {e:?}"));
                continue;
            }
            None => continue,
        };
        match clock.publish(Clock { clock: s.header.stamp }) {
            Ok(()) => crate::common::count_published("/clock"),
            Err(e) => log(&format!("publishing /clock failed: {e:?}")),
        }
    }
    Ok(())
}
