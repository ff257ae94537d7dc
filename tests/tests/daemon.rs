//! The daemon end to end: the wander loop over the real simulator (no
//! collisions for 10 simulated minutes, a meaningful distance, same seed →
//! same run), the in-process entry point `daemon::run`, and the real
//! `cogmap run` binary shutting down on SIGTERM and SIGINT within 2 s with
//! a final stop command in its logs, telling a service manager READY=1
//! and STOPPING=1.

use std::io::{BufRead, BufReader};
use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use cogmap_actors::msg::StopReason;
use cogmap_config::Config;
use cogmap_runtime::commands::sim::{run_batch, BatchOptions};
use cogmap_runtime::daemon;
use cogmap_runtime::journal::RuntimeEvent;
use cogmap_runtime::supervisor::End;
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

use cogmap_tests::cogmap_binary as cogmap;

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cogmap-it-daemon-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn paused_config(tag: &str) -> Config {
    let mut config = Config::default();
    config.sim.real_time = false;
    config.state.dir = temp_dir(tag).join("state");
    config
}

#[tokio::test(start_paused = true)]
async fn wander_in_lab_for_ten_minutes_without_collisions() {
    let config = paused_config("wander");
    let options = BatchOptions {
        duration: Duration::from_secs(600),
        ..BatchOptions::default()
    };
    let run = run_batch(&config, &options).await.expect("runs");
    assert_eq!(run.report.world, "lab");
    assert_eq!(run.report.robot, "khepera");
    assert_eq!(run.truth.collisions, 0, "the wander loop touched something");
    assert_eq!(run.report.collisions, 0);
    // Cruise is 5 cm/s: 10 minutes of mostly straight driving is ~30 m.
    assert!(
        run.report.distance_m > 15.0,
        "only {} m",
        run.report.distance_m
    );
    // It wanders the room rather than circling in a corner: the true
    // trajectory spans most of the 1.0 × 0.6 m lab.
    let xs = run.truth.trajectory.iter().map(|(_, p)| p.x);
    let ys = run.truth.trajectory.iter().map(|(_, p)| p.y);
    let span = |v: Vec<f64>| {
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    let (sx, sy) = (span(xs.collect()), span(ys.collect()));
    assert!(
        sx > 0.7 && sy > 0.4,
        "trajectory spans only {sx:.2} × {sy:.2} m"
    );
    assert_eq!(run.summary.actor_restarts(), 0);
    let _ = std::fs::remove_dir_all(config.state.dir.parent().expect("parent"));
}

#[tokio::test(start_paused = true)]
async fn same_seed_same_run_other_seed_other_run() {
    let config = paused_config("determinism");
    let options = BatchOptions {
        duration: Duration::from_secs(120),
        ..BatchOptions::default()
    };
    let a = run_batch(&config, &options).await.expect("runs");
    let b = run_batch(&config, &options).await.expect("runs");
    assert_eq!(a.truth.trajectory, b.truth.trajectory);
    let mut a_report = a.report.clone();
    a_report.wall_time_s = b.report.wall_time_s;
    a_report.speedup = b.report.speedup;
    assert_eq!(a_report, b.report);
    let mut other = config.clone();
    other.sim.seed = 2;
    let c = run_batch(&other, &options).await.expect("runs");
    assert_ne!(
        a.truth.trajectory, c.truth.trajectory,
        "the seed changes the sensor noise"
    );
    let _ = std::fs::remove_dir_all(config.state.dir.parent().expect("parent"));
}

#[tokio::test(start_paused = true)]
async fn daemon_run_shuts_down_on_its_future_with_the_robot_stopped_last() {
    let config = paused_config("inprocess");
    let summary = daemon::run(config.clone(), tokio::time::sleep(Duration::from_secs(30)))
        .await
        .expect("a clean shutdown");
    assert_eq!(summary.end, End::Shutdown);
    assert_eq!(summary.run_time, Duration::from_secs(30));
    assert!(summary.robot_stopped);
    // 10 Hz for 30 s: ~300 reads and ~300 commands.
    assert!(
        (295..=305).contains(&summary.driver.reads),
        "{:?}",
        summary.driver
    );
    assert!(
        (295..=305).contains(&summary.driver.commands),
        "{:?}",
        summary.driver
    );
    assert_eq!(
        summary.journal.last().map(|e| &e.event),
        Some(&RuntimeEvent::RobotStopped {
            reason: StopReason::Shutdown
        })
    );
    let session: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(config.state.dir.join("session.json")).expect("persisted"),
    )
    .expect("json");
    assert_eq!(session["reason"], "shutdown");
    assert_eq!(session["run_time_s"], 30.0);
    let _ = std::fs::remove_dir_all(config.state.dir.parent().expect("parent"));
}

#[tokio::test(start_paused = true)]
async fn unsupported_driver_and_unknown_actor_are_refused() {
    let mut config = paused_config("refused");
    config.driver.kind = cogmap_config::schema::DriverKind::KheperaSerial;
    let err = daemon::run(config.clone(), std::future::pending())
        .await
        .unwrap_err();
    assert_eq!(err.exit_code(), 1);
    assert!(err.to_string().contains("khepera-serial"), "{err}");

    config.driver.kind = cogmap_config::schema::DriverKind::Sim;
    let options = BatchOptions {
        duration: Duration::from_secs(1),
        inject_panic: vec!["planner@1".parse().expect("well-formed")],
        ..BatchOptions::default()
    };
    let err = run_batch(&config, &options).await.unwrap_err();
    assert_eq!(err.exit_code(), 2);
    assert!(err.to_string().contains("planner"), "{err}");
}

/// What a signalled `cogmap run` did.
struct Signalled {
    /// Its exit code.
    code: Option<i32>,
    /// From the signal to the exit.
    took: Duration,
    /// Its stderr.
    lines: Vec<String>,
    /// What it told the service manager, in order.
    notifications: Vec<String>,
}

/// Starts `cogmap run` in real time under a fake service manager (a
/// `NOTIFY_SOCKET`), waits until it is ready and motion runs, sends
/// `signal`, and reports what happened.
fn run_and_signal(tag: &str, signal: Signal, log_format: &str) -> Signalled {
    let dir = temp_dir(tag);
    let config = dir.join("cogmap.toml");
    std::fs::write(
        &config,
        format!(
            "[state]\ndir = {:?}\n[log]\nformat = {log_format:?}\nfilter = \"info\"\n",
            dir.join("state").display().to_string()
        ),
    )
    .expect("config written");
    let notify_path = dir.join("notify.sock");
    let notify = UnixDatagram::bind(&notify_path).expect("notify socket");
    notify
        .set_read_timeout(Some(Duration::from_secs(60)))
        .expect("timeout");
    let mut child = Command::new(cogmap())
        .args(["run", "--config"])
        .arg(&config)
        .env_remove("RUST_LOG")
        .env("NOTIFY_SOCKET", &notify_path)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("cogmap starts");
    let stderr = child.stderr.take().expect("piped");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut lines = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while !lines.iter().any(|l: &String| l.contains("motion started")) {
        match rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
            Ok(line) => lines.push(line),
            Err(_) => {
                let _ = child.kill();
                panic!("cogmap run never got going: {lines:#?}");
            }
        }
    }
    let mut buf = [0u8; 4096];
    let mut receive = |notify: &UnixDatagram| {
        let n = notify.recv(&mut buf).expect("a notification");
        String::from_utf8_lossy(&buf[..n]).to_string()
    };
    let mut notifications = vec![receive(&notify)];
    // Let it drive for a moment in real time.
    std::thread::sleep(Duration::from_millis(500));
    let pid = Pid::from_raw(i32::try_from(child.id()).expect("pid fits"));
    let sent = Instant::now();
    kill(pid, signal).expect("signal sent");
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        if sent.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            panic!("cogmap run ignored {signal}");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let took = sent.elapsed();
    // Heartbeats (every 10 s) may come before STOPPING=1.
    loop {
        let note = receive(&notify);
        let stopping = note.starts_with("STOPPING=1");
        notifications.push(note);
        if stopping {
            break;
        }
    }
    while let Ok(line) = rx.recv_timeout(Duration::from_secs(2)) {
        lines.push(line);
    }
    assert!(
        dir.join("state").join("session.json").exists(),
        "state was not persisted"
    );
    let _ = std::fs::remove_dir_all(&dir);
    Signalled {
        code: status.code(),
        took,
        lines,
        notifications,
    }
}

fn after<'a>(lines: &'a [String], needle: &str) -> &'a [String] {
    let at = lines
        .iter()
        .position(|l| l.contains(needle))
        .unwrap_or_else(|| panic!("no {needle:?} in the log: {lines:#?}"));
    &lines[at..]
}

#[test]
fn sigterm_stops_the_robot_and_exits_0_within_2_s() {
    let Signalled {
        code,
        took,
        lines,
        notifications,
    } = run_and_signal("sigterm", Signal::SIGTERM, "pretty");
    assert_eq!(code, Some(0), "{lines:#?}");
    assert!(took < Duration::from_secs(2), "took {took:?}");
    // READY=1 with a first STATUS=, then (after any STATUS= heartbeats) STOPPING=1.
    assert!(
        notifications[0].starts_with("READY=1\nSTATUS="),
        "{notifications:?}"
    );
    assert_eq!(
        notifications.last().map(String::as_str),
        Some("STOPPING=1\n")
    );
    let tail = after(&lines, "SIGTERM");
    let last_stop = tail
        .iter()
        .rev()
        .find(|l| l.contains("robot stopped"))
        .unwrap_or_else(|| panic!("no stop after the signal: {tail:#?}"));
    assert!(last_stop.contains("reason=Shutdown"), "{last_stop}");
    assert!(tail.iter().any(|l| l.contains("state persisted")));
}

#[test]
fn sigint_stops_the_robot_and_exits_0_within_2_s_with_json_logs() {
    let Signalled {
        code, took, lines, ..
    } = run_and_signal("sigint", Signal::SIGINT, "json");
    assert_eq!(code, Some(0), "{lines:#?}");
    assert!(took < Duration::from_secs(2), "took {took:?}");
    let events: Vec<serde_json::Value> = lines
        .iter()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect();
    // Actor events carry their span: name and restart generation.
    let motion_start = events
        .iter()
        .find(|e| e["fields"]["message"] == "motion started")
        .expect("motion started");
    assert_eq!(motion_start["span"]["actor"], "motion");
    assert_eq!(motion_start["span"]["generation"], 0);
    let signal = events
        .iter()
        .position(|e| e["fields"]["signal"] == "SIGINT")
        .expect("the signal is logged");
    let last_stop = events[signal..]
        .iter()
        .rev()
        .find(|e| e["fields"]["message"] == "robot stopped (zero velocity)")
        .expect("a stop after the signal");
    assert_eq!(last_stop["fields"]["reason"], "Shutdown");
}
