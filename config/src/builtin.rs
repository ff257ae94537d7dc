//! Files compiled into the binary: the robot presets and the built-in worlds,
//! so that `cogmap run` works on a fresh machine with no files around it.

/// The shipped robot presets: `(name, TOML text)`.
pub const ROBOT_PRESETS: &[(&str, &str)] = &[
    ("khepera", include_str!("../robots/khepera.toml")),
    ("nomad200", include_str!("../robots/nomad200.toml")),
];

/// The built-in worlds: `(name, TOML text)`.
pub const WORLDS: &[(&str, &str)] = &[
    ("lab", include_str!("../worlds/lab.toml")),
    ("office", include_str!("../worlds/office.toml")),
    ("corridor", include_str!("../worlds/corridor.toml")),
];

/// The TOML text of a robot preset.
pub fn robot_preset(name: &str) -> Option<&'static str> {
    ROBOT_PRESETS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
}

/// The TOML text of a built-in world.
pub fn world(name: &str) -> Option<&'static str> {
    WORLDS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}
