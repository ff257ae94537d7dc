//! `cogmap sim`.

use crate::error::CommandError;

/// Arguments of `cogmap sim`.
#[derive(Debug, clap::Args)]
pub struct SimArgs {}

/// Runs `cogmap sim`.
pub fn execute(_args: &SimArgs) -> Result<(), CommandError> {
    Err(CommandError::Runtime(
        "`cogmap sim` is not built yet".into(),
    ))
}
