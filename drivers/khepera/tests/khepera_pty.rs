//! The Khepera driver over a real pseudo-terminal: the emulator serves the
//! master side, the driver opens the slave device with tokio-serial (8N2,
//! the real serial stack). Real time (a pty is kernel I/O, which a paused
//! clock would race), so each test stays short: 115200 baud except where
//! the 9600-baud cycle itself is measured. The fault-injecting emulator
//! checks resynchronisation (a stray line, a reset banner and stale lines
//! before `open`, noise and partial lines), slow replies, and reconnection
//! after the port was unplugged and came back under the same name.

use std::path::Path;
use std::time::Duration;

use cogmap_config::schema::{DriverKind, DriverSection, SimSection};
use cogmap_config::{Pose, Rect, RobotFile, RobotModel};
use cogmap_khepera::protocol::wire_time;
use cogmap_khepera::{Command, EmulatorHandle, KheperaDriver, KheperaEmulator};
use cogmap_robot::{DriverError, RobotDriver, VelocityCmd};
use cogmap_sim::Simulator;
use cogmap_sim::World;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::time::Instant;
use tokio_serial::SerialPortBuilderExt;

fn khepera() -> RobotModel {
    RobotModel::resolve("khepera").expect("khepera preset")
}

/// The khepera preset with the simulator's sensor physics, for an emulated robot.
fn khepera_file() -> RobotFile {
    RobotFile::resolve("khepera").expect("khepera preset")
}

/// An empty 1 m × 0.6 m arena; the robot starts facing +x with 0.8 m free.
fn arena() -> World {
    World {
        name: "arena".into(),
        bounds: Rect::from([0.0, 0.0, 1.0, 0.6]),
        start: Pose::from([0.1, 0.3, 0.0]),
        obstacles: vec![],
    }
}

fn section(port: &Path, baud: u32, timeout_ms: u64) -> DriverSection {
    DriverSection {
        kind: DriverKind::KheperaSerial,
        port: port.to_string_lossy().into_owned(),
        baud,
        timeout_ms,
    }
}

/// An emulated Khepera at `baud` on a fresh pty; returns it and the slave path.
fn emulated(baud: u32) -> (EmulatorHandle, std::path::PathBuf) {
    let sim = Simulator::new(
        khepera_file(),
        arena(),
        &SimSection {
            seed: 11,
            ..SimSection::default()
        },
    )
    .expect("simulator");
    KheperaEmulator::spawn_on_pty(sim, baud).expect("emulator on a pty")
}

#[tokio::test]
async fn opens_and_reads_a_frame_over_the_serial_stack() {
    let (_emulator, slave) = emulated(115_200);
    let mut driver = KheperaDriver::open(&section(&slave, 115_200, 500), khepera())
        .await
        .expect("driver opens the pty slave");
    assert_eq!(driver.version(), ("5.02", "5.02"));
    let frame = driver.read_frame().await.expect("frame");
    assert_eq!(frame.readings.len(), 8);
    assert!(
        frame
            .readings
            .iter()
            .all(|&r| (0.0..=1023.0).contains(&r) && r.fract() == 0.0),
        "{:?}",
        frame.readings
    );
    assert!(frame.bumps.is_empty());
    let o = frame.odometry;
    assert!(o.x.abs() < 1e-9 && o.y.abs() < 1e-9 && o.theta.abs() < 1e-9);
}

/// An emulated robot at 115200 baud, opened and driving straight at
/// 0.064 m/s (8 units per wheel: `D,8,8`).
async fn driving() -> (EmulatorHandle, KheperaDriver) {
    let (emulator, slave) = emulated(115_200);
    let mut driver = KheperaDriver::open(&section(&slave, 115_200, 500), khepera())
        .await
        .expect("opens");
    driver
        .command(VelocityCmd {
            v: 0.064,
            omega: 0.0,
        })
        .await
        .expect("D");
    (emulator, driver)
}

#[tokio::test]
async fn driving_forward_moves_odometry_forward_as_commanded() {
    let (emulator, mut driver) = driving().await;
    let since = Instant::now();
    tokio::time::sleep(Duration::from_millis(800)).await;
    let frame = driver.read_frame().await.expect("frame");
    let elapsed = since.elapsed().as_secs_f64();
    driver.stop().await.expect("stop");
    let expected = 0.064 * elapsed;
    // The default preset's odometry errors (slip, unequal wheels) are small
    // over 5 cm; the N request sits inside `elapsed` too.
    assert!(
        frame.odometry.x > 0.85 * expected && frame.odometry.x < 1.05 * expected,
        "odometry {:?}, commanded ≈ {expected} m",
        frame.odometry
    );
    assert!(frame.odometry.y.abs() < 0.005, "{:?}", frame.odometry);
    let truly = emulator.with_simulator(|s| s.true_pose().x - 0.1);
    assert!(truly > 0.8 * expected, "truly moved {truly} m");
}

#[tokio::test]
async fn a_malformed_command_gets_z() {
    let (emulator, slave) = emulated(115_200);
    let port = tokio_serial::new(slave.to_string_lossy(), 115_200)
        .data_bits(tokio_serial::DataBits::Eight)
        .parity(tokio_serial::Parity::None)
        .stop_bits(tokio_serial::StopBits::Two)
        .open_native_async()
        .expect("open the slave");
    let (read, mut write) = tokio::io::split(port);
    let mut lines = BufReader::new(read).lines();
    for request in ["X,1\r", "D,200,0\n", "N,1\r\n", "H\n"] {
        write.write_all(request.as_bytes()).await.expect("write");
    }
    let mut replies = Vec::new();
    for _ in 0..4 {
        let line = tokio::time::timeout(Duration::from_secs(2), lines.next_line())
            .await
            .expect("a reply in time")
            .expect("read")
            .expect("line open");
        replies.push(line);
    }
    // `lines` strips the CRLF.
    assert_eq!(
        replies,
        [
            "z,Protocol error",
            "z,Protocol error",
            "z,Protocol error",
            "h,0,0"
        ]
    );
    drop((lines, write));
    let summary = emulator.close().await.expect("emulator ran");
    assert_eq!((summary.requests, summary.protocol_errors), (4, 3));
}

#[tokio::test]
async fn a_silent_robot_times_out_instead_of_hanging_and_recovers() {
    let (emulator, slave) = emulated(115_200);
    let mut driver = KheperaDriver::open(&section(&slave, 115_200, 150), khepera())
        .await
        .expect("opens");
    emulator.set_silent(true);
    let begin = Instant::now();
    match driver.read_frame().await {
        Err(DriverError::Timeout(t)) => assert_eq!(t, Duration::from_millis(150)),
        other => panic!("expected a timeout, got {other:?}"),
    }
    assert!(
        begin.elapsed() < Duration::from_secs(1),
        "{:?}",
        begin.elapsed()
    );
    // Answering again: the next exchanges work.
    emulator.set_silent(false);
    let frame = driver.read_frame().await.expect("frame after recovery");
    assert_eq!(frame.readings.len(), 8);
    driver.stop().await.expect("stop");
}

#[tokio::test]
async fn the_emulator_closing_is_a_link_error() {
    let (emulator, slave) = emulated(115_200);
    let mut driver = KheperaDriver::open(&section(&slave, 115_200, 500), khepera())
        .await
        .expect("opens");
    emulator.close().await.expect("emulator ran");
    let begin = Instant::now();
    match driver.read_frame().await {
        Err(DriverError::Link(msg)) => assert!(!msg.is_empty()),
        other => panic!("expected a link error, got {other:?}"),
    }
    assert!(
        begin.elapsed() < Duration::from_millis(500),
        "not a timeout"
    );
}

#[tokio::test]
async fn a_missing_port_is_a_link_error_naming_it() {
    match KheperaDriver::open(
        &section(Path::new("/dev/no-such-khepera"), 9600, 500),
        khepera(),
    )
    .await
    {
        Err(DriverError::Link(msg)) => assert!(msg.contains("/dev/no-such-khepera"), "{msg}"),
        other => panic!("expected a link error, got {other:?}"),
    }
}

#[tokio::test]
async fn an_n_h_d_cycle_takes_about_90_ms_at_9600_baud() {
    let (_emulator, slave) = emulated(9600);
    let mut driver = KheperaDriver::open(&section(&slave, 9600, 500), khepera())
        .await
        .expect("opens");
    let begin = Instant::now();
    let n = driver.request(Command::ReadProximity).await.expect("N");
    let h = driver.request(Command::ReadPosition).await.expect("H");
    let d = Command::SetSpeed { left: 0, right: 0 };
    let d_reply = driver.request(d).await.expect("D");
    let took = begin.elapsed();
    let chars = Command::ReadProximity.encode().len()
        + n.encode().len()
        + Command::ReadPosition.encode().len()
        + h.encode().len()
        + d.encode().len()
        + d_reply.encode().len();
    let wire = wire_time(chars, 9600);
    // The emulator sleeps the wire time; the kernel and scheduler add a
    // little on a loaded machine.
    assert!(
        took >= wire && took < wire + Duration::from_millis(150),
        "cycle {took:?}, wire time {wire:?} for {chars} characters"
    );
    assert!(
        wire >= Duration::from_millis(40) && wire <= Duration::from_millis(100),
        "{wire:?}"
    );
}

#[tokio::test]
async fn one_stray_line_does_not_desynchronise_the_driver() {
    let (emulator, slave) = emulated(115_200);
    let mut driver = KheperaDriver::open(&section(&slave, 115_200, 300), khepera())
        .await
        .expect("opens");
    // The independent check's repro: one extra `b` line on the line.
    emulator.inject(b"b,5.02,5.02\r\n");
    tokio::time::sleep(Duration::from_millis(20)).await;
    for i in 0..10 {
        driver
            .read_frame()
            .await
            .unwrap_or_else(|e| panic!("frame {i} after a stray line: {e}"));
    }
    // Injected while no exchange was pending: flushed before the next command.
    assert_eq!(driver.link_stats().discarded, 1);
    driver.stop().await.expect("stop");
}

#[tokio::test]
async fn open_survives_a_reset_banner_and_stale_lines_five_times_in_a_row() {
    let (emulator, slave) = emulated(115_200);
    for round in 0..5 {
        // What a robot that was reset, or a previous session, left on the line.
        emulator.reset();
        emulator.inject(b"n,1,2,3,4,5,6,7,8\r\nh,0,0\r\nd\r\n");
        tokio::time::sleep(Duration::from_millis(20)).await;
        let mut driver = KheperaDriver::open(&section(&slave, 115_200, 300), khepera())
            .await
            .unwrap_or_else(|e| panic!("open {round} after a banner and stale lines: {e}"));
        assert_eq!(driver.version(), ("5.02", "5.02"));
        assert!(
            driver.link_stats().discarded >= 3,
            "{:?}",
            driver.link_stats()
        );
        driver.read_frame().await.expect("a frame");
    }
    // Every open stopped the robot before anything else.
    let received = emulator.received();
    let opens: Vec<_> = received
        .windows(2)
        .filter(|w| w[1] == "B")
        .map(|w| w[0].clone())
        .collect();
    assert_eq!(opens, vec!["D,0,0".to_string(); 5]);
}

#[tokio::test]
async fn a_reset_while_driving_is_survived_and_leaves_the_motors_off() {
    let (emulator, slave) = emulated(115_200);
    let mut driver = KheperaDriver::open(&section(&slave, 115_200, 300), khepera())
        .await
        .expect("opens");
    driver
        .command(VelocityCmd {
            v: 0.05,
            omega: 0.0,
        })
        .await
        .expect("D");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let before = driver.read_frame().await.expect("frame");
    emulator.reset();
    tokio::time::sleep(Duration::from_millis(20)).await;
    let after = driver.read_frame().await.expect("frame after the reset");
    assert!(
        driver.link_stats().discarded >= 2,
        "the banner was discarded"
    );
    // The reset zeroed the counters: the driver sees a big backwards delta
    // (a reset robot cannot be told from one that drove back), but the
    // motors are off as the emulator reports them.
    assert_eq!(
        driver.request(Command::ReadSpeed).await.expect("E"),
        cogmap_khepera::Reply::Speed { left: 0, right: 0 }
    );
    assert!(before.odometry.x > 0.0 && after.t > before.t);
}

#[tokio::test]
async fn noise_and_partial_lines_cost_single_exchanges_not_the_link() {
    let (emulator, slave) = emulated(115_200);
    let mut driver = KheperaDriver::open(&section(&slave, 115_200, 150), khepera())
        .await
        .expect("opens");
    emulator.set_noise(3);
    let mut failed = 0;
    for _ in 0..30 {
        match driver.read_frame().await {
            Ok(frame) => assert_eq!(frame.readings.len(), 8),
            Err(DriverError::Protocol(_) | DriverError::Timeout(_)) => failed += 1,
            Err(e) => panic!("noise is no link failure: {e}"),
        }
    }
    // Only the partial line (one noise line in five) corrupts a reply.
    assert!(failed <= 6, "{failed} of 30 frames failed");
    assert!(
        driver.link_stats().discarded >= 10,
        "{:?}",
        driver.link_stats()
    );
    emulator.set_noise(0);
    for _ in 0..5 {
        driver.read_frame().await.expect("in step again");
    }
}

#[tokio::test]
async fn slow_replies_inside_the_timeout_are_no_error() {
    let (emulator, slave) = emulated(115_200);
    let mut driver = KheperaDriver::open(&section(&slave, 115_200, 300), khepera())
        .await
        .expect("opens");
    emulator.set_reply_delay(Duration::from_millis(200));
    for _ in 0..3 {
        driver.read_frame().await.expect("slow but in time");
    }
    driver.stop().await.expect("stop");
    assert_eq!(driver.link_stats().timeouts, 0);
}

#[tokio::test]
async fn an_unplugged_port_that_comes_back_is_reopened_and_the_robot_stopped_first() {
    let dir = std::env::temp_dir().join(format!("cogmap-pty-replug-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    // Like /dev/serial/by-id/…: a stable name for a device that comes and goes.
    let port = dir.join("khepera");
    let (first, slave) = emulated(115_200);
    std::os::unix::fs::symlink(&slave, &port).expect("symlink");
    let mut driver = KheperaDriver::open(&section(&port, 115_200, 300), khepera())
        .await
        .expect("opens");
    driver
        .command(VelocityCmd {
            v: 0.05,
            omega: 0.0,
        })
        .await
        .expect("D");
    tokio::time::sleep(Duration::from_millis(200)).await;
    let before = driver.read_frame().await.expect("frame");

    // Unplugged: the line hangs up, the device disappears.
    first.close().await.expect("first robot");
    std::fs::remove_file(&port).expect("unlink");
    assert!(matches!(
        driver.read_frame().await,
        Err(DriverError::Link(_))
    ));
    assert!(!driver.link_up());
    tokio::time::sleep(Duration::from_millis(100)).await;
    match driver.read_frame().await {
        Err(DriverError::Link(msg)) => assert!(msg.contains("khepera"), "{msg}"),
        other => panic!("no port, no frame: {other:?}"),
    }

    // Plugged in again (a new pty behind the same name).
    let (second, slave) = emulated(115_200);
    std::os::unix::fs::symlink(&slave, &port).expect("symlink");
    let begin = Instant::now();
    let after = loop {
        match driver.read_frame().await {
            Ok(frame) => break frame,
            Err(DriverError::Link(_)) if begin.elapsed() < Duration::from_secs(3) => {
                tokio::time::sleep(Duration::from_millis(20)).await
            }
            Err(e) => panic!("not reconnected: {e}"),
        }
    };
    assert_eq!(driver.link_stats().reconnects, 1);
    // The reconnected robot was stopped before anything else.
    assert_eq!(second.received().first().map(String::as_str), Some("D,0,0"));
    // Odometry continues from the new robot's counters (a fresh robot: 0).
    assert!((after.odometry.x - before.odometry.x).abs() < 1e-9);
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn a_driver_dropped_while_driving_stops_the_robot() {
    // A panic unwinding the driver actor drops the driver without the
    // supervisor's stop: the drop itself writes D,0,0.
    let (emulator, driver) = driving().await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    drop(driver);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let received = emulator.received();
    let driving = received
        .iter()
        .rposition(|l| l == "D,8,8")
        .expect("the drive command reached the robot");
    assert_eq!(
        received.get(driving + 1).map(String::as_str),
        Some("D,0,0"),
        "{received:?}"
    );
    // And the robot stood still from then on.
    let at = emulator.with_simulator(|s| s.true_pose().x);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let later = emulator.with_simulator(|s| s.true_pose().x);
    assert!(
        (later - at).abs() < 1e-6,
        "moved {} m after the drop",
        later - at
    );
}
