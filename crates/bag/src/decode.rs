//! Decoding recorded payloads of every type gsg records into JSON (for `gsg bag dump`, the golden
//! test and rendering), with the same CDR code ros2-client uses on the wire.

use gsg_msgs::std_types::StringMsg;
use gsg_msgs::{RosMessage, from_cdr};

fn to_json<M: RosMessage + serde::Serialize + serde::de::DeserializeOwned>(
    bytes: &[u8],
) -> Result<serde_json::Value, String> {
    let m: M = from_cdr(bytes).map_err(|e| format!("not a valid {} payload: {e}", M::ROS_TYPE_NAME))?;
    serde_json::to_value(&m).map_err(|e| format!("{}: {e}", M::ROS_TYPE_NAME))
}

/// Decodes one CDR payload of ROS type `ros_type`; `None` for a type gsg does not know. Every
/// recorded type, and `std_msgs/msg/String`.
pub fn decode_json(ros_type: &str, bytes: &[u8]) -> Option<Result<serde_json::Value, String>> {
    gsg_msgs::with_recorded_type!(ros_type, |T| to_json::<T>(bytes))
        .or_else(|| (ros_type == StringMsg::ROS_TYPE_NAME).then(|| to_json::<StringMsg>(bytes)))
}

/// Whether [`decode_json`] knows `ros_type`.
pub fn known_type(ros_type: &str) -> bool {
    decode_json(ros_type, &[]).is_some()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_known_types_and_rejects_garbage() {
        let a = gsg_msgs::Action { agent_id: "drone_0".into(), action: 3, episode: 1, t: 2, ..Default::default() };
        let v = decode_json("gsg_msgs/msg/Action", &gsg_msgs::to_cdr(&a).unwrap()).unwrap().unwrap();
        assert_eq!(v["agent_id"], "drone_0");
        assert_eq!(v["action"], 3);
        let err = decode_json("gsg_msgs/msg/Action", &[0, 1, 0, 0, 1]).unwrap().unwrap_err();
        assert!(err.contains("gsg_msgs/msg/Action"), "{err}");
        assert!(decode_json("nope/msg/X", &[]).is_none());
        assert!(known_type("nav_msgs/msg/OccupancyGrid"));
    }
}
