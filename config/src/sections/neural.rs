//! The `[neural]` section of the configuration: which sensor-interpretation
//! network the daemon uses, how the local grid integrates over time, and the
//! hyper-parameters of `cogmap train` (paper §III-A).
//!
//! ```toml
//! [neural]
//! network = ""          # empty = the network shipped for the robot model
//! l_max = 4.6           # log-odds clamp of the integrated local grid
//! [neural.training]
//! samples = 100000
//! eta_max = 0.1
//! ```

use serde::{Deserialize, Serialize};

use crate::validate::{ensure, FieldError};

/// Parameters of the neural subsystem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NeuralSection {
    /// Path of a network file that overrides the shipped one; empty = the
    /// network shipped for the configured robot model.
    pub network: String,
    /// Log-odds clamp ±l_max of the time-integrated local grid (docs/architecture.md §9):
    /// without it a cell seen many times could never change again.
    pub l_max: f64,
    /// Hyper-parameters of `cogmap train`.
    pub training: TrainingParams,
}

impl Default for NeuralSection {
    fn default() -> Self {
        NeuralSection {
            network: String::new(),
            // P = 0.99.
            l_max: 4.6,
            training: TrainingParams::default(),
        }
    }
}

/// Most patterns `cogmap train` or `cogmap eval-network` may generate (about
/// 100 bytes each in memory): twenty times the default training set, and a
/// bound that keeps a mistyped count an error rather than an allocation failure.
pub const MAX_PATTERNS: usize = 2_000_000;

/// How `cogmap train` generates data and trains the network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainingParams {
    /// Patterns generated for training (the validation share included).
    pub samples: usize,
    /// Patterns of `cogmap eval-network`'s fresh test set.
    pub test_patterns: usize,
    /// Grid cells sampled at random per random robot pose.
    pub cells_per_pose: usize,
    /// Share of the generated patterns held out to decide whether a cycle or a
    /// new unit still helps (so growth is judged on unseen data).
    pub validation_fraction: f64,
    /// Learning rate at the start of each cycle.
    pub eta_max: f64,
    /// Learning rate at the end of each cycle (it decreases linearly).
    pub eta_min: f64,
    /// Momentum term of back-propagation.
    pub momentum: f64,
    /// Epochs of one η_max → η_min cycle.
    pub epochs_per_cycle: usize,
    /// Most cycles for one architecture.
    pub max_cycles: usize,
    /// A cycle, or a new hidden unit, must lower the validation error by at
    /// least this fraction to count as a significant improvement.
    pub min_improvement: f64,
    /// Error (mean cross-entropy) below which no further cycle is run.
    pub target_error: f64,
    /// Growth stops at this many hidden units (it bounds the time of one grid too).
    pub max_hidden_units: usize,
    /// Growth never makes more hidden layers than this.
    pub max_hidden_layers: usize,
    /// Initial weights are drawn uniformly from [−init_scale, init_scale].
    pub init_scale: f64,
}

impl Default for TrainingParams {
    fn default() -> Self {
        TrainingParams {
            samples: 100_000,
            test_patterns: 5_000,
            cells_per_pose: 16,
            validation_fraction: 0.2,
            eta_max: 0.1,
            eta_min: 0.005,
            momentum: 0.8,
            epochs_per_cycle: 8,
            max_cycles: 6,
            min_improvement: 0.005,
            target_error: 0.0,
            max_hidden_units: 10,
            max_hidden_layers: 2,
            init_scale: 0.5,
        }
    }
}

impl NeuralSection {
    /// Checks every value; the loader reports the error at the key's position.
    pub fn validate(&self) -> Result<(), FieldError> {
        ensure(
            self.l_max.is_finite() && self.l_max > 0.0,
            "l_max",
            "must be a positive number (log-odds clamp)",
        )?;
        self.training.validate()
    }
}

impl TrainingParams {
    /// Checks every value; keys are relative to `[neural]` (`training.eta_max`).
    pub fn validate(&self) -> Result<(), FieldError> {
        ensure(
            (10..=MAX_PATTERNS).contains(&self.samples),
            "training.samples",
            format!("must be in [10, {MAX_PATTERNS}], got {}", self.samples),
        )?;
        ensure(
            (1..=MAX_PATTERNS).contains(&self.test_patterns),
            "training.test_patterns",
            format!("must be in [1, {MAX_PATTERNS}], got {}", self.test_patterns),
        )?;
        ensure(
            self.cells_per_pose >= 1,
            "training.cells_per_pose",
            "must be at least 1",
        )?;
        ensure(
            self.validation_fraction > 0.0 && self.validation_fraction < 1.0,
            "training.validation_fraction",
            "must be strictly between 0 and 1",
        )?;
        ensure(
            self.eta_max.is_finite() && self.eta_max > 0.0,
            "training.eta_max",
            "must be positive",
        )?;
        ensure(
            self.eta_min.is_finite() && self.eta_min > 0.0 && self.eta_min <= self.eta_max,
            "training.eta_min",
            "must be positive and at most eta_max",
        )?;
        ensure(
            (0.0..1.0).contains(&self.momentum),
            "training.momentum",
            "must be in [0, 1)",
        )?;
        ensure(
            self.epochs_per_cycle >= 1,
            "training.epochs_per_cycle",
            "must be at least 1",
        )?;
        ensure(
            self.max_cycles >= 1,
            "training.max_cycles",
            "must be at least 1",
        )?;
        ensure(
            self.min_improvement.is_finite() && self.min_improvement >= 0.0,
            "training.min_improvement",
            "must be zero or positive",
        )?;
        ensure(
            self.target_error.is_finite() && self.target_error >= 0.0,
            "training.target_error",
            "must be zero or positive",
        )?;
        ensure(
            self.max_hidden_units >= 1,
            "training.max_hidden_units",
            "must be at least 1",
        )?;
        ensure(
            self.max_hidden_layers >= 1,
            "training.max_hidden_layers",
            "must be at least 1",
        )?;
        ensure(
            self.init_scale.is_finite() && self.init_scale > 0.0,
            "training.init_scale",
            "must be positive",
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        assert_eq!(NeuralSection::default().validate(), Ok(()));
    }

    #[test]
    fn bad_values_name_their_key() {
        let s = NeuralSection {
            l_max: -1.0,
            ..NeuralSection::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "l_max");
        let mut s = NeuralSection::default();
        s.training.eta_min = 1.0;
        assert_eq!(s.validate().unwrap_err().key, "training.eta_min");
        let mut s = NeuralSection::default();
        s.training.momentum = 1.0;
        assert_eq!(s.validate().unwrap_err().key, "training.momentum");
    }

    #[test]
    fn parses_from_toml_with_defaults_for_missing_keys() {
        let s: NeuralSection =
            toml::from_str("l_max = 3.0\n[training]\nsamples = 500\n").expect("valid section");
        assert_eq!(s.l_max, 3.0);
        assert_eq!(s.training.samples, 500);
        assert_eq!(s.training.eta_max, TrainingParams::default().eta_max);
        assert!(toml::from_str::<NeuralSection>("bogus = 1\n").is_err());
    }
}
