//! The Khepera driver over a real pseudo-terminal: the emulator serves the
//! master side, the driver opens the slave device with tokio-serial (8N2,
//! the real serial stack). Real time (a pty is kernel I/O, which a paused
//! clock would race), so each test stays short: 115200 baud except where
//! the 9600-baud cycle itself is measured.

use std::path::Path;
use std::time::Duration;

use cogmap_config::schema::{DriverKind, DriverSection, SimSection};
use cogmap_config::{Pose, Rect, RobotModel, World};
use cogmap_drivers::khepera::protocol::wire_time;
use cogmap_drivers::khepera::{Command, EmulatorHandle, KheperaDriver, KheperaEmulator};
use cogmap_drivers::sim::Simulator;
use cogmap_drivers::{DriverError, RobotDriver, VelocityCmd};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::time::Instant;
use tokio_serial::SerialPortBuilderExt;

fn khepera() -> RobotModel {
    RobotModel::resolve("khepera").expect("khepera preset")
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
        khepera(),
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

#[tokio::test]
async fn driving_forward_moves_odometry_forward_as_commanded() {
    let (emulator, slave) = emulated(115_200);
    let mut driver = KheperaDriver::open(&section(&slave, 115_200, 500), khepera())
        .await
        .expect("opens");
    // 0.064 m/s = 8 units per wheel.
    driver
        .command(VelocityCmd {
            v: 0.064,
            omega: 0.0,
        })
        .await
        .expect("D");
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
