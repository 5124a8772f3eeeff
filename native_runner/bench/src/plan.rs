//! One task's plan: where its demos, labels, replays and runs live, the demos recorded and
//! labelled as its rows need them (SAIL, the VLM's), the open-loop replays that set VOLT
//! xLarge's rates and the tuned row's candidates, and the rows themselves in the report's order.

use std::io::Write;
use std::path::{Path, PathBuf};

use volt_core::resample::Rates;
use volt_core::sim::tasks::TaskKind;
use volt_datasets::labels_input::LABEL_REPORT;
use volt_datasets::sim_dir::{GROUND_TRUTH_DIR, SIM_FILE};
use volt_policy::deploy::ActionDStart;

use crate::jobs::fresh;
use crate::report::short_rates;
use crate::rollouts::{Execution, Rollouts, Scenes};
use crate::rows::{row_name, share_repeated_trainings, Row, TUNED_SPEED_UP_FACTORS};
use crate::steps::{path as p, replay_summary, s, same_episodes, step, Runner};
use crate::{BenchError, BenchSpec};

/// The seed of each task's first demo: demos are recorded from it on.
pub const FIRST_DEMO_SEED: u64 = 1000;

/// One task's directories under `--out`.
pub struct TaskFiles {
    pub task: TaskKind,
    /// `<out>/<task>`: demos, labels, replays and runs beneath it.
    pub dir: PathBuf,
    /// The demos the policies train on (recorded without cameras: the policies see none).
    pub demos: PathBuf,
    /// The demos' recording (`sim.json`): what every labelling, replay and run is newer than.
    pub recorded: PathBuf,
    /// The ground-truth phases recorded with the demos.
    pub truth: PathBuf,
    pub labels: PathBuf,
}

impl TaskFiles {
    /// The task's directories, created.
    pub fn create(root: &Path, task: TaskKind) -> Result<TaskFiles, BenchError> {
        let dir = root.join(task.name());
        for sub in ["replays", "labels", "runs"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(|e| BenchError::file(&dir, e))?;
        }
        let demos = dir.join("demos");
        Ok(TaskFiles {
            task,
            recorded: demos.join(SIM_FILE),
            truth: demos.join(GROUND_TRUTH_DIR),
            labels: dir.join("labels"),
            demos,
            dir,
        })
    }

    /// The run directory of a row's policy of one training seed.
    pub fn policy_run(&self, run: &str, seed: usize) -> PathBuf {
        self.dir.join("runs").join(format!("{}-seed{seed}", run.replace([' ', '(', ')', '/', '×'], "_")))
    }

    /// A batch of a row's rollouts on `scenes` at `execution`, and the run whose policy it
    /// rolls out: its own, or for an Action-D row the policy of the row it thins, every n-th
    /// action from where it starts.
    pub fn rollouts(
        &self,
        args: &BenchSpec,
        row: &Row,
        seed: usize,
        scenes: Scenes,
        execution: Execution,
    ) -> (PathBuf, Rollouts) {
        let (run, action_d, action_d_start) = match &row.action_d_of {
            Some((of, n, start)) => (self.policy_run(of, seed), *n, *start),
            None => (self.policy_run(&row.run, seed), 1, ActionDStart::Window),
        };
        (run, Rollouts { scenes, max_steps: args.max_steps(self.task), execution, action_d, action_d_start })
    }

    /// DemoSpeedup's labels; its proxy is the first Normal Speed policy.
    pub fn demospeedup_labels(&self) -> PathBuf {
        self.labels.join("demospeedup")
    }

    /// DemoSpeedup's proxy policy.
    pub fn proxy(&self) -> PathBuf {
        self.policy_run("Normal Speed", 0).join("policy.onnx")
    }

    /// Whether a labelling is newer than the files it was made from (and may be reused).
    pub fn labelled(labels: &Path, inputs: &[&Path]) -> bool {
        fresh(&labels.join(LABEL_REPORT), inputs)
    }
}

/// Records `args.demos` demos of the task into `into` (seeds from [`FIRST_DEMO_SEED`]), with
/// the cameras or without.
pub fn record_demos(
    args: &BenchSpec,
    task: TaskKind,
    into: &Path,
    cameras: bool,
    runner: Runner,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), BenchError> {
    let mut call = vec![s("sim"), s("demos"), s("--task"), s(task.name()), s("--n"), args.demos.to_string()];
    call.extend([s("--seed"), FIRST_DEMO_SEED.to_string(), s("--out"), p(into), s("--force")]);
    if !cameras {
        call.push(s("--no-cameras"));
    }
    step(runner, &call, out, err)
}

/// The rows `wants` picks for the task, in the report's order, with the labellings (SAIL, the
/// VLM's) and replays they need done first; a labelling or replay newer than the demos is
/// reused. DemoSpeedup's labels are made later, once its proxy is trained.
pub fn plan_rows(
    args: &BenchSpec,
    files: &TaskFiles,
    wants: &dyn Fn(&str) -> bool,
    runner: Runner,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<Vec<Row>, BenchError> {
    let task = files.task;
    let (demos, recorded, truth) = (&files.demos, &files.recorded, &files.truth);
    let rates = task.paper_rates();
    let rates_arg = rates.to_string();
    let at = |labels: &Path, rates: &str| vec![s("--labels"), p(labels), s("--rates"), rates.to_string()];

    let sail = files.labels.join("sail");
    if wants("sail") && !TaskFiles::labelled(&sail, &[recorded]) {
        let call = [s("label"), p(demos), s("--method"), s("sail"), s("--out"), p(&sail), s("--force")];
        step(runner, &call, out, err)?;
    }
    let mut rows = vec![
        Row::named("normal", vec![]),
        Row::named("demo-d2", vec![s("--uniform"), s("2")]),
        Row::named("demo-d4", vec![s("--uniform"), s("4")]),
        Row::named("sail", at(&sail, &rates_arg)).compared(&sail),
    ];
    if let Some(endpoint) = args.endpoint.as_ref().filter(|_| wants("vlm")) {
        let vlm = vlm_labels(args, files, endpoint, runner, out, err)?;
        rows.push(Row::named("vlm", at(&vlm, &rates_arg)).compared(&vlm));
    }
    rows.push(Row::named("gt", at(truth, &rates_arg)).compared(truth));
    // Section 4's "VOLT ×2/×4": only the speed-up frames downsampled, maintain-speed kept whole.
    for (key, n) in [("volt-x2", 2), ("volt-x4", 4)] {
        rows.push(Row::named(key, at(truth, &format!("speed-up={n},maintain-speed=1"))));
    }

    // VOLT xLarge: the ground-truth labels at the highest rates of a ladder whose replay still
    // succeeds as often as the recording (within one demo).
    let mut replay = |rates: Option<&str>, name: &str| -> Result<usize, BenchError> {
        let report = files.dir.join("replays").join(format!("{name}.json"));
        if !fresh(&report, &[recorded]) {
            let mut call = vec![s("sim"), s("replay"), p(demos), s("--report"), p(&report)];
            call.extend(rates.map(|rates| at(truth, rates)).unwrap_or_default());
            step(runner, &call, out, err)?;
        }
        Ok(replay_summary(&report)?.0)
    };
    let mut xlarge = rates_arg.clone();
    if wants("xlarge") {
        let as_recorded = replay(None, "x1")?;
        for (k, factor) in [1.5, 2.0, 3.0].into_iter().enumerate() {
            let candidate =
                Rates { speed_up: rates.speed_up * factor, maintain_speed: rates.maintain_speed * factor }.to_string();
            if replay(Some(&candidate), &format!("xlarge{k}"))? + 1 < as_recorded {
                break;
            }
            xlarge = candidate;
        }
    }
    rows.push(Row::trained("xlarge", format!("{} ({})", row_name("xlarge"), short_rates(&xlarge)), at(truth, &xlarge)));
    // Beyond the paper: the ground-truth labels at rates tuned in closed loop. The candidates
    // are the paper's rates and their speed-up rate raised by each factor (maintain-speed kept
    // where it is: precision is where speed costs success), each while its open-loop replay
    // succeeds as often as the recording (within one demo). A policy is trained on each; the
    // validation scenes choose among them ([`crate::stats::choose_fastest_within`]).
    if wants("tuned") {
        let as_recorded = replay(None, "x1")?;
        // The paper's rates: the ground-truth row's own policy.
        let mut candidates = vec![Row::trained("tuned", row_name("gt"), at(truth, &rates_arg)).compared(truth)];
        for factor in TUNED_SPEED_UP_FACTORS {
            let faster = Rates { speed_up: rates.speed_up * factor, ..rates }.to_string();
            if replay(Some(&faster), &format!("tuned-speed-up{}", rates.speed_up * factor))? + 1 < as_recorded {
                break;
            }
            let name = format!("{} {}", row_name("gt"), short_rates(&faster));
            candidates.push(Row::trained("tuned", name, at(truth, &faster)).compared(truth));
        }
        rows.push(Row { candidates, ..Row::named("tuned", vec![]).compared(truth) });
    }
    let demospeedup = files.demospeedup_labels();
    rows.push(Row::named("demospeedup", at(&demospeedup, &rates_arg)).compared(&demospeedup));
    // Action-D on the Normal Speed policies: every n-th action from the window's start, and
    // a_1, a_{1+n}, … from the observation step's action as the paper writes it.
    for (key, n, start) in [
        ("action-d2", 2, ActionDStart::Window),
        ("action-d4", 4, ActionDStart::Window),
        ("action-d2-a1", 2, ActionDStart::Current),
        ("action-d4-a1", 4, ActionDStart::Current),
    ] {
        let of = s(row_name("normal"));
        rows.push(Row { action_d_of: Some((of, n, start)), ..Row::named(key, vec![]) });
    }
    share_repeated_trainings(&mut rows);
    rows.retain(|row| wants(row.key));
    Ok(rows)
}

/// The VLM's labels of the demos: the VLM watches videos, so the same demos are recorded again
/// with the cameras, for it alone.
fn vlm_labels(
    args: &BenchSpec,
    files: &TaskFiles,
    endpoint: &str,
    runner: Runner,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<PathBuf, BenchError> {
    let videos = files.dir.join("videos");
    let filmed = videos.join(SIM_FILE);
    if !fresh(&filmed, &[&files.recorded]) {
        record_demos(args, files.task, &videos, true, runner, out, err)?;
    }
    same_episodes(&files.recorded, &filmed)?;
    let vlm = files.labels.join("vlm");
    if !TaskFiles::labelled(&vlm, &[&files.recorded, &filmed]) {
        let mut call = vec![s("label"), p(&videos), s("--method"), s("volt"), s("--endpoint"), s(endpoint)];
        call.extend([s("--out"), p(&vlm), s("--force")]);
        if let Some(model) = &args.model {
            call.extend([s("--model"), model.clone()]);
        }
        step(runner, &call, out, err)?;
    }
    Ok(vlm)
}
