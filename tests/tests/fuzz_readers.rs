//! The mutation harness's fixed-seed run over every format (the long run is
//! `scripts/fuzz.sh`): no corrupt input may crash a reader.

use std::process::Command;

use volt_tests::fuzz::mutate;

/// Cases per format in the suite.
const CASES: &str = "150";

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

/// Inputs that once crashed a reader (tests/fixtures/fuzz/regressions/): each put in place of
/// its fixture's file, then read as a user would; each must be refused with its file named.
#[test]
fn inputs_that_crashed_a_reader_are_refused() {
    let regressions = volt_tests::repo().join("tests/fixtures/fuzz/regressions");
    let cases: [(&str, &str, &[&str], &str); 5] = [
        // parquet 57 panicked on an out-of-range dictionary index (fixed upstream in 58).
        ("lerobot_v30", "data/chunk-000/file-000.parquet", &["info"], "dictionary index out of bounds"),
        ("lerobot_v21", "data/chunk-000/episode_000001.parquet", &["frames", "--episode", "1"], "dictionary index"),
        // parquet 60.2 still panics in its byte-stream-split decoder: contained, reported.
        (
            "lerobot_v21",
            "data/chunk-000/episode_000000.parquet",
            &["info"],
            "its decoder failed on it (index out of bounds",
        ),
        // libhdf5 followed a chunk larger than its dataset into memory it did not own (SIGSEGV).
        ("robomimic_lift.hdf5", "", &["frames", "--episode", "demo_0", "--camera", "agentview"], "chunk shape"),
        // A shape claiming 3.3 GB in a 29 KB file was allocated before libhdf5 refused it.
        ("aloha_sim", "episode_1.hdf5", &["info"], "claims 3355446000 bytes but 2800 are stored"),
    ];
    let files = [
        "lerobot_v30-dictionary-index.parquet",
        "lerobot_v21-index-out-of-range.parquet",
        "lerobot_v21-byte-stream-split.parquet",
        "robomimic-chunk-larger-than-shape.hdf5",
        "aloha-shape-beyond-file.hdf5",
    ];
    for ((fixture, inside, command, expected), file) in cases.into_iter().zip(files) {
        let dir = tempfile::tempdir().unwrap();
        let source = volt_tests::repo().join("tests/fixtures/datasets").join(fixture);
        let copy = dir.path().join(fixture);
        if source.is_dir() {
            volt_tests::copy_dir(&source, &copy).unwrap();
        } else {
            std::fs::copy(&source, &copy).unwrap();
        }
        let damaged = if inside.is_empty() { copy.clone() } else { copy.join(inside) };
        std::fs::copy(regressions.join(file), &damaged).unwrap();
        let out = dir.path().join("out");
        let mut args: Vec<&str> = vec![command[0], copy.to_str().unwrap()];
        args.extend(&command[1..]);
        if command[0] == "frames" {
            args.extend(["--out", out.to_str().unwrap()]);
        }
        let output = volt_tests::volt(&args);
        let stderr = volt_tests::stderr(&output);
        assert_eq!(output.status.code(), Some(2), "{file}: {stderr}");
        assert!(!stderr.contains("panicked"), "{file}: a contained panic is not printed: {stderr}");
        assert!(stderr.contains(damaged.to_str().unwrap()) && stderr.contains(expected), "{file}: {stderr}");
        assert!(!out.exists(), "{file}: nothing half-written");
    }
}

/// One damaged recording among good ones: the commands over many episodes stop before writing
/// anything and say which file, and which of how many, it was.
#[test]
fn a_bad_file_in_a_directory_stops_the_run_with_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let demos = volt_tests::repo().join("assets/demos/sim");
    for name in ["pick-and-place-0000.mcap", "push-cup-0000.mcap", "tower-transfer-0000.mcap"] {
        std::fs::copy(demos.join(name), dir.path().join(name)).unwrap();
    }
    let damaged = dir.path().join("push-cup-0000.mcap");
    let bytes = std::fs::read(&damaged).unwrap();
    std::fs::write(&damaged, &bytes[..bytes.len() / 2]).unwrap();
    let out = dir.path().join("out");
    let labels = demos.join("ground_truth");
    let data = dir.path().to_str().unwrap();
    let runs: [Vec<&str>; 3] = [
        vec!["info", data],
        vec!["label", data, "--method", "sail", "--out", out.to_str().unwrap()],
        vec![
            "resample",
            data,
            "--labels",
            labels.to_str().unwrap(),
            "--rates",
            "speed-up=4,maintain-speed=2",
            "--out",
            out.to_str().unwrap(),
        ],
    ];
    for args in runs {
        let output = volt_tests::volt(&args);
        let stderr = volt_tests::stderr(&output);
        assert_eq!(output.status.code(), Some(2), "volt {}: {stderr}", args[0]);
        assert!(
            stderr.contains(damaged.to_str().unwrap()) && stderr.contains("file 2 of 3"),
            "volt {}: {stderr}",
            args[0]
        );
        assert!(stderr.contains("stopped before writing anything"), "volt {}: {stderr}", args[0]);
        assert!(!out.exists(), "volt {}: nothing written", args[0]);
    }
}
