//! The `[explore]` section of the configuration: counter-based exploration
//! with decay (paper §III-D).

use serde::{Deserialize, Serialize};

use crate::validate::{ensure, FieldError};

/// Parameters of the explore subsystem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExploreSection {
    /// Decay λ ≤ 1 applied to every visit counter at each target selection:
    /// older visits count less, so the robot revisits what it saw long ago.
    pub lambda: f64,
    /// Utility K > 1 of a partition never visited (c(p) = 0): above that of
    /// any visited partition, so unknown areas come first.
    pub k: f64,
}

impl Default for ExploreSection {
    fn default() -> Self {
        ExploreSection {
            lambda: 0.95,
            k: 2.0,
        }
    }
}

impl ExploreSection {
    /// Checks every value; the loader reports the error at the key's position.
    pub fn validate(&self) -> Result<(), FieldError> {
        ensure(
            self.lambda > 0.0 && self.lambda <= 1.0,
            "lambda",
            format!("must be in (0, 1], got {}", self.lambda),
        )?;
        ensure(
            self.k.is_finite() && self.k > 1.0,
            "k",
            format!("must be a finite number > 1, got {}", self.k),
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        assert_eq!(ExploreSection::default().validate(), Ok(()));
        let s = ExploreSection {
            lambda: 1.5,
            ..ExploreSection::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "lambda");
        let s = ExploreSection {
            k: 1.0,
            ..ExploreSection::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "k");
    }
}
