//! The `volt` binary: a thin shell over [`volt::cli::run`].

use std::process::ExitCode;

fn main() -> ExitCode {
    volt_files::panics::install_hook();
    let args: Vec<String> = std::env::args().collect();
    let code = volt::cli::run(args, &mut std::io::stdout(), &mut std::io::stderr());
    ExitCode::from(code as u8)
}
