//! `cogmap render`.

use crate::error::CommandError;

/// Arguments of `cogmap render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {}

/// Runs `cogmap render`.
pub fn execute(_args: &RenderArgs) -> Result<(), CommandError> {
    Err(CommandError::Runtime(
        "`cogmap render` is not built yet".into(),
    ))
}
