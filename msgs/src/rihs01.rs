//! RIHS01 type hashes (ROS 2 Iron and later, REP-2011 "type description distribution"): the
//! SHA-256 of a canonical JSON of the type's description — its fields (name, type id, capacity,
//! string capacity, nested type name) and, sorted by name, those of every type it refers to;
//! constants, comments and default values do not count. rosbag2 stores it per topic
//! (`type_description_hash`) and ROS 2 Jazzy compares it on the wire.
//!
//! The JSON layout (key order, `", "` and `": "` separators) is the one `rosidl_generator_type_description`
//! hashes; `tests/peers/bag_check.py` checks our figures against `rosbags`' independent code and
//! the ROS 2 Jazzy type store.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::idl::{self, BaseType, Primitive};

/// Why a type could not be hashed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HashError {
    #[error("unknown message type `{0}` (not in gsg_msgs, nor in msgs/ros_deps)")]
    Unknown(String),
    #[error("definition of `{ty}` does not parse: line {line}: {message}")]
    Parse { ty: String, line: usize, message: String },
}

/// `type_id` values of `type_description_interfaces/msg/FieldType`.
fn type_id(base: &BaseType) -> u8 {
    match base {
        BaseType::Msg { .. } => 1,
        BaseType::String => 17,
        BaseType::Primitive(p) => match p {
            Primitive::Int8 => 2,
            Primitive::Uint8 => 3,
            Primitive::Int16 => 4,
            Primitive::Uint16 => 5,
            Primitive::Int32 => 6,
            Primitive::Uint32 => 7,
            Primitive::Int64 => 8,
            Primitive::Uint64 => 9,
            Primitive::Float32 => 10,
            Primitive::Float64 => 11,
            Primitive::Char => 13,
            Primitive::Bool => 15,
            Primitive::Byte => 16,
        },
    }
}

/// An unbounded sequence of a type adds this to its id.
const UNBOUNDED_SEQUENCE: u8 = 144;

/// `pkg/msg/Name` for `pkg/Name` or `pkg/msg/Name`.
fn full_name(name: &str) -> String {
    match name.split('/').collect::<Vec<_>>().as_slice() {
        [pkg, ty] => format!("{pkg}/msg/{ty}"),
        _ => name.to_string(),
    }
}

/// One type's `{"type_name": ..., "fields": [...]}`, and its direct dependencies.
fn describe(ros_name: &str) -> Result<(String, Vec<String>), HashError> {
    let text = crate::definition(ros_name).ok_or_else(|| HashError::Unknown(ros_name.to_string()))?;
    let parts: Vec<&str> = ros_name.split('/').collect();
    let (pkg, name) = (parts[0], parts[parts.len() - 1]);
    let spec = idl::parse_msg(pkg, name, text).map_err(|e| HashError::Parse {
        ty: ros_name.to_string(),
        line: e.line,
        message: e.message.clone(),
    })?;
    let mut fields = Vec::new();
    let mut deps = Vec::new();
    for f in &spec.fields {
        let nested = match &f.ty.base {
            BaseType::Msg { package, name } => {
                let dep = format!("{package}/msg/{name}");
                deps.push(dep.clone());
                dep
            }
            _ => String::new(),
        };
        let id = type_id(&f.ty.base) + if f.ty.is_array { UNBOUNDED_SEQUENCE } else { 0 };
        fields.push(format!(
            "{{\"name\": \"{}\", \"type\": {{\"type_id\": {id}, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"{nested}\"}}}}",
            f.name
        ));
    }
    if fields.is_empty() {
        // An empty message gets one placeholder member, as rosidl does.
        fields.push(
            "{\"name\": \"structure_needs_at_least_one_member\", \"type\": {\"type_id\": 3, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"\"}}"
                .to_string(),
        );
    }
    Ok((format!("{{\"type_name\": \"{ros_name}\", \"fields\": [{}]}}", fields.join(", ")), deps))
}

/// The canonical type-description JSON that RIHS01 hashes.
pub fn type_description_json(ros_name: &str) -> Result<String, HashError> {
    let root = full_name(ros_name);
    let (main, mut stack) = describe(&root)?;
    let mut referenced: BTreeMap<String, String> = BTreeMap::new();
    while let Some(dep) = stack.pop() {
        if dep == root || referenced.contains_key(&dep) {
            continue;
        }
        let (desc, more) = describe(&dep)?;
        referenced.insert(dep, desc);
        stack.extend(more);
    }
    let mut out = String::new();
    let refs: Vec<&str> = referenced.values().map(String::as_str).collect();
    write!(out, "{{\"type_description\": {main}, \"referenced_type_descriptions\": [{}]}}", refs.join(", "))
        .expect("writing to a String");
    Ok(out)
}

/// `RIHS01_<64 hex digits>` of a message type known to this crate (`gsg_msgs/msg/WorldState`,
/// `std_msgs/msg/Header`; `pkg/Type` is accepted too).
pub fn type_hash(ros_name: &str) -> Result<String, HashError> {
    use sha2::Digest as _;
    let json = type_description_json(ros_name)?;
    let digest = sha2::Sha256::digest(json.as_bytes());
    let mut out = String::from("RIHS01_");
    for b in digest {
        write!(out, "{b:02x}").expect("writing to a String");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    // Figures ROS 2 Jazzy computes (`ros2 interface`/rosidl; the same in rosbags' Jazzy type store).
    #[test]
    fn standard_types_hash_like_ros2_jazzy() {
        for (ty, want) in [
            ("std_msgs/msg/String", "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"),
            ("std_msgs/msg/Header", "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01"),
            ("nav_msgs/msg/OccupancyGrid", "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7"),
            (
                "visualization_msgs/msg/MarkerArray",
                "RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf",
            ),
            ("rosgraph_msgs/msg/Clock", "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564"),
        ] {
            assert_eq!(type_hash(ty).unwrap(), want, "{ty}");
        }
    }

    #[test]
    fn every_gsg_type_hashes_and_differs() {
        let mut seen = std::collections::BTreeSet::new();
        for ty in crate::msg::ALL {
            let h = type_hash(ty).unwrap();
            assert!(h.starts_with("RIHS01_") && h.len() == 7 + 64, "{h}");
            assert!(seen.insert(h), "{ty} hashes like another type");
        }
        assert_eq!(type_hash("gsg_msgs/Cell").unwrap(), type_hash("gsg_msgs/msg/Cell").unwrap());
    }

    #[test]
    fn unknown_types_are_errors() {
        assert_eq!(type_hash("nope_msgs/msg/X"), Err(HashError::Unknown("nope_msgs/msg/X".into())));
    }

    #[test]
    fn description_lists_references_sorted_and_once() {
        let json = type_description_json("gsg_msgs/msg/WorldState").unwrap();
        let refs = json.split("\"referenced_type_descriptions\"").nth(1).unwrap();
        let names: Vec<&str> = refs.split("\"type_name\": \"").skip(1).map(|s| s.split('"').next().unwrap()).collect();
        assert_eq!(names, ["builtin_interfaces/msg/Time", "gsg_msgs/msg/Cell", "std_msgs/msg/Header"]);
    }
}
