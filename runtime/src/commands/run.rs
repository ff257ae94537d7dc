//! `cogmap run`.

use crate::error::CommandError;

/// Arguments of `cogmap run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {}

/// Runs `cogmap run`.
pub fn execute(_args: &RunArgs) -> Result<(), CommandError> {
    Err(CommandError::Runtime(
        "`cogmap run` is not built yet".into(),
    ))
}
