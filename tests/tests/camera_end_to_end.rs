//! The simulated cameras rendered offscreen with volt-app's wgpu renderer (Mesa's lavapipe
//! where there is no GPU): what the front and wrist cameras see of a tabletop scene.

use nalgebra::{Isometry3, Matrix4, Point3, Vector4};
use volt_core::robot::{hand_pose, PANDA_READY_RAD};
use volt_core::sim::tasks::{layout, TaskKind};
use volt_core::sim::view::{arm_primitives, default_cameras, table_primitives, view_projection};
use volt_render::offscreen::Offscreen;

/// The pixel a world point lands on.
fn pixel(m: &Matrix4<f64>, p: Point3<f64>, width: u32, height: u32) -> (u32, u32) {
    let c = m * Vector4::new(p.x, p.y, p.z, 1.0);
    let (x, y) = (c.x / c.w, c.y / c.w);
    (((x + 1.0) / 2.0 * width as f64) as u32, ((1.0 - y) / 2.0 * height as f64) as u32)
}

fn to_linear(v: u8) -> f64 {
    let s = v as f64 / 255.0;
    if s <= 0.04045 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

/// Whether a pixel is `color` under some amount of the renderer's light (35–100 %).
fn lit(pixel: &image::Rgb<u8>, color: [f32; 3]) -> bool {
    let k: Vec<f64> = (0..3).map(|i| to_linear(pixel[i]) / color[i].max(1e-3) as f64).collect();
    let (lo, hi) = k.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(*v), hi.max(*v)));
    lo > 0.3 && hi < 1.1 && hi - lo < 0.12
}

#[test]
fn the_cameras_see_the_table_the_objects_and_the_arm() {
    let layout = layout(TaskKind::TowerTransfer, 1);
    let poses: Vec<Isometry3<f64>> = layout
        .objects
        .iter()
        .map(|o| Isometry3::translation(o.position_m[0], o.position_m[1], o.position_m[2]))
        .collect();
    let mut primitives = table_primitives(&layout, &poses);
    primitives.extend(arm_primitives(&PANDA_READY_RAD, 0.08));
    let (width, height) = (192, 144);
    let mut offscreen = Offscreen::new(width, height).unwrap();
    let cameras = default_cameras(width, height);
    let tcp = hand_pose(&PANDA_READY_RAD);
    let artifacts = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"));

    let front = &cameras[0];
    let m = view_projection(front, &tcp);
    let image = offscreen.render(&primitives, &m).unwrap();
    image.save(artifacts.join("camera-front.png")).unwrap();
    assert_eq!(image.dimensions(), (width, height));
    // Each block of the tower shows in its own colour where its centre projects.
    for object in layout.objects.iter().filter(|o| o.name.starts_with("block")) {
        let (x, y) = pixel(&m, Point3::from(object.position_m), width, height);
        assert!(lit(image.get_pixel(x, y), object.color), "{} at ({x}, {y}): {:?}", object.name, image.get_pixel(x, y));
    }
    // The table fills the bottom of the picture; the wall is behind the top corners.
    let table = [0.45f32, 0.33, 0.22];
    assert!(lit(image.get_pixel(width / 2, height - 4), table), "{:?}", image.get_pixel(width / 2, height - 4));
    assert!(!lit(image.get_pixel(width - 2, 2), table));
    // The hand is drawn where the tool centre point projects.
    let (x, y) = pixel(&m, Point3::from(tcp.translation.vector), width, height);
    let near_hand = (x.saturating_sub(4)..x + 4).any(|px| {
        (y.saturating_sub(4)..y + 4).any(|py| {
            let p = image.get_pixel(px.min(width - 1), py.min(height - 1));
            lit(p, [0.92, 0.92, 0.92]) || lit(p, [0.15, 0.15, 0.15]) || lit(p, [0.85, 0.85, 0.87])
        })
    });
    assert!(near_hand, "the hand at ({x}, {y})");

    // The wrist camera looks down the fingers at the table.
    let wrist = offscreen.render(&primitives, &view_projection(&cameras[1], &tcp)).unwrap();
    wrist.save(artifacts.join("camera-wrist.png")).unwrap();
    assert!(lit(wrist.get_pixel(width / 2, height * 3 / 4), table), "{:?}", wrist.get_pixel(width / 2, height * 3 / 4));
    assert_ne!(image.as_raw(), wrist.as_raw());
}
