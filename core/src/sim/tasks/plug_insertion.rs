//! Plug insertion: pick up a square plug and insert it into the socket (3 mm clearance per side;
//! square, because a round one pivots between flat finger pads). Precise: the grasp, the
//! alignment above the socket and the insertion.

use super::common::*;
use super::{first_failure, horizontal, released, Judgement, Layout, Leg, TaskMonitor};
use crate::sim::scene::{ObjectSpec, Scene};

/// The task's objects, placed by draws of `uniform(lo, hi)`.
pub(super) fn objects(uniform: &mut dyn FnMut(f64, f64) -> f64) -> Vec<ObjectSpec> {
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
        fixture(object("socket", socket, 1.0, [uniform(0.5, 0.58), uniform(-0.18, -0.08), 0.0], 0.0, [0.3, 0.3, 0.32])),
    ]
}

/// The demonstrator's legs for `layout`.
pub(super) fn plan(layout: &Layout, legs: &mut Vec<Leg>) {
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
    legs.push(guided(leg(above(socket, inserted_z), 0.0, CLOSED, APPROACH_SPEED_M_S * 0.5, true, "insert the plug")));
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

/// The task judged on the scene as it is now.
pub(super) fn judge(_monitor: &TaskMonitor, scene: &Scene) -> Judgement {
    let (plug, socket) = (scene.position_of("plug"), scene.position_of("socket"));
    let off_m = horizontal(plug, socket);
    let depth_ok = plug.z < 0.012;
    let (on_axis, level) = (off_m < SOCKET_HOLE_M / 2.0, scene.tilt_of("plug") < 0.2);
    let failure = first_failure(&[
        (!on_axis, "off the socket's axis"),
        (!depth_ok, "not inserted"),
        (!level, "tilted"),
        (!released(scene, "plug"), "not released"),
    ]);
    let detail = format!("plug bottom at {:.1} mm, {:.1} mm off the socket's axis", plug.z * 1e3, off_m * 1e3);
    (detail, failure, 0.0)
}
