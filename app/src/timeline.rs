//! The segment timeline: a time ruler and one lane per labelling on a shared, zoomable time
//! axis; segments as coloured bars with their subtask inside and the reasoning on hover. The
//! editable (human) lane's boundaries can be dragged. Drawing returns what the pointer did;
//! the app turns that into edits.

use egui::{Align2, Color32, CursorIcon, FontId, Pos2, Rect, Sense, Stroke, StrokeKind, Ui, Vec2};
use volt_core::labels::schema::{Labels, Segment, SegmentKind};
use volt_core::labels::timecode::{format_frame, format_timecode};

/// Fill colour of a kind: warm for speed-up, cool for maintain-speed.
pub fn kind_color(kind: SegmentKind) -> Color32 {
    match kind {
        SegmentKind::SpeedUp => Color32::from_rgb(230, 126, 34),
        SegmentKind::MaintainSpeed => Color32::from_rgb(52, 120, 200),
    }
}

/// The playhead's colour (visible on both themes).
pub const PLAYHEAD_COLOR: Color32 = Color32::from_rgb(230, 40, 60);

/// Width of the lane titles left of the bars.
pub const TITLE_WIDTH: f32 = 150.0;
/// Height of one lane.
pub const LANE_HEIGHT: f32 = 30.0;
const RULER_HEIGHT: f32 = 20.0;
/// How close (points) the pointer must be to a boundary to grab it.
const GRAB_DISTANCE: f32 = 6.0;

/// The visible range of the time axis, in (fractional) frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeView {
    pub start: f64,
    pub end: f64,
}

impl TimeView {
    pub fn full(frames: u64) -> Self {
        TimeView { start: 0.0, end: frames.max(1) as f64 }
    }

    pub fn x_of(&self, frame: f64, rect: Rect) -> f32 {
        rect.left() + ((frame - self.start) / (self.end - self.start)) as f32 * rect.width()
    }

    pub fn frame_at(&self, x: f32, rect: Rect) -> f64 {
        self.start + ((x - rect.left()) / rect.width()) as f64 * (self.end - self.start)
    }

    /// Zooms by `factor` (> 1: in) keeping `around` in place, within `0..frames`.
    pub fn zoom(&mut self, factor: f64, around: f64, frames: u64) {
        let total = frames.max(1) as f64;
        let width = ((self.end - self.start) / factor).clamp(10.0_f64.min(total), total);
        let share = ((around - self.start) / (self.end - self.start)).clamp(0.0, 1.0);
        self.start = around - share * width;
        self.end = self.start + width;
        self.pan(0.0, frames);
    }

    /// Moves the range by `frames_delta`, within `0..frames`.
    pub fn pan(&mut self, frames_delta: f64, frames: u64) {
        let total = frames.max(1) as f64;
        let width = (self.end - self.start).min(total);
        self.start = (self.start + frames_delta).clamp(0.0, total - width);
        self.end = self.start + width;
    }
}

/// One lane to draw.
pub struct Lane<'a> {
    pub title: String,
    /// Shown under the title (model, revision state).
    pub subtitle: String,
    pub labels: Option<&'a Labels>,
    /// Why there are no labels to show.
    pub message: Option<String>,
    pub editable: bool,
    /// The ground-truth phases: the title is drawn in gold.
    pub ground_truth: bool,
}

/// What the pointer did on the timeline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimelineEvent {
    /// A segment was clicked (lane, segment) at a frame.
    Select {
        lane: usize,
        segment: usize,
        frame: u64,
    },
    /// The ruler was clicked or dragged to a frame.
    Scrub(u64),
    /// A boundary of the editable lane was grabbed.
    BeginDrag {
        boundary: usize,
    },
    /// It is being dragged: the later segment should start at `start_frame`.
    Drag {
        boundary: usize,
        start_frame: u64,
    },
    EndDrag,
}

/// What the timeline shows besides the lanes.
pub struct Marks {
    pub frames: u64,
    pub fps: f64,
    pub playhead_frame: u64,
    /// (lane, segment).
    pub selected: Option<(usize, usize)>,
    pub looping: Option<(u64, u64)>,
}

/// Where the timeline was drawn (tests and scripted checks aim the pointer with it).
#[derive(Clone, Debug, PartialEq)]
pub struct TimelineLayout {
    /// The area of the bars: x maps to frames through the view.
    pub bars: Rect,
    pub ruler_center_y: f32,
    /// The vertical centre of each lane, in lane order.
    pub lane_centers_y: Vec<f32>,
}

/// Draws the ruler and the lanes; `dragging` holds the boundary being dragged between frames.
pub fn timeline(
    ui: &mut Ui,
    view: &mut TimeView,
    lanes: &[Lane],
    marks: &Marks,
    dragging: &mut Option<usize>,
) -> (Vec<TimelineEvent>, TimelineLayout) {
    let mut events = Vec::new();
    let width = ui.available_width();
    let height = RULER_HEIGHT + LANE_HEIGHT * lanes.len() as f32 + 4.0 * lanes.len() as f32;
    let (whole, _) = ui.allocate_exact_size(Vec2::new(width, height), Sense::hover());
    let bars = Rect::from_min_max(Pos2::new(whole.left() + TITLE_WIDTH, whole.top()), whole.max);

    // Zoom and pan with the wheel over the timeline.
    if ui.rect_contains_pointer(bars) {
        let (zoom, scroll, pointer) = ui.input(|i| (i.zoom_delta(), i.smooth_scroll_delta, i.pointer.hover_pos()));
        if let Some(pointer) = pointer {
            if (zoom - 1.0).abs() > 1e-3 {
                view.zoom(zoom as f64, view.frame_at(pointer.x, bars), marks.frames);
            } else {
                let delta = if scroll.x.abs() > scroll.y.abs() { scroll.x } else { scroll.y };
                if delta.abs() > 0.0 {
                    let frames_per_point = (view.end - view.start) / bars.width() as f64;
                    view.pan(-(delta as f64) * frames_per_point, marks.frames);
                }
            }
        }
    }

    let ruler = Rect::from_min_size(bars.min, Vec2::new(bars.width(), RULER_HEIGHT));
    ruler_strip(ui, *view, ruler, marks, &mut events);

    let mut layout = TimelineLayout { bars, ruler_center_y: ruler.center().y, lane_centers_y: Vec::new() };
    let mut top = ruler.bottom() + 2.0;
    for (index, lane) in lanes.iter().enumerate() {
        let row = Rect::from_min_size(Pos2::new(whole.left(), top), Vec2::new(width, LANE_HEIGHT));
        layout.lane_centers_y.push(row.center().y);
        lane_row(ui, *view, row, index, lane, marks, dragging, &mut events);
        top += LANE_HEIGHT + 4.0;
    }

    // The playhead across the ruler and the lanes.
    let x = view.x_of(marks.playhead_frame as f64 + 0.5, bars);
    if bars.x_range().contains(x) {
        ui.painter()
            .line_segment([Pos2::new(x, bars.top()), Pos2::new(x, bars.bottom())], Stroke::new(2.0, PLAYHEAD_COLOR));
    }
    (events, layout)
}

fn ruler_strip(ui: &mut Ui, view: TimeView, rect: Rect, marks: &Marks, events: &mut Vec<TimelineEvent>) {
    let response = ui.interact(rect, egui::Id::unique("volt_ruler"), Sense::click_and_drag());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 0.0, ui.visuals().faint_bg_color);
    // Ticks every "nice" number of seconds, about 90 points apart.
    let seconds_visible = (view.end - view.start) / marks.fps;
    let per_tick = [0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 15.0, 30.0, 60.0, 120.0, 300.0]
        .into_iter()
        .find(|s| seconds_visible / s <= (rect.width() / 90.0) as f64)
        .unwrap_or(600.0);
    let first = (view.start / marks.fps / per_tick).ceil() as i64;
    let last = (view.end / marks.fps / per_tick).floor() as i64;
    for tick in first..=last {
        let t = tick as f64 * per_tick;
        let x = view.x_of(t * marks.fps, rect);
        painter.line_segment(
            [Pos2::new(x, rect.bottom() - 5.0), Pos2::new(x, rect.bottom())],
            ui.visuals().widgets.noninteractive.fg_stroke,
        );
        painter.text(
            Pos2::new(x + 2.0, rect.top() + 2.0),
            Align2::LEFT_TOP,
            format_timecode(t),
            FontId::monospace(10.0),
            ui.visuals().weak_text_color(),
        );
    }
    if let Some((start, end)) = marks.looping {
        let span =
            Rect::from_x_y_ranges(view.x_of(start as f64, rect)..=view.x_of(end as f64 + 1.0, rect), rect.y_range());
        painter.rect_filled(span, 0.0, Color32::from_white_alpha(30));
    }
    if let Some(pointer) = response.interact_pointer_pos() {
        if response.clicked() || response.dragged() {
            let frame = view.frame_at(pointer.x, rect).floor().clamp(0.0, marks.frames.saturating_sub(1) as f64);
            events.push(TimelineEvent::Scrub(frame as u64));
        }
    }
    response.on_hover_cursor(CursorIcon::PointingHand);
}

#[allow(clippy::too_many_arguments)]
fn lane_row(
    ui: &mut Ui,
    view: TimeView,
    row: Rect,
    index: usize,
    lane: &Lane,
    marks: &Marks,
    dragging: &mut Option<usize>,
    events: &mut Vec<TimelineEvent>,
) {
    let title = Rect::from_min_size(row.min, Vec2::new(TITLE_WIDTH - 6.0, row.height()));
    let bars = Rect::from_min_max(Pos2::new(row.left() + TITLE_WIDTH, row.top()), row.max);
    let painter = ui.painter();
    let strong = match (lane.editable, lane.ground_truth) {
        (true, _) => Color32::from_rgb(120, 220, 120),
        (false, true) => Color32::GOLD,
        (false, false) => ui.visuals().strong_text_color(),
    };
    painter.text(title.left_top(), Align2::LEFT_TOP, &lane.title, FontId::proportional(13.0), strong);
    painter.with_clip_rect(title).text(
        title.left_bottom(),
        Align2::LEFT_BOTTOM,
        &lane.subtitle,
        FontId::proportional(10.0),
        ui.visuals().weak_text_color(),
    );
    let response = ui.interact(bars, egui::Id::unique(("volt_lane", index)), Sense::click_and_drag());
    let bar_painter = ui.painter_at(bars);
    bar_painter.rect_filled(bars, 2.0, ui.visuals().extreme_bg_color);
    let Some(labels) = lane.labels else {
        if let Some(message) = &lane.message {
            bar_painter.text(
                bars.left_center() + Vec2::new(6.0, 0.0),
                Align2::LEFT_CENTER,
                message,
                FontId::proportional(12.0),
                Color32::LIGHT_RED,
            );
        }
        return;
    };
    let pointer = response.hover_pos();
    let mut hovered = None;
    for (s, segment) in labels.segments.iter().enumerate() {
        let bar = Rect::from_x_y_ranges(
            view.x_of(segment.start_frame as f64, bars)..=view.x_of(segment.end_frame as f64 + 1.0, bars),
            bars.y_range(),
        );
        if bar.right() < bars.left() || bar.left() > bars.right() {
            continue;
        }
        let is_hovered = pointer.is_some_and(|p| bar.contains(p));
        let fill = if is_hovered { kind_color(segment.kind).gamma_multiply(1.2) } else { kind_color(segment.kind) };
        bar_painter.rect_filled(bar.shrink2(Vec2::new(0.5, 1.0)), 2.0, fill);
        if marks.selected == Some((index, s)) {
            bar_painter.rect_stroke(bar.shrink(1.0), 2.0, Stroke::new(2.5, Color32::WHITE), StrokeKind::Inside);
        }
        if is_hovered {
            hovered = Some(s);
        }
        let text_room = bar.shrink(4.0).intersect(bars);
        if text_room.width() > 24.0 {
            bar_painter.with_clip_rect(text_room).text(
                text_room.left_center(),
                Align2::LEFT_CENTER,
                &segment.subtask,
                FontId::proportional(12.0),
                Color32::WHITE,
            );
        }
    }

    // Boundaries of the editable lane: grab, drag, release.
    let near_boundary = |x: f32| -> Option<usize> {
        labels
            .segments
            .windows(2)
            .enumerate()
            .map(|(b, pair)| (b, (view.x_of(pair[1].start_frame as f64, bars) - x).abs()))
            .filter(|(_, distance)| *distance <= GRAB_DISTANCE)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(b, _)| b)
    };
    if lane.editable {
        if let Some(p) = pointer {
            if near_boundary(p.x).is_some() || dragging.is_some() {
                ui.ctx().set_cursor_icon(CursorIcon::ResizeHorizontal);
            }
        }
        if response.drag_started() {
            // Where the button went down: the pointer has moved on when a drag is recognised.
            let origin = ui.input(|i| i.pointer.press_origin()).or(response.interact_pointer_pos());
            if let Some(b) = origin.and_then(|p| near_boundary(p.x)) {
                *dragging = Some(b);
                events.push(TimelineEvent::BeginDrag { boundary: b });
            }
        }
        if let (Some(b), Some(p)) = (*dragging, response.interact_pointer_pos()) {
            if response.dragged() {
                let start_frame = view.frame_at(p.x, bars).round().max(0.0) as u64;
                events.push(TimelineEvent::Drag { boundary: b, start_frame });
            }
        }
        if response.drag_stopped() && dragging.take().is_some() {
            events.push(TimelineEvent::EndDrag);
        }
    }
    if response.clicked() {
        if let (Some(segment), Some(p)) = (hovered, response.interact_pointer_pos()) {
            let frame = view.frame_at(p.x, bars).floor().clamp(0.0, marks.frames.saturating_sub(1) as f64) as u64;
            events.push(TimelineEvent::Select { lane: index, segment, frame });
        }
    }
    if let Some(s) = hovered {
        if dragging.is_none() {
            response.on_hover_ui_at_pointer(|ui| segment_details(ui, labels, &labels.segments[s]));
        }
    }
}

/// Kind, time span, subtask and reasoning of a segment.
pub fn segment_details(ui: &mut Ui, labels: &Labels, segment: &Segment) {
    ui.colored_label(kind_color(segment.kind), segment.kind.as_str());
    ui.label(format!(
        "{} – {}  (frames {}–{}, {} frames)",
        format_frame(segment.start_frame, labels.fps),
        format_frame(segment.end_frame, labels.fps),
        segment.start_frame,
        segment.end_frame,
        segment.len_frames()
    ));
    ui.strong(&segment.subtask);
    if !segment.reasoning.is_empty() {
        ui.label(&segment.reasoning);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    #[wasm_bindgen_test(unsupported = test)]
    fn view_maps_frames_and_zooms_within_the_episode() {
        let rect = Rect::from_min_size(Pos2::new(100.0, 0.0), Vec2::new(500.0, 20.0));
        let mut view = TimeView::full(1000);
        assert_eq!(view.x_of(0.0, rect), 100.0);
        assert_eq!(view.x_of(1000.0, rect), 600.0);
        assert_eq!(view.frame_at(350.0, rect), 500.0);
        view.zoom(4.0, 500.0, 1000);
        assert_eq!((view.start, view.end), (375.0, 625.0));
        view.pan(-1000.0, 1000);
        assert_eq!((view.start, view.end), (0.0, 250.0));
        view.zoom(0.01, 0.0, 1000);
        assert_eq!((view.start, view.end), (0.0, 1000.0), "zooming out stops at the whole episode");
        view.zoom(1e6, 10.0, 1000);
        assert!((view.end - view.start - 10.0).abs() < 1e-9, "zooming in stops at ten frames");
    }
}
