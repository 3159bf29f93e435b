//! rosbag2's `metadata.yaml` (version 9, as ROS 2 Jazzy writes it) and the QoS profile text that
//! goes both there and into each MCAP channel's `offered_qos_profiles`.

use std::fmt::Write as _;

/// The QoS a topic's publishers offer, as far as gsg uses QoS (the rest is the ROS 2 default:
/// automatic liveliness, infinite deadline, lifespan and lease).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QosSpec {
    pub reliable: bool,
    pub transient_local: bool,
    /// Keep-last depth.
    pub depth: u32,
}

impl QosSpec {
    /// gsg's protocol topics: reliable, volatile, keep last 10.
    pub const RELIABLE: QosSpec = QosSpec { reliable: true, transient_local: false, depth: 10 };
    /// The map: reliable, transient local, keep last 1.
    pub const LATCHED: QosSpec = QosSpec { reliable: true, transient_local: true, depth: 1 };

    /// The profile list as rosbag2 (storage version 9) writes it: a YAML block sequence of one
    /// profile, history/reliability/durability/liveliness by name, durations as `sec`/`nsec`
    /// (ROS 2's "infinite" is `9223372036 s 854775807 ns`).
    pub fn yaml_list(&self) -> String {
        const INF: &str = "\n    sec: 9223372036\n    nsec: 854775807";
        format!(
            "- history: keep_last\n  depth: {}\n  reliability: {}\n  durability: {}\n  deadline:{INF}\n  lifespan:{INF}\n  liveliness: automatic\n  liveliness_lease_duration:{INF}\n  avoid_ros_namespace_conventions: false",
            self.depth,
            if self.reliable { "reliable" } else { "best_effort" },
            if self.transient_local { "transient_local" } else { "volatile" },
        )
    }
}

/// One topic of `metadata.yaml`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicMeta {
    pub name: String,
    pub ros_type: String,
    /// The `offered_qos_profiles` block sequence ([`QosSpec::yaml_list`]).
    pub qos_yaml: String,
    pub type_hash: String,
    pub count: u64,
}

fn indent(text: &str, by: usize) -> String {
    let pad = " ".repeat(by);
    text.lines().map(|l| format!("{pad}{l}")).collect::<Vec<_>>().join("\n")
}

/// A YAML plain scalar if it can be one, else a double-quoted string.
fn scalar(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars().all(|c| c.is_ascii_alphanumeric() || "/_-.".contains(c))
        && !s.starts_with(['-', '.'])
        && !matches!(s, "true" | "false" | "null" | "yes" | "no" | "on" | "off" | "~");
    if plain { s.to_string() } else { serde_json::to_string(s).expect("a string serializes") }
}

/// `metadata.yaml` for a bag of one MCAP file.
pub fn metadata_yaml(file_name: &str, topics: &[TopicMeta], start_ns: u64, duration_ns: u64) -> String {
    let total: u64 = topics.iter().map(|t| t.count).sum();
    let mut y = String::new();
    let w = &mut y;
    let _ = writeln!(w, "rosbag2_bagfile_information:");
    let _ = writeln!(w, "  version: 9");
    let _ = writeln!(w, "  storage_identifier: mcap");
    let _ = writeln!(w, "  duration:\n    nanoseconds: {duration_ns}");
    let _ = writeln!(w, "  starting_time:\n    nanoseconds_since_epoch: {start_ns}");
    let _ = writeln!(w, "  message_count: {total}");
    let _ = writeln!(w, "  topics_with_message_count:");
    for t in topics {
        let _ = writeln!(w, "    - topic_metadata:");
        let _ = writeln!(w, "        name: {}", scalar(&t.name));
        let _ = writeln!(w, "        type: {}", scalar(&t.ros_type));
        let _ = writeln!(w, "        serialization_format: cdr");
        let _ = writeln!(w, "        offered_qos_profiles:\n{}", indent(&t.qos_yaml, 10));
        let _ = writeln!(w, "        type_description_hash: {}", scalar(&t.type_hash));
        let _ = writeln!(w, "      message_count: {}", t.count);
    }
    let _ = writeln!(w, "  compression_format: \"\"");
    let _ = writeln!(w, "  compression_mode: \"\"");
    let _ = writeln!(w, "  relative_file_paths:\n    - {}", scalar(file_name));
    let _ = writeln!(w, "  files:");
    let _ = writeln!(w, "    - path: {}", scalar(file_name));
    let _ = writeln!(w, "      starting_time:\n        nanoseconds_since_epoch: {start_ns}");
    let _ = writeln!(w, "      duration:\n        nanoseconds: {duration_ns}");
    let _ = writeln!(w, "      message_count: {total}");
    let _ = writeln!(w, "  custom_data: ~");
    let _ = writeln!(w, "  ros_distro: jazzy");
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qos_profile_text() {
        let y = QosSpec::LATCHED.yaml_list();
        assert!(
            y.starts_with("- history: keep_last\n  depth: 1\n  reliability: reliable\n  durability: transient_local\n")
        );
        assert!(y.contains("  deadline:\n    sec: 9223372036\n    nsec: 854775807\n"));
        assert!(y.ends_with("avoid_ros_namespace_conventions: false"));
    }

    #[test]
    fn metadata_lists_topics_and_totals() {
        let t = |name: &str, count| TopicMeta {
            name: name.into(),
            ros_type: "gsg_msgs/msg/Action".into(),
            qos_yaml: QosSpec::RELIABLE.yaml_list(),
            type_hash: "RIHS01_ab".into(),
            count,
        };
        let y = metadata_yaml("patrol_0.mcap", &[t("/gsg/drone_0/action", 3), t("/gsg/ranger_0/action", 4)], 5, 6);
        assert!(y.contains("  message_count: 7\n"));
        assert!(y.contains("        name: /gsg/drone_0/action\n"));
        assert!(y.contains("        offered_qos_profiles:\n          - history: keep_last\n            depth: 10\n"));
        assert!(y.contains("      message_count: 4\n"));
        assert!(y.contains("  relative_file_paths:\n    - patrol_0.mcap\n"));
        assert_eq!(scalar("a b"), "\"a b\"");
        assert_eq!(scalar("true"), "\"true\"");
    }
}
