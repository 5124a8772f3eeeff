//! volt-app: the VOLT label editor's UI, one egui app for the browser and the desktop.
//!
//! The app knows nothing of files or HTTP: it asks a [`DataSource`] for the episode list, an
//! episode's arrays, camera frames and labellings, and hands it the human labelling to save.
//! The browser entry (`volt-web`, over HTTP) and the desktop window (`volt app`, over files)
//! both run [`VoltApp`].
//!
//! The window: an episode browser on the left; on the right the cameras, the transport
//! (play, pause, steps, speed, accelerated preview), the timeline with one lane per labelling
//! and the editable human lane, the selected segment's details, agreement between the lanes,
//! the preview's rates and duration, the physics view of the preview replayed in the core's
//! simulation, and the joint, gripper and tracking-error plots. `view.rs` draws; this module
//! holds the state, takes replies and carries out actions.

pub mod api;
pub mod edit;
pub mod frames;
pub mod keys;
pub mod memory_source;
pub mod physics_view;
pub mod playback;
pub mod plots;
pub mod timeline;
mod view;

use egui::Ui;
use volt_core::labels::schema::{Labels, GROUND_TRUTH_LABELLER};
use volt_core::resample::{plan, summarize, IndexMap, PlanSummary, Rates, ResampleError};

use crate::api::{DataSource, EpisodeData, EpisodeSummary, Failure, FailureKind, LabellingSet, Reply, Request};
use crate::edit::Editor;
use crate::frames::FrameCache;
use crate::keys::Action;
use crate::playback::{Playback, Timeline};
use crate::timeline::{TimeView, TimelineEvent, TimelineLayout};

/// The example labelling bundled with the app (`assets/labels/example/`).
pub const BUNDLED_EXAMPLE_JSON: &str = include_str!("../../assets/labels/example/pick_place_demo.labels.json");

/// The bundled example, parsed.
pub fn bundled_example() -> Labels {
    Labels::from_json(BUNDLED_EXAMPLE_JSON).expect("the bundled example is checked by the tests").labels
}

/// Seconds between tries while the data source cannot be reached.
const RETRY_S: f64 = 2.0;
/// Frames fetched ahead of a playing playhead, per × of speed.
const PREFETCH_FRAMES: usize = 6;

/// A read-only lane: another labeller's labelling of the open episode.
struct ReadLane {
    labeller: String,
    labels: Option<Labels>,
    warnings: Vec<String>,
    error: Option<String>,
}

impl ReadLane {
    /// Whether the lane holds ground-truth phases: by its labels' provenance, or a lane named
    /// `ground_truth` (as `volt sim demos` names the directory) whose file cannot be read.
    fn is_ground_truth(&self) -> bool {
        match &self.labels {
            Some(labels) => labels.provenance.labeller == GROUND_TRUTH_LABELLER,
            None => self.labeller == "ground_truth",
        }
    }
}

/// The open episode.
struct OpenEpisode {
    summary: EpisodeSummary,
    data: Option<EpisodeData>,
    /// Why there are no arrays (labels-only sources, errors).
    data_message: Option<String>,
    lanes: Vec<ReadLane>,
    /// The human lane, once the labellings arrived.
    editor: Option<Editor>,
    /// Why the stored human labelling could not be used.
    human_error: Option<String>,
}

/// A message in the status line.
struct Status {
    text: String,
    error: bool,
}

/// The application state.
pub struct VoltApp<S: DataSource> {
    source: S,
    episodes: Option<Vec<EpisodeSummary>>,
    list_error: Option<String>,
    search: String,
    open: Option<OpenEpisode>,
    playback: Playback,
    view: TimeView,
    rates: Rates,
    ramp_steps: usize,
    preview: bool,
    /// The lane whose plan the preview plays: an index into the read-only lanes, or
    /// `usize::MAX` for the human lane.
    preview_lane: usize,
    frames: FrameCache,
    /// (lane, segment); the human lane is the last lane.
    selected: Option<(usize, usize)>,
    dragging: Option<usize>,
    /// The data source cannot be reached: what it said.
    banner: Option<String>,
    /// Requests to send again once the source answers.
    retry: Vec<Request>,
    retry_at_s: Option<f64>,
    status: Option<Status>,
    /// The labelling sent in the save in flight.
    saving: Option<Labels>,
    /// A save was refused because the stored labelling changed.
    conflict: bool,
    show_help: bool,
    now_s: f64,
    /// Where the timeline was drawn last.
    layout: Option<TimelineLayout>,
    /// The GPU adapter egui draws with (shown in the help window), once known.
    renderer: Option<String>,
    physics: physics_view::PhysicsView,
}

impl VoltApp<memory_source::MemorySource> {
    /// An app over labellings alone (no arrays, no video), e.g. label files on the desktop.
    pub fn new(labellings: Vec<Labels>) -> Self {
        VoltApp::with_source(memory_source::MemorySource::from_labellings(labellings))
    }
}

impl<S: DataSource> VoltApp<S> {
    /// An app over `source`; it asks for the episode list at once.
    pub fn with_source(mut source: S) -> Self {
        source.send(Request::Episodes);
        VoltApp {
            source,
            episodes: None,
            list_error: None,
            search: String::new(),
            open: None,
            playback: Playback::new(1),
            view: TimeView::full(1),
            rates: Rates::PAPER,
            ramp_steps: 0,
            preview: false,
            preview_lane: usize::MAX,
            frames: FrameCache::default(),
            selected: None,
            dragging: None,
            banner: None,
            retry: Vec::new(),
            retry_at_s: None,
            status: None,
            saving: None,
            conflict: false,
            show_help: false,
            now_s: 0.0,
            layout: None,
            renderer: None,
            physics: physics_view::PhysicsView::default(),
        }
    }

    pub fn source(&self) -> &S {
        &self.source
    }

    pub fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }

    /// The open episode's id.
    pub fn open_episode(&self) -> Option<&str> {
        self.open.as_ref().map(|o| o.summary.id.as_str())
    }

    /// The human lane's labelling, once loaded.
    pub fn human(&self) -> Option<&Labels> {
        self.open.as_ref()?.editor.as_ref().map(|e| &e.labels)
    }

    /// Whether the human lane has unsaved edits.
    pub fn is_dirty(&self) -> bool {
        self.open.as_ref().and_then(|o| o.editor.as_ref()).is_some_and(Editor::is_dirty)
    }

    /// The labellers of the read-only lanes, in lane order.
    pub fn lane_names(&self) -> Vec<&str> {
        self.open.iter().flat_map(|o| o.lanes.iter().map(|l| l.labeller.as_str())).collect()
    }

    /// The read-only lane marked as ground truth, if the episode has one.
    pub fn ground_truth_lane(&self) -> Option<&str> {
        self.open.as_ref()?.lanes.iter().find(|l| l.is_ground_truth()).map(|l| l.labeller.as_str())
    }

    /// The connection banner, when the source cannot be reached.
    pub fn banner(&self) -> Option<&str> {
        self.banner.as_deref()
    }

    /// The status line's text.
    pub fn status_text(&self) -> Option<&str> {
        self.status.as_ref().map(|s| s.text.as_str())
    }

    /// The source frame under the playhead.
    pub fn playhead_frame(&self) -> u64 {
        self.playback.source_frame()
    }

    /// Puts the playhead on a source frame.
    pub fn seek(&mut self, frame: u64) {
        self.playback.seek_source(frame);
    }

    /// Where a frame of a lane was drawn last (lane: the human lane is last), for aiming the
    /// pointer in tests.
    pub fn lane_point(&self, lane: usize, frame: f64) -> Option<egui::Pos2> {
        let layout = self.layout.as_ref()?;
        Some(egui::pos2(self.view.x_of(frame, layout.bars), *layout.lane_centers_y.get(lane)?))
    }

    /// The index of the human lane.
    pub fn human_lane_index(&self) -> usize {
        self.open.as_ref().map_or(0, |o| o.lanes.len())
    }

    /// The previewed lane's labels and their plan with the current rates (None: no labels,
    /// or the plan's error).
    fn preview_plan(&self) -> Option<(&Labels, Result<IndexMap, ResampleError>)> {
        let labels = self.preview_labels()?;
        Some((labels, plan(labels, self.rates, self.ramp_steps)))
    }

    /// The plan the preview plays, with the current rates.
    pub fn plan_summary(&self) -> Option<PlanSummary> {
        let (labels, map) = self.preview_plan()?;
        Some(summarize(labels, self.rates, self.ramp_steps, &map.ok()?))
    }

    /// Opens an episode: asks for its arrays and labellings.
    pub fn open(&mut self, id: &str) {
        let Some(summary) = self.episodes.iter().flatten().find(|e| e.id == id).cloned() else { return };
        self.frames.clear();
        self.playback = Playback::new(summary.frames as u64);
        self.view = TimeView::full(summary.frames as u64);
        self.selected = None;
        self.dragging = None;
        self.preview = false;
        self.preview_lane = usize::MAX;
        self.conflict = false;
        self.physics.clear();
        self.source.send(Request::Episode(summary.id.clone()));
        self.source.send(Request::Labels(summary.id.clone()));
        self.open = Some(OpenEpisode {
            summary,
            data: None,
            data_message: None,
            lanes: Vec::new(),
            editor: None,
            human_error: None,
        });
    }

    /// Draws the whole app into `ui` (and takes replies, keys and the clock first).
    pub fn show(&mut self, ui: &mut Ui) {
        let ctx = ui.ctx().clone();
        let dt_s = ctx.input(|i| {
            self.now_s = i.time;
            i.stable_dt.min(0.1) as f64
        });
        self.take_replies(&ctx);
        self.retry_if_due(&ctx);
        if !ctx.egui_wants_keyboard_input() {
            for action in ctx.input(keys::actions) {
                self.act(action);
            }
        }
        let fps = self.open.as_ref().map_or(20.0, |o| o.summary.fps);
        self.playback.advance(dt_s, fps);
        self.physics.advance();
        if self.playback.playing || self.physics.is_running() {
            ctx.request_repaint();
        }

        egui::Panel::top("volt_header").show(ui, |ui| self.header(ui));
        egui::Panel::left("volt_episodes").resizable(true).default_size(230.0).show(ui, |ui| self.browser(ui));
        egui::CentralPanel::default().show(ui, |ui| {
            egui::ScrollArea::vertical().auto_shrink([false, false]).show(ui, |ui| self.episode_view(ui));
        });
        if self.show_help {
            self.show_help = keys::help_window(&ctx, self.renderer.as_deref());
        }
    }

    // ---- data ----

    fn take_replies(&mut self, ctx: &egui::Context) {
        for (request, reply) in self.source.poll() {
            match reply {
                Ok(reply) => {
                    self.banner = None;
                    self.receive(ctx, request, reply);
                }
                Err(failure) => self.failed(ctx, request, failure),
            }
        }
    }

    fn receive(&mut self, ctx: &egui::Context, request: Request, reply: Reply) {
        match (request, reply) {
            (_, Reply::Episodes(list)) => {
                let first = list.episodes.first().map(|e| e.id.clone());
                self.episodes = Some(list.episodes);
                self.list_error = None;
                if self.open.is_none() {
                    if let Some(id) = first {
                        self.open(&id);
                    }
                }
            }
            (Request::Episode(id), Reply::Episode(data)) => {
                if let Some(open) = self.open.as_mut().filter(|o| o.summary.id == id) {
                    open.data = Some(*data);
                }
            }
            (Request::Labels(id), Reply::Labels(set)) => {
                if let Some(open) = self.open.as_mut().filter(|o| o.summary.id == id) {
                    take_labellings(open, set);
                }
            }
            (Request::Frame { episode, camera, frame }, Reply::Frame(bytes)) => {
                self.frames.receive(ctx, (episode, camera, frame), Ok(bytes));
            }
            (Request::SaveHuman { episode, .. }, Reply::Saved(saved)) => {
                let sent = self.saving.take();
                if let (Some(open), Some(sent)) = (self.open.as_mut().filter(|o| o.summary.id == episode), sent) {
                    if let Some(editor) = open.editor.as_mut() {
                        editor.mark_saved(sent, saved.revision.clone());
                    }
                    if !open.summary.labellers.iter().any(|l| l == "human") {
                        open.summary.labellers.push("human".into());
                    }
                }
                self.set_status(format!("saved {} (revision {})", saved.saved, saved.revision), false);
            }
            (request, reply) => {
                self.set_status(format!("unexpected answer to {request:?}: {reply:?}"), true);
            }
        }
    }

    fn failed(&mut self, ctx: &egui::Context, request: Request, failure: Failure) {
        if failure.kind == FailureKind::Unreachable {
            self.banner = Some(failure.message.clone());
            match &request {
                Request::Frame { episode, camera, frame } => {
                    self.frames.receive(ctx, (episode.clone(), camera.clone(), *frame), Err(failure.message));
                }
                Request::SaveHuman { .. } => {
                    self.saving = None;
                    self.set_status(format!("not saved: {} (your edits are kept; save again)", failure.message), true);
                }
                _ => self.retry.push(request),
            }
            self.retry_at_s.get_or_insert(self.now_s + RETRY_S);
            ctx.request_repaint_after_secs(RETRY_S as f32);
            return;
        }
        match request {
            Request::Episodes => self.list_error = Some(failure.message),
            Request::Episode(id) => {
                if let Some(open) = self.open.as_mut().filter(|o| o.summary.id == id) {
                    open.data_message = Some(failure.message);
                }
            }
            Request::Labels(id) => self.set_status(format!("labellings of {id}: {}", failure.message), true),
            Request::Frame { episode, camera, frame } => {
                self.frames.receive(ctx, (episode, camera, frame), Err(failure.message));
            }
            Request::SaveHuman { .. } => {
                self.saving = None;
                self.conflict = failure.kind == FailureKind::Conflict;
                self.set_status(format!("not saved: {}", failure.message), true);
            }
        }
    }

    fn retry_if_due(&mut self, ctx: &egui::Context) {
        let Some(at) = self.retry_at_s else { return };
        if self.now_s < at {
            ctx.request_repaint_after_secs((at - self.now_s) as f32);
            return;
        }
        self.retry_at_s = None;
        self.frames.retry_failed();
        let requests = std::mem::take(&mut self.retry);
        if requests.is_empty() && self.banner.is_some() {
            // Only frames failed: ask for the list again to learn whether the source is back.
            self.source.send(Request::Episodes);
        }
        for request in requests {
            self.source.send(request);
        }
    }

    fn set_status(&mut self, text: String, error: bool) {
        self.status = Some(Status { text, error });
    }

    /// Saves the human lane (neighbours of one kind merged first).
    pub fn save(&mut self) {
        let Some(open) = self.open.as_ref() else { return };
        let Some(editor) = open.editor.as_ref() else { return };
        let (labels, merged) = edit::canonical(&editor.labels);
        let json = labels.to_json();
        self.source.send(Request::SaveHuman {
            episode: open.summary.id.clone(),
            json: json.clone(),
            based_on: editor.based_on.clone(),
        });
        self.saving = Some(labels);
        self.conflict = false;
        let note = if merged > 0 { format!(" ({merged} neighbours of one kind merged)") } else { String::new() };
        self.set_status(format!("saving{note}…"), false);
    }

    /// Hands the human lane to the user as a JSON file (where the source can).
    pub fn download(&mut self) {
        let Some(open) = self.open.as_ref() else { return };
        let Some(editor) = open.editor.as_ref() else { return };
        let name = format!("{}.labels.json", open.summary.id);
        let json = edit::canonical(&editor.labels).0.to_json();
        self.source.download(&name, &json);
    }

    /// Reloads the open episode's labellings, dropping unsaved edits.
    pub fn reload_labels(&mut self) {
        if let Some(open) = self.open.as_mut() {
            open.editor = None;
            self.conflict = false;
            self.source.send(Request::Labels(open.summary.id.clone()));
        }
    }

    // ---- actions ----

    /// The labels of lane `lane` (the human lane last).
    fn lane_labels(&self, lane: usize) -> Option<&Labels> {
        let open = self.open.as_ref()?;
        match open.lanes.get(lane) {
            Some(read) => read.labels.as_ref(),
            None if lane == open.lanes.len() => open.editor.as_ref().map(|e| &e.labels),
            None => None,
        }
    }

    fn preview_labels(&self) -> Option<&Labels> {
        let lane = if self.preview_lane == usize::MAX { self.human_lane_index() } else { self.preview_lane };
        self.lane_labels(lane)
    }

    /// The selected segment of the human lane, or the one under the playhead.
    fn human_target(&self) -> Option<usize> {
        let human = self.human_lane_index();
        match self.selected {
            Some((lane, segment)) if lane == human => Some(segment),
            _ => self.human().map(|l| edit::segment_index_at(l, self.playhead_frame())),
        }
    }

    fn edit(&mut self, what: &str, op: impl FnOnce(&mut Labels) -> Result<(), edit::EditRefused>) {
        let Some(editor) = self.open.as_mut().and_then(|o| o.editor.as_mut()) else { return };
        match editor.apply(op) {
            Ok(()) => self.status = None,
            Err(refused) => self.set_status(format!("{what}: {}", refused.0), true),
        }
        self.clamp_selection();
    }

    fn clamp_selection(&mut self) {
        if let Some((lane, segment)) = self.selected {
            let count = self.lane_labels(lane).map_or(0, |l| l.segments.len());
            self.selected = (count > 0).then(|| (lane, segment.min(count - 1)));
        }
    }

    /// Does what a shortcut (or its button) does.
    pub fn act(&mut self, action: Action) {
        let human = self.human_lane_index();
        match action {
            Action::TogglePlay => {
                self.playback.playing = !self.playback.playing;
                if self.playback.playing && self.playback.index() + 1 >= self.playback.timeline.len() {
                    self.playback.home();
                }
            }
            Action::Step(n) => {
                self.playback.playing = false;
                self.playback.step(n);
            }
            Action::Home => self.playback.home(),
            Action::End => self.playback.end(),
            Action::Faster => self.playback.change_speed(true),
            Action::Slower => self.playback.change_speed(false),
            Action::Undo | Action::Redo => {
                if let Some(editor) = self.open.as_mut().and_then(|o| o.editor.as_mut()) {
                    let done = if action == Action::Undo { editor.undo() } else { editor.redo() };
                    if !done {
                        let what = if action == Action::Undo { "nothing to undo" } else { "nothing to redo" };
                        self.set_status(what.into(), false);
                    }
                }
                self.clamp_selection();
            }
            Action::Split => {
                let frame = self.playhead_frame();
                self.edit("split", |l| edit::split_at(l, frame));
                if let Some(l) = self.human() {
                    self.selected = Some((human, edit::segment_index_at(l, frame)));
                }
            }
            Action::MergeWithNext => {
                if let Some(s) = self.human_target() {
                    self.edit("merge", |l| edit::merge_with_next(l, s));
                }
            }
            Action::DeleteSegment => {
                if let Some(s) = self.human_target() {
                    self.edit("delete", |l| edit::delete(l, s));
                }
            }
            Action::SetKind(kind) => {
                if let Some(s) = self.human_target() {
                    self.edit("kind", |l| edit::set_kind(l, s, kind));
                }
            }
            Action::AcceptSelected => match self.selected {
                Some((lane, s)) if lane != human => {
                    if let Some(segment) = self.lane_labels(lane).and_then(|l| l.segments.get(s)).cloned() {
                        self.edit("accept", |l| edit::accept_segment(l, &segment));
                    }
                }
                _ => self.set_status("select a proposed segment (another lane) to accept it".into(), false),
            },
            Action::ToggleLoop => {
                if self.playback.looping.is_some() {
                    self.playback.looping = None;
                } else if let Some(segment) =
                    self.selected.and_then(|(lane, s)| self.lane_labels(lane).and_then(|l| l.segments.get(s)))
                {
                    self.playback.looping = Some((segment.start_frame, segment.end_frame));
                    self.playback.playing = true;
                }
            }
            Action::TogglePreview => self.set_preview(!self.preview),
            Action::ReplayPhysics => {
                if !self.physics.is_running() {
                    self.start_physics();
                }
            }
            Action::Save => self.save(),
            Action::ToggleHelp => self.show_help = !self.show_help,
            Action::Dismiss => {
                self.show_help = false;
                self.selected = None;
            }
        }
    }

    fn set_preview(&mut self, on: bool) {
        let positions = if on {
            self.preview_plan()
                .and_then(|(_, map)| map.ok())
                .map(|map| map.versions[0].steps.iter().map(|s| s.position).collect::<Vec<f64>>())
        } else {
            None
        };
        match positions {
            Some(positions) => {
                self.preview = true;
                self.playback.set_timeline(Timeline::Resampled { positions });
            }
            None => {
                if on {
                    self.set_status("no preview: the lane has no labels".into(), true);
                }
                self.preview = false;
                let frames = self.open.as_ref().map_or(1, |o| o.summary.frames as u64);
                self.playback.set_timeline(Timeline::Source { frames });
            }
        }
    }

    fn timeline_event(&mut self, event: TimelineEvent) {
        match event {
            TimelineEvent::Select { lane, segment, frame } => {
                self.selected = Some((lane, segment));
                self.playback.seek_source(frame);
            }
            TimelineEvent::Scrub(frame) => self.playback.seek_source(frame),
            TimelineEvent::BeginDrag { .. } => {
                if let Some(editor) = self.open.as_mut().and_then(|o| o.editor.as_mut()) {
                    editor.begin_gesture();
                }
            }
            TimelineEvent::Drag { boundary, start_frame } => {
                if let Some(editor) = self.open.as_mut().and_then(|o| o.editor.as_mut()) {
                    let _ = editor.gesture(|l| edit::move_boundary(l, boundary, start_frame));
                }
            }
            TimelineEvent::EndDrag => {
                if let Some(editor) = self.open.as_mut().and_then(|o| o.editor.as_mut()) {
                    editor.end_gesture();
                }
            }
        }
    }
}

impl<S: DataSource> VoltApp<S> {
    /// The physics replay's status (for tests): the report once done.
    pub fn physics_report(&self) -> Option<&volt_core::sim::replay::ReplayReport> {
        self.physics.report.as_ref()
    }

    /// Whether the physics replay is still running.
    pub fn physics_running(&self) -> bool {
        self.physics.is_running()
    }

    /// Replays the preview's plan of the open episode in physics.
    pub fn start_physics(&mut self) {
        let Some(data) = self.open.as_ref().and_then(|o| o.data.as_ref()) else { return };
        let Some(layout) = data.layout.clone() else { return };
        let Some((labels, map)) = self.preview_plan() else { return };
        let map = match map {
            Ok(map) => map,
            Err(e) => {
                self.set_status(format!("no physics replay: {e}"), true);
                return;
            }
        };
        let episode = data.to_episode();
        let name = format!(
            "{} at speed-up ×{} / maintain ×{}",
            labels.provenance.labeller, self.rates.speed_up, self.rates.maintain_speed
        );
        self.physics.start(&layout, &episode.resampled(&map.versions[0]), name);
    }

    /// The physics frame to show: the playhead's step in the preview, else the latest.
    fn physics_frame(&self) -> usize {
        if self.preview {
            self.playback.index() as usize + 1
        } else {
            usize::MAX
        }
    }
}

/// Lane order: the VLM's proposal first, then the baselines, other labellers, the ground truth.
fn lane_rank(lane: &ReadLane) -> (u8, String) {
    let rank = match lane.labeller.as_str() {
        _ if lane.is_ground_truth() => 4,
        l if l.starts_with("volt") || l.starts_with("vlm") => 0,
        "sail" => 1,
        "demospeedup" => 2,
        _ => 3,
    };
    (rank, lane.labeller.clone())
}

/// Turns the stored labellings into lanes and the human lane's editor.
fn take_labellings(open: &mut OpenEpisode, mut set: LabellingSet) {
    let frames = open.summary.frames as u64;
    let fps = open.summary.fps;
    let read = |entry: &api::StoredLabelling| -> Result<(Labels, Vec<String>), String> {
        if let Some(error) = &entry.error {
            return Err(error.clone());
        }
        let value = entry.labels.as_ref().ok_or("the entry has no labels")?;
        let normalized = Labels::from_value(value).map_err(|e| e.to_string())?;
        let labels = normalized.labels;
        if labels.frame_count != frames {
            return Err(format!("covers {} frames; the episode has {frames}", labels.frame_count));
        }
        let mut warnings = entry.warnings.clone();
        warnings.extend(normalized.warnings.into_iter().map(|w| w.message));
        Ok((labels, warnings))
    };
    open.human_error = None;
    let human = set.remove("human");
    open.editor = Some(match human.as_ref().map(|h| (read(h), h.revision.clone())) {
        Some((Ok((labels, _)), revision)) => Editor::new(labels, revision),
        Some((Err(error), revision)) => {
            open.human_error = Some(error);
            let mut editor = Editor::new(edit::blank(&open.summary.id, fps, frames, ""), None);
            editor.based_on = revision;
            editor
        }
        None => Editor::new(edit::blank(&open.summary.id, fps, frames, ""), None),
    });
    let mut lanes: Vec<ReadLane> = set
        .iter()
        .map(|(labeller, entry)| match read(entry) {
            Ok((labels, warnings)) => {
                ReadLane { labeller: labeller.clone(), labels: Some(labels), warnings, error: None }
            }
            Err(error) => {
                ReadLane { labeller: labeller.clone(), labels: None, warnings: Vec::new(), error: Some(error) }
            }
        })
        .collect();
    lanes.sort_by_key(lane_rank);
    open.lanes = lanes;
}

impl<S: DataSource> eframe::App for VoltApp<S> {
    fn ui(&mut self, ui: &mut Ui, frame: &mut eframe::Frame) {
        if let Some(state) = frame.wgpu_render_state() {
            if self.renderer.is_none() {
                let info = state.adapter.get_info();
                let renderer = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
                log::info!("volt-app draws with {renderer}");
                self.renderer = Some(renderer);
            }
            let index = self.physics_frame();
            self.physics.render(state, index);
        }
        self.show(ui);
    }
}

#[cfg(all(test, not(target_arch = "wasm32")))]
mod tests;

// `wasm-pack test --headless --chrome app` runs the unit tests in a browser.
#[cfg(all(test, target_arch = "wasm32"))]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);
