//! Issue 8's process, state and CLI repros, each through the real `cogmap`
//! binary with real signals and real files: every exit path stops the robot
//! (`session.json`'s `robot_stopped` and the driver's stop count) and keeps
//! the data (the `map.json` bytes), whatever happens to stderr, stdout, the
//! lock file, the state directory or the map's identity. (Repro 13, the
//! bounded per-selection curves, is a unit test of `explore::push_bounded`
//! plus the RSS figure in the README: a run long enough to fill the curve
//! takes simulated days.)

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

use cogmap_actors::map::{MapState, PartitionParams};
use cogmap_runtime::evaluation::ideal::{ideal_map, InsertionOrder};
use cogmap_runtime::persist::{map_json, MapIdentity, StateLock, SAVE_DELAY_ENV};
use cogmap_sim::World;
use cogmap_tests::{cogmap_binary as cogmap, scratch_dir};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use serde_json::Value;

/// A real-time config keeping its state in `dir/state`, plus `extra` TOML.
fn config(dir: &Path, extra: &str) -> PathBuf {
    let path = dir.join("cogmap.toml");
    std::fs::write(
        &path,
        format!(
            "[state]\ndir = {:?}\n[log]\nfilter = \"info\"\n{extra}",
            dir.join("state").display().to_string()
        ),
    )
    .expect("config written");
    path
}

/// `cogmap run --config CONFIG ARGS…` with this stderr, no RUST_LOG/RUST_BACKTRACE.
fn spawn_run(config: &Path, args: &[&str], stderr: Stdio) -> Child {
    Command::new(cogmap())
        .args(["run", "--config"])
        .arg(config)
        .args(args)
        .env_remove("RUST_LOG")
        .env_remove("RUST_BACKTRACE")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .expect("cogmap starts")
}

/// Waits until the daemon whose state is `state` holds its lock and has
/// saved its first map (map-update is running, so the robot is driving).
fn wait_running(state: &Path, child: &mut Child) {
    let deadline = Instant::now() + Duration::from_secs(30);
    let pid = child.id().to_string();
    loop {
        let locked = std::fs::read_to_string(state.join("lock")).is_ok_and(|t| t.trim() == pid);
        if locked && state.join("map.json").exists() {
            // Let it drive a little.
            std::thread::sleep(Duration::from_millis(300));
            return;
        }
        if let Some(status) = child.try_wait().expect("wait") {
            panic!("cogmap run exited early: {status}");
        }
        assert!(Instant::now() < deadline, "cogmap run never got going");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits (10 s at most) for `child` to exit.
fn wait_exit(child: &mut Child) -> ExitStatus {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("cogmap did not exit");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn signal(child: &Child, sig: Signal) {
    let pid = Pid::from_raw(i32::try_from(child.id()).expect("pid fits"));
    kill(pid, sig).expect("signal sent");
}

fn session(state: &Path) -> Value {
    let text = std::fs::read_to_string(state.join("session.json")).expect("session.json written");
    serde_json::from_str(&text).expect("session.json is JSON")
}

/// The run ended with the robot's stop confirmed and everything persisted.
fn assert_stopped_and_persisted(state: &Path) {
    let s = session(state);
    assert_eq!(s["robot_stopped"], true, "{s}");
    assert!(s["driver"]["stops"].as_u64() >= Some(1), "{s}");
    assert_eq!(s["persist_errors"], serde_json::json!([]), "{s}");
    assert!(state.join("map.json").exists());
    // The kernel released the lock with the process: no stale lock.
    assert!(StateLock::acquire(state).is_ok(), "the lock was left held");
}

fn stderr_text(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).to_string()
}

/// A file to take a child's stderr (a pipe nobody reads would fill and block it).
fn log_file(path: &Path) -> Stdio {
    Stdio::from(File::create(path).expect("log file"))
}

fn read_log(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// The ideal lab map, as a learned map would be persisted by `identity`.
fn write_lab_map(state: &Path, identity: &MapIdentity) -> Vec<u8> {
    let world = World::resolve("lab").expect("built-in");
    let (map, _) =
        ideal_map(&world, PartitionParams::default(), InsertionOrder::Given, 1).expect("ideal lab");
    std::fs::create_dir_all(state).expect("state dir");
    let text = map_json(&MapState::capture(&map, &[]), identity);
    std::fs::write(state.join("map.json"), &text).expect("map written");
    text.into_bytes()
}

fn khepera_lab() -> MapIdentity {
    MapIdentity {
        robot: "khepera".into(),
        frame: "lab".into(),
    }
}

/// Repro 1: stderr on a full disk, or a pipe closed after two lines:
/// the daemon keeps running, stops the robot and persists on SIGTERM.
#[test]
fn a_dead_stderr_never_stops_the_robot_from_being_stopped() {
    let dir = scratch_dir("rel-devfull");
    let state = dir.join("state");
    let full = File::options()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let mut child = spawn_run(&config(&dir, ""), &[], Stdio::from(full));
    wait_running(&state, &mut child);
    signal(&child, Signal::SIGTERM);
    assert_eq!(wait_exit(&mut child).code(), Some(0));
    assert_stopped_and_persisted(&state);

    // `cogmap run 2>&1 | head -2`: the log goes into a closed pipe.
    let dir = scratch_dir("rel-head");
    let state = dir.join("state");
    let script = format!(
        "{:?} run --config {:?} 2>&1 | head -2 >/dev/null; echo ${{PIPESTATUS[0]}} > {:?}",
        cogmap(),
        config(&dir, ""),
        dir.join("rc")
    );
    let mut shell = Command::new("bash")
        .args(["-c", &script])
        .env_remove("RUST_BACKTRACE")
        .env_remove("RUST_LOG")
        .spawn()
        .expect("bash");
    // The daemon's pid is in its lock file.
    let deadline = Instant::now() + Duration::from_secs(30);
    let pid = loop {
        let text = std::fs::read_to_string(state.join("lock")).unwrap_or_default();
        if let (Ok(pid), true) = (text.trim().parse::<i32>(), state.join("map.json").exists()) {
            break pid;
        }
        assert!(Instant::now() < deadline, "cogmap run never got going");
        std::thread::sleep(Duration::from_millis(20));
    };
    // `head` has long gone: more log lines went into the closed pipe.
    std::thread::sleep(Duration::from_millis(500));
    kill(Pid::from_raw(pid), Signal::SIGTERM).expect("signal");
    assert!(wait_exit(&mut shell).success());
    let rc = std::fs::read_to_string(dir.join("rc")).expect("exit code recorded");
    assert_eq!(rc.trim(), "0", "cogmap run's exit code");
    assert_stopped_and_persisted(&state);
}

/// Repro 2: stdout on a full disk or a closed pipe: a clean non-zero exit
/// with a message, no panic; `sim` still writes its report.
#[test]
fn a_dead_stdout_is_an_error_not_a_panic() {
    let full = || {
        Stdio::from(
            File::options()
                .write(true)
                .open("/dev/full")
                .expect("/dev/full"),
        )
    };
    let out = Command::new(cogmap())
        .arg("worlds")
        .env("RUST_BACKTRACE", "1")
        .stdout(full())
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1), "{}", stderr_text(&out));
    assert!(
        stderr_text(&out).contains("cannot write to stdout"),
        "{}",
        stderr_text(&out)
    );
    assert!(
        !stderr_text(&out).contains("panicked"),
        "{}",
        stderr_text(&out)
    );

    // `cogmap worlds | true`: the reader is gone before the write.
    let (read, write) = nix::unistd::pipe().expect("pipe");
    drop(read);
    let out = Command::new(cogmap())
        .arg("worlds")
        .stdout(Stdio::from(write))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1), "{}", stderr_text(&out));
    assert!(
        stderr_text(&out).contains("Broken pipe"),
        "{}",
        stderr_text(&out)
    );

    let dir = scratch_dir("rel-sim-full");
    let report = dir.join("report.json");
    let out = Command::new(cogmap())
        .args(["sim", "--duration", "20", "--state-dir"])
        .arg(dir.join("state"))
        .arg("--report")
        .arg(&report)
        .env_remove("RUST_LOG")
        .stdout(full())
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1), "{}", stderr_text(&out));
    assert!(
        !stderr_text(&out).contains("panicked"),
        "{}",
        stderr_text(&out)
    );
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report")).expect("json");
    assert_eq!(r["sim_time_s"], 20.0);
    assert_eq!(session(&dir.join("state"))["robot_stopped"], true);
}

/// Repro 3: SIGHUP, SIGQUIT and SIGUSR1 are graceful stops, as SIGTERM is.
#[test]
fn sighup_sigquit_and_sigusr1_stop_the_robot_and_persist() {
    let runs: Vec<(Signal, PathBuf, Child)> = [Signal::SIGHUP, Signal::SIGQUIT, Signal::SIGUSR1]
        .into_iter()
        .map(|sig| {
            let dir = scratch_dir(&format!("rel-{sig}"));
            let child = spawn_run(&config(&dir, ""), &[], Stdio::null());
            (sig, dir.join("state"), child)
        })
        .collect();
    for (sig, state, mut child) in runs {
        wait_running(&state, &mut child);
        signal(&child, sig);
        let status = wait_exit(&mut child);
        assert_eq!(status.code(), Some(0), "{sig}: {status}");
        assert_stopped_and_persisted(&state);
        assert_eq!(session(&state)["reason"], "shutdown");
    }
}

/// Repros 4 and 5: four daemons started together on one state directory
/// whose lock file names a dead process (the case where pid-based stale-lock
/// takeover raced): exactly one runs, each other is refused naming the
/// holder's pid; a pid written into the lock file by hand does not block.
#[test]
fn one_daemon_per_state_dir_and_a_hand_written_lock_does_not_block() {
    let dir = scratch_dir("rel-lock");
    let state = dir.join("state");
    let config = config(&dir, "");
    for round in 0..3 {
        let _ = std::fs::remove_dir_all(&state);
        std::fs::create_dir_all(&state).expect("state");
        // Above any Linux pid_max: a lock "left by a crash".
        std::fs::write(state.join("lock"), "4194305\n").expect("stale lock");
        let logs: Vec<PathBuf> = (0..4)
            .map(|k| dir.join(format!("{round}-{k}.log")))
            .collect();
        let mut children: Vec<Child> = logs
            .iter()
            .map(|log| spawn_run(&config, &[], log_file(log)))
            .collect();
        // The losers exit at once; the winner runs until signalled.
        let deadline = Instant::now() + Duration::from_secs(30);
        let mut exited: Vec<(usize, ExitStatus)> = Vec::new();
        while exited.len() < 3 {
            for (k, child) in children.iter_mut().enumerate() {
                if exited.iter().all(|(j, _)| *j != k) {
                    if let Some(status) = child.try_wait().expect("wait") {
                        exited.push((k, status));
                    }
                }
            }
            assert!(Instant::now() < deadline, "more than one daemon runs");
            std::thread::sleep(Duration::from_millis(10));
        }
        let winner = (0..4)
            .find(|k| exited.iter().all(|(j, _)| j != k))
            .expect("one is left");
        let winner_pid = children[winner].id();
        for (k, status) in &exited {
            let message = read_log(&logs[*k]);
            assert_eq!(status.code(), Some(1), "{message}");
            assert!(
                message.contains("in use by another cogmap")
                    && message.contains(&format!("pid {winner_pid}")),
                "{message}"
            );
        }
        let mut winner = children.swap_remove(winner);
        wait_running(&state, &mut winner);
        signal(&winner, Signal::SIGTERM);
        assert_eq!(wait_exit(&mut winner).code(), Some(0));
        assert_stopped_and_persisted(&state);
    }
    // Repro 5: `echo 1 > state/lock` (pid 1 is alive: a reused pid).
    std::fs::write(state.join("lock"), "1\n").expect("lock written");
    let mut child = spawn_run(&config, &[], Stdio::null());
    wait_running(&state, &mut child);
    signal(&child, Signal::SIGTERM);
    assert_eq!(wait_exit(&mut child).code(), Some(0));
    assert_stopped_and_persisted(&state);
}

/// Repro 6: a symlink planted in the state directory is refused (exit 2,
/// naming it) and its target is never written; files are 0600, the dir 0700.
#[test]
fn a_symlink_in_the_state_dir_is_refused_and_its_target_kept() {
    use std::os::unix::fs::PermissionsExt;
    for name in [".map.json.tmp", ".session.json.tmp"] {
        let dir = scratch_dir(&format!("rel-symlink{name}"));
        let state = dir.join("state");
        std::fs::create_dir_all(&state).expect("state");
        let victim = dir.join("victim");
        std::fs::write(&victim, "precious").expect("victim");
        std::os::unix::fs::symlink(&victim, state.join(name)).expect("symlink");
        let out = Command::new(cogmap())
            .args(["run", "--config"])
            .arg(config(&dir, ""))
            .env_remove("RUST_LOG")
            .output()
            .expect("runs");
        assert_eq!(out.status.code(), Some(2), "{}", stderr_text(&out));
        assert!(stderr_text(&out).contains(name) && stderr_text(&out).contains("symlink"));
        assert_eq!(
            std::fs::read_to_string(&victim).expect("victim"),
            "precious"
        );
        assert!(!state.join("map.json").exists(), "it must not have started");
        // check-config applies the daemon's state-dir checks.
        let out = Command::new(cogmap())
            .arg("check-config")
            .arg(dir.join("cogmap.toml"))
            .output()
            .expect("runs");
        assert_eq!(out.status.code(), Some(2), "{}", stderr_text(&out));
        assert!(stderr_text(&out).contains(name), "{}", stderr_text(&out));
    }
    // Without the symlink: a private directory, private files, whatever the umask.
    let dir = scratch_dir("rel-modes");
    let state = dir.join("state");
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "umask 000; exec {:?} run --config {:?}",
            cogmap(),
            config(&dir, "")
        ))
        .env_remove("RUST_LOG")
        .stderr(Stdio::null())
        .spawn()
        .expect("sh");
    let deadline = Instant::now() + Duration::from_secs(30);
    while !state.join("map.json").exists() {
        assert!(Instant::now() < deadline, "cogmap run never got going");
        std::thread::sleep(Duration::from_millis(20));
    }
    signal(&child, Signal::SIGTERM);
    assert_eq!(wait_exit(&mut child).code(), Some(0));
    let mode = |p: &Path| std::fs::metadata(p).expect("exists").permissions().mode() & 0o777;
    assert_eq!(mode(&state), 0o700);
    for file in ["map.json", "session.json", "lock"] {
        assert_eq!(mode(&state.join(file)), 0o600, "{file}");
    }
    let names: Vec<String> = std::fs::read_dir(&state)
        .expect("state")
        .map(|e| e.expect("entry").file_name().to_string_lossy().to_string())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
}

/// Repro 7: `cogmap sim` with the default config, or a config without
/// `state.dir`, next to a daemon's `./cogmap-state`, leaves it alone.
#[test]
fn sim_never_touches_a_daemons_state() {
    let dir = scratch_dir("rel-sim-state");
    let state = dir.join("cogmap-state");
    let bytes = write_lab_map(&state, &khepera_lab());
    std::fs::write(dir.join("plain.toml"), "[sim]\nseed = 3\n").expect("config");
    for args in [vec![], vec!["--config", "plain.toml"]] {
        let out = Command::new(cogmap())
            .current_dir(&dir)
            .arg("sim")
            .args(&args)
            .args(["--duration", "30"])
            .env_remove("RUST_LOG")
            .output()
            .expect("runs");
        assert!(out.status.success(), "{}", stderr_text(&out));
        assert_eq!(std::fs::read(state.join("map.json")).expect("map"), bytes);
        let entries: Vec<_> = std::fs::read_dir(&state).expect("state").collect();
        assert_eq!(entries.len(), 1, "only the daemon's map.json");
    }
    // Given explicitly, the state directory is used (and an old map backed up).
    let out = Command::new(cogmap())
        .current_dir(&dir)
        .args(["sim", "--duration", "30", "--state-dir", "cogmap-state"])
        .env_remove("RUST_LOG")
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", stderr_text(&out));
    assert!(state.join("session.json").exists());
    let backup = std::fs::read_dir(&state)
        .expect("state")
        .map(|e| e.expect("entry").path())
        .find(|p| p.to_string_lossy().ends_with(".bak"))
        .expect("the old map kept as a backup");
    assert_eq!(std::fs::read(backup).expect("backup"), bytes);
}

/// Repro 8: a Khepera's lab map is refused by a Nomad in the office
/// (exit 2 naming both, the map untouched); `--fresh` starts anew,
/// keeping the old map as a backup.
#[test]
fn a_map_of_another_robot_or_world_is_refused_and_fresh_keeps_a_backup() {
    let dir = scratch_dir("rel-identity");
    let state = dir.join("state");
    let bytes = write_lab_map(&state, &khepera_lab());
    let nomad = config(
        &dir,
        "[robot]\nmodel = \"nomad200\"\n[sim]\nworld = \"office\"\n",
    );
    let out = Command::new(cogmap())
        .args(["run", "--config"])
        .arg(&nomad)
        .env_remove("RUST_LOG")
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2), "{}", stderr_text(&out));
    let message = stderr_text(&out);
    for word in ["khepera", "lab", "nomad200", "office", "--fresh"] {
        assert!(message.contains(word), "{word} missing: {message}");
    }
    assert_eq!(std::fs::read(state.join("map.json")).expect("map"), bytes);
    // check-config finds it too, before any run.
    let out = Command::new(cogmap())
        .arg("check-config")
        .arg(&nomad)
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2), "{}", stderr_text(&out));
    assert!(
        stderr_text(&out).contains("nomad200"),
        "{}",
        stderr_text(&out)
    );

    let mut child = spawn_run(&nomad, &["--fresh"], Stdio::null());
    wait_running(&state, &mut child);
    signal(&child, Signal::SIGTERM);
    assert_eq!(wait_exit(&mut child).code(), Some(0));
    assert_stopped_and_persisted(&state);
    let (_, identity) =
        cogmap_runtime::persist::read_map_file(&state.join("map.json")).expect("new map");
    assert_eq!(
        identity,
        Some(MapIdentity {
            robot: "nomad200".into(),
            frame: "office".into()
        })
    );
    let backup = std::fs::read_dir(&state)
        .expect("state")
        .map(|e| e.expect("entry").path())
        .find(|p| p.to_string_lossy().ends_with(".bak"))
        .expect("backup");
    assert_eq!(std::fs::read(backup).expect("backup"), bytes);
}

/// Repro 9: an escalation whose persistence fails says so (exit 70), and
/// does not claim "the state persisted".
#[test]
fn an_escalation_message_says_what_was_and_was_not_done() {
    let dir = scratch_dir("rel-honest");
    let state = dir.join("state");
    let config = config(
        &dir,
        "[supervisor]\nintensity_restarts = 1\nbackoff_initial_ms = 50\n",
    );
    let mut child = spawn_run(
        &config,
        &[
            "--inject-panic",
            "motion@1.5",
            "--inject-panic",
            "motion@1.7",
        ],
        log_file(&dir.join("run.log")),
    );
    wait_running(&state, &mut child);
    // The disk "fails" under it: the map's and the session's names become
    // non-empty directories, which no rename can replace.
    for name in ["map.json", "session.json"] {
        let path = state.join(name);
        let _ = std::fs::remove_file(&path);
        std::fs::create_dir_all(path.join("blocker")).expect("blocker");
    }
    let status = wait_exit(&mut child);
    let message = read_log(&dir.join("run.log"));
    assert_eq!(status.code(), Some(70), "{message}");
    let last = message.lines().last().unwrap_or_default();
    assert!(last.contains("escalation"), "{last}");
    assert!(last.contains("stop was confirmed"), "{last}");
    assert!(last.contains("persisting the state FAILED"), "{last}");
    assert!(!last.contains("the state was persisted"), "{last}");
}

/// Repro 11: a long `sim` ended by SIGTERM/SIGINT writes its report so far
/// and exits 143/130 with the lock released; absurd durations are refused.
#[test]
fn a_signalled_sim_writes_its_report_so_far() {
    for (sig, code) in [(Signal::SIGTERM, 143), (Signal::SIGINT, 130)] {
        let dir = scratch_dir(&format!("rel-sim-{sig}"));
        let state = dir.join("state");
        let report = dir.join("report.json");
        let mut child = Command::new(cogmap())
            .args(["sim", "--duration", "1e12", "--state-dir"])
            .arg(&state)
            .arg("--report")
            .arg(&report)
            .env_remove("RUST_LOG")
            .stdout(Stdio::null())
            .stderr(log_file(&dir.join("sim.log")))
            .spawn()
            .expect("starts");
        let deadline = Instant::now() + Duration::from_secs(30);
        while !state.join("map.json").exists() {
            assert!(Instant::now() < deadline, "sim never got going");
            std::thread::sleep(Duration::from_millis(20));
        }
        std::thread::sleep(Duration::from_millis(300));
        signal(&child, sig);
        let status = wait_exit(&mut child);
        let log = read_log(&dir.join("sim.log"));
        assert_eq!(status.code(), Some(code), "{log}");
        assert!(log.contains("interrupted by"), "{log}");
        let r: Value =
            serde_json::from_str(&std::fs::read_to_string(&report).expect("report")).expect("json");
        assert!(r["sim_time_s"].as_f64() > Some(0.0), "{r}");
        assert_eq!(session(&state)["robot_stopped"], true);
        assert!(StateLock::acquire(&state).is_ok(), "lock left held");
    }
    for (value, says) in [
        ("1e30", "too large"),
        ("-1", "positive"),
        ("0", "positive"),
        ("nan", "positive"),
        ("inf", "positive"),
    ] {
        let out = Command::new(cogmap())
            .args(["sim", &format!("--duration={value}")])
            .output()
            .expect("runs");
        assert_eq!(out.status.code(), Some(2), "{value}: {}", stderr_text(&out));
        assert!(
            stderr_text(&out).contains(says),
            "{value}: {}",
            stderr_text(&out)
        );
    }
}

/// Repro 12: an unwritable output path is refused before the work (exit 2,
/// "cannot write FILE"), for every command that writes files.
#[test]
fn unwritable_outputs_are_refused_before_the_work() {
    let dir = scratch_dir("rel-outputs");
    let map = dir.join("map.json");
    write_lab_map(&dir, &khepera_lab());
    let bad = "/nonexistent/dir/out.json";
    let state = dir.join("sim-state");
    let cases: Vec<Vec<String>> = vec![
        vec!["sim", "--duration", "1e6", "--report", bad, "--state-dir"]
            .into_iter()
            .map(String::from)
            .chain([state.display().to_string()])
            .collect(),
        vec!["sim".into(), "--svg".into(), bad.into()],
        vec!["ideal", "--world", "lab", "--svg", bad]
            .into_iter()
            .map(String::from)
            .collect(),
        vec!["eval-network", "--report", bad]
            .into_iter()
            .map(String::from)
            .collect(),
        vec![
            "render".into(),
            map.display().to_string(),
            "--svg".into(),
            bad.into(),
        ],
        vec!["train", "--out", "/proc/out.json"]
            .into_iter()
            .map(String::from)
            .collect(),
    ];
    for args in cases {
        let started = Instant::now();
        let out = Command::new(cogmap())
            .args(&args)
            .env_remove("RUST_LOG")
            .output()
            .expect("runs");
        let message = stderr_text(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {message}");
        assert!(message.contains("cannot write"), "{args:?}: {message}");
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "{args:?} did the work first"
        );
    }
    assert!(
        !state.exists(),
        "sim started although its report was unwritable"
    );
}

/// Repro 14: map saves that take two seconds each (a slow disk) do not
/// slow the control loop: motion keeps its 10 Hz, from the start (the
/// first save) and through the visits of a resumed map (one save each).
#[test]
fn a_slow_disk_does_not_slow_motion() {
    let dir = scratch_dir("rel-slow-disk");
    let state = dir.join("state");
    write_lab_map(&state, &khepera_lab());
    let mut child = Command::new(cogmap())
        .args(["run", "--config"])
        .arg(config(&dir, ""))
        .env(SAVE_DELAY_ENV, "2000")
        .env_remove("RUST_LOG")
        .stderr(Stdio::null())
        .spawn()
        .expect("starts");
    let pid = child.id().to_string();
    let deadline = Instant::now() + Duration::from_secs(30);
    while !std::fs::read_to_string(state.join("lock")).is_ok_and(|t| t.trim() == pid) {
        assert!(Instant::now() < deadline, "never started");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_secs(4));
    signal(&child, Signal::SIGTERM);
    assert_eq!(wait_exit(&mut child).code(), Some(0));
    let s = session(&state);
    let run_time = s["run_time_s"].as_f64().expect("run time");
    let commands = s["driver"]["commands"].as_f64().expect("commands");
    // A save on the control path would have held it for 2 of the ~4 s.
    assert!(
        commands > 0.85 * 10.0 * run_time,
        "{commands} commands in {run_time} s"
    );
    assert_stopped_and_persisted(&state);
}

/// Repro 15: with `RUST_BACKTRACE=1` a panic's backtrace is printed only
/// after the robot's stop (the slow symbol resolution cannot delay it).
#[test]
fn a_panic_stops_the_robot_before_its_backtrace_is_resolved() {
    let dir = scratch_dir("rel-backtrace");
    let state = dir.join("state");
    let config = dir.join("cogmap.toml");
    std::fs::write(
        &config,
        format!(
            "[state]\ndir = {:?}\n[log]\nformat = \"json\"\nfilter = \"info\"\n",
            state.display().to_string()
        ),
    )
    .expect("config");
    let log = dir.join("run.log");
    let mut child = Command::new(cogmap())
        .args(["run", "--inject-panic", "motion@1.0", "--config"])
        .arg(&config)
        .env("RUST_BACKTRACE", "1")
        .env_remove("RUST_LOG")
        .stderr(log_file(&log))
        .spawn()
        .expect("starts");
    wait_running(&state, &mut child);
    std::thread::sleep(Duration::from_millis(1500));
    signal(&child, Signal::SIGTERM);
    let status = wait_exit(&mut child);
    let text = read_log(&log);
    assert_eq!(status.code(), Some(0), "{text}");
    let lines: Vec<&str> = text.lines().collect();
    let panic_at = lines
        .iter()
        .position(|l| l.contains("\"panic\"") || l.contains("injected panic"))
        .unwrap_or_else(|| panic!("no panic logged: {text}"));
    let stop_at = lines[panic_at..]
        .iter()
        .position(|l| l.contains("robot stopped") && l.contains("ActorFailed"))
        .map(|k| panic_at + k)
        .unwrap_or_else(|| panic!("no stop after the panic: {text}"));
    let backtrace_at = lines
        .iter()
        .position(|l| l.starts_with("stack backtrace:"))
        .unwrap_or_else(|| panic!("no backtrace printed: {text}"));
    assert!(
        stop_at < backtrace_at,
        "the backtrace came before the stop: {text}"
    );
    // The stop's latency after the panic, from the log's own timestamps.
    let stamp = |line: &str| -> Option<String> {
        let v: Value = serde_json::from_str(line).ok()?;
        v["timestamp"].as_str().map(String::from)
    };
    eprintln!(
        "panic logged at {:?}, robot stopped at {:?}",
        stamp(lines[panic_at]),
        stamp(lines[stop_at])
    );
    assert_stopped_and_persisted(&state);
}

/// The README's first command: a bare `cogmap` (what `cargo run --release`
/// runs) drives the embedded default, keeps its state in `./cogmap-state`,
/// and on SIGINT stops the robot, persists and exits 0. (A bare invocation
/// once took a derived `Default` of the flags and refused
/// `--record-max-mb 0`.)
#[test]
fn a_bare_cogmap_runs_the_embedded_default_and_stops_on_sigint() {
    let dir = scratch_dir("bare");
    let mut child = Command::new(cogmap())
        .current_dir(&dir)
        .env_remove("RUST_LOG")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("cogmap starts");
    let state = dir.join("cogmap-state");
    wait_running(&state, &mut child);
    signal(&child, Signal::SIGINT);
    let status = wait_exit(&mut child);
    assert_eq!(status.code(), Some(0), "{status}");
    assert_stopped_and_persisted(&state);
}
