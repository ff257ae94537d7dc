//! Trained sensor-interpretation networks shipped with cogmap, compiled in,
//! so that the daemon interprets sensors out of the box. Each file was made
//! by `cogmap train` (the exact commands are in the README) and is checked
//! (format version, robot model) when loaded by `cogmap_actors::neural::file`.

/// The shipped networks: `(robot model name, JSON text)`.
pub const SHIPPED: &[(&str, &str)] = &[
    ("khepera", include_str!("../networks/khepera.json")),
    ("nomad200", include_str!("../networks/nomad200.json")),
    // The calibration variations of `cogmap bench` (config/robots/khepera-{low,spread}.toml).
    ("khepera-low", include_str!("../networks/khepera-low.json")),
    (
        "khepera-spread",
        include_str!("../networks/khepera-spread.json"),
    ),
];

/// The JSON text of the network shipped for a robot model, if any.
pub fn shipped(robot_name: &str) -> Option<&'static str> {
    SHIPPED
        .iter()
        .find(|(n, _)| *n == robot_name)
        .map(|(_, t)| *t)
}
