//! The `recorder` node: subscribes to every `/gsg` topic and `/clock` and writes a rosbag2 bag
//! (MCAP storage) with `gsg-bag`, like `ros2 bag record -s mcap`.
//!
//! It has no spinner, for the same reason as the clock node: ros2-client's spinner subscribes
//! `/clock` as `builtin_interfaces/msg/Time`, which would clash with recording `/clock` as
//! `rosgraph_msgs/msg/Clock`. Messages come through [`crate::tap`] (taken typed, re-serialized to
//! the CDR bytes that were sent). Subscriptions keep up to 1000 samples per topic,
//! so a slow disk does not drop messages; the bag's chunk is flushed at every episode's end, so a
//! `kill -9` loses at most the episode in progress. SIGINT/SIGTERM: drain what is waiting, then
//! finish the file (summary, `metadata.yaml`).

use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context as _, Result, anyhow};
use gsg_bag::{BagWriter, QosSpec, TopicSpec};
use gsg_core::Game;
use gsg_msgs::ros2_client::{NodeName, NodeOptions};
use gsg_msgs::std_types::{Clock, MarkerArray, OccupancyGrid};
use gsg_msgs::{Action, AgentSensor, Deployment, EpisodeSummary, Notify, Signal, TeamState, WorldState, topics};

use crate::common::{log, set_label, stopping};

pub struct RecorderConfig {
    pub game: std::sync::Arc<Game>,
    pub out: PathBuf,
    /// Stop by itself after this many episode summaries (the launcher's run length).
    pub episodes: Option<u64>,
}

/// Every topic the runtime publishes for `game`, with its offered QoS: world state, team state,
/// signal, notify, episode summary, map and deployment (latched), markers, `/clock`, and every agent's sensor
/// and action.
pub fn recorded_topics(game: &Game) -> Vec<TopicSpec> {
    let g = |rel: &str| format!("{}/{rel}", topics::NAMESPACE);
    let mut out = vec![
        TopicSpec::of::<WorldState>(&g(topics::WORLD_STATE), QosSpec::RELIABLE),
        TopicSpec::of::<EpisodeSummary>(&g(topics::EPISODE_SUMMARY), QosSpec::RELIABLE),
        TopicSpec::of::<TeamState>(&g(topics::TEAM_STATE), QosSpec::RELIABLE),
        TopicSpec::of::<Signal>(&g(topics::DRONES_SIGNAL), QosSpec::RELIABLE),
        TopicSpec::of::<Notify>(&g(topics::DRONES_NOTIFY), QosSpec::RELIABLE),
        TopicSpec::of::<OccupancyGrid>(&g("map"), QosSpec::LATCHED),
        TopicSpec::of::<Deployment>(&g(topics::DEPLOYMENT), QosSpec::LATCHED),
        TopicSpec::of::<MarkerArray>(&g("markers"), QosSpec::RELIABLE),
        TopicSpec::of::<Clock>("/clock", QosSpec::RELIABLE),
    ];
    for id in game.agent_ids() {
        let name = id.to_string();
        out.push(TopicSpec::of::<AgentSensor>(&g(&topics::sensor(&name)), QosSpec::RELIABLE));
        out.push(TopicSpec::of::<Action>(&g(&topics::action(&name)), QosSpec::RELIABLE));
    }
    out
}

/// Wall-clock nanoseconds since the epoch (rosbag2 stamps receive times this way).
fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

pub fn run(cfg: RecorderConfig) -> Result<()> {
    set_label("recorder");
    let context = crate::common::new_context("recorder")?;
    let node_name = NodeName::new(topics::NAMESPACE, "recorder").map_err(|e| anyhow!("{e}"))?;
    let mut node =
        context.new_node(node_name, NodeOptions::new()).map_err(|e| anyhow!("creating node recorder: {e}"))?;
    let specs = recorded_topics(&cfg.game);
    let mut bag = BagWriter::create(&cfg.out, &specs).with_context(|| format!("creating bag {}", cfg.out.display()))?;
    // Deep history so nothing is dropped while the disk is slow.
    let mut taps = crate::tap::taps(&mut node, &specs, 1000)?;
    let index: Vec<usize> = specs
        .iter()
        .map(|s| bag.topic_index(&s.name).ok_or_else(|| anyhow!("{} is not in the bag", s.name)))
        .collect::<Result<_>>()?;
    log(&format!("recording {} topics into {}", specs.len(), cfg.out.display()));
    let mut summaries = 0u64;
    let mut stop_at: Option<Instant> = None;
    loop {
        let mut got = 0;
        for (t, &i) in taps.iter_mut().zip(&index) {
            let (n, summary) = t.take(1000, &mut |bytes| {
                let t = now_ns();
                bag.write(i, t, t, bytes).map_err(Into::into)
            })?;
            got += n;
            if summary {
                summaries += 1;
                // Each finished episode is on disk before the next begins.
                bag.flush()?;
                if cfg.episodes.is_some_and(|e| summaries >= e) && stop_at.is_none() {
                    stop_at = Some(Instant::now() + Duration::from_millis(500));
                }
            }
        }
        if stopping() && stop_at.is_none() {
            // Drain what is still in flight, then finish.
            stop_at = Some(Instant::now() + Duration::from_millis(300));
        }
        if let Some(at) = stop_at
            && Instant::now() >= at
            && got == 0
        {
            break;
        }
        if got == 0 {
            // Off the lockstep's path: a longer nap leaves the cores to the protocol (the reader
            // caches hold far more than a millisecond of the graph's traffic; nothing is lost).
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let counts = bag.counts();
    let dir = bag.finish().with_context(|| format!("finishing bag {}", cfg.out.display()))?;
    let total: u64 = counts.iter().map(|c| c.1).sum();
    let per_topic: serde_json::Map<String, serde_json::Value> =
        counts.into_iter().map(|(k, v)| (k, serde_json::Value::from(v))).collect();
    crate::protocol::emit(
        crate::protocol::RECORDED,
        &serde_json::json!({"bag": dir.display().to_string(), "messages": total, "topics": per_topic}).to_string(),
    );
    log(&format!("bag written: {} ({total} messages, {summaries} episodes)", dir.display()));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every recorded topic's type is one the recorder can decode (gsg_msgs::with_recorded_type!),
    /// the dispatch names exactly those types, and each topic's hash is its type's.
    #[test]
    fn every_recorded_topic_has_a_decodable_type_and_its_hash() {
        let game =
            gsg_core::Game::new(gsg_core::Scenario::preset("mr-10").unwrap(), gsg_core::DensityMap::random(10, 0))
                .unwrap();
        let specs = recorded_topics(&game);
        assert_eq!(specs.len(), 9 + 2 * 7, "9 shared topics, a sensor and an action per agent");
        let mut types = std::collections::BTreeSet::new();
        for s in &specs {
            let named =
                gsg_msgs::with_recorded_type!(s.ros_type.as_str(), |T| <T as gsg_msgs::RosMessage>::ROS_TYPE_NAME);
            assert_eq!(named, Some(s.ros_type.as_str()), "{}", s.name);
            assert_eq!(s.type_hash, gsg_msgs::rihs01::type_hash(&s.ros_type).unwrap(), "{}", s.name);
            types.insert(s.ros_type.clone());
        }
        assert_eq!(types.len(), 11, "{types:?}");
        assert_eq!(
            gsg_msgs::with_recorded_type!("std_msgs/msg/String", |T| <T as gsg_msgs::RosMessage>::ROS_TYPE_NAME),
            None
        );
    }
}
