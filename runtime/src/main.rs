//! The `cogmap` binary: parses the command line and runs the command.

use std::process::ExitCode;

use clap::Parser;
use cogmap_runtime::cli::{Cli, Command};

fn main() -> ExitCode {
    let cli = Cli::parse();
    let command = cli
        .command
        .unwrap_or(Command::Run(cogmap_runtime::commands::run::RunArgs {}));
    match command.execute() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cogmap: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
