//! The versioned network file (JSON): what `cogmap train` writes and the
//! daemon loads.
//!
//! ```json
//! { "format": "cogmap-network", "version": 1, "robot": "khepera",
//!   "seed": 1, "samples": 40000, "final_error": 0.08,
//!   "hidden": [3, 1],
//!   "normalization": { "sensor": [0, 1023], "theta": [-3.14, 3.14], "distance": [0, 0.099] },
//!   "layers": [ { "weights": [[...5 inputs...], ...], "bias": [...] }, ... ] }
//! ```
//!
//! `layers` holds the hidden layers then the output layer; row `u` of
//! `weights` is unit `u`'s incoming weights. Loading refuses, with a typed
//! error, text that is not such a file, another format version, a network for
//! another robot model, and weights whose shapes or values are inconsistent.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::encoding::InputNormalization;
use super::network::{Layer, Network, INPUTS};

/// The value of the `format` field.
pub const FORMAT_TAG: &str = "cogmap-network";
/// The format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// Why a network file was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NetworkFileError {
    /// Not JSON, or JSON that is not a network file.
    #[error("not a cogmap network file: {0}")]
    Corrupt(String),
    /// A network file of another format version.
    #[error("network file format version {found} is not supported (this build reads version {expected})")]
    WrongVersion {
        /// The version in the file.
        found: u64,
        /// [`FORMAT_VERSION`].
        expected: u32,
    },
    /// A network trained for another robot model.
    #[error("the network was trained for robot `{found}`, but the robot is `{expected}`")]
    WrongRobot {
        /// The robot model named in the file.
        found: String,
        /// The robot model in use.
        expected: String,
    },
    /// Well-formed JSON whose weights do not form a usable network.
    #[error("inconsistent network: {0}")]
    Inconsistent(String),
}

/// One layer as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LayerRecord {
    weights: Vec<Vec<f64>>,
    bias: Vec<f64>,
}

/// The file's fields, in the order written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRecord {
    format: String,
    version: u32,
    robot: String,
    seed: u64,
    samples: usize,
    final_error: f64,
    hidden: Vec<usize>,
    normalization: InputNormalization,
    layers: Vec<LayerRecord>,
}

/// A trained network with what it was trained for.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainedNetwork {
    /// The weights.
    pub network: Network,
    /// How inputs were normalized in training (inputs must be fed the same way).
    pub normalization: InputNormalization,
    /// The robot model name it was trained for.
    pub robot: String,
    /// The training seed (reproduces the file with the same command).
    pub seed: u64,
    /// Number of generated training patterns.
    pub samples: usize,
    /// Mean cross-entropy on the held-out validation patterns at the end of training.
    pub final_error: f64,
}

impl TrainedNetwork {
    /// The file text (pretty JSON, trailing newline); byte-identical for equal networks.
    pub fn to_json(&self) -> String {
        let record = FileRecord {
            format: FORMAT_TAG.into(),
            version: FORMAT_VERSION,
            robot: self.robot.clone(),
            seed: self.seed,
            samples: self.samples,
            final_error: self.final_error,
            hidden: self.network.hidden(),
            normalization: self.normalization,
            layers: self
                .network
                .layers
                .iter()
                .map(|l| LayerRecord {
                    weights: (0..l.units())
                        .map(|u| l.weights.row(u).iter().copied().collect())
                        .collect(),
                    bias: l.bias.iter().copied().collect(),
                })
                .collect(),
        };
        let mut text =
            serde_json::to_string_pretty(&record).expect("a network record always serializes");
        text.push('\n');
        text
    }

    /// Parses and checks a network file for the robot model `expected_robot`.
    pub fn from_json(text: &str, expected_robot: &str) -> Result<TrainedNetwork, NetworkFileError> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| NetworkFileError::Corrupt(e.to_string()))?;
        let object = value
            .as_object()
            .ok_or_else(|| NetworkFileError::Corrupt("the top level is not an object".into()))?;
        if object.get("format").and_then(|f| f.as_str()) != Some(FORMAT_TAG) {
            return Err(NetworkFileError::Corrupt(format!(
                "field `format` is not \"{FORMAT_TAG}\""
            )));
        }
        // The version is checked before the rest, so that a file of another
        // version is reported as such even if its fields differ.
        let version = object
            .get("version")
            .and_then(|v| v.as_u64())
            .ok_or_else(|| {
                NetworkFileError::Corrupt("field `version` is missing or not a number".into())
            })?;
        if version != u64::from(FORMAT_VERSION) {
            return Err(NetworkFileError::WrongVersion {
                found: version,
                expected: FORMAT_VERSION,
            });
        }
        let record: FileRecord =
            serde_json::from_value(value).map_err(|e| NetworkFileError::Corrupt(e.to_string()))?;
        if record.robot != expected_robot {
            return Err(NetworkFileError::WrongRobot {
                found: record.robot,
                expected: expected_robot.into(),
            });
        }
        let network = build_network(&record)?;
        if !record.normalization.is_valid() {
            return Err(NetworkFileError::Inconsistent(
                "every normalization range must be finite with lo < hi".into(),
            ));
        }
        Ok(TrainedNetwork {
            network,
            normalization: record.normalization,
            robot: record.robot,
            seed: record.seed,
            samples: record.samples,
            final_error: record.final_error,
        })
    }
}

fn build_network(record: &FileRecord) -> Result<Network, NetworkFileError> {
    let bad = |m: String| Err(NetworkFileError::Inconsistent(m));
    if record.layers.len() != record.hidden.len() + 1 {
        return bad(format!(
            "{} layers for {} hidden layers (expected one output layer more)",
            record.layers.len(),
            record.hidden.len()
        ));
    }
    let mut layers = Vec::with_capacity(record.layers.len());
    let mut inputs = INPUTS;
    for (k, stored) in record.layers.iter().enumerate() {
        let units = record.hidden.get(k).copied().unwrap_or(1);
        if units == 0 {
            return bad(format!("hidden layer {k} has no unit"));
        }
        if stored.weights.len() != units || stored.bias.len() != units {
            return bad(format!(
                "layer {k}: {} weight rows and {} biases, expected {units}",
                stored.weights.len(),
                stored.bias.len()
            ));
        }
        if let Some(row) = stored.weights.iter().position(|r| r.len() != inputs) {
            return bad(format!(
                "layer {k}, unit {row}: {} weights, expected {inputs}",
                stored.weights[row].len()
            ));
        }
        let finite = stored.weights.iter().flatten().all(|w| w.is_finite())
            && stored.bias.iter().all(|b| b.is_finite());
        if !finite {
            return bad(format!(
                "layer {k} has a weight that is not a finite number"
            ));
        }
        layers.push(Layer {
            weights: DMatrix::from_fn(units, inputs, |r, c| stored.weights[r][c]),
            bias: DVector::from_column_slice(&stored.bias),
        });
        inputs = units;
    }
    Ok(Network { layers })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    fn sample() -> TrainedNetwork {
        TrainedNetwork {
            network: Network::random(&[2, 1], 0.5, &mut Pcg64::seed_from_u64(1)),
            normalization: InputNormalization {
                sensor: [0.0, 1023.0],
                theta: [-3.0, 3.0],
                distance: [0.0, 0.1],
            },
            robot: "khepera".into(),
            seed: 4,
            samples: 100,
            final_error: 0.25,
        }
    }

    #[test]
    fn round_trips_exactly() {
        let net = sample();
        let text = net.to_json();
        let back = TrainedNetwork::from_json(&text, "khepera").expect("valid file");
        assert_eq!(back, net);
        assert_eq!(back.to_json(), text);
    }

    #[test]
    fn refuses_bad_files_with_typed_errors() {
        let text = sample().to_json();
        assert!(matches!(
            TrainedNetwork::from_json(&text, "nomad200"),
            Err(NetworkFileError::WrongRobot { .. })
        ));
        let v2 = text.replace("\"version\": 1", "\"version\": 2");
        assert_eq!(
            TrainedNetwork::from_json(&v2, "khepera"),
            Err(NetworkFileError::WrongVersion {
                found: 2,
                expected: 1
            })
        );
        assert!(matches!(
            TrainedNetwork::from_json(&text[..text.len() / 2], "khepera"),
            Err(NetworkFileError::Corrupt(_))
        ));
        assert!(matches!(
            TrainedNetwork::from_json("[1, 2]", "khepera"),
            Err(NetworkFileError::Corrupt(_))
        ));
        let shape = text.replace("\"hidden\": [\n    2,", "\"hidden\": [\n    3,");
        assert_ne!(shape, text);
        assert!(matches!(
            TrainedNetwork::from_json(&shape, "khepera"),
            Err(NetworkFileError::Inconsistent(_))
        ));
    }
}
