//! `cogmap worlds`.

use crate::error::CommandError;

/// Arguments of `cogmap worlds`.
#[derive(Debug, clap::Args)]
pub struct WorldsArgs {}

/// Runs `cogmap worlds`.
pub fn execute(_args: &WorldsArgs) -> Result<(), CommandError> {
    Err(CommandError::Runtime(
        "`cogmap worlds` is not built yet".into(),
    ))
}
