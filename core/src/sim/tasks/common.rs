//! What the tasks share: gripper widths and speeds, the objects' sizes, building objects from
//! parts, and the legs every plan is made of (a precise leg, a dwell, a free move, a pick).

use crate::sim::franka::GRIPPER_MAX_WIDTH_M;
use crate::sim::scene::{ObjectSpec, Part, PartShape};

use super::Leg;

pub(super) const OPEN: f64 = GRIPPER_MAX_WIDTH_M;
pub(super) const CLOSED: f64 = 0.0;

pub(super) fn leg(
    to_m: [f64; 3],
    yaw_rad: f64,
    gripper_m: f64,
    speed_m_s: f64,
    precise: bool,
    subtask: &'static str,
) -> Leg {
    Leg {
        to_m,
        yaw_rad,
        pitch_rad: 0.0,
        gripper_m,
        speed_m_s,
        min_duration_s: 0.3,
        precise,
        subtask,
        may_hesitate: false,
        guide: None,
    }
}

pub(super) fn dwell(at: [f64; 3], yaw_rad: f64, gripper_m: f64, seconds: f64, subtask: &'static str) -> Leg {
    Leg {
        to_m: at,
        yaw_rad,
        pitch_rad: 0.0,
        gripper_m,
        speed_m_s: 1.0,
        min_duration_s: seconds,
        precise: true,
        subtask,
        may_hesitate: false,
        guide: None,
    }
}

pub(super) fn free(to_m: [f64; 3], yaw_rad: f64, gripper_m: f64, subtask: &'static str) -> Leg {
    Leg {
        to_m,
        yaw_rad,
        pitch_rad: 0.0,
        gripper_m,
        speed_m_s: FREE_SPEED_M_S,
        min_duration_s: 0.5,
        precise: false,
        subtask,
        may_hesitate: true,
        guide: None,
    }
}

/// Typical teleoperation speeds (m/s): slow, as GELLO sessions are (the paper's plug
/// insertion took 46 s at normal speed).
pub(super) const FREE_SPEED_M_S: f64 = 0.09;
pub(super) const APPROACH_SPEED_M_S: f64 = 0.03;
pub(super) const CARRY_SPEED_M_S: f64 = 0.07;
pub(super) const TOWER_CARRY_SPEED_M_S: f64 = 0.11;

pub(super) fn cylinder(radius_m: f64, height_m: f64) -> Part {
    Part {
        shape: PartShape::Cylinder { radius_m, half_height_m: height_m / 2.0 },
        offset_m: [0.0, 0.0, height_m / 2.0],
    }
}

pub(super) fn cuboid(size_m: [f64; 3], offset_m: [f64; 3]) -> Part {
    Part { shape: PartShape::Cuboid { half_extents_m: size_m.map(|s| s / 2.0) }, offset_m }
}

pub(super) fn object(
    name: &str,
    parts: Vec<Part>,
    mass_kg: f64,
    position_m: [f64; 3],
    yaw_rad: f64,
    color: [f32; 3],
) -> ObjectSpec {
    ObjectSpec { name: name.into(), parts, mass_kg, fixed: false, position_m, yaw_rad, friction: 0.6, color }
}

pub(super) fn fixture(mut spec: ObjectSpec) -> ObjectSpec {
    spec.fixed = true;
    spec
}

/// An open box (floor and four walls) of the given inner size, its floor on the table.
pub(super) fn open_box(inner_m: [f64; 2], wall_height_m: f64, wall_m: f64) -> Vec<Part> {
    let [ix, iy] = inner_m;
    let (ox, oy) = (ix / 2.0 + wall_m / 2.0, iy / 2.0 + wall_m / 2.0);
    let h = wall_height_m;
    vec![
        cuboid([ix + 2.0 * wall_m, iy + 2.0 * wall_m, wall_m], [0.0, 0.0, wall_m / 2.0]),
        cuboid([wall_m, iy + 2.0 * wall_m, h], [ox, 0.0, h / 2.0]),
        cuboid([wall_m, iy + 2.0 * wall_m, h], [-ox, 0.0, h / 2.0]),
        cuboid([ix, wall_m, h], [0.0, oy, h / 2.0]),
        cuboid([ix, wall_m, h], [0.0, -oy, h / 2.0]),
    ]
}

/// A bowl: a floor disc and a ring of wall boxes.
pub(super) fn bowl_parts(outer_radius_m: f64, height_m: f64, wall_m: f64) -> Vec<Part> {
    let mut parts = vec![cylinder(outer_radius_m - wall_m, wall_m)];
    let pieces = 16;
    let mid = outer_radius_m - wall_m / 2.0;
    let chord = 2.0 * outer_radius_m * (std::f64::consts::PI / pieces as f64).tan();
    for k in 0..pieces {
        let a = k as f64 * std::f64::consts::TAU / pieces as f64;
        // Boxes along the ring, approximated axis-aligned in pairs of orientations: rotate by
        // snapping each piece to the nearer axis; 16 pieces keep the outline round enough.
        let (s, c) = a.sin_cos();
        let size = if c.abs() > s.abs() { [wall_m, chord, height_m] } else { [chord, wall_m, height_m] };
        parts.push(cuboid(size, [mid * c, mid * s, height_m / 2.0]));
    }
    parts
}

// Object dimensions shared by the layouts, the plans and the predicates.
pub(super) const CUP_RADIUS_M: f64 = 0.03;
pub(super) const CUP_HEIGHT_M: f64 = 0.08;
/// Water stands 8 mm below the rim.
pub(super) const CUP_FREEBOARD_M: f64 = 0.008;
pub(super) const PLATE_RADIUS_M: f64 = 0.08;
pub(super) const PLATE_HEIGHT_M: f64 = 0.012;
pub(super) const BOWL_RADIUS_M: f64 = 0.075;
pub(super) const BLOCK_BOTTOM_M: [f64; 3] = [0.04, 0.04, 0.05];
pub(super) const BLOCK_UPPER_M: [f64; 3] = [0.025, 0.025, 0.045];
pub(super) const PLATFORM_M: [f64; 3] = [0.12, 0.12, 0.02];
pub(super) const PEG_WIDTH_M: f64 = 0.02;
pub(super) const PEG_HEIGHT_M: f64 = 0.07;
pub(super) const SOCKET_HOLE_M: f64 = 0.026;
pub(super) const SOCKET_HEIGHT_M: f64 = 0.03;
pub(super) const FRUIT_RADIUS_M: f64 = 0.028;
pub(super) const FRUIT_HEIGHT_M: f64 = 0.05;
pub(super) const CONTAINER_M: [f64; 3] = [0.04, 0.04, 0.07];
pub(super) const BASKET_INNER_M: [f64; 2] = [0.16, 0.16];
pub(super) const BASKET_WALL_HEIGHT_M: f64 = 0.06;

/// A dinner plate (free, but heavy enough to stay put when something is set on it).
pub(super) fn plate(at: [f64; 3]) -> ObjectSpec {
    object("plate", vec![cylinder(PLATE_RADIUS_M, PLATE_HEIGHT_M)], 0.4, at, 0.0, [0.9, 0.9, 0.88])
}

pub(super) const WHITE: [f32; 3] = [0.9, 0.9, 0.88];

/// The yaw (mod π/2) nearest to 0 that lines the fingers up with a box's faces.
pub(super) fn grasp_yaw(object_yaw_rad: f64) -> f64 {
    let quarter = std::f64::consts::FRAC_PI_2;
    object_yaw_rad - (object_yaw_rad / quarter).round() * quarter
}

/// The yaw (mod π) nearest 0: the hand looks the same turned half round.
pub(super) fn symmetric_yaw(yaw_rad: f64) -> f64 {
    let half = std::f64::consts::PI;
    yaw_rad - (yaw_rad / half).round() * half
}

/// The point above an object at height `z_m`.
pub(super) fn above(at: [f64; 3], z_m: f64) -> [f64; 3] {
    [at[0], at[1], z_m]
}

pub(super) const TRANSIT_Z_M: f64 = 0.2;

/// Reach above an object, lower the open hand to `grasp_z_m` and close it.
pub(super) fn pick(at: [f64; 3], yaw: f64, grasp_z_m: f64, subtask: &'static str) -> Vec<Leg> {
    vec![
        // Hovering well above the object first, as people do, leaves room for an arm that lags.
        free(above(at, grasp_z_m + 0.12), yaw, OPEN, "move above the object"),
        leg(above(at, grasp_z_m + 0.02), yaw, OPEN, APPROACH_SPEED_M_S, true, subtask),
        leg(above(at, grasp_z_m), yaw, OPEN, APPROACH_SPEED_M_S * 0.6, true, subtask),
        dwell(above(at, grasp_z_m), yaw, CLOSED, 0.8, subtask),
    ]
}
