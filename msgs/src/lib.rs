//! `gsg_msgs`: the wire types of the gsg ROS 2 runtime.
//!
//! The `.msg` and `.srv` files in this crate's `msg/` and `srv/` folders are the one source of
//! truth: they are the ROS 2 interface package `gsg_msgs` (built by colcon in a ROS 2 install), and
//! `build.rs` generates the Rust types below from them ([`msg`], [`srv`]); the Python test peers
//! (`tests/peers/msggen.py`) generate theirs from the same files.
//!
//! Every type is a plain struct whose fields are in file order, with serde derives, so that
//! ros2-client / RustDDS put it on the wire as (XCDR1, little endian) CDR, exactly what a ROS 2 node
//! of the same type sends. [`RosMessage`] gives each type's ROS and DDS names and its definition
//! text; [`RosService`] does the same for services. [`to_cdr`] / [`from_cdr`] encode and decode a
//! serialized payload (with its 4-byte encapsulation header) using RustDDS's own CDR code.
//!
//! Topics and nodes (contract §3): every node is in namespace `/gsg`; topics `world/state`
//! ([`msg::WorldState`]), `<agent_id>/sensor` ([`msg::AgentSensor`]), `<agent_id>/action`
//! ([`msg::Action`]), `team/state` ([`msg::TeamState`]), `drones/signal` ([`msg::Signal`]),
//! `drones/notify` ([`msg::Notify`]), `episode/summary` ([`msg::EpisodeSummary`]), `deployment`
//! ([`msg::Deployment`], transient local); service
//! `allocator/get_deployment` ([`srv::GetDeployment`]). [`topics`] names them.

pub mod examples;
pub mod idl;
pub mod rihs01;
pub mod std_types;

pub use ros2_client;

/// `builtin_interfaces` (the subset gsg uses), hand-written.
pub mod builtin_interfaces {
    use serde::{Deserialize, Serialize};

    /// `builtin_interfaces/msg/Time`: a ROS time (seconds and nanoseconds, `nanosec < 1e9`).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize)]
    pub struct Time {
        /// `int32`: the seconds component.
        pub sec: i32,
        /// `uint32`: the nanoseconds component, `[0, 1e9)`.
        pub nanosec: u32,
    }

    impl Time {
        /// From nanoseconds since the epoch (of sim time or wall time). Saturates outside `i32`
        /// seconds.
        pub fn from_nanos(nanos: i64) -> Time {
            let sec = nanos.div_euclid(1_000_000_000);
            let nanosec = nanos.rem_euclid(1_000_000_000) as u32;
            match i32::try_from(sec) {
                Ok(sec) => Time { sec, nanosec },
                Err(_) if sec < 0 => Time { sec: i32::MIN, nanosec: 0 },
                Err(_) => Time { sec: i32::MAX, nanosec: 999_999_999 },
            }
        }

        /// Nanoseconds since the epoch.
        pub fn to_nanos(self) -> i64 {
            i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
        }
    }

    impl crate::RosMessage for Time {
        const PACKAGE: &'static str = "builtin_interfaces";
        const KIND: &'static str = "msg";
        const NAME: &'static str = "Time";
        const ROS_TYPE_NAME: &'static str = "builtin_interfaces/msg/Time";
        const DDS_TYPE_NAME: &'static str = "builtin_interfaces::msg::dds_::Time_";
        const DEFINITION: &'static str =
            include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/ros_deps/builtin_interfaces/msg/Time.msg"));
        const DEPENDENCIES: &'static [&'static str] = &[];
    }

    impl ros2_client::Message for Time {}
}

/// `std_msgs` (the subset gsg uses), hand-written.
pub mod std_msgs {
    use serde::{Deserialize, Serialize};

    use crate::builtin_interfaces::Time;

    /// `std_msgs/msg/Header`: a stamp and a frame id.
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct Header {
        /// `builtin_interfaces/Time`: the stamp (gsg: the simulation time of the step).
        pub stamp: Time,
        /// `string`: the coordinate frame (gsg: `park`).
        pub frame_id: String,
    }

    impl crate::RosMessage for Header {
        const PACKAGE: &'static str = "std_msgs";
        const KIND: &'static str = "msg";
        const NAME: &'static str = "Header";
        const ROS_TYPE_NAME: &'static str = "std_msgs/msg/Header";
        const DDS_TYPE_NAME: &'static str = "std_msgs::msg::dds_::Header_";
        const DEFINITION: &'static str =
            include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/ros_deps/std_msgs/msg/Header.msg"));
        const DEPENDENCIES: &'static [&'static str] = &["builtin_interfaces/msg/Time"];
    }

    impl ros2_client::Message for Header {}
}

include!(concat!(env!("OUT_DIR"), "/gsg_msgs_generated.rs"));

#[cfg(test)]
mod tests;

pub use builtin_interfaces::Time;
pub use msg::*;
pub use srv::{GetDeployment, GetDeployment_Request, GetDeployment_Response};
pub use std_msgs::Header;

/// A ROS 2 message type (a `.msg`, or one half of a `.srv`).
pub trait RosMessage:
    ros2_client::Message + Clone + std::fmt::Debug + PartialEq + Default + Send + Sync + 'static
{
    /// `gsg_msgs`
    const PACKAGE: &'static str;
    /// `msg`, or `srv` for a service's request or response.
    const KIND: &'static str;
    /// `AgentSensor`, `GetDeployment_Request`
    const NAME: &'static str;
    /// `gsg_msgs/msg/AgentSensor`
    const ROS_TYPE_NAME: &'static str;
    /// `gsg_msgs::msg::dds_::AgentSensor_`: the DDS type name on the wire.
    const DDS_TYPE_NAME: &'static str;
    /// The type's own definition text (the `.msg` file; for a service half its part of the `.srv`).
    const DEFINITION: &'static str;
    /// ROS names of every message type this one uses, transitively, depth first, each once.
    const DEPENDENCIES: &'static [&'static str];

    /// The name to give ros2-client's `Node::create_topic` (only meaningful for `KIND == "msg"`).
    fn message_type_name() -> ros2_client::MessageTypeName {
        ros2_client::MessageTypeName::new(Self::PACKAGE, Self::NAME)
    }

    /// The rosbag2 / MCAP `ros2msg` schema: the definition, then for each dependency a line of 80
    /// `=`, `MSG: pkg/Type` and its definition.
    fn ros2msg_schema() -> String {
        let mut out = Self::DEFINITION.trim_end().to_string();
        out.push('\n');
        for dep in Self::DEPENDENCIES {
            let text = definition(dep).expect("every dependency is in DEFINITIONS");
            out.push_str(&"=".repeat(80));
            out.push('\n');
            out.push_str("MSG: ");
            out.push_str(&dep.replace("/msg/", "/"));
            out.push('\n');
            out.push_str(text.trim_end());
            out.push('\n');
        }
        out
    }
}

/// A ROS 2 service type.
pub trait RosService {
    type Request: RosMessage;
    type Response: RosMessage;
    /// `gsg_msgs`
    const PACKAGE: &'static str;
    /// `GetDeployment`
    const NAME: &'static str;
    /// `gsg_msgs/srv/GetDeployment`
    const ROS_TYPE_NAME: &'static str;
    /// The `.srv` file.
    const DEFINITION: &'static str;

    /// The name to give ros2-client's `Node::create_client` / `create_server`.
    fn service_type_name() -> ros2_client::ServiceTypeName {
        ros2_client::ServiceTypeName::new(Self::PACKAGE, Self::NAME)
    }
}

/// The definition text of a message type known to this crate, by ROS name
/// (`gsg_msgs/msg/Cell`, `std_msgs/msg/Header`; `pkg/Type` is accepted too).
pub fn definition(ros_name: &str) -> Option<&'static str> {
    let full = match ros_name.split('/').collect::<Vec<_>>().as_slice() {
        [pkg, name] => format!("{pkg}/msg/{name}"),
        _ => ros_name.to_string(),
    };
    DEFINITIONS.iter().find(|(n, _)| *n == full).map(|(_, t)| *t)
}

/// Every message type a type uses, transitively, depth first, each once (what
/// [`RosMessage::DEPENDENCIES`] lists), computed from the definitions.
pub fn dependency_closure(ros_name: &str) -> Result<Vec<String>, rihs01::HashError> {
    fn visit(name: &str, out: &mut Vec<String>, root: &str) -> Result<(), rihs01::HashError> {
        let text = definition(name).ok_or_else(|| rihs01::HashError::Unknown(name.to_string()))?;
        let parts: Vec<&str> = name.split('/').collect();
        let spec = idl::parse_msg(parts[0], parts[parts.len() - 1], text).map_err(|e| rihs01::HashError::Parse {
            ty: name.to_string(),
            line: e.line,
            message: e.message.clone(),
        })?;
        for (pkg, ty) in spec.direct_dependencies() {
            let dep = format!("{pkg}/msg/{ty}");
            if dep != root && !out.contains(&dep) {
                out.push(dep.clone());
                visit(&dep, out, root)?;
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    visit(ros_name, &mut out, ros_name)?;
    Ok(out)
}

/// Splits a `.srv` text at its `---` line into (request, response) text. A `const fn` so that the
/// generated service halves can expose their parts of the `include_str!`-ed file as constants.
pub const fn split_srv(text: &'static str) -> (&'static str, &'static str) {
    let b = text.as_bytes();
    let mut start = 0;
    while start <= b.len() {
        let mut end = start;
        while end < b.len() && b[end] != b'\n' {
            end += 1;
        }
        // Is the line [start, end) "---" up to surrounding whitespace?
        let (mut s, mut e) = (start, end);
        while s < e && b[s].is_ascii_whitespace() {
            s += 1;
        }
        while e > s && b[e - 1].is_ascii_whitespace() {
            e -= 1;
        }
        if e - s == 3 && b[s] == b'-' && b[s + 1] == b'-' && b[s + 2] == b'-' {
            let (request, rest) = text.split_at(start);
            let skip = if end < b.len() { end + 1 - start } else { end - start };
            let (_, response) = rest.split_at(skip);
            return (request, response);
        }
        start = end + 1;
    }
    panic!("a .srv text has no `---` line");
}

/// The CDR error type (RustDDS's).
pub type CdrError = rustdds::serialization::Error;

/// Serializes a message as a DDS serialized payload: the 4-byte encapsulation header `00 01 00 00`
/// (CDR, little endian) followed by the XCDR1 body, made by the very adapter ros2-client's
/// publishers use (`rustdds::CDRSerializerAdapter`, little endian). This is what rosbag2 stores
/// for a `cdr` channel.
pub fn to_cdr<T: serde::Serialize>(msg: &T) -> Result<Vec<u8>, CdrError> {
    use rustdds::no_key::SerializerAdapter;
    let body = rustdds::CDRSerializerAdapter::<T>::to_bytes(msg)?;
    let mut out = Vec::with_capacity(4 + body.len());
    out.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
    out.extend_from_slice(&body);
    Ok(out)
}

/// Deserializes a DDS serialized payload (encapsulation header, then the body; CDR little or big
/// endian) with the adapter ros2-client's subscriptions use (`rustdds::CDRDeserializerAdapter`).
pub fn from_cdr<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, CdrError> {
    use rustdds::RepresentationIdentifier as R;
    use rustdds::no_key::DeserializerAdapter;
    if bytes.len() < 4 {
        return Err(serde::de::Error::custom("a CDR payload starts with a 4-byte encapsulation header"));
    }
    let rep = match [bytes[0], bytes[1]] {
        [0x00, 0x00] => R::CDR_BE,
        [0x00, 0x01] => R::CDR_LE,
        other => return Err(serde::de::Error::custom(format!("unsupported encapsulation {other:02x?}"))),
    };
    rustdds::CDRDeserializerAdapter::<T>::from_bytes(&bytes[4..], rep)
}

/// The topic and service names of the runtime (relative to the node namespace `/gsg`; give them to
/// `ros2_client::Name::new("/gsg", ..)`).
pub mod topics {
    /// The namespace of every gsg node.
    pub const NAMESPACE: &str = "/gsg";
    /// [`crate::msg::WorldState`]
    pub const WORLD_STATE: &str = "world/state";
    /// [`crate::msg::TeamState`]
    pub const TEAM_STATE: &str = "team/state";
    /// [`crate::msg::TeamStates`] (the team relay's, `gsg launch --team relay`)
    pub const TEAM_STATES: &str = "team/states";
    /// [`crate::msg::Signal`]
    pub const DRONES_SIGNAL: &str = "drones/signal";
    /// [`crate::msg::Notify`]
    pub const DRONES_NOTIFY: &str = "drones/notify";
    /// [`crate::msg::EpisodeSummary`]
    pub const EPISODE_SUMMARY: &str = "episode/summary";
    /// [`crate::msg::Deployment`] (transient local, keep last 1: [`crate::qos::latched`])
    pub const DEPLOYMENT: &str = "deployment";
    /// Service [`crate::srv::GetDeployment`]
    pub const GET_DEPLOYMENT: &str = "allocator/get_deployment";

    /// The absolute ROS name `/gsg/<relative>` of a topic or service named relative to the
    /// namespace (`world/state`, `drone_0/action`), for `Node::create_topic` and friends.
    pub fn name(relative: &str) -> ros2_client::Name {
        ros2_client::Name::parse(&format!("{NAMESPACE}/{relative}"))
            .unwrap_or_else(|e| panic!("`{relative}` is not a valid ROS name: {e:?}"))
    }

    /// `<agent_id>/sensor` ([`crate::msg::AgentSensor`]).
    pub fn sensor(agent_id: &str) -> String {
        format!("{agent_id}/sensor")
    }

    /// `<agent_id>/action` ([`crate::msg::Action`]).
    pub fn action(agent_id: &str) -> String {
        format!("{agent_id}/action")
    }
}

/// The QoS of gsg's topics: reliable, volatile, keep last 10 — the ROS 2 default profile
/// (`rmw_qos_profile_default`), so `ros2 topic echo` and the Python peers match it as they are.
pub mod qos {
    use ros2_client::QosProfile;
    use ros2_client::qos::{Durability, History, WhenFull};

    /// How many samples a gsg publisher or subscription keeps.
    pub const DEPTH: usize = 10;

    /// Reliable, volatile, keep last [`DEPTH`]: for publishers and subscriptions alike.
    pub fn reliable() -> QosProfile {
        QosProfile::publisher_default()
            .reliability_reliable(WhenFull::DEFAULT)
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: DEPTH })
    }

    /// Best effort, volatile, keep last [`DEPTH`]: gsg's own readers of the per-step topics
    /// (sensors, actions, team state). Their writers stay reliable, so any reader matches them;
    /// these readers take a repeated sample at once instead of holding it until a lost earlier
    /// one is repaired, and the world's step resend repairs losses (docs/ros2.md).
    pub fn lockstep_reader() -> QosProfile {
        QosProfile::publisher_default()
            .reliability_best_effort()
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: DEPTH })
    }

    /// Reliable, transient local, keep last 1 (a "latched" topic: a late subscriber gets the
    /// last sample): `/gsg/map` and `/gsg/deployment`.
    pub fn latched() -> QosProfile {
        reliable().durability(Durability::TransientLocal).history(History::KeepLast { depth: 1 })
    }

    /// The request and response QoS of gsg's services (ROS 2's `rmw_qos_profile_services_default`:
    /// reliable, volatile, keep last 10).
    pub fn service() -> QosProfile {
        reliable()
    }

    /// `q` for an endpoint of `M`: with the USER_DATA `typehash=RIHS01_<hex>;` by which ROS 2
    /// Jazzy's RMWs announce an endpoint's type in discovery (so `ros2 topic info -v`, rclpy's
    /// `get_publishers_info_by_topic` and `ros2 bag record` see the type hash). Every gsg topic
    /// endpoint is made with it.
    pub fn typed<M: crate::RosMessage>(q: QosProfile) -> Result<QosProfile, crate::rihs01::HashError> {
        Ok(q.with_type_hash(&crate::rihs01::type_hash(M::ROS_TYPE_NAME)?))
    }
}

/// How gsg maps services onto DDS topics (`rq/<name>Request`, `rr/<name>Reply`) by default: the
/// "Enhanced" RPC-over-DDS mapping, which ROS 2 Jazzy's default RMW (`rmw_fastrtps_cpp`, Fast DDS)
/// uses and ros2-client uses for its own parameter services. A graph served to
/// `rmw_cyclonedds_cpp` clients runs with [`ServiceMappingName::Cyclone`] instead (the request id
/// travels in a 16-byte header in front of the payload); the world and the allocator take the
/// mapping as an option (`--service-mapping`) and a ROS parameter (`service_mapping`).
pub const SERVICE_MAPPING: ros2_client::ServiceMapping = ros2_client::ServiceMapping::Enhanced;

/// A service mapping by the name the CLI, the launch files and the `service_mapping` parameter
/// use for it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ServiceMappingName {
    /// `enhanced`: Fast DDS (`rmw_fastrtps_cpp`, Jazzy's default): the request id is the
    /// request's sample identity, the reply names it in the `related_sample_identity` inline QoS.
    #[default]
    Enhanced,
    /// `cyclone`: Cyclone DDS (`rmw_cyclonedds_cpp`): a `{guid: u64, seq: i64}` header in front
    /// of the request and the reply payloads.
    Cyclone,
}

impl ServiceMappingName {
    pub const ALL: [ServiceMappingName; 2] = [ServiceMappingName::Enhanced, ServiceMappingName::Cyclone];

    pub fn name(self) -> &'static str {
        match self {
            ServiceMappingName::Enhanced => "enhanced",
            ServiceMappingName::Cyclone => "cyclone",
        }
    }

    pub fn parse(s: &str) -> Option<ServiceMappingName> {
        ServiceMappingName::ALL.into_iter().find(|m| m.name() == s)
    }

    pub fn mapping(self) -> ros2_client::ServiceMapping {
        match self {
            ServiceMappingName::Enhanced => ros2_client::ServiceMapping::Enhanced,
            ServiceMappingName::Cyclone => ros2_client::ServiceMapping::Cyclone,
        }
    }
}

/// Every type gsg publishes and records, named once: `with_recorded_type!(ros_type, |T| expr)`
/// is `Some(expr)` with `T` the type whose ROS name (`pkg/msg/Name`) is `ros_type`, `None` for
/// any other name. The recorder, `gsg bag replay` and the bag decoder dispatch with it, so a new
/// recorded type is added here and nowhere else.
#[macro_export]
macro_rules! with_recorded_type {
    ($ros_type:expr, |$t:ident| $body:expr) => {
        $crate::with_recorded_type!(@each $ros_type, $t, $body, [
            $crate::WorldState,
            $crate::AgentSensor,
            $crate::Action,
            $crate::TeamState,
            $crate::Signal,
            $crate::Notify,
            $crate::EpisodeSummary,
            $crate::Deployment,
            $crate::std_types::OccupancyGrid,
            $crate::std_types::MarkerArray,
            $crate::std_types::Clock
        ])
    };
    (@each $ros_type:expr, $t:ident, $body:expr, [$($m:ty),*]) => {{
        let name: &str = $ros_type;
        $(
            if name == <$m as $crate::RosMessage>::ROS_TYPE_NAME {
                type $t = $m;
                Some($body)
            } else
        )* {
            None
        }
    }};
}

#[cfg(test)]
mod recorded_type_tests {
    #[test]
    fn the_dispatch_names_each_recorded_type_once_and_nothing_else() {
        use crate::RosMessage;
        let names =
            [crate::WorldState::ROS_TYPE_NAME, crate::Action::ROS_TYPE_NAME, crate::std_types::Clock::ROS_TYPE_NAME];
        for n in names {
            assert_eq!(with_recorded_type!(n, |T| <T as RosMessage>::ROS_TYPE_NAME), Some(n));
        }
        assert_eq!(with_recorded_type!("std_msgs/msg/String", |T| <T as RosMessage>::ROS_TYPE_NAME), None);
    }
}
