//! The demo directories `volt sim demos` writes: one ROS 2 MCAP file per episode
//! (`<task>-<seed>.mcap`), `ground_truth/<id>.labels.json`, and `sim.json` naming the
//! simulator settings, the cameras and each episode's task, seed and object layout. Reading
//! one back checks every layout against what its task needs.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;
use volt_core::episode::Episode;
use volt_core::sim::tasks::Layout;
use volt_core::sim::view::CameraSpec;

use crate::mcap_read::{ReadOptions, TimeBase};
use crate::{Dataset, DatasetError};

/// The file naming the tasks, seeds and layouts of a demo directory.
pub const SIM_FILE: &str = "sim.json";
/// Where a demo directory keeps its ground-truth labels.
pub const GROUND_TRUTH_DIR: &str = "ground_truth";

/// A demo directory read back: its episodes with their layouts.
pub struct DemoDir {
    pub episodes: Vec<(Episode, Layout)>,
    /// The simulation settings `sim.json` says the demos were recorded with.
    pub recorded_settings: Value,
}

/// The object layout of each episode of a demo directory, from its `sim.json`, checked
/// against what the episode's task needs.
pub fn read_layouts(path: &Path) -> Result<BTreeMap<String, Layout>, DatasetError> {
    let (sim_file, sim) = read_sim_file(path)?;
    layouts_in(&sim_file, &sim)
}

/// A demo directory's `sim.json`: its path and contents.
fn read_sim_file(path: &Path) -> Result<(std::path::PathBuf, Value), DatasetError> {
    let sim_file = path.join(SIM_FILE);
    if !sim_file.is_file() {
        return Err(DatasetError::file(
            path,
            format!("has no {SIM_FILE}: give a directory written by `volt sim demos`"),
        ));
    }
    let sim = volt_files::output::read_json(&sim_file)?;
    Ok((sim_file, sim))
}

/// The layouts of the `sim.json` read from `sim_file` (named in errors).
fn layouts_in(sim_file: &Path, sim: &Value) -> Result<BTreeMap<String, Layout>, DatasetError> {
    let mut layouts: BTreeMap<String, Layout> = BTreeMap::new();
    let entries = sim["episodes"].as_array().ok_or_else(|| {
        DatasetError::file(sim_file, "has no \"episodes\" list; record the demos again with `volt sim demos`")
    })?;
    for entry in entries {
        let id = entry["id"].as_str().ok_or_else(|| DatasetError::file(sim_file, "an episode has no \"id\""))?;
        let layout: Layout = serde_json::from_value(entry["layout"].clone())
            .map_err(|e| DatasetError::file(sim_file, format!("episode {id}: field \"layout\": {e}")))?;
        // The success predicates look objects up by name: a layout must have its task's.
        let wanted: Vec<String> =
            volt_core::sim::tasks::layout(layout.task, layout.seed).objects.into_iter().map(|o| o.name).collect();
        let named: Vec<&str> = layout.objects.iter().map(|o| o.name.as_str()).collect();
        if let Some(missing) = wanted.iter().find(|w| !named.contains(&w.as_str())) {
            return Err(DatasetError::file(
                sim_file,
                format!(
                    "episode {id}: field \"layout\" has no object \"{missing}\", which a {} layout needs",
                    layout.task.name()
                ),
            ));
        }
        layouts.insert(id.to_string(), layout);
    }
    Ok(layouts)
}

/// The cameras a demo directory's `sim.json` says its demos were recorded with.
pub fn read_cameras(path: &Path) -> Result<Vec<CameraSpec>, DatasetError> {
    let sim_file = path.join(SIM_FILE);
    let sim = volt_files::output::read_json(&sim_file)?;
    serde_json::from_value(sim["cameras"].clone())
        .map_err(|e| DatasetError::file(&sim_file, format!("field \"cameras\": {e}")))
}

/// A demo directory's episodes with their layouts, and the settings it was recorded with.
pub fn read_demo_dir(path: &Path) -> Result<DemoDir, DatasetError> {
    let (sim_file, sim) = read_sim_file(path)?;
    let layouts = layouts_in(&sim_file, &sim)?;
    let options = ReadOptions { rate_hz: Some(20.0), time_base: TimeBase::Log, overrides: Default::default() };
    let dataset = Dataset::open(path, &options)?;
    let mut episodes = Vec::new();
    for episode in dataset.episodes() {
        let layout = layouts.get(&episode.id).ok_or_else(|| {
            DatasetError::file(
                &sim_file,
                format!("says nothing of episode {} (was the directory changed by hand?)", episode.id),
            )
        })?;
        episodes.push((episode.clone(), layout.clone()));
    }
    Ok(DemoDir { episodes, recorded_settings: sim["sim"].clone() })
}
