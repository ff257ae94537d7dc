//! `--record` and `cogmap replay` end to end (docs/architecture.md §2, §5):
//!
//! 1. a `cogmap sim --record` file read back by an independent reader, the
//!    Python `mcap` package (`tests/python/check_mcap.py`): channels,
//!    JSON Schemas, and every channel's message count equal to what the run
//!    reports (`recording.messages` in its JSON report);
//! 2. `cogmap replay` of that recording rebuilds the sim's `map.json`
//!    byte for byte, with every command the learner sends as recorded;
//! 3. a tiny `--record-max-mb` rotates into bounded files and then stops,
//!    and the cut-off recording still replays;
//! 4. a corrupt recording or a bad bound is refused with exit 2, naming the
//!    file or the flag;
//! 5. a run stopped by SIGINT leaves a whole recording that replays to the
//!    same map.
//!
//! The Python reader is installed by `.ci/run` (`pip install --user mcap`);
//! without it the reader check is skipped with a note, except under CI
//! (`CI` set), where it fails.

use std::path::{Path, PathBuf};
use std::process::Command;

use cogmap_tests::{repo_file, run_cogmap, scratch_dir};
use serde_json::Value;

fn reader_available() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import mcap"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var_os("CI").is_none(),
            "python3 with the mcap package is required under CI (.ci/run installs it)"
        );
        eprintln!("note: python3 with the mcap package not found; reader check skipped");
    }
    ok
}

/// The Python reader's view: messages per topic, file sizes.
fn read_with_python(files: &[PathBuf]) -> Value {
    let out = Command::new("python3")
        .arg(repo_file("tests/python/check_mcap.py"))
        .args(files)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "check_mcap.py failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("check_mcap.py prints JSON")
}

fn path(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn cogmap_ok(args: &[&str]) -> String {
    let run = run_cogmap(args);
    assert!(
        run.status.success(),
        "cogmap {args:?} exited {:?}: {}",
        run.status.code(),
        String::from_utf8_lossy(&run.stderr)
    );
    String::from_utf8_lossy(&run.stdout).into_owned()
}

fn json_file(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("a report")).expect("JSON")
}

#[test]
fn a_sim_recording_reads_back_and_replays_to_the_same_map() {
    let dir = scratch_dir("record-replay");
    let (recording, sim_state, sim_report) = (
        dir.join("run.mcap"),
        dir.join("sim-state"),
        dir.join("sim.json"),
    );
    let out = cogmap_ok(&[
        "sim",
        "--seed",
        "3",
        "--duration",
        "400",
        "--state-dir",
        path(&sim_state),
        "--record",
        path(&recording),
        "--report",
        path(&sim_report),
    ]);
    assert!(out.contains("recorded "), "{out}");
    let report = json_file(&sim_report);
    let stats = &report["recording"];
    assert_eq!(stats["dropped"], 0, "{stats}");
    assert_eq!(stats["dropped_at_limit"], 0, "{stats}");
    assert_eq!(stats["files"].as_array().map(Vec::len), Some(1));
    let messages = stats["messages"].as_object().expect("counts per channel");
    // 10 Hz frames over 400 s, a command per control period.
    assert_eq!(messages["/robot/frame"], 4000, "{stats}");
    assert!(messages["/robot/command"].as_u64() > Some(1000), "{stats}");
    assert!(messages["/cogmap/map"].as_u64() >= Some(2), "{stats}");
    assert_eq!(messages["/cogmap/session"], 1);
    assert_eq!(messages["/cogmap/end"], 1);

    // (1) An independent reader sees the same channels and counts.
    if reader_available() {
        let seen = read_with_python(std::slice::from_ref(&recording));
        assert_eq!(
            seen["messages"].as_object(),
            Some(messages),
            "the Python reader's counts against the run's"
        );
    }

    // (2) The replay rebuilds the same map.json, byte for byte.
    let (replay_state, replay_report, svg) = (
        dir.join("replay-state"),
        dir.join("replay.json"),
        dir.join("replay.svg"),
    );
    let out = cogmap_ok(&[
        "replay",
        path(&recording),
        "--state-dir",
        path(&replay_state),
        "--report",
        path(&replay_report),
        "--svg",
        path(&svg),
    ]);
    assert!(out.starts_with("cogmap replay:"), "{out}");
    let sim_map = std::fs::read(sim_state.join("map.json")).expect("the sim's map.json");
    let replay_map = std::fs::read(replay_state.join("map.json")).expect("the replay's map.json");
    assert!(
        sim_map == replay_map,
        "the replayed map.json differs from the sim's:\n--- sim\n{}\n--- replay\n{}",
        String::from_utf8_lossy(&sim_map),
        String::from_utf8_lossy(&replay_map)
    );
    let r = json_file(&replay_report);
    assert_eq!(r["frames_replayed"], 4000, "{r}");
    assert_eq!(r["recording_complete"], true);
    assert_eq!(r["commands"]["sent"], r["commands"]["matching"], "{r}");
    assert_eq!(r["commands"]["sent"], messages["/robot/command"], "{r}");
    assert_eq!(r["partitions"], report["partitions"], "{r}");
    assert_eq!(r["obstacles_modelled"], report["obstacles_modelled"]);
    assert_eq!(r["utility_curve"], report["utility_curve"]);
    assert!(r["distance_odometry_m"].as_f64() > Some(1.0), "{r}");
    let picture = std::fs::read_to_string(&svg).expect("the svg");
    assert!(picture.starts_with("<svg"), "{picture:.80}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_tiny_bound_rotates_into_bounded_files_then_stops() {
    let dir = scratch_dir("record-bound");
    let recording = dir.join("small.mcap");
    let report = dir.join("sim.json");
    let out = cogmap_ok(&[
        "sim",
        "--seed",
        "1",
        "--duration",
        "300",
        "--record",
        path(&recording),
        "--record-max-mb",
        "0.1",
        "--record-max-files",
        "3",
        "--report",
        path(&report),
    ]);
    assert!(out.contains("(bound reached)"), "{out}");
    let files: Vec<PathBuf> = ["small.mcap", "small.1.mcap", "small.2.mcap"]
        .iter()
        .map(|n| dir.join(n))
        .collect();
    for f in &files {
        let len = std::fs::metadata(f).expect("a part").len();
        assert!(
            len <= 100_000,
            "{} is {len} bytes, over the bound",
            f.display()
        );
    }
    assert!(
        !dir.join("small.3.mcap").exists(),
        "more files than --record-max-files"
    );
    let stats = json_file(&report)["recording"].clone();
    assert!(stats["dropped_at_limit"].as_u64() > Some(0), "{stats}");
    if reader_available() {
        let seen = read_with_python(&files);
        assert_eq!(seen["messages"].as_object(), stats["messages"].as_object());
    }
    // The cut-off recording replays as far as it goes.
    let out = cogmap_ok(&["replay", path(&recording)]);
    assert!(out.contains("INCOMPLETE"), "{out}");
    assert!(out.contains("(3 file(s))"), "{out}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_corrupt_recording_and_a_bad_bound_are_refused() {
    let dir = scratch_dir("record-bad");
    let bad = dir.join("broken.mcap");
    std::fs::write(&bad, b"\x89MCAP0\r\n\x01garbage that is not a record").expect("write");
    let run = run_cogmap(&["replay", path(&bad)]);
    assert_eq!(run.status.code(), Some(2));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("broken.mcap"), "{err}");
    assert!(!err.contains("panicked"), "{err}");

    let missing = dir.join("missing.mcap");
    let run = run_cogmap(&["replay", path(&missing)]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("missing.mcap"));

    let run = run_cogmap(&[
        "sim",
        "--duration",
        "1",
        "--record",
        path(&dir.join("x.mcap")),
        "--record-max-mb",
        "0",
    ]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("--record-max-mb"));
    let _ = std::fs::remove_dir_all(dir);
}

/// A run stopped by SIGINT still leaves a whole recording (its end message
/// and summary written on the way out), and every frame it read is
/// replayed: the same map, every command as recorded.
#[test]
fn a_run_stopped_by_a_signal_leaves_a_whole_recording() {
    use nix::sys::signal::{kill, Signal};
    use nix::unistd::Pid;
    let dir = scratch_dir("record-signal");
    let (recording, state) = (dir.join("cut.mcap"), dir.join("sim-state"));
    let child = Command::new(cogmap_tests::cogmap_binary())
        .args(["sim", "--duration", "100000", "--state-dir", path(&state)])
        .args(["--record", path(&recording)])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("cogmap starts");
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let pid = Pid::from_raw(i32::try_from(child.id()).expect("a pid"));
    kill(pid, Signal::SIGINT).expect("SIGINT sent");
    let status = child.wait_with_output().expect("cogmap ends").status;
    assert_eq!(status.code(), Some(130), "a sim ended by SIGINT exits 130");
    let report = dir.join("replay.json");
    cogmap_ok(&[
        "replay",
        path(&recording),
        "--state-dir",
        path(&dir.join("replay-state")),
        "--report",
        path(&report),
    ]);
    let r = json_file(&report);
    assert_eq!(r["recording_complete"], true, "{r}");
    assert_eq!(r["frames_replayed"], r["frames_recorded"], "{r}");
    assert_eq!(r["commands"]["sent"], r["commands"]["matching"], "{r}");
    let sim_map = std::fs::read(state.join("map.json")).expect("the sim's map.json");
    let replay_map =
        std::fs::read(dir.join("replay-state").join("map.json")).expect("the replay's map.json");
    assert!(sim_map == replay_map, "the replayed map differs");
    let _ = std::fs::remove_dir_all(dir);
}
