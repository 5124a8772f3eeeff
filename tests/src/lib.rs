//! Helpers of the end-to-end tests in `tests/tests/`: running the `volt` binary that
//! `cargo test --workspace` builds (target/<profile>/volt) from the repository root.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// target/<profile>/volt, next to the running test's deps/ folder.
pub fn volt_binary() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let binary = exe.parent().and_then(Path::parent).unwrap().join(format!("volt{}", std::env::consts::EXE_SUFFIX));
    assert!(
        binary.exists(),
        "{} is missing: run `cargo test --workspace` (it builds the volt binary) or `cargo build -p volt`",
        binary.display()
    );
    binary
}

/// Runs `volt` with `args` in the repository root.
pub fn volt(args: &[&str]) -> Output {
    Command::new(volt_binary()).args(args).current_dir(repo()).output().unwrap()
}

pub fn stdout(output: &Output) -> String {
    String::from_utf8(output.stdout.clone()).unwrap()
}

pub fn stderr(output: &Output) -> String {
    String::from_utf8(output.stderr.clone()).unwrap()
}
