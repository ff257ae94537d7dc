//! The outcome of a `cogmap` command, mapped to the exit codes of docs/architecture.md §5:
//! 0 success, 2 bad usage, config or input file, 1 runtime failure,
//! 70 supervisor escalation, 128 + N a batch run ended by signal N.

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
    /// The supervisor's restart budget was spent; the message says whether
    /// the robot's stop was confirmed and the state persisted.
    #[error("escalation: {0}")]
    Escalated(String),
    /// A batch command was ended by a signal after writing what it had
    /// (exit 128 + the signal's number: 130 for SIGINT, 143 for SIGTERM).
    #[error("interrupted by {signal}: {message}")]
    Interrupted {
        /// The signal's name.
        signal: &'static str,
        /// The signal's number.
        number: i32,
        /// What was done before exiting.
        message: String,
    },
}

impl CommandError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            CommandError::Config(_) | CommandError::Input(_) => 2,
            CommandError::Runtime(_) => 1,
            CommandError::Escalated(_) => 70,
            CommandError::Interrupted { number, .. } => {
                u8::try_from(128 + (*number).clamp(0, 127)).unwrap_or(1)
            }
        }
    }
}
