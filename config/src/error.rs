//! Errors of loading configuration, robot and world files.
//!
//! Every error that comes from a file names the file and, where it can, the
//! line, column and key, so that a user can fix the input without reading code.

use std::path::PathBuf;

/// A problem with a configuration, robot or world file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid TOML, has a wrong type or an unknown key, or a value is out of range.
    #[error("{origin}:{line}:{column}: {key}: {message}")]
    Invalid {
        /// The file name (or `<embedded>` for built-in text).
        origin: String,
        line: usize,
        column: usize,
        /// Dotted path of the offending key (`sim.seed`), or `-` when none applies.
        key: String,
        message: String,
    },
    /// A name that refers to nothing known (a world or robot preset).
    #[error("{origin}: {key}: {message}")]
    Unknown {
        origin: String,
        key: String,
        message: String,
    },
    /// Two valid inputs that do not fit together (a world's start pose with
    /// no room for the robot's body, a network trained for another robot).
    #[error("{origin}: {key}: {message}")]
    Mismatch {
        origin: String,
        key: String,
        message: String,
    },
}
