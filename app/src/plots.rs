//! Joint, gripper and tracking-error plots (egui_plot) of an episode, on the timeline's time
//! axis, with one labelling's segments shaded behind the curves and the playhead drawn.

use egui::{Color32, Ui};
use egui_plot::{Legend, Line, Plot, PlotPoints, Span, VLine};
use volt_core::episode::Series;
use volt_core::labels::schema::Labels;

use crate::api::EpisodeData;
use crate::timeline::{kind_color, TimeView};

/// The joint columns: every column but the gripper's.
pub fn joint_columns(series: &Series) -> Vec<usize> {
    let gripper = series.gripper_column();
    (0..series.width()).filter(|c| Some(*c) != gripper).collect()
}

/// Per frame, the largest gap (rad) between a joint's commanded target and its reached
/// position; `None` without commands or when their columns differ.
pub fn tracking_error_rad(data: &EpisodeData) -> Option<Vec<f64>> {
    let commanded = data.commanded.as_ref()?;
    let columns: Vec<(usize, usize)> = joint_columns(&data.state)
        .into_iter()
        .filter_map(|c| commanded.names.iter().position(|n| *n == data.state.names[c]).map(|k| (c, k)))
        .collect();
    if columns.is_empty() || commanded.rows() != data.state.rows() {
        return None;
    }
    Some(
        (0..data.state.rows())
            .map(|f| {
                let (state, target) = (data.state.row(f), commanded.row(f));
                columns.iter().map(|&(c, k)| (target[k] - state[c]).abs()).fold(0.0, f64::max)
            })
            .collect(),
    )
}

/// The plots drawn, in order.
pub fn plots(
    ui: &mut Ui,
    data: &EpisodeData,
    shaded: Option<&Labels>,
    view: TimeView,
    playhead_frame: u64,
    height: f32,
) {
    let fps = data.fps;
    let link = egui::Id::unique("volt_plots_x");
    let time = |f: usize| f as f64 / fps;
    let gripper = data.state.gripper_column();
    let tracking = tracking_error_rad(data);
    let count = 2 + tracking.is_some() as usize;
    let each = ((height - 8.0 * count as f32) / count as f32).max(60.0);
    let plot = |name: &str| {
        Plot::new(name.to_string())
            .height(each)
            .link_axis(link, [true, false])
            .link_cursor(link, [true, false])
            .allow_zoom(false)
            .allow_drag(false)
            .allow_scroll(false)
            .allow_boxed_zoom(false)
            .allow_double_click_reset(false)
            .default_x_bounds(view.start / fps, view.end / fps)
            .legend(Legend::default())
            .y_axis_min_width(36.0)
    };
    let decorate = |p: &mut egui_plot::PlotUi| {
        p.set_plot_bounds_x(view.start / fps..=view.end / fps);
        if let Some(labels) = shaded {
            for segment in &labels.segments {
                let range = segment.start_frame as f64 / fps..=(segment.end_frame + 1) as f64 / fps;
                p.add(Span::new("", range).fill(kind_color(segment.kind).gamma_multiply(0.18)).border_width(0.0));
            }
        }
        p.vline(VLine::new("", (playhead_frame as f64 + 0.5) / fps).color(crate::timeline::PLAYHEAD_COLOR).width(1.5));
    };
    ui.label("joints (rad)");
    plot("joints").show(ui, |p| {
        decorate(p);
        for c in joint_columns(&data.state) {
            let points: PlotPoints = (0..data.state.rows()).map(|f| [time(f), data.state.row(f)[c]]).collect();
            p.line(Line::new(data.state.names[c].clone(), points));
        }
    });
    ui.label("gripper");
    plot("gripper").show(ui, |p| {
        decorate(p);
        if let Some(g) = gripper {
            let points: PlotPoints = (0..data.state.rows()).map(|f| [time(f), data.state.row(f)[g]]).collect();
            p.line(Line::new(data.state.names[g].clone(), points).color(Color32::from_rgb(120, 200, 120)));
        }
    });
    if let Some(error) = tracking {
        ui.label("tracking error: largest |commanded − reached| over the joints (rad)");
        plot("tracking").show(ui, |p| {
            decorate(p);
            let points: PlotPoints = error.iter().enumerate().map(|(f, e)| [time(f), *e]).collect();
            p.line(Line::new("tracking error", points).color(Color32::from_rgb(230, 90, 90)));
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn series(names: &[&str], rows: &[Vec<f64>]) -> Series {
        Series::from_rows(names.iter().map(|n| n.to_string()).collect(), rows).unwrap()
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn tracking_error_is_the_largest_joint_gap() {
        let state = series(&["j1", "j2", "gripper"], &[vec![0.0, 0.0, 0.04], vec![1.0, 1.0, 0.0]]);
        let commanded = series(&["j2", "j1", "gripper"], &[vec![0.5, 0.1, 0.0], vec![1.0, 0.8, 0.04]]);
        let data = EpisodeData {
            id: "e".into(),
            task: String::new(),
            fps: 20.0,
            timestamps_s: vec![0.0, 0.05],
            state,
            commanded: Some(commanded),
            tcp_pose: None,
            cameras: Vec::new(),
            layout: None,
        };
        assert_eq!(joint_columns(&data.state), vec![0, 1]);
        let error = tracking_error_rad(&data).unwrap();
        assert!((error[0] - 0.5).abs() < 1e-12 && (error[1] - 0.2).abs() < 1e-12, "{error:?}");
        assert!(tracking_error_rad(&EpisodeData { commanded: None, ..data }).is_none());
    }
}
