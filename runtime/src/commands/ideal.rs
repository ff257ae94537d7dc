//! `cogmap ideal`.

use crate::error::CommandError;

/// Arguments of `cogmap ideal`.
#[derive(Debug, clap::Args)]
pub struct IdealArgs {}

/// Runs `cogmap ideal`.
pub fn execute(_args: &IdealArgs) -> Result<(), CommandError> {
    Err(CommandError::Runtime(
        "`cogmap ideal` is not built yet".into(),
    ))
}
