//! The standard ROS 2 messages the world publishes besides `gsg_msgs`: the density map and the
//! agents' markers (the types are in `gsg_msgs::std_types`).

pub use gsg_msgs::std_types::*;
use gsg_msgs::{Header, Time};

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

fn rgba(r: f32, g: f32, b: f32, a: f32) -> ColorRGBA {
    ColorRGBA { r, g, b, a }
}

/// The agents of a world state as markers (contract §3): rangers green cylinders, drones blue cubes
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
