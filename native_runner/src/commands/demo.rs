//! `volt demo`: the whole product on the bundled simulated demos (or fresh ones). Each step is
//! one `volt` command, printed before it runs so that it can be repeated by hand: label with
//! SAIL (the VLM when an endpoint is given, DemoSpeedup when its proxy is to be trained),
//! compare every labelling with the ground-truth phases, resample by SAIL's labels, replay in
//! physics as recorded, at uniform ×4 (Demo-D) and by each labelling; then a summary table,
//! `report.md` and `report.json`, and the label editor served over the demos with every
//! labelling as a lane.

use clap::Args;
use std::path::PathBuf;
use std::sync::Arc;

use serde_json::Value;

use super::app::AppArgs;
use super::dataset::RecordingArgs;
use super::prelude::*;
use super::serve::{LaneArgs, ListenArgs};
use volt_bench::steps::{agreement, path, replay_summary, s, step as run_step, Runner};
use volt_datasets::mcap_read::TimeBase;
use volt_datasets::Dataset;
use volt_serve::catalog::Catalog;

/// The bundled simulated demos (four tasks with front and wrist cameras).
pub const BUNDLED_DEMOS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/demos/sim");

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// A `volt sim demos` directory to run on (default: the bundled demos).
    #[arg(long, conflicts_with = "generate")]
    pub data: Option<PathBuf>,
    /// Record fresh simulated demos instead (see --tasks, --n, --seed).
    #[arg(long)]
    pub generate: bool,
    /// With --generate: the tasks, comma-separated.
    #[arg(long, default_value = "pick-and-place,push-cup,tower-transfer,plug-insertion")]
    pub tasks: String,
    /// With --generate: demos per task.
    #[arg(long, default_value_t = 2)]
    pub n: usize,
    /// With --generate: the first seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A vLLM server (OpenAI-compatible) for the VOLT labeller; repeat for more. Without one
    /// the VLM lane is left out.
    #[arg(long, value_name = "URL")]
    pub endpoint: Vec<String>,
    /// The model the server serves.
    #[arg(long, default_value = "Qwen/Qwen3-VL-32B-Instruct-FP8")]
    pub model: String,
    /// Add DemoSpeedup's lane: train its proxy, a Normal Speed policy (`cpu` preset, the joints
    /// and the hand pose), for this many steps, export it and label with it (queried every 4th
    /// step). 0: left out. The proxy's entropy means something after a few thousand steps
    /// (training runs at 120–160 samples/s per core here: 3000 steps of 64 take 20–27 min);
    /// fewer only show the steps.
    #[arg(long, default_value_t = 0)]
    pub demospeedup_steps: u64,
    /// Rates of the resampling and the replays.
    #[arg(long, default_value = "speed-up=4,maintain-speed=2")]
    pub rates: Rates,
    /// Where labels, resampled data, replay reports and report.md go (replaced).
    #[arg(long, default_value = "volt-demo")]
    pub out: PathBuf,
    /// Stop after the report.
    #[arg(long)]
    pub no_serve: bool,
    /// Open the desktop window instead of serving the browser app.
    #[arg(long, conflicts_with = "no_serve")]
    pub desktop: bool,
    #[command(flatten)]
    pub listen: ListenArgs,
}

/// One replay plan of the comparison.
struct Row {
    name: String,
    /// `sim replay` arguments choosing the speed-up.
    speed: Vec<String>,
    /// The labels it follows, for the agreement columns.
    labels: Option<PathBuf>,
}

/// `volt demo`.
pub(crate) fn run(args: &DemoArgs, run: Runner, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let step = |args: &[String], out: &mut dyn Write, err: &mut dyn Write| run_step(run, args, out, err);
    let rates = args.rates;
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
        super::app::run(&app)?;
        return Ok(0);
    }
    let dataset = Dataset::open(&data, &recording.read_options()?)?;
    let catalog = Arc::new(Catalog::new(dataset, &data, lanes, human)?);
    volt_serve::server::serve(catalog, &data, &args.listen.listen(), out)?;
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use volt_core::labels::schema::{labels_file_name, Labels, Provenance, Segment};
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
