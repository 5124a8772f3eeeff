//! Reading LeRobot datasets, codebase v3.0 and v2.1, into episodes.
//!
//! v3.0: `meta/info.json`, `meta/tasks.parquet`, `meta/episodes/chunk-*/file-*.parquet` (one row
//! per episode: its data file and rows, and per camera its video file and time span), data
//! files holding many episodes, one video file per camera holding many episodes.
//! v2.1: `meta/episodes.jsonl`, `meta/tasks.jsonl`, one parquet and one mp4 per episode.
//!
//! The state is `observation.state`; the recorded `action` becomes the episode's commanded
//! targets (VOLT's training action is computed when resampling). A camera frame is a
//! reference `VIDEO_PATH#N`: frame N of that video file (relative to the dataset root).

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int32Type, Int64Type};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::DataType;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use volt_core::episode::{Camera, Episode, Series};

use super::topics::guess_role;
use crate::DatasetError;
use volt_files::output::read_json;

/// Where one camera's frames of one episode are.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoSpan {
    /// Relative to the dataset root.
    pub path: PathBuf,
    /// Where the episode starts in that file.
    pub from_s: f64,
}

/// One episode of a LeRobot dataset.
#[derive(Clone, Debug)]
pub struct LeRobotEpisode {
    pub episode: Episode,
    pub index: i64,
    pub tasks: Vec<String>,
    /// Per video key (`observation.images.front`).
    pub videos: BTreeMap<String, VideoSpan>,
    /// Other numeric columns (e.g. `next.reward`), one row per frame, carried through resampling.
    pub extras: BTreeMap<String, Series>,
}

/// A LeRobot dataset, read.
#[derive(Clone, Debug)]
pub struct LeRobotDataset {
    pub root: PathBuf,
    pub version: String,
    pub info: serde_json::Value,
    pub fps: f64,
    pub video_keys: Vec<String>,
    pub tasks: Vec<String>,
    pub episodes: Vec<LeRobotEpisode>,
    /// Data columns VOLT does not carry over (not numeric, or not one value or vector a frame).
    pub other_columns: Vec<String>,
}

pub const STATE_KEY: &str = "observation.state";
pub const ACTION_KEY: &str = "action";
/// The column of the source's recorded action in datasets VOLT wrote.
pub const COMMANDED_COLUMN: &str = "volt.commanded_action";
const IMAGE_PREFIX: &str = "observation.images.";
const BOOKKEEPING: [&str; 5] = ["timestamp", "frame_index", "episode_index", "index", "task_index"];

/// The camera name of a video key: `observation.images.front` → `front`.
pub fn camera_of_key(key: &str) -> String {
    key.strip_prefix(IMAGE_PREFIX).unwrap_or(key).to_string()
}

/// Parses a camera frame reference `PATH#N`.
pub fn parse_video_ref(reference: &str) -> Option<(&str, u64)> {
    let (path, n) = reference.rsplit_once('#')?;
    Some((path, n.parse().ok()?))
}

/// Fills a Python format template such as `data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet`.
pub fn fill_template(template: &str, values: &[(&str, String)]) -> String {
    let mut out = String::new();
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let Some(close) = rest[open..].find('}') else { break };
        let field = &rest[open + 1..open + close];
        let (name, spec) = field.split_once(':').unwrap_or((field, ""));
        let value = values.iter().find(|(n, _)| *n == name).map(|(_, v)| v.clone()).unwrap_or_default();
        let width: usize = spec.trim_start_matches('0').trim_end_matches('d').parse().unwrap_or(0);
        out.push_str(&format!("{value:0>width$}"));
        rest = &rest[open + close + 1..];
    }
    out.push_str(rest);
    out
}

/// Reads every record batch of a parquet file. The parquet crate still panics on some corrupt
/// pages (seen with parquet 60.2: an index past the end in its byte-stream-split decoder); such
/// a panic is contained and reported as the file's error.
pub fn read_parquet(path: &Path) -> Result<Vec<RecordBatch>, DatasetError> {
    let file = File::open(path).map_err(|e| DatasetError::file(path, format!("cannot open: {e}")))?;
    let decode = || -> Result<Vec<RecordBatch>, String> {
        let reader =
            ParquetRecordBatchReaderBuilder::try_new(file).and_then(|b| b.build()).map_err(|e| e.to_string())?;
        reader.collect::<Result<Vec<_>, _>>().map_err(|e| e.to_string())
    };
    match volt_files::panics::contained(decode) {
        Ok(Ok(batches)) => Ok(batches),
        Ok(Err(e)) => Err(DatasetError::file(path, format!("not a readable parquet file: {e}"))),
        Err(panic) => {
            Err(DatasetError::file(path, format!("not a readable parquet file: its decoder failed on it ({panic})")))
        }
    }
}

fn column<'a>(batch: &'a RecordBatch, name: &str) -> Result<&'a ArrayRef, String> {
    batch.column_by_name(name).ok_or_else(|| format!("has no column {name:?}"))
}

/// An integer column as i64.
pub fn ints(batch: &RecordBatch, name: &str) -> Result<Vec<i64>, String> {
    let col = column(batch, name)?;
    match col.data_type() {
        DataType::Int64 => Ok(col.as_primitive::<Int64Type>().values().to_vec()),
        DataType::Int32 => Ok(col.as_primitive::<Int32Type>().values().iter().map(|v| *v as i64).collect()),
        other => Err(format!("column {name:?} is {other}, not an integer")),
    }
}

/// A numeric scalar column as f64.
pub fn floats(batch: &RecordBatch, name: &str) -> Result<Vec<f64>, String> {
    let col = column(batch, name)?;
    scalar_floats(col).ok_or_else(|| format!("column {name:?} is {}, not a number", col.data_type()))
}

fn scalar_floats(col: &ArrayRef) -> Option<Vec<f64>> {
    match col.data_type() {
        DataType::Float32 => Some(col.as_primitive::<Float32Type>().values().iter().map(|v| *v as f64).collect()),
        DataType::Float64 => Some(col.as_primitive::<Float64Type>().values().to_vec()),
        DataType::Int64 => Some(col.as_primitive::<Int64Type>().values().iter().map(|v| *v as f64).collect()),
        DataType::Int32 => Some(col.as_primitive::<Int32Type>().values().iter().map(|v| *v as f64).collect()),
        DataType::Boolean => Some(col.as_boolean().iter().map(|v| if v == Some(true) { 1.0 } else { 0.0 }).collect()),
        _ => None,
    }
}

/// A vector column (fixed-size or variable list of numbers, or a scalar) as rows of f64.
pub fn vectors(batch: &RecordBatch, name: &str) -> Result<(usize, Vec<f64>), String> {
    let col = column(batch, name)?;
    if let Some(values) = scalar_floats(col) {
        return Ok((1, values));
    }
    let (width, values) = match col.data_type() {
        DataType::FixedSizeList(_, n) => {
            let list = col.as_fixed_size_list();
            (*n as usize, list.values().clone())
        }
        DataType::List(_) => {
            let list = col.as_list::<i32>();
            let offsets = list.value_offsets();
            let width = offsets.windows(2).next().map(|w| (w[1] - w[0]) as usize).unwrap_or(0);
            if offsets.windows(2).any(|w| (w[1] - w[0]) as usize != width) {
                return Err(format!("column {name:?} has rows of different lengths"));
            }
            (width, list.values().slice(offsets[0] as usize, offsets[offsets.len() - 1] as usize - offsets[0] as usize))
        }
        other => return Err(format!("column {name:?} is {other}, not a vector of numbers")),
    };
    let flat =
        scalar_floats(&values).ok_or_else(|| format!("column {name:?} holds {}, not numbers", values.data_type()))?;
    if col.null_count() > 0 {
        return Err(format!("column {name:?} has empty rows"));
    }
    Ok((width, flat))
}

fn strings_of(col: &ArrayRef) -> Option<Vec<String>> {
    match col.data_type() {
        DataType::Utf8 => Some(col.as_string::<i32>().iter().map(|s| s.unwrap_or("").to_string()).collect()),
        DataType::LargeUtf8 => Some(col.as_string::<i64>().iter().map(|s| s.unwrap_or("").to_string()).collect()),
        _ => None,
    }
}

fn string_lists(batch: &RecordBatch, name: &str) -> Result<Vec<Vec<String>>, String> {
    let col = column(batch, name)?;
    let list = match col.data_type() {
        DataType::List(_) => col.as_list::<i32>(),
        other => return Err(format!("column {name:?} is {other}, not a list of strings")),
    };
    (0..list.len())
        .map(|i| strings_of(&list.value(i)).ok_or_else(|| format!("column {name:?} does not hold strings")))
        .collect()
}

fn feature_names(info: &serde_json::Value, key: &str, width: usize) -> Vec<String> {
    let names = &info["features"][key]["names"];
    let list = match names {
        serde_json::Value::Array(a) => a.clone(),
        // Older datasets: {"motors": [...]}.
        serde_json::Value::Object(o) => o.values().next().and_then(|v| v.as_array()).cloned().unwrap_or_default(),
        _ => vec![],
    };
    let names: Vec<String> = list.iter().filter_map(|v| v.as_str().map(str::to_string)).collect();
    if names.len() == width {
        names
    } else {
        (0..width).map(|j| format!("{key}_{j}")).collect()
    }
}

/// Per episode: its rows, from all the data files.
#[derive(Default)]
struct EpisodeRows {
    timestamps: Vec<f64>,
    state: Vec<f64>,
    action: Vec<f64>,
    commanded: Vec<f64>,
    frame_index: Vec<i64>,
    extras: BTreeMap<String, Vec<f64>>,
}

/// The widths of the vector columns.
#[derive(Default)]
struct Widths {
    state: usize,
    action: Option<usize>,
    commanded: Option<usize>,
    extras: BTreeMap<String, usize>,
}

fn read_data_file(
    path: &Path,
    extra_keys: &[String],
    widths: &mut Widths,
    into: &mut BTreeMap<i64, EpisodeRows>,
) -> Result<(), DatasetError> {
    for batch in read_parquet(path)? {
        let fail = |e: String| DatasetError::file(path, e);
        let episodes = ints(&batch, "episode_index").map_err(fail)?;
        let timestamps = floats(&batch, "timestamp").map_err(fail)?;
        let frames = ints(&batch, "frame_index").map_err(fail)?;
        let (sw, state) = vectors(&batch, STATE_KEY).map_err(fail)?;
        let optional = |name: &str| match batch.column_by_name(name) {
            Some(_) => vectors(&batch, name).map(Some),
            None => Ok(None),
        };
        let action = optional(ACTION_KEY).map_err(fail)?;
        let commanded = optional(COMMANDED_COLUMN).map_err(fail)?;
        let extras: Vec<(&String, (usize, Vec<f64>))> =
            extra_keys.iter().map(|k| vectors(&batch, k).map(|v| (k, v))).collect::<Result<_, _>>().map_err(fail)?;
        *widths = Widths {
            state: sw,
            action: action.as_ref().map(|(w, _)| *w),
            commanded: commanded.as_ref().map(|(w, _)| *w),
            extras: extras.iter().map(|(k, (w, _))| ((*k).clone(), *w)).collect(),
        };
        for (row, &e) in episodes.iter().enumerate() {
            let rows = into.entry(e).or_default();
            for (key, (w, values)) in &extras {
                rows.extras.entry((*key).clone()).or_default().extend_from_slice(&values[row * w..(row + 1) * w]);
            }
            rows.timestamps.push(timestamps[row]);
            rows.frame_index.push(frames[row]);
            rows.state.extend_from_slice(&state[row * sw..(row + 1) * sw]);
            if let Some((aw, a)) = &action {
                rows.action.extend_from_slice(&a[row * aw..(row + 1) * aw]);
            }
            if let Some((cw, c)) = &commanded {
                rows.commanded.extend_from_slice(&c[row * cw..(row + 1) * cw]);
            }
        }
    }
    Ok(())
}

/// One row of the episode index, whatever the version.
struct EpisodeMeta {
    index: i64,
    tasks: Vec<String>,
    length: usize,
    data_file: PathBuf,
    videos: BTreeMap<String, VideoSpan>,
}

fn read_jsonl(path: &Path) -> Result<Vec<serde_json::Value>, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::file(path, format!("cannot read: {e}")))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| DatasetError::file(path, format!("line {}: not JSON: {e}", i + 1)))
        })
        .collect()
}

/// The video columns of one camera in the v3.0 episode index.
struct VideoColumns {
    key: String,
    chunk: Vec<i64>,
    file: Vec<i64>,
    from_s: Vec<f64>,
}

fn episodes_v30(
    root: &Path,
    info: &serde_json::Value,
    video_keys: &[String],
) -> Result<(Vec<String>, Vec<EpisodeMeta>), DatasetError> {
    let tasks_path = root.join("meta/tasks.parquet");
    let mut tasks: BTreeMap<i64, String> = BTreeMap::new();
    for batch in read_parquet(&tasks_path)? {
        let indices = ints(&batch, "task_index").map_err(|e| DatasetError::file(&tasks_path, e))?;
        let names = ["task", "__index_level_0__"]
            .iter()
            .find_map(|n| batch.column_by_name(n).and_then(strings_of))
            .ok_or_else(|| DatasetError::file(&tasks_path, "has no task strings (a \"task\" or index column)"))?;
        tasks.extend(indices.into_iter().zip(names));
    }
    let data_template =
        info["data_path"].as_str().unwrap_or("data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet");
    let video_template =
        info["video_path"].as_str().unwrap_or("videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4");
    let mut files: Vec<PathBuf> = Vec::new();
    let meta_dir = root.join("meta/episodes");
    for chunk in sorted_dir(&meta_dir)? {
        files.extend(
            sorted_dir(&chunk)?.into_iter().filter(|p| p.extension().and_then(|e| e.to_str()) == Some("parquet")),
        );
    }
    if files.is_empty() {
        return Err(DatasetError::file(&meta_dir, "holds no episode metadata (meta/episodes/chunk-*/file-*.parquet)"));
    }
    let mut episodes = Vec::new();
    for file in files {
        for batch in read_parquet(&file)? {
            let fail = |e: String| DatasetError::file(&file, e);
            let index = ints(&batch, "episode_index").map_err(fail)?;
            let length = ints(&batch, "length").map_err(fail)?;
            let task_lists = string_lists(&batch, "tasks").map_err(fail)?;
            let chunk = ints(&batch, "data/chunk_index").map_err(fail)?;
            let file_index = ints(&batch, "data/file_index").map_err(fail)?;
            let mut spans: Vec<VideoColumns> = Vec::new();
            for key in video_keys {
                spans.push(VideoColumns {
                    key: key.clone(),
                    chunk: ints(&batch, &format!("videos/{key}/chunk_index")).map_err(fail)?,
                    file: ints(&batch, &format!("videos/{key}/file_index")).map_err(fail)?,
                    from_s: floats(&batch, &format!("videos/{key}/from_timestamp")).map_err(fail)?,
                });
            }
            for row in 0..batch.num_rows() {
                let data_file = fill_template(
                    data_template,
                    &[("chunk_index", chunk[row].to_string()), ("file_index", file_index[row].to_string())],
                );
                let videos = spans
                    .iter()
                    .map(|v| {
                        let values = [
                            ("video_key", v.key.clone()),
                            ("chunk_index", v.chunk[row].to_string()),
                            ("file_index", v.file[row].to_string()),
                        ];
                        (
                            v.key.clone(),
                            VideoSpan { path: fill_template(video_template, &values).into(), from_s: v.from_s[row] },
                        )
                    })
                    .collect();
                episodes.push(EpisodeMeta {
                    index: index[row],
                    tasks: task_lists[row].clone(),
                    length: length[row].max(0) as usize,
                    data_file: data_file.into(),
                    videos,
                });
            }
        }
    }
    Ok((tasks.into_values().collect(), episodes))
}

fn episodes_v21(
    root: &Path,
    info: &serde_json::Value,
    video_keys: &[String],
) -> Result<(Vec<String>, Vec<EpisodeMeta>), DatasetError> {
    let tasks_path = root.join("meta/tasks.jsonl");
    let mut tasks: BTreeMap<i64, String> = BTreeMap::new();
    for line in read_jsonl(&tasks_path)? {
        match (line["task_index"].as_i64(), line["task"].as_str()) {
            (Some(i), Some(t)) => tasks.insert(i, t.to_string()),
            _ => return Err(DatasetError::file(&tasks_path, "every line needs task_index and task")),
        };
    }
    let chunks_size = info["chunks_size"].as_i64().unwrap_or(1000).max(1);
    let data_template =
        info["data_path"].as_str().unwrap_or("data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet");
    let video_template = info["video_path"]
        .as_str()
        .unwrap_or("videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4");
    let episodes_path = root.join("meta/episodes.jsonl");
    let mut episodes = Vec::new();
    for line in read_jsonl(&episodes_path)? {
        let (Some(index), Some(length)) = (line["episode_index"].as_i64(), line["length"].as_i64()) else {
            return Err(DatasetError::file(&episodes_path, "every line needs episode_index and length"));
        };
        let values = |key: &str| {
            vec![
                ("episode_chunk", (index / chunks_size).to_string()),
                ("episode_index", index.to_string()),
                ("video_key", key.to_string()),
            ]
        };
        let videos = video_keys
            .iter()
            .map(|key| {
                (key.clone(), VideoSpan { path: fill_template(video_template, &values(key)).into(), from_s: 0.0 })
            })
            .collect();
        episodes.push(EpisodeMeta {
            index,
            tasks: line["tasks"]
                .as_array()
                .map(|a| a.iter().filter_map(|t| t.as_str().map(str::to_string)).collect())
                .unwrap_or_default(),
            length: length.max(0) as usize,
            data_file: fill_template(data_template, &values("")).into(),
            videos,
        });
    }
    Ok((tasks.into_values().collect(), episodes))
}

fn sorted_dir(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| DatasetError::file(dir, format!("cannot list: {e}")))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    Ok(entries)
}

/// Reads a LeRobot dataset directory.
pub fn read(root: &Path) -> Result<LeRobotDataset, DatasetError> {
    let info_path = root.join("meta/info.json");
    let info = read_json(&info_path)?;
    let version = info["codebase_version"].as_str().unwrap_or("").to_string();
    let fps = info["fps"]
        .as_f64()
        .filter(|f| *f > 0.0)
        .ok_or_else(|| DatasetError::file(&info_path, "field fps: must be a positive number"))?;
    let features =
        info["features"].as_object().ok_or_else(|| DatasetError::file(&info_path, "field features: missing"))?;
    if !features.contains_key(STATE_KEY) {
        return Err(DatasetError::file(
            &info_path,
            format!("field features: no {STATE_KEY:?}; VOLT needs the robot state"),
        ));
    }
    let video_keys: Vec<String> =
        features.iter().filter(|(_, f)| f["dtype"] == "video").map(|(k, _)| k.clone()).collect();
    if let Some((key, _)) = features.iter().find(|(_, f)| f["dtype"] == "image") {
        return Err(DatasetError::file(
            &info_path,
            format!("feature {key:?} is stored as images, not video; only video datasets are read"),
        ));
    }
    let others: Vec<&String> = features
        .keys()
        .filter(|k| {
            ![STATE_KEY, ACTION_KEY].contains(&k.as_str())
                && !BOOKKEEPING.contains(&k.as_str())
                && !video_keys.contains(k)
                && !k.starts_with("volt.")
        })
        .collect();
    // Numeric columns of one value or a vector per frame are carried along; the rest is not.
    let carried = |k: &&String| {
        let f = &features[k.as_str()];
        ["float32", "float64", "int64", "int32", "bool"].contains(&f["dtype"].as_str().unwrap_or(""))
            && f["shape"].as_array().is_some_and(|s| s.len() == 1)
    };
    let extra_keys: Vec<String> = others.iter().filter(|k| carried(k)).map(|k| (*k).clone()).collect();
    let other_columns: Vec<String> = others.iter().filter(|k| !carried(k)).map(|k| (*k).clone()).collect();
    let (tasks, metas) = match version.as_str() {
        "v3.0" => episodes_v30(root, &info, &video_keys)?,
        "v2.1" | "v2.0" => episodes_v21(root, &info, &video_keys)?,
        other => {
            return Err(DatasetError::file(
                &info_path,
                format!("field codebase_version: {other:?} is not supported (v2.1 and v3.0 are); convert the dataset with lerobot first"),
            ))
        }
    };

    let mut rows: BTreeMap<i64, EpisodeRows> = BTreeMap::new();
    let mut widths = Widths::default();
    let mut data_files: Vec<&PathBuf> = metas.iter().map(|m| &m.data_file).collect();
    data_files.sort();
    data_files.dedup();
    for file in data_files {
        let path = root.join(file);
        if !path.is_file() {
            return Err(DatasetError::file(&path, "is missing (named by the episode metadata)"));
        }
        read_data_file(&path, &extra_keys, &mut widths, &mut rows)?;
    }
    let state_names = feature_names(&info, STATE_KEY, widths.state);
    let action_names = widths.action.map(|w| feature_names(&info, ACTION_KEY, w));
    let commanded_names = widths.commanded.map(|w| feature_names(&info, COMMANDED_COLUMN, w));

    let mut episodes = Vec::new();
    for meta in metas {
        let id = format!("episode_{:06}", meta.index);
        let data_path = root.join(&meta.data_file);
        let Some(r) = rows.remove(&meta.index) else {
            return Err(DatasetError::file(&data_path, format!("holds no rows of {id}")));
        };
        if r.timestamps.len() != meta.length {
            return Err(DatasetError::file(
                &data_path,
                format!("{id} has {} rows but its metadata says length {}", r.timestamps.len(), meta.length),
            ));
        }
        if r.frame_index.iter().enumerate().any(|(i, f)| *f != i as i64) {
            return Err(DatasetError::file(&data_path, format!("{id}: frame_index is not 0, 1, 2, … in row order")));
        }
        let mut cameras = Vec::new();
        for (key, span) in &meta.videos {
            let path = root.join(&span.path);
            if !path.is_file() {
                return Err(DatasetError::file(&path, format!("is missing: the video of {key} for {id}")));
            }
            let first = (span.from_s * fps).round() as u64;
            let name = camera_of_key(key);
            cameras.push(Camera {
                role: guess_role(&name),
                name,
                frames: (0..meta.length).map(|i| format!("{}#{}", span.path.display(), first + i as u64)).collect(),
            });
        }
        let start = r.timestamps.first().copied().unwrap_or(0.0);
        let episode = Episode {
            id: id.clone(),
            task: meta.tasks.first().cloned().unwrap_or_default(),
            fps,
            timestamps_s: r.timestamps.iter().map(|t| t - start).collect(),
            state: Series { names: state_names.clone(), data: r.state },
            // In a dataset VOLT wrote, `action` is the training action and the recording's
            // command has its own column; elsewhere `action` is the recorded command.
            action: commanded_names
                .as_ref()
                .and(action_names.as_ref())
                .map(|n| Series { names: n.clone(), data: r.action.clone() }),
            commanded: match &commanded_names {
                Some(names) => Some(Series { names: names.clone(), data: r.commanded.clone() }),
                None => action_names.as_ref().map(|names| Series { names: names.clone(), data: r.action.clone() }),
            },
            tcp_pose: None,
            cameras,
            source_position: None,
        };
        episode.check().map_err(|e| DatasetError::file(&data_path, e))?;
        let extras = r
            .extras
            .into_iter()
            .map(|(key, data)| {
                let names = feature_names(&info, &key, widths.extras[&key]);
                (key, Series { names, data })
            })
            .collect();
        episodes.push(LeRobotEpisode { episode, index: meta.index, tasks: meta.tasks, videos: meta.videos, extras });
    }
    Ok(LeRobotDataset { root: root.to_path_buf(), version, info, fps, video_keys, tasks, episodes, other_columns })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn templates_fill_like_python_format() {
        let t = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
        let filled = fill_template(
            t,
            &[("video_key", "observation.images.top".into()), ("chunk_index", "2".into()), ("file_index", "14".into())],
        );
        assert_eq!(filled, "videos/observation.images.top/chunk-002/file-014.mp4");
        assert_eq!(fill_template("episode_{episode_index:06d}", &[("episode_index", "42".into())]), "episode_000042");
    }

    #[test]
    fn camera_names_and_references() {
        assert_eq!(camera_of_key("observation.images.wrist"), "wrist");
        assert_eq!(
            parse_video_ref("videos/a/chunk-000/file-000.mp4#41"),
            Some(("videos/a/chunk-000/file-000.mp4", 41))
        );
    }
}
