//! The `[explore]` section of the configuration.

use serde::{Deserialize, Serialize};

/// Parameters of the explore subsystem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ExploreSection {}
