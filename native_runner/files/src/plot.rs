//! PNG line, bar and scatter charts (plotters over a bitmap, text in egui's bundled Ubuntu font so no system
//! font is needed): the training loss curve and the experiment's figures.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

use crate::FileError;

/// One line of a chart.
pub struct Line<'a> {
    pub label: &'a str,
    pub points: &'a [(f64, f64)],
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // A font that fails to register only loses the chart's text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT);
    });
}

/// Writes a line chart of `lines` to `path` (written to a temporary file, then renamed).
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    log_y: bool,
    lines: &[Line],
) -> Result<(), FileError> {
    register_font();
    let points = || lines.iter().flat_map(|l| l.points.iter()).filter(|(x, y)| x.is_finite() && y.is_finite());
    let (x_min, x_max) = points().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (x, _)| (a.min(*x), b.max(*x)));
    let (y_min, y_max) = points()
        .filter(|(_, y)| !log_y || *y > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (_, y)| (a.min(*y), b.max(*y)));
    if !x_min.is_finite() || !y_min.is_finite() {
        return Err(FileError::new(path, "no finite points to plot"));
    }
    let x_range = x_min..if x_max > x_min { x_max } else { x_min + 1.0 };
    let (width, height) = (900u32, 540u32);
    let mut pixels = vec![0u8; (width * height * 3) as usize];
    let draw = |pixels: &mut [u8]| -> Result<(), String> {
        let root = BitMapBackend::with_buffer(pixels, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut builder = ChartBuilder::on(&root);
        builder.caption(title, ("sans-serif", 22)).margin(16).x_label_area_size(40).y_label_area_size(70);
        macro_rules! finish {
            ($chart:expr) => {{
                let mut chart = $chart.map_err(|e| e.to_string())?;
                chart
                    .configure_mesh()
                    .x_desc(x_label)
                    .y_desc(y_label)
                    .label_style(("sans-serif", 14))
                    .draw()
                    .map_err(|e| e.to_string())?;
                for (i, line) in lines.iter().enumerate() {
                    let color = Palette99::pick(i).to_rgba();
                    let series = line
                        .points
                        .iter()
                        .copied()
                        .filter(|(x, y)| x.is_finite() && y.is_finite() && (!log_y || *y > 0.0));
                    chart
                        .draw_series(LineSeries::new(series, color.stroke_width(2)))
                        .map_err(|e| e.to_string())?
                        .label(line.label)
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
                }
                if lines.len() > 1 {
                    chart
                        .configure_series_labels()
                        .background_style(WHITE.mix(0.8))
                        .border_style(BLACK)
                        .label_font(("sans-serif", 14))
                        .draw()
                        .map_err(|e| e.to_string())?;
                }
            }};
        }
        if log_y {
            let top = if y_max > y_min { y_max } else { y_min * 10.0 };
            finish!(builder.build_cartesian_2d(x_range.clone(), (y_min..top).log_scale()));
        } else {
            let top = if y_max > y_min { y_max } else { y_min + 1.0 };
            finish!(builder.build_cartesian_2d(x_range.clone(), y_min..top));
        }
        root.present().map_err(|e| e.to_string())
    };
    draw(&mut pixels).map_err(|e| FileError::new(path, format!("drawing the chart: {e}")))?;
    write_png(path, width, height, pixels)
}

/// One bar: its label, value, standard error and a note drawn above it.
pub struct Bar {
    pub label: String,
    pub value: f64,
    pub error: f64,
    pub note: String,
}

/// Writes a bar chart with error bars to `path` (atomically).
pub fn bar_chart(path: &Path, title: &str, y_label: &str, bars: &[Bar]) -> Result<(), FileError> {
    register_font();
    let top = bars.iter().map(|b| b.value + b.error).filter(|v| v.is_finite()).fold(1.0, f64::max) * 1.25;
    let (width, height) = (150 * bars.len().max(4) as u32 + 140, 540u32);
    let mut pixels = vec![0u8; (width * height * 3) as usize];
    let draw = |pixels: &mut [u8]| -> Result<(), String> {
        let root = BitMapBackend::with_buffer(pixels, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let n = bars.len() as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(16)
            .x_label_area_size(60)
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5..n - 0.5, 0.0..top)
            .map_err(|e| e.to_string())?;
        let labels: Vec<String> = bars.iter().map(|b| b.label.clone()).collect();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(bars.len().max(1))
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 {
                    labels.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .y_desc(y_label)
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, bar) in bars.iter().enumerate() {
            let x = i as f64;
            let color = Palette99::pick(i).to_rgba();
            if bar.value.is_finite() {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - 0.35, 0.0), (x + 0.35, bar.value)],
                        color.filled(),
                    )))
                    .map_err(|e| e.to_string())?;
                if bar.error.is_finite() && bar.error > 0.0 {
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            vec![(x, bar.value - bar.error), (x, bar.value + bar.error)],
                            BLACK.stroke_width(2),
                        )))
                        .map_err(|e| e.to_string())?;
                }
            }
            let y = if bar.value.is_finite() { bar.value + bar.error.max(0.0) } else { 0.0 } + top * 0.03;
            chart
                .draw_series(std::iter::once(Text::new(
                    bar.note.clone(),
                    (x - 0.3, y + top * 0.04),
                    ("sans-serif", 13),
                )))
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())
    };
    draw(&mut pixels).map_err(|e| FileError::new(path, format!("drawing the chart: {e}")))?;
    write_png(path, width, height, pixels)
}

/// One labelled point of a scatter chart, with its standard errors along x and y.
pub struct Point {
    pub label: String,
    pub x: f64,
    pub y: f64,
    pub x_error: f64,
    pub y_error: f64,
}

/// Writes a scatter chart of labelled points to `path` (atomically), with an optional
/// dashed vertical line at `marker` (its x and its label). Points that are not finite are left
/// out; the y axis runs from 0 to `y_max`.
pub fn scatter_chart(
    path: &Path,
    title: &str,
    (x_label, y_label): (&str, &str),
    points: &[Point],
    y_max: f64,
    marker: Option<(f64, &str)>,
) -> Result<(), FileError> {
    register_font();
    let shown: Vec<&Point> = points.iter().filter(|p| p.x.is_finite() && p.y.is_finite()).collect();
    let x_max = shown
        .iter()
        .map(|p| p.x + p.x_error.max(0.0))
        .chain(marker.map(|(x, _)| x))
        .filter(|x| x.is_finite())
        .fold(1.0, f64::max)
        * 1.15;
    let (width, height) = (960u32, 600u32);
    let mut pixels = vec![0u8; (width * height * 3) as usize];
    let draw = |pixels: &mut [u8]| -> Result<(), String> {
        let root = BitMapBackend::with_buffer(pixels, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(16)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..x_max, 0.0..y_max * 1.08)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|e| e.to_string())?;
        if let Some((x, label)) = marker.filter(|(x, _)| x.is_finite()) {
            let dashes = (0..40).map(|k| {
                let (a, b) = (y_max * 1.08 * k as f64 / 40.0, y_max * 1.08 * (k as f64 + 0.5) / 40.0);
                PathElement::new(vec![(x, a), (x, b)], BLACK.stroke_width(1))
            });
            chart.draw_series(dashes).map_err(|e| e.to_string())?;
            chart
                .draw_series(std::iter::once(Text::new(label.to_string(), (x, y_max * 1.04), ("sans-serif", 13))))
                .map_err(|e| e.to_string())?;
        }
        for (i, point) in shown.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            let (x, y) = (point.x, point.y);
            let mut whiskers = Vec::new();
            if point.x_error.is_finite() && point.x_error > 0.0 {
                whiskers.push(vec![(x - point.x_error, y), (x + point.x_error, y)]);
            }
            if point.y_error.is_finite() && point.y_error > 0.0 {
                whiskers.push(vec![(x, y - point.y_error), (x, y + point.y_error)]);
            }
            chart
                .draw_series(whiskers.into_iter().map(|w| PathElement::new(w, color.stroke_width(1))))
                .map_err(|e| e.to_string())?;
            chart.draw_series(std::iter::once(Circle::new((x, y), 5, color.filled()))).map_err(|e| e.to_string())?;
            chart
                .draw_series(std::iter::once(Text::new(point.label.clone(), (x, y), ("sans-serif", 12))))
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())
    };
    draw(&mut pixels).map_err(|e| FileError::new(path, format!("drawing the chart: {e}")))?;
    write_png(path, width, height, pixels)
}

/// Encodes RGB pixels as PNG and writes them to `path` atomically.
fn write_png(path: &Path, width: u32, height: u32, pixels: Vec<u8>) -> Result<(), FileError> {
    let image = image::RgbImage::from_raw(width, height, pixels).expect("the buffer has the image's size");
    let mut png = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| FileError::new(path, format!("encoding PNG: {e}")))?;
    crate::output::write_atomic(path, &png)
}
