//! Pick-and-place: carry a cup full of water onto the plate without spilling it. Precise: reaching
//! into the grasp, the grasp, the carry of the full cup (it spills when its 50 ms mean horizontal
//! acceleration exceeds g·freeboard/radius, the quasi-static slosh limit: liquid is not
//! simulated), setting it on the plate and letting go.

use super::common::*;
use super::{first_failure, horizontal, released, Judgement, Layout, Leg, TaskMonitor};
use crate::sim::scene::{ObjectSpec, Scene};

/// The task's objects, placed by draws of `uniform(lo, hi)`.
pub(super) fn objects(uniform: &mut dyn FnMut(f64, f64) -> f64) -> Vec<ObjectSpec> {
    vec![
        object(
            "cup",
            vec![cylinder(CUP_RADIUS_M, CUP_HEIGHT_M)],
            0.25,
            [uniform(0.42, 0.55), uniform(0.12, 0.22), 0.0],
            0.0,
            [0.2, 0.45, 0.85],
        ),
        plate([uniform(0.45, 0.58), uniform(-0.22, -0.1), 0.0]),
    ]
}

/// The demonstrator's legs for `layout`.
pub(super) fn plan(layout: &Layout, legs: &mut Vec<Leg>) {
    let (cup, plate) = (layout.at("cup"), layout.at("plate"));
    let grasp_z = 0.05;
    legs.extend(pick(cup, 0.0, grasp_z, "grasp the cup"));
    let place_z = PLATE_HEIGHT_M + grasp_z + 0.004;
    legs.push(leg(above(cup, 0.14), 0.0, CLOSED, CARRY_SPEED_M_S * 0.6, true, "lift the full cup"));
    legs.push(leg(above(plate, 0.14), 0.0, CLOSED, CARRY_SPEED_M_S, true, "carry the full cup to the plate"));
    legs.push(leg(above(plate, place_z + 0.02), 0.0, CLOSED, APPROACH_SPEED_M_S, true, "lower the cup onto the plate"));
    legs.push(leg(above(plate, place_z), 0.0, CLOSED, APPROACH_SPEED_M_S * 0.5, true, "set the cup down"));
    legs.push(dwell(above(plate, place_z), 0.0, OPEN, 0.7, "release the cup"));
    legs.push(leg(above(plate, place_z + 0.05), 0.0, OPEN, APPROACH_SPEED_M_S, true, "lift the hand off the cup"));
    legs.push(free(above(plate, TRANSIT_Z_M), 0.0, OPEN, "retreat"));
}

/// The task judged on the scene as it is now.
pub(super) fn judge(monitor: &TaskMonitor, scene: &Scene) -> Judgement {
    let (cup, plate) = (scene.position_of("cup"), scene.position_of("plate"));
    let on_plate = horizontal(cup, plate) < PLATE_RADIUS_M - CUP_RADIUS_M * 0.5
        && (cup.z - (plate.z + PLATE_HEIGHT_M)).abs() < 0.006;
    let upright = scene.tilt_of("cup") < 0.15;
    let detail = format!(
        "cup {} the plate, {}, peak acceleration {:.2} m/s² (spills above {:.2}){}",
        if on_plate { "on" } else { "not on" },
        if upright { "upright" } else { "tipped" },
        monitor.peak_cup_acceleration_m_s2,
        spill_acceleration_m_s2(),
        if monitor.spilled { ", spilled" } else { "" }
    );
    let failure = first_failure(&[
        (monitor.spilled, "spilled"),
        (!upright, "tipped"),
        (!on_plate, "not on the plate"),
        (!released(scene, "cup"), "not released"),
    ]);
    (detail, failure, monitor.moved(scene, "plate"))
}

/// The 50 ms mean horizontal acceleration above which the water in the cup spills.
pub fn spill_acceleration_m_s2() -> f64 {
    9.81 * CUP_FREEBOARD_M / CUP_RADIUS_M
}

/// Watches the carried cup: spilled when its mean acceleration over one period exceeds the
/// slosh limit or it tilts.
pub(super) fn observe(monitor: &mut TaskMonitor, scene: &Scene, period_s: f64) {
    // The cup is carried while both fingers hold it and it touches neither the table nor
    // the plate; its mean acceleration over one period is the second difference of its
    // positions.
    let cup = scene.object("cup").collider;
    let carried = scene.grasped("cup")
        && !scene.touching(cup, scene.table)
        && !scene.touching(cup, scene.object("plate").collider);
    if !carried {
        monitor.cup_track.clear();
        return;
    }
    monitor.cup_track.push(scene.position_of("cup"));
    if monitor.cup_track.len() > 3 {
        monitor.cup_track.remove(0);
    }
    if let [a, b, c] = monitor.cup_track[..] {
        let acceleration = (c - 2.0 * b + a) / (period_s * period_s);
        let horizontal = (acceleration.x.powi(2) + acceleration.y.powi(2)).sqrt();
        monitor.peak_cup_acceleration_m_s2 = monitor.peak_cup_acceleration_m_s2.max(horizontal);
        if horizontal > spill_acceleration_m_s2() || scene.tilt_of("cup") > 0.35 {
            monitor.spilled = true;
        }
    }
}
