//! Helpers shared by the end-to-end tests in `tests/`: the real `cogmap`
//! binary, scratch directories and the checks of a bench report that the
//! matrix tests share. The tests themselves live in `tests/`.

#![warn(missing_docs)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The `cogmap` binary of this workspace, built once per test process.
///
/// `CARGO_BIN_EXE_cogmap` exists only in the crate that defines the binary,
/// so this builds it with the same cargo, profile and target directory that
/// built the running test (test executables live in `<target>/<profile>/deps/`).
pub fn cogmap_binary() -> &'static Path {
    static BINARY: OnceLock<PathBuf> = OnceLock::new();
    BINARY.get_or_init(|| {
        let exe = std::env::current_exe().expect("test executable path");
        let profile_dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("test executable in <target>/<profile>/deps");
        let target_dir = profile_dir.parent().expect("<target>/<profile>");
        let mut build = Command::new(env!("CARGO"));
        build
            .args([
                "build",
                "--quiet",
                "-p",
                "cogmap-runtime",
                "--bin",
                "cogmap",
            ])
            .arg("--target-dir")
            .arg(target_dir)
            .current_dir(env!("CARGO_MANIFEST_DIR"));
        if profile_dir.file_name().is_some_and(|n| n == "release") {
            build.arg("--release");
        }
        let status = build.status().expect("run cargo build");
        assert!(status.success(), "building cogmap failed");
        let binary = profile_dir.join(format!("cogmap{}", std::env::consts::EXE_SUFFIX));
        assert!(binary.is_file(), "no binary at {}", binary.display());
        binary
    })
}

/// Runs `cogmap ARGS…` to completion.
pub fn run_cogmap(args: &[&str]) -> Output {
    Command::new(cogmap_binary())
        .args(args)
        .output()
        .expect("run cogmap")
}

/// A fresh, empty scratch directory for one test, unique per test process.
pub fn scratch_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cogmap-test-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// The path of a file of this repository, from its root.
pub fn repo_file(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(relative)
}

/// Runs `cogmap bench` in `dir` on the suite file text `suite`, two jobs at
/// once, with `extra` arguments (`--explorer …`): the JSON report and the
/// printed table. A failed bench fails the test, with its stderr.
pub fn run_bench(dir: &Path, suite: &str, extra: &[&str]) -> (serde_json::Value, String) {
    std::fs::write(dir.join("suite.toml"), suite).expect("suite file");
    let out = Command::new(cogmap_binary())
        .current_dir(dir)
        .args([
            "bench",
            "--suite",
            "suite.toml",
            "--jobs",
            "2",
            "--report",
            "r.json",
        ])
        .args(extra)
        .output()
        .expect("run cogmap bench");
    let table = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{}\n{table}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report = std::fs::read_to_string(dir.join("r.json")).expect("report");
    (
        serde_json::from_str(&report).expect("the report is JSON"),
        table,
    )
}

/// The runs of a `cogmap bench` JSON report.
fn bench_runs(report: &serde_json::Value) -> &[serde_json::Value] {
    report["runs"].as_array().map_or(&[], Vec::as_slice)
}

/// The median of the runs' e in a `cogmap bench` JSON report (the mean of
/// the middle two for an even count).
pub fn median_error(report: &serde_json::Value) -> f64 {
    let mut errors: Vec<f64> = bench_runs(report)
        .iter()
        .map(|r| r["report"]["error"].as_f64().expect("every run reports e"))
        .collect();
    assert!(!errors.is_empty(), "a report without runs");
    errors.sort_by(f64::total_cmp);
    let n = errors.len();
    (errors[(n - 1) / 2] + errors[n / 2]) / 2.0
}

/// Asserts that no run of a `cogmap bench` JSON report escalated or
/// restarted an actor.
pub fn assert_runs_undisturbed(report: &serde_json::Value) {
    for run in bench_runs(report) {
        let r = &run["report"];
        assert!(!r["escalated"].as_bool().unwrap_or(true), "{r}");
        assert_eq!(r["actor_restarts"].as_u64(), Some(0), "{r}");
    }
}
