//! One module per `cogmap` subcommand: its clap arguments and its body.

pub mod bench;
pub mod calibrate;
pub mod check_config;
pub mod eval_network;
pub mod export;
pub mod ideal;
pub mod render;
pub mod replay;
pub mod run;
pub mod sim;
pub mod train;
pub mod worlds;

use cogmap_config::ConfigError;

/// A name given on the command line that names nothing known: blame the
/// flag, not the config key the loader would name.
pub(crate) fn from_flag(e: ConfigError, flag: &str) -> ConfigError {
    match e {
        ConfigError::Unknown { message, .. } => ConfigError::Unknown {
            origin: "command line".into(),
            key: flag.into(),
            message,
        },
        other => other,
    }
}
