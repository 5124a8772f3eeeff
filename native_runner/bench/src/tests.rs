//! The bench's unit tests: statistics, rows, the files it reuses.

use crate::report::counted_cause;
use crate::rollouts::Evaluated;
use crate::rows::{row_keys, selected_rows, share_repeated_trainings, Row};
use crate::stats::*;
use crate::steps::{planned_training, same_episodes};
use volt_core::sim::tasks::TaskKind;

#[test]
fn labels_of_videos_recorded_for_the_vlm_must_be_of_the_policies_demos() {
    let dir = tempfile::tempdir().unwrap();
    let sim = |name: &str, frames: u64| {
        let path = dir.path().join(name);
        let episodes = serde_json::json!({"cameras": [], "episodes": [{"id": "push-cup-1000", "frames": frames}]});
        volt_files::output::write_json_atomic(&path, &episodes).unwrap();
        path
    };
    let (recorded, filmed) = (sim("demos.json", 412), sim("videos.json", 412));
    assert!(same_episodes(&recorded, &filmed).is_ok());
    let other = sim("other.json", 411);
    let refused = same_episodes(&recorded, &other).unwrap_err().to_string();
    assert!(refused.contains("other.json") && refused.contains("differ from"), "{refused}");
}

#[test]
fn a_run_tells_the_preset_and_steps_it_was_planned_with() {
    let run = tempfile::tempdir().unwrap();
    assert_eq!(planned_training(run.path()), None, "no run.json: not started");
    let mut spec = volt_policy::test_support::spec();
    spec.total_steps = 6000;
    let json = serde_json::to_value(&spec).unwrap();
    volt_files::output::write_json_atomic(&run.path().join(volt_policy::train::SPEC_FILE), &json).unwrap();
    assert_eq!(planned_training(run.path()), Some(("cpu".to_string(), 6000)));
}

#[test]
fn anova_of_two_groups_matches_a_known_value() {
    // Two groups of three: means 2 and 5, within-group variance 1 → F = 13.5, p ≈ 0.0213.
    let (f, p) = anova(&[1.0, 2.0, 3.0], &[4.0, 5.0, 6.0]).unwrap();
    assert!((f - 13.5).abs() < 1e-9, "{f}");
    assert!((p - 0.02131).abs() < 1e-4, "{p}");
    assert!(anova(&[1.0], &[2.0, 3.0]).is_none());
    // Far apart: scipy.stats.f_oneway gives F = 684, p = 6.668e-26 (1 − cdf would be 0).
    let spread: Vec<f64> = (0..20).map(|i| (i % 5) as f64).collect();
    let (slow, fast): (Vec<f64>, Vec<f64>) = spread.iter().map(|d| (15.0 + d, 3.0 + d)).unzip();
    let (f, p) = anova(&slow, &fast).unwrap();
    assert!((f - 684.0).abs() < 1e-6, "{f}");
    assert!((p / 6.668256513158975e-26 - 1.0).abs() < 1e-6, "{p:e}");
    let (m, se) = mean_se(&[1.0, 2.0, 3.0]);
    assert!((m - 2.0).abs() < 1e-12 && (se - (1.0f64 / 3.0).sqrt()).abs() < 1e-12);
    assert!(mean_se(&[4.8]).1.is_nan(), "one completion time has no standard error");
}

#[test]
fn failures_are_counted_by_cause_the_most_frequent_first() {
    let failures: Vec<String> =
        ["tipped", "spilled", "tracking-error stop", "spilled", "tipped", "spilled"].map(String::from).into();
    let counts = count_failures(&failures);
    assert_eq!(counts, [("spilled", 3), ("tipped", 2), ("tracking-error stop", 1)].map(|(c, n)| (c.to_string(), n)));
    assert!(count_failures(&[]).is_empty());
    assert_eq!(counted_cause(15, "tracking-error stop"), "15 tracking-error stops");
    assert_eq!(counted_cause(1, "tracking-error stop"), "1 tracking-error stop");
    assert_eq!(counted_cause(3, "tipped"), "3 tipped");
}

#[test]
fn the_setting_with_the_most_validation_successes_then_the_fastest_is_chosen() {
    let validated = |successes: usize, times_s: &[f64]| Evaluated {
        successes,
        rollouts: 10,
        times_s: times_s.to_vec(),
        failures: vec![String::from("tipped"); 10 - successes],
    };
    let most = [(1.0, validated(3, &[9.0; 3])), (2.0, validated(5, &[9.5; 5])), (4.0, validated(4, &[8.0; 4]))];
    assert_eq!(choose_setting(&most), 2.0);
    // 5 against 4 of 10 is within chance (one standard error is 2.2 successes); 9 against
    // 3 is not.
    assert_eq!(lead_within_chance(&most), Some(1));
    let clear = [(1.0, validated(3, &[9.0; 3])), (2.0, validated(9, &[9.5; 9]))];
    assert_eq!(lead_within_chance(&clear), None);
    assert_eq!(lead_within_chance(&clear[..1]), None, "one width: nothing to tell apart");
    let tied = [(2.0, validated(5, &[9.5; 5])), (6.0, validated(5, &[9.1; 5])), (4.0, validated(5, &[9.3; 5]))];
    assert_eq!(choose_setting(&tied), 6.0, "the fastest of equal successes");
    let none = [(2.0, validated(0, &[])), (6.0, validated(0, &[]))];
    assert_eq!(choose_setting(&none), 2.0, "nothing succeeds: the first listed");
}

#[test]
fn the_tuned_rates_are_the_fastest_within_ten_points_of_the_best() {
    let validated = |successes: usize, time_s: f64| Evaluated {
        successes,
        rollouts: 10,
        times_s: vec![time_s; successes],
        failures: vec![String::from("tipped"); 10 - successes],
    };
    // 8 of 10 at ×4/×2, 7 at ×6/×2 (one scene short: within 10 points), 5 at ×8/×2.
    let ladder = [validated(8, 10.0), validated(7, 8.0), validated(5, 6.5)];
    assert_eq!(choose_fastest_within(&ladder, 0.1), 1);
    assert_eq!(choose_fastest_within(&ladder, 0.3), 2);
    assert_eq!(choose_fastest_within(&ladder, 0.0), 0, "no tolerance: the most successes");
    // The fastest may be the slowest rates (a faster policy of fewer successes is no choice).
    let slower = [validated(6, 9.0), validated(6, 9.5), validated(2, 5.0)];
    assert_eq!(choose_fastest_within(&slower, 0.1), 0);
    assert_eq!(choose_fastest_within(&[validated(0, 0.0), validated(0, 0.0)], 0.1), 0, "nothing succeeds");
}

#[test]
fn table_sorting_rollouts_may_run_as_long_as_its_demos_twice() {
    assert_eq!(crate::rows::default_max_steps(TaskKind::TableSorting), 3600);
    assert_eq!(crate::rows::default_max_steps(TaskKind::PushCup), 900, "the limit every earlier cell ran at");
}

#[test]
fn seventy_percent_is_counted_in_whole_rollouts() {
    // Three seeds of 14/20: their mean rate is 0.6999…98 in floating point.
    assert!(clears_the_bar(42, 60) && clears_the_bar(14, 20));
    assert!(!clears_the_bar(41, 60) && !clears_the_bar(0, 0));
}

#[test]
fn rows_are_chosen_by_key_with_normal_speed_always_in() {
    assert_eq!(selected_rows(None).unwrap(), row_keys().collect::<Vec<_>>());
    assert_eq!(selected_rows(Some("SAIL, demospeedup,sail")).unwrap(), vec!["normal", "sail", "demospeedup"]);
    assert_eq!(selected_rows(Some("normal")).unwrap(), vec!["normal"]);
    let message = selected_rows(Some("sail,volt-xl")).unwrap_err().to_string();
    assert!(message.contains("volt-xl") && message.contains("xlarge"), "{message}");
}

#[test]
fn a_row_without_cells_is_named_as_the_report_names_it() {
    let cells = std::collections::BTreeMap::new();
    let rows = crate::table::row_cells(&["demo-d2", "action-d4-a1"], &cells, 3, &|_| true);
    let names: Vec<&str> = rows.iter().map(|row| row.name.as_str()).collect();
    assert_eq!(names, ["Demo-D ×2", "Action-D ×4 (a₁, a₁₊ₙ, …)"]);
    assert!(rows.iter().all(|row| row.cells.len() == 3 && row.cells.iter().all(Option::is_none)));
}

#[test]
fn fisher_exact_matches_scipy() {
    // scipy.stats.fisher_exact([[a, na - a], [b, nb - b]]) (two-sided), scipy 1.x.
    let cases = [
        ((18, 20, 13, 20), 0.12738612738612737),
        ((15, 20, 5, 20), 0.003847527308377529),
        ((20, 20, 20, 20), 1.0),
        ((0, 20, 20, 20), 1.4508889103849688e-11),
        ((8, 10, 1, 6), 0.034965034965034975),
        ((3, 4, 1, 4), 0.48571428571428565),
    ];
    for ((a, na, b, nb), want) in cases {
        let p = fisher_exact(a, na, b, nb).unwrap();
        assert!((p - want).abs() <= 1e-9 * want.max(1e-300) + 1e-15, "{a}/{na} vs {b}/{nb}: {p} against {want}");
    }
    assert_eq!(fisher_exact(21, 20, 0, 20), None, "more successes than rollouts");
}

#[test]
fn anova_over_several_groups_matches_scipy() {
    // scipy.stats.f_oneway([1, 2, 3], [2, 3, 4.5], [5, 6, 5.5, 7]).
    let (f, p) = anova_groups(&[&[1.0, 2.0, 3.0], &[2.0, 3.0, 4.5], &[5.0, 6.0, 5.5, 7.0]]).unwrap();
    assert!((f - 13.347592067988675).abs() < 1e-9 && (p - 0.0040865396866786325).abs() < 1e-9, "{f} {p}");
    assert_eq!(anova_groups(&[&[1.0, 2.0]]), None, "one group");
}

#[test]
fn a_files_hash_is_its_sha256_and_a_folders_covers_names_and_contents() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("model.bpk");
    std::fs::write(&file, b"abc").unwrap();
    // sha256sum of "abc".
    let abc = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
    assert_eq!(crate::cells::sha256_of(&file).unwrap(), abc);
    let folder = crate::cells::sha256_of(dir.path()).unwrap();
    std::fs::rename(&file, dir.path().join("other.bpk")).unwrap();
    assert_ne!(crate::cells::sha256_of(dir.path()).unwrap(), folder, "a renamed file changes the folder's hash");
}

#[test]
fn a_row_that_trains_like_an_earlier_one_shares_its_run() {
    let paper = |name: &str| {
        Row::trained(
            "gt",
            name,
            vec!["--labels".into(), "gt".into(), "--rates".into(), "speed-up=4,maintain-speed=2".into()],
        )
    };
    let tuned = Row {
        candidates: vec![
            paper("VOLT (GT phases)"),
            Row::trained("tuned", "faster", vec!["--uniform".into(), "3".into()]),
        ],
        ..Row::trained("tuned", "tuned", vec![])
    };
    let action_d = Row {
        action_d_of: Some(("Normal Speed".into(), 2, volt_policy::deploy::ActionDStart::Window)),
        ..Row::trained("action-d2", "Action-D ×2", vec![])
    };
    let mut rows = vec![
        Row::trained("normal", "Normal Speed", vec![]),
        Row::trained("demo-d2", "Demo-D ×2", vec!["--uniform".into(), "2".into()]),
        paper("VOLT (GT phases)"),
        paper("VOLT xLarge (×4/×2)"),
        tuned,
        action_d,
    ];
    share_repeated_trainings(&mut rows);
    let runs: Vec<&str> = rows.iter().map(|row| row.run.as_str()).collect();
    assert_eq!(runs, ["Normal Speed", "Demo-D ×2", "VOLT (GT phases)", "VOLT (GT phases)", "tuned", "Action-D ×2"]);
    let candidates: Vec<&str> = rows[4].candidates.iter().map(|row| row.run.as_str()).collect();
    assert_eq!(candidates, ["VOLT (GT phases)", "faster"]);
}

/// A report's arguments: push-cup, three seeds, the bench's σ and both EAG weights.
fn report_spec() -> crate::BenchSpec {
    crate::BenchSpec {
        tasks: vec![TaskKind::PushCup],
        preset: "cpu".into(),
        demos: 100,
        seeds: 3,
        rollouts: 20,
        steps: None,
        max_steps: None,
        smooth_sigma: vec![2.0],
        guidance: vec![0.5, 0.0],
        validation_rollouts: 10,
        blend_steps: 3,
        endpoint: None,
        model: None,
        out: "out".into(),
        jobs: 1,
        rows: None,
        onnxruntime: None,
        device: "cpu".into(),
        cells: "cells".into(),
        report_only: true,
    }
}

#[test]
fn a_success_rate_has_a_standard_error_only_over_two_seeds_or_more() {
    let row = |name: &str, missing: u64, successes: u64, rollouts: u64, se: f64| {
        serde_json::json!({
            "row": name, "cells": 3, "cells_missing": missing, "success": successes as f64 / rollouts as f64,
            "success_se": se, "successes": successes, "rollouts": rollouts,
        })
    };
    let rows = [row("one seed", 2, 5, 20, 0.0), row("two seeds", 1, 15, 40, 0.05)];
    let md = crate::report::table_markdown(&rows, &report_spec());
    assert!(md.contains("| one seed | 1/3 | 25 % (5/20) |"), "{md}");
    assert!(md.contains("| two seeds | 2/3 | 38 % ± 5 (15/40) |"), "{md}");
}

#[test]
fn an_action_d_row_is_reported_unguided() {
    let row = |name: &str, guidance: serde_json::Value| {
        serde_json::json!({
            "row": name, "cells": 3, "cells_missing": 2, "success": 0.5, "success_se": 0.0,
            "successes": 10, "rollouts": 20, "smooth_sigma": [2.0], "guidance": [guidance],
        })
    };
    let rows = [row("SAIL", serde_json::json!(0.5)), row("Action-D ×2", serde_json::Value::Null)];
    let md = crate::report::table_markdown(&rows, &report_spec());
    assert!(md.contains("| σ 2 w 0.5 |\n") && md.contains("| σ 2 unguided |\n"), "{md}");
}
