//! `volt demo`'s steps on simulated demos: label with SAIL (the VLM when an endpoint is
//! given, DemoSpeedup when its proxy is to be trained), compare every labelling with the
//! ground-truth phases, resample by SAIL's labels, replay in physics as recorded, at uniform
//! ×4 (Demo-D) and by each labelling; then a summary table, `report.md` and `report.json`.
//! Each step is one `volt` command, printed before it runs so that it can be repeated by hand.

use std::io::Write;
use std::path::PathBuf;

use serde_json::{json, Value};
use volt_core::resample::Rates;
use volt_files::output::{write_atomic, write_json_atomic};

use crate::steps::{agreement, path, replay_summary, s, Runner};
use crate::BenchError;

/// One replay plan of the comparison.
struct Row {
    name: String,
    /// `sim replay` arguments choosing the speed-up.
    speed: Vec<String>,
    /// The labels it follows, for the agreement columns.
    labels: Option<PathBuf>,
}

/// What the demo runs on.
#[derive(Clone, Debug)]
pub enum DemoData {
    /// A `volt sim demos` directory.
    Dir(PathBuf),
    /// Fresh demos: the tasks (comma-separated), demos per task, the first seed.
    Generate { tasks: String, demos_per_task: usize, first_seed: u64 },
}

/// What `volt demo` runs.
#[derive(Clone, Debug)]
pub struct DemoSpec {
    pub data: DemoData,
    /// vLLM servers for the VOLT labeller (none: its lane is left out).
    pub endpoints: Vec<String>,
    pub model: String,
    /// Training steps of DemoSpeedup's proxy policy (0: its lane is left out).
    pub demospeedup_steps: u64,
    pub rates: Rates,
    /// Where labels, resampled data, replay reports and the report go (replaced).
    pub out: PathBuf,
}

/// What the demo produced: the demos it ran on and each labelling's directory.
pub struct DemoOutcome {
    pub data: PathBuf,
    pub labellers: Vec<(String, PathBuf)>,
}

/// Runs the demo's steps through `run`, each printed before it runs, then writes the summary
/// (`report.md`, `report.json`) and prints it on `out`.
pub fn run_demo(
    spec: &DemoSpec,
    run: Runner,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<DemoOutcome, BenchError> {
    let step = |args: &[String], out: &mut dyn Write, err: &mut dyn Write| crate::steps::step(run, args, out, err);
    let rates = spec.rates;
    let o = &spec.out;
    if o.exists() {
        std::fs::remove_dir_all(o).map_err(|e| BenchError::file(o, format!("cannot replace: {e}")))?;
    }
    std::fs::create_dir_all(o).map_err(|e| BenchError::file(o, format!("cannot create: {e}")))?;
    let data = match &spec.data {
        DemoData::Generate { tasks, demos_per_task, first_seed } => {
            let dir = o.join("demos");
            step(
                &[
                    s("sim"),
                    s("demos"),
                    s("--task"),
                    tasks.clone(),
                    s("--n"),
                    demos_per_task.to_string(),
                    s("--seed"),
                    first_seed.to_string(),
                    s("--out"),
                    path(&dir),
                    s("--force"),
                ],
                out,
                err,
            )?;
            dir
        }
        DemoData::Dir(dir) if !dir.join("sim.json").is_file() => {
            return Err(BenchError::file(
                dir,
                "is not a `volt sim demos` directory (no sim.json); give --data DIR or --generate",
            ))
        }
        DemoData::Dir(dir) => dir.clone(),
    };
    let truth = data.join("ground_truth");
    for dir in ["labels", "replays"] {
        std::fs::create_dir_all(o.join(dir))
            .map_err(|e| BenchError::file(&o.join(dir), format!("cannot create: {e}")))?;
    }

    // Label.
    let labels_dir = |name: &str| o.join("labels").join(name);
    let mut labellers = vec![("sail", labels_dir("sail"))];
    step(&[s("label"), path(&data), s("--method"), s("sail"), s("--out"), path(&labels_dir("sail"))], out, err)?;
    if !spec.endpoints.is_empty() {
        let mut call = vec![s("label"), path(&data), s("--method"), s("volt"), s("--out"), path(&labels_dir("volt"))];
        for endpoint in &spec.endpoints {
            call.extend([s("--endpoint"), endpoint.clone()]);
        }
        call.extend([s("--model"), spec.model.clone()]);
        step(&call, out, err)?;
        labellers.insert(0, ("volt", labels_dir("volt")));
    } else {
        let _ = writeln!(out, "\n(no --endpoint: the VLM labeller is left out; give a vLLM server to add its lane)");
    }
    if spec.demospeedup_steps > 0 {
        // DemoSpeedup's proxy: a Normal Speed policy of the demos (the tasks may be mixed, so
        // the observation is the joints and the hand pose, no object poses).
        let proxy = o.join("proxy");
        let steps = spec.demospeedup_steps.to_string();
        let train =
            ["train", &path(&data), "--out", &path(&proxy), "--preset", "cpu", "--steps", &steps, "--hand-pose"];
        step(&train.map(s), out, err)?;
        let policy = path(&proxy.join("policy.onnx"));
        step(&["export", &path(&proxy), "--onnx", &policy].map(s), out, err)?;
        let dir = labels_dir("demospeedup");
        let label = [
            "label",
            &path(&data),
            "--method",
            "demospeedup",
            "--policy",
            &policy,
            "--query-every",
            "4",
            "--out",
            &path(&dir),
        ];
        step(&label.map(s), out, err)?;
        labellers.push(("demospeedup", dir));
    }
    for (_, dir) in &labellers {
        step(&[s("labels"), s("compare"), path(dir), path(&truth)], out, err)?;
    }

    // Resample by SAIL's labels, as a trainer would read them.
    step(
        &[
            s("resample"),
            path(&data),
            s("--labels"),
            path(&labels_dir("sail")),
            s("--rates"),
            rates.to_string(),
            s("--out"),
            path(&o.join("resampled_sail")),
        ],
        out,
        err,
    )?;

    // Replay every plan in physics.
    let mut rows = vec![
        Row { name: s("as recorded (×1)"), speed: vec![], labels: None },
        Row { name: s("Demo-D uniform ×4"), speed: vec![s("--uniform"), s("4")], labels: None },
    ];
    for (name, dir) in &labellers {
        rows.push(Row {
            name: s(name),
            speed: vec![s("--labels"), path(dir), s("--rates"), rates.to_string()],
            labels: Some(dir.clone()),
        });
    }
    rows.push(Row {
        name: s("ground truth"),
        speed: vec![s("--labels"), path(&truth), s("--rates"), rates.to_string()],
        labels: Some(truth.clone()),
    });
    let mut table = Vec::new();
    for (k, row) in rows.iter().enumerate() {
        let report = o.join("replays").join(format!("{k}.json"));
        let mut call = vec![s("sim"), s("replay"), path(&data)];
        call.extend(row.speed.iter().cloned());
        call.extend([s("--report"), path(&report)]);
        step(&call, out, err)?;
        let (successes, episodes, speedup, tracking_mm) = replay_summary(&report)?;
        let agreement = row.labels.as_ref().map(|dir| agreement(dir, &truth, err)).transpose()?;
        table.push(json!({
            "plan": row.name, "successes": successes, "episodes": episodes, "speedup": speedup,
            "tcp_error_mean_mm": tracking_mm,
            "frame_accuracy": agreement.map(|a| a.0), "iou_maintain": agreement.map(|a| a.1),
            "report": path(&report),
        }));
    }

    // The summary, printed and written.
    let mut md = format!(
        "# VOLT demo\n\nData: `{}` · rates {rates} · {} episodes.\n\n| plan | success | speed-up | tracking error | frame accuracy vs ground truth | IoU maintain-speed |\n|---|---|---|---|---|---|\n",
        data.display(),
        table.first().and_then(|r| r["episodes"].as_u64()).unwrap_or(0)
    );
    let _ = writeln!(
        out,
        "\n{:<20} {:>8} {:>9} {:>10} {:>9} {:>9}",
        "plan", "success", "speed-up", "tcp error", "accuracy", "IoU(M)"
    );
    let pct = |v: &Value| v.as_f64().map_or("–".to_string(), |x| format!("{:.1} %", x * 100.0));
    let two = |v: &Value| v.as_f64().map_or("–".to_string(), |x| format!("{x:.2}"));
    for r in &table {
        let success = format!("{}/{}", r["successes"], r["episodes"]);
        let speedup = format!("×{:.2}", r["speedup"].as_f64().unwrap_or(0.0));
        let tracking = format!("{:.1} mm", r["tcp_error_mean_mm"].as_f64().unwrap_or(0.0));
        let (accuracy, iou) = (pct(&r["frame_accuracy"]), two(&r["iou_maintain"]));
        let plan = r["plan"].as_str().unwrap_or("");
        let _ = writeln!(out, "{plan:<20} {success:>8} {speedup:>9} {tracking:>10} {accuracy:>9} {iou:>9}");
        md.push_str(&format!("| {plan} | {success} | {speedup} | {tracking} | {accuracy} | {iou} |\n"));
    }
    md.push_str(
        "\nSpeed-up: source duration over replayed duration (mean over episodes). Tracking error: mean distance between the commanded and the reached end-effector position during replay. Agreement: mean over episodes of the labels against the ground-truth phases that the demonstrator recorded.\n",
    );
    write_atomic(&o.join("report.md"), md.as_bytes())?;
    write_json_atomic(&o.join("report.json"), &json!({"data": path(&data), "rates": rates, "plans": table}))?;
    let _ = writeln!(out, "\nreport: {} (and report.json)", o.join("report.md").display());
    let labellers = labellers.into_iter().map(|(n, d)| (n.to_string(), d)).collect();
    Ok(DemoOutcome { data, labellers })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;
    use volt_core::labels::schema::{labels_file_name, Labels, Provenance, Segment, SegmentKind};
    use SegmentKind::{MaintainSpeed as M, SpeedUp as S};

    fn write_labels(dir: &Path, id: &str, spans: &[(u64, u64, SegmentKind)]) {
        let segments = spans
            .iter()
            .map(|&(start_frame, end_frame, kind)| Segment {
                start_frame,
                end_frame,
                kind,
                subtask: String::new(),
                reasoning: String::new(),
            })
            .collect();
        let labels = Labels {
            episode_id: id.into(),
            fps: 20.0,
            frame_count: spans.last().unwrap().1 + 1,
            segments,
            provenance: Provenance::new("test", "0", "now"),
        };
        std::fs::write(dir.join(labels_file_name(id).unwrap()), labels.to_json()).unwrap();
    }

    #[test]
    fn agreement_counts_every_frame_and_the_episodes_that_have_maintain_speed() {
        let (theirs, truth) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        // 100 frames, all speed-up in both; 10 frames maintain-speed labelled speed-up.
        write_labels(theirs.path(), "long", &[(0, 99, S)]);
        write_labels(truth.path(), "long", &[(0, 99, S)]);
        write_labels(theirs.path(), "short", &[(0, 9, S)]);
        write_labels(truth.path(), "short", &[(0, 9, M)]);
        let (accuracy, iou) = agreement(theirs.path(), truth.path(), &mut Vec::new()).unwrap();
        assert!((accuracy - 100.0 / 110.0).abs() < 1e-12, "{accuracy}");
        assert_eq!(iou, 0.0, "the one episode with maintain-speed misses it all");
        assert_eq!(agreement(truth.path(), truth.path(), &mut Vec::new()).unwrap(), (1.0, 1.0));
    }
}
