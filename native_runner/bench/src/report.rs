//! The report: its introduction (the settings every row ran with), each task's table in
//! Markdown, the completion-time figure, and failures counted by cause.

use std::path::{Path, PathBuf};

use serde_json::Value;
use volt_core::sim::tasks::TaskKind;
use volt_policy::deploy::TRACKING_STOP_FAILURE;

use crate::rollouts::{executions, DEFAULT_GUIDANCE, FIRST_ROLLOUT_SEED, FIRST_VALIDATION_SEED};
use crate::{BenchError, BenchSpec};

/// "3 tipped", "2 tracking-error stops": the task's causes are participles ("spilled", "short
/// of the bowl"), the safety stop's a noun.
pub fn counted_cause(rollouts: u64, cause: &str) -> String {
    let plural = if rollouts > 1 && cause == TRACKING_STOP_FAILURE { "s" } else { "" };
    format!("{rollouts} {cause}{plural}")
}

/// Rates as the table writes them: `speed-up=4,maintain-speed=2` → `×4/×2`.
pub fn short_rates(rates: &str) -> String {
    rates.replace("speed-up=", "×").replace(",maintain-speed=", "/×")
}

/// The report's title and the settings every row ran with.
pub fn intro(args: &BenchSpec) -> String {
    let mut md = String::from("# VOLT-rs policy comparison in simulation\n\n");
    let listed = |values: &[f64]| values.iter().map(f64::to_string).collect::<Vec<_>>().join(", ");
    let tuning = executions(args).len() > 1;
    let smoothing = if tuning {
        let (what, candidates) = match args.guidance.len() {
            1 => ("`--smooth-sigma` σ was".to_string(), listed(&args.smooth_sigma)),
            _ => (
                "`--smooth-sigma` σ and EAG `--guidance` w were".to_string(),
                format!(
                    "σ {} with w {} (Action-D, which runs unguided, σ alone)",
                    listed(&args.smooth_sigma),
                    listed(&args.guidance)
                ),
            ),
        };
        format!(
            " Each policy's {what} chosen from {candidates} on {} validation scenes of its own (seeds \
             {}..{}, none of them an evaluation scene): the most successes, then the shortest \
             mean completion time, then the first listed; the table's last column gives it per seed.",
            args.validation_rollouts,
            FIRST_VALIDATION_SEED,
            FIRST_VALIDATION_SEED + args.validation_rollouts
        )
    } else {
        String::new()
    };
    let tuned_row = crate::rows::selected_rows(args.rows.as_deref()).is_ok_and(|rows| rows.contains(&"tuned"));
    let smoothing = if tuned_row {
        format!(
            "{smoothing} *VOLT (rates tuned in closed loop)* trains the ground-truth labels at the paper's rates and at \
             its speed-up rate ×{} (each while its open-loop replay succeeds as often as the recording) \
             and is evaluated with the fastest of these policies on its validation scenes among those within \
             {:.0} points of the most successful one's; its last column gives the rates chosen per seed.",
            crate::rows::TUNED_SPEED_UP_FACTORS.map(|f| f.to_string()).join(" and ×"),
            crate::rows::TUNED_TOLERANCE * 100.0
        )
    } else {
        smoothing
    };
    // The rollouts' period limit: one for every task asked for, or each task's.
    let mut limits: Vec<(TaskKind, usize)> = args.tasks.iter().map(|&task| (task, args.max_steps(task))).collect();
    limits.dedup_by_key(|(_, steps)| *steps);
    let (max_steps, per_task) = match &limits[..] {
        [] => (args.max_steps(TaskKind::PushCup).to_string(), String::new()),
        [(_, steps)] => (steps.to_string(), String::new()),
        _ => (
            "N".to_string(),
            format!(
                " N is each task's limit: {} periods.",
                args.tasks
                    .iter()
                    .map(|&t| format!("{} {}", t.name(), args.max_steps(t)))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ),
    };
    md.push_str(&format!(
        "Preset `{}`; {} training seed(s) per row, {} seeded rollouts per seed (`volt deploy --robot sim \
         --seeds {FIRST_ROLLOUT_SEED}..{} --max-steps {} --smooth-sigma {} --blend-steps {}{guidance}`).{per_task}{smoothing} The observation \
         holds the joints, the gripper, the hand's pose (forward kinematics) and the initial \
         object poses of the simulated scene (a state-only policy cannot find randomised objects from joints \
         alone); no cameras. Success: mean ± standard error over the seeds; completion time: mean ± standard \
         error over the successful rollouts of all seeds, which the one-way ANOVA compares with Normal Speed's; \
         Fisher's exact test compares success counts with Normal Speed's. Cells: the committed results \
         present of the training seeds asked for.\n\n",
        args.preset,
        args.seeds,
        args.rollouts,
        FIRST_ROLLOUT_SEED + args.rollouts,
        max_steps,
        if args.smooth_sigma.len() > 1 { "σ".to_string() } else { args.smooth_sigma[0].to_string() },
        args.blend_steps,
        guidance = match args.guidance[..] {
            [w] if w == DEFAULT_GUIDANCE => String::new(),
            [w] => format!(" --guidance {w}"),
            _ => " --guidance w".to_string(),
        },
    ));
    md
}

/// One task's table in Markdown, from its rows' JSON (`report.json`'s `rows`).
pub fn table_markdown(table: &[Value], args: &BenchSpec) -> String {
    let has_rates = |r: &Value| r["rates"].as_array().is_some_and(|rates| rates.iter().any(Value::is_string));
    // The last column when anything was chosen on validation scenes: executions or rates.
    let tuning = executions(args).len() > 1 || table.iter().any(has_rates);
    let weights = args.guidance.len() > 1;
    let mut md = String::new();
    md.push_str("| row | cells | success | completion time (s) | speed-up vs Normal | ANOVA vs Normal (F, p) | Fisher vs Normal (p) | frame accuracy vs GT | IoU maintain | failures |");
    md.push_str(if tuning {
        if weights {
            " smoothing σ, EAG weight w |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
        } else {
            " smoothing σ |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
        }
    } else {
        "\n|---|---|---|---|---|---|---|---|---|---|\n"
    });
    for r in table {
        let num = |v: &Value, digits: usize| {
            v.as_f64().map_or("–".to_string(), |x| if x.is_finite() { format!("{x:.digits$}") } else { "–".into() })
        };
        // Cells present of those asked for; missing ones and ones of another configuration marked.
        let count = |key: &str| r[key].as_u64().unwrap_or(0);
        let present = count("cells") - count("cells_missing");
        // The success's standard error is over training seeds: none with one present.
        let success_se = match present {
            0 | 1 => String::new(),
            _ => format!(" ± {:.0}", r["success_se"].as_f64().unwrap_or(0.0) * 100.0),
        };
        // With several executions, the last column: the one each seed's policy chose.
        let smoothing = if tuning {
            let per_seed = |key: &str| -> Vec<Option<String>> {
                let values = r[key].as_array().map(Vec::as_slice).unwrap_or_default();
                values.iter().map(|v| v.as_f64().map(|v| v.to_string())).collect()
            };
            let (sigmas, guidance) = (per_seed("smooth_sigma"), per_seed("guidance"));
            // An Action-D cell has no weight: it runs unguided.
            let mut chosen: Vec<String> = sigmas
                .iter()
                .zip(&guidance)
                .filter_map(|(sigma, w)| match (sigma, w) {
                    (Some(sigma), Some(w)) if weights => Some(format!("σ {sigma} w {w}")),
                    (Some(sigma), None) if weights => Some(format!("σ {sigma} unguided")),
                    (sigma, _) => sigma.clone(),
                })
                .collect();
            if let Some(rates) = r["rates"].as_array().filter(|_| has_rates(r)) {
                for (choice, rates) in chosen.iter_mut().zip(rates) {
                    let rates = rates.as_str().unwrap_or_default();
                    *choice = format!("{} {choice}", short_rates(rates));
                }
            }
            format!(" {} |", chosen.join(", "))
        } else {
            String::new()
        };
        let mut cells = format!("{present}/{}", count("cells"));
        if count("cells_stale") > 0 {
            cells.push_str(&format!(" ({} of another configuration)", count("cells_stale")));
        }
        let success = match count("rollouts") {
            0 => "no cell yet".to_string(),
            _ => format!(
                "{:.0} %{success_se} ({}/{})",
                r["success"].as_f64().unwrap_or(0.0) * 100.0,
                r["successes"],
                r["rollouts"]
            ),
        };
        md.push_str(&format!(
            "| {} | {cells} | {success} | {}{} | {} | {} | {} | {} | {} | {} |{smoothing}\n",
            r["row"].as_str().unwrap_or_default(),
            num(&r["completion_time_s"], 1),
            r["completion_time_se"].as_f64().map_or(String::new(), |se| format!(" ± {se:.1}")),
            num(&r["speedup_vs_normal"], 2),
            match (r["anova_f"].as_f64(), r["anova_p"].as_f64()) {
                (Some(f), Some(p)) if p < 1e-3 => format!("{f:.1}, {p:.1e}"),
                (Some(f), Some(p)) => format!("{f:.1}, {p:.3}"),
                _ => "–".into(),
            },
            match r["fisher_p"].as_f64() {
                Some(p) if p < 1e-3 => format!("{p:.1e}"),
                Some(p) => format!("{p:.3}"),
                None => "–".into(),
            },
            num(&r["frame_accuracy"], 3),
            num(&r["iou_maintain"], 2),
            match r["failures"].as_array().map(Vec::as_slice).unwrap_or_default() {
                [] => "–".to_string(),
                failures => failures
                    .iter()
                    .map(|f| counted_cause(
                        f["rollouts"].as_u64().unwrap_or(0),
                        f["cause"].as_str().unwrap_or_default()
                    ))
                    .collect::<Vec<_>>()
                    .join(", "),
            },
        ));
    }
    md.push('\n');
    md
}

/// The success-versus-time figure of one task, written as `<root>/<task>-success-time.png`:
/// each row at its mean completion time and success (± standard errors), and the lower bound
/// of the time, Normal Speed's completion time if every frame ran at the speed-up rate; its path.
pub fn success_time_figure(root: &Path, task: TaskKind, table: &[Value]) -> Result<PathBuf, BenchError> {
    let points: Vec<volt_files::plot::Point> = table
        .iter()
        .map(|r| volt_files::plot::Point {
            label: figure_label(r["row"].as_str().unwrap_or_default()),
            x: r["completion_time_s"].as_f64().unwrap_or(f64::NAN),
            y: r["success"].as_f64().unwrap_or(f64::NAN) * 100.0,
            x_error: r["completion_time_se"].as_f64().unwrap_or(0.0),
            y_error: r["success_se"].as_f64().unwrap_or(0.0) * 100.0,
        })
        .collect();
    let normal = table.iter().find(|r| r["key"] == "normal").and_then(|r| r["completion_time_s"].as_f64());
    let rate = task.paper_rates().speed_up;
    let bound = normal.map(|t| (t / rate, format!("lower bound: Normal Speed ÷ {rate}")));
    let figure = root.join(format!("{}-success-time.png", task.name()));
    volt_files::plot::scatter_chart(
        &figure,
        &format!("{}: success against completion time", task.name()),
        ("completion time of the successes (s)", "success (%)"),
        &points,
        100.0,
        bound.as_ref().map(|(x, label)| (*x, label.as_str())),
    )?;
    Ok(figure)
}

/// The completion-time figure of one task (bars, success above them), written as
/// `<root>/<task>.png`; its path.
pub fn figure(root: &Path, task: TaskKind, table: &[Value]) -> Result<PathBuf, BenchError> {
    let bars: Vec<volt_files::plot::Bar> = table
        .iter()
        .map(|r| volt_files::plot::Bar {
            label: figure_label(r["row"].as_str().unwrap_or_default()),
            value: r["completion_time_s"].as_f64().unwrap_or(f64::NAN),
            error: r["completion_time_se"].as_f64().unwrap_or(0.0),
            note: match r["rollouts"].as_u64() {
                Some(0) | None => "no cell".to_string(),
                Some(_) => format!("{:.0}%", r["success"].as_f64().unwrap_or(0.0) * 100.0),
            },
        })
        .collect();
    let figure = root.join(format!("{}.png", task.name()));
    volt_files::plot::bar_chart(
        &figure,
        &format!("{}: completion time (bars) and success (above)", task.name()),
        "seconds",
        &bars,
    )?;
    Ok(figure)
}

/// A row's name as the figures' font can draw it: subscripts written on the line (a₁₊ₙ → a1+n).
fn figure_label(name: &str) -> String {
    name.chars()
        .map(|c| match c {
            '₀'..='₉' => char::from(b'0' + (c as u32 - '₀' as u32) as u8),
            '₊' => '+',
            'ₙ' => 'n',
            other => other,
        })
        .collect()
}
