//! What a renderer draws of the tabletop: every body as a coloured unit solid (box, cylinder,
//! sphere) scaled and placed in the world, and the cameras (one fixed over the table, one on
//! the hand) as view-projection matrices in wgpu's clip space. Pure math: the wgpu renderer in
//! volt-app draws these, in the editor's physics view and offscreen for the demos' videos.

use nalgebra::{Isometry3, Matrix4, Perspective3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::scene::{to_isometry, PartShape, Scene, TABLE_CENTRE_M, TABLE_HALF_EXTENTS_M};
use super::tasks::Layout;
use crate::episode::CameraRole;
use crate::robot::{hand_pose, link_poses, JOINTS};

/// The unit solids: a cube of half-extent 1, a cylinder of radius 1 and half-height 1 along z,
/// a sphere of radius 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Solid {
    Cube,
    Cylinder,
    Sphere,
}

/// One solid placed in the world: `world = translation + rotation · (scale ⊙ local)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Primitive {
    pub solid: Solid,
    pub rotation: UnitQuaternion<f64>,
    pub translation_m: Vector3<f64>,
    pub scale_m: Vector3<f64>,
    /// Linear RGB.
    pub color: [f32; 3],
}

const ARM_COLOR: [f32; 3] = [0.85, 0.85, 0.87];
const JOINT_COLOR: [f32; 3] = [0.25, 0.25, 0.28];
const HAND_COLOR: [f32; 3] = [0.92, 0.92, 0.92];
const FINGER_COLOR: [f32; 3] = [0.15, 0.15, 0.15];
const TABLE_COLOR: [f32; 3] = [0.45, 0.33, 0.22];

fn placed(solid: Solid, pose: &Isometry3<f64>, scale_m: Vector3<f64>, color: [f32; 3]) -> Primitive {
    Primitive { solid, rotation: pose.rotation, translation_m: pose.translation.vector, scale_m, color }
}

/// A cylinder of `radius_m` from `a` to `b`.
fn rod(a: Vector3<f64>, b: Vector3<f64>, radius_m: f64, color: [f32; 3]) -> Option<Primitive> {
    let axis = b - a;
    let length = axis.norm();
    if length < 1e-6 {
        return None;
    }
    let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &axis)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
    Some(Primitive {
        solid: Solid::Cylinder,
        rotation,
        translation_m: (a + b) / 2.0,
        scale_m: Vector3::new(radius_m, radius_m, length / 2.0),
        color,
    })
}

/// The arm at joint angles `q_rad` with the fingers `width_m` apart: links as rods between the
/// joint origins, joints as spheres, the hand as a box with two finger pads.
pub fn arm_primitives(q_rad: &[f64; JOINTS], width_m: f64) -> Vec<Primitive> {
    // The base, then every joint origin and the flange; joints that share an origin (1 and 2,
    // 5 and 6) are one point.
    let mut points = vec![Vector3::zeros()];
    for frame in link_poses(q_rad) {
        let p = frame.translation.vector;
        if (p - points[points.len() - 1]).norm() > 1e-6 {
            points.push(p);
        }
    }
    let mut out = vec![placed(
        Solid::Cylinder,
        &Isometry3::translation(0.0, 0.0, 0.05),
        Vector3::new(0.09, 0.09, 0.05),
        JOINT_COLOR,
    )];
    for pair in points.windows(2) {
        out.extend(rod(pair[0], pair[1], 0.055, ARM_COLOR));
    }
    for p in &points[1..] {
        out.push(Primitive {
            solid: Solid::Sphere,
            rotation: UnitQuaternion::identity(),
            translation_m: *p,
            scale_m: Vector3::repeat(0.062),
            color: JOINT_COLOR,
        });
    }
    // The hand, in the TCP frame: z along the fingers, y the direction they open.
    let tcp = hand_pose(q_rad);
    let local =
        |x: f64, y: f64, z: f64| tcp * Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity());
    out.push(placed(Solid::Cube, &local(0.0, 0.0, -0.075), Vector3::new(0.025, 0.1, 0.03), HAND_COLOR));
    let half = (width_m / 2.0).clamp(0.0, 0.04);
    for side in [-1.0, 1.0] {
        let pad = local(0.0, side * (half + 0.008), -0.025);
        out.push(placed(Solid::Cube, &pad, Vector3::new(0.01, 0.008, 0.025), FINGER_COLOR));
    }
    out
}

/// The table and the objects at `object_poses` (one per object of `layout`, in its order).
pub fn table_primitives(layout: &Layout, object_poses: &[Isometry3<f64>]) -> Vec<Primitive> {
    let [cx, cy, cz] = TABLE_CENTRE_M;
    let [hx, hy, hz] = TABLE_HALF_EXTENTS_M;
    let mut out = vec![placed(Solid::Cube, &Isometry3::translation(cx, cy, cz), Vector3::new(hx, hy, hz), TABLE_COLOR)];
    for (spec, pose) in layout.objects.iter().zip(object_poses) {
        for part in &spec.parts {
            let at = pose * Isometry3::translation(part.offset_m[0], part.offset_m[1], part.offset_m[2]);
            let (solid, scale) = match part.shape {
                PartShape::Cuboid { half_extents_m: [x, y, z] } => (Solid::Cube, Vector3::new(x, y, z)),
                PartShape::Cylinder { radius_m, half_height_m } => {
                    (Solid::Cylinder, Vector3::new(radius_m, radius_m, half_height_m))
                }
                PartShape::Ball { radius_m } => (Solid::Sphere, Vector3::repeat(radius_m)),
            };
            out.push(placed(solid, &at, scale, spec.color));
        }
    }
    out
}

/// Everything in a live scene.
pub fn scene_primitives(scene: &Scene, layout: &Layout) -> Vec<Primitive> {
    let (q, width) = scene.measured();
    let poses: Vec<Isometry3<f64>> =
        scene.objects.iter().map(|o| to_isometry(scene.world.bodies[o.body].position())).collect();
    let mut out = table_primitives(layout, &poses);
    out.extend(arm_primitives(&q, width));
    out
}

/// Where a camera is mounted.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mount", rename_all = "kebab-case")]
pub enum Mount {
    /// In the room, looking from `eye_m` at `target_m` (z up).
    Fixed { eye_m: [f64; 3], target_m: [f64; 3] },
    /// On the hand: at `offset_m` in the TCP frame, looking along the fingers (TCP z).
    Hand { offset_m: [f64; 3] },
}

/// A camera of the scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraSpec {
    pub name: String,
    pub role: CameraRole,
    pub mount: Mount,
    pub fov_y_deg: f64,
    pub width_px: u32,
    pub height_px: u32,
}

/// The demos' cameras: `front` over the far edge of the table, `wrist` on the hand.
pub fn default_cameras(width_px: u32, height_px: u32) -> Vec<CameraSpec> {
    vec![
        CameraSpec {
            name: "front".into(),
            role: CameraRole::Fixed,
            mount: Mount::Fixed { eye_m: [1.05, -0.6, 0.72], target_m: [0.4, 0.0, 0.15] },
            fov_y_deg: 55.0,
            width_px,
            height_px,
        },
        CameraSpec {
            name: "wrist".into(),
            role: CameraRole::Wrist,
            mount: Mount::Hand { offset_m: [0.07, 0.0, -0.1] },
            fov_y_deg: 70.0,
            width_px,
            height_px,
        },
    ]
}

const NEAR_M: f64 = 0.02;
const FAR_M: f64 = 5.0;

/// The camera's view-projection matrix (column-major, wgpu clip space: depth in [0, 1]) when
/// the hand's tool centre point is at `tcp`.
pub fn view_projection(camera: &CameraSpec, tcp: &Isometry3<f64>) -> Matrix4<f64> {
    let (eye, target, up) = match &camera.mount {
        Mount::Fixed { eye_m, target_m } => (Point3::from(*eye_m), Point3::from(*target_m), Vector3::z()),
        Mount::Hand { offset_m } => {
            let eye = tcp * Point3::from(*offset_m);
            let forward = tcp.rotation * Vector3::z();
            // The image's up is the hand's +x, away from the camera's side of the fingers.
            (eye, eye + forward, tcp.rotation * -Vector3::x())
        }
    };
    let view = Matrix4::look_at_rh(&eye, &target, &up);
    let aspect = camera.width_px as f64 / camera.height_px.max(1) as f64;
    let projection = Perspective3::new(aspect, camera.fov_y_deg.to_radians(), NEAR_M, FAR_M).to_homogeneous();
    // OpenGL's depth range [-1, 1] to wgpu's [0, 1].
    #[rustfmt::skip]
    let depth = Matrix4::new(
        1.0, 0.0, 0.0, 0.0,
        0.0, 1.0, 0.0, 0.0,
        0.0, 0.0, 0.5, 0.5,
        0.0, 0.0, 0.0, 1.0,
    );
    depth * projection * view
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::PANDA_READY_RAD;
    use crate::sim::tasks::{layout, TaskKind};
    use nalgebra::Vector4;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn project(m: &Matrix4<f64>, p: Vector3<f64>) -> Vector3<f64> {
        let c = m * Vector4::new(p.x, p.y, p.z, 1.0);
        Vector3::new(c.x / c.w, c.y / c.w, c.z / c.w)
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn the_front_camera_sees_the_table_centre_in_the_middle() {
        let cameras = default_cameras(192, 144);
        let m = view_projection(&cameras[0], &hand_pose(&PANDA_READY_RAD));
        let centre = project(&m, Vector3::new(0.4, 0.0, 0.15));
        assert!(centre.x.abs() < 1e-9 && centre.y.abs() < 1e-9, "{centre:?}");
        assert!(centre.z > 0.0 && centre.z < 1.0, "depth in wgpu's range: {}", centre.z);
        // Left of the robot (+y) is on the image's right, seen from the front.
        assert!(project(&m, Vector3::new(0.45, 0.3, 0.08)).x > 0.0);
        // Higher is up in the image.
        assert!(project(&m, Vector3::new(0.45, 0.0, 0.3)).y > 0.0);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn the_wrist_camera_looks_down_the_fingers() {
        let cameras = default_cameras(192, 144);
        let tcp = hand_pose(&PANDA_READY_RAD);
        let m = view_projection(&cameras[1], &tcp);
        // A point 20 cm beyond the fingertips, on the camera's axis, is in the image centre.
        let ahead = tcp * Point3::new(0.07, 0.0, 0.1);
        let p = project(&m, ahead.coords);
        assert!(p.x.abs() < 1e-9 && p.y.abs() < 1e-9 && p.z > 0.0 && p.z < 1.0, "{p:?}");
        // Behind the camera is clipped (w < 0).
        let behind = tcp * Point3::new(0.07, 0.0, -0.3);
        assert!((m * behind.to_homogeneous()).w < 0.0);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn primitives_cover_the_arm_the_table_and_every_part() {
        let layout = layout(TaskKind::TowerTransfer, 3);
        let poses: Vec<Isometry3<f64>> = layout
            .objects
            .iter()
            .map(|o| Isometry3::translation(o.position_m[0], o.position_m[1], o.position_m[2]))
            .collect();
        let table = table_primitives(&layout, &poses);
        let parts: usize = layout.objects.iter().map(|o| o.parts.len()).sum();
        assert_eq!(table.len(), 1 + parts);
        let arm = arm_primitives(&PANDA_READY_RAD, 0.08);
        // Base, 6 rods between the 7 distinct joint origins (base, joints 1/2, 3, 4, 5/6, 7,
        // flange), 6 spheres, the hand and 2 pads.
        assert_eq!(arm.len(), 1 + 6 + 6 + 3);
        // The finger pads sit 8 cm + their thickness apart when open.
        let (a, b) = (arm[arm.len() - 2].translation_m, arm[arm.len() - 1].translation_m);
        assert!(((a - b).norm() - (0.08 + 0.016)).abs() < 1e-9);
        // Rods end at the joint origins: the last one reaches the flange.
        let flange = link_poses(&PANDA_READY_RAD)[JOINTS].translation.vector;
        let last_rod = arm[6];
        let top = last_rod.translation_m + last_rod.rotation * Vector3::new(0.0, 0.0, last_rod.scale_m.z);
        assert!((top - flange).norm() < 1e-9);
    }
}
