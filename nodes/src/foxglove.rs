//! The `foxglove` node: a live view without ROS, the role foxglove_bridge plays for ROS users.
//! It subscribes to every topic the recorder records (the same [`crate::tap`]s) and serves each
//! on the Foxglove SDK's websocket server (`ws://HOST:PORT`, Foxglove's websocket protocol) as a
//! channel with message encoding `cdr` and its `ros2msg` schema (the schema text a bag carries), so
//! the Foxglove or Lichtblick app — or Foxglove's web build — decodes them as it decodes a bag.
//!
//! Latched topics (the map, the deployment) are sent once by their publishers: the bridge keeps
//! the last message of each and sends it again whenever a client subscribes, so a viewer that
//! connects mid-run still draws the park. Log times are the bridge's wall clock at receipt.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{Result, anyhow};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{ChannelBuilder, ChannelId, PartialMetadata, RawChannel, Schema, WebSocketServer};
use gsg_bag::TopicSpec;
use gsg_core::Game;
use gsg_msgs::ros2_client::{NodeName, NodeOptions};
use gsg_msgs::topics;

use crate::common::{log, set_label, stopping};

pub struct FoxgloveConfig {
    pub game: Arc<Game>,
    /// The address the websocket server binds (`127.0.0.1`: this host only; `0.0.0.0`: every interface).
    pub host: String,
    /// Its port; 0 picks a free one (printed).
    pub port: u16,
}

/// How a topic is offered to Foxglove clients.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgedChannel {
    pub topic: String,
    pub message_encoding: &'static str,
    pub schema_name: String,
    pub schema_encoding: &'static str,
    pub schema: String,
    /// Sent again to each new subscriber (the publisher offers transient local).
    pub latched: bool,
}

/// Every topic the bridge serves for `game`: exactly the recorded ones, with their bag schemas.
pub fn bridged_channels(game: &Game) -> Vec<BridgedChannel> {
    crate::recorder::recorded_topics(game).iter().map(channel_of).collect()
}

fn channel_of(spec: &TopicSpec) -> BridgedChannel {
    BridgedChannel {
        topic: spec.name.clone(),
        message_encoding: "cdr",
        schema_name: spec.ros_type.clone(),
        schema_encoding: "ros2msg",
        schema: spec.schema.clone(),
        latched: spec.qos.transient_local,
    }
}

fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// A latched channel and its last message (none before the publisher's first).
type LatchedChannel = (Arc<RawChannel>, Option<Vec<u8>>);

/// The last message of each latched channel, sent again on every subscribe.
#[derive(Default)]
struct Latched {
    last: Mutex<HashMap<ChannelId, LatchedChannel>>,
}

impl ServerListener for Latched {
    fn on_subscribe(&self, _client: Client, channel: ChannelView) {
        let last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((ch, Some(bytes))) = last.get(&channel.id()) {
            ch.log_with_meta(bytes, PartialMetadata { log_time: Some(now_ns()) });
        }
    }
}

pub fn run(cfg: FoxgloveConfig) -> Result<()> {
    set_label("foxglove");
    let context = crate::common::new_context("foxglove")?;
    let node_name = NodeName::new(topics::NAMESPACE, "foxglove").map_err(|e| anyhow!("{e}"))?;
    let mut node =
        context.new_node(node_name, NodeOptions::new()).map_err(|e| anyhow!("creating node foxglove: {e}"))?;
    let specs = crate::recorder::recorded_topics(&cfg.game);
    let mut taps = crate::tap::taps(&mut node, &specs, 100)?;
    let latched = Arc::new(Latched::default());
    let mut channels = Vec::new();
    for c in specs.iter().map(channel_of) {
        let ch = ChannelBuilder::new(&c.topic)
            .message_encoding(c.message_encoding)
            .schema(Schema::new(c.schema_name.clone(), c.schema_encoding, c.schema.clone().into_bytes()))
            .build_raw()
            .map_err(|e| anyhow!("foxglove channel {}: {e}", c.topic))?;
        if c.latched {
            latched.last.lock().unwrap_or_else(|e| e.into_inner()).insert(ch.id(), (ch.clone(), None));
        }
        channels.push((ch, c.latched));
    }
    let server = WebSocketServer::new()
        .name("gsg")
        .bind(cfg.host.clone(), cfg.port)
        .listener(latched.clone())
        .start_blocking()
        .map_err(|e| anyhow!("foxglove websocket server on {}:{}: {e}", cfg.host, cfg.port))?;
    let url = format!("ws://{}:{}", cfg.host, server.port());
    crate::protocol::emit(
        crate::protocol::FOXGLOVE,
        &serde_json::json!({"url": url, "channels": channels.len()}).to_string(),
    );
    log(&format!("serving {} topics to Foxglove on {url}", channels.len()));
    while !stopping() {
        let mut got = 0;
        for (t, (ch, is_latched)) in taps.iter_mut().zip(&channels) {
            let (n, _) = t.take(100, &mut |bytes| {
                ch.log_with_meta(bytes, PartialMetadata { log_time: Some(now_ns()) });
                if *is_latched {
                    let mut last = latched.last.lock().unwrap_or_else(|e| e.into_inner());
                    if let Some(entry) = last.get_mut(&ch.id()) {
                        entry.1 = Some(bytes.to_vec());
                    }
                }
                Ok(())
            })?;
            got += n;
        }
        if got == 0 {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    server.stop().wait_blocking();
    let errors: u64 = taps.iter().map(|t| t.errors()).sum();
    log(&format!("stopped ({errors} undecodable samples dropped)"));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bridge offers every recorded topic, CDR with the bag's ros2msg schema, and latches
    /// exactly the transient-local ones (map and deployment).
    #[test]
    fn every_recorded_topic_is_bridged_with_its_bag_schema() {
        let game =
            gsg_core::Game::new(gsg_core::Scenario::preset("ms-10").unwrap(), gsg_core::DensityMap::random(10, 0))
                .unwrap();
        let specs = crate::recorder::recorded_topics(&game);
        let ch = bridged_channels(&game);
        assert_eq!(ch.len(), specs.len());
        for (c, s) in ch.iter().zip(&specs) {
            assert_eq!((c.topic.as_str(), c.schema_name.as_str()), (s.name.as_str(), s.ros_type.as_str()));
            assert_eq!((c.message_encoding, c.schema_encoding), ("cdr", "ros2msg"));
            assert_eq!(c.schema, s.schema, "{}: the bag's schema text", c.topic);
            assert!(!c.schema.is_empty(), "{}", c.topic);
        }
        let latched: Vec<&str> = ch.iter().filter(|c| c.latched).map(|c| c.topic.as_str()).collect();
        assert_eq!(latched, ["/gsg/map", "/gsg/deployment"]);
        assert!(ch.iter().any(|c| c.topic == "/gsg/drone_1/action"), "per-agent topics of ms-10's agents");
    }
}
