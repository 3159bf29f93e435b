//! Tests of the generated types: the parser on every file, names, schemas, and a CDR round trip of
//! every type through the serializer ros2-client uses.

use std::fmt::Debug;
use std::path::Path;

use crate::examples::{cell, header, samples};
use crate::idl::{self, MsgSpec};
use crate::*;

fn dir() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(dir().join(rel)).unwrap()
}

/// `(name, type as written resolved, e.g. "gsg_msgs/Cell[]")` of a spec's fields.
fn fields(spec: &MsgSpec) -> Vec<(String, String)> {
    spec.fields.iter().map(|f| (f.name.clone(), f.ty.to_string())).collect()
}

fn expect(list: &[(&str, &str)]) -> Vec<(String, String)> {
    list.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect()
}

const HEADER: (&str, &str) = ("header", "std_msgs/Header");

#[test]
fn parser_reads_every_file_as_designed() {
    let designed: &[(&str, &[(&str, &str)])] = &[
        ("Cell", &[("row", "uint16"), ("col", "uint16")]),
        (
            "AgentSensor",
            &[
                HEADER,
                ("seed", "uint64"),
                ("episode", "uint64"),
                ("t", "uint32"),
                ("agent_id", "string"),
                ("position", "gsg_msgs/Cell"),
                ("detected", "bool"),
                ("status", "uint8"),
                ("defender_allocation", "gsg_msgs/Cell[]"),
                ("episode_start", "bool"),
                ("done", "bool"),
            ],
        ),
        (
            "TeamState",
            &[
                HEADER,
                ("episode", "uint64"),
                ("t", "uint32"),
                ("agent_id", "string"),
                ("position", "gsg_msgs/Cell"),
                ("detected", "bool"),
                ("last_comm", "uint8"),
            ],
        ),
        ("Action", &[HEADER, ("episode", "uint64"), ("t", "uint32"), ("agent_id", "string"), ("action", "uint8")]),
        (
            "Signal",
            &[HEADER, ("episode", "uint64"), ("t", "uint32"), ("drone_id", "string"), ("cell", "gsg_msgs/Cell")],
        ),
        (
            "Notify",
            &[HEADER, ("episode", "uint64"), ("t", "uint32"), ("drone_id", "string"), ("cell", "gsg_msgs/Cell")],
        ),
        (
            "WorldState",
            &[
                HEADER,
                ("episode", "uint64"),
                ("t", "uint32"),
                ("drones", "gsg_msgs/Cell[]"),
                ("rangers", "gsg_msgs/Cell[]"),
                ("attackers", "gsg_msgs/Cell[]"),
                ("attacker_status", "uint8[]"),
                ("drone_detected", "bool[]"),
                ("drone_comm", "uint8[]"),
                ("signal_seen", "bool[]"),
                ("team_reward", "float64"),
                ("defender_utility", "float64"),
                ("captures", "uint32"),
                ("fled", "uint32"),
                ("done", "bool"),
                ("missing_actions", "uint32"),
                ("rejected_messages", "uint32"),
            ],
        ),
        (
            "EpisodeSummary",
            &[
                HEADER,
                ("episode", "uint64"),
                ("steps", "uint32"),
                ("defender_utility", "float64"),
                ("captures", "uint32"),
                ("fled", "uint32"),
                ("damage", "float64"),
                ("missing_actions", "uint32"),
                ("rejected_messages", "uint32"),
            ],
        ),
        ("TeamStates", &[HEADER, ("episode", "uint64"), ("t", "uint32"), ("states", "gsg_msgs/TeamState[]")]),
        (
            "Deployment",
            &[
                HEADER,
                ("episode", "uint64"),
                ("seed", "uint64"),
                ("source", "string"),
                ("agent_ids", "string[]"),
                ("cells", "gsg_msgs/Cell[]"),
            ],
        ),
    ];
    let mut on_disk: Vec<String> = std::fs::read_dir(dir().join("msg"))
        .unwrap()
        .map(|e| e.unwrap().path().file_stem().unwrap().to_str().unwrap().to_string())
        .collect();
    on_disk.sort();
    let mut names: Vec<String> = designed.iter().map(|(n, _)| n.to_string()).collect();
    names.sort();
    assert_eq!(on_disk, names, "msg/ holds exactly the designed messages");
    let generated: Vec<&str> = msg::ALL.to_vec();
    assert_eq!(generated.len(), designed.len());
    for (name, want) in designed {
        let spec = idl::parse_msg("gsg_msgs", name, &read(&format!("msg/{name}.msg"))).unwrap();
        assert_eq!(fields(&spec), expect(want), "{name}");
        assert!(generated.contains(&format!("gsg_msgs/msg/{name}").as_str()));
        // Every field and constant is documented in the file.
        for f in &spec.fields {
            assert!(!f.comment.is_empty() || !f.doc.is_empty(), "{name}.{} has no comment", f.name);
        }
        for c in &spec.constants {
            assert!(!c.comment.is_empty(), "{name}.{} has no comment", c.name);
        }
        assert!(!spec.doc.is_empty(), "{name} has no file comment");
    }
    let s = idl::parse_msg("gsg_msgs", "AgentSensor", &read("msg/AgentSensor.msg")).unwrap();
    let consts: Vec<(&str, &str)> = s.constants.iter().map(|c| (c.name.as_str(), c.value.as_str())).collect();
    assert_eq!(
        consts,
        [("STATUS_ACTIVE", "0"), ("STATUS_FLEEING", "1"), ("STATUS_CAPTURED", "2"), ("STATUS_FLED", "3")]
    );
    let s = idl::parse_msg("gsg_msgs", "TeamState", &read("msg/TeamState.msg")).unwrap();
    let consts: Vec<(&str, &str)> = s.constants.iter().map(|c| (c.name.as_str(), c.value.as_str())).collect();
    assert_eq!(consts, [("COMM_SIGNAL", "0"), ("COMM_NOTIFY", "1"), ("COMM_NONE", "2")]);
}

#[test]
fn parser_reads_the_service() {
    let s = idl::parse_srv("gsg_msgs", "GetDeployment", &read("srv/GetDeployment.srv")).unwrap();
    assert_eq!(fields(&s.request), expect(&[("side", "uint8"), ("episode", "uint64"), ("seed", "uint64")]));
    assert_eq!(
        fields(&s.response),
        expect(&[("ok", "bool"), ("message", "string"), ("agent_ids", "string[]"), ("cells", "gsg_msgs/Cell[]")])
    );
    let consts: Vec<(&str, &str)> = s.request.constants.iter().map(|c| (c.name.as_str(), c.value.as_str())).collect();
    assert_eq!(consts, [("SIDE_DEFENDER", "0"), ("SIDE_ATTACKER", "1")]);
    assert!(s.response.constants.is_empty());
    assert_eq!(srv::ALL, ["gsg_msgs/srv/GetDeployment"]);
}

#[test]
fn hand_written_standard_types_match_their_definitions() {
    let h = idl::parse_msg("std_msgs", "Header", Header::DEFINITION).unwrap();
    assert_eq!(fields(&h), expect(&[("stamp", "builtin_interfaces/Time"), ("frame_id", "string")]));
    let t = idl::parse_msg("builtin_interfaces", "Time", Time::DEFINITION).unwrap();
    assert_eq!(fields(&t), expect(&[("sec", "int32"), ("nanosec", "uint32")]));
    // Field order on the wire: sec then nanosec, stamp then frame_id.
    let bytes = to_cdr(&Header { stamp: Time { sec: 1, nanosec: 2 }, frame_id: "x".into() }).unwrap();
    assert_eq!(bytes, [0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 2, 0, 0, 0, b'x', 0]);
    assert_eq!(Time::from_nanos(-1_700_000_000), Time { sec: -2, nanosec: 300_000_000 });
    assert_eq!(Time::from_nanos(1_700_000_000).to_nanos(), 1_700_000_000);
}

#[test]
fn constants_are_associated_consts() {
    assert_eq!(
        [
            AgentSensor::STATUS_ACTIVE,
            AgentSensor::STATUS_FLEEING,
            AgentSensor::STATUS_CAPTURED,
            AgentSensor::STATUS_FLED
        ],
        [0u8, 1, 2, 3]
    );
    assert_eq!([TeamState::COMM_SIGNAL, TeamState::COMM_NOTIFY, TeamState::COMM_NONE], [0u8, 1, 2]);
    assert_eq!([GetDeployment_Request::SIDE_DEFENDER, GetDeployment_Request::SIDE_ATTACKER], [0u8, 1]);
}

fn check_names<T: RosMessage>(kind: &str, name: &str) {
    assert_eq!(T::NAME, name);
    assert_eq!(T::KIND, kind);
    assert_eq!(T::ROS_TYPE_NAME, format!("{}/{kind}/{name}", T::PACKAGE));
    assert_eq!(T::DDS_TYPE_NAME, format!("{}::{kind}::dds_::{name}_", T::PACKAGE));
    if kind == "msg" {
        assert_eq!(T::message_type_name().dds_msg_type(), T::DDS_TYPE_NAME);
        assert_eq!(definition(T::ROS_TYPE_NAME), Some(T::DEFINITION));
    }
    for dep in T::DEPENDENCIES {
        assert!(definition(dep).is_some(), "{dep}");
    }
}

#[test]
fn type_names_and_definitions() {
    check_names::<Cell>("msg", "Cell");
    check_names::<AgentSensor>("msg", "AgentSensor");
    check_names::<TeamState>("msg", "TeamState");
    check_names::<Action>("msg", "Action");
    check_names::<Signal>("msg", "Signal");
    check_names::<Notify>("msg", "Notify");
    check_names::<WorldState>("msg", "WorldState");
    check_names::<EpisodeSummary>("msg", "EpisodeSummary");
    check_names::<TeamStates>("msg", "TeamStates");
    check_names::<Deployment>("msg", "Deployment");
    check_names::<GetDeployment_Request>("srv", "GetDeployment_Request");
    check_names::<GetDeployment_Response>("srv", "GetDeployment_Response");
    check_names::<Header>("msg", "Header");
    check_names::<Time>("msg", "Time");
    assert_eq!(AgentSensor::DDS_TYPE_NAME, "gsg_msgs::msg::dds_::AgentSensor_");
    assert_eq!(AgentSensor::ROS_TYPE_NAME, "gsg_msgs/msg/AgentSensor");
    assert_eq!(AgentSensor::DEFINITION, read("msg/AgentSensor.msg"));
    assert_eq!(Cell::DEPENDENCIES, [] as [&str; 0]);
    assert_eq!(WorldState::DEPENDENCIES, ["std_msgs/msg/Header", "builtin_interfaces/msg/Time", "gsg_msgs/msg/Cell"]);
    assert_eq!(GetDeployment_Response::DEPENDENCIES, ["gsg_msgs/msg/Cell"]);
    assert_eq!(GetDeployment::ROS_TYPE_NAME, "gsg_msgs/srv/GetDeployment");
    assert_eq!(GetDeployment::DEFINITION, read("srv/GetDeployment.srv"));
    let (req, resp) = split_srv(GetDeployment::DEFINITION);
    assert_eq!(GetDeployment_Request::DEFINITION, req);
    assert_eq!(GetDeployment_Response::DEFINITION, resp);
    assert!(req.contains("uint8 side") && !req.contains("---") && resp.starts_with("bool ok"));
    assert_eq!(GetDeployment::service_type_name().type_name(), "GetDeployment");
    assert_eq!(definition("gsg_msgs/Cell"), Some(Cell::DEFINITION));
    assert_eq!(definition("nope/msg/Nope"), None);
}

#[test]
fn ros2msg_schema_appends_dependencies() {
    let s = AgentSensor::ros2msg_schema();
    let sep = "=".repeat(80);
    let blocks: Vec<&str> = s.split(&format!("{sep}\n")).collect();
    assert_eq!(blocks.len(), 4);
    assert_eq!(blocks[0].trim_end(), AgentSensor::DEFINITION.trim_end());
    assert!(blocks[1].starts_with("MSG: std_msgs/Header\n"));
    assert!(blocks[2].starts_with("MSG: builtin_interfaces/Time\n"));
    assert!(blocks[3].starts_with("MSG: gsg_msgs/Cell\n"));
    assert_eq!(Cell::ros2msg_schema(), format!("{}\n", Cell::DEFINITION.trim_end()));
}

#[test]
fn split_srv_edge_cases() {
    assert_eq!(split_srv("a\n---\nb\n"), ("a\n", "b\n"));
    assert_eq!(split_srv("---\n"), ("", ""));
    assert_eq!(split_srv("a\n  --- \r\nb"), ("a\n", "b"));
    assert_eq!(split_srv("a\n---"), ("a\n", ""));
}

#[test]
fn topic_names() {
    use ros2_client::NodeName;
    let node = NodeName::new("/gsg", "world").unwrap();
    assert_eq!(topics::name(topics::WORLD_STATE).to_dds_name("rt", &node, ""), "rt/gsg/world/state");
    assert_eq!(topics::name(&topics::action("drone_0")).to_dds_name("rt", &node, ""), "rt/gsg/drone_0/action");
    assert_eq!(topics::name(&topics::sensor("attacker_1")).to_dds_name("rt", &node, ""), "rt/gsg/attacker_1/sensor");
    assert_eq!(
        topics::name(topics::GET_DEPLOYMENT).to_dds_name("rq", &node, "Request"),
        "rq/gsg/allocator/get_deploymentRequest"
    );
}

fn round_trip<T: RosMessage>(value: T) {
    use rustdds::RepresentationIdentifier;
    use rustdds::no_key::{DeserializerAdapter, SerializerAdapter};
    assert_ne!(value, T::default(), "{}: the sample must not be the default", T::NAME);
    // The adapters ros2-client's Publisher/Subscription use (DataWriterCdr / DataReaderCdr).
    let body = rustdds::CDRSerializerAdapter::<T>::to_bytes(&value).unwrap();
    assert_eq!(
        <rustdds::CDRSerializerAdapter<T> as SerializerAdapter<T>>::output_encoding(),
        RepresentationIdentifier::CDR_LE
    );
    let back = rustdds::CDRDeserializerAdapter::<T>::from_bytes(&body, RepresentationIdentifier::CDR_LE).unwrap();
    assert_eq!(back, value, "{}", T::NAME);
    // to_cdr / from_cdr: the same body behind the encapsulation header.
    let payload = to_cdr(&value).unwrap();
    assert_eq!(&payload[..4], &[0, 1, 0, 0]);
    assert_eq!(&payload[4..], &body[..]);
    assert_eq!(from_cdr::<T>(&payload).unwrap(), value);
    assert_eq!(from_cdr::<T>(&to_cdr(&T::default()).unwrap()).unwrap(), T::default());
    // Truncated payloads are errors, not panics or garbage.
    if body.len() > 1 {
        assert!(from_cdr::<T>(&payload[..payload.len() - 1]).is_err(), "{}", T::NAME);
    }
}

fn debug_is_nonempty<T: Debug>(v: &T) -> bool {
    !format!("{v:?}").is_empty()
}

#[test]
fn cdr_round_trip_of_every_type() {
    let (c, s, ts, a, sig, n, ws, es, rq, rs) = samples();
    assert!(debug_is_nonempty(&ws));
    round_trip(c);
    round_trip(s);
    round_trip(ts.clone());
    round_trip(a);
    round_trip(sig);
    round_trip(n);
    round_trip(ws);
    round_trip(es);
    round_trip(rq);
    round_trip(rs);
    round_trip(Deployment {
        header: header(10),
        episode: 3,
        seed: 9,
        source: "learned allocation policy policies/alloc/ss-10/copo".into(),
        agent_ids: vec!["drone_0".into(), "attacker_0".into()],
        cells: vec![cell(2, 3), cell(9, 0)],
    });
    round_trip(TeamStates { header: header(11), episode: 4, t: 6, states: vec![ts.clone(), ts.clone()] });
    round_trip(header(9));
    round_trip(Time { sec: -5, nanosec: 1 });
}

/// The same bytes cyclonedds's Python serializer produces (tests/peers/test_msggen.py, ACTION_GOLDEN):
/// XCDR1 alignment (u64 on 8), strings with their NUL, little endian.
#[test]
fn action_bytes_match_the_python_peer() {
    let a = Action {
        header: Header { stamp: Time { sec: 1, nanosec: 2 }, frame_id: "ab".into() },
        episode: 3,
        t: 4,
        agent_id: "d".into(),
        action: 5,
    };
    let hex = "00010000 01000000 02000000 03000000 61620000 0300000000000000 04000000 02000000 6400 05";
    let golden: Vec<u8> = hex
        .split_whitespace()
        .flat_map(|w| (0..w.len()).step_by(2).map(move |i| u8::from_str_radix(&w[i..i + 2], 16).unwrap()))
        .collect();
    assert_eq!(to_cdr(&a).unwrap(), golden);
    assert_eq!(from_cdr::<Action>(&golden).unwrap(), a);
}

#[test]
fn from_cdr_rejects_other_encapsulations() {
    assert!(from_cdr::<Cell>(&[0, 1]).is_err());
    // XCDR2 (00 07) is not what ros2-client speaks.
    assert!(from_cdr::<Cell>(&[0, 7, 0, 0, 1, 0, 2, 0]).is_err());
    assert_eq!(from_cdr::<Cell>(&[0, 0, 0, 0, 0, 1, 0, 2]).unwrap(), cell(1, 2));
}

#[test]
fn qos_is_reliable_volatile_keep_last() {
    use rustdds::QosPolicies;
    use rustdds::policy::{Durability, History, Reliability};
    for q in [qos::reliable(), qos::service()] {
        let dds = QosPolicies::from(&q);
        assert!(matches!(dds.reliability(), Some(Reliability::Reliable { .. })));
        assert_eq!(dds.durability(), Some(Durability::Volatile));
        assert_eq!(dds.history(), Some(History::KeepLast { depth: qos::DEPTH as i32 }));
    }
    let latched = QosPolicies::from(&qos::latched());
    assert!(matches!(latched.reliability(), Some(Reliability::Reliable { .. })));
    assert_eq!(latched.durability(), Some(Durability::TransientLocal));
    assert_eq!(latched.history(), Some(History::KeepLast { depth: 1 }));
    assert_eq!(SERVICE_MAPPING, ros2_client::ServiceMapping::Enhanced);
    assert_eq!(ServiceMappingName::default().mapping(), SERVICE_MAPPING);
    for m in ServiceMappingName::ALL {
        assert_eq!(ServiceMappingName::parse(m.name()), Some(m));
    }
    assert_eq!(ServiceMappingName::Cyclone.mapping(), ros2_client::ServiceMapping::Cyclone);
    assert_eq!(ServiceMappingName::parse("fastdds"), None);
}

fn check_standard<T: RosMessage + serde::Serialize>(value: T, fields_in_order: &[&str]) {
    // DEPENDENCIES as computed from the definitions.
    assert_eq!(
        T::DEPENDENCIES.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
        dependency_closure(T::ROS_TYPE_NAME).unwrap(),
        "{}",
        T::ROS_TYPE_NAME
    );
    // The hand-written struct's fields are the definition's, in order (serde's order is the CDR's).
    let spec = idl::parse_msg(T::PACKAGE, T::NAME, T::DEFINITION).unwrap();
    let names: Vec<&str> = spec.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, fields_in_order, "{}", T::ROS_TYPE_NAME);
    // Serde writes the fields in declaration order, which is the CDR order: read the keys back
    // in the order written (not sorted), so a struct with fields out of order fails here.
    let json = serde_json::to_string(&value).unwrap();
    assert_eq!(keys_in_order(&json), fields_in_order, "{}", T::ROS_TYPE_NAME);
    round_trip(value);
}

/// The top-level keys of a JSON object, in the order they stand in the text.
fn keys_in_order(json: &str) -> Vec<String> {
    struct Keys;
    impl<'de> serde::de::Visitor<'de> for Keys {
        type Value = Vec<String>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a JSON object")
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Vec<String>, A::Error> {
            let mut keys = Vec::new();
            while let Some(k) = map.next_key::<String>()? {
                map.next_value::<serde::de::IgnoredAny>()?;
                keys.push(k);
            }
            Ok(keys)
        }
    }
    serde::Deserializer::deserialize_map(&mut serde_json::Deserializer::from_str(json), Keys).unwrap()
}

#[test]
fn keys_are_read_in_written_order() {
    assert_eq!(keys_in_order(r#"{"z": 1, "a": {"q": 2}, "m": [3]}"#), ["z", "a", "m"]);
    // The field order of a struct is what the check sees.
    #[derive(serde::Serialize)]
    struct OutOfOrder {
        y: f64,
        x: f64,
    }
    assert_eq!(keys_in_order(&serde_json::to_string(&OutOfOrder { y: 1.0, x: 2.0 }).unwrap()), ["y", "x"]);
}

#[test]
fn standard_types_match_their_definitions() {
    use crate::std_types::*;
    check_standard(Point { x: 1.0, y: 2.0, z: 3.0 }, &["x", "y", "z"]);
    check_standard(Quaternion { x: 0.5, ..Default::default() }, &["x", "y", "z", "w"]);
    check_standard(
        Pose { position: Point { x: 1.0, y: 0.0, z: 0.0 }, ..Default::default() },
        &["position", "orientation"],
    );
    check_standard(Vector3 { x: 0.0, y: 0.0, z: 1.0 }, &["x", "y", "z"]);
    check_standard(
        MapMetaData { width: 15, resolution: 1.0, ..Default::default() },
        &["map_load_time", "resolution", "width", "height", "origin"],
    );
    check_standard(OccupancyGrid { data: vec![1, -1, 100], ..Default::default() }, &["header", "info", "data"]);
    check_standard(ColorRGBA { r: 1.0, g: 0.5, b: 0.0, a: 1.0 }, &["r", "g", "b", "a"]);
    check_standard(Duration { sec: 1, nanosec: 2 }, &["sec", "nanosec"]);
    check_standard(
        CompressedImage { format: "png".into(), data: vec![1, 2], ..Default::default() },
        &["header", "format", "data"],
    );
    check_standard(UVCoordinate { u: 0.5, v: 0.25 }, &["u", "v"]);
    check_standard(MeshFile { filename: "m.dae".into(), data: vec![7] }, &["filename", "data"]);
    let marker_fields = [
        "header",
        "ns",
        "id",
        "type",
        "action",
        "pose",
        "scale",
        "color",
        "lifetime",
        "frame_locked",
        "points",
        "colors",
        "texture_resource",
        "texture",
        "uv_coordinates",
        "text",
        "mesh_resource",
        "mesh_file",
        "mesh_use_embedded_materials",
    ];
    check_standard(Marker { points: vec![Point::default()], ..Default::default() }, &marker_fields);
    check_standard(MarkerArray { markers: vec![Marker::default(), Marker::default()] }, &["markers"]);
    check_standard(Clock { clock: Time { sec: 3, nanosec: 4 } }, &["clock"]);
    check_standard(StringMsg { data: "hi".into() }, &["data"]);
    for ty in msg::ALL {
        dependency_closure(ty).unwrap();
    }
    assert_eq!(dependency_closure(WorldState::ROS_TYPE_NAME).unwrap(), WorldState::DEPENDENCIES);
}

/// Every topic endpoint announces `typehash=<its RIHS01>;` in USER_DATA, and the patched
/// ros2-client hands it to RustDDS unchanged (third_party/README.md).
#[test]
fn typed_endpoints_announce_their_type_hash_in_user_data() {
    fn check<T: RosMessage>() {
        let q = qos::typed::<T>(qos::reliable()).expect("every gsg and standard type hashes");
        let hash = rihs01::type_hash(T::ROS_TYPE_NAME).unwrap();
        let want = format!("typehash={hash};").into_bytes();
        assert_eq!(q.user_data.as_deref(), Some(&want[..]), "{}", T::ROS_TYPE_NAME);
        let dds = rustdds::QosPolicies::from(&q);
        assert_eq!(dds.user_data().map(|u| u.value), Some(want), "{} through RustDDS", T::ROS_TYPE_NAME);
        // The rest of the profile is untouched.
        assert_eq!(ros2_client::QosProfile { user_data: None, ..q }, qos::reliable());
    }
    check::<msg::WorldState>();
    check::<msg::AgentSensor>();
    check::<msg::Action>();
    check::<msg::TeamState>();
    check::<msg::TeamStates>();
    check::<msg::Deployment>();
    check::<std_types::OccupancyGrid>();
    check::<std_types::MarkerArray>();
    check::<std_types::Clock>();
}

/// The standard types' CDR equals what rosidl writes (tests/golden/cdr.jsonl, made by rclpy's
/// serialize_message over Fast DDS's type support: tests/peers/cdr_golden.py, which builds the
/// same messages; tests/peers/cdr_golden.sh regenerates the file and diffs it). Every field of
/// each message has a distinct value, so a field out of order or of the wrong width shows.
#[test]
fn standard_types_match_rosidl_golden_bytes() {
    use crate::std_types::*;
    let header = |sec: i32, frame: &str| Header {
        stamp: Time { sec, nanosec: (sec * 1000 + 7) as u32 },
        frame_id: frame.into(),
    };
    let pose = |k: i32| Pose {
        position: Point { x: 0.5 + f64::from(k), y: -1.25 - f64::from(k), z: 2.0 * f64::from(k) },
        orientation: Quaternion { x: 0.1 * f64::from(k), y: 0.2, z: -0.3, w: 0.9 },
    };
    let marker = |k: i32| Marker {
        header: header(10 + k, &format!("park{k}")),
        ns: format!("gsg{k}"),
        id: -3 + k,
        r#type: 1 + k,
        action: k,
        pose: pose(k),
        scale: Vector3 { x: 0.6, y: 0.7 + f64::from(k), z: -0.8 },
        color: ColorRGBA { r: 0.1, g: (0.3 + 0.1 * f64::from(k)) as f32, b: 1.0, a: 0.5 },
        lifetime: Duration { sec: -2 - k, nanosec: (99 + k) as u32 },
        frame_locked: k == 0,
        points: (0..=k).map(|i| Point { x: f64::from(i), y: -2.0 * f64::from(i), z: 0.25 }).collect(),
        colors: (0..k + 2).map(|i| ColorRGBA { r: (0.25 * f64::from(i)) as f32, g: 0.5, b: 0.75, a: 1.0 }).collect(),
        texture_resource: format!("file://t{k}.png"),
        texture: CompressedImage {
            header: header(20 + k, "cam"),
            format: "png".into(),
            data: (0..(k + 3) as u8).collect(),
        },
        uv_coordinates: (0..=k).map(|i| UVCoordinate { u: (0.125 * f64::from(i)) as f32, v: -0.5 }).collect(),
        text: format!("drone_{k} \u{e9}"),
        mesh_resource: "package://gsg/m.dae".into(),
        mesh_file: MeshFile { filename: format!("m{k}.stl"), data: vec![255, k as u8, 1] },
        mesh_use_embedded_materials: k == 1,
    };
    // (type, our bytes, "rosidl's bytes decode to exactly our message").
    type Entry = (&'static str, Vec<u8>, Box<dyn Fn(&[u8]) -> bool>);
    fn entry<T: RosMessage + PartialEq + 'static>(value: T) -> Entry {
        let bytes = to_cdr(&value).unwrap();
        (T::ROS_TYPE_NAME, bytes, Box::new(move |g: &[u8]| from_cdr::<T>(g).ok().as_ref() == Some(&value)))
    }
    let grid = OccupancyGrid {
        header: header(3, "park"),
        info: MapMetaData {
            map_load_time: Time { sec: 4, nanosec: 5 },
            resolution: 0.5,
            width: 3,
            height: 2,
            origin: pose(1),
        },
        data: vec![0, 100, -1, 42, 7, 99],
    };
    let ours = [
        entry(Clock { clock: Time { sec: -7, nanosec: 123_456_789 } }),
        entry(grid),
        entry(MarkerArray { markers: vec![marker(0), marker(1)] }),
    ];
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/golden/cdr.jsonl");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let golden: Vec<(String, String)> = text
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            (v["type"].as_str().unwrap().to_string(), v["hex"].as_str().unwrap().to_string())
        })
        .collect();
    assert_eq!(golden.len(), ours.len(), "{}", path.display());
    for ((name, bytes, decodes_back), (gname, ghex)) in ours.iter().zip(&golden) {
        assert_eq!(name, gname);
        let g: Vec<u8> = (0..ghex.len()).step_by(2).map(|i| u8::from_str_radix(&ghex[i..i + 2], 16).unwrap()).collect();
        assert_eq!(bytes.len(), g.len(), "{name}: {} bytes, rosidl's {}", bytes.len(), g.len());
        // Fast CDR leaves alignment padding as it finds it in its buffer: bytes may differ only
        // inside padding, i.e. where ours is zero up to the next 4-aligned offset of the data
        // (which starts after the 4-byte encapsulation header), fewer than 8 bytes in all.
        let mut i = 0;
        while i < g.len() {
            if bytes[i] == g[i] {
                i += 1;
                continue;
            }
            let start = i;
            while i < g.len() && bytes[i] != g[i] {
                i += 1;
            }
            // The padding run extends to the next 4-aligned data offset (8-aligned ones are too).
            let pad_end = (i..=g.len()).find(|&p| p >= 4 && (p - 4) % 4 == 0).unwrap_or(g.len());
            assert!(
                pad_end - start < 8 && bytes[start..pad_end].iter().all(|&b| b == 0),
                "{name}: ours differs from rosidl's at bytes {start}..{i} (not alignment padding)"
            );
        }
        assert!(decodes_back(&g), "{name}: rosidl's bytes do not decode to our message");
    }
}
