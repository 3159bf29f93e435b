//! Well-formed example values of every gsg message type, and their CDR payloads: what the round-trip
//! tests check and what the fuzz targets (tests/fuzz.rs) mutate.

use crate::builtin_interfaces::Time;
use crate::std_msgs::Header;
use crate::*;

pub(crate) fn header(k: i32) -> Header {
    Header { stamp: Time { sec: k, nanosec: 999_999_999 }, frame_id: "park".into() }
}

pub(crate) fn cell(r: u16, c: u16) -> Cell {
    Cell { row: r, col: c }
}

/// A value of every gsg type with every field set to something other than its default.
pub fn samples() -> (
    Cell,
    AgentSensor,
    TeamState,
    Action,
    Signal,
    Notify,
    WorldState,
    EpisodeSummary,
    GetDeployment_Request,
    GetDeployment_Response,
) {
    (
        cell(65535, 7),
        AgentSensor {
            header: header(1),
            seed: u64::MAX,
            episode: 7,
            t: 44,
            agent_id: "attacker_1".into(),
            position: cell(3, 4),
            detected: true,
            status: AgentSensor::STATUS_FLED,
            defender_allocation: vec![cell(0, 0), cell(1, 2), cell(14, 14)],
            episode_start: true,
            done: true,
        },
        TeamState {
            header: header(2),
            episode: 1,
            t: 2,
            agent_id: "ranger_1".into(),
            position: cell(5, 6),
            detected: true,
            last_comm: TeamState::COMM_NOTIFY,
        },
        Action { header: header(3), episode: 2, t: 3, agent_id: "drone_2".into(), action: 14 },
        Signal { header: header(4), episode: 3, t: 4, drone_id: "drone_0".into(), cell: cell(9, 9) },
        Notify { header: header(5), episode: 4, t: 5, drone_id: "drone_1".into(), cell: cell(8, 1) },
        WorldState {
            header: header(6),
            episode: 5,
            t: 6,
            drones: vec![cell(1, 1), cell(2, 2), cell(3, 3)],
            rangers: vec![cell(4, 4), cell(5, 5)],
            attackers: vec![cell(6, 6)],
            attacker_status: vec![AgentSensor::STATUS_FLEEING, 2],
            drone_detected: vec![true, false, true],
            drone_comm: vec![0, 1, 2],
            signal_seen: vec![false, true],
            team_reward: -0.75,
            defender_utility: 12.5,
            captures: 1,
            fled: 2,
            done: true,
            missing_actions: 3,
            rejected_messages: 4,
        },
        EpisodeSummary {
            header: header(7),
            episode: 6,
            steps: 45,
            defender_utility: -3.25,
            captures: 1,
            fled: 1,
            damage: 2.5e-3,
            missing_actions: 9,
            rejected_messages: 10,
        },
        GetDeployment_Request { side: GetDeployment_Request::SIDE_ATTACKER, episode: 8, seed: 1234 },
        GetDeployment_Response {
            ok: true,
            message: "δ ok".into(),
            agent_ids: vec!["drone_0".into(), "ranger_0".into()],
            cells: vec![cell(1, 0), cell(0, 1)],
        },
    )
}

/// `(ROS type name, CDR payload)` of every recorded type and both service messages: the populated
/// [`samples`], and a default value of each standard type gsg publishes.
pub fn payloads() -> Vec<(&'static str, Vec<u8>)> {
    fn p<T: RosMessage>(v: &T) -> (&'static str, Vec<u8>) {
        (T::ROS_TYPE_NAME, to_cdr(v).expect("every example serializes"))
    }
    let (_, sensor, team, action, signal, notify, world, summary, request, response) = samples();
    let deployment = Deployment {
        header: header(8),
        episode: 9,
        seed: 10,
        source: "uniform".into(),
        agent_ids: vec!["drone_0".into(), "ranger_0".into(), "attacker_0".into()],
        cells: vec![cell(1, 2), cell(3, 4), cell(5, 6)],
    };
    let grid = std_types::OccupancyGrid { data: vec![1, -1, 100], ..Default::default() };
    vec![
        p(&sensor),
        p(&team),
        p(&action),
        p(&signal),
        p(&notify),
        p(&world),
        p(&summary),
        p(&deployment),
        p(&request),
        p(&response),
        p(&grid),
        p(&std_types::MarkerArray { markers: vec![Default::default(), Default::default()] }),
        p(&std_types::Clock::default()),
    ]
}
