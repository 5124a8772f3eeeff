//! volt-app: the VOLT label editor's UI, one egui app for the browser and the desktop.
//!
//! The app knows nothing of files or HTTP: it is handed labellings and draws them. The
//! browser entry (`volt-web`) and the desktop window (`volt app`) both run [`VoltApp`].
//! For now it shows the segment timeline of each labelling of an episode, one lane each, and
//! what a resampling plan with the chosen rates would make of the episode.

pub mod scene_renderer;
pub mod timeline;

use egui::{Color32, RichText, Ui};
use volt_core::resample::{plan, summarize, PlanSummary, Rates};
use volt_core::schema::{Labels, SegmentKind};
use volt_core::timecode::format_timecode;

/// The example labelling bundled with the app (`assets/labels/example/`).
pub const BUNDLED_EXAMPLE_JSON: &str = include_str!("../../assets/labels/example/pick_place_demo.labels.json");

/// The bundled example, parsed.
pub fn bundled_example() -> Labels {
    Labels::from_json(BUNDLED_EXAMPLE_JSON).expect("the bundled example is checked by the tests").labels
}

/// The application state: labellings, the selected episode and the plan settings.
pub struct VoltApp {
    labellings: Vec<Labels>,
    episode: usize,
    rates: Rates,
    ramp_steps: usize,
}

impl VoltApp {
    /// An app over `labellings` (any number of episodes, any number of labellings each).
    pub fn new(labellings: Vec<Labels>) -> Self {
        VoltApp { labellings, episode: 0, rates: Rates::PAPER, ramp_steps: 0 }
    }

    /// The ids of the episodes, in first-seen order.
    pub fn episode_ids(&self) -> Vec<&str> {
        let mut ids: Vec<&str> = Vec::new();
        for labels in &self.labellings {
            if !ids.contains(&labels.episode_id.as_str()) {
                ids.push(&labels.episode_id);
            }
        }
        ids
    }

    /// The labellings of the selected episode.
    pub fn lanes(&self) -> Vec<&Labels> {
        let ids = self.episode_ids();
        let Some(id) = ids.get(self.episode) else { return Vec::new() };
        self.labellings.iter().filter(|l| l.episode_id == *id).collect()
    }

    /// The plan of the selected episode's first labelling with the current settings.
    pub fn plan_summary(&self) -> Option<PlanSummary> {
        let labels = *self.lanes().first()?;
        let map = plan(labels, self.rates, self.ramp_steps).ok()?;
        Some(summarize(labels, self.rates, self.ramp_steps, &map))
    }

    /// Draws the whole app into `ui`.
    pub fn show(&mut self, ui: &mut Ui) {
        egui::Panel::top("volt_header").show(ui, |ui| self.header(ui));
        egui::Panel::bottom("volt_plan").show(ui, |ui| self.plan_panel(ui));
        egui::CentralPanel::default().show(ui, |ui| self.lanes_view(ui));
    }

    fn header(&mut self, ui: &mut Ui) {
        ui.horizontal(|ui| {
            ui.heading("VOLT label editor");
            let ids: Vec<String> = self.episode_ids().into_iter().map(str::to_string).collect();
            if ids.is_empty() {
                return;
            }
            egui::ComboBox::from_id_salt("episode").selected_text(&ids[self.episode.min(ids.len() - 1)]).show_ui(
                ui,
                |ui| {
                    for (index, id) in ids.iter().enumerate() {
                        ui.selectable_value(&mut self.episode, index, id);
                    }
                },
            );
            if let Some(labels) = self.lanes().first() {
                ui.label(format!(
                    "{} frames · {} at {} fps",
                    labels.frame_count,
                    format_timecode(labels.duration_s()),
                    labels.fps
                ));
            }
        });
        ui.horizontal(|ui| {
            for kind in SegmentKind::ALL {
                let (swatch, _) = ui.allocate_exact_size(egui::vec2(12.0, 12.0), egui::Sense::hover());
                ui.painter().rect_filled(swatch, 2.0, timeline::kind_color(kind));
                ui.label(kind.as_str());
            }
        });
    }

    fn lanes_view(&mut self, ui: &mut Ui) {
        let lanes = self.lanes();
        if lanes.is_empty() {
            ui.label("No labels loaded.");
            return;
        }
        for labels in lanes {
            let p = &labels.provenance;
            let title = match &p.model {
                Some(model) => format!("{} ({model})", p.labeller),
                None => p.labeller.clone(),
            };
            ui.label(RichText::new(title).strong());
            timeline::lane(ui, labels, 28.0);
            ui.add_space(6.0);
        }
    }

    fn plan_panel(&mut self, ui: &mut Ui) {
        ui.horizontal(|ui| {
            ui.label("Rates:");
            ui.add(egui::Slider::new(&mut self.rates.speed_up, 1.0..=8.0).step_by(0.5).text("speed-up ×"));
            ui.add(egui::Slider::new(&mut self.rates.maintain_speed, 1.0..=4.0).step_by(0.5).text("maintain-speed ×"));
            ui.add(egui::Slider::new(&mut self.ramp_steps, 0..=4).text("ramp steps"));
        });
        match self.plan_summary() {
            Some(s) => {
                ui.label(format!(
                    "duration {}, resampled {} (×{:.2}, {} versions) · lower bound {} (×{})",
                    format_timecode(s.source_duration_s),
                    format_timecode(s.duration_s),
                    s.speedup,
                    s.versions,
                    format_timecode(s.lower_bound_duration_s),
                    s.max_speedup.map_or("∞".to_string(), |m| format!("{m:.2}")),
                ));
            }
            None => {
                ui.colored_label(Color32::LIGHT_RED, "no plan: no labels");
            }
        }
    }
}

impl eframe::App for VoltApp {
    fn ui(&mut self, ui: &mut Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_frame(app: &mut VoltApp) -> egui::FullOutput {
        let ctx = egui::Context::default();
        let input = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(egui::Pos2::ZERO, egui::vec2(1200.0, 700.0))),
            ..Default::default()
        };
        // Two passes: the first lays out, the second draws with known sizes.
        ctx.run_ui(input.clone(), |ui| app.show(ui)).drop_without_applying_deltas();
        let mut output = ctx.run_ui(input, |ui| app.show(ui));
        output.textures_delta.clear(); // no renderer here to apply the font atlas to
        output
    }

    fn texts(output: &egui::FullOutput) -> String {
        let mut all = String::new();
        for clipped in &output.shapes {
            if let egui::Shape::Text(text) = &clipped.shape {
                all.push_str(text.galley.text());
                all.push('\n');
            }
        }
        all
    }

    #[test]
    fn bundled_example_is_a_clean_labelling() {
        let read = Labels::from_json(BUNDLED_EXAMPLE_JSON).unwrap();
        assert!(read.warnings.is_empty(), "{:?}", read.warnings);
    }

    #[test]
    fn draws_the_timeline_and_the_plan_of_the_bundled_example() {
        let labels = bundled_example();
        let mut app = VoltApp::new(vec![labels.clone()]);
        let output = run_frame(&mut app);
        let drawn = texts(&output);
        assert!(drawn.contains("pick_place_demo"), "{drawn}");
        assert!(drawn.contains("move from home towards the cup"), "{drawn}");
        let summary = app.plan_summary().unwrap();
        assert!(drawn.contains(&format!("×{:.2}", summary.speedup)), "{drawn}");
        // One filled bar per segment, in the kinds' colours (the legend's swatches are smaller).
        let bars = output
            .shapes
            .iter()
            .filter(|c| match &c.shape {
                egui::Shape::Rect(r) => {
                    r.rect.height() > 20.0 && SegmentKind::ALL.iter().any(|k| r.fill == timeline::kind_color(*k))
                }
                _ => false,
            })
            .count();
        assert_eq!(bars, labels.segments.len());
    }

    #[test]
    fn lanes_group_labellings_by_episode() {
        let a = bundled_example();
        let mut b = a.clone();
        b.provenance.labeller = "sail".into();
        let mut c = a.clone();
        c.episode_id = "other".into();
        let mut app = VoltApp::new(vec![a, c, b]);
        assert_eq!(app.episode_ids(), vec!["pick_place_demo", "other"]);
        assert_eq!(app.lanes().len(), 2);
        app.episode = 1;
        assert_eq!(app.lanes().len(), 1);
        assert!(VoltApp::new(vec![]).plan_summary().is_none());
    }
}
