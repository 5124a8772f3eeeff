//! The paper's five tasks on the simulated tabletop: seeded random object placement, the
//! demonstrator's plan (hand waypoints with what each part of the task is and whether it
//! genuinely needs precision), and the success predicate.
//!
//! Sizes are in metres, masses in kilograms. What "precise" means per task — the ground truth
//! the demonstrator records, never shown to a labeller:
//! - pick-and-place: reaching into the grasp, the grasp, carrying the full cup (it spills when
//!   its 50 ms mean horizontal acceleration exceeds g·freeboard/radius, the quasi-static slosh
//!   limit: liquid is not simulated), setting it on the plate and letting go.
//! - push-cup: lowering behind the cup and the push until it touches the bowl's outside.
//! - tower-transfer: everything from the grasp of the bottom block until the released tower
//!   stands on the platform (the two upper blocks are free and topple under hard accelerations).
//! - plug-insertion: the grasp, the alignment above the socket and the insertion of a square
//!   plug (3 mm clearance per side; square, because a round one pivots between flat finger
//!   pads, which touch it in one point each).
//! - table-sorting: each grasp and each placement; the carries in between are free.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::resample::Rates;
use crate::sim::franka::GRIPPER_MAX_WIDTH_M;
use crate::sim::scene::{ObjectSpec, Part, PartShape, Scene};

/// The five tasks of the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskKind {
    PickAndPlace,
    PushCup,
    TowerTransfer,
    PlugInsertion,
    TableSorting,
}

impl TaskKind {
    pub const ALL: [TaskKind; 5] = [
        TaskKind::PickAndPlace,
        TaskKind::PushCup,
        TaskKind::TowerTransfer,
        TaskKind::PlugInsertion,
        TaskKind::TableSorting,
    ];

    pub fn name(self) -> &'static str {
        match self {
            TaskKind::PickAndPlace => "pick-and-place",
            TaskKind::PushCup => "push-cup",
            TaskKind::TowerTransfer => "tower-transfer",
            TaskKind::PlugInsertion => "plug-insertion",
            TaskKind::TableSorting => "table-sorting",
        }
    }

    /// The task description a labeller (or a VLM) is given.
    pub fn description(self) -> &'static str {
        match self {
            TaskKind::PickAndPlace => "Pick up the cup full of water and place it on the plate without spilling.",
            TaskKind::PushCup => "Push the cup until it touches the outside of the bowl, without pushing the bowl.",
            TaskKind::TowerTransfer => {
                "Move the tower of three stacked blocks onto the platform without knocking it over."
            }
            TaskKind::PlugInsertion => "Pick up the plug and insert it into the socket.",
            TaskKind::TableSorting => "Put the two fruits on the plate and the two containers into the basket.",
        }
    }

    /// The rates the paper used for this task (speed-up, maintain-speed).
    pub fn paper_rates(self) -> Rates {
        match self {
            TaskKind::PlugInsertion | TaskKind::TableSorting => Rates { speed_up: 3.0, maintain_speed: 1.0 },
            _ => Rates { speed_up: 4.0, maintain_speed: 2.0 },
        }
    }
}

impl std::str::FromStr for TaskKind {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        TaskKind::ALL.into_iter().find(|t| t.name() == text).ok_or_else(|| {
            let names: Vec<&str> = TaskKind::ALL.iter().map(|t| t.name()).collect();
            format!("unknown task `{text}` (expected one of: {})", names.join(", "))
        })
    }
}

/// A task's objects, placed for one seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    pub task: TaskKind,
    pub seed: u64,
    pub objects: Vec<ObjectSpec>,
}

/// One leg of the demonstrator's plan: where the tool centre point goes, how fast a person
/// would move there, and what the gripper does.
#[derive(Clone, Debug, PartialEq)]
pub struct Leg {
    pub to_m: [f64; 3],
    pub yaw_rad: f64,
    /// 0: the hand points down; π/2: it points horizontally along its yaw (a side grasp).
    pub pitch_rad: f64,
    /// Gripper width commanded during the leg (0 closes on whatever is between the fingers).
    pub gripper_m: f64,
    /// Mean speed a person moves at here (m/s).
    pub speed_m_s: f64,
    /// Shortest duration (e.g. waiting for the fingers to close).
    pub min_duration_s: f64,
    /// Whether this part genuinely needs precision (ground truth).
    pub precise: bool,
    pub subtask: &'static str,
    /// Whether a person might hesitate before this leg (only ever before free legs).
    pub may_hesitate: bool,
    /// The held object the person watches here: they line it up with the target instead of
    /// the hand (e.g. the plug over the socket).
    pub guide: Option<&'static str>,
}

const OPEN: f64 = GRIPPER_MAX_WIDTH_M;
const CLOSED: f64 = 0.0;

fn leg(to_m: [f64; 3], yaw_rad: f64, gripper_m: f64, speed_m_s: f64, precise: bool, subtask: &'static str) -> Leg {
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

fn dwell(at: [f64; 3], yaw_rad: f64, gripper_m: f64, seconds: f64, subtask: &'static str) -> Leg {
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

fn free(to_m: [f64; 3], yaw_rad: f64, gripper_m: f64, subtask: &'static str) -> Leg {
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
const FREE_SPEED_M_S: f64 = 0.09;
const APPROACH_SPEED_M_S: f64 = 0.03;
const CARRY_SPEED_M_S: f64 = 0.07;
const TOWER_CARRY_SPEED_M_S: f64 = 0.11;

fn cylinder(radius_m: f64, height_m: f64) -> Part {
    Part {
        shape: PartShape::Cylinder { radius_m, half_height_m: height_m / 2.0 },
        offset_m: [0.0, 0.0, height_m / 2.0],
    }
}

fn cuboid(size_m: [f64; 3], offset_m: [f64; 3]) -> Part {
    Part { shape: PartShape::Cuboid { half_extents_m: size_m.map(|s| s / 2.0) }, offset_m }
}

fn object(
    name: &str,
    parts: Vec<Part>,
    mass_kg: f64,
    position_m: [f64; 3],
    yaw_rad: f64,
    color: [f32; 3],
) -> ObjectSpec {
    ObjectSpec { name: name.into(), parts, mass_kg, fixed: false, position_m, yaw_rad, friction: 0.6, color }
}

fn fixture(mut spec: ObjectSpec) -> ObjectSpec {
    spec.fixed = true;
    spec
}

/// An open box (floor and four walls) of the given inner size, its floor on the table.
fn open_box(inner_m: [f64; 2], wall_height_m: f64, wall_m: f64) -> Vec<Part> {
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
fn bowl_parts(outer_radius_m: f64, height_m: f64, wall_m: f64) -> Vec<Part> {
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
const CUP_RADIUS_M: f64 = 0.03;
const CUP_HEIGHT_M: f64 = 0.08;
/// Water stands 8 mm below the rim.
const CUP_FREEBOARD_M: f64 = 0.008;
const PLATE_RADIUS_M: f64 = 0.08;
const PLATE_HEIGHT_M: f64 = 0.012;
const BOWL_RADIUS_M: f64 = 0.075;
const BLOCK_BOTTOM_M: [f64; 3] = [0.04, 0.04, 0.05];
const BLOCK_UPPER_M: [f64; 3] = [0.025, 0.025, 0.045];
const PLATFORM_M: [f64; 3] = [0.12, 0.12, 0.02];
const PEG_WIDTH_M: f64 = 0.02;
const PEG_HEIGHT_M: f64 = 0.07;
const SOCKET_HOLE_M: f64 = 0.026;
const SOCKET_HEIGHT_M: f64 = 0.03;
const FRUIT_RADIUS_M: f64 = 0.028;
const FRUIT_HEIGHT_M: f64 = 0.05;
const CONTAINER_M: [f64; 3] = [0.04, 0.04, 0.07];
const BASKET_INNER_M: [f64; 2] = [0.16, 0.16];
const BASKET_WALL_HEIGHT_M: f64 = 0.06;

/// A dinner plate (free, but heavy enough to stay put when something is set on it).
fn plate(at: [f64; 3]) -> ObjectSpec {
    object("plate", vec![cylinder(PLATE_RADIUS_M, PLATE_HEIGHT_M)], 0.4, at, 0.0, [0.9, 0.9, 0.88])
}

/// Seeded placement of a task's objects.
pub fn layout(task: TaskKind, seed: u64) -> Layout {
    let mut rng = fastrand::Rng::with_seed(seed ^ 0x766f_6c74_7369_6d00);
    let mut uniform = |lo: f64, hi: f64| lo + (hi - lo) * rng.f64();
    let white = [0.9, 0.9, 0.88];
    let objects = match task {
        TaskKind::PickAndPlace => vec![
            object(
                "cup",
                vec![cylinder(CUP_RADIUS_M, CUP_HEIGHT_M)],
                0.25,
                [uniform(0.42, 0.55), uniform(0.12, 0.22), 0.0],
                0.0,
                [0.2, 0.45, 0.85],
            ),
            plate([uniform(0.45, 0.58), uniform(-0.22, -0.1), 0.0]),
        ],
        TaskKind::PushCup => {
            let bowl = [uniform(0.5, 0.6), uniform(-0.2, -0.1), 0.0];
            vec![
                object(
                    "cup",
                    vec![cylinder(CUP_RADIUS_M, CUP_HEIGHT_M)],
                    0.1,
                    [bowl[0] + uniform(-0.03, 0.03), bowl[1] + uniform(0.25, 0.3), 0.0],
                    0.0,
                    [0.85, 0.35, 0.2],
                ),
                object("bowl", bowl_parts(BOWL_RADIUS_M, 0.05, 0.006), 0.35, bowl, 0.0, white),
            ]
        }
        TaskKind::TowerTransfer => {
            let at = [uniform(0.38, 0.46), uniform(0.08, 0.16), 0.0];
            let yaw = uniform(-0.3, 0.3);
            let bottom_top = BLOCK_BOTTOM_M[2];
            vec![
                object(
                    "block-bottom",
                    vec![cuboid(BLOCK_BOTTOM_M, [0.0, 0.0, BLOCK_BOTTOM_M[2] / 2.0])],
                    0.08,
                    at,
                    yaw,
                    [0.8, 0.2, 0.2],
                ),
                object(
                    "block-middle",
                    vec![cuboid(BLOCK_UPPER_M, [0.0, 0.0, BLOCK_UPPER_M[2] / 2.0])],
                    0.03,
                    [at[0], at[1], bottom_top],
                    yaw,
                    [0.2, 0.7, 0.3],
                ),
                object(
                    "block-top",
                    vec![cuboid(BLOCK_UPPER_M, [0.0, 0.0, BLOCK_UPPER_M[2] / 2.0])],
                    0.03,
                    [at[0], at[1], bottom_top + BLOCK_UPPER_M[2]],
                    yaw,
                    [0.2, 0.3, 0.8],
                ),
                fixture(object(
                    "platform",
                    vec![cuboid(PLATFORM_M, [0.0, 0.0, PLATFORM_M[2] / 2.0])],
                    1.0,
                    [uniform(0.38, 0.46), uniform(-0.2, -0.12), 0.0],
                    0.0,
                    white,
                )),
            ]
        }
        TaskKind::PlugInsertion => {
            let wall = 0.02;
            let outer = SOCKET_HOLE_M + 2.0 * wall;
            let o = SOCKET_HOLE_M / 2.0 + wall / 2.0;
            let h = SOCKET_HEIGHT_M;
            let socket = vec![
                cuboid([wall, outer, h], [o, 0.0, h / 2.0]),
                cuboid([wall, outer, h], [-o, 0.0, h / 2.0]),
                cuboid([SOCKET_HOLE_M, wall, h], [0.0, o, h / 2.0]),
                cuboid([SOCKET_HOLE_M, wall, h], [0.0, -o, h / 2.0]),
            ];
            vec![
                object(
                    "plug",
                    vec![cuboid([PEG_WIDTH_M, PEG_WIDTH_M, PEG_HEIGHT_M], [0.0, 0.0, PEG_HEIGHT_M / 2.0])],
                    0.04,
                    [uniform(0.42, 0.52), uniform(0.1, 0.2), 0.0],
                    0.0,
                    [0.95, 0.75, 0.1],
                ),
                fixture(object(
                    "socket",
                    socket,
                    1.0,
                    [uniform(0.5, 0.58), uniform(-0.18, -0.08), 0.0],
                    0.0,
                    [0.3, 0.3, 0.32],
                )),
            ]
        }
        TaskKind::TableSorting => {
            let fruit = |name: &str, at: [f64; 3], color| {
                object(name, vec![cylinder(FRUIT_RADIUS_M, FRUIT_HEIGHT_M)], 0.1, at, 0.0, color)
            };
            let container = |name: &str, at: [f64; 3], yaw, color| {
                object(name, vec![cuboid(CONTAINER_M, [0.0, 0.0, CONTAINER_M[2] / 2.0])], 0.08, at, yaw, color)
            };
            let xs = [0.42, 0.5, 0.58];
            vec![
                fruit("apple", [xs[0] + uniform(-0.02, 0.02), uniform(0.08, 0.12), 0.0], [0.8, 0.1, 0.1]),
                fruit("orange", [xs[1] + uniform(-0.02, 0.02), uniform(0.2, 0.25), 0.0], [0.95, 0.55, 0.1]),
                container(
                    "jar",
                    [xs[2] + uniform(-0.02, 0.02), uniform(0.08, 0.12), 0.0],
                    uniform(-0.3, 0.3),
                    [0.6, 0.6, 0.9],
                ),
                container(
                    "box",
                    [xs[0] + uniform(-0.02, 0.02), uniform(0.25, 0.3), 0.0],
                    uniform(-0.3, 0.3),
                    [0.6, 0.4, 0.2],
                ),
                plate([uniform(0.4, 0.46), uniform(-0.2, -0.15), 0.0]),
                fixture(object(
                    "basket",
                    open_box(BASKET_INNER_M, BASKET_WALL_HEIGHT_M, 0.01),
                    1.0,
                    [uniform(0.58, 0.62), uniform(-0.22, -0.16), 0.0],
                    0.0,
                    [0.55, 0.4, 0.25],
                )),
            ]
        }
    };
    Layout { task, seed, objects }
}

impl Layout {
    fn spec(&self, name: &str) -> &ObjectSpec {
        self.objects.iter().find(|o| o.name == name).unwrap_or_else(|| panic!("layout has no `{name}`"))
    }

    fn at(&self, name: &str) -> [f64; 3] {
        self.spec(name).position_m
    }
}

/// The yaw (mod π/2) nearest to 0 that lines the fingers up with a box's faces.
fn grasp_yaw(object_yaw_rad: f64) -> f64 {
    let quarter = std::f64::consts::FRAC_PI_2;
    object_yaw_rad - (object_yaw_rad / quarter).round() * quarter
}

/// The yaw (mod π) nearest 0: the hand looks the same turned half round.
fn symmetric_yaw(yaw_rad: f64) -> f64 {
    let half = std::f64::consts::PI;
    yaw_rad - (yaw_rad / half).round() * half
}

/// The point above an object at height `z_m`.
fn above(at: [f64; 3], z_m: f64) -> [f64; 3] {
    [at[0], at[1], z_m]
}

const TRANSIT_Z_M: f64 = 0.2;

/// Reach above an object, lower the open hand to `grasp_z_m` and close it.
fn pick(at: [f64; 3], yaw: f64, grasp_z_m: f64, subtask: &'static str) -> Vec<Leg> {
    vec![
        // Hovering well above the object first, as people do, leaves room for an arm that lags.
        free(above(at, grasp_z_m + 0.12), yaw, OPEN, "move above the object"),
        leg(above(at, grasp_z_m + 0.02), yaw, OPEN, APPROACH_SPEED_M_S, true, subtask),
        leg(above(at, grasp_z_m), yaw, OPEN, APPROACH_SPEED_M_S * 0.6, true, subtask),
        dwell(above(at, grasp_z_m), yaw, CLOSED, 0.8, subtask),
    ]
}

/// The demonstrator's plan for a layout.
pub fn plan(layout: &Layout) -> Vec<Leg> {
    let mut legs = Vec::new();
    match layout.task {
        TaskKind::PickAndPlace => {
            let (cup, plate) = (layout.at("cup"), layout.at("plate"));
            let grasp_z = 0.05;
            legs.extend(pick(cup, 0.0, grasp_z, "grasp the cup"));
            let place_z = PLATE_HEIGHT_M + grasp_z + 0.004;
            legs.push(leg(above(cup, 0.14), 0.0, CLOSED, CARRY_SPEED_M_S * 0.6, true, "lift the full cup"));
            legs.push(leg(above(plate, 0.14), 0.0, CLOSED, CARRY_SPEED_M_S, true, "carry the full cup to the plate"));
            legs.push(leg(
                above(plate, place_z + 0.02),
                0.0,
                CLOSED,
                APPROACH_SPEED_M_S,
                true,
                "lower the cup onto the plate",
            ));
            legs.push(leg(above(plate, place_z), 0.0, CLOSED, APPROACH_SPEED_M_S * 0.5, true, "set the cup down"));
            legs.push(dwell(above(plate, place_z), 0.0, OPEN, 0.7, "release the cup"));
            legs.push(leg(
                above(plate, place_z + 0.05),
                0.0,
                OPEN,
                APPROACH_SPEED_M_S,
                true,
                "lift the hand off the cup",
            ));
            legs.push(free(above(plate, TRANSIT_Z_M), 0.0, OPEN, "retreat"));
        }
        TaskKind::PushCup => {
            let (cup, bowl) = (layout.at("cup"), layout.at("bowl"));
            let towards = Vector3::new(bowl[0] - cup[0], bowl[1] - cup[1], 0.0).normalize();
            // The closed fingers push with the hand's y axis along the push (the cup lies
            // across the table from the bowl, so this yaw stays near 0; the hand looks the same
            // turned half round), low enough for the palm to pass over the cup's rim.
            let yaw = symmetric_yaw(towards.y.atan2(towards.x) + std::f64::consts::FRAC_PI_2);
            let push_z = 0.045;
            // Behind the cup: the closed fingertips 1 cm from its far side.
            let behind = |extra_m: f64| {
                let d = CUP_RADIUS_M + 0.012 + extra_m;
                [cup[0] - towards.x * d, cup[1] - towards.y * d]
            };
            let contact_distance = BOWL_RADIUS_M + CUP_RADIUS_M + 0.002;
            let travel = Vector3::new(bowl[0] - cup[0], bowl[1] - cup[1], 0.0).norm() - contact_distance;
            let end = behind(-travel);
            let b = behind(0.03);
            legs.push(free([b[0], b[1], 0.12], yaw, CLOSED, "move behind the cup"));
            legs.push(leg(
                [b[0], b[1], push_z],
                yaw,
                CLOSED,
                APPROACH_SPEED_M_S,
                true,
                "lower the fingers behind the cup",
            ));
            let start = behind(0.0);
            legs.push(leg([start[0], start[1], push_z], yaw, CLOSED, APPROACH_SPEED_M_S * 0.5, true, "touch the cup"));
            legs.push(leg(
                [end[0], end[1], push_z],
                yaw,
                CLOSED,
                APPROACH_SPEED_M_S,
                true,
                "push the cup against the bowl",
            ));
            legs.push(dwell([end[0], end[1], push_z], yaw, CLOSED, 0.4, "check the cup touches the bowl"));
            let back = behind(0.05 - travel);
            legs.push(leg([back[0], back[1], push_z], yaw, CLOSED, APPROACH_SPEED_M_S, true, "back away from the cup"));
            legs.push(free([back[0], back[1], TRANSIT_Z_M], yaw, CLOSED, "retreat"));
        }
        TaskKind::TowerTransfer => {
            // The palm cannot pass the upper blocks, so the bottom block is grasped from the
            // side: the hand points horizontally along −y (the Panda's comfortable side grasp
            // across the table) and comes in from the +y side.
            let (tower, platform) = (layout.at("block-bottom"), layout.at("platform"));
            let yaw = std::f64::consts::FRAC_PI_2 + grasp_yaw(layout.spec("block-bottom").yaw_rad);
            let pitch = -std::f64::consts::FRAC_PI_2;
            let grasp_z = 0.025;
            let lift_z = 0.06;
            // `distance_m` back against the approach direction (the hand points along −(cos yaw, sin yaw)).
            let back = |at: [f64; 3], distance_m: f64, z_m: f64| {
                [at[0] + distance_m * yaw.cos(), at[1] + distance_m * yaw.sin(), z_m]
            };
            let sideways = |mut l: Leg| {
                l.pitch_rad = pitch;
                l
            };
            // Come down beside the tower from above its top (14 cm).
            legs.push(sideways(free(back(tower, 0.12, 0.18), yaw, OPEN, "move beside the tower")));
            legs.push(sideways(leg(
                back(tower, 0.12, grasp_z),
                yaw,
                OPEN,
                APPROACH_SPEED_M_S * 1.5,
                true,
                "lower the hand beside the tower",
            )));
            legs.push(sideways(leg(
                back(tower, 0.0, grasp_z),
                yaw,
                OPEN,
                APPROACH_SPEED_M_S,
                true,
                "reach around the bottom block",
            )));
            legs.push(sideways(dwell(
                back(tower, 0.0, grasp_z),
                yaw,
                CLOSED,
                0.8,
                "grasp the bottom block of the tower",
            )));
            let place_z = PLATFORM_M[2] + grasp_z + 0.003;
            legs.push(sideways(leg(
                back(tower, 0.0, lift_z),
                yaw,
                CLOSED,
                CARRY_SPEED_M_S * 0.5,
                true,
                "lift the tower",
            )));
            legs.push(sideways(leg(
                back(platform, 0.0, lift_z + PLATFORM_M[2]),
                yaw,
                CLOSED,
                // Carried smoothly and not slowly: precision here is about acceleration.
                TOWER_CARRY_SPEED_M_S,
                true,
                "carry the tower to the platform",
            )));
            legs.push(sideways(leg(
                back(platform, 0.0, place_z + 0.01),
                yaw,
                CLOSED,
                APPROACH_SPEED_M_S,
                true,
                "lower the tower onto the platform",
            )));
            legs.push(sideways(leg(
                back(platform, 0.0, place_z),
                yaw,
                CLOSED,
                APPROACH_SPEED_M_S * 0.5,
                true,
                "set the tower down",
            )));
            legs.push(sideways(dwell(back(platform, 0.0, place_z), yaw, OPEN, 0.7, "release the tower")));
            legs.push(sideways(leg(
                back(platform, 0.1, place_z),
                yaw,
                OPEN,
                APPROACH_SPEED_M_S * 1.5,
                true,
                "pull the hand back from the tower",
            )));
            legs.push(sideways(free(back(platform, 0.1, 0.2), yaw, OPEN, "retreat")));
        }
        TaskKind::PlugInsertion => {
            let (plug, socket) = (layout.at("plug"), layout.at("socket"));
            let grasp_z = 0.045;
            legs.extend(pick(plug, 0.0, grasp_z, "grasp the plug"));
            let offset = grasp_z; // the plug's bottom is `grasp_z` below the TCP
            legs.push(leg(above(plug, 0.15), 0.0, CLOSED, CARRY_SPEED_M_S * 0.7, false, "lift the plug"));
            legs.push(free(above(socket, 0.15), 0.0, CLOSED, "carry the plug over the socket"));
            let guided = |mut l: Leg| {
                l.guide = Some("plug");
                l
            };
            legs.push(guided(leg(
                above(socket, SOCKET_HEIGHT_M + 0.012 + offset),
                0.0,
                CLOSED,
                APPROACH_SPEED_M_S,
                true,
                "align the plug with the socket",
            )));
            legs.push(guided(dwell(
                above(socket, SOCKET_HEIGHT_M + 0.012 + offset),
                0.0,
                CLOSED,
                0.8,
                "align the plug with the socket",
            )));
            // Inserted to 6 mm above the table, then let go: pressing the plug into the table
            // would only squeeze the contacts.
            let inserted_z = 0.006 + offset;
            legs.push(guided(leg(
                above(socket, inserted_z),
                0.0,
                CLOSED,
                APPROACH_SPEED_M_S * 0.5,
                true,
                "insert the plug",
            )));
            legs.push(dwell(above(socket, inserted_z), 0.0, OPEN, 0.7, "release the plug"));
            legs.push(leg(
                above(socket, inserted_z + 0.06),
                0.0,
                OPEN,
                APPROACH_SPEED_M_S,
                true,
                "pull the fingers off the plug",
            ));
            legs.push(free(above(socket, TRANSIT_Z_M), 0.0, OPEN, "retreat"));
        }
        TaskKind::TableSorting => {
            let plate = layout.at("plate");
            let basket = layout.at("basket");
            let fruit_z = 0.03;
            let container_z = 0.045;
            let plate_spots = [[plate[0], plate[1] + 0.035], [plate[0], plate[1] - 0.035]];
            let basket_spots = [[basket[0] - 0.035, basket[1]], [basket[0] + 0.035, basket[1]]];
            for (i, name) in ["apple", "orange"].iter().enumerate() {
                let at = layout.at(name);
                legs.extend(pick(at, 0.0, fruit_z, "grasp the fruit"));
                legs.push(leg(above(at, 0.12), 0.0, CLOSED, CARRY_SPEED_M_S, false, "lift the fruit"));
                let spot = [plate_spots[i][0], plate_spots[i][1], 0.0];
                legs.push(free(above(spot, 0.12), 0.0, CLOSED, "carry the fruit to the plate"));
                let put_z = PLATE_HEIGHT_M + fruit_z + 0.004;
                legs.push(leg(above(spot, put_z), 0.0, CLOSED, APPROACH_SPEED_M_S, true, "put the fruit on the plate"));
                legs.push(dwell(above(spot, put_z), 0.0, OPEN, 0.6, "release the fruit"));
                legs.push(leg(
                    above(spot, put_z + 0.05),
                    0.0,
                    OPEN,
                    APPROACH_SPEED_M_S,
                    true,
                    "lift the hand off the fruit",
                ));
            }
            for (i, name) in ["jar", "box"].iter().enumerate() {
                let at = layout.at(name);
                let yaw = grasp_yaw(layout.spec(name).yaw_rad);
                legs.extend(pick(at, yaw, container_z, "grasp the container"));
                legs.push(leg(above(at, 0.16), yaw, CLOSED, CARRY_SPEED_M_S, false, "lift the container"));
                let spot = [basket_spots[i][0], basket_spots[i][1], 0.0];
                legs.push(free(above(spot, 0.16), 0.0, CLOSED, "carry the container to the basket"));
                let put_z = 0.01 + container_z + 0.01;
                legs.push(leg(
                    above(spot, put_z),
                    0.0,
                    CLOSED,
                    APPROACH_SPEED_M_S * 1.5,
                    true,
                    "lower the container into the basket",
                ));
                legs.push(dwell(above(spot, put_z), 0.0, OPEN, 0.6, "release the container"));
                legs.push(leg(
                    above(spot, 0.16),
                    0.0,
                    OPEN,
                    APPROACH_SPEED_M_S * 2.0,
                    true,
                    "lift the hand out of the basket",
                ));
            }
            legs.push(free([0.4, 0.0, TRANSIT_Z_M], 0.0, OPEN, "retreat"));
        }
    }
    legs
}

/// The result of a task.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Outcome {
    pub success: bool,
    /// What was checked, or what went wrong.
    pub detail: String,
    /// Why the task failed, in a few words that repeat across rollouts (for counting); none
    /// on success.
    pub failure: Option<String>,
    /// How far the objects that should have stayed put moved (largest, m).
    pub disturbance_m: f64,
}

/// The first of `checks` that failed (a check is failed when its flag is set).
fn first_failure(checks: &[(bool, &str)]) -> Option<String> {
    checks.iter().find(|(failed, _)| *failed).map(|(_, what)| what.to_string())
}

/// Watches a task while it runs (things that can go wrong on the way) and judges the end.
#[derive(Clone, Debug)]
pub struct TaskMonitor {
    layout: Layout,
    /// The cup's last two positions while carried (for its 50 ms mean acceleration).
    cup_track: Vec<Vector3<f64>>,
    peak_cup_acceleration_m_s2: f64,
    spilled: bool,
}

/// The 50 ms mean horizontal acceleration above which the water in the cup spills.
pub fn spill_acceleration_m_s2() -> f64 {
    9.81 * CUP_FREEBOARD_M / CUP_RADIUS_M
}

impl TaskMonitor {
    pub fn new(layout: &Layout) -> Self {
        TaskMonitor { layout: layout.clone(), cup_track: Vec::new(), peak_cup_acceleration_m_s2: 0.0, spilled: false }
    }

    /// Called once per high-level period (`period_s`).
    pub fn observe(&mut self, scene: &Scene, period_s: f64) {
        if self.layout.task != TaskKind::PickAndPlace {
            return;
        }
        // The cup is carried while both fingers hold it and it touches neither the table nor
        // the plate; its mean acceleration over one period is the second difference of its
        // positions.
        let cup = scene.object("cup").collider;
        let carried = scene.grasped("cup")
            && !scene.touching(cup, scene.table)
            && !scene.touching(cup, scene.object("plate").collider);
        if !carried {
            self.cup_track.clear();
            return;
        }
        self.cup_track.push(scene.position_of("cup"));
        if self.cup_track.len() > 3 {
            self.cup_track.remove(0);
        }
        if let [a, b, c] = self.cup_track[..] {
            let acceleration = (c - 2.0 * b + a) / (period_s * period_s);
            let horizontal = (acceleration.x.powi(2) + acceleration.y.powi(2)).sqrt();
            self.peak_cup_acceleration_m_s2 = self.peak_cup_acceleration_m_s2.max(horizontal);
            if horizontal > spill_acceleration_m_s2() || scene.tilt_of("cup") > 0.35 {
                self.spilled = true;
            }
        }
    }

    fn moved(&self, scene: &Scene, name: &str) -> f64 {
        let start = Vector3::from(self.layout.at(name));
        let now = scene.position_of(name);
        ((now.x - start.x).powi(2) + (now.y - start.y).powi(2)).sqrt()
    }

    /// Whether the task is done, judged on the scene as it is now.
    pub fn outcome(&self, scene: &Scene) -> Outcome {
        let horizontal = |a: Vector3<f64>, b: Vector3<f64>| ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt();
        let released = |name: &str| !scene.hand_touches(name);
        // A task succeeds when none of its checks failed.
        let (detail, failure, disturbance_m) = match self.layout.task {
            TaskKind::PickAndPlace => {
                let (cup, plate) = (scene.position_of("cup"), scene.position_of("plate"));
                let on_plate = horizontal(cup, plate) < PLATE_RADIUS_M - CUP_RADIUS_M * 0.5
                    && (cup.z - (plate.z + PLATE_HEIGHT_M)).abs() < 0.006;
                let upright = scene.tilt_of("cup") < 0.15;
                let detail = format!(
                    "cup {} the plate, {}, peak acceleration {:.2} m/s² (spills above {:.2}){}",
                    if on_plate { "on" } else { "not on" },
                    if upright { "upright" } else { "tipped" },
                    self.peak_cup_acceleration_m_s2,
                    spill_acceleration_m_s2(),
                    if self.spilled { ", spilled" } else { "" }
                );
                let failure = first_failure(&[
                    (self.spilled, "spilled"),
                    (!upright, "tipped"),
                    (!on_plate, "not on the plate"),
                    (!released("cup"), "not released"),
                ]);
                (detail, failure, self.moved(scene, "plate"))
            }
            TaskKind::PushCup => {
                let (cup, bowl) = (scene.position_of("cup"), scene.position_of("bowl"));
                let gap = horizontal(cup, bowl) - BOWL_RADIUS_M - CUP_RADIUS_M;
                let bowl_moved = self.moved(scene, "bowl");
                let upright = scene.tilt_of("cup") < 0.15 && cup.z.abs() < 0.005;
                let failure = first_failure(&[
                    (!upright, "tipped"),
                    (bowl_moved >= 0.015, "bowl moved"),
                    (gap >= 0.012 || gap.is_nan(), "short of the bowl"),
                    (gap < -0.004, "pushed into the bowl"),
                ]);
                (
                    format!(
                        "cup {:.1} mm from the bowl's side, bowl moved {:.1} mm, cup {}",
                        gap * 1e3,
                        bowl_moved * 1e3,
                        if upright { "upright" } else { "tipped" }
                    ),
                    failure,
                    bowl_moved,
                )
            }
            TaskKind::TowerTransfer => {
                let platform = scene.position_of("platform");
                let blocks = ["block-bottom", "block-middle", "block-top"].map(|n| scene.position_of(n));
                let levels = [
                    PLATFORM_M[2],
                    PLATFORM_M[2] + BLOCK_BOTTOM_M[2],
                    PLATFORM_M[2] + BLOCK_BOTTOM_M[2] + BLOCK_UPPER_M[2],
                ];
                let stacked = (0..3).all(|i| (blocks[i].z - (platform.z + levels[i])).abs() < 0.006)
                    && horizontal(blocks[1], blocks[0]) < 0.015
                    && horizontal(blocks[2], blocks[1]) < 0.015;
                let on_platform = horizontal(blocks[0], platform) < PLATFORM_M[0] / 2.0;
                let detail = if stacked && on_platform {
                    "the tower stands on the platform".to_string()
                } else if !stacked {
                    format!(
                        "the tower fell (block heights {:.3}, {:.3}, {:.3} m)",
                        blocks[0].z, blocks[1].z, blocks[2].z
                    )
                } else {
                    "the tower is not on the platform".to_string()
                };
                let failure = first_failure(&[
                    (!stacked, "tower fell"),
                    (!on_platform, "not on the platform"),
                    (!released("block-bottom"), "not released"),
                ]);
                (detail, failure, 0.0)
            }
            TaskKind::PlugInsertion => {
                let (plug, socket) = (scene.position_of("plug"), scene.position_of("socket"));
                let off_m = horizontal(plug, socket);
                let depth_ok = plug.z < 0.012;
                let (on_axis, level) = (off_m < SOCKET_HOLE_M / 2.0, scene.tilt_of("plug") < 0.2);
                let failure = first_failure(&[
                    (!on_axis, "off the socket's axis"),
                    (!depth_ok, "not inserted"),
                    (!level, "tilted"),
                    (!released("plug"), "not released"),
                ]);
                let detail =
                    format!("plug bottom at {:.1} mm, {:.1} mm off the socket's axis", plug.z * 1e3, off_m * 1e3);
                (detail, failure, 0.0)
            }
            TaskKind::TableSorting => {
                let plate = scene.position_of("plate");
                let basket = scene.position_of("basket");
                let on_plate = |n: &str| {
                    let p = scene.position_of(n);
                    horizontal(p, plate) < PLATE_RADIUS_M && p.z > plate.z + PLATE_HEIGHT_M * 0.5 && released(n)
                };
                let in_basket = |n: &str| {
                    let p = scene.position_of(n);
                    (p.x - basket.x).abs() < BASKET_INNER_M[0] / 2.0
                        && (p.y - basket.y).abs() < BASKET_INNER_M[1] / 2.0
                        && p.z < BASKET_WALL_HEIGHT_M
                        && released(n)
                };
                let placed = [on_plate("apple"), on_plate("orange"), in_basket("jar"), in_basket("box")];
                let count = placed.iter().filter(|p| **p).count();
                let failure = (count < 4).then(|| format!("{count} of 4 sorted"));
                (format!("{count} of 4 objects where they belong"), failure, self.moved(scene, "plate"))
            }
        };
        Outcome { success: failure.is_none(), detail, failure, disturbance_m }
    }
}
