//! Neural sensor interpretation (paper §III-A): the feed-forward network 𝒩
//! that maps ⟨s1, s2, s3, θ, d⟩ to Prob(occ | s), its training, its versioned
//! file format, the hand-made inverse sensor model it is compared with, and
//! the local occupancy grid 𝒢 integrated over time with Bayes' rule and
//! registered by odometry.
//!
//! Everything here is pure and synchronous (no tokio, no I/O): the
//! interpretation actor and the `cogmap train` / `eval-network` commands are
//! thin shells around it.

pub mod encoding;
pub mod file;
pub mod grid;
pub mod inverse_model;
pub mod network;
pub mod picture;
pub mod train;
