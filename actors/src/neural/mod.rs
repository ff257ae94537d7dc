//! Neural sensor interpretation (paper §III-A): the feed-forward network 𝒩
//! that maps ⟨s1, s2, s3, θ, d⟩ to Prob(occ | s), its training, its versioned
//! file format, the hand-made inverse sensor model it is compared with, and
//! the local occupancy grid 𝒢 integrated over time with Bayes' rule and
//! registered by odometry.
//!
//! - [`network`]: weights and the forward pass.
//! - [`train`]: back-propagation with momentum, η cycles, incremental growth.
//! - [`encoding`]: the grid's geometry and each cell's input encoding
//!   ([`encoding::GridLayout`], built from a robot model).
//! - [`file`](mod@file): the network file ([`file::TrainedNetwork::from_json`] refuses
//!   corrupt files, other versions and other robots).
//! - [`grid`]: the whole-grid interpreter, the integrated grid, and
//!   [`grid::LocalGridBuilder`], the interpretation actor's core:
//!   `observe(odometry_pose, readings)` then `robot_frame()`.
//! - [`inverse_model`]: the Probabilistic Robotics table 9.2 baseline.
//! - [`picture`]: SVG of a grid (Fig. 3b) and of per-cell errors (Fig. 11b).
//!
//! Everything here is pure and synchronous (no tokio, no I/O): the
//! interpretation actor and the `cogmap train` / `eval-network` commands are
//! thin shells around it. The daemon finds its network with
//! `cogmap_runtime::training::resolve_network`.

pub mod encoding;
pub mod file;
pub mod grid;
pub mod inverse_model;
pub mod network;
pub mod picture;
pub mod train;
