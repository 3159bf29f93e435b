//! The standard ROS 2 (Jazzy) message types the runtime publishes besides `gsg_msgs`: the map
//! (`nav_msgs/msg/OccupancyGrid`), the markers (`visualization_msgs/msg/MarkerArray`) and the
//! clock (`rosgraph_msgs/msg/Clock`), with the types they contain. Hand-written, fields in the order
//! of their definitions in `ros_deps/` (which a test checks), so the CDR is what ROS 2 sends.

use serde::{Deserialize, Serialize};

use crate::{Header, Time};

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

/// `rosgraph_msgs/msg/Clock`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    pub clock: Time,
}

/// `std_msgs/msg/String`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StringMsg {
    pub data: String,
}

macro_rules! standard {
    ($ty:ident, $pkg:literal, $name:literal, [$($dep:literal),*]) => {
        impl crate::RosMessage for $ty {
            const PACKAGE: &'static str = $pkg;
            const KIND: &'static str = "msg";
            const NAME: &'static str = $name;
            const ROS_TYPE_NAME: &'static str = concat!($pkg, "/msg/", $name);
            const DDS_TYPE_NAME: &'static str = concat!($pkg, "::msg::dds_::", $name, "_");
            const DEFINITION: &'static str =
                include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/ros_deps/", $pkg, "/msg/", $name, ".msg"));
            const DEPENDENCIES: &'static [&'static str] = &[$($dep),*];
        }

        impl ros2_client::Message for $ty {}
    };
}

standard!(Point, "geometry_msgs", "Point", []);
standard!(Quaternion, "geometry_msgs", "Quaternion", []);
standard!(Pose, "geometry_msgs", "Pose", ["geometry_msgs/msg/Point", "geometry_msgs/msg/Quaternion"]);
standard!(Vector3, "geometry_msgs", "Vector3", []);
standard!(
    MapMetaData,
    "nav_msgs",
    "MapMetaData",
    [
        "builtin_interfaces/msg/Time",
        "geometry_msgs/msg/Pose",
        "geometry_msgs/msg/Point",
        "geometry_msgs/msg/Quaternion"
    ]
);
standard!(
    OccupancyGrid,
    "nav_msgs",
    "OccupancyGrid",
    [
        "std_msgs/msg/Header",
        "builtin_interfaces/msg/Time",
        "nav_msgs/msg/MapMetaData",
        "geometry_msgs/msg/Pose",
        "geometry_msgs/msg/Point",
        "geometry_msgs/msg/Quaternion"
    ]
);
standard!(ColorRGBA, "std_msgs", "ColorRGBA", []);
standard!(Duration, "builtin_interfaces", "Duration", []);
standard!(CompressedImage, "sensor_msgs", "CompressedImage", ["std_msgs/msg/Header", "builtin_interfaces/msg/Time"]);
standard!(UVCoordinate, "visualization_msgs", "UVCoordinate", []);
standard!(MeshFile, "visualization_msgs", "MeshFile", []);
standard!(
    Marker,
    "visualization_msgs",
    "Marker",
    [
        "std_msgs/msg/Header",
        "builtin_interfaces/msg/Time",
        "geometry_msgs/msg/Pose",
        "geometry_msgs/msg/Point",
        "geometry_msgs/msg/Quaternion",
        "geometry_msgs/msg/Vector3",
        "std_msgs/msg/ColorRGBA",
        "builtin_interfaces/msg/Duration",
        "sensor_msgs/msg/CompressedImage",
        "visualization_msgs/msg/UVCoordinate",
        "visualization_msgs/msg/MeshFile"
    ]
);
standard!(
    MarkerArray,
    "visualization_msgs",
    "MarkerArray",
    [
        "visualization_msgs/msg/Marker",
        "std_msgs/msg/Header",
        "builtin_interfaces/msg/Time",
        "geometry_msgs/msg/Pose",
        "geometry_msgs/msg/Point",
        "geometry_msgs/msg/Quaternion",
        "geometry_msgs/msg/Vector3",
        "std_msgs/msg/ColorRGBA",
        "builtin_interfaces/msg/Duration",
        "sensor_msgs/msg/CompressedImage",
        "visualization_msgs/msg/UVCoordinate",
        "visualization_msgs/msg/MeshFile"
    ]
);
standard!(Clock, "rosgraph_msgs", "Clock", ["builtin_interfaces/msg/Time"]);
standard!(StringMsg, "std_msgs", "String", []);
