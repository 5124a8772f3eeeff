//! End-to-end checks of the simulation: demonstrations, replay, bad input, determinism and
//! one calibration point per kind of failure. Native only: each records a whole demo.

use super::demonstrator::{demonstrate, DemoConfig};
use super::replay::{replay, replay_sped_up};
use super::scene::SimConfig;
use super::tasks::TaskKind;
use crate::labels::schema::Labels;
use crate::resample::speedup::Speedup;
use crate::resample::Rates;

fn demo(task: TaskKind, seed: u64) -> super::demonstrator::Demo {
    demonstrate(task, seed, &SimConfig::default(), &DemoConfig::default(), "2026-12-14T00:00:00Z").unwrap()
}

#[test]
fn a_demo_is_deterministic_labelled_and_replays_at_x1() {
    let first = demo(TaskKind::PushCup, 1);
    let again = demo(TaskKind::PushCup, 1);
    assert_eq!(first.episode.state.data, again.episode.state.data, "same seed, same demo");
    assert!(first.outcome.success, "{}", first.outcome.detail);
    first.episode.check().unwrap();
    assert_eq!(first.episode.state.names.last().map(String::as_str), Some("gripper_width"));
    // The ground truth is a valid labelling of the whole episode, with both kinds in it.
    let gt = &first.ground_truth;
    assert_eq!(gt.frame_count, first.episode.frame_count() as u64);
    let reread = Labels::from_json(&gt.to_json()).unwrap();
    assert!(reread.warnings.is_empty(), "{:?}", reread.warnings);
    assert!(gt.segments.len() >= 3);
    let report = replay_sped_up(&first.layout, &first.episode, &Speedup::Original, &SimConfig::default()).unwrap();
    assert!(report.success, "{}", report.detail);
    assert!(report.tcp_error_max_mm < 5.0, "tracking at ×1: {} mm", report.tcp_error_max_mm);
    assert_eq!(report.steps, first.episode.frame_count());
    assert_eq!(report.trace.len(), report.steps);
}

#[test]
fn a_demonstrator_who_misses_the_mark_lines_the_hand_up_again_before_the_grasp() {
    let aimed = DemoConfig { aim_error_m: 0.03, ..DemoConfig::default() };
    let record = |config: &DemoConfig| {
        demonstrate(TaskKind::PickAndPlace, 2, &SimConfig::default(), config, "2026-12-14T00:00:00Z").unwrap()
    };
    // The hand's distance from the cup's axis (m) as it starts down from the hover (12 cm
    // above the grasp) and where the gripper is told to close.
    let off_axis = |d: &super::demonstrator::Demo| {
        let cup = d.layout.objects.iter().find(|o| o.name == "cup").unwrap().position_m;
        let commanded = d.episode.commanded.as_ref().unwrap();
        let closes = (0..commanded.rows()).find(|&t| commanded.row(t)[7] < 0.01).unwrap();
        let distance = |t: usize| {
            let q: [f64; 7] = d.episode.state.row(t)[..7].try_into().unwrap();
            let tcp = crate::robot::hand_pose(&q).translation.vector;
            ((tcp.x - cup[0]).hypot(tcp.y - cup[1]), tcp.z)
        };
        let descending = (0..closes).find(|&t| distance(t).1 < 0.15).unwrap();
        (distance(descending).0, distance(closes).0)
    };
    let (exact_hover, exact_grasp) = off_axis(&record(&DemoConfig::default()));
    let missed = record(&aimed);
    let (missed_hover, missed_grasp) = off_axis(&missed);
    assert!(exact_hover < 0.004 && exact_grasp < 0.003, "{exact_hover} {exact_grasp}");
    assert!((0.008..0.033).contains(&missed_hover), "the reach ends off the mark: {missed_hover} m");
    assert!(missed_grasp < 0.003, "lined up again for the grasp: {missed_grasp} m");
    assert!(missed.outcome.success, "{}", missed.outcome.detail);
    let wild = DemoConfig { aim_error_m: 0.5, ..DemoConfig::default() };
    assert!(demonstrate(TaskKind::PickAndPlace, 2, &SimConfig::default(), &wild, "").is_err());
}

#[test]
fn the_tower_falls_at_uniform_x4_but_not_with_ground_truth_labels() {
    let d = demo(TaskKind::TowerTransfer, 1);
    let sim = SimConfig::default();
    let uniform = replay_sped_up(&d.layout, &d.episode, &Speedup::Uniform(4), &sim).unwrap();
    assert!(!uniform.success && uniform.detail.contains("fell"), "{}", uniform.detail);
    assert_eq!(uniform.failure.as_deref(), Some("tower fell"));
    let rates = Rates { speed_up: 4.0, maintain_speed: 2.0 };
    let labelled = replay_sped_up(&d.layout, &d.episode, &Speedup::Labels(&d.ground_truth, rates, 0), &sim).unwrap();
    assert!(labelled.success && labelled.failure.is_none(), "{}", labelled.detail);
    assert!(labelled.duration_s < 0.5 * d.episode.frame_count() as f64 / d.episode.fps);
    assert!(uniform.limit_hits_total > labelled.limit_hits_total);
}

#[test]
fn a_tower_left_standing_where_it_started_is_not_on_the_platform_rather_than_fallen() {
    use super::scene::Scene;
    use super::tasks::TaskMonitor;
    use crate::robot::PANDA_READY_RAD;
    let layout = super::tasks::layout(TaskKind::TowerTransfer, 3);
    let mut scene = Scene::new(&SimConfig::default(), &layout.objects, PANDA_READY_RAD, 0.08).unwrap();
    scene.hold(1.0);
    let untouched = TaskMonitor::new(&layout).outcome(&scene);
    assert_eq!(untouched.failure.as_deref(), Some("not on the platform"), "{}", untouched.detail);
    assert!(untouched.detail.contains("stands"), "{}", untouched.detail);
}

#[test]
fn bad_targets_are_refused_or_clamped_before_the_physics() {
    let d = demo(TaskKind::PlugInsertion, 2);
    let sim = SimConfig::default();
    let mut broken = d.episode.clone();
    let width = broken.state.width();
    broken.state.data[7 * width + 2] = f64::NAN;
    let error = replay(&d.layout, &broken, &sim).unwrap_err().to_string();
    assert!(error.contains("target 6: joint 3") && error.contains("finite"), "{error}");
    let mut beyond = d.episode.clone();
    let width = beyond.state.width();
    for row in 20..30 {
        beyond.state.data[row * width + 3] = 0.5; // joint 4 may not exceed −0.0698 rad
    }
    let report = replay(&d.layout, &beyond, &sim).unwrap();
    assert_eq!(report.clamped_targets[3], 10);
    assert!(report.limit_hits.position[3] > 0);
    let unknown = "stack-cups".parse::<TaskKind>().unwrap_err();
    assert!(unknown.contains("pick-and-place, push-cup, tower-transfer, plug-insertion, table-sorting"), "{unknown}");
}

#[test]
fn the_arm_alone_takes_the_free_space_substeps_and_contact_the_full_ones() {
    use super::scene::{ObjectSpec, Part, PartShape, Scene};
    use crate::robot::{hand_pose, PANDA_READY_RAD};
    let sim = SimConfig::default();
    assert!(sim.free_space_solver_iterations < sim.solver_iterations);
    // The pick-and-place objects, away from the hand: the cup awake at first, asleep once settled.
    let objects = super::tasks::layout(TaskKind::PickAndPlace, 0).objects;
    let mut scene = Scene::new(&sim, &objects, PANDA_READY_RAD, 0.08).unwrap();
    assert!(scene.near_contact(), "a freshly placed object is awake");
    scene.hold(4.0);
    assert!(!scene.near_contact(), "settled objects sleep and the hand is far from everything");
    // A fixed block as wide as the open hand around the fingertips: near contact, however still.
    let tcp = hand_pose(&PANDA_READY_RAD).translation.vector;
    let block = ObjectSpec {
        name: "block".into(),
        parts: vec![Part { shape: PartShape::Cuboid { half_extents_m: [0.045; 3] }, offset_m: [0.0; 3] }],
        mass_kg: 0.1,
        fixed: true,
        position_m: [tcp.x, tcp.y, tcp.z],
        yaw_rad: 0.0,
        friction: 0.6,
        color: [1.0; 3],
    };
    let mut scene = Scene::new(&sim, &[block], PANDA_READY_RAD, 0.08).unwrap();
    scene.hold(0.05);
    assert!(scene.near_contact(), "the block reaches the finger pads");
}
