//! `ping`: the Rust half of the wire smoke test (tests/peers/wire_smoke.sh).
//!
//! A real ros2-client node `/gsg/ping` that, a few times per second, publishes a
//! `gsg_msgs/msg/WorldState` on `/gsg/world/state` and a `gsg_msgs/msg/Action` on
//! `/gsg/drone_0/action`, subscribes `/gsg/team/state` (`gsg_msgs/msg/TeamState`) and prints what it
//! receives. The peer `tests/peers/pong.py` (Eclipse Cyclone DDS, Python) does the opposite.
//!
//! Exits 0 when, by the end of the run, it decoded at least one TeamState with exactly the content
//! pong sends; 1 otherwise. Every message is printed as one line starting `PING`.
//!
//! Usage: `cargo run -p gsg-msgs --example ping -- [SECONDS]` (default 10). Domain: `ROS_DOMAIN_ID`
//! (default 0). Run it only inside a private network namespace (see wire_smoke.sh).

use std::process::ExitCode;
use std::time::{Duration, Instant};

use gsg_msgs::ros2_client::{Context, ContextOptions, NodeName, NodeOptions};
use gsg_msgs::{Action, Cell, Header, RosMessage, TeamState, Time, WorldState, qos, topics};

/// What pong publishes (tests/peers/pong.py, `team_state`), but `t` and the stamp.
fn expected_team_state(t: u32) -> TeamState {
    TeamState {
        header: Header { stamp: Time { sec: t as i32, nanosec: 250_000_000 }, frame_id: "park".into() },
        episode: 42,
        t,
        agent_id: "drone_1".into(),
        position: Cell { row: 3, col: 4 },
        detected: true,
        last_comm: TeamState::COMM_NOTIFY,
    }
}

/// What pong checks (tests/peers/pong.py, `expected_world_state`).
fn world_state(seq: u32) -> WorldState {
    let c = |row, col| Cell { row, col };
    WorldState {
        header: Header { stamp: Time { sec: seq as i32, nanosec: 500_000_000 }, frame_id: "park".into() },
        episode: 42,
        t: seq,
        drones: vec![c(1, 2), c(3, 4), c(5, 6)],
        rangers: vec![c(7, 8), c(9, 10)],
        attackers: vec![c(11, 12)],
        attacker_status: vec![gsg_msgs::AgentSensor::STATUS_FLEEING],
        drone_detected: vec![true, false, true],
        drone_comm: vec![TeamState::COMM_SIGNAL, TeamState::COMM_NOTIFY, TeamState::COMM_NONE],
        signal_seen: vec![true],
        team_reward: -0.5,
        defender_utility: 2.25,
        captures: 1,
        fled: 0,
        done: false,
        missing_actions: 3,
        rejected_messages: 4,
    }
}

/// What pong checks (tests/peers/pong.py, `expected_action`).
fn action(seq: u32) -> Action {
    Action {
        header: Header { stamp: Time { sec: seq as i32, nanosec: 500_000_000 }, frame_id: "park".into() },
        episode: 42,
        t: seq,
        agent_id: "drone_0".into(),
        action: 13, // move 4 (stay) * 3 + comm 1 (notify)
    }
}

fn run(seconds: f64) -> Result<bool, String> {
    let domain: u16 = match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) => v.parse().map_err(|e| format!("ROS_DOMAIN_ID={v:?}: {e}"))?,
        Err(_) => 0,
    };
    let context =
        Context::with_options(ContextOptions::new().domain_id(domain)).map_err(|e| format!("context: {e}"))?;
    let mut node = context
        .new_node(NodeName::new(topics::NAMESPACE, "ping").map_err(|e| format!("{e}"))?, NodeOptions::new())
        .map_err(|e| format!("node: {e}"))?;
    // The spinner does the node's background work (ROS graph discovery, parameters); it runs
    // until stop_spinner().
    let spinner = node.spinner().map_err(|e| format!("spinner: {e}"))?;
    let spin_thread = std::thread::spawn(move || futures::executor::block_on(spinner.spin()));

    let qos = qos::reliable();
    let ws_topic = node
        .create_topic(&topics::name(topics::WORLD_STATE), WorldState::message_type_name(), &qos)
        .map_err(|e| format!("topic: {e}"))?;
    let action_topic = node
        .create_topic(&topics::name(&topics::action("drone_0")), Action::message_type_name(), &qos)
        .map_err(|e| format!("topic: {e}"))?;
    let team_topic = node
        .create_topic(&topics::name(topics::TEAM_STATE), TeamState::message_type_name(), &qos)
        .map_err(|e| format!("topic: {e}"))?;
    let ws_pub =
        node.create_publisher::<WorldState>(&ws_topic, Some(qos.clone())).map_err(|e| format!("publisher: {e}"))?;
    let action_pub =
        node.create_publisher::<Action>(&action_topic, Some(qos.clone())).map_err(|e| format!("publisher: {e}"))?;
    let team_sub = node
        .create_subscription::<TeamState>(&team_topic, Some(qos.clone()))
        .map_err(|e| format!("subscription: {e}"))?;
    println!(
        "PING node {} publishing rt/gsg/world/state ({}) and rt/gsg/drone_0/action ({}), subscribed rt/gsg/team/state ({})",
        node.fully_qualified_name(),
        WorldState::DDS_TYPE_NAME,
        Action::DDS_TYPE_NAME,
        TeamState::DDS_TYPE_NAME
    );

    let start = Instant::now();
    let end = start + Duration::from_secs_f64(seconds);
    let period = Duration::from_millis(250);
    let mut next_pub = start;
    let (mut seq, mut good, mut bad) = (0u32, 0u32, 0u32);
    while Instant::now() < end {
        if Instant::now() >= next_pub {
            next_pub += period;
            if let Err(e) = ws_pub.publish(world_state(seq)) {
                println!("PING publish error (world state): {e:?}");
            }
            if let Err(e) = action_pub.publish(action(seq)) {
                println!("PING publish error (action): {e:?}");
            }
            seq += 1;
        }
        loop {
            match team_sub.take() {
                Ok(Some((msg, info))) => {
                    let ok = msg == expected_team_state(msg.t);
                    if ok {
                        good += 1
                    } else {
                        bad += 1
                    }
                    println!(
                        "PING received TeamState ({}) from gid {:?}, seq {}: {msg:?}",
                        if ok { "as expected" } else { "UNEXPECTED CONTENT" },
                        info.publisher_gid(),
                        info.sequence_number()
                    );
                }
                Ok(None) => break,
                Err(e) => {
                    bad += 1;
                    println!("PING read error (team state): {e:?}");
                    break;
                }
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    println!(
        "PING summary: published {seq} world states and {seq} actions; decoded {good} expected team states, {bad} bad"
    );
    node.stop_spinner();
    drop((ws_pub, action_pub, team_sub));
    let _ = spin_thread.join();
    drop(node);
    Ok(good > 0 && bad == 0)
}

fn main() -> ExitCode {
    let seconds = match std::env::args().nth(1) {
        None => 10.0,
        Some(s) => match s.parse::<f64>() {
            Ok(v) if v > 0.0 => v,
            _ => {
                eprintln!("usage: ping [SECONDS]");
                return ExitCode::from(2);
            }
        },
    };
    match run(seconds) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("PING error: {e}");
            ExitCode::FAILURE
        }
    }
}
