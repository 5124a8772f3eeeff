//! Tower transfer: move a tower of three stacked blocks onto the platform. Precise: everything
//! from the grasp of the bottom block until the released tower stands on the platform (the two
//! upper blocks are free and topple under hard accelerations).

use super::common::*;
use super::{first_failure, horizontal, released, Judgement, Layout, Leg, TaskMonitor};
use crate::sim::scene::{ObjectSpec, Scene};

/// The task's objects, placed by draws of `uniform(lo, hi)`.
pub(super) fn objects(uniform: &mut dyn FnMut(f64, f64) -> f64) -> Vec<ObjectSpec> {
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
            WHITE,
        )),
    ]
}

/// The demonstrator's legs for `layout`.
pub(super) fn plan(layout: &Layout, legs: &mut Vec<Leg>) {
    // The palm cannot pass the upper blocks, so the bottom block is grasped from the
    // side: the hand points horizontally along −y (the Panda's comfortable side grasp
    // across the table) and comes in from the +y side.
    let (tower, platform) = (layout.at("block-bottom"), layout.at("platform"));
    let yaw = std::f64::consts::FRAC_PI_2 + grasp_yaw(layout.spec("block-bottom").yaw_rad);
    let pitch = -std::f64::consts::FRAC_PI_2;
    let grasp_z = 0.025;
    let lift_z = 0.06;
    // `distance_m` back against the approach direction (the hand points along −(cos yaw, sin yaw)).
    let back =
        |at: [f64; 3], distance_m: f64, z_m: f64| [at[0] + distance_m * yaw.cos(), at[1] + distance_m * yaw.sin(), z_m];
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
    legs.push(sideways(dwell(back(tower, 0.0, grasp_z), yaw, CLOSED, 0.8, "grasp the bottom block of the tower")));
    let place_z = PLATFORM_M[2] + grasp_z + 0.003;
    legs.push(sideways(leg(back(tower, 0.0, lift_z), yaw, CLOSED, CARRY_SPEED_M_S * 0.5, true, "lift the tower")));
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

/// The task judged on the scene as it is now.
pub(super) fn judge(_monitor: &TaskMonitor, scene: &Scene) -> Judgement {
    let platform = scene.position_of("platform");
    let blocks = ["block-bottom", "block-middle", "block-top"].map(|n| scene.position_of(n));
    // Intact: each block on the one below, wherever the tower stands (on the table where it
    // started, in the hand, or on the platform).
    let intact = (blocks[1].z - blocks[0].z - BLOCK_BOTTOM_M[2]).abs() < 0.006
        && (blocks[2].z - blocks[1].z - BLOCK_UPPER_M[2]).abs() < 0.006
        && horizontal(blocks[1], blocks[0]) < 0.015
        && horizontal(blocks[2], blocks[1]) < 0.015;
    let on_platform = (blocks[0].z - (platform.z + PLATFORM_M[2])).abs() < 0.006
        && horizontal(blocks[0], platform) < PLATFORM_M[0] / 2.0;
    let detail = if intact && on_platform {
        "the tower stands on the platform".to_string()
    } else if !intact {
        format!("the tower fell (block heights {:.3}, {:.3}, {:.3} m)", blocks[0].z, blocks[1].z, blocks[2].z)
    } else {
        format!("the tower stands, not on the platform (its bottom at {:.3} m)", blocks[0].z)
    };
    let failure = first_failure(&[
        (!intact, "tower fell"),
        (!on_platform, "not on the platform"),
        (!released(scene, "block-bottom"), "not released"),
    ]);
    (detail, failure, 0.0)
}
