//! `cogmap check-config`.

use crate::error::CommandError;

/// Arguments of `cogmap check-config`.
#[derive(Debug, clap::Args)]
pub struct CheckConfigArgs {}

/// Runs `cogmap check-config`.
pub fn execute(_args: &CheckConfigArgs) -> Result<(), CommandError> {
    Err(CommandError::Runtime(
        "`cogmap check-config` is not built yet".into(),
    ))
}
