//! `volt demo`: the whole product on the bundled simulated demos (or fresh ones). Each step is
//! one `volt` command, printed before it runs so that it can be repeated by hand: label with
//! SAIL (the VLM when an endpoint is given, DemoSpeedup when its proxy is to be trained),
//! compare every labelling with the ground-truth phases, resample by SAIL's labels, replay in
//! physics as recorded, at uniform ×4 (Demo-D) and by each labelling; then a summary table,
//! `report.md` and `report.json`, and the label editor served over the demos with every
//! labelling as a lane.

use std::path::PathBuf;
use std::sync::Arc;

use serde_json::Value;
use volt_core::agreement::compare;

use super::labels::read_labellings;
use super::prelude::*;
use crate::catalog::Catalog;
use volt_datasets::Dataset;

/// One replay plan of the comparison.
struct Row {
    name: String,
    /// `sim replay` arguments choosing the speed-up.
    speed: Vec<String>,
    /// The labels it follows, for the agreement columns.
    labels: Option<PathBuf>,
}

/// Runs `volt ARGS` here, printing the command first; a failing step stops the demo.
pub(crate) fn step(args: &[String], out: &mut dyn Write, err: &mut dyn Write) -> Result<(), CliError> {
    let _ = writeln!(out, "\n$ volt {}", args.join(" "));
    let _ = out.flush();
    let argv: Vec<String> = std::iter::once("volt".to_string()).chain(args.iter().cloned()).collect();
    match crate::cli::run(argv, out, err) {
        0 => Ok(()),
        code => Err(CliError::usage(format!("stopped: `volt {}` exited with {code}", args.join(" ")))),
    }
}

pub(crate) fn s(text: impl AsRef<str>) -> String {
    text.as_ref().to_string()
}

pub(crate) fn path(p: &Path) -> String {
    p.display().to_string()
}

/// Agreement of every episode's labels in `dir` with the ground truth in `truth`: (frame
/// accuracy over all frames, as `volt labels compare` counts it; mean IoU of maintain-speed over
/// the episodes where either labelling has some, 1 when none has).
pub(crate) fn agreement(dir: &Path, truth: &Path, err: &mut dyn Write) -> Result<(f64, f64), CliError> {
    let (theirs, truths) = (read_labellings(dir, err)?, read_labellings(truth, err)?);
    let (mut same_frames, mut frames, mut ious) = (0.0, 0, Vec::new());
    for (id, truth_labels) in &truths {
        let labels = theirs.get(id).ok_or_else(|| CliError::file(dir, format!("has no labels of episode {id}")))?;
        let a = compare(labels, truth_labels).map_err(|e| CliError::file(dir, format!("episode {id}: {e}")))?;
        same_frames += a.frame_accuracy * a.frames as f64;
        frames += a.frames;
        ious.extend(a.iou.get(&SegmentKind::MaintainSpeed).copied().flatten());
    }
    let accuracy = if frames > 0 { same_frames / frames as f64 } else { 1.0 };
    let iou = if ious.is_empty() { 1.0 } else { ious.iter().sum::<f64>() / ious.len() as f64 };
    Ok((accuracy, iou))
}

/// (successes, episodes, mean speed-up, mean tracking error mm) of a replay report.
pub(crate) fn replay_summary(report: &Path) -> Result<(usize, usize, f64, f64), CliError> {
    let value = volt_files::output::read_json(report)?;
    let replays = value["replays"].as_array().cloned().ok_or_else(|| {
        CliError::file(
            report,
            "has no \"replays\" list (not a `volt sim replay --report` file); delete it to replay again",
        )
    })?;
    if let Some(k) = replays.iter().position(|r| r["report"]["success"].as_bool().is_none()) {
        return Err(CliError::file(
            report,
            format!("replay {k} has no \"report\".\"success\"; delete the file to replay again"),
        ));
    }
    let n = replays.len().max(1) as f64;
    let successes = replays.iter().filter(|r| r["report"]["success"] == true).count();
    let speedup = replays
        .iter()
        .map(|r| r["source_duration_s"].as_f64().unwrap_or(0.0) / r["report"]["duration_s"].as_f64().unwrap_or(1.0))
        .sum::<f64>()
        / n;
    let tracking = replays.iter().map(|r| r["report"]["tcp_error_mean_mm"].as_f64().unwrap_or(0.0)).sum::<f64>() / n;
    Ok((successes, replays.len(), speedup, tracking))
}

/// `volt demo`.
pub(crate) fn run(args: &DemoArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let rates: Rates = args.rates.parse().map_err(|e| CliError::usage(format!("--rates {}: {e}", args.rates)))?;
    let o = &args.out;
    if o.exists() {
        std::fs::remove_dir_all(o).map_err(|e| CliError::file(o, format!("cannot replace: {e}")))?;
    }
    std::fs::create_dir_all(o).map_err(|e| CliError::file(o, format!("cannot create: {e}")))?;
    let data = if args.generate {
        let dir = o.join("demos");
        step(
            &[
                s("sim"),
                s("demos"),
                s("--task"),
                args.tasks.clone(),
                s("--n"),
                args.n.to_string(),
                s("--seed"),
                args.seed.to_string(),
                s("--out"),
                path(&dir),
                s("--force"),
            ],
            out,
            err,
        )?;
        dir
    } else {
        // The bundled demos as the repository names them when run from its root.
        let bundled = if Path::new("assets/demos/sim/sim.json").is_file() {
            PathBuf::from("assets/demos/sim")
        } else {
            PathBuf::from(BUNDLED_DEMOS)
        };
        let dir = args.data.clone().unwrap_or(bundled);
        if !dir.join("sim.json").is_file() {
            return Err(CliError::file(
                &dir,
                "is not a `volt sim demos` directory (no sim.json); give --data DIR or --generate",
            ));
        }
        dir
    };
    let truth = data.join("ground_truth");
    for dir in ["labels", "replays"] {
        std::fs::create_dir_all(o.join(dir))
            .map_err(|e| CliError::file(&o.join(dir), format!("cannot create: {e}")))?;
    }

    // Label.
    let labels_dir = |name: &str| o.join("labels").join(name);
    let mut labellers = vec![("sail", labels_dir("sail"))];
    step(&[s("label"), path(&data), s("--method"), s("sail"), s("--out"), path(&labels_dir("sail"))], out, err)?;
    if !args.endpoint.is_empty() {
        let mut call = vec![s("label"), path(&data), s("--method"), s("volt"), s("--out"), path(&labels_dir("volt"))];
        for endpoint in &args.endpoint {
            call.extend([s("--endpoint"), endpoint.clone()]);
        }
        call.extend([s("--model"), args.model.clone()]);
        step(&call, out, err)?;
        labellers.insert(0, ("volt", labels_dir("volt")));
    } else {
        let _ = writeln!(out, "\n(no --endpoint: the VLM labeller is left out; give a vLLM server to add its lane)");
    }
    if args.demospeedup_steps > 0 {
        // DemoSpeedup's proxy: a Normal Speed policy of the demos (the tasks may be mixed, so
        // the observation is the joints and the hand pose, no object poses).
        let proxy = o.join("proxy");
        let steps = args.demospeedup_steps.to_string();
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
    if args.no_serve {
        return Ok(0);
    }

    // The editor over the demos, every labelling a lane (the ground truth inside the data
    // folder is found by the catalog), human labels saved under OUT/human.
    let lanes: Vec<(String, PathBuf)> = labellers.iter().map(|(n, d)| (n.to_string(), d.clone())).collect();
    let human = o.join("human");
    let recording = RecordingArgs { rate: None, time: TimeBase::Log, topics: None, camera_role: None };
    if args.desktop {
        let app = AppArgs {
            paths: vec![data.clone()],
            lanes: LaneArgs { labels: lanes.iter().map(|(n, d)| format!("{n}={}", d.display())).collect(), human },
            recording,
        };
        crate::desktop::run(&app)?;
        return Ok(0);
    }
    let dataset = Dataset::open(&data, &recording.read_options()?)?;
    let catalog = Arc::new(Catalog::new(dataset, &data, lanes, human)?);
    super::serve::serve(catalog, &data, &args.listen, out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use volt_core::schema::{labels_file_name, Labels, Provenance, Segment};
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
