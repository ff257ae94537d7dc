//! `cogmap train`.

use crate::error::CommandError;

/// Arguments of `cogmap train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {}

/// Runs `cogmap train`.
pub fn execute(_args: &TrainArgs) -> Result<(), CommandError> {
    Err(CommandError::Runtime(
        "`cogmap train` is not built yet".into(),
    ))
}
