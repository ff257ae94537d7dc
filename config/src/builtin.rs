//! Files compiled into the binary: the robot presets and the benchmark
//! suites, so that `cogmap run` works on a fresh machine with no files
//! around it. (The built-in worlds are the simulator's: `cogmap_sim::builtin`.)

/// The shipped robot presets: `(name, TOML text)`.
pub const ROBOT_PRESETS: &[(&str, &str)] = &[
    ("khepera", include_str!("../robots/khepera.toml")),
    ("nomad200", include_str!("../robots/nomad200.toml")),
    // Calibration variations of the Khepera (`cogmap bench` suites).
    ("khepera-low", include_str!("../robots/khepera-low.toml")),
    (
        "khepera-spread",
        include_str!("../robots/khepera-spread.toml"),
    ),
];

/// The shipped benchmark suites of `cogmap bench`: `(name, TOML text)`.
pub const SUITES: &[(&str, &str)] = &[
    ("khepera", include_str!("../suites/khepera.toml")),
    ("khepera-base", include_str!("../suites/khepera-base.toml")),
    ("khepera-long", include_str!("../suites/khepera-long.toml")),
    ("nomad200", include_str!("../suites/nomad200.toml")),
    ("smoke", include_str!("../suites/smoke.toml")),
];

/// The TOML text of a shipped suite.
pub fn suite(name: &str) -> Option<&'static str> {
    SUITES.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// The TOML text of a robot preset.
pub fn robot_preset(name: &str) -> Option<&'static str> {
    ROBOT_PRESETS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
}

/// The names of the robot presets, for error messages.
pub fn robot_preset_names() -> Vec<&'static str> {
    ROBOT_PRESETS.iter().map(|(n, _)| *n).collect()
}
