//! Interaction tests of the whole app (egui_kittest): pointer and key events in, labels out.

use egui::{Key, Modifiers};
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use volt_core::episode::{CameraRole, Series};
use volt_core::labels::schema::{Labels, Segment, SegmentKind};

use crate::api::{CameraInfo, EpisodeData, EpisodeSummary};
use crate::memory_source::MemorySource;
use crate::VoltApp;

const M: SegmentKind = SegmentKind::MaintainSpeed;
const S: SegmentKind = SegmentKind::SpeedUp;
const FRAMES: usize = 100;

type App = VoltApp<MemorySource>;

fn labels(labeller: &str, spans: &[(u64, u64, SegmentKind)]) -> Labels {
    let mut l = crate::edit::blank("demo", 20.0, FRAMES as u64, "2026-12-14T00:00:00Z");
    l.provenance.labeller = labeller.into();
    l.segments = spans
        .iter()
        .map(|&(start_frame, end_frame, kind)| Segment {
            start_frame,
            end_frame,
            kind,
            subtask: format!("{labeller} {start_frame}"),
            reasoning: format!("because {start_frame}"),
        })
        .collect();
    l
}

fn jpeg(shade: u8) -> Vec<u8> {
    let image = image::RgbImage::from_pixel(16, 12, image::Rgb([shade, 80, 80]));
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new(&mut bytes).encode_image(&image).unwrap();
    bytes
}

/// One 100-frame episode with arrays, a camera and a SAIL labelling.
fn source(with_camera: bool) -> MemorySource {
    let names: Vec<String> = (1..=7).map(|j| format!("joint{j}")).chain(["gripper".to_string()]).collect();
    let rows: Vec<Vec<f64>> =
        (0..FRAMES).map(|f| (0..8).map(|c| (f as f64 * 0.05 + c as f64).sin() * 0.5).collect()).collect();
    let state = Series::from_rows(names, &rows).unwrap();
    let cameras =
        if with_camera { vec![CameraInfo { name: "front".into(), role: CameraRole::Fixed }] } else { Vec::new() };
    let mut source = MemorySource::default();
    source.add_episode(
        EpisodeSummary {
            id: "demo".into(),
            task: "stack the tower".into(),
            frames: FRAMES,
            fps: 20.0,
            duration_s: 5.0,
            cameras: cameras.clone(),
            labellers: Vec::new(),
        },
        EpisodeData {
            id: "demo".into(),
            task: "stack the tower".into(),
            fps: 20.0,
            timestamps_s: (0..FRAMES).map(|f| f as f64 / 20.0).collect(),
            state: state.clone(),
            commanded: Some(state),
            tcp_pose: None,
            cameras,
            layout: None,
        },
    );
    if with_camera {
        source.frames.insert(("demo".into(), "front".into()), (0..FRAMES).map(|f| jpeg(f as u8 * 2)).collect());
    }
    source.store("demo", "sail", labels("sail", &[(0, 39, S), (40, 99, M)]).to_json());
    source
}

fn harness(source: MemorySource) -> Harness<'static, App> {
    let mut harness = Harness::builder()
        .with_size(egui::vec2(1280.0, 900.0))
        .build_ui_state(|ui, app: &mut App| app.show(ui), VoltApp::with_source(source));
    harness.run_steps(4);
    harness
}

fn spans(labels: &Labels) -> Vec<(u64, u64, SegmentKind)> {
    labels.segments.iter().map(|s| (s.start_frame, s.end_frame, s.kind)).collect()
}

fn press(harness: &mut Harness<'static, App>, key: Key) {
    harness.key_press(key);
    harness.run_steps(2);
}

fn press_with(harness: &mut Harness<'static, App>, modifiers: Modifiers, key: Key) {
    harness.key_press_modifiers(modifiers, key);
    harness.run_steps(2);
}

/// Splits the human lane at frame 50 and makes the second half speed-up.
fn split_at_50(harness: &mut Harness<'static, App>) {
    harness.state_mut().seek(50);
    harness.run_steps(1);
    press(harness, Key::S);
    press(harness, Key::Num1);
    assert_eq!(spans(harness.state().human().unwrap()), vec![(0, 49, M), (50, 99, S)]);
}

fn saved_human(harness: &Harness<'static, App>) -> Labels {
    let json = harness.state().source().stored("demo", "human").expect("a saved human labelling");
    let read = Labels::from_json(json).unwrap();
    assert!(read.warnings.is_empty(), "{:?}", read.warnings);
    read.labels
}

#[test]
fn loads_the_episode_with_its_lanes_and_video() {
    let harness = harness(source(true));
    let app = harness.state();
    assert_eq!(app.open_episode(), Some("demo"));
    assert_eq!(app.lane_names(), vec!["sail"]);
    assert_eq!(spans(app.human().unwrap()), vec![(0, 99, M)], "a new human lane is all maintain-speed");
    assert!(!app.frames.is_empty(), "the playhead's frame was fetched and decoded");
    harness.get_by_label("stack the tower");
    harness.get_by_label("Play");
}

#[test]
fn drag_a_boundary_then_undo_and_redo() {
    let mut harness = harness(source(false));
    split_at_50(&mut harness);
    let human = harness.state().human_lane_index();
    let from = harness.state().lane_point(human, 50.0).unwrap();
    let to = harness.state().lane_point(human, 30.0).unwrap();
    harness.drag_at(from);
    harness.run_steps(1);
    for step in 1..=5 {
        harness.hover_at(from + (to - from) * step as f32 / 5.0);
        harness.run_steps(1);
    }
    harness.drop_at(to);
    harness.run_steps(2);
    assert_eq!(spans(harness.state().human().unwrap()), vec![(0, 29, M), (30, 99, S)]);
    // The whole drag is one undo step.
    press_with(&mut harness, Modifiers::COMMAND, Key::Z);
    assert_eq!(spans(harness.state().human().unwrap()), vec![(0, 49, M), (50, 99, S)]);
    press_with(&mut harness, Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    assert_eq!(spans(harness.state().human().unwrap()), vec![(0, 29, M), (30, 99, S)]);
    press_with(&mut harness, Modifiers::COMMAND, Key::Z);
    press_with(&mut harness, Modifiers::COMMAND, Key::Z);
    press_with(&mut harness, Modifiers::COMMAND, Key::Z);
    assert_eq!(spans(harness.state().human().unwrap()), vec![(0, 99, M)], "undo goes back to the start");
}

#[test]
fn split_accept_and_save_write_the_expected_labels() {
    let mut harness = harness(source(false));
    split_at_50(&mut harness);
    // Click SAIL's first segment and accept it (A) over frames 0–39.
    let point = harness.state().lane_point(0, 10.0).unwrap();
    harness.hover_at(point);
    harness.run_steps(1);
    harness.drag_at(point);
    harness.run_steps(1);
    harness.drop_at(point);
    harness.run_steps(2);
    press(&mut harness, Key::A);
    assert_eq!(spans(harness.state().human().unwrap()), vec![(0, 39, S), (40, 49, M), (50, 99, S)]);
    assert!(harness.state().is_dirty());
    harness.get_by_label("Save*").click();
    harness.run_steps(3);
    let saved = saved_human(&harness);
    assert_eq!(spans(&saved), vec![(0, 39, S), (40, 49, M), (50, 99, S)]);
    assert_eq!(saved.segments[0].reasoning, "because 0", "the accepted segment keeps SAIL's text");
    assert_eq!(saved.provenance.labeller, "human");
    assert!(!harness.state().is_dirty());
    // Ctrl+S saves too, with neighbours of one kind merged: 2 makes the segment under the
    // playhead (frame 10) maintain-speed, like the next one.
    press(&mut harness, Key::Num2);
    assert!(harness.state().is_dirty());
    press_with(&mut harness, Modifiers::COMMAND, Key::S);
    assert_eq!(spans(&saved_human(&harness)), vec![(0, 49, M), (50, 99, S)]);
    assert_eq!(spans(harness.state().human().unwrap()), vec![(0, 49, M), (50, 99, S)]);
}

#[test]
fn a_second_tab_saving_first_is_not_overwritten() {
    let mut harness = harness(source(false));
    split_at_50(&mut harness);
    // Another copy saves the episode after this one loaded it.
    let other = labels("human", &[(0, 9, S), (10, 99, M)]).to_json();
    harness.state_mut().source_mut().store("demo", "human", other.clone());
    press_with(&mut harness, Modifiers::COMMAND, Key::S);
    assert_eq!(harness.state().source().stored("demo", "human"), Some(other.as_str()));
    assert!(harness.state().status_text().unwrap().contains("saved elsewhere"), "{:?}", harness.state().status_text());
    assert!(harness.state().is_dirty(), "the edits are kept");
    harness.get_by_label("Reload it (drops my edits)").click();
    harness.run_steps(3);
    assert_eq!(spans(harness.state().human().unwrap()), vec![(0, 9, S), (10, 99, M)]);
}

#[test]
fn a_server_that_is_down_shows_a_banner_and_is_retried() {
    let mut down = source(false);
    down.unreachable = true;
    let mut harness = harness(down);
    assert!(harness.state().banner().is_some());
    assert!(harness.state().open_episode().is_none());
    harness.get_by_label_contains("Cannot reach the data source");
    harness.state_mut().source_mut().unreachable = false;
    for _ in 0..200 {
        harness.step();
        if harness.state().open_episode().is_some() {
            break;
        }
    }
    assert_eq!(harness.state().open_episode(), Some("demo"));
    assert!(harness.state().banner().is_none());
}

#[test]
fn broken_label_files_are_shown_with_their_reason() {
    let mut bad = source(false);
    bad.store("demo", "human", "{ not json".into());
    let mut short = labels("demospeedup", &[(0, 49, M)]);
    short.frame_count = 50;
    bad.store("demo", "demospeedup", short.to_json());
    let harness = harness(bad);
    harness.get_by_label_contains("the stored human labelling cannot be used");
    assert_eq!(spans(harness.state().human().unwrap()), vec![(0, 99, M)], "a fresh lane to edit instead");
    harness.get_by_label_contains("no video");
    assert_eq!(harness.state().lane_names(), vec!["sail", "demospeedup"]);
}

#[test]
fn the_ground_truth_lane_is_marked_by_its_provenance_and_compared_against() {
    let mut with_truth = source(false);
    // Named otherwise than `ground_truth`: the provenance says what it is.
    with_truth.store("demo", "phases", labels("ground-truth", &[(0, 29, S), (30, 99, M)]).to_json());
    with_truth.store("demo", "zeta", labels("zeta", &[(0, 99, M)]).to_json());
    let harness = harness(with_truth);
    let app = harness.state();
    assert_eq!(app.ground_truth_lane(), Some("phases"));
    assert_eq!(app.lane_names(), vec!["sail", "zeta", "phases"], "the ground truth comes last");
    harness.get_by_label("vs ground truth");

    let harness = self::harness(source(false));
    assert_eq!(harness.state().ground_truth_lane(), None);
    assert!(harness.query_by_label("vs ground truth").is_none());
}

#[test]
fn playback_and_preview_follow_the_keys() {
    let mut harness = harness(source(true));
    press(&mut harness, Key::ArrowRight);
    press_with(&mut harness, Modifiers::SHIFT, Key::ArrowRight);
    assert_eq!(harness.state().playhead_frame(), 11);
    press(&mut harness, Key::End);
    assert_eq!(harness.state().playhead_frame(), 99);
    press(&mut harness, Key::Home);
    // Preview by SAIL's lane: ×4 over 40 frames, ×2 over 60 → 10 + 30 kept steps.
    harness.state_mut().preview_lane = 0;
    press(&mut harness, Key::P);
    let summary = harness.state().plan_summary().unwrap();
    assert_eq!(summary.steps_per_version[0], 40);
    assert_eq!(harness.state().playback.timeline.len(), 40);
    press(&mut harness, Key::ArrowRight);
    assert_eq!(harness.state().playhead_frame(), 4, "one preview step skips four speed-up frames");
    press(&mut harness, Key::Space);
    assert!(harness.state().playback.playing);
    press(&mut harness, Key::Space);
    assert!(!harness.state().playback.playing);
    press(&mut harness, Key::H);
    harness.get_by_label("Keyboard shortcuts");
}

#[test]
fn the_preview_replays_in_physics_with_its_metrics() {
    use volt_core::sim::demonstrator::{demonstrate, DemoConfig};
    use volt_core::sim::scene::SimConfig;
    use volt_core::sim::tasks::TaskKind;
    let demo = demonstrate(TaskKind::PushCup, 0, &SimConfig::default(), &DemoConfig::default(), "2026-12-14T00:00:00Z")
        .unwrap();
    let e = &demo.episode;
    let mut source = MemorySource::default();
    let summary = EpisodeSummary {
        id: e.id.clone(),
        task: e.task.clone(),
        frames: e.frame_count(),
        fps: e.fps,
        duration_s: e.frame_count() as f64 / e.fps,
        cameras: Vec::new(),
        labellers: Vec::new(),
    };
    let data = EpisodeData::of_episode(e, Some(demo.layout.clone()));
    source.add_episode(summary, data);
    source.store(&e.id, "ground_truth", demo.ground_truth.to_json());
    let mut harness = harness(source);
    // Preview by the ground truth at ×4 / ×2, replayed in physics.
    harness.state_mut().preview_lane = 0;
    harness.get_by_label("Replay the preview in physics").click();
    harness.run_steps(2);
    assert!(harness.state().physics_running());
    for _ in 0..2000 {
        if !harness.state().physics_running() {
            break;
        }
        harness.step();
    }
    let report = harness.state().physics_report().expect("the replay finished").clone();
    assert!(report.success, "{}", report.detail);
    let steps = harness.state().plan_summary().unwrap().steps_per_version[0];
    assert_eq!(report.steps, steps, "the replay follows the preview's plan");
    harness.run_steps(2);
    harness.get_by_label("success");
    harness.get_by_label_contains("physics replay of");
}
