//! Checking labellings (`volt labels check`): label files, labels directories, raw VLM replies
//! and saved responses read through the normaliser, their repairs reported, the normalised
//! files written on request (all read before anything is written).

use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::json;
use volt_core::labels::normalize::{NormalizeOptions, Normalized};
use volt_core::labels::schema::{labels_file_name, Labels};
use volt_core::labels::timecode::format_timecode;
use volt_files::output::write_atomic;

use crate::labels_input::{file_name_warning, label_files, load, print_warnings, InputKind, ReplyOptions};
use crate::DatasetError;

/// What `volt labels check` checks.
#[derive(Clone, Debug)]
pub struct CheckSpec {
    /// A label file, a labels directory, a raw VLM reply or a saved response.
    pub file: PathBuf,
    pub options: ReplyOptions,
    /// Apply the slow-down margin and minimum maintain-speed length to label files too.
    pub repair_label_files: bool,
    /// Where the normalised labels go (a directory, for a labels directory).
    pub fix: Option<PathBuf>,
    /// Report as JSON on `out`.
    pub json: bool,
}

/// Reads a label file or a reply with `options`; with `repair_label_files`, label files get
/// the requested slow-down margin and minimum maintain-speed length too.
pub fn load_repaired(
    path: &Path,
    options: &ReplyOptions,
    repair_label_files: bool,
) -> Result<(Normalized<Labels>, InputKind), DatasetError> {
    let (mut loaded, kind) = load(path, options, &volt_files::now_rfc3339())?;
    if kind == InputKind::LabelFile && repair_label_files {
        // Label files were read strictly; apply the requested margin and minimum as well.
        let strict = NormalizeOptions { gap_tolerance_s: 0.0, ..options.normalize.clone() };
        let repaired = loaded.labels.renormalized(&strict).map_err(|e| DatasetError::file(path, e.to_string()))?;
        loaded.labels = repaired.labels;
        loaded.warnings.extend(repaired.warnings);
    }
    Ok((loaded, kind))
}

/// Checks every input, writes the fixes asked for, reports on `out` (warnings on `err`);
/// true when every input was clean.
pub fn check_labels(spec: &CheckSpec, out: &mut dyn Write, err: &mut dyn Write) -> Result<bool, DatasetError> {
    // A directory is checked file by file; all are read before anything is written.
    let (files, fix_dir) = if spec.file.is_dir() {
        if let Some(dir) = spec.fix.as_ref().filter(|d| !d.is_dir()) {
            return Err(DatasetError::file(
                dir,
                "is not a directory; with a labels directory, --fix names a directory",
            ));
        }
        (label_files(&spec.file)?, true)
    } else {
        (vec![spec.file.clone()], false)
    };
    let mut checked = Vec::with_capacity(files.len());
    for path in files {
        let (mut loaded, kind) = load_repaired(&path, &spec.options, spec.repair_label_files)?;
        if kind == InputKind::LabelFile {
            loaded.warnings.extend(file_name_warning(&path, &loaded.labels));
        }
        checked.push((path, loaded, kind));
    }
    let mut reports = Vec::new();
    let mut all_clean = true;
    for (path, loaded, kind) in &checked {
        let labels = &loaded.labels;
        let target = match &spec.fix {
            Some(dir) if fix_dir => {
                Some(dir.join(labels_file_name(&labels.episode_id).map_err(|e| DatasetError::file(path, e))?))
            }
            other => other.clone(),
        };
        if let Some(target) = &target {
            write_atomic(target, labels.to_json().as_bytes())?;
        }
        let clean = loaded.warnings.is_empty();
        all_clean &= clean;
        if spec.json {
            reports.push(json!({
                "file": path.display().to_string(),
                "input": kind.as_str(),
                "clean": clean,
                "episode_id": labels.episode_id,
                "segments": labels.segments.len(),
                "warnings": loaded.warnings,
                "fixed": target.as_ref().map(|p| p.display().to_string()),
            }));
            continue;
        }
        print_warnings(err, path, &loaded.warnings);
        let _ = writeln!(
            out,
            "{}: {} ({}): episode {}, {} segments over {} frames ({} at {} fps), {} repairs{}",
            if clean { "ok" } else { "needs repair" },
            path.display(),
            kind.as_str(),
            labels.episode_id,
            labels.segments.len(),
            labels.frame_count,
            format_timecode(labels.duration_s()),
            labels.fps,
            loaded.warnings.len(),
            match &target {
                Some(target) => format!("; normalised labels written to {}", target.display()),
                None if !clean => "; --fix OUT writes the repaired file".to_string(),
                None => String::new(),
            }
        );
    }
    if spec.json {
        let value = if fix_dir { serde_json::Value::Array(reports) } else { reports.remove(0) };
        let _ = writeln!(out, "{}", serde_json::to_string_pretty(&value).expect("report serialises"));
    }
    Ok(all_clean)
}
