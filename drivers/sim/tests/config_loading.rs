//! Loading whole configuration, robot and world files: every bad-input
//! class names file, line, column and key; the shipped files all load.

use std::path::{Path, PathBuf};

use cogmap_config::schema::{DriverKind, LogFormat, RestartPolicy};
use cogmap_config::{builtin, Config, ConfigError, RobotModel, SensorKind};
use cogmap_sim::World;

/// The error of `src` as `(line, column, key, message)`; fails unless `Invalid`.
fn invalid(src: &str) -> (usize, usize, String, String) {
    match cogmap_sim::config_from_toml_str(src, "test.toml") {
        Err(ConfigError::Invalid {
            origin,
            line,
            column,
            key,
            message,
        }) => {
            assert_eq!(origin, "test.toml");
            (line, column, key, message)
        }
        other => panic!("expected an Invalid error for {src:?}, got {other:?}"),
    }
}

/// A fresh scratch directory for this test, under the target directory's temp.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cogmap-config-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

fn config_dir() -> &'static Path {
    // The config crate's directory: its examples and robots.
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../config"))
}

#[test]
fn an_empty_file_is_the_embedded_default() {
    let parsed = cogmap_sim::config_from_toml_str("", "empty.toml").expect("empty is valid");
    let default = Config::embedded_default();
    assert_eq!(parsed, default);
    assert_eq!(default.robot.model, "khepera");
    assert_eq!(default.driver.kind, DriverKind::Sim);
    assert_eq!(default.sim.world, "lab");
    assert!(default.sim.real_time);
    assert_eq!(default.log.format, LogFormat::Pretty);

    let dir = scratch("empty");
    let path = dir.join("empty.toml");
    std::fs::write(&path, "# nothing set\n").expect("write");
    let loaded = cogmap_sim::load_config(&path).expect("empty file is valid");
    assert_eq!(loaded.base_dir.as_deref(), Some(dir.as_path()));
    assert_eq!(
        Config {
            base_dir: None,
            ..loaded
        },
        default
    );
}

#[test]
fn the_embedded_default_resolves_to_a_khepera_in_the_lab() {
    let config = Config::embedded_default();
    let robot = config.robot_model().expect("preset");
    let world = World::of_config(&config).expect("built-in world");
    assert_eq!(robot.name, "khepera");
    assert_eq!(world.name, "lab");
    assert!(world.check_start_clearance(robot.body_radius).is_ok());
}

#[test]
fn the_example_configs_load() {
    let examples = config_dir().join("examples");
    let mut names: Vec<String> = std::fs::read_dir(&examples)
        .expect("examples dir")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "khepera-low-sim.toml",
            "khepera-serial.toml",
            "khepera-sim.toml",
            "khepera-spread-sim.toml",
            "nomad200-sim.toml"
        ]
    );
    for name in &names {
        let config =
            cogmap_sim::load_config(&examples.join(name)).unwrap_or_else(|e| panic!("{e}"));
        config.robot_model().expect("robot resolves");
        World::of_config(&config).expect("world resolves");
    }
    let serial = cogmap_sim::load_config(&examples.join("khepera-serial.toml")).expect("valid");
    assert_eq!(serial.driver.kind, DriverKind::KheperaSerial);
    assert_eq!(serial.driver.baud, 9600);
    let nomad = cogmap_sim::load_config(&examples.join("nomad200-sim.toml")).expect("valid");
    assert_eq!(nomad.robot_model().expect("preset").name, "nomad200");
    assert_eq!(World::of_config(&nomad).expect("world").name, "office");
    assert_eq!(
        nomad.supervisor.policy.get("explore"),
        Some(&RestartPolicy::Transient)
    );
    assert!(!nomad.sim.real_time);
    // The calibration variations name their robot files, whose networks ship.
    for (file, robot) in [
        ("khepera-low-sim.toml", "khepera-low"),
        ("khepera-spread-sim.toml", "khepera-spread"),
    ] {
        let config = cogmap_sim::load_config(&examples.join(file)).expect("valid");
        let model = config.robot_model().expect("robot file");
        assert_eq!(model.name, robot);
        assert!(cogmap_config::networks::shipped(robot).is_some(), "{robot}");
    }
}

#[test]
fn the_presets_have_the_documented_figures() {
    let khepera = RobotModel::resolve("khepera").expect("preset");
    assert_eq!(khepera.body_radius, 0.0275);
    assert_eq!(khepera.drive.encoder_resolution, 0.00008);
    // 600 pulses of 0.08 mm make one wheel turn.
    let circumference = std::f64::consts::PI * khepera.drive.wheel_diameter;
    assert!((circumference - 600.0 * 0.00008).abs() < 1e-5);
    assert_eq!(khepera.sensors.len(), 8);
    assert!(khepera.sensors.iter().all(|s| s.kind == SensorKind::Ir));
    let gains: Vec<f64> = khepera.sensors.iter().map(|s| s.gain).collect();
    let offsets: Vec<f64> = khepera.sensors.iter().map(|s| s.offset).collect();
    let spread = |v: &[f64]| {
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!(spread(&gains) > 0.1, "IR gains differ: {gains:?}");
    assert!(
        spread(&offsets) >= 20.0,
        "IR offsets differ by tens of counts: {offsets:?}"
    );
    assert_eq!(khepera.interpretation_kind(), SensorKind::Ir);
    assert_eq!(khepera.interpretation_sensors().len(), 8);

    let nomad = RobotModel::resolve("nomad200").expect("preset");
    assert_eq!(nomad.body_radius, 0.265);
    let count = |k: SensorKind| nomad.sensors.iter().filter(|s| s.kind == k).count();
    assert_eq!(count(SensorKind::Sonar), 16);
    assert_eq!(count(SensorKind::Ir), 16);
    assert_eq!(count(SensorKind::Bump), 20);
    assert_eq!(nomad.sonar.range_min, 0.15);
    assert_eq!(nomad.sonar.range_max, 6.5);
    assert!((nomad.ir.range_max - 0.40).abs() < 1e-12);
    // The network reads the sonars, which come first in the readings.
    let used: Vec<usize> = nomad
        .interpretation_sensors()
        .iter()
        .map(|(i, _)| *i)
        .collect();
    assert_eq!(used, (0..16).collect::<Vec<_>>());
    for (i, (_, s)) in nomad.interpretation_sensors().iter().enumerate() {
        assert!((s.heading_deg.rem_euclid(360.0) - 22.5 * i as f64).abs() < 1e-9);
    }
}

#[test]
fn an_unknown_key_names_its_line_column_and_key() {
    let (line, column, key, message) = invalid("[sim]\nseed = 3\nwrold = \"lab\"\n");
    assert_eq!((line, column, key.as_str()), (3, 1, "sim.wrold"));
    assert!(message.contains("unknown field `wrold`"), "{message}");
    let (line, column, key, _) = invalid("\n\n[telemetry]\nx = 1\n");
    assert_eq!((line, column, key.as_str()), (3, 2, "telemetry"));
}

#[test]
fn a_wrong_type_names_its_line_column_and_key() {
    let (line, column, key, message) = invalid("[sim]\nseed = \"one\"\n");
    assert_eq!((line, column, key.as_str()), (2, 8, "sim.seed"));
    assert!(message.contains("invalid type"), "{message}");
    let (line, column, key, message) = invalid("[log]\nformat = \"xml\"\n");
    assert_eq!((line, column, key.as_str()), (2, 10, "log.format"));
    assert!(
        message.contains("pretty") && message.contains("json"),
        "{message}"
    );
    let (_, _, key, _) = invalid("[sim.odometry]\nslip = true\n");
    assert_eq!(key, "sim.odometry.slip");
}

#[test]
fn out_of_range_values_name_their_line_column_and_key() {
    let cases: &[(&str, (usize, usize), &str, &str)] = &[
        (
            "[rates]\nmotion_hz = -1.0\n",
            (2, 13),
            "rates.motion_hz",
            "positive",
        ),
        ("[driver]\nbaud = 14400\n", (2, 8), "driver.baud", "115200"),
        (
            "[supervisor]\nbackoff_initial_ms = 9000\nbackoff_max_ms = 100\n",
            (2, 22),
            "supervisor.backoff_initial_ms",
            "exceeds",
        ),
        (
            "[supervisor]\nintensity_restarts = 0\n",
            (2, 22),
            "supervisor.intensity_restarts",
            "positive",
        ),
        (
            "[supervisor.policy]\nmotion = \"permanent\"\nplanner = \"transient\"\n",
            (3, 11),
            "supervisor.policy.planner",
            "not an actor",
        ),
        (
            "[sim.odometry]\nslip = 1.5\n",
            (2, 8),
            "sim.odometry.slip",
            "[0, 1)",
        ),
        ("[sim]\nstep_ms = 0\n", (2, 11), "sim.step_ms", "positive"),
        (
            "[sim]\nstep_ms = 5000\n",
            (2, 11),
            "sim.step_ms",
            "at most 1000",
        ),
        (
            "[rates]\nsensor_poll_hz = 1e-300\n",
            (2, 18),
            "rates.sensor_poll_hz",
            "[0.1, 1000]",
        ),
        (
            "[rates]\nmotion_hz = 1e6\n",
            (2, 13),
            "rates.motion_hz",
            "[0.1, 1000]",
        ),
        (
            "[neural.training]\nsamples = 1000000000\n",
            (2, 11),
            "neural.training.samples",
            "[10, 2000000]",
        ),
        (
            "[log]\nfilter = \"cogmap=loud\"\n",
            (2, 10),
            "log.filter",
            "level",
        ),
        (
            "[log]\nstatus_interval_s = 0\n",
            (2, 21),
            "log.status_interval_s",
            "between 0.1 and 86400",
        ),
    ];
    for (src, (line, column), key, needle) in cases {
        let (l, c, k, m) = invalid(src);
        assert_eq!((l, c, k.as_str()), (*line, *column, *key), "{src}");
        assert!(m.contains(needle), "{src}: {m}");
    }
}

#[test]
fn an_unknown_world_or_robot_points_at_its_value_and_lists_the_known_names() {
    let (line, column, key, message) =
        invalid("[robot]\nmodel = \"khepera\"\n[sim]\nworld = \"moon\"\n");
    assert_eq!((line, column, key.as_str()), (4, 9, "sim.world"));
    assert!(
        message.contains("`moon`") && message.contains("lab, office, corridor"),
        "{message}"
    );
    let (line, column, key, message) = invalid("[robot]\nmodel = \"roomba\"\n");
    assert_eq!((line, column, key.as_str()), (2, 9, "robot.model"));
    assert!(message.contains("khepera, nomad200"), "{message}");
}

#[test]
fn a_missing_referenced_file_points_at_the_key() {
    let (line, column, key, message) = invalid("[sim]\nworld = \"worlds/nowhere.toml\"\n");
    assert_eq!((line, column, key.as_str()), (2, 9, "sim.world"));
    assert!(message.contains("nowhere.toml"), "{message}");
}

#[test]
fn a_missing_config_file_is_an_io_error_naming_it() {
    let path = Path::new("/nonexistent/cogmap.toml");
    match cogmap_sim::load_config(path) {
        Err(e @ ConfigError::Io { .. }) => {
            assert!(e.to_string().contains("/nonexistent/cogmap.toml"))
        }
        other => panic!("expected Io, got {other:?}"),
    }
}

#[test]
fn a_syntax_error_names_line_and_column() {
    let (line, column, key, message) = invalid("[sim]\nseed = 3\nworld = \"lab\n");
    assert_eq!((line, key.as_str()), (3, "-"));
    assert!(column >= 9, "column {column}");
    assert!(!message.is_empty());
    let (line, column, key, _) = invalid("[sim\n");
    assert_eq!((line, column, key.as_str()), (1, 5, "-"));
    let (line, column, key, message) = invalid("[sim]\nseed = 1x\n");
    assert_eq!((line, column, key.as_str()), (2, 8, "sim.seed"));
    assert!(message.contains("quoted"), "{message}");
    // A key written twice is named, at its second occurrence.
    let (line, column, _, message) = invalid("[sim]\nworld = \"lab\"\nworld = \"office\"\n");
    assert_eq!((line, column), (3, 1));
    assert_eq!(message, "duplicate key `world`");
}

#[test]
fn the_error_text_is_file_line_column_key_message() {
    let err = cogmap_sim::config_from_toml_str("[sim]\nseed = -4\n", "my.toml")
        .expect_err("negative seed");
    let text = err.to_string();
    assert!(text.starts_with("my.toml:2:8: sim.seed: "), "{text}");
}

#[test]
fn relative_world_and_robot_paths_resolve_from_the_config_directory() {
    let dir = scratch("relative");
    std::fs::create_dir_all(dir.join("worlds")).expect("mkdir");
    std::fs::write(
        dir.join("worlds/box.toml"),
        "name = \"box\"\nbounds = [0.0, 0.0, 2.0, 1.0]\nstart = [0.5, 0.5, 0.0]\n",
    )
    .expect("write world");
    let mut robot = builtin::robot_preset("khepera")
        .expect("preset")
        .to_string();
    robot = robot.replacen("name = \"khepera\"", "name = \"my-khepera\"", 1);
    std::fs::write(dir.join("bot.toml"), robot).expect("write robot");
    std::fs::write(
        dir.join("cogmap.toml"),
        "[robot]\nmodel = \"bot.toml\"\n[sim]\nworld = \"worlds/box.toml\"\n",
    )
    .expect("write config");
    let config = cogmap_sim::load_config(&dir.join("cogmap.toml")).expect("valid");
    assert_eq!(World::of_config(&config).expect("world").name, "box");
    assert_eq!(config.robot_model().expect("robot").name, "my-khepera");
}

#[test]
fn errors_inside_a_referenced_world_file_name_that_file() {
    let dir = scratch("badworld");
    let world_path = dir.join("bad.toml");
    std::fs::write(
        &world_path,
        "name = \"bad\"\nbounds = [0.0, 0.0, 2.0, 1.0]\nstart = [0.5, 0.5, 0.0]\n\n[[obstacle]]\nrect = [1.0, 0.2, 1.5, 0.4]\n\n[[obstacle]]\nrect = [1.8, 0.2, 2.5, 0.4]\n",
    )
    .expect("write world");
    std::fs::write(dir.join("cogmap.toml"), "[sim]\nworld = \"bad.toml\"\n").expect("write config");
    match cogmap_sim::load_config(&dir.join("cogmap.toml")) {
        Err(ConfigError::Invalid {
            origin,
            line,
            column,
            key,
            message,
        }) => {
            assert_eq!(Path::new(&origin), world_path.as_path());
            assert_eq!((line, column, key.as_str()), (9, 8, "obstacle[1].rect"));
            assert!(
                message.contains("obstacle[1]") && message.contains("outside"),
                "{message}"
            );
        }
        other => panic!("expected Invalid, got {other:?}"),
    }
}

#[test]
fn a_robot_too_big_for_the_start_pose_is_refused_in_simulation() {
    let (line, column, key, message) =
        invalid("[robot]\nmodel = \"nomad200\"\n[sim]\nworld = \"lab\"\n");
    assert_eq!((line, column, key.as_str()), (4, 9, "sim.world"));
    assert!(message.contains("body radius"), "{message}");
    // The world is irrelevant to a real robot on a serial link.
    cogmap_sim::config_from_toml_str(
        "[robot]\nmodel = \"nomad200\"\n[driver]\nkind = \"khepera-serial\"\n[sim]\nworld = \"lab\"\n",
        "x.toml",
    )
    .expect("valid for a real robot");
}

fn robot_error(edit: impl Fn(String) -> String) -> (usize, String, String) {
    let src = edit(
        builtin::robot_preset("khepera")
            .expect("preset")
            .to_string(),
    );
    match RobotModel::from_toml_str(&src, "bot.toml") {
        Err(ConfigError::Invalid {
            line, key, message, ..
        }) => (line, key, message),
        other => panic!("expected Invalid, got {other:?}"),
    }
}

fn line_of(text: &str, needle: &str, nth: usize) -> usize {
    let offset = text.match_indices(needle).nth(nth).expect("needle").0;
    text[..offset].matches('\n').count() + 1
}

#[test]
fn robot_file_errors_name_the_key() {
    let preset = builtin::robot_preset("khepera").expect("preset");
    let (line, key, _) = robot_error(|s| s.replace("body_radius = 0.0275", "body_radius = 0.0"));
    assert_eq!(
        (line, key.as_str()),
        (line_of(preset, "body_radius", 0), "body_radius")
    );

    let (_, key, message) = robot_error(|s| s.replace("wheel_base = 0.053", "wheel_base = 0.0"));
    assert_eq!(key, "drive.wheel_base");
    assert!(message.contains("differential"), "{message}");

    let (line, key, message) = robot_error(|s| s.replace("[0.030, 275.0]", "[0.030, 475.0]"));
    assert_eq!(key, "ir.response[3]");
    assert_eq!(line, line_of(preset, "[0.030, 275.0]", 0));
    assert!(message.contains("must not increase"), "{message}");

    let (_, key, _) = robot_error(|s| s.replace("[0.040, 190.0]", "[0.025, 190.0]"));
    assert_eq!(key, "ir.response[4]");

    let (line, key, _) =
        robot_error(|s| s.replacen("aperture_deg = 30.0", "aperture_deg = 360.0", 3));
    assert_eq!(key, "sensor[0].aperture_deg");
    assert_eq!(line, line_of(preset, "aperture_deg", 0));

    let (_, key, message) =
        robot_error(|s| s.replace("x = 0.0245\ny = 0.0055", "x = 24.5\ny = 0.0055"));
    assert_eq!(key, "sensor[2].x");
    assert!(message.contains("outside the body"), "{message}");

    let (_, key, _) = robot_error(|s| s.replace("rays = 5", "rays = 0"));
    assert_eq!(key, "ir.rays");
    let (_, key, message) = robot_error(|s| s.replace("rays = 5", "rays = 100000000"));
    assert_eq!(key, "ir.rays");
    assert!(message.contains("[1, 64]"), "{message}");
    let (_, key, _) = robot_error(|s| s.replace("cells = 14", "cells = 1"));
    assert_eq!(key, "local_grid.cells");
    let (_, key, message) = robot_error(|s| s.replace("cells = 14", "cells = 100000"));
    assert_eq!(key, "local_grid.cells");
    assert!(message.contains("[2, 256]"), "{message}");
    let (_, key, _) = robot_error(|s| s.replace("cell_size = 0.01", "cell_size = -0.01"));
    assert_eq!(key, "local_grid.cell_size");
    let (_, key, message) =
        robot_error(|s| s.replace("kind = \"differential\"", "kind = \"tracked\""));
    assert_eq!(key, "drive.kind");
    assert!(
        message.contains("differential") && message.contains("synchro"),
        "{message}"
    );
}

#[test]
fn every_built_in_world_loads_by_name() {
    for name in cogmap_sim::builtin::world_names() {
        let w = World::resolve(name).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(w.name, name);
    }
    assert_eq!(
        cogmap_sim::builtin::training_worlds("khepera")
            .expect("valid")
            .len(),
        3
    );
    assert_eq!(
        cogmap_sim::builtin::test_worlds("nomad200")
            .expect("valid")
            .len(),
        2
    );
}
