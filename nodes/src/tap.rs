//! Taps: one subscription per topic, each message taken typed and re-serialized with the CDR code
//! ros2-client uses (the bytes that were sent). The recorder writes them to a bag, the Foxglove
//! bridge forwards them to its websocket clients.

use anyhow::{Result, anyhow};
use gsg_bag::TopicSpec;
use gsg_msgs::ros2_client::qos::{Durability, History};
use gsg_msgs::ros2_client::{Name, Node, Subscription};
use gsg_msgs::{EpisodeSummary, RosMessage, qos};

use crate::common::log;

/// One subscribed topic.
pub trait Tap {
    /// Takes up to `max` waiting messages, handing each one's CDR bytes to `sink`; returns how many
    /// it took and whether one was an episode summary.
    fn take(&mut self, max: usize, sink: &mut dyn FnMut(&[u8]) -> Result<()>) -> Result<(usize, bool)>;
    /// Samples that did not decode as the topic's type (logged, never forwarded).
    fn errors(&self) -> u64;
}

struct TypedTap<M: RosMessage> {
    sub: Subscription<M>,
    name: String,
    is_summary: bool,
    errors: u64,
}

impl<M> Tap for TypedTap<M>
where
    M: RosMessage + serde::Serialize + serde::de::DeserializeOwned,
{
    fn take(&mut self, max: usize, sink: &mut dyn FnMut(&[u8]) -> Result<()>) -> Result<(usize, bool)> {
        let mut n = 0;
        for _ in 0..max {
            match self.sub.take() {
                Ok(Some((m, _))) => {
                    let bytes =
                        gsg_msgs::to_cdr(&m).map_err(|e| anyhow!("re-serializing a {}: {e}", M::ROS_TYPE_NAME))?;
                    sink(&bytes)?;
                    n += 1;
                }
                Ok(None) => break,
                Err(e) => {
                    self.errors += 1;
                    log(&format!("undecodable sample on {} (dropped): {e:?}", self.name));
                    break;
                }
            }
        }
        Ok((n, n > 0 && self.is_summary))
    }

    fn errors(&self) -> u64 {
        self.errors
    }
}

/// A tap of `spec`'s topic with history `depth`: reliable, and transient local where the
/// publisher offers it (the map, the deployment), so a late joiner still gets them.
pub fn tap<M>(node: &mut Node, spec: &TopicSpec, depth: usize) -> Result<Box<dyn Tap>>
where
    M: RosMessage + serde::Serialize + serde::de::DeserializeOwned,
{
    let name = Name::parse(&spec.name).map_err(|e| anyhow!("topic name {}: {e:?}", spec.name))?;
    let mut q = qos::reliable().history(History::KeepLast { depth });
    if spec.qos.transient_local {
        q = q.durability(Durability::TransientLocal);
    }
    let topic =
        node.create_topic(&name, M::message_type_name(), &q).map_err(|e| anyhow!("topic {}: {e}", spec.name))?;
    let sub = node
        .create_subscription::<M>(&topic, Some(gsg_msgs::qos::typed::<M>(q)?))
        .map_err(|e| anyhow!("subscription {}: {e}", spec.name))?;
    Ok(Box::new(TypedTap::<M> {
        sub,
        name: spec.name.clone(),
        is_summary: M::ROS_TYPE_NAME == EpisodeSummary::ROS_TYPE_NAME,
        errors: 0,
    }))
}

/// A tap for each of `specs` (every type `gsg_msgs::with_recorded_type!` knows).
pub fn taps(node: &mut Node, specs: &[TopicSpec], depth: usize) -> Result<Vec<Box<dyn Tap>>> {
    specs
        .iter()
        .map(|spec| {
            gsg_msgs::with_recorded_type!(spec.ros_type.as_str(), |T| tap::<T>(node, spec, depth))
                .ok_or_else(|| anyhow!("no tap for type {}", spec.ros_type))?
        })
        .collect()
}
