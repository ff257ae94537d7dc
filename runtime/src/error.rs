//! The outcome of a `cogmap` command, mapped to the exit codes of DESIGN §5:
//! 0 success, 2 bad usage, config or input file, 1 runtime failure,
//! 70 supervisor escalation.

/// Why a command failed.
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    /// Bad configuration or input file: the message names file, line, column and key.
    #[error(transparent)]
    Config(#[from] cogmap_config::ConfigError),
    /// Other bad input (a corrupt network file, a bad argument value).
    #[error("{0}")]
    Input(String),
    /// A failure while running.
    #[error("{0}")]
    Runtime(String),
    /// The supervisor's restart budget was spent; the robot was stopped and the map persisted.
    #[error("escalation: {0}")]
    Escalated(String),
}

impl CommandError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            CommandError::Config(_) | CommandError::Input(_) => 2,
            CommandError::Runtime(_) => 1,
            CommandError::Escalated(_) => 70,
        }
    }
}
