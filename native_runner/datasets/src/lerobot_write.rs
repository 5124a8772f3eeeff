//! Writing resampled episodes as a LeRobot v3.0 dataset that `lerobot`'s `LeRobotDataset`
//! opens: `data/chunk-000/file-000.parquet`, one video per camera under
//! `videos/<key>/chunk-000/file-000.mp4`, and `meta/` (info.json, stats.json, tasks.parquet,
//! episodes/chunk-000/file-000.parquet).
//!
//! What each row holds: `observation.state` of the kept step; `action` = the state at the next
//! kept step (the reached pose, as the paper trains on); `volt.commanded_action` = the
//! source's recorded `action` at the kept step; `volt.segment_kind` = 1 for speed-up, 0 for
//! maintain-speed (the opposite polarity of SAIL's "precise" flag); `volt.source_frame` = the
//! source frame the step stands on. Labels also go out as JSON files under `meta/volt/labels/`.
//!
//! Videos are re-encoded with the source's codec (frames taken from the source by the index
//! map), except when every output episode is its source unchanged (×1, one version): then the
//! video files are copied, or joined without re-encoding when the source is v2.1.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{ListBuilder, StringBuilder};
use arrow_array::{ArrayRef, FixedSizeListArray, Float32Array, Float64Array, Int64Array, RecordBatch};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde_json::{json, Value};
use volt_core::episode::{Episode, Series};
use volt_core::labels::schema::{Labels, SegmentKind};

use super::frames::FrameSource;
use super::lerobot_read::{
    camera_of_key, parse_video_ref, LeRobotDataset, VideoSpan, ACTION_KEY, COMMANDED_COLUMN, STATE_KEY,
};
use super::video::{concat_copy, probe, FrameReader, FrameWriter};
use crate::DatasetError;

/// The column of per-frame segment kinds.
pub const SEGMENT_KIND_COLUMN: &str = "volt.segment_kind";
/// The column of source frame positions.
pub const SOURCE_FRAME_COLUMN: &str = "volt.source_frame";

/// Where the output's episodes and images come from.
pub enum Source<'a> {
    /// A LeRobot dataset: its videos are copied at ×1, re-encoded otherwise.
    LeRobot(&'a LeRobotDataset),
    /// Any other source of frames (an MCAP, robomimic or ALOHA dataset, rendered demos): its
    /// images are encoded into video with `codec` (e.g. av1).
    Frames { frames: &'a dyn FrameSource, codec: String },
}

/// One episode to write: a version of a source episode.
pub struct LeRobotOutput<'a> {
    pub source: &'a Episode,
    /// The source episode's videos (LeRobot sources).
    pub videos: Option<&'a BTreeMap<String, VideoSpan>>,
    /// The source episode's other numeric columns (LeRobot sources), taken at the nearest
    /// source frame of every step.
    pub extras: Option<&'a BTreeMap<String, Series>>,
    /// The source episode's place in [`Dataset::episodes`].
    pub number: usize,
    pub resampled: Episode,
    /// The labels the episode was resampled by; `None` for recordings written as they are
    /// (then there is no `volt.segment_kind` column).
    pub labels: Option<Labels>,
}

impl LeRobotOutput<'_> {
    fn is_identity(&self) -> bool {
        let n = self.source.frame_count();
        let positions = self.resampled.source_position.as_deref().unwrap_or(&[]);
        positions.len() == n && positions.iter().enumerate().all(|(i, p)| *p == i as f64)
    }
}

/// Per-channel pixel statistics of the frames written, as LeRobot's stats.json has them
/// (values in [0, 1], shape [3, 1, 1]).
#[derive(Default)]
struct PixelStats {
    histogram: Vec<[u64; 256]>,
    frames: u64,
}

impl PixelStats {
    fn add(&mut self, rgb: &[u8]) {
        if self.histogram.is_empty() {
            self.histogram = vec![[0; 256]; 3];
        }
        for pixel in rgb.chunks_exact(3) {
            for (histogram, value) in self.histogram.iter_mut().zip(pixel) {
                histogram[*value as usize] += 1;
            }
        }
        self.frames += 1;
    }

    fn to_json(&self) -> Value {
        let per_channel =
            |f: &dyn Fn(&[u64; 256]) -> f64| -> Value { self.histogram.iter().map(|h| json!([[f(h)]])).collect() };
        let total = |h: &[u64; 256]| h.iter().sum::<u64>() as f64;
        let mean =
            |h: &[u64; 256]| h.iter().enumerate().map(|(v, n)| v as f64 * *n as f64).sum::<f64>() / total(h) / 255.0;
        let std = |h: &[u64; 256]| {
            let m = mean(h) * 255.0;
            (h.iter().enumerate().map(|(v, n)| (v as f64 - m).powi(2) * *n as f64).sum::<f64>() / total(h)).sqrt()
                / 255.0
        };
        let quantile = |h: &[u64; 256], q: f64| {
            let target = q * total(h);
            let mut seen = 0.0;
            for (v, n) in h.iter().enumerate() {
                seen += *n as f64;
                if seen >= target {
                    return v as f64 / 255.0;
                }
            }
            1.0
        };
        let mut out = serde_json::Map::new();
        out.insert("min".into(), per_channel(&|h| h.iter().position(|n| *n > 0).unwrap_or(0) as f64 / 255.0));
        out.insert("max".into(), per_channel(&|h| h.iter().rposition(|n| *n > 0).unwrap_or(0) as f64 / 255.0));
        out.insert("mean".into(), per_channel(&mean));
        out.insert("std".into(), per_channel(&std));
        out.insert("count".into(), json!([self.frames]));
        for (name, q) in [("q01", 0.01), ("q10", 0.10), ("q50", 0.50), ("q90", 0.90), ("q99", 0.99)] {
            out.insert(name.into(), per_channel(&|h| quantile(h, q)));
        }
        Value::Object(out)
    }
}

fn f32_list(values: &[f64], width: usize) -> ArrayRef {
    let field = Arc::new(Field::new("element", DataType::Float32, true));
    let data: Float32Array = values.iter().map(|v| Some(*v as f32)).collect();
    Arc::new(FixedSizeListArray::new(field, width as i32, Arc::new(data), None))
}

fn list_type(width: usize) -> DataType {
    DataType::FixedSizeList(Arc::new(Field::new("element", DataType::Float32, true)), width as i32)
}

fn write_parquet(path: &Path, batch: RecordBatch, metadata: Option<(String, String)>) -> Result<(), DatasetError> {
    std::fs::create_dir_all(path.parent().unwrap())
        .map_err(|e| DatasetError::file(path, format!("cannot write: {e}")))?;
    let fail = |e: parquet::errors::ParquetError| DatasetError::file(path, format!("cannot write: {e}"));
    let mut schema = batch.schema().as_ref().clone();
    if let Some((key, value)) = metadata {
        schema = schema.with_metadata(std::collections::BTreeMap::from([(key, value)]));
    }
    let batch = batch.with_schema(Arc::new(schema)).map_err(|e| DatasetError::file(path, e))?;
    let file = File::create(path).map_err(|e| DatasetError::file(path, format!("cannot write: {e}")))?;
    let properties = WriterProperties::builder().set_compression(Compression::SNAPPY).build();
    let mut writer = ArrowWriter::try_new(file, batch.schema(), Some(properties)).map_err(fail)?;
    writer.write(&batch).map_err(fail)?;
    writer.close().map_err(fail)?;
    Ok(())
}

/// A column of `values` (`width` per row) in a LeRobot dtype: a scalar column for width 1,
/// else a fixed-size list.
fn extra_column(dtype: &str, width: usize, values: &[f64]) -> (DataType, ArrayRef) {
    let (item, flat): (DataType, ArrayRef) = match dtype {
        "float64" => (DataType::Float64, Arc::new(Float64Array::from(values.to_vec()))),
        "int64" | "int32" => {
            (DataType::Int64, Arc::new(Int64Array::from(values.iter().map(|v| *v as i64).collect::<Vec<_>>())))
        }
        "bool" => (
            DataType::Boolean,
            Arc::new(arrow_array::BooleanArray::from(values.iter().map(|v| *v != 0.0).collect::<Vec<_>>())),
        ),
        _ => (DataType::Float32, Arc::new(Float32Array::from(values.iter().map(|v| *v as f32).collect::<Vec<_>>()))),
    };
    if width == 1 {
        return (item, flat);
    }
    let field = Arc::new(Field::new("element", item.clone(), true));
    (
        DataType::FixedSizeList(field.clone(), width as i32),
        Arc::new(FixedSizeListArray::new(field, width as i32, flat, None)),
    )
}

fn batch(columns: Vec<(&str, DataType, ArrayRef)>) -> RecordBatch {
    let fields: Vec<Field> = columns.iter().map(|(n, t, _)| Field::new(*n, t.clone(), false)).collect();
    RecordBatch::try_new(Arc::new(Schema::new(fields)), columns.into_iter().map(|(_, _, a)| a).collect())
        .expect("columns of equal length")
}

/// Per-dimension statistics of `rows` (`width` values each) as LeRobot's stats.json has them.
pub fn stats(rows: &[f64], width: usize) -> Value {
    let n = rows.len() / width.max(1);
    let column = |j: usize| -> Vec<f64> { (0..n).map(|r| rows[r * width + j]).collect() };
    let mut out = BTreeMap::new();
    let per_dim = |f: &dyn Fn(&[f64]) -> f64| -> Value { (0..width).map(|j| f(&column(j))).collect() };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    out.insert("min", per_dim(&|v| v.iter().copied().fold(f64::INFINITY, f64::min)));
    out.insert("max", per_dim(&|v| v.iter().copied().fold(f64::NEG_INFINITY, f64::max)));
    out.insert("mean", per_dim(&mean));
    out.insert("std", per_dim(&|v| (v.iter().map(|x| (x - mean(v)).powi(2)).sum::<f64>() / v.len() as f64).sqrt()));
    out.insert("count", json!([n]));
    for (name, q) in [("q01", 0.01), ("q10", 0.10), ("q50", 0.50), ("q90", 0.90), ("q99", 0.99)] {
        out.insert(name, per_dim(&|v| quantile(v, q)));
    }
    serde_json::to_value(out).unwrap()
}

/// The `q` quantile with linear interpolation between order statistics (numpy's default).
fn quantile(values: &[f64], q: f64) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let at = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (at - lo as f64)
}

/// What was written.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LeRobotReport {
    pub episodes: usize,
    pub frames: usize,
    pub videos_copied: bool,
}

/// Writes `outputs` as a v3.0 dataset into `root` (an empty directory).
pub fn write(
    source: &Source,
    outputs: &[LeRobotOutput],
    root: &Path,
    volt_meta: Value,
) -> Result<LeRobotReport, DatasetError> {
    let fps = outputs[0].resampled.fps;
    let state_names = &outputs[0].source.state.names;
    let width = state_names.len();
    let commanded_names = outputs[0].source.commanded.as_ref().map(|c| c.names.clone());
    let tasks: Vec<String> = match source {
        Source::LeRobot(d) => d.tasks.clone(),
        Source::Frames { .. } => {
            let mut tasks: Vec<String> = Vec::new();
            for o in outputs {
                if !tasks.contains(&o.resampled.task) {
                    tasks.push(o.resampled.task.clone());
                }
            }
            tasks
        }
    };
    // Camera name → video key.
    let video_keys: Vec<(String, String)> = match source {
        Source::LeRobot(d) => d.video_keys.iter().map(|k| (camera_of_key(k), k.clone())).collect(),
        Source::Frames { .. } => outputs[0]
            .source
            .cameras
            .iter()
            .map(|c| (c.name.clone(), format!("observation.images.{}", c.name)))
            .collect(),
    };

    // Rows.
    let (mut state, mut action, mut commanded) = (Vec::new(), Vec::new(), Vec::new());
    let (mut timestamp, mut frame_index, mut episode_index, mut index, mut task_index) =
        (vec![], vec![], vec![], vec![], vec![]);
    let (mut kinds, mut source_positions) = (Vec::new(), Vec::new());
    let labelled = outputs.iter().all(|o| o.labels.is_some());
    for (k, output) in outputs.iter().enumerate() {
        let e = &output.resampled;
        let task = tasks.iter().position(|t| *t == e.task).unwrap_or(0) as i64;
        for i in 0..e.frame_count() {
            timestamp.push(i as f32 / fps as f32);
            frame_index.push(i as i64);
            episode_index.push(k as i64);
            index.push(index.len() as i64);
            task_index.push(task);
        }
        if let (true, Some(labels)) = (labelled, &output.labels) {
            kinds.extend(
                labels.kind_per_frame().iter().map(|kind| if *kind == SegmentKind::SpeedUp { 1i64 } else { 0 }),
            );
        }
        state.extend_from_slice(&e.state.data);
        action.extend_from_slice(&e.action.as_ref().expect("resampled episodes have actions").data);
        if let Some(c) = &e.commanded {
            commanded.extend_from_slice(&c.data);
        }
        source_positions.extend(e.source_position.as_ref().expect("resampled").iter().map(|p| *p as f32));
    }
    let frames = timestamp.len();
    let mut columns: Vec<(&str, DataType, ArrayRef)> = vec![
        (STATE_KEY, list_type(width), f32_list(&state, width)),
        (ACTION_KEY, list_type(width), f32_list(&action, width)),
    ];
    if let Some(names) = &commanded_names {
        columns.push((COMMANDED_COLUMN, list_type(names.len()), f32_list(&commanded, names.len())));
    }
    columns.extend([
        ("timestamp", DataType::Float32, Arc::new(Float32Array::from(timestamp.clone())) as ArrayRef),
        ("frame_index", DataType::Int64, Arc::new(Int64Array::from(frame_index.clone()))),
        ("episode_index", DataType::Int64, Arc::new(Int64Array::from(episode_index.clone()))),
        ("index", DataType::Int64, Arc::new(Int64Array::from(index.clone()))),
        ("task_index", DataType::Int64, Arc::new(Int64Array::from(task_index.clone()))),
        (SOURCE_FRAME_COLUMN, DataType::Float32, Arc::new(Float32Array::from(source_positions.clone()))),
    ]);
    if labelled {
        columns.push((SEGMENT_KIND_COLUMN, DataType::Int64, Arc::new(Int64Array::from(kinds.clone()))));
    }
    // The source's other numeric columns, at the nearest source frame, in their own dtype.
    let extra_info = |key: &str| match source {
        Source::LeRobot(d) => d.info["features"][key].clone(),
        Source::Frames { .. } => Value::Null,
    };
    let mut extra_rows: BTreeMap<String, (usize, Vec<f64>)> = BTreeMap::new();
    for o in outputs {
        for (key, series) in o.extras.into_iter().flatten() {
            let entry = extra_rows.entry(key.clone()).or_insert((series.width(), Vec::new()));
            for frame in o.resampled.source_frames() {
                entry.1.extend_from_slice(series.row(frame));
            }
        }
    }
    let extra_names: Vec<String> = extra_rows.keys().cloned().collect();
    for (key, (width, values)) in &extra_rows {
        let dtype = extra_info(key)["dtype"].as_str().unwrap_or("float32").to_string();
        let (data_type, array) = extra_column(&dtype, *width, values);
        columns.push((key.as_str(), data_type, array));
    }
    write_parquet(&root.join("data/chunk-000/file-000.parquet"), batch(columns), None)?;

    // Videos.
    let copy = match source {
        Source::LeRobot(d) => outputs.len() == d.episodes.len() && outputs.iter().all(LeRobotOutput::is_identity),
        Source::Frames { .. } => false,
    };
    let mut spans: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    let mut video_info: BTreeMap<String, Value> = BTreeMap::new();
    let mut image_stats: BTreeMap<String, Value> = BTreeMap::new();
    for (camera, key) in &video_keys {
        let target = root.join(format!("videos/{key}/chunk-000/file-000.mp4"));
        std::fs::create_dir_all(target.parent().unwrap()).map_err(|e| DatasetError::file(&target, e))?;
        let written = match (source, copy) {
            (Source::LeRobot(d), true) => copy_videos(d, outputs, key, &target)?,
            (Source::LeRobot(d), false) => {
                let (written, stats) = reencode_videos(d, outputs, camera, key, &target)?;
                image_stats.insert(key.clone(), stats.to_json());
                written
            }
            (Source::Frames { frames, codec }, _) => {
                let (written, stats) = encode_images(*frames, outputs, camera, codec, &target)?;
                image_stats.insert(key.clone(), stats.to_json());
                written
            }
        };
        let info_after = probe(&target)?;
        let mut feature_info = match source {
            Source::LeRobot(d) => d.info["features"][key]["info"].clone(),
            Source::Frames { .. } => Value::Null,
        };
        if feature_info.is_null() {
            feature_info = json!({"video.is_depth_map": false, "video.channels": 3, "has_audio": false});
        }
        feature_info["video.height"] = json!(info_after.height);
        feature_info["video.width"] = json!(info_after.width);
        feature_info["video.codec"] = json!(info_after.codec);
        feature_info["video.pix_fmt"] = json!(info_after.pix_fmt);
        feature_info["video.fps"] = json!(fps);
        video_info.insert(key.clone(), feature_info);
        spans.insert(key.clone(), written);
    }

    // Episode index.
    let mut tasks_builder = ListBuilder::new(StringBuilder::new());
    let mut lengths = Vec::new();
    let (mut from_index, mut to_index) = (Vec::new(), Vec::new());
    let mut start = 0i64;
    for o in outputs {
        tasks_builder.values().append_value(&o.resampled.task);
        tasks_builder.append(true);
        let n = o.resampled.frame_count() as i64;
        lengths.push(n);
        from_index.push(start);
        to_index.push(start + n);
        start += n;
    }
    let count = outputs.len();
    let zeros = || Arc::new(Int64Array::from(vec![0i64; count])) as ArrayRef;
    let tasks_array: ArrayRef = Arc::new(tasks_builder.finish());
    let mut names: Vec<String> = Vec::new();
    let mut meta_columns: Vec<(DataType, ArrayRef)> = Vec::new();
    let mut push = |name: String, t: DataType, a: ArrayRef| {
        names.push(name);
        meta_columns.push((t, a));
    };
    push("episode_index".into(), DataType::Int64, Arc::new(Int64Array::from((0..count as i64).collect::<Vec<_>>())));
    push("tasks".into(), tasks_array.data_type().clone(), tasks_array.clone());
    push("length".into(), DataType::Int64, Arc::new(Int64Array::from(lengths)));
    push("data/chunk_index".into(), DataType::Int64, zeros());
    push("data/file_index".into(), DataType::Int64, zeros());
    push("dataset_from_index".into(), DataType::Int64, Arc::new(Int64Array::from(from_index)));
    push("dataset_to_index".into(), DataType::Int64, Arc::new(Int64Array::from(to_index)));
    for (key, written) in &spans {
        push(format!("videos/{key}/chunk_index"), DataType::Int64, zeros());
        push(format!("videos/{key}/file_index"), DataType::Int64, zeros());
        let from: Vec<f64> = written.iter().map(|w| w.0).collect();
        let to: Vec<f64> = written.iter().map(|w| w.1).collect();
        push(format!("videos/{key}/from_timestamp"), DataType::Float64, Arc::new(Float64Array::from(from)));
        push(format!("videos/{key}/to_timestamp"), DataType::Float64, Arc::new(Float64Array::from(to)));
    }
    push("meta/episodes/chunk_index".into(), DataType::Int64, zeros());
    push("meta/episodes/file_index".into(), DataType::Int64, zeros());
    let columns: Vec<(&str, DataType, ArrayRef)> =
        names.iter().zip(meta_columns).map(|(n, (t, a))| (n.as_str(), t, a)).collect();
    write_parquet(&root.join("meta/episodes/chunk-000/file-000.parquet"), batch(columns), None)?;

    // Tasks, as pandas writes them (the task string is the index).
    let task_names: Vec<&str> = tasks.iter().map(String::as_str).collect();
    let tasks_batch = batch(vec![
        ("task_index", DataType::Int64, Arc::new(Int64Array::from((0..task_names.len() as i64).collect::<Vec<_>>()))),
        ("__index_level_0__", DataType::Utf8, Arc::new(arrow_array::StringArray::from(task_names))),
    ]);
    let pandas = json!({
        "index_columns": ["__index_level_0__"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": null, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
        ],
        "creator": {"library": "volt-rs", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.0.0"
    });
    write_parquet(&root.join("meta/tasks.parquet"), tasks_batch, Some(("pandas".into(), pandas.to_string())))?;

    // Statistics: recomputed for every numeric column; image statistics are the source's
    // (the kept frames are a subset of the same recording).
    let as_f64 = |v: &[i64]| v.iter().map(|x| *x as f64).collect::<Vec<f64>>();
    let mut all_stats = serde_json::Map::new();
    all_stats.insert(STATE_KEY.into(), stats(&state, width));
    all_stats.insert(ACTION_KEY.into(), stats(&action, width));
    if let Some(names) = &commanded_names {
        all_stats.insert(COMMANDED_COLUMN.into(), stats(&commanded, names.len()));
    }
    all_stats.insert("timestamp".into(), stats(&timestamp.iter().map(|t| *t as f64).collect::<Vec<_>>(), 1));
    for (name, values) in [
        ("frame_index", &frame_index),
        ("episode_index", &episode_index),
        ("index", &index),
        ("task_index", &task_index),
    ] {
        all_stats.insert(name.into(), stats(&as_f64(values), 1));
    }
    if labelled {
        all_stats.insert(SEGMENT_KIND_COLUMN.into(), stats(&as_f64(&kinds), 1));
    }
    for (key, (width, values)) in &extra_rows {
        all_stats.insert(key.clone(), stats(values, *width));
    }
    if let (Source::LeRobot(d), true) = (source, copy) {
        // The videos are the source's: so are their statistics.
        if let Ok(Value::Object(source_stats)) = volt_files::output::read_json(&d.root.join("meta/stats.json")) {
            for key in &d.video_keys {
                if let Some(s) = source_stats.get(key) {
                    all_stats.insert(key.clone(), s.clone());
                }
            }
        }
    }
    for (key, stats) in image_stats {
        all_stats.insert(key, stats);
    }
    write_json(&root.join("meta/stats.json"), &Value::Object(all_stats))?;

    // info.json: the source's, with this dataset's totals, columns and videos.
    let mut info = match source {
        Source::LeRobot(d) => d.info.clone(),
        Source::Frames { .. } => json!({"robot_type": "unknown", "features": {}}),
    };
    info["codebase_version"] = json!("v3.0");
    info["fps"] = json!(fps);
    info["total_episodes"] = json!(count);
    info["total_frames"] = json!(frames);
    info["total_tasks"] = json!(tasks.len());
    info["splits"] = json!({"train": format!("0:{count}")});
    info["data_path"] = json!("data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet");
    info["video_path"] = json!("videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4");
    info["chunks_size"] = json!(1000);
    info["data_files_size_in_mb"] = info.get("data_files_size_in_mb").cloned().unwrap_or(json!(100));
    info["video_files_size_in_mb"] = info.get("video_files_size_in_mb").cloned().unwrap_or(json!(200));
    for legacy in ["total_chunks", "total_videos"] {
        if let Some(o) = info.as_object_mut() {
            o.remove(legacy);
        }
    }
    let features = info["features"].as_object_mut().expect("datasets have features");
    let keys: Vec<&String> = video_keys.iter().map(|(_, k)| k).collect();
    features.retain(|k, _| keys.contains(&k) || k == STATE_KEY || extra_names.contains(k));
    features.insert(STATE_KEY.into(), json!({"dtype": "float32", "shape": [width], "names": state_names}));
    features.insert("timestamp".into(), json!({"dtype": "float32", "shape": [1], "names": null}));
    for name in ["frame_index", "episode_index", "index", "task_index"] {
        features.insert(name.into(), json!({"dtype": "int64", "shape": [1], "names": null}));
    }
    features.insert(ACTION_KEY.into(), json!({"dtype": "float32", "shape": [width], "names": state_names}));
    if let Some(names) = &commanded_names {
        features.insert(COMMANDED_COLUMN.into(), json!({"dtype": "float32", "shape": [names.len()], "names": names}));
    }
    if labelled {
        features.insert(SEGMENT_KIND_COLUMN.into(), json!({"dtype": "int64", "shape": [1], "names": null}));
    }
    features.insert(SOURCE_FRAME_COLUMN.into(), json!({"dtype": "float32", "shape": [1], "names": null}));
    for (key, vi) in video_info {
        let shape = json!([vi["video.height"], vi["video.width"], 3]);
        let feature =
            features.entry(key).or_insert_with(|| json!({"dtype": "video", "names": ["height", "width", "channels"]}));
        feature["shape"] = shape;
        feature["info"] = vi;
    }
    info["volt"] = volt_meta;
    write_json(&root.join("meta/info.json"), &info)?;

    // Labels in each output episode's own timeline.
    let labels_dir = root.join("meta/volt/labels");
    if labelled {
        std::fs::create_dir_all(&labels_dir).map_err(|e| DatasetError::file(&labels_dir, e))?;
    }
    for (k, o) in outputs.iter().enumerate() {
        let Some(mut labels) = o.labels.clone() else { continue };
        labels.episode_id = format!("episode_{k:06}");
        let name = volt_core::labels::schema::labels_file_name(&labels.episode_id).expect("portable ids");
        std::fs::write(labels_dir.join(name), labels.to_json()).map_err(|e| DatasetError::file(&labels_dir, e))?;
    }
    Ok(LeRobotReport { episodes: count, frames, videos_copied: copy })
}

/// The source's video files joined without re-encoding (every output is its source at ×1).
fn copy_videos(
    d: &LeRobotDataset,
    outputs: &[LeRobotOutput],
    key: &str,
    target: &Path,
) -> Result<Vec<(f64, f64)>, DatasetError> {
    fn span<'a>(o: &LeRobotOutput<'a>, key: &str) -> &'a VideoSpan {
        &o.videos.expect("LeRobot outputs have videos")[key]
    }
    let spans = |o| span(o, key);
    let mut files: Vec<PathBuf> = outputs.iter().map(|o| d.root.join(&spans(o).path)).collect();
    files.dedup();
    let same_layout = d.version == "v3.0" && files.len() == 1;
    concat_copy(&files, target)?;
    let mut written = Vec::new();
    let mut start = 0.0;
    for o in outputs {
        let length = o.resampled.frame_count() as f64 / d.fps;
        let from = if same_layout { spans(o).from_s } else { start };
        written.push((from, from + length));
        start += length;
    }
    Ok(written)
}

/// The kept frames of the source videos, re-encoded with the source's codec.
fn reencode_videos(
    d: &LeRobotDataset,
    outputs: &[LeRobotOutput],
    camera: &str,
    key: &str,
    target: &Path,
) -> Result<(Vec<(f64, f64)>, PixelStats), DatasetError> {
    let first_source = d.root.join(&outputs[0].videos.expect("LeRobot outputs have videos")[key].path);
    let info = probe(&first_source)?;
    let codec = d.info["features"][key]["info"]["video.codec"].as_str().unwrap_or(&info.codec).to_string();
    let mut writer = FrameWriter::create(target, info.width, info.height, d.fps, &codec, &info.pix_fmt)?;
    let (mut frame, mut stats, mut written) = (Vec::new(), PixelStats::default(), Vec::new());
    for o in outputs {
        let from = writer.frames as f64 / d.fps;
        let source_camera = o.source.cameras.iter().find(|c| c.name == camera).expect("every episode has the camera");
        let (file, first) = parse_video_ref(&source_camera.frames[0]).expect("video references");
        let wanted = o.resampled.source_frames();
        let last = wanted.iter().copied().max().unwrap_or(0);
        let mut reader = FrameReader::open(&d.root.join(file), &info, first as f64 / d.fps, last + 1)?;
        let mut next = wanted.iter().peekable();
        for i in 0..=last {
            reader.next_frame(&mut frame)?;
            while next.peek() == Some(&&i) {
                writer.write_frame(&frame)?;
                stats.add(&frame);
                next.next();
            }
        }
        reader.finish()?;
        written.push((from, writer.frames as f64 / d.fps));
    }
    writer.finish()?;
    Ok((written, stats))
}

/// The kept images of any other dataset, decoded and encoded into one video.
fn encode_images(
    dataset: &dyn FrameSource,
    outputs: &[LeRobotOutput],
    camera: &str,
    codec: &str,
    target: &Path,
) -> Result<(Vec<(f64, f64)>, PixelStats), DatasetError> {
    let mut writer: Option<(FrameWriter, u32, u32)> = None;
    let (mut stats, mut written) = (PixelStats::default(), Vec::new());
    for o in outputs {
        let path = dataset.path_of(o.number);
        if !o.source.cameras.iter().any(|c| c.name == camera) {
            return Err(DatasetError::file(&path, format!("episode {} has no camera {camera}", o.source.id)));
        }
        let images = dataset.rgb_frames(o.number, camera, &o.resampled.source_frames())?;
        let fps = o.resampled.fps;
        let from = writer.as_ref().map(|(w, _, _)| w.frames).unwrap_or(0) as f64 / fps;
        for (k, rgb) in images.iter().enumerate() {
            let (w, width, height) = match &mut writer {
                Some(w) => w,
                None => {
                    let new = FrameWriter::create(target, rgb.width(), rgb.height(), fps, codec, "yuv420p")?;
                    writer.insert((new, rgb.width(), rgb.height()))
                }
            };
            if (rgb.width(), rgb.height()) != (*width, *height) {
                return Err(DatasetError::file(
                    &path,
                    format!(
                        "camera {camera}: image {k} of episode {} is {}×{}, earlier ones {width}×{height}; a video needs one size",
                        o.source.id,
                        rgb.width(),
                        rgb.height()
                    ),
                ));
            }
            w.write_frame(rgb.as_raw())?;
            stats.add(rgb.as_raw());
        }
        written.push((from, writer.as_ref().map(|(w, _, _)| w.frames).unwrap_or(0) as f64 / fps));
    }
    match writer {
        Some((w, _, _)) => {
            w.finish()?;
        }
        None => return Err(DatasetError::file(target, format!("camera {camera} has no images"))),
    }
    Ok((written, stats))
}

fn write_json(path: &Path, value: &Value) -> Result<(), DatasetError> {
    std::fs::create_dir_all(path.parent().unwrap()).map_err(|e| DatasetError::file(path, e))?;
    std::fs::write(path, serde_json::to_string_pretty(value).unwrap() + "\n")
        .map_err(|e| DatasetError::file(path, format!("cannot write: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_match_numpy() {
        // numpy: np.quantile([1, 2, 3, 4, 10], [0.01, 0.1, 0.5, 0.9, 0.99]) = 1.04, 1.4, 3, 7.6, 9.76
        let s = stats(&[1.0, 2.0, 3.0, 4.0, 10.0], 1);
        assert_eq!(s["min"], json!([1.0]));
        assert_eq!(s["max"], json!([10.0]));
        assert_eq!(s["mean"], json!([4.0]));
        assert!((s["std"][0].as_f64().unwrap() - 10f64.sqrt()).abs() < 1e-12);
        for (q, expected) in [("q01", 1.04), ("q10", 1.4), ("q50", 3.0), ("q90", 7.6), ("q99", 9.76)] {
            assert!((s[q][0].as_f64().unwrap() - expected).abs() < 1e-12, "{q}");
        }
        assert_eq!(s["count"], json!([5]));
        let two = stats(&[0.0, 10.0, 1.0, 20.0], 2);
        assert_eq!(two["mean"], json!([0.5, 15.0]));
    }
}
