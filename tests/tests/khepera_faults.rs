//! Serial faults at the daemon level: the whole daemon drives an emulated
//! Khepera over a real pseudo-terminal (tokio-serial on the slave, as on
//! `/dev/ttyUSB0`) while the fault-injecting emulator unplugs the port
//! (the line hangs up — EIO on both directions — and the device path
//! disappears, then reappears), goes silent, sends garbage and partial
//! lines, or answers slowly but in time. The daemon never panics, rides
//! out what its restart budget allows, stops a reconnected robot before
//! anything else (the emulator records what it received), and exits 70
//! only when the budget is spent. Real time, a few seconds per test.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cogmap_config::schema::{DriverKind, SimSection};
use cogmap_config::{Config, RobotFile};
use cogmap_khepera::{EmulatorHandle, KheperaEmulator};
use cogmap_robot::VelocityCmd;
use cogmap_runtime::daemon::{self, RunSummary};
use cogmap_runtime::error::CommandError;
use cogmap_runtime::journal::RuntimeEvent;
use cogmap_sim::Simulator;
use cogmap_sim::World;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

use cogmap_tests::cogmap_binary as cogmap;

fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cogmap-faults-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// An emulated Khepera in `lab` on a fresh pty at 115200 baud, reachable
/// under the stable name `port` (as `/dev/serial/by-id/…` names an adapter).
fn plug_in(port: &Path) -> EmulatorHandle {
    let robot = RobotFile::resolve("khepera").expect("preset");
    let sim = Simulator::new(
        robot,
        World::resolve("lab").expect("lab"),
        &SimSection::default(),
    )
    .expect("simulator");
    let (emulator, slave) = KheperaEmulator::spawn_on_pty(sim, 115_200).expect("emulator");
    let _ = std::fs::remove_file(port);
    std::os::unix::fs::symlink(slave, port).expect("symlink the port");
    emulator
}

/// Unplugs: the device disappears and the line hangs up (in that order,
/// so the daemon cannot reopen the dying device in between).
async fn unplug(emulator: EmulatorHandle, port: &Path) {
    std::fs::remove_file(port).expect("remove the port");
    emulator.close().await.expect("the emulator ran");
}

fn config(dir: &Path, port: &Path, timeout_ms: u64, intensity: u32) -> Config {
    let mut config = Config::embedded_default();
    config.driver.kind = DriverKind::KheperaSerial;
    config.driver.port = port.to_string_lossy().into_owned();
    config.driver.baud = 115_200;
    config.driver.timeout_ms = timeout_ms;
    config.supervisor.intensity_restarts = intensity;
    config.state.dir = dir.join("state");
    config
}

/// Runs the daemon in the background until the returned sender fires.
fn start(
    config: Config,
) -> (
    oneshot::Sender<()>,
    JoinHandle<Result<RunSummary, CommandError>>,
) {
    let (stop, stopped) = oneshot::channel::<()>();
    let run = tokio::spawn(daemon::run(config, async move {
        let _ = stopped.await;
    }));
    (stop, run)
}

fn panics(summary: &RunSummary) -> Vec<String> {
    summary
        .journal
        .iter()
        .filter_map(|e| match &e.event {
            RuntimeEvent::ActorExited { exit, .. } if exit.contains("panic") => Some(exit.clone()),
            _ => None,
        })
        .collect()
}

/// The robot ends stopped: the last speed command it received was `D,0,0`
/// and the simulated wheels stand still.
fn assert_left_stopped(emulator: &EmulatorHandle) {
    let last_speed = emulator
        .received()
        .into_iter()
        .rev()
        .find(|line| line.starts_with('D'));
    assert_eq!(last_speed.as_deref(), Some("D,0,0"));
    assert_eq!(emulator.with_simulator(|s| s.command()), VelocityCmd::STOP);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unplugged_port_that_comes_back_is_reconnected_and_the_robot_stopped_first() {
    let dir = scratch("replug");
    let port = dir.join("khepera");
    let first = plug_in(&port);
    let (stop, run) = start(config(&dir, &port, 300, 20));
    tokio::time::sleep(Duration::from_millis(1_500)).await;
    let before = first.requests();
    assert!(before >= 10, "the daemon was driving: {before} requests");
    unplug(first, &port).await;
    tokio::time::sleep(Duration::from_millis(1_000)).await;
    let second = plug_in(&port);
    tokio::time::sleep(Duration::from_millis(2_500)).await;
    let _ = stop.send(());
    let summary = run
        .await
        .expect("daemon task")
        .expect("the daemon rode out the unplug");

    assert!(summary.robot_stopped, "final stop confirmed");
    assert!(panics(&summary).is_empty(), "{:?}", panics(&summary));
    assert!(
        summary.actor_restarts() >= 1,
        "the unplug failed some actor"
    );
    let link = summary.driver.link;
    assert!(link.link_failures >= 1 && link.reconnects >= 1, "{link:?}");
    let received = second.received();
    // Stopped before anything else, then the version check.
    assert_eq!(
        received.first().map(String::as_str),
        Some("D,0,0"),
        "{received:?}"
    );
    assert_eq!(received.get(1).map(String::as_str), Some("B"));
    // ...and the daemon drove on through the new link.
    let moving = received
        .iter()
        .filter(|l| l.starts_with('D') && *l != "D,0,0");
    assert!(
        moving.count() >= 5,
        "{} requests after replug",
        received.len()
    );
    assert_left_stopped(&second);
}

#[tokio::test]
async fn a_port_that_stays_unplugged_exits_70_after_the_restart_budget_without_a_panic() {
    let dir = scratch("unplugged");
    let port = dir.join("khepera");
    let first = plug_in(&port);
    let config_file = dir.join("cogmap.toml");
    std::fs::write(
        &config_file,
        format!(
            "[driver]\nkind = \"khepera-serial\"\nport = \"{}\"\nbaud = 115200\ntimeout_ms = 300\n\
             [state]\ndir = \"{}\"\n",
            port.display(),
            dir.join("state").display()
        ),
    )
    .expect("config");
    let begin = Instant::now();
    let child = Command::new(cogmap())
        .arg("run")
        .arg("--config")
        .arg(&config_file)
        .env("RUST_LOG", "warn")
        .env_remove("RUST_BACKTRACE")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("cogmap run");
    tokio::time::sleep(Duration::from_millis(1_500)).await;
    assert!(first.requests() >= 10, "the daemon was driving");
    unplug(first, &port).await;
    let pid = nix::unistd::Pid::from_raw(child.id() as i32);
    // A daemon that hangs would hang the test: SIGKILL it after 25 s.
    let watchdog = tokio::spawn(async move {
        tokio::time::sleep(Duration::from_secs(25)).await;
        let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGKILL);
    });
    let output = tokio::task::spawn_blocking(move || child.wait_with_output())
        .await
        .expect("join")
        .expect("wait");
    watchdog.abort();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(70), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.contains("khepera link failed"), "{stderr}");
    // The default budget (more than 5 restarts in 10 s, backoff doubling
    // from 0.1 s) is spent after ≈ 3 s, not at the first failure.
    let took = begin.elapsed();
    assert!(
        took > Duration::from_millis(1_500 + 2_500) && took < Duration::from_secs(20),
        "{took:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_silent_for_a_second_is_ridden_out() {
    let dir = scratch("silent");
    let port = dir.join("khepera");
    let emulator = plug_in(&port);
    let (stop, run) = start(config(&dir, &port, 200, 20));
    tokio::time::sleep(Duration::from_millis(1_000)).await;
    emulator.set_silent(true);
    tokio::time::sleep(Duration::from_millis(1_000)).await;
    emulator.set_silent(false);
    let resumed = emulator.requests();
    tokio::time::sleep(Duration::from_millis(1_500)).await;
    let _ = stop.send(());
    let summary = run
        .await
        .expect("daemon task")
        .expect("rode out the silence");
    assert!(summary.robot_stopped);
    assert!(summary.driver.errors >= 1, "the silence timed out");
    assert!(panics(&summary).is_empty());
    assert!(
        emulator.requests() >= resumed + 15,
        "driving again after the silence"
    );
    assert_left_stopped(&emulator);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_stray_lines_and_partial_lines_do_not_stop_the_daemon() {
    let dir = scratch("garbage");
    let port = dir.join("khepera");
    let emulator = plug_in(&port);
    let (stop, run) = start(config(&dir, &port, 200, 50));
    tokio::time::sleep(Duration::from_millis(500)).await;
    // A stray line before every 4th reply, a partial one every 20th; a
    // reset banner in the middle.
    emulator.set_noise(4);
    tokio::time::sleep(Duration::from_millis(1_500)).await;
    emulator.reset();
    emulator.inject(b"\xff\xfe garbage \x01\r\nh,1,2\r\n");
    tokio::time::sleep(Duration::from_millis(1_500)).await;
    let _ = stop.send(());
    let summary = run.await.expect("daemon task").expect("rode out the noise");
    assert!(summary.robot_stopped);
    assert!(panics(&summary).is_empty());
    // Counted, not fatal: the stray lines, the banner, the garbage.
    let link = summary.driver.link;
    assert!(link.discarded_lines >= 10, "{link:?}");
    assert_eq!(link.reconnects, 0, "noise is no link failure");
    // Most frames got through: 10 Hz for 3.5 s.
    assert!(summary.driver.reads >= 20, "reads {}", summary.driver.reads);
    assert!(
        summary.driver.errors * 4 <= summary.driver.reads,
        "errors {} of {} reads",
        summary.driver.errors,
        summary.driver.reads
    );
    assert_left_stopped(&emulator);
}

/// Issue repro 10: a Khepera answering in 0.45 s, inside `timeout_ms` 500,
/// then a shutdown — the stop overtakes the queued requests and is waited
/// for as long as the link needs.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_but_in_time_replies_then_shutdown_confirm_the_stop() {
    let dir = scratch("slow");
    let port = dir.join("khepera");
    let emulator = plug_in(&port);
    let (stop, run) = start(config(&dir, &port, 500, 5));
    tokio::time::sleep(Duration::from_millis(300)).await;
    emulator.set_reply_delay(Duration::from_millis(450));
    tokio::time::sleep(Duration::from_millis(3_000)).await;
    let shutdown = Instant::now();
    let _ = stop.send(());
    let summary = run
        .await
        .expect("daemon task")
        .expect("stop confirmed, state persisted");
    let took = shutdown.elapsed();
    assert!(summary.robot_stopped, "the robot confirmed the stop");
    assert_eq!(
        summary.actor_restarts(),
        0,
        "slow but in time is no failure"
    );
    assert!(took < Duration::from_secs(3), "shutdown took {took:?}");
    assert_left_stopped(&emulator);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_that_stays_silent_escalates_once_the_budget_is_spent() {
    let dir = scratch("mute");
    let port = dir.join("khepera");
    let emulator = plug_in(&port);
    let (_stop, run) = start(config(&dir, &port, 300, 5));
    tokio::time::sleep(Duration::from_millis(800)).await;
    emulator.set_silent(true);
    let begin = Instant::now();
    let outcome = tokio::time::timeout(Duration::from_secs(30), run)
        .await
        .expect("the daemon gave up within 30 s")
        .expect("daemon task");
    match outcome {
        Err(CommandError::Escalated(msg)) => assert!(msg.contains("restarted"), "{msg}"),
        other => panic!("expected an escalation (exit 70), got {other:?}"),
    }
    // Not at the first timeout: the budget (more than 5 restarts) was spent.
    assert!(
        begin.elapsed() > Duration::from_secs(2),
        "{:?}",
        begin.elapsed()
    );
    // The silent robot was still sent stops (it could not confirm them).
    assert!(emulator.received().iter().filter(|l| *l == "D,0,0").count() >= 3);
}
