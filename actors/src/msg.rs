//! Every message exchanged between actors, as Rust types.

pub use cogmap_drivers::{SensorFrame, VelocityCmd};
