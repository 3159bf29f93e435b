//! Misbehaving peers, for tests and demos of the nodes' input validation. Node `/gsg/injector`
//! follows `/gsg/world/state` and, at every step, publishes one well-formed but wrong `Action` on
//! `/gsg/<target>/action`; node `/gsg/garbler` publishes one malformed sample per step (truncated,
//! oversized, noise) on any topic under that topic's type name.

use std::time::{Duration, Instant};

use anyhow::Result;
use gsg_msgs::ros2_client::{Publisher, Subscription};
use gsg_msgs::{Action, Time, WorldState, topics};

use crate::common::{RosNode, drain, header, log, nap, set_label, stopping};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// `agent_id` of an agent the game does not have (`drone_99`).
    UnknownAgent,
    /// The current episode, but the previous step (`t - 1`; at `t = 0` the last episode's end).
    PastStep,
    /// The right sender and step, an action index no role has (200).
    BadIndex,
}

/// Calls `send` once for each new step of the world (not its end states) until it has sent
/// `count` or `timeout` passed; `send` returns `None` to skip a step. Returns how many were sent.
fn once_per_step(
    states: &Subscription<WorldState>,
    count: u32,
    timeout: Duration,
    mut send: impl FnMut(&WorldState) -> Option<std::result::Result<(), String>>,
) -> u32 {
    let deadline = Instant::now() + timeout;
    let (mut sent, mut errors, mut last) = (0u32, 0, None);
    while sent < count && Instant::now() < deadline && !stopping() {
        for s in drain(states, "world/state", &mut errors) {
            if s.done || last == Some((s.episode, s.t)) || sent >= count {
                continue;
            }
            last = Some((s.episode, s.t));
            match send(&s) {
                Some(Ok(())) => sent += 1,
                Some(Err(e)) => log(&format!("publish failed: {e}")),
                None => {}
            }
        }
        nap();
    }
    sent
}

/// Sends `count` bad actions (one per world step), then returns how many it sent. `name` is the
/// node's name (`injector`; a secured test names the enclave it poses as). `blind`: no world
/// state is read (a participant that may not read it): one action every 50 ms until `count`,
/// from the moment a reader of the target's action topic is matched (or, if none is within
/// `timeout`, none: a writer without matched readers puts nothing on the wire anyway).
pub fn run(name: &str, target: &str, fault: Fault, count: u32, timeout: Duration, blind: bool) -> Result<u32> {
    set_label("injector");
    let mut rn = RosNode::start(name)?;
    let out: Publisher<Action> = rn.publisher(&topics::action(target))?;
    if blind {
        let deadline = Instant::now() + timeout;
        while crate::common::readers_seen(&rn.node, &out, &topics::action(target)) == 0
            && Instant::now() < deadline
            && !stopping()
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        let mut sent = 0u32;
        while sent < count && Instant::now() < deadline && !stopping() {
            let msg =
                Action { header: header(Time::default()), episode: 0, t: sent, agent_id: target.into(), action: 200 };
            match out.publish(msg) {
                Ok(()) => sent += 1,
                Err(e) => log(&format!("publish failed: {e:?}")),
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        log(&format!("sent {sent} bad actions (blind) on /gsg/{target}/action"));
        return Ok(sent);
    }
    let states: Subscription<WorldState> = rn.subscription(topics::WORLD_STATE)?;
    let sent = once_per_step(&states, count, timeout, |s| {
        let (episode, t, agent_id, action) = match fault {
            Fault::UnknownAgent => (s.episode, s.t, "drone_99".to_string(), 0),
            Fault::PastStep if s.t > 0 => (s.episode, s.t - 1, target.to_string(), 4),
            // Episode 0, t 0 has no past step: wait for the next.
            Fault::PastStep if s.episode == 0 => return None,
            Fault::PastStep => (s.episode - 1, 0, target.to_string(), 4),
            Fault::BadIndex => (s.episode, s.t, target.to_string(), 200),
        };
        Some(
            out.publish(Action { header: header(s.header.stamp), episode, t, agent_id, action })
                .map_err(|e| format!("{e:?}")),
        )
    });
    log(&format!("sent {sent} bad actions ({fault:?}) on /gsg/{target}/action"));
    std::thread::sleep(Duration::from_millis(300));
    Ok(sent)
}

/// How a garbled sample is broken.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Garble {
    /// The first half of a well-formed sample's body.
    Truncated,
    /// A well-formed body whose first string length (the header's `frame_id`, at offset 8) claims
    /// about 2 GiB, followed by 4 KiB of filler.
    Oversized,
    /// 64 bytes of noise.
    Noise,
}

impl Garble {
    pub const ALL: [Garble; 3] = [Garble::Truncated, Garble::Oversized, Garble::Noise];

    /// The broken body (after the 4-byte encapsulation header) made from a well-formed `body`.
    pub fn apply(self, body: &[u8], k: u64) -> Vec<u8> {
        match self {
            Garble::Truncated => body[..(body.len() / 2).max(1).min(body.len())].to_vec(),
            Garble::Oversized => {
                let mut b = body.to_vec();
                b.resize(b.len().max(12), 0);
                b[8..12].copy_from_slice(&0x7fff_fff0u32.to_le_bytes());
                b.extend(std::iter::repeat_n(0xab, 4096));
                b
            }
            Garble::Noise => {
                let mut s = gsg_core::rng::RngKey::new(k, 0, 0, None, gsg_core::rng::Purpose::Custom(900)).stream();
                (0..64).map(|_| s.below(256) as u8).collect()
            }
        }
    }
}

/// Raw body bytes, written as they are: CDR writes a tuple of `u8` byte after byte (alignment 1),
/// so the publisher's payload is the encapsulation header followed by exactly these bytes.
#[derive(Debug)]
struct RawBody(Vec<u8>);

impl serde::Serialize for RawBody {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let mut t = s.serialize_tuple(self.0.len())?;
        for b in &self.0 {
            t.serialize_element(b)?;
        }
        t.end()
    }
}

/// The CDR body of a default sample of the gsg or standard type `ros_type` (`gsg_msgs/msg/Action`).
fn default_body(ros_type: &str) -> Option<Vec<u8>> {
    use gsg_msgs::RosMessage;
    use gsg_msgs::std_types::{Clock, MarkerArray, OccupancyGrid};
    use gsg_msgs::{AgentSensor, Deployment, EpisodeSummary, Notify, Signal, TeamState};
    macro_rules! by_type {
        ($($t:ty),*) => {
            $(if ros_type == <$t as RosMessage>::ROS_TYPE_NAME {
                return gsg_msgs::to_cdr(&<$t>::default()).ok().map(|b| b[4..].to_vec());
            })*
        };
    }
    by_type!(
        Action,
        AgentSensor,
        TeamState,
        Signal,
        Notify,
        WorldState,
        EpisodeSummary,
        Deployment,
        Clock,
        MarkerArray,
        OccupancyGrid
    );
    None
}

/// Publishes `count` malformed samples on `topic` (an absolute name, e.g. `/gsg/team/state`) under
/// its type `ros_type`, one per world step, cycling through [`Garble::ALL`]; returns how many it sent.
pub fn garble(topic: &str, ros_type: &str, count: u32, timeout: Duration) -> Result<u32> {
    set_label("garbler");
    let body = default_body(ros_type).ok_or_else(|| anyhow::anyhow!("no message type {ros_type:?}"))?;
    let (package, type_name) =
        ros_type.split_once("/msg/").ok_or_else(|| anyhow::anyhow!("{ros_type:?} is not a package/msg/Name type"))?;
    let (ns, base) =
        topic.rsplit_once('/').ok_or_else(|| anyhow::anyhow!("{topic:?} is not an absolute topic name"))?;
    let mut rn = RosNode::start("garbler")?;
    let states: Subscription<WorldState> = rn.subscription(topics::WORLD_STATE)?;
    let qos = gsg_msgs::qos::reliable();
    let topic_name = gsg_msgs::ros2_client::Name::new(if ns.is_empty() { "/" } else { ns }, base)
        .map_err(|e| anyhow::anyhow!("topic {topic}: {e}"))?;
    let t = rn
        .node
        .create_topic(&topic_name, gsg_msgs::ros2_client::MessageTypeName::new(package, type_name), &qos)
        .map_err(|e| anyhow::anyhow!("topic {topic}: {e}"))?;
    let out: Publisher<RawBody> =
        rn.node.create_publisher(&t, Some(qos)).map_err(|e| anyhow::anyhow!("publisher {topic}: {e}"))?;
    let mut k = 0u64;
    let sent = once_per_step(&states, count, timeout, |_| {
        let g = Garble::ALL[k as usize % Garble::ALL.len()];
        k += 1;
        Some(out.publish(RawBody(g.apply(&body, k - 1))).map_err(|e| format!("{e:?}")))
    });
    log(&format!("sent {sent} malformed samples on {topic} ({ros_type})"));
    std::thread::sleep(Duration::from_millis(300));
    Ok(sent)
}

/// What an eavesdropper heard on one topic.
#[derive(Debug, serde::Serialize)]
pub struct Heard {
    pub topic: String,
    /// Samples taken.
    pub samples: u64,
    /// Writers of the topic in this participant's discovery.
    pub writers_seen: usize,
    /// Why its reader could not be made (DDS Security refused it locally, say).
    pub refused: Option<String>,
}

/// An eavesdropper (tests of the secured graph): node `/gsg/<name>` subscribes to `wanted` (topics
/// the scenario's graph records; all of them when empty) for `listen`, then prints one JSON line
/// per topic ([`Heard`]). A reader DDS Security refuses is reported, not fatal.
pub fn listen(name: &str, game: &gsg_core::Game, wanted: &[String], listen: Duration) -> Result<Vec<Heard>> {
    set_label("listener");
    let mut rn = RosNode::start(name)?;
    let specs: Vec<gsg_bag::TopicSpec> = crate::recorder::recorded_topics(game)
        .into_iter()
        .filter(|s| wanted.is_empty() || wanted.iter().any(|w| w == &s.name))
        .collect();
    for w in wanted {
        if !specs.iter().any(|s| &s.name == w) {
            anyhow::bail!("--topic {w}: not a topic of this scenario's graph");
        }
    }
    let mut taps = Vec::new();
    let mut heard = Vec::new();
    for spec in &specs {
        match crate::tap::taps(&mut rn.node, std::slice::from_ref(spec), 100) {
            Ok(mut t) => taps.push((spec.name.clone(), t.remove(0))),
            Err(e) => heard.push(Heard {
                topic: spec.name.clone(),
                samples: 0,
                writers_seen: 0,
                refused: Some(format!("{e:#}")),
            }),
        }
    }
    let deadline = Instant::now() + listen;
    let mut counts = vec![0u64; taps.len()];
    while Instant::now() < deadline && !stopping() {
        for (k, (_, tap)) in taps.iter_mut().enumerate() {
            let (n, _) = tap.take(1000, &mut |_| Ok(()))?;
            counts[k] += n as u64;
        }
        nap();
    }
    for ((topic, _), samples) in taps.iter().zip(counts) {
        let writers_seen = rn.node.publisher_count(topic);
        heard.push(Heard { topic: topic.clone(), samples, writers_seen, refused: None });
    }
    for h in &heard {
        println!("heard {}", serde_json::to_string(h)?);
    }
    Ok(heard)
}
