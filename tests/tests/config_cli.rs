//! `cogmap check-config` and `cogmap worlds` through the real binary: exit
//! codes (0 valid, 2 bad input) and error text `FILE:LINE:COL: KEY: MESSAGE`
//! for every class of bad input of docs/architecture.md §5.

use std::path::Path;

use cogmap_tests::{run_cogmap as run, scratch_dir as scratch};

fn repo_file(relative: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(relative)
        .display()
        .to_string()
}

/// Runs `check-config` on `text` written to `file_name` in a fresh
/// directory; expects exit 2 and returns the file's path and the stderr.
fn rejected(test: &str, file_name: &str, text: &str) -> (String, String) {
    let dir = scratch(test);
    let path = dir.join(file_name);
    std::fs::write(&path, text).expect("write config");
    let path = path.display().to_string();
    let out = run(&["check-config", &path]);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "stderr: {stderr}");
    assert!(out.stdout.is_empty(), "nothing on stdout for an error");
    (path, stderr)
}

#[test]
fn the_example_configs_are_ok() {
    for name in ["khepera-sim", "nomad200-sim", "khepera-serial"] {
        let path = repo_file(&format!("config/examples/{name}.toml"));
        let out = run(&["check-config", &path]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(stdout.lines().count(), 1, "one-line summary: {stdout}");
        assert!(stdout.contains(": OK: "), "{stdout}");
    }
    let out = run(&[
        "check-config",
        &repo_file("config/examples/nomad200-sim.toml"),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("`nomad200`") && stdout.contains("`office` (14.5 × 10.5 m"),
        "{stdout}"
    );
}

#[test]
fn an_empty_config_is_ok() {
    let dir = scratch("empty");
    let path = dir.join("empty.toml");
    std::fs::write(&path, "").expect("write");
    let out = run(&["check-config", &path.display().to_string()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0));
    assert!(
        stdout.contains("`khepera`") && stdout.contains("`lab`") && stdout.contains("real time"),
        "{stdout}"
    );
}

#[test]
fn an_unknown_key_exits_2_naming_line_column_and_key() {
    let (path, stderr) = rejected("unknown", "c.toml", "[sim]\nseed = 2\ncolour = \"red\"\n");
    assert!(
        stderr.contains(&format!("{path}:3:1: sim.colour: unknown field `colour`")),
        "{stderr}"
    );
}

#[test]
fn a_wrong_type_exits_2_naming_line_column_and_key() {
    let (path, stderr) = rejected("type", "c.toml", "[driver]\nbaud = \"fast\"\n");
    assert!(
        stderr.contains(&format!("{path}:2:8: driver.baud: invalid type")),
        "{stderr}"
    );
}

#[test]
fn an_out_of_range_value_exits_2_naming_line_column_and_key() {
    let (path, stderr) = rejected("range", "c.toml", "\n[rates]\nsensor_poll_hz = 0.0\n");
    assert!(
        stderr.contains(&format!(
            "{path}:3:18: rates.sensor_poll_hz: must be a positive number"
        )),
        "{stderr}"
    );
    let (path, stderr) = rejected(
        "baud",
        "c.toml",
        "[driver]\nkind = \"khepera-serial\"\nbaud = 4800\n",
    );
    assert!(
        stderr.contains(&format!(
            "{path}:3:8: driver.baud: 4800 is not a Khepera baud rate"
        )),
        "{stderr}"
    );
}

#[test]
fn an_unknown_world_exits_2_pointing_at_the_value() {
    let (path, stderr) = rejected("world", "c.toml", "[sim]\nseed = 1\nworld = \"atlantis\"\n");
    assert!(
        stderr.contains(&format!("{path}:3:9: sim.world: unknown world `atlantis`")),
        "{stderr}"
    );
    assert!(stderr.contains("lab, office, corridor"), "{stderr}");
}

#[test]
fn an_unknown_robot_preset_exits_2_pointing_at_the_value() {
    let (path, stderr) = rejected("robot", "c.toml", "[robot]\nmodel = \"pioneer\"\n");
    assert!(
        stderr.contains(&format!("{path}:2:9: robot.model: unknown robot `pioneer`")),
        "{stderr}"
    );
    assert!(stderr.contains("khepera, nomad200"), "{stderr}");
}

#[test]
fn a_missing_file_exits_2_naming_it() {
    let dir = scratch("missing");
    let path = dir.join("absent.toml").display().to_string();
    let out = run(&["check-config", &path]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr.contains(&path) && stderr.contains("No such file"),
        "{stderr}"
    );

    // A world file the config names but that is not there: at the key.
    let (path, stderr) = rejected(
        "missing-world",
        "c.toml",
        "[sim]\nworld = \"maps/gone.toml\"\n",
    );
    assert!(
        stderr.contains(&format!("{path}:2:9: sim.world: cannot read")),
        "{stderr}"
    );
    assert!(stderr.contains("gone.toml"), "{stderr}");
}

#[test]
fn a_toml_syntax_error_exits_2_naming_line_and_column() {
    let (path, stderr) = rejected("syntax", "c.toml", "[sim]\nseed = 1\nworld = lab\n");
    // The spanned parse recovers from the error, so the key is named too.
    assert!(
        stderr.contains(&format!(
            "{path}:3:9: sim.world: string values must be quoted"
        )),
        "{stderr}"
    );
    let (path, stderr) = rejected(
        "syntax-header",
        "c.toml",
        "[sim]
seed = 1
[rates
",
    );
    assert!(
        stderr.contains(&format!("{path}:3:7: -: unclosed table")),
        "{stderr}"
    );
}

/// A config naming `world.toml` beside it, for world validation errors.
fn world_rejected(test: &str, world: &str) -> (String, String) {
    let dir = scratch(test);
    let world_path = dir.join("world.toml");
    std::fs::write(&world_path, world).expect("write world");
    std::fs::write(dir.join("c.toml"), "[sim]\nworld = \"world.toml\"\n").expect("write config");
    let out = run(&["check-config", &dir.join("c.toml").display().to_string()]);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    (world_path.display().to_string(), stderr)
}

const WORLD_HEAD: &str = "name = \"w\"\nbounds = [0.0, 0.0, 1.0, 0.6]\nstart = [0.1, 0.1, 0.0]\n\n[[obstacle]]\nrect = [0.3, 0.2, 0.4, 0.3]\n\n[[obstacle]]\n";

#[test]
fn world_errors_name_the_obstacle() {
    let (path, stderr) = world_rejected(
        "outside",
        &format!("{WORLD_HEAD}rect = [0.8, 0.5, 1.1, 0.6]\n"),
    );
    assert!(
        stderr.contains(&format!("{path}:9:8: obstacle[1].rect: obstacle[1]")),
        "{stderr}"
    );
    assert!(stderr.contains("outside the bounds"), "{stderr}");

    let (path, stderr) = world_rejected(
        "zero",
        &format!("{WORLD_HEAD}rect = [0.8, 0.5, 0.8, 0.6]\n"),
    );
    assert!(
        stderr.contains(&format!("{path}:9:8: obstacle[1].rect:")),
        "{stderr}"
    );
    assert!(stderr.contains("zero or negative size"), "{stderr}");

    let blocked = WORLD_HEAD.replace("start = [0.1, 0.1, 0.0]", "start = [0.35, 0.25, 0.0]");
    let (path, stderr) =
        world_rejected("start", &format!("{blocked}rect = [0.8, 0.5, 0.9, 0.6]\n"));
    assert!(stderr.contains(&format!("{path}:3:9: start:")), "{stderr}");
    assert!(stderr.contains("inside obstacle[0]"), "{stderr}");
}

#[test]
fn robot_file_errors_name_file_line_and_key() {
    let dir = scratch("robot-file");
    let robot = cogmap_config::builtin::robot_preset("khepera")
        .expect("preset")
        .replace("cells = 14", "cells = 1");
    let robot_path = dir.join("bot.toml");
    std::fs::write(&robot_path, &robot).expect("write robot");
    std::fs::write(dir.join("c.toml"), "[robot]\nmodel = \"bot.toml\"\n").expect("write config");
    let out = run(&["check-config", &dir.join("c.toml").display().to_string()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    let line = robot[..robot.find("cells = 1").expect("edited")]
        .matches('\n')
        .count()
        + 1;
    assert!(
        stderr.contains(&format!(
            "{}:{line}:9: local_grid.cells: must be in [2, 256], got",
            robot_path.display()
        )),
        "{stderr}"
    );
}

#[test]
fn worlds_lists_the_built_in_worlds_with_sizes() {
    let out = run(&["worlds"]);
    assert_eq!(out.status.code(), Some(0));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = |name: &str| {
        stdout
            .lines()
            .find(|l| l.split_whitespace().next() == Some(name))
            .unwrap_or_else(|| panic!("{name} not listed in {stdout}"))
            .to_string()
    };
    assert!(line("lab").contains("1.0 × 0.6 m"));
    assert!(line("office").contains("14.5 × 10.5 m"));
    assert!(line("corridor").contains("20.0 × 2.5 m"));
    assert!(line("corridor").contains("12 obstacles"));
    assert!(line("khepera-rooms").contains("obstacles"));
}

#[test]
fn what_the_daemon_would_load_later_is_checked_too() {
    // A tracing filter that does not parse: the daemon would fail at start.
    let (path, stderr) = rejected("filter", "c.toml", "[log]\nfilter = \"cogmap=[\"\n");
    assert!(
        stderr.contains(&format!("{path}:2:10: log.filter:")) && stderr.contains("tracing filter"),
        "{stderr}"
    );
    // A network file that is missing, corrupt, or for another robot.
    let (path, stderr) = rejected(
        "network-missing",
        "c.toml",
        "[neural]\nnetwork = \"nowhere.json\"\n",
    );
    assert!(
        stderr.contains(&format!("{path}:2:11: neural.network:"))
            && stderr.contains("nowhere.json"),
        "{stderr}"
    );
    let dir = scratch("network-corrupt");
    std::fs::write(dir.join("net.json"), "{ not json").expect("write");
    let path = dir.join("c.toml");
    std::fs::write(&path, "[neural]\nnetwork = \"net.json\"\n").expect("write");
    let out = run(&["check-config", &path.display().to_string()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("neural.network") && stderr.contains("not a cogmap network file"),
        "{stderr}"
    );
    let (_, stderr) = rejected(
        "network-other-robot",
        "c.toml",
        &format!(
            "[robot]\nmodel = \"nomad200\"\n[sim]\nworld = \"office\"\n[neural]\nnetwork = {:?}\n",
            repo_file("config/networks/khepera.json")
        ),
    );
    assert!(
        stderr.contains(":6:11: neural.network:") && stderr.contains("trained for robot `khepera`"),
        "{stderr}"
    );
    // A state directory that is a file would fail only at shutdown.
    let dir = scratch("state-file");
    std::fs::write(dir.join("not-a-dir"), "").expect("write");
    let path = dir.join("c.toml");
    let state = dir.join("not-a-dir");
    std::fs::write(
        &path,
        format!("[state]\ndir = {:?}\n", state.display().to_string()),
    )
    .expect("write");
    let out = run(&["check-config", &path.display().to_string()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(":2:7: state.dir:") && stderr.contains("not a directory"),
        "{stderr}"
    );
    // The Khepera protocol cannot drive a synchro-drive robot with sonars.
    let (path, stderr) = rejected(
        "serial-nomad",
        "c.toml",
        "[driver]\nkind = \"khepera-serial\"\n[robot]\nmodel = \"nomad200\"\n",
    );
    assert!(
        stderr.contains(&format!("{path}:4:9: robot.model:")) && stderr.contains("khepera-serial"),
        "{stderr}"
    );
}
