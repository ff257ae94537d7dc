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
        /// The path as it was tried (relative ones already joined to their base).
        path: PathBuf,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid TOML, has a wrong type or an unknown key, or a value is out of range.
    #[error("{origin}:{line}:{column}: {key}: {message}")]
    Invalid {
        /// The file name, or `<built-in world NAME>` / `<robot preset NAME>` for compiled-in text.
        origin: String,
        /// 1-based line of the offending text.
        line: usize,
        /// 1-based column, in characters.
        column: usize,
        /// Dotted path of the offending key (`sim.seed`), or `-` when none applies.
        key: String,
        /// What is wrong, for a person.
        message: String,
    },
    /// A name that refers to nothing known (a world or robot preset), where
    /// no source text is at hand (files report these as `Invalid`, at the value).
    #[error("{origin}: {key}: {message}")]
    Unknown {
        /// What held the name (`config`, `<built-in worlds>`).
        origin: String,
        /// The key that held it (`sim.world`, `robot.model`).
        key: String,
        /// The unknown name and the known ones.
        message: String,
    },
    /// Two valid inputs that do not fit together (a world's start pose with
    /// no room for the robot's body, a network trained for another robot).
    #[error("{origin}: {key}: {message}")]
    Mismatch {
        /// The input found unfit (`world lab`).
        origin: String,
        /// Its part that does not fit (`start`).
        key: String,
        /// Why, with the figures.
        message: String,
    },
}
