//! Table sorting: the two fruits onto the plate, the two containers into the basket. Precise:
//! each grasp and each placement; the carries in between are free.

use super::common::*;
use super::{horizontal, released, Judgement, Layout, Leg, TaskMonitor};
use crate::sim::scene::{ObjectSpec, Scene};

/// The task's objects, placed by draws of `uniform(lo, hi)`.
pub(super) fn objects(uniform: &mut dyn FnMut(f64, f64) -> f64) -> Vec<ObjectSpec> {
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
        container("jar", [xs[2] + uniform(-0.02, 0.02), uniform(0.08, 0.12), 0.0], uniform(-0.3, 0.3), [0.6, 0.6, 0.9]),
        container("box", [xs[0] + uniform(-0.02, 0.02), uniform(0.25, 0.3), 0.0], uniform(-0.3, 0.3), [0.6, 0.4, 0.2]),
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

/// The demonstrator's legs for `layout`.
pub(super) fn plan(layout: &Layout, legs: &mut Vec<Leg>) {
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
        legs.push(leg(above(spot, put_z + 0.05), 0.0, OPEN, APPROACH_SPEED_M_S, true, "lift the hand off the fruit"));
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
        legs.push(leg(above(spot, 0.16), 0.0, OPEN, APPROACH_SPEED_M_S * 2.0, true, "lift the hand out of the basket"));
    }
    legs.push(free([0.4, 0.0, TRANSIT_Z_M], 0.0, OPEN, "retreat"));
}

/// The task judged on the scene as it is now.
pub(super) fn judge(monitor: &TaskMonitor, scene: &Scene) -> Judgement {
    let plate = scene.position_of("plate");
    let basket = scene.position_of("basket");
    let on_plate = |n: &str| {
        let p = scene.position_of(n);
        horizontal(p, plate) < PLATE_RADIUS_M && p.z > plate.z + PLATE_HEIGHT_M * 0.5 && released(scene, n)
    };
    let in_basket = |n: &str| {
        let p = scene.position_of(n);
        (p.x - basket.x).abs() < BASKET_INNER_M[0] / 2.0
            && (p.y - basket.y).abs() < BASKET_INNER_M[1] / 2.0
            && p.z < BASKET_WALL_HEIGHT_M
            && released(scene, n)
    };
    let placed = [on_plate("apple"), on_plate("orange"), in_basket("jar"), in_basket("box")];
    let count = placed.iter().filter(|p| **p).count();
    let failure = (count < 4).then(|| format!("{count} of 4 sorted"));
    (format!("{count} of 4 objects where they belong"), failure, monitor.moved(scene, "plate"))
}
