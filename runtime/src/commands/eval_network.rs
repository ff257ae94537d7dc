//! `cogmap eval-network`.

use crate::error::CommandError;

/// Arguments of `cogmap eval-network`.
#[derive(Debug, clap::Args)]
pub struct EvalNetworkArgs {}

/// Runs `cogmap eval-network`.
pub fn execute(_args: &EvalNetworkArgs) -> Result<(), CommandError> {
    Err(CommandError::Runtime(
        "`cogmap eval-network` is not built yet".into(),
    ))
}
