//! The comparison's results as committed cells: one small JSON file per task, row and training
//! seed (`<cells>/<task>/<row>-seed<k>.json`) holding every evaluation rollout, the training's
//! facts and the hash of the configuration that made it. Only the bench writes cells; a rerun
//! skips a cell whose configuration is unchanged, and the report is rendered from the cells.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use sha2::{Digest, Sha256};
use volt_core::sim::tasks::TaskKind;
use volt_policy::deploy::ActionDStart;

use crate::rollouts::Evaluated;
use crate::rows::{Row, TUNED_TOLERANCE};
use crate::{BenchError, BenchSpec};

/// The cell files' format.
pub const CELL_FORMAT: &str = "volt-bench-cell/1";

/// Bumped whenever the code changes what a cell's training or rollouts would give (the
/// trainer, the policy, the deployment loop, the simulator, the labellers), so that every
/// older cell is marked as of another configuration and run again.
pub const CELL_CODE_VERSION: u32 = 1;

/// Where the cells live by default, from the repository's root.
pub const DEFAULT_CELLS_DIR: &str = "docs/results/comparison/cells";

/// One evaluation rollout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellRollout {
    pub scene_seed: u64,
    pub success: bool,
    pub completion_time_s: Option<f64>,
    /// Why it failed (`volt deploy`'s failure cause).
    pub failure: Option<String>,
}

/// What trained the cell's policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellTraining {
    pub preset: String,
    pub steps: u64,
    pub action_space: String,
    /// The engine that ran it (`fused`, `burn`; "unknown" for a run trained before the bench
    /// kept its report) and how long its last invocation took.
    pub backend: String,
    pub time_s: Option<f64>,
    /// The resampling (`--uniform N`, `--labels … --rates …`), none for Normal Speed.
    pub resampling: Value,
    /// SHA-256 of the final model (`model.bpk`, whose header differs between identical runs),
    /// of its ONNX export (`policy.onnx`: the same weights give the same file), and of the
    /// training data (demos and labels).
    pub checkpoint_sha256: String,
    pub policy_sha256: String,
    pub dataset_sha256: String,
    pub labels_sha256: Option<String>,
}

/// The cell of one task, row and training seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub format: String,
    pub task: String,
    /// The row's `--rows` key and its name in the table.
    pub row: String,
    pub row_name: String,
    pub training_seed: usize,
    /// SHA-256 of `config`, the canonical JSON of everything that changes the result.
    pub config_hash: String,
    pub config: Value,
    /// The `volt` checkout that ran it (`git rev-parse HEAD`, "unknown" outside a checkout).
    pub volt_commit: String,
    pub created_at: String,
    pub training: CellTraining,
    /// The labels' agreement with the ground-truth phases: (frame accuracy, IoU of maintain-speed).
    pub labels_agreement: Option<(f64, f64)>,
    /// The chunk smoothing width and EAG guidance weight the rollouts ran at, and the
    /// validation that chose them (cells from before the weight was recorded ran at the default).
    pub smooth_sigma: f64,
    #[serde(default = "default_guidance")]
    pub guidance: f64,
    pub validation: Value,
    pub rollouts: Vec<CellRollout>,
    /// Totals, checked against the rollouts whenever a cell is read.
    pub successes: usize,
    pub rollout_count: usize,
}

/// What every cell of a task in a run shares and that changes a result: the code's version,
/// the training preset, steps, action space and device, the demos, the deployment's settings,
/// the scenes and the simulator's settings.
pub fn run_config(args: &BenchSpec, task: TaskKind) -> Value {
    use crate::rollouts::{executions, FIRST_ROLLOUT_SEED, FIRST_VALIDATION_SEED, INFERENCE_DELAY_STEPS};
    let (steps, action_space) = crate::rows::task_training(args, task);
    json!({
        "code_version": CELL_CODE_VERSION,
        "volt_version": env!("CARGO_PKG_VERSION"),
        "preset": args.preset,
        // The steps and action space this task's policies train with (`--steps`, or the
        // preset's per-task ones).
        "steps": steps,
        "action_space": action_space.map(|space| space.name()),
        "device": args.device,
        "demos": {"count": args.demos, "first_seed": crate::plan::FIRST_DEMO_SEED},
        "deploy": {
            "max_steps": args.max_steps(task),
            "smooth_sigma": args.smooth_sigma,
            "blend_steps": args.blend_steps,
            "guidance": args.guidance,
            "inference_delay_steps": INFERENCE_DELAY_STEPS,
        },
        "scenes": {
            "first_evaluation_seed": FIRST_ROLLOUT_SEED,
            "rollouts": args.rollouts,
            "first_validation_seed": FIRST_VALIDATION_SEED,
            "validation_rollouts": if executions(args).len() > 1 { args.validation_rollouts } else { 0 },
        },
        "sim": volt_core::sim::scene::SimConfig::default(),
    })
}

fn default_guidance() -> f64 {
    crate::rollouts::DEFAULT_GUIDANCE
}

/// The SHA-256 of a configuration: of its JSON with object keys sorted.
pub fn config_hash(config: &Value) -> String {
    // serde_json's maps keep their keys sorted, so the text is canonical.
    hex(&Sha256::digest(config.to_string().as_bytes()))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The SHA-256 of a file (as `sha256sum` prints it), or of a directory's files: of each file's
/// path below it (sorted), length and contents in turn.
pub fn sha256_of(path: &Path) -> Result<String, BenchError> {
    if path.is_file() {
        let bytes = std::fs::read(path).map_err(|e| BenchError::file(path, e))?;
        return Ok(hex(&Sha256::digest(&bytes)));
    }
    let mut files = Vec::new();
    collect_files(path, path, &mut files)?;
    files.sort();
    let mut hasher = Sha256::new();
    for (relative, file) in files {
        let bytes = std::fs::read(&file).map_err(|e| BenchError::file(&file, e))?;
        hasher.update(relative.as_bytes());
        hasher.update((bytes.len() as u64).to_le_bytes());
        hasher.update(&bytes);
    }
    Ok(hex(&hasher.finalize()))
}

fn collect_files(root: &Path, path: &Path, files: &mut Vec<(String, PathBuf)>) -> Result<(), BenchError> {
    if path.is_file() {
        let relative = path.strip_prefix(root).unwrap_or(path).to_string_lossy().to_string();
        files.push((relative, path.to_path_buf()));
        return Ok(());
    }
    let entries = std::fs::read_dir(path).map_err(|e| BenchError::file(path, e))?;
    for entry in entries {
        let entry = entry.map_err(|e| BenchError::file(path, e))?;
        collect_files(root, &entry.path(), files)?;
    }
    Ok(())
}

/// The file of a cell.
pub fn cell_path(cells: &Path, task: &str, row: &str, seed: usize) -> PathBuf {
    cells.join(task).join(format!("{row}-seed{seed}.json"))
}

/// The rollouts of an evaluation, as a cell keeps them: scene seed, success, time, failure.
pub fn cell_rollouts(report: &[Value]) -> Vec<CellRollout> {
    report
        .iter()
        .map(|r| CellRollout {
            scene_seed: r["seed"].as_u64().unwrap_or(0),
            success: r["success"] == true,
            completion_time_s: r["completion_time_s"].as_f64(),
            failure: r["failure"].as_str().map(str::to_string),
        })
        .collect()
}

impl Cell {
    /// The EAG weight its rollouts were guided with: none for an Action-D row's, whose thinned
    /// chunks run unguided whatever weight the deployment names.
    pub fn guidance_applied(&self) -> Option<f64> {
        self.config["row"]["action_d"].is_null().then_some(self.guidance)
    }

    /// The cell's rollouts as the table's statistics take them.
    pub fn evaluated(&self) -> Evaluated {
        Evaluated {
            successes: self.successes,
            rollouts: self.rollout_count,
            times_s: self.rollouts.iter().filter_map(|r| r.completion_time_s).collect(),
            failures: self
                .rollouts
                .iter()
                .filter(|r| !r.success)
                .map(|r| r.failure.clone().unwrap_or_else(|| "not recorded".into()))
                .collect(),
        }
    }

    /// Writes the cell (whole, or not at all).
    pub fn write(&self, cells: &Path) -> Result<PathBuf, BenchError> {
        let path = cell_path(cells, &self.task, &self.row, self.training_seed);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| BenchError::file(dir, e))?;
        }
        let text = serde_json::to_string_pretty(self).expect("a cell serialises") + "\n";
        volt_files::output::write_atomic(&path, text.as_bytes())?;
        Ok(path)
    }

    /// Reads a cell and checks it: its format, its hash against its configuration, and its
    /// totals against its rollouts.
    pub fn read(path: &Path) -> Result<Cell, BenchError> {
        let value = volt_files::output::read_json(path)?;
        let cell: Cell = serde_json::from_value(value)
            .map_err(|e| BenchError::file(path, format!("is not a bench cell ({CELL_FORMAT}): {e}")))?;
        if cell.format != CELL_FORMAT {
            return Err(BenchError::file(path, format!("format {:?}, expected {CELL_FORMAT:?}", cell.format)));
        }
        if config_hash(&cell.config) != cell.config_hash {
            return Err(BenchError::file(path, "config_hash does not match its config; the cell was edited by hand"));
        }
        let successes = cell.rollouts.iter().filter(|r| r.success).count();
        if successes != cell.successes || cell.rollouts.len() != cell.rollout_count {
            return Err(BenchError::file(
                path,
                format!(
                    "totals ({} of {}) do not match its rollouts ({successes} of {}); delete the cell to run it again",
                    cell.successes,
                    cell.rollout_count,
                    cell.rollouts.len()
                ),
            ));
        }
        Ok(cell)
    }
}

/// Whether the cell of `task`, `row`, `seed` is committed at the configuration `hash` (a
/// missing cell, or one of another configuration, is not).
pub fn is_current(cells: &Path, task: &str, row: &str, seed: usize, hash: &str) -> Result<bool, BenchError> {
    let path = cell_path(cells, task, row, seed);
    Ok(path.is_file() && Cell::read(&path)?.config_hash == hash)
}

/// Every cell of a task, by row key and seed.
pub fn task_cells(cells: &Path, task: &str) -> Result<BTreeMap<(String, usize), Cell>, BenchError> {
    let dir = cells.join(task);
    let mut found = BTreeMap::new();
    let Ok(entries) = std::fs::read_dir(&dir) else { return Ok(found) };
    for entry in entries {
        let path = entry.map_err(|e| BenchError::file(&dir, e))?.path();
        if path.extension().is_some_and(|e| e == "json") {
            let cell = Cell::read(&path)?;
            found.insert((cell.row.clone(), cell.training_seed), cell);
        }
    }
    Ok(found)
}

/// The commit of the `volt` checkout in the working directory, or "unknown".
pub fn volt_commit() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// The SHA-256 of a labelling's segments (each episode's id and its segments' frames and
/// kinds, by episode id), leaving out provenance and reasoning: the same labels give the same
/// digest on any machine and at any time.
pub fn labels_digest(dir: &Path, err: &mut dyn Write) -> Result<String, BenchError> {
    let labellings = volt_datasets::labels_input::read_labellings(dir, err)?;
    let mut hasher = Sha256::new();
    for (id, labels) in &labellings {
        hasher.update(id.as_bytes());
        for s in &labels.segments {
            hasher.update(format!(";{}-{}-{}", s.start_frame, s.end_frame, s.kind.as_str()).as_bytes());
        }
        hasher.update(b"\n");
    }
    Ok(hex(&hasher.finalize()))
}

/// What makes a row's cells what they are, beside the run's settings: the task, the row, its
/// resampling (a labels directory by its name) and the digest of the labels it trains on
/// (DemoSpeedup's follow from its proxy, the Normal Speed policy; the VLM's from the model);
/// for a tuned row its candidates' resampling, the validation scenes and the tolerance that
/// choose among them.
pub fn row_config(task: TaskKind, row: &Row, args: &BenchSpec, err: &mut dyn Write) -> Result<Value, BenchError> {
    let resampling = |row: &Row| -> Vec<String> {
        row.train
            .iter()
            .map(|a| match Path::new(a).file_name() {
                Some(name) if a.contains(std::path::MAIN_SEPARATOR) => name.to_string_lossy().to_string(),
                _ => a.clone(),
            })
            .collect()
    };
    let trained_labels = row.train_labels().or_else(|| row.candidates.first().and_then(Row::train_labels));
    let labels = match trained_labels {
        Some(dir) if row.key != "demospeedup" && dir.is_dir() => Some(labels_digest(&dir, err)?),
        _ => None,
    };
    let mut config = json!({
        "task": task.name(), "key": row.key, "name": row.name, "resampling": resampling(row),
        "action_d": row.action_d_of.as_ref().map(|(_, n, _)| n), "labels_digest": labels,
    });
    // Action-D from a_1 says so; from the window's start (the first Action-D rows) it says nothing.
    if let Some((_, _, start @ ActionDStart::Current)) = &row.action_d_of {
        config["action_d_start"] = json!(start);
    }
    if !row.candidates.is_empty() {
        config["candidates"] = json!(row.candidates.iter().map(resampling).collect::<Vec<_>>());
        config["validation_rollouts"] = json!(args.validation_rollouts);
        config["tolerance"] = json!(TUNED_TOLERANCE);
    }
    Ok(config)
}

/// The training facts of a cell: the run's spec and report, the hashes of its model and data.
pub fn cell_training(
    args: &BenchSpec,
    row: &Row,
    run: &Path,
    demos: &Path,
    labels: Option<&Path>,
) -> Result<CellTraining, BenchError> {
    let spec = volt_policy::train::read_spec(run)?;
    let report = volt_files::output::read_json(&run.join(crate::training::TRAIN_REPORT)).ok();
    Ok(CellTraining {
        preset: args.preset.clone(),
        steps: spec.total_steps,
        action_space: spec.action_space.name().to_string(),
        backend: report.as_ref().and_then(|r| r["backend"].as_str()).unwrap_or("unknown").to_string(),
        time_s: report.as_ref().and_then(|r| r["seconds"].as_f64()),
        resampling: json!(row.train.iter().map(|a| a.to_string()).collect::<Vec<_>>()),
        checkpoint_sha256: sha256_of(&run.join(volt_policy::train::FINAL_MODEL))?,
        policy_sha256: sha256_of(&run.join("policy.onnx"))?,
        dataset_sha256: sha256_of(demos)?,
        labels_sha256: labels.filter(|dir| dir.is_dir()).map(sha256_of).transpose()?,
    })
}
