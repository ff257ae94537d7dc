//! The `cogmap` binary: parses the command line, sets up logging for the
//! commands that do not configure it themselves, runs the command and maps
//! its outcome to the exit codes of docs/architecture.md §5 (0, 2, 1, 70).

use std::process::ExitCode;

use clap::Parser;
use cogmap_runtime::cli::{Cli, Command};

fn main() -> ExitCode {
    let cli = Cli::parse();
    let command = cli
        .command
        .unwrap_or_else(|| Command::Run(cogmap_runtime::commands::run::RunArgs::defaults()));
    if !command.configures_logging() {
        // `run` and `sim` set up logging from their config's `[log]`.
        let _ = cogmap_runtime::logging::init(&Default::default());
    }
    let code = match command.execute() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Never `eprintln!`: with stderr gone it would panic on the way out.
            cogmap_runtime::output::stderr_line(&format!("cogmap: {e}"));
            ExitCode::from(e.exit_code())
        }
    };
    cogmap_runtime::logging::finish_panic_reports();
    code
}
