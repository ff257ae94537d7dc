//! The `[neural]` section of the configuration.

use serde::{Deserialize, Serialize};

/// Parameters of the neural subsystem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct NeuralSection {}

impl NeuralSection {
    /// Checks every value; the loader reports the error at the key's position.
    pub fn validate(&self) -> Result<(), crate::validate::FieldError> {
        Ok(())
    }
}
