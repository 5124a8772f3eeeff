//! `volt-fuzz`: the mutation harness over every reader (see `volt_tests::fuzz`).
//!
//! ```text
//! volt-fuzz [--cases N] [--format F] [--seed S] [--work DIR]
//! ```
//! prints, per format, the cases run and how many were read, refused and crashed, and where
//! the first crashing case's files were kept; exits 1 if any case crashed.
//! `volt-fuzz case --format F --seed S --first N` writes case N's files (to reproduce one) and
//! prints where. `worker …` is how the driver runs the cases, one process at a time.

use std::path::PathBuf;
use std::process::ExitCode;

use volt_tests::fuzz::{self, formats};

#[global_allocator]
static ALLOCATOR: fuzz::alloc::Counting = fuzz::alloc::Counting;

const USAGE: &str = "usage: volt-fuzz [--cases N] [--format F] [--seed S] [--work DIR]";

struct Args {
    worker: bool,
    case: bool,
    cases: u64,
    first: u64,
    format: Option<String>,
    seed: u64,
    work: PathBuf,
}

fn parse(mut args: impl Iterator<Item = String>) -> Result<Args, String> {
    let mut parsed = Args {
        worker: false,
        case: false,
        cases: 200,
        first: 0,
        format: None,
        seed: 1,
        work: volt_tests::repo().join("target/fuzz"),
    };
    while let Some(arg) = args.next() {
        let mut value = || args.next().ok_or_else(|| format!("{arg} needs a value; {USAGE}"));
        let number = |text: String| text.parse::<u64>().map_err(|_| format!("{arg} {text:?}: not a whole number"));
        match arg.as_str() {
            "worker" => parsed.worker = true,
            "case" => parsed.case = true,
            "--cases" => parsed.cases = number(value()?)?,
            "--first" => parsed.first = number(value()?)?,
            "--seed" => parsed.seed = number(value()?)?,
            "--format" => parsed.format = Some(value()?),
            "--work" => parsed.work = PathBuf::from(value()?),
            "-h" | "--help" => return Err(USAGE.into()),
            other => return Err(format!("unknown argument {other:?}; {USAGE}")),
        }
    }
    Ok(parsed)
}

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(message) => {
            eprintln!("volt-fuzz: {message}");
            ExitCode::from(2)
        }
    }
}

fn run() -> Result<ExitCode, String> {
    let args = parse(std::env::args().skip(1))?;
    let generated = args.work.join("generated");
    formats::GENERATED.set(generated.clone()).expect("set once");
    let me = std::env::current_exe().map_err(|e| e.to_string())?;
    let volt = me.with_file_name(format!("volt{}", std::env::consts::EXE_SUFFIX));
    formats::VOLT.set(volt.clone()).expect("set once");
    let chosen: Vec<&formats::Format> = match &args.format {
        Some(name) => vec![fuzz::format(name).ok_or_else(|| {
            let names: Vec<&str> = formats::FORMATS.iter().map(|f| f.name).collect();
            format!("no format {name:?}; the formats: {}", names.join(", "))
        })?],
        None => formats::FORMATS.iter().collect(),
    };
    if args.case {
        let format = chosen[0];
        let dir = args.work.join(format.name).join(format!("case-{}", args.first));
        let (input, what) =
            fuzz::prepare(format, args.seed, args.first, &dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        println!("{}\n{what}", input.display());
        return Ok(ExitCode::SUCCESS);
    }
    if args.worker {
        let format = chosen[0];
        let work = args.work.join(format.name);
        fuzz::worker(format, args.seed, args.first, args.cases, &work)
            .map_err(|e| format!("{}: {e}", work.display()))?;
        return Ok(ExitCode::SUCCESS);
    }
    std::fs::create_dir_all(&generated).map_err(|e| format!("{}: {e}", generated.display()))?;
    fuzz::generate_fixtures(&generated, &volt)?;
    println!("{:<14} {:>6} {:>6} {:>8} {:>8}", "format", "cases", "read", "refused", "crashed");
    let mut crashed = false;
    for format in chosen {
        let tally = fuzz::drive(&me, format, args.seed, args.cases, &args.work)?;
        println!(
            "{:<14} {:>6} {:>6} {:>8} {:>8}",
            format.name,
            tally.cases(),
            tally.read,
            tally.refused,
            tally.crashed
        );
        if let Some((files, what, why)) = &tally.first_crash {
            crashed = true;
            println!("  first crash: {why}\n    case: {what}\n    files kept in {}", files.display());
        }
    }
    Ok(if crashed { ExitCode::from(1) } else { ExitCode::SUCCESS })
}
