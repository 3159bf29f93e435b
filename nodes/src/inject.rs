//! A misbehaving peer, for tests and demos of the world's input validation: node
//! `/gsg/injector` follows `/gsg/world/state` and, at every step, publishes one bad `Action` on
//! `/gsg/<target>/action`.

use std::time::{Duration, Instant};

use anyhow::Result;
use gsg_msgs::ros2_client::{Publisher, Subscription};
use gsg_msgs::{Action, WorldState, topics};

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

/// Sends `count` bad actions (one per world step), then returns how many it sent.
pub fn run(target: &str, fault: Fault, count: u32, timeout: Duration) -> Result<u32> {
    set_label("injector");
    let mut rn = RosNode::start("injector")?;
    let states: Subscription<WorldState> = rn.subscription(topics::WORLD_STATE)?;
    let out: Publisher<Action> = rn.publisher(&topics::action(target))?;
    let deadline = Instant::now() + timeout;
    let mut sent = 0;
    let mut errors = 0;
    let mut last = None;
    while sent < count && Instant::now() < deadline && !stopping() {
        for s in drain(&states, "world/state", &mut errors) {
            if s.done || last == Some((s.episode, s.t)) {
                continue;
            }
            last = Some((s.episode, s.t));
            let (episode, t, agent_id, action) = match fault {
                Fault::UnknownAgent => (s.episode, s.t, "drone_99".to_string(), 0),
                Fault::PastStep if s.t > 0 => (s.episode, s.t - 1, target.to_string(), 4),
                // Episode 0, t 0 has no past step: wait for the next.
                Fault::PastStep if s.episode == 0 => continue,
                Fault::PastStep => (s.episode - 1, 0, target.to_string(), 4),
                Fault::BadIndex => (s.episode, s.t, target.to_string(), 200),
            };
            let msg = Action { header: header(s.header.stamp), episode, t, agent_id, action };
            match out.publish(msg) {
                Ok(()) => sent += 1,
                Err(e) => log(&format!("publish failed: {e:?}")),
            }
        }
        nap();
    }
    log(&format!("sent {sent} bad actions ({fault:?}) on /gsg/{target}/action"));
    std::thread::sleep(Duration::from_millis(300));
    Ok(sent)
}
