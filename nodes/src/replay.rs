//! `gsg bag replay`: publishes a recorded bag again over DDS, like `ros2 bag play`, so that
//! dashboards (and `ros2 topic echo`) can watch a recorded patrol.
//!
//! One node `/gsg/replay` without a spinner (it may publish `/clock` as `rosgraph_msgs/msg/Clock`,
//! see the clock node). Messages go out in the bag's order, spaced by their recorded receive times
//! divided by `rate`. Each payload is decoded as its type and published typed, so a payload that
//! does not decode is reported (topic and index) and skipped, never sent as garbage. Publishers
//! keep 1000 samples so bursts are not overwritten before reliable delivery.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, anyhow, bail};
use gsg_msgs::ros2_client::qos::{Durability, History};
use gsg_msgs::ros2_client::{Name, Node, NodeName, NodeOptions, Publisher};
use gsg_msgs::{RosMessage, qos, topics};

use crate::common::{count_published, log, set_label, stopping};

pub struct ReplayConfig {
    pub bag: PathBuf,
    /// Playback speed (2.0: twice as fast); at most 1000.
    pub rate: f64,
    /// How long to wait for a subscriber on every recorded topic before starting (it starts anyway
    /// when the time is up).
    pub wait_for_subscribers: Duration,
}

type Send = Box<dyn Fn(&[u8]) -> Result<()>>;

fn publisher<M>(node: &mut Node, name: &str, latched: bool) -> Result<Send>
where
    M: RosMessage + serde::Serialize + serde::de::DeserializeOwned,
{
    let ros_name = Name::parse(name).map_err(|e| anyhow!("topic name {name}: {e:?}"))?;
    let mut q = qos::reliable().history(History::KeepLast { depth: 1000 });
    if latched {
        q = q.durability(Durability::TransientLocal);
    }
    let topic = node.create_topic(&ros_name, M::message_type_name(), &q).map_err(|e| anyhow!("topic {name}: {e}"))?;
    let p: Publisher<M> =
        node.create_publisher::<M>(&topic, Some(qos::typed::<M>(q)?)).map_err(|e| anyhow!("publisher {name}: {e}"))?;
    let name = name.to_string();
    Ok(Box::new(move |bytes: &[u8]| {
        let m: M = gsg_msgs::from_cdr(bytes).map_err(|e| anyhow!("not a valid {} payload: {e}", M::ROS_TYPE_NAME))?;
        p.publish(m).map_err(|e| anyhow!("publishing on {name}: {e:?}"))?;
        count_published(&name);
        Ok(())
    }))
}

pub fn run(cfg: ReplayConfig) -> Result<()> {
    set_label("replay");
    if !(cfg.rate > 0.0 && cfg.rate <= 1000.0) {
        bail!("--rate {} is out of range (0, 1000]", cfg.rate);
    }
    let bag = gsg_bag::read_bag(&cfg.bag).with_context(|| format!("reading bag {}", cfg.bag.display()))?;
    let context = crate::common::new_context("replay")?;
    let node_name = NodeName::new(topics::NAMESPACE, "replay").map_err(|e| anyhow!("{e}"))?;
    let mut node = context.new_node(node_name, NodeOptions::new()).map_err(|e| anyhow!("creating node replay: {e}"))?;
    let mut sends: Vec<Option<Send>> = Vec::new();
    for t in &bag.topics {
        let latched = t.qos_yaml.contains("transient_local");
        let s =
            match gsg_msgs::with_recorded_type!(t.ros_type.as_str(), |T| publisher::<T>(&mut node, &t.name, latched)) {
                Some(p) => Some(p?),
                None => {
                    log(&format!("{}: type {} is not one gsg publishes; its messages are skipped", t.name, t.ros_type));
                    None
                }
            };
        sends.push(s);
    }
    // Wait for subscribers (discovered readers) on every topic that has messages.
    let deadline = Instant::now() + cfg.wait_for_subscribers;
    loop {
        let missing: Vec<&str> = bag
            .topics
            .iter()
            .filter(|t| t.count > 0 && node.subscription_count(&t.name) == 0)
            .map(|t| t.name.as_str())
            .collect();
        if missing.is_empty() || Instant::now() >= deadline || stopping() {
            if !missing.is_empty() {
                log(&format!("starting with no subscriber yet on {} topic(s), e.g. {}", missing.len(), missing[0]));
            }
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // Matching follows discovery; give it a moment.
    std::thread::sleep(Duration::from_millis(500));
    log(&format!("replaying {} messages of {} at rate {}", bag.messages.len(), cfg.bag.display(), cfg.rate));
    let t0 = bag.messages.first().map(|m| m.log_time).unwrap_or(0);
    let start = Instant::now();
    let mut skipped = 0u64;
    for (i, m) in bag.messages.iter().enumerate() {
        if stopping() {
            log("stopped");
            break;
        }
        let offset = Duration::from_nanos(((m.log_time.saturating_sub(t0)) as f64 / cfg.rate) as u64);
        if let Some(wait) = (start + offset).checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        if let Some(send) = &sends[m.topic]
            && let Err(e) = send(&m.data)
        {
            skipped += 1;
            log(&format!("message {i} on {}: {e:#} (skipped)", bag.topics[m.topic].name));
        }
    }
    // Reliable delivery of the last samples before the node goes.
    std::thread::sleep(Duration::from_millis(700));
    if skipped > 0 {
        log(&format!("{skipped} message(s) skipped"));
    }
    Ok(())
}
