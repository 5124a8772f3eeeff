//! The physics view: the preview's resampled trajectory replayed open-loop in the core's
//! rapier simulation (the same replay as `volt sim replay`), a few 20 Hz periods per UI frame,
//! each period's scene kept so that the playhead can scrub it, drawn by the wgpu scene
//! renderer into a texture from the front camera, with the replay's metrics once it is done.

use eframe::egui_wgpu::{self, wgpu};
use egui::{Color32, RichText, Ui};
use volt_core::episode::Episode;
use volt_core::sim::replay::{ReplayReport, Replayer};
use volt_core::sim::scene::SimConfig;
use volt_core::sim::tasks::Layout;
use volt_core::sim::view::{default_cameras, scene_primitives, view_projection, Primitive};

use volt_render::scene::{matrix_f32, SceneRenderer, DEPTH_FORMAT};

/// Wall time the replay may take per UI frame (at least one 20 Hz period, 50 physics steps,
/// runs each frame).
pub const BUDGET_PER_FRAME_S: f64 = 0.012;
/// The view's size in pixels.
const WIDTH_PX: u32 = 480;
const HEIGHT_PX: u32 = 360;
/// egui shows native textures of this format as sRGB-encoded bytes; the renderer encodes
/// them itself (WebGL cannot view one texture in two formats).
const TEXTURE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// The background, sRGB-encoded (the offscreen cameras' linear 0.55, 0.6, 0.68).
const BACKGROUND: wgpu::Color = wgpu::Color { r: 196.0 / 255.0, g: 203.0 / 255.0, b: 215.0 / 255.0, a: 1.0 };

/// The GPU side: a target texture registered with egui.
struct Target {
    renderer: SceneRenderer,
    color: wgpu::Texture,
    depth: wgpu::Texture,
    texture_id: egui::TextureId,
    /// The frame drawn into it.
    drawn: Option<usize>,
}

/// A replay in the physics view.
#[derive(Default)]
pub struct PhysicsView {
    replayer: Option<Replayer>,
    layout: Option<Layout>,
    /// What the replay follows (e.g. "human ×4/×2").
    pub plan: String,
    /// The scene after each replayed period.
    frames: Vec<Vec<Primitive>>,
    pub report: Option<ReplayReport>,
    pub error: Option<String>,
    target: Option<Target>,
}

impl PhysicsView {
    /// Starts replaying `episode` (already resampled) in the scene `layout` describes.
    pub fn start(&mut self, layout: &Layout, episode: &Episode, plan: String) {
        let drawn_target = self.target.take();
        *self = PhysicsView { plan, target: drawn_target, ..Default::default() };
        if let Some(target) = self.target.as_mut() {
            target.drawn = None;
        }
        match Replayer::new(layout, episode, &SimConfig::default()) {
            Ok(replayer) => {
                self.frames.push(scene_primitives(replayer.scene(), layout));
                self.replayer = Some(replayer);
                self.layout = Some(layout.clone());
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// Forgets the replay (another episode was opened).
    pub fn clear(&mut self) {
        let target = self.target.take();
        *self = PhysicsView { target, ..Default::default() };
    }

    pub fn is_running(&self) -> bool {
        self.replayer.is_some()
    }

    /// Simulates the next periods for up to [`BUDGET_PER_FRAME_S`]; the report arrives when
    /// the replay is done.
    pub fn advance(&mut self) {
        let (Some(replayer), Some(layout)) = (self.replayer.as_mut(), self.layout.as_ref()) else { return };
        let started = web_time::Instant::now();
        while started.elapsed().as_secs_f64() < BUDGET_PER_FRAME_S {
            if !replayer.step() {
                let done = self.replayer.take().expect("running");
                self.report = Some(done.finish());
                return;
            }
            self.frames.push(scene_primitives(replayer.scene(), layout));
        }
    }

    /// Draws frame `index` (the last one if out of range) into the view's texture.
    pub fn render(&mut self, state: &egui_wgpu::RenderState, index: usize) {
        if self.frames.is_empty() {
            return;
        }
        let index = index.min(self.frames.len() - 1);
        let target = self.target.get_or_insert_with(|| new_target(state));
        if target.drawn == Some(index) {
            return;
        }
        let camera = &default_cameras(WIDTH_PX, HEIGHT_PX)[0];
        let view_proj = view_projection(camera, &nalgebra::Isometry3::identity());
        let color_view = target.color.create_view(&Default::default());
        let depth_view = target.depth.create_view(&Default::default());
        let mut encoder = state.device.create_command_encoder(&Default::default());
        target.renderer.encode(
            &state.device,
            &state.queue,
            &mut encoder,
            &color_view,
            &depth_view,
            BACKGROUND,
            &self.frames[index],
            matrix_f32(&view_proj),
        );
        state.queue.submit([encoder.finish()]);
        target.drawn = Some(index);
    }

    /// The view, its progress and, when done, the replay's metrics.
    pub fn show(&self, ui: &mut Ui) {
        if let Some(error) = &self.error {
            ui.colored_label(Color32::LIGHT_RED, format!("cannot replay: {error}"));
            return;
        }
        if self.frames.is_empty() {
            return;
        }
        ui.horizontal_top(|ui| {
            match &self.target {
                Some(target) => {
                    ui.add(egui::Image::new((target.texture_id, egui::vec2(WIDTH_PX as f32, HEIGHT_PX as f32))));
                }
                None => {
                    ui.label(RichText::new("(no GPU renderer here: the metrics only)").weak());
                }
            }
            ui.vertical(|ui| {
                ui.strong(format!("physics replay of {}", self.plan));
                match (&self.report, &self.replayer) {
                    (_, Some(replayer)) => {
                        let (done, all) = replayer.progress();
                        ui.label(format!("replaying: {done} of {all} steps"));
                    }
                    (Some(r), None) => report_grid(ui, r),
                    (None, None) => {}
                }
            });
        });
    }
}

fn report_grid(ui: &mut Ui, r: &ReplayReport) {
    let verdict = if r.success {
        RichText::new("success").color(Color32::from_rgb(90, 200, 90))
    } else {
        RichText::new("failure").color(Color32::from_rgb(240, 90, 80))
    };
    ui.label(verdict.strong());
    ui.label(&r.detail);
    egui::Grid::new("replay_metrics").show(ui, |ui| {
        let mut row = |name: &str, value: String| {
            ui.label(name);
            ui.monospace(value);
            ui.end_row();
        };
        row("duration", format!("{:.2} s ({} steps)", r.duration_s, r.steps));
        row("done at", r.completion_time_s.map_or("–".into(), |t| format!("{t:.2} s")));
        row("tracking error", format!("mean {:.1} mm, max {:.1} mm", r.tcp_error_mean_mm, r.tcp_error_max_mm));
        let sum = |hits: &[u64]| hits.iter().sum::<u64>();
        let h = &r.limit_hits;
        row(
            "limit hits (1 kHz ticks)",
            format!(
                "{} (velocity {}, acceleration {}, jerk {}, position {})",
                r.limit_hits_total,
                sum(&h.velocity),
                sum(&h.acceleration),
                sum(&h.jerk),
                sum(&h.position)
            ),
        );
        row("objects disturbed", format!("{:.1} mm", r.disturbance_mm));
    });
}

fn new_target(state: &egui_wgpu::RenderState) -> Target {
    let size = wgpu::Extent3d { width: WIDTH_PX, height: HEIGHT_PX, depth_or_array_layers: 1 };
    let color = state.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("volt physics view"),
        size,
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: TEXTURE_FORMAT,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
        view_formats: &[],
    });
    let depth = state.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("volt physics view depth"),
        size,
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: DEPTH_FORMAT,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        view_formats: &[],
    });
    let renderer = SceneRenderer::new(&state.device, TEXTURE_FORMAT);
    let view = color.create_view(&Default::default());
    let texture_id = state.renderer.write().register_native_texture(&state.device, &view, wgpu::FilterMode::Linear);
    Target { renderer, color, depth, texture_id, drawn: None }
}
