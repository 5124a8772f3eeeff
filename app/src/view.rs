//! The drawing of the editor's window: header, episode browser, cameras, transport, lanes,
//! the selected segment, agreement, the preview's settings and the physics panel. Each
//! function reads the state, draws it and turns clicks into the same actions as the keys.

use egui::{Color32, RichText, Ui};
use volt_core::labels::agreement::compare;
use volt_core::labels::schema::{Labels, SegmentKind};
use volt_core::labels::timecode::{format_frame, format_timecode};

use crate::api::{DataSource, EpisodeSummary};
use crate::keys::Action;
use crate::playback::SPEEDS;
use crate::timeline::{self, kind_color, Lane, Marks};
use crate::{edit, plots, VoltApp, PREFETCH_FRAMES, RETRY_S};

impl<S: DataSource> VoltApp<S> {
    pub(crate) fn header(&mut self, ui: &mut Ui) {
        ui.horizontal(|ui| {
            ui.heading("VOLT label editor");
            ui.separator();
            let dirty = self.is_dirty();
            let can_save = self.human().is_some() && self.saving.is_none();
            let label = if dirty { "Save*" } else { "Save" };
            if ui.add_enabled(can_save, egui::Button::new(label)).on_hover_text("Ctrl+S").clicked() {
                self.save();
            }
            let (can_undo, can_redo) = self
                .open
                .as_ref()
                .and_then(|o| o.editor.as_ref())
                .map_or((false, false), |e| (e.can_undo(), e.can_redo()));
            if ui.add_enabled(can_undo, egui::Button::new("Undo")).on_hover_text("Ctrl+Z").clicked() {
                self.act(Action::Undo);
            }
            if ui.add_enabled(can_redo, egui::Button::new("Redo")).on_hover_text("Ctrl+Shift+Z").clicked() {
                self.act(Action::Redo);
            }
            if self.source.offers_download()
                && ui
                    .add_enabled(self.human().is_some(), egui::Button::new("Download JSON"))
                    .on_hover_text("download the human lane")
                    .clicked()
            {
                self.download();
            }
            if ui.button("Help (?)").clicked() {
                self.show_help = !self.show_help;
            }
            ui.separator();
            for kind in SegmentKind::ALL {
                let (swatch, _) = ui.allocate_exact_size(egui::vec2(12.0, 12.0), egui::Sense::hover());
                ui.painter().rect_filled(swatch, 2.0, kind_color(kind));
                ui.label(kind.as_str());
            }
        });
        if let Some(message) = &self.banner {
            let text = format!("Cannot reach the data source: {message}. Retrying every {RETRY_S:.0} s…");
            ui.colored_label(Color32::from_rgb(255, 120, 100), RichText::new(text).strong());
        }
        if let Some(status) = &self.status {
            let colour = if status.error { Color32::from_rgb(255, 150, 120) } else { ui.visuals().text_color() };
            ui.colored_label(colour, &status.text);
        }
        if self.conflict {
            ui.horizontal(|ui| {
                ui.label("Another copy saved this episode first.");
                if ui.button("Reload it (drops my edits)").clicked() {
                    self.reload_labels();
                }
            });
        }
    }

    pub(crate) fn browser(&mut self, ui: &mut Ui) {
        ui.heading("Episodes");
        ui.add(egui::TextEdit::singleline(&mut self.search).hint_text("search id or task"));
        if let Some(error) = &self.list_error {
            ui.colored_label(Color32::LIGHT_RED, error);
        }
        let Some(episodes) = &self.episodes else {
            ui.label("loading…");
            return;
        };
        let needle = self.search.to_lowercase();
        let shown: Vec<&EpisodeSummary> = episodes
            .iter()
            .filter(|e| {
                needle.is_empty() || e.id.to_lowercase().contains(&needle) || e.task.to_lowercase().contains(&needle)
            })
            .collect();
        ui.label(RichText::new(format!("{} of {}", shown.len(), episodes.len())).weak());
        let open_id = self.open.as_ref().map(|o| o.summary.id.clone());
        let mut clicked = None;
        egui::ScrollArea::vertical().show(ui, |ui| {
            for e in shown {
                let text = format!("{}\n{} · {} labellings", e.id, format_timecode(e.duration_s), e.labellers.len());
                let response = ui.selectable_label(open_id.as_deref() == Some(&e.id), text);
                if response.clicked() {
                    clicked = Some(e.id.clone());
                }
                if !e.task.is_empty() {
                    response.on_hover_text(&e.task);
                }
            }
        });
        if let Some(id) = clicked {
            if self.is_dirty() {
                self.set_status("this episode has unsaved edits: save them first (or undo them)".into(), true);
            } else {
                self.open(&id);
            }
        }
    }

    pub(crate) fn episode_view(&mut self, ui: &mut Ui) {
        let Some(open) = &self.open else {
            ui.label(if self.episodes.as_ref().is_some_and(Vec::is_empty) {
                "The dataset has no episodes."
            } else {
                ""
            });
            return;
        };
        let summary = open.summary.clone();
        ui.horizontal(|ui| {
            ui.heading(&summary.id);
            ui.label(format!(
                "{} frames · {} at {} fps",
                summary.frames,
                format_timecode(summary.duration_s),
                summary.fps
            ));
            if !summary.task.is_empty() {
                ui.label(RichText::new(&summary.task).italics());
            }
        });
        self.cameras(ui, &summary);
        self.transport(ui, &summary);
        self.lanes(ui, &summary);
        ui.separator();
        ui.columns(2, |columns| {
            self.selection_panel(&mut columns[0]);
            self.agreement_panel(&mut columns[1]);
        });
        ui.separator();
        self.preview_panel(ui);
        ui.separator();
        self.physics_panel(ui);
        ui.separator();
        let open = self.open.as_ref().expect("checked above");
        match (&open.data, &open.data_message) {
            (Some(data), _) => {
                let shaded = self.preview_labels();
                plots::plots(ui, data, shaded, self.view, self.playhead_frame(), 420.0);
            }
            (None, Some(message)) => {
                ui.label(RichText::new(format!("no plots: {message}")).weak());
            }
            (None, None) => {
                ui.label("loading the episode's arrays…");
            }
        }
    }

    fn cameras(&mut self, ui: &mut Ui, summary: &EpisodeSummary) {
        if summary.cameras.is_empty() {
            ui.label(RichText::new("no video: this episode has no cameras (plots and labels only)").weak());
            return;
        }
        let frame = self.playhead_frame() as usize;
        let ahead: Vec<usize> = if self.playback.playing {
            let n = (PREFETCH_FRAMES as f64 * self.playback.speed.max(1.0)) as u64;
            (1..=n).map(|k| self.playback.timeline.source_frame(self.playback.index() + k) as usize).collect()
        } else {
            Vec::new()
        };
        let height = 200.0_f32;
        ui.horizontal(|ui| {
            for camera in &summary.cameras {
                let key = (summary.id.clone(), camera.name.clone(), frame);
                self.frames.want(&mut self.source, &key);
                for f in &ahead {
                    self.frames.want(&mut self.source, &(summary.id.clone(), camera.name.clone(), *f));
                }
                ui.vertical(|ui| {
                    match self.frames.show(&key) {
                        Some(texture) => {
                            let [w, h] = texture.size();
                            let size = egui::vec2(height * w as f32 / h.max(1) as f32, height);
                            ui.add(egui::Image::new((texture.id(), size)));
                        }
                        None => {
                            let (rect, _) =
                                ui.allocate_exact_size(egui::vec2(height * 4.0 / 3.0, height), egui::Sense::hover());
                            ui.painter().rect_filled(rect, 2.0, ui.visuals().extreme_bg_color);
                            let text = self.frames.failure(&key).unwrap_or("loading…");
                            ui.painter().text(
                                rect.center(),
                                egui::Align2::CENTER_CENTER,
                                text,
                                egui::FontId::proportional(12.0),
                                ui.visuals().weak_text_color(),
                            );
                        }
                    }
                    ui.label(RichText::new(format!("{} ({:?})", camera.name, camera.role).to_lowercase()).small());
                });
            }
        });
    }

    fn transport(&mut self, ui: &mut Ui, summary: &EpisodeSummary) {
        ui.horizontal(|ui| {
            if ui.button("|<").on_hover_text("first frame (Home)").clicked() {
                self.act(Action::Home);
            }
            if ui.button("<").on_hover_text("previous frame (Left arrow)").clicked() {
                self.act(Action::Step(-1));
            }
            let play = if self.playback.playing { "Pause" } else { "Play" };
            if ui.button(play).on_hover_text("Space").clicked() {
                self.act(Action::TogglePlay);
            }
            if ui.button(">").on_hover_text("next frame (Right arrow)").clicked() {
                self.act(Action::Step(1));
            }
            if ui.button(">|").on_hover_text("last frame (End)").clicked() {
                self.act(Action::End);
            }
            egui::ComboBox::from_label("speed").selected_text(format!("{}×", self.playback.speed)).width(60.0).show_ui(
                ui,
                |ui| {
                    for speed in SPEEDS {
                        ui.selectable_value(&mut self.playback.speed, speed, format!("{speed}×"));
                    }
                },
            );
            let mut preview = self.preview;
            if ui
                .checkbox(&mut preview, "accelerated preview")
                .on_hover_text("P: play the kept steps of the resampled dataset")
                .changed()
            {
                self.set_preview(preview);
            }
            let looping = self.playback.looping.is_some();
            if ui.selectable_label(looping, "loop").on_hover_text("L: loop the selected segment").clicked() {
                self.act(Action::ToggleLoop);
            }
            let frame = self.playhead_frame();
            let mut text = format!(
                "frame {frame} / {}  ·  {}",
                summary.frames.saturating_sub(1),
                format_frame(frame, summary.fps)
            );
            if self.preview {
                text.push_str(&format!(
                    "  ·  preview step {} / {} ({})",
                    self.playback.index(),
                    self.playback.timeline.len().saturating_sub(1),
                    format_timecode(self.playback.index() as f64 / summary.fps)
                ));
            }
            ui.monospace(text);
        });
    }

    fn lanes(&mut self, ui: &mut Ui, summary: &EpisodeSummary) {
        let Some(open) = &self.open else { return };
        let mut lanes: Vec<Lane> = open
            .lanes
            .iter()
            .map(|read| Lane {
                title: read.labeller.clone(),
                subtitle: match (&read.labels, read.warnings.len(), read.is_ground_truth()) {
                    (Some(_), 0, true) => "ground truth".to_string(),
                    (Some(l), 0, false) => {
                        l.provenance.model.clone().unwrap_or_else(|| l.provenance.labeller_version.clone())
                    }
                    (Some(_), n, _) => format!("shown repaired ({n} repairs)"),
                    (None, _, _) => String::new(),
                },
                labels: read.labels.as_ref(),
                message: read.error.clone(),
                editable: false,
                ground_truth: read.is_ground_truth(),
            })
            .collect();
        let human_subtitle = match (&open.editor, &open.human_error) {
            (Some(e), _) if e.is_dirty() => "edited, not saved".to_string(),
            (Some(e), _) if e.based_on.is_some() => "saved".to_string(),
            (Some(_), _) => "new".to_string(),
            (None, _) => String::new(),
        };
        lanes.push(Lane {
            title: "human".into(),
            subtitle: human_subtitle,
            labels: open.editor.as_ref().map(|e| &e.labels),
            message: Some("loading…".into()),
            editable: true,
            ground_truth: false,
        });
        let marks = Marks {
            frames: summary.frames as u64,
            fps: summary.fps,
            playhead_frame: self.playhead_frame(),
            selected: self.selected,
            looping: self.playback.looping,
        };
        let mut dragging = self.dragging;
        let (events, layout) = timeline::timeline(ui, &mut self.view, &lanes, &marks, &mut dragging);
        self.layout = Some(layout);
        if let Some(error) = &open.human_error {
            ui.colored_label(Color32::LIGHT_RED, format!("the stored human labelling cannot be used: {error}"));
        }
        self.dragging = dragging;
        for event in events {
            self.timeline_event(event);
        }
    }

    fn selection_panel(&mut self, ui: &mut Ui) {
        let human = self.human_lane_index();
        let Some((lane, index)) = self.selected else {
            ui.label(
                RichText::new("Click a segment to see its reasoning; S splits the human lane at the playhead.").weak(),
            );
            return;
        };
        let Some(labels) = self.lane_labels(lane) else { return };
        let Some(segment) = labels.segments.get(index).cloned() else { return };
        let labeller = if lane == human { "human".to_string() } else { labels.provenance.labeller.clone() };
        ui.label(RichText::new(format!("{labeller} · segment {}", index + 1)).strong());
        timeline::segment_details(ui, labels, &segment);
        if lane == human {
            let mut subtask = segment.subtask.clone();
            ui.horizontal(|ui| {
                ui.label("subtask:");
                if ui.text_edit_singleline(&mut subtask).lost_focus() && subtask != segment.subtask {
                    self.edit("subtask", |l| {
                        l.segments[index].subtask = subtask.clone();
                        Ok(())
                    });
                }
            });
            ui.horizontal(|ui| {
                for (number, kind) in SegmentKind::ALL.iter().enumerate() {
                    let button =
                        egui::Button::new(format!("{} {}", number + 1, kind.as_str())).selected(segment.kind == *kind);
                    if ui.add(button).clicked() {
                        self.act(Action::SetKind(*kind));
                    }
                }
                if ui.button("split at playhead (S)").clicked() {
                    self.act(Action::Split);
                }
                if ui.button("merge with next (M)").clicked() {
                    self.act(Action::MergeWithNext);
                }
                if ui.button("delete (Del)").clicked() {
                    self.act(Action::DeleteSegment);
                }
            });
        } else {
            ui.horizontal(|ui| {
                if ui.button("accept this segment (A)").clicked() {
                    self.act(Action::AcceptSelected);
                }
                if ui.button(format!("accept all of {labeller}")).clicked() {
                    if let Some(proposal) = self.lane_labels(lane).cloned() {
                        self.edit("accept all", |l| edit::accept_all(l, &proposal));
                    }
                }
            });
        }
    }

    fn agreement_panel(&self, ui: &mut Ui) {
        let Some(open) = &self.open else { return };
        let Some(human) = open.editor.as_ref().map(|e| &e.labels) else { return };
        let truth = open.lanes.iter().find(|l| l.is_ground_truth()).and_then(|l| l.labels.as_ref());
        ui.label(RichText::new("Agreement (frame accuracy · IoU speed-up · IoU maintain)").strong());
        egui::Grid::new("agreement").striped(true).show(ui, |ui| {
            ui.label("");
            ui.label("vs human");
            if truth.is_some() {
                ui.label("vs ground truth");
            }
            ui.end_row();
            let row = |ui: &mut Ui, a: &Labels, b: &Labels| match compare(a, b) {
                Ok(agreement) => {
                    let iou = |k: SegmentKind| {
                        agreement.iou.get(&k).copied().flatten().map_or("–".into(), |v| format!("{v:.2}"))
                    };
                    ui.monospace(format!(
                        "{:5.1}% · {} · {}",
                        agreement.frame_accuracy * 100.0,
                        iou(SegmentKind::SpeedUp),
                        iou(SegmentKind::MaintainSpeed)
                    ));
                }
                Err(e) => {
                    ui.label(e.to_string());
                }
            };
            for lane in &open.lanes {
                let Some(labels) = &lane.labels else { continue };
                ui.label(&lane.labeller);
                row(ui, labels, human);
                if let Some(truth) = truth.filter(|_| !lane.is_ground_truth()) {
                    row(ui, labels, truth);
                }
                ui.end_row();
            }
            if let Some(truth) = truth {
                ui.label("human");
                ui.label("");
                row(ui, human, truth);
                ui.end_row();
            }
        });
    }

    fn preview_panel(&mut self, ui: &mut Ui) {
        let mut changed = false;
        ui.horizontal(|ui| {
            ui.label(RichText::new("Resampling").strong());
            changed |= ui
                .add(egui::Slider::new(&mut self.rates.speed_up, 1.0..=8.0).step_by(0.5).text("speed-up ×"))
                .changed();
            changed |= ui
                .add(egui::Slider::new(&mut self.rates.maintain_speed, 1.0..=4.0).step_by(0.5).text("maintain-speed ×"))
                .changed();
            changed |= ui.add(egui::Slider::new(&mut self.ramp_steps, 0..=4).text("ramp steps")).changed();
            let names: Vec<String> =
                self.lane_names().into_iter().map(str::to_string).chain(["human".to_string()]).collect();
            let current =
                if self.preview_lane == usize::MAX { names.len() - 1 } else { self.preview_lane.min(names.len() - 1) };
            egui::ComboBox::from_label("preview by").selected_text(names[current].clone()).show_ui(ui, |ui| {
                for (index, name) in names.iter().enumerate() {
                    if ui.selectable_label(index == current, name).clicked() {
                        self.preview_lane = if index + 1 == names.len() { usize::MAX } else { index };
                        changed = true;
                    }
                }
            });
        });
        if changed && self.preview {
            self.set_preview(true);
        }
        match self.plan_summary() {
            Some(s) => {
                ui.label(format!(
                    "{} resampled to {} (×{:.2}; {} versions) · lower bound {} (×{})",
                    format_timecode(s.source_duration_s),
                    format_timecode(s.duration_s),
                    s.speedup,
                    s.versions,
                    format_timecode(s.lower_bound_duration_s),
                    s.max_speedup.map_or("∞".to_string(), |m| format!("{m:.2}")),
                ));
            }
            None => {
                ui.colored_label(Color32::LIGHT_RED, "no plan: the lane has no labels");
            }
        }
    }

    fn physics_panel(&mut self, ui: &mut Ui) {
        let has_scene = self.open.as_ref().and_then(|o| o.data.as_ref()).is_some_and(|d| d.layout.is_some());
        ui.horizontal(|ui| {
            ui.label(RichText::new("Physics").strong());
            let can = has_scene && self.preview_labels().is_some() && !self.physics.is_running();
            if ui
                .add_enabled(can, egui::Button::new("Replay the preview in physics"))
                .on_hover_text("open-loop replay of the resampled trajectory in the rapier simulation; with the preview on, the playhead scrubs it")
                .clicked()
            {
                self.start_physics();
            }
            if !has_scene {
                ui.label(RichText::new("(needs a dataset recorded by `volt sim demos`: its scene is in sim.json)").weak());
            }
        });
        self.physics.show(ui);
    }
}
