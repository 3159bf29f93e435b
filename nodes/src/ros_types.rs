//! Standard ROS 2 message types the runtime publishes besides `gsg_msgs` (hand-written, field
//! order as in ROS 2 Jazzy).

use gsg_msgs::{Header, Time};
use serde::{Deserialize, Serialize};

/// `geometry_msgs/msg/Point`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `nav_msgs/msg/MapMetaData`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MapMetaData {
    pub map_load_time: Time,
    pub resolution: f32,
    pub width: u32,
    pub height: u32,
    pub origin: Pose,
}

/// `nav_msgs/msg/OccupancyGrid`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    pub header: Header,
    pub info: MapMetaData,
    pub data: Vec<i8>,
}

impl gsg_msgs::ros2_client::Message for OccupancyGrid {}

/// The park's density map as an occupancy grid: cell `(row, col)` at `data[row * N + col]`,
/// value `round(100 * density)`; one metre per cell, origin at the grid's corner (map `y` =
/// row index).
pub fn density_map(game: &gsg_core::Game, stamp: Time) -> OccupancyGrid {
    let n = game.n() as u32;
    OccupancyGrid {
        header: Header { stamp, frame_id: "park".into() },
        info: MapMetaData { map_load_time: stamp, resolution: 1.0, width: n, height: n, origin: Pose::default() },
        data: game.density().iter().map(|&d| (d * 100.0).round().clamp(0.0, 100.0) as i8).collect(),
    }
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `std_msgs/msg/ColorRGBA`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRGBA {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

/// `builtin_interfaces/msg/Duration`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/UVCoordinate`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UVCoordinate {
    pub u: f32,
    pub v: f32,
}

/// `visualization_msgs/msg/MeshFile`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/Marker` (ROS 2 Jazzy: with the texture and mesh-file fields).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    pub r#type: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRGBA,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRGBA>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UVCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    pub const CUBE: i32 = 1;
    pub const SPHERE: i32 = 2;
    pub const CYLINDER: i32 = 3;
    pub const ADD: i32 = 0;
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

impl gsg_msgs::ros2_client::Message for MarkerArray {}

fn rgba(r: f32, g: f32, b: f32, a: f32) -> ColorRGBA {
    ColorRGBA { r, g, b, a }
}

/// The agents of a world state as markers (SPEC §3): rangers green cylinders, drones blue cubes
/// (grey while signalling, yellow while notifying), attackers red spheres (faded once captured or
/// fled). Cell `(row, col)` is at `x = col + 0.5`, `y = row + 0.5` (the map's frame).
pub fn markers(ws: &gsg_msgs::WorldState) -> MarkerArray {
    let mut out = Vec::new();
    let mut add = |kind: i32, cell: &gsg_msgs::Cell, z: f64, color: ColorRGBA| {
        let id = out.len() as i32;
        out.push(Marker {
            header: ws.header.clone(),
            ns: "gsg".into(),
            id,
            r#type: kind,
            action: Marker::ADD,
            pose: Pose {
                position: Point { x: f64::from(cell.col) + 0.5, y: f64::from(cell.row) + 0.5, z },
                orientation: Quaternion::default(),
            },
            scale: Vector3 { x: 0.6, y: 0.6, z: 0.6 },
            color,
            ..Marker::default()
        });
    };
    for (i, c) in ws.drones.iter().enumerate() {
        let color = match ws.drone_comm.get(i).copied() {
            Some(gsg_msgs::TeamState::COMM_SIGNAL) => rgba(0.6, 0.6, 0.6, 1.0),
            Some(gsg_msgs::TeamState::COMM_NOTIFY) => rgba(1.0, 0.9, 0.0, 1.0),
            _ => rgba(0.1, 0.3, 1.0, 1.0),
        };
        add(Marker::CUBE, c, 1.5, color);
    }
    for c in &ws.rangers {
        add(Marker::CYLINDER, c, 0.3, rgba(0.1, 0.8, 0.1, 1.0));
    }
    for (i, c) in ws.attackers.iter().enumerate() {
        let present = ws.attacker_status.get(i).is_some_and(|&s| s <= gsg_msgs::AgentSensor::STATUS_FLEEING);
        add(Marker::SPHERE, c, 0.3, rgba(0.9, 0.1, 0.1, if present { 1.0 } else { 0.3 }));
    }
    MarkerArray { markers: out }
}
