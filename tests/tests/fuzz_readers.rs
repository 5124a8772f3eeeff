//! The mutation harness's fixed-seed run over every format (the long run is
//! `scripts/fuzz.sh`): no corrupt input may crash a reader.

use std::process::Command;

use volt_tests::fuzz::mutate;

/// Cases per format in the suite.
const CASES: &str = "200";

#[test]
fn no_mutated_fixture_crashes_a_reader() {
    let work = tempfile::tempdir().unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_volt-fuzz"))
        .args(["--cases", CASES, "--seed", "1", "--work"])
        .arg(work.path())
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&output.stdout);
    println!("{report}");
    assert_eq!(output.status.code(), Some(0), "{report}\n{}", String::from_utf8_lossy(&output.stderr));
    let rows: Vec<&str> = report.lines().skip(1).filter(|l| !l.starts_with(' ')).collect();
    assert_eq!(rows.len(), volt_tests::fuzz::formats::FORMATS.len(), "{report}");
    for row in rows {
        let columns: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(columns[1], CASES, "{row}");
        assert_eq!(columns[4], "0", "{row}");
    }
}

#[test]
fn mutations_are_seeded_and_change_what_they_are_given() {
    let input: Vec<u8> = (0..=255).cycle().take(10_000).collect();
    for seed in 0..50 {
        let a = mutate::blind(&input, &mut fastrand::Rng::with_seed(seed));
        let b = mutate::blind(&input, &mut fastrand::Rng::with_seed(seed));
        assert_eq!(a, b);
        assert_ne!(a.0, input, "seed {seed}: {}", a.1);
    }
    let json = br#"{"a": [1, 2, {"b": "c"}], "d": 4.5}"#;
    let changed = (0..50).filter(|s| mutate::json_value(json, &mut fastrand::Rng::with_seed(*s)).0 != json.to_vec());
    assert!(changed.count() > 40);
    let mcap = std::fs::read(volt_tests::repo().join("tests/fixtures/datasets/ros2_fr3.mcap")).unwrap();
    for seed in 0..50 {
        let (mutated, what) = mutate::mcap_header(&mcap, &mut fastrand::Rng::with_seed(seed));
        assert!(what.contains("record at") || what.contains("chunk at"), "{what}");
        assert_eq!(mutated.len(), mcap.len(), "{what}");
    }
}
