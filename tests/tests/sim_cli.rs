//! `cogmap sim` through the real binary: the JSON report carries the
//! docs/architecture.md §5 fields; the same seed gives the same report (`wall_time_s`
//! and `speedup` apart); the SVG shows world and trajectory; exceeding the restart
//! intensity with `--inject-panic` exits 70 after writing the report;
//! malformed arguments exit 2.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use serde_json::Value;

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cogmap-it-simcli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// The `cogmap` binary, built once per test process (the tests crate is
/// not the binary's package, so cargo does not build it for us).
fn cogmap() -> &'static PathBuf {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let status = Command::new(cargo)
            .current_dir(&root)
            .args(["build", "-p", "cogmap-runtime", "--bin", "cogmap"])
            .status()
            .expect("cargo runs");
        assert!(status.success(), "building the cogmap binary failed");
        let target = std::env::var_os("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| root.join("target"));
        target.join("debug").join("cogmap")
    })
}

/// A config that keeps the state directory inside `dir`, plus `extra` TOML.
fn config(dir: &Path, extra: &str) -> PathBuf {
    let path = dir.join("cogmap.toml");
    std::fs::write(
        &path,
        format!(
            "[state]\ndir = {:?}\n{extra}",
            dir.join("state").display().to_string()
        ),
    )
    .expect("config written");
    path
}

fn sim(dir: &Path, config: &Path, args: &[&str]) -> Output {
    Command::new(cogmap())
        .current_dir(dir)
        .arg("sim")
        .arg("--config")
        .arg(config)
        .args(args)
        .env_remove("RUST_LOG")
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("cogmap runs")
}

/// Asserts that a `cogmap` run exited 0, showing its errors if not.
fn assert_succeeded(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn report(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("report written")).expect("JSON")
}

#[test]
fn the_report_has_the_design_fields_and_the_same_seed_gives_the_same_report() {
    let dir = temp_dir("report");
    let cfg = config(&dir, "");
    let run = |name: &str, seed: &str| {
        let out = sim(
            &dir,
            &cfg,
            &[
                "--seed",
                seed,
                "--duration",
                "90",
                "--report",
                name,
                "--svg",
                "run.svg",
            ],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let summary = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(summary.contains("90.0 sim s"), "{summary}");
        report(&dir.join(name))
    };
    let a = run("a.json", "3");
    for (key, check) in [
        ("world", Value::is_string as fn(&Value) -> bool),
        ("robot", Value::is_string),
        ("seed", Value::is_u64),
        ("explorer", Value::is_string),
        ("partitions", Value::is_u64),
        ("free_partitions", Value::is_u64),
        ("error", Value::is_f64),
        ("coverage", Value::is_f64),
        ("sim_time_s", Value::is_f64),
        ("wall_time_s", Value::is_f64),
        ("distance_m", Value::is_f64),
        ("obstacles_modelled", Value::is_u64),
        ("actor_restarts", Value::is_u64),
        ("utility_curve", Value::is_array),
        ("collisions", Value::is_u64),
        ("escalated", Value::is_boolean),
        ("coverage_curve", Value::is_array),
        ("error_curve", Value::is_array),
        ("time_to_coverage", Value::is_object),
        ("distance_to_coverage", Value::is_object),
        ("modelling", Value::is_object),
        ("p_min", Value::is_u64),
        ("false_free_area_m2", Value::is_f64),
        ("false_occupied_area_m2", Value::is_f64),
        ("uncovered_area_m2", Value::is_f64),
        ("partitions_over_p_min", Value::is_f64),
        ("speedup", Value::is_f64),
    ] {
        assert!(check(&a[key]), "field {key} missing or mistyped in {a:#}");
    }
    assert_eq!(a["world"], "lab");
    assert_eq!(a["robot"], "khepera");
    assert_eq!(a["seed"], 3);
    assert_eq!(a["explorer"], "active");
    assert_eq!(a["sim_time_s"], 90.0);
    // The learned map's figures are consistent (loop_sim.rs checks what is learned).
    let (error, coverage) = (
        a["error"].as_f64().unwrap_or(-1.0),
        a["coverage"].as_f64().unwrap_or(-1.0),
    );
    assert!(
        (0.0..=1.0).contains(&error) && (0.0..=1.0).contains(&coverage),
        "{a:#}"
    );
    assert!(
        a["free_partitions"].as_u64() <= a["partitions"].as_u64(),
        "{a:#}"
    );
    // Boundary following is slow: the robot still moves a metre in 90 s.
    assert!(a["distance_m"].as_f64().expect("number") > 0.5, "{a:#}");
    assert_eq!(a["collisions"], 0);
    assert_eq!(a["escalated"], false);

    let svg = std::fs::read_to_string(dir.join("run.svg")).expect("svg written");
    assert!(svg.contains("<svg") && svg.contains("<polyline"), "{svg}");
    // Every obstacle of the lab is drawn (the map is empty: no partitions).
    let lab = cogmap_sim::World::resolve("lab").expect("built-in");
    assert!(svg.contains("id=\"world\""), "{svg}");
    assert!(svg.matches("<rect").count() > lab.obstacles.len(), "{svg}");
    // e's parts add up to A_e over the bounds' area.
    let parts: f64 = [
        "false_free_area_m2",
        "false_occupied_area_m2",
        "uncovered_area_m2",
    ]
    .iter()
    .map(|k| a[*k].as_f64().unwrap_or(f64::NAN))
    .sum();
    assert!(
        (parts / lab.bounds.area() - error).abs() < 1e-9,
        "parts {parts} m² over {} m² is not e {error}",
        lab.bounds.area()
    );

    let mut b = run("b.json", "3");
    let mut a_same = a.clone();
    a_same["wall_time_s"] = Value::Null;
    b["wall_time_s"] = Value::Null;
    a_same["speedup"] = Value::Null;
    b["speedup"] = Value::Null;
    assert_eq!(a_same, b, "same seed, different report");
    let c = run("c.json", "4");
    assert_ne!(a["distance_m"], c["distance_m"], "the seed has no effect");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn exceeding_the_restart_intensity_exits_70_after_writing_the_report() {
    let dir = temp_dir("escalate");
    let cfg = config(
        &dir,
        "[supervisor]\nintensity_restarts = 2\nintensity_period_s = 10.0\n",
    );
    let out = sim(
        &dir,
        &cfg,
        &[
            "--duration",
            "60",
            "--report",
            "r.json",
            "--inject-panic",
            "motion@2.0",
            "--inject-panic",
            "motion@2.5",
            "--inject-panic",
            "motion@3.0",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(70), "{stderr}");
    assert!(stderr.contains("restart intensity exceeded"), "{stderr}");
    // The panics are logged through tracing, inside the actor's span.
    let panics: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("ERROR") && l.contains("panic=injected panic in motion"))
        .collect();
    assert_eq!(panics.len(), 3, "{stderr}");
    assert!(panics[2].contains("generation=2"), "{}", panics[2]);
    assert!(stderr.contains("escalation"), "{stderr}");
    let r = report(&dir.join("r.json"));
    assert_eq!(r["escalated"], true);
    assert_eq!(r["actor_restarts"], 2);
    assert_eq!(r["sim_time_s"], 3.0);
    let session = report(&dir.join("state").join("session.json"));
    assert_eq!(session["reason"], "escalation");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn two_restarts_within_the_limit_do_not_escalate() {
    let dir = temp_dir("within");
    let cfg = config(&dir, "[supervisor]\nintensity_restarts = 2\n");
    let out = sim(
        &dir,
        &cfg,
        &[
            "--duration",
            "20",
            "--report",
            "r.json",
            "--inject-panic",
            "motion@2",
            "--inject-panic",
            "sensor-poll@4",
        ],
    );
    assert_succeeded(&out);
    let r = report(&dir.join("r.json"));
    assert_eq!(r["escalated"], false);
    assert_eq!(r["actor_restarts"], 2);
    assert_eq!(r["sim_time_s"], 20.0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn malformed_arguments_exit_2() {
    let dir = temp_dir("usage");
    let cfg = config(&dir, "");
    for args in [
        &["--inject-panic", "motion"][..],
        &["--inject-panic", "nobody@1"],
        &["--duration=-5"],
        &["--duration", "0"],
        &["--explorer", "lazy"],
        &["--world", "atlantis"],
    ] {
        let out = sim(&dir, &cfg, args);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // An unknown world on the command line blames the flag, not `sim.world`.
    let out = sim(&dir, &cfg, &["--world", "atlantis"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("--world: unknown world `atlantis`"),
        "{stderr}"
    );
    assert!(!stderr.contains("sim.world"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_world_on_the_command_line_is_the_one_the_robot_must_fit() {
    let dir = temp_dir("world-override");
    // A Nomad 200 config without `sim.world`: the default (the lab) has no
    // room for its body, but it is not the world run.
    let cfg = config(&dir, "[robot]\nmodel = \"nomad200\"\n");
    let out = sim(&dir, &cfg, &["--world", "corridor", "--duration", "5"]);
    assert_succeeded(&out);
    // The lab on the command line is still refused, naming the lab.
    let out = sim(&dir, &cfg, &["--world", "lab", "--duration", "5"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("world lab") && stderr.contains("body radius 0.265"),
        "{stderr}"
    );
    // Without `--world` the file's own world is checked, at its key.
    let out = sim(&dir, &cfg, &["--duration", "5"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("cogmap.toml:"), "{stderr}");
    // `cogmap bench` runs its suite's worlds: the same file is fine there.
    let suite = dir.join("suite.toml");
    std::fs::write(
        &suite,
        "name = \"c\"\ndescription = \"corridor\"\nrobot = \"nomad200\"\nduration = 5.0\nworlds = [\"corridor\"]\n",
    )
    .expect("suite written");
    let out = Command::new(cogmap())
        .current_dir(&dir)
        .args(["bench", "--seeds", "1", "--config"])
        .arg(&cfg)
        .arg("--suite")
        .arg(&suite)
        .output()
        .expect("cogmap runs");
    assert_succeeded(&out);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_log_filter_comes_from_the_config_unless_rust_log_is_set() {
    let dir = temp_dir("filter");
    let run = |config_filter: &str, rust_log: Option<&str>| {
        let cfg = config(&dir, &format!("[log]\nfilter = {config_filter:?}\n"));
        let mut cmd = Command::new(cogmap());
        cmd.current_dir(&dir)
            .args(["sim", "--duration", "2", "--config"])
            .arg(&cfg)
            .env_remove("RUST_LOG");
        if let Some(filter) = rust_log {
            cmd.env("RUST_LOG", filter);
        }
        let out = cmd.output().expect("cogmap runs");
        assert!(out.status.success());
        let stderr = String::from_utf8_lossy(&out.stderr).to_string();
        stderr.lines().filter(|l| l.contains(" INFO ")).count()
    };
    assert!(run("info", None) > 3, "info events from the config filter");
    assert_eq!(run("warn", None), 0, "the config filter silences info");
    assert!(
        run("warn", Some("info")) > 3,
        "RUST_LOG wins over the config"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A seeded run is one run, also through mode changes: four runs of a
/// world and seed whose course once depended on the order in which a mode
/// change woke the actors (it differed in about one run in three) give the
/// same report, apart from the wall-clock fields.
#[test]
fn runs_through_obstacle_episodes_repeat_exactly() {
    let dir = temp_dir("repeat");
    let reports: Vec<Value> = (0..4)
        .map(|k| {
            let name = format!("r{k}.json");
            let out = Command::new(cogmap())
                .current_dir(&dir)
                .args(["sim", "--world", "khepera-test-b", "--seed", "2"])
                .args(["--duration", "300", "--report", &name])
                .env_remove("RUST_LOG")
                .output()
                .expect("cogmap runs");
            assert_succeeded(&out);
            let mut r = report(&dir.join(&name));
            let obj = r.as_object_mut().expect("object");
            obj.remove("wall_time_s");
            obj.remove("speedup");
            r
        })
        .collect();
    assert!(
        reports[0]["obstacles_modelled"].as_u64().unwrap_or(0) >= 1,
        "the run must pass through mode changes (an episode and back): {}",
        reports[0]
    );
    for r in &reports[1..] {
        assert_eq!(r, &reports[0]);
    }
}
