//! Push-cup: push the cup until it touches the outside of the bowl, without moving the bowl.
//! Precise: lowering behind the cup and the push until it touches the bowl.

use nalgebra::Vector3;

use super::common::*;
use super::{first_failure, horizontal, Judgement, Layout, Leg, TaskMonitor};
use crate::sim::scene::{ObjectSpec, Scene};

/// The task's objects, placed by draws of `uniform(lo, hi)`.
pub(super) fn objects(uniform: &mut dyn FnMut(f64, f64) -> f64) -> Vec<ObjectSpec> {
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
        object("bowl", bowl_parts(BOWL_RADIUS_M, 0.05, 0.006), 0.35, bowl, 0.0, WHITE),
    ]
}

/// The demonstrator's legs for `layout`.
pub(super) fn plan(layout: &Layout, legs: &mut Vec<Leg>) {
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
    legs.push(leg([b[0], b[1], push_z], yaw, CLOSED, APPROACH_SPEED_M_S, true, "lower the fingers behind the cup"));
    let start = behind(0.0);
    legs.push(leg([start[0], start[1], push_z], yaw, CLOSED, APPROACH_SPEED_M_S * 0.5, true, "touch the cup"));
    legs.push(leg([end[0], end[1], push_z], yaw, CLOSED, APPROACH_SPEED_M_S, true, "push the cup against the bowl"));
    legs.push(dwell([end[0], end[1], push_z], yaw, CLOSED, 0.4, "check the cup touches the bowl"));
    let back = behind(0.05 - travel);
    legs.push(leg([back[0], back[1], push_z], yaw, CLOSED, APPROACH_SPEED_M_S, true, "back away from the cup"));
    legs.push(free([back[0], back[1], TRANSIT_Z_M], yaw, CLOSED, "retreat"));
}

/// The task judged on the scene as it is now.
pub(super) fn judge(monitor: &TaskMonitor, scene: &Scene) -> Judgement {
    let (cup, bowl) = (scene.position_of("cup"), scene.position_of("bowl"));
    let gap = horizontal(cup, bowl) - BOWL_RADIUS_M - CUP_RADIUS_M;
    let bowl_moved = monitor.moved(scene, "bowl");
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
