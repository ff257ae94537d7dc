//! The Khepera driver against its emulator over an in-memory duplex stream,
//! on a paused tokio clock: exact wire time, position mode, counter wrap,
//! determinism, and the driver's handling of a misbehaving robot.

use std::time::Duration;

use cogmap_config::schema::{OdometryErrors, SimSection};
use cogmap_config::{Pose, Rect, RobotFile, RobotModel};
use cogmap_khepera::protocol::{wire_time, ControlMode};
use cogmap_khepera::{Command, EmulatorError, KheperaDriver, KheperaEmulator, Reply};
use cogmap_robot::{DriverError, RobotDriver, VelocityCmd};
use cogmap_sim::Simulator;
use cogmap_sim::World;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::time::Instant;

const TIMEOUT: Duration = Duration::from_millis(500);

fn khepera() -> RobotModel {
    RobotModel::resolve("khepera").expect("khepera preset")
}

/// The khepera preset with the simulator's sensor physics, for an emulated robot.
fn khepera_file() -> RobotFile {
    RobotFile::resolve("khepera").expect("khepera preset")
}

/// A 1 m × 0.6 m arena with one block; the robot starts facing +x with
/// 0.5 m free ahead of it.
fn arena() -> World {
    World::from_rects(
        "arena",
        Rect::from([0.0, 0.0, 1.0, 0.6]),
        Pose::from([0.1, 0.3, 0.0]),
        [Rect::from([0.7, 0.0, 0.8, 0.2])],
    )
}

fn simulator(seed: u64, errors: OdometryErrors) -> Simulator {
    let sim = SimSection {
        seed,
        real_time: false,
        step_ms: 10,
        odometry: errors,
        ..SimSection::default()
    };
    Simulator::new(khepera_file(), arena(), &sim).expect("simulator")
}

fn exact() -> OdometryErrors {
    OdometryErrors {
        wheel_diameter_ratio: 1.0,
        wheel_base_ratio: 1.0,
        slip: 0.0,
    }
}

/// A driver talking to an emulator of `sim` at `baud` over a duplex.
async fn connect(sim: Simulator, baud: u32) -> (KheperaDriver, cogmap_khepera::EmulatorHandle) {
    let (host, robot) = tokio::io::duplex(4096);
    let emulator = KheperaEmulator::spawn(robot, sim, baud).expect("emulator");
    let driver = KheperaDriver::from_stream(host, khepera(), TIMEOUT)
        .await
        .expect("driver opens");
    (driver, emulator)
}

/// Wire time of one exchange: request line with its LF, reply with its CRLF.
fn exchange_time(cmd: Command, reply: &Reply, baud: u32) -> Duration {
    wire_time(cmd.encode().len(), baud) + wire_time(reply.encode().len(), baud)
}

/// One N+H+D cycle; returns its tokio-time duration and the wire time its
/// exact replies imply.
async fn cycle(driver: &mut KheperaDriver, baud: u32) -> (Duration, Duration) {
    // Counters as after some 10 m of travel, so the `h` reply has its
    // usual length rather than `h,0,0`.
    driver
        .request(Command::SetPosition {
            left: 123_456,
            right: -123_456,
        })
        .await
        .expect("G");
    let begin = Instant::now();
    let n = driver.request(Command::ReadProximity).await.expect("N");
    let h = driver.request(Command::ReadPosition).await.expect("H");
    let d_cmd = Command::SetSpeed {
        left: 10,
        right: -10,
    };
    let d = driver.request(d_cmd).await.expect("D");
    let took = begin.elapsed();
    let expected = exchange_time(Command::ReadProximity, &n, baud)
        + exchange_time(Command::ReadPosition, &h, baud)
        + exchange_time(d_cmd, &d, baud);
    (took, expected)
}

#[tokio::test(start_paused = true)]
async fn cycle_time_is_the_wire_time_at_9600_and_115200_baud() {
    for (baud, low_ms, high_ms) in [(9600, 60.0, 100.0), (115_200, 5.0, 9.0)] {
        let (mut driver, _emulator) = connect(simulator(1, exact()), baud).await;
        let (took, expected) = cycle(&mut driver, baud).await;
        // Each exchange's reply deadline is rounded up to the timer's 1 ms
        // resolution.
        assert!(
            took >= expected && took <= expected + Duration::from_millis(3),
            "{baud} baud: cycle {took:?}, wire time {expected:?}"
        );
        let ms = took.as_secs_f64() * 1e3;
        assert!(
            (low_ms..=high_ms).contains(&ms),
            "{baud} baud: {ms} ms per N+H+D cycle"
        );
    }
}

#[tokio::test(start_paused = true)]
async fn driving_forward_moves_odometry_as_commanded() {
    let (mut driver, emulator) = connect(simulator(3, exact()), 9600).await;
    let first = driver.read_frame().await.expect("frame");
    assert_eq!(first.readings.len(), 8);
    assert!(first.bumps.is_empty(), "the Khepera has no bump switches");
    assert!(first.odometry.x.abs() < 1e-9 && first.odometry.y.abs() < 1e-9);
    // 0.048 m/s = 6 units per wheel, for 3 s.
    driver
        .command(VelocityCmd {
            v: 0.048,
            omega: 0.0,
        })
        .await
        .expect("D");
    let moving_since = Instant::now();
    tokio::time::sleep(Duration::from_secs(3)).await;
    let frame = driver.read_frame().await.expect("frame");
    let elapsed = moving_since.elapsed().as_secs_f64();
    driver.stop().await.expect("stop");
    let expected = 0.048 * elapsed;
    assert!(
        (frame.odometry.x - expected).abs() < 0.004,
        "odometry {:?}, expected x ≈ {expected}",
        frame.odometry
    );
    assert!(frame.odometry.y.abs() < 1e-6 && frame.odometry.theta.abs() < 1e-6);
    // With exact odometry the robot truly moved as much.
    let true_dx = emulator.with_simulator(|s| s.true_pose().x) - 0.1;
    assert!(
        (true_dx - frame.odometry.x).abs() < 1e-3,
        "true {true_dx}, odometry {}",
        frame.odometry.x
    );
    // Stopped: the counters hold still.
    let a = driver.request(Command::ReadPosition).await.expect("H");
    tokio::time::sleep(Duration::from_secs(1)).await;
    let b = driver.request(Command::ReadPosition).await.expect("H");
    assert_eq!(a, b);
}

#[tokio::test(start_paused = true)]
async fn odometry_is_continuous_across_the_32_bit_counter_wrap() {
    let (mut driver, _emulator) = connect(simulator(4, exact()), 115_200).await;
    let near_max = i32::MAX - 300;
    assert_eq!(
        driver
            .request(Command::SetPosition {
                left: near_max,
                right: near_max
            })
            .await
            .expect("G"),
        Reply::PositionSet
    );
    // 5 units = 500 pulses/s for 2 s: 1000 pulses, past i32::MAX.
    driver
        .request(Command::SetSpeed { left: 5, right: 5 })
        .await
        .expect("D");
    tokio::time::sleep(Duration::from_secs(2)).await;
    driver.stop().await.expect("stop");
    let frame = driver.read_frame().await.expect("frame");
    let Reply::Position { left, right } = driver.request(Command::ReadPosition).await.expect("H")
    else {
        panic!("H answered with another reply");
    };
    assert!(left < 0 && right < 0, "counters wrapped: {left}, {right}");
    let pulses = f64::from(left.wrapping_sub(near_max));
    assert!(pulses > 990.0, "{pulses} pulses");
    assert!(
        (frame.odometry.x - pulses * 0.00008).abs() < 1e-9,
        "odometry {:?} for {pulses} pulses",
        frame.odometry
    );
}

#[tokio::test(start_paused = true)]
async fn position_mode_reaches_its_counter_targets() {
    let (mut driver, _emulator) = connect(simulator(5, exact()), 115_200).await;
    assert_eq!(
        driver
            .request(Command::MoveTo {
                left: 400,
                right: -200
            })
            .await
            .expect("C"),
        Reply::MoveToSet
    );
    let Reply::MotionStatus { left, .. } =
        driver.request(Command::ReadMotionStatus).await.expect("K")
    else {
        panic!("K answered with another reply");
    };
    assert_eq!(left.mode, ControlMode::Position);
    assert!(!left.target_reached);
    tokio::time::sleep(Duration::from_secs(3)).await;
    assert_eq!(
        driver.request(Command::ReadPosition).await.expect("H"),
        Reply::Position {
            left: 400,
            right: -200
        }
    );
    let Reply::MotionStatus { left, right } =
        driver.request(Command::ReadMotionStatus).await.expect("K")
    else {
        panic!("K answered with another reply");
    };
    assert!(left.target_reached && right.target_reached);
    assert_eq!((left.error, right.error), (0, 0));
}

#[tokio::test(start_paused = true)]
async fn every_other_command_gets_its_reply() {
    let (mut driver, _emulator) = connect(simulator(6, exact()), 115_200).await;
    assert_eq!(driver.version(), ("5.02", "5.02"));
    driver
        .request(Command::SetSpeed { left: 3, right: -4 })
        .await
        .expect("D");
    // `E` reports what the wheels measured over the last control period.
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert_eq!(
        driver.request(Command::ReadSpeed).await.expect("E"),
        Reply::Speed { left: 3, right: -4 }
    );
    assert_eq!(
        driver
            .request(Command::SetLed {
                led: 1,
                action: cogmap_khepera::protocol::LedAction::Toggle
            })
            .await
            .expect("L"),
        Reply::LedSet
    );
    let Reply::Ambient(values) = driver.request(Command::ReadAmbient).await.expect("O") else {
        panic!("O answered with another reply");
    };
    assert!(values.iter().all(|&v| v <= 1023));
}

#[tokio::test(start_paused = true)]
async fn the_emulated_robot_obeys_the_hardware_limit_not_the_daemons_max_speed() {
    let (mut driver, emulator) = connect(simulator(9, exact()), 115_200).await;
    // 127 units = 1.016 m/s, ten times the model's working max_speed (0.1 m/s,
    // which the driver enforces on velocity commands, not the robot).
    driver
        .request(Command::SetSpeed {
            left: 127,
            right: 127,
        })
        .await
        .expect("D");
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(
        driver.request(Command::ReadSpeed).await.expect("E"),
        Reply::Speed {
            left: 127,
            right: 127
        }
    );
    let Reply::Position { left, .. } = driver.request(Command::ReadPosition).await.expect("H")
    else {
        panic!("H answered with another reply");
    };
    // 127 pulses per 10 ms for ≥ 0.2 s.
    assert!(left >= 2_540, "{left} pulses");
    let Reply::MotionStatus { left, .. } =
        driver.request(Command::ReadMotionStatus).await.expect("K")
    else {
        panic!("K answered with another reply");
    };
    assert_eq!(left.mode, ControlMode::Speed);
    assert!(left.target_reached && left.error == 0, "{left:?}");
    assert!(emulator.with_simulator(|s| s.true_pose().x) > 0.3);
}

#[tokio::test(start_paused = true)]
async fn driven_into_a_wall_the_wheels_stall_and_e_and_k_say_so() {
    let (mut driver, emulator) = connect(simulator(10, exact()), 115_200).await;
    driver
        .request(Command::SetSpeed {
            left: 40,
            right: 40,
        })
        .await
        .expect("D");
    // 0.32 m/s against a wall 0.87 m ahead (less the body radius): there
    // after 3 s, and pushing.
    tokio::time::sleep(Duration::from_secs(4)).await;
    let Reply::Position { left: a, .. } = driver.request(Command::ReadPosition).await.expect("H")
    else {
        panic!("H answered with another reply");
    };
    // (The emulator integrates the simulator when a request arrives.)
    assert!(emulator.with_simulator(|s| s.in_contact()), "at the wall");
    assert_eq!(
        driver.request(Command::ReadSpeed).await.expect("E"),
        Reply::Speed { left: 0, right: 0 },
        "E reports the measured speed, not the commanded 40"
    );
    let Reply::MotionStatus { left, right } =
        driver.request(Command::ReadMotionStatus).await.expect("K")
    else {
        panic!("K answered with another reply");
    };
    for wheel in [left, right] {
        assert_eq!(wheel.mode, ControlMode::Speed);
        assert!(!wheel.target_reached, "a stalled wheel: {wheel:?}");
        assert_eq!(wheel.error, 40);
    }
    let Reply::Position { left: b, .. } = driver.request(Command::ReadPosition).await.expect("H")
    else {
        panic!("H answered with another reply");
    };
    assert_eq!(a, b, "the counters froze");
}

#[tokio::test(start_paused = true)]
async fn a_seed_gives_the_same_frames_bit_for_bit() {
    async fn run(seed: u64) -> Vec<(Vec<f64>, Pose)> {
        let errors = OdometryErrors {
            wheel_diameter_ratio: 1.01,
            wheel_base_ratio: 0.98,
            slip: 0.02,
        };
        let (mut driver, _emulator) = connect(simulator(seed, errors), 9600).await;
        let mut frames = Vec::new();
        driver
            .command(VelocityCmd {
                v: 0.05,
                omega: 0.3,
            })
            .await
            .expect("D");
        for _ in 0..10 {
            let f = driver.read_frame().await.expect("frame");
            frames.push((f.readings, f.odometry));
        }
        frames
    }
    let a = run(7).await;
    assert_eq!(a, run(7).await);
    assert_ne!(a, run(8).await, "another seed gives other noise");
}

#[tokio::test(start_paused = true)]
async fn a_nomad_cannot_be_emulated() {
    let nomad = RobotFile::resolve("nomad200").expect("preset");
    let world = World {
        name: "big".into(),
        bounds: Rect::from([0.0, 0.0, 10.0, 10.0]),
        start: Pose::from([5.0, 5.0, 0.0]),
        obstacles: vec![],
    };
    let sim = Simulator::new(nomad, world, &SimSection::default()).expect("sim");
    let (_host, robot) = tokio::io::duplex(64);
    assert!(matches!(
        KheperaEmulator::spawn(robot, sim, 9600),
        Err(EmulatorError::NotAKhepera(_))
    ));
}

/// A hand-written robot on the far end of a duplex: answers the opening
/// `D`, `B` and `G`, then each next request with the next `(delay, reply)` of
/// the script, then keeps the line open answering nothing more.
async fn scripted_robot(
    script: Vec<(Duration, &'static str)>,
) -> Result<KheperaDriver, DriverError> {
    let (host, robot) = tokio::io::duplex(4096);
    tokio::spawn(async move {
        let (read, mut write) = tokio::io::split(robot);
        let mut lines = BufReader::new(read).lines();
        let opening = [
            (Duration::ZERO, "d\r\n"),
            (Duration::ZERO, "b,5.02,5.02\r\n"),
            (Duration::ZERO, "g\r\n"),
        ];
        for (delay, answer) in opening.into_iter().chain(script) {
            if lines.next_line().await.ok().flatten().is_none() {
                return;
            }
            tokio::time::sleep(delay).await;
            if write.write_all(answer.as_bytes()).await.is_err() {
                return;
            }
        }
        while let Ok(Some(_)) = lines.next_line().await {}
    });
    KheperaDriver::from_stream(host, khepera(), TIMEOUT).await
}

#[tokio::test(start_paused = true)]
async fn a_late_reply_after_a_timeout_is_skipped() {
    let late = TIMEOUT + Duration::from_millis(200);
    let mut driver = scripted_robot(vec![
        (late, "n,1,2,3,4,5,6,7,8\r\n"),
        (Duration::ZERO, "h,5,-5\r\n"),
        (Duration::ZERO, "h,6,-6\r\n"),
    ])
    .await
    .expect("opens");
    assert!(matches!(
        driver.request(Command::ReadProximity).await,
        Err(DriverError::Timeout(_))
    ));
    // The late `n` arrives first and is not taken for the `h`.
    assert_eq!(
        driver.request(Command::ReadPosition).await.expect("H"),
        Reply::Position { left: 5, right: -5 }
    );
    assert_eq!(
        driver.request(Command::ReadPosition).await.expect("H"),
        Reply::Position { left: 6, right: -6 }
    );
}

#[tokio::test(start_paused = true)]
async fn wrong_letters_z_and_garbage_are_protocol_errors() {
    for (reply, needle) in [
        ("h,1,2\r\n", "no 'n' reply to N within 500ms; the robot sent 1 unrelated line(s), the last \"h,1,2\""),
        ("z,Protocol error\r\n", "did not understand"),
        ("n,1,2,3\r\n", "takes 8 field(s)"),
        ("n,1,2,3,4,5,6,7,4000\n", "outside 0..=1023"),
    ] {
        let mut driver = scripted_robot(vec![(Duration::ZERO, reply)])
            .await
            .expect("opens");
        match driver.read_frame().await {
            Err(DriverError::Protocol(msg)) => {
                assert!(msg.contains(needle), "{reply:?}: {msg}")
            }
            other => panic!("{reply:?}: expected a protocol error, got {other:?}"),
        }
    }
}

#[tokio::test(start_paused = true)]
async fn a_robot_that_never_answers_times_out_on_open() {
    let (host, _robot) = tokio::io::duplex(4096);
    let begin = Instant::now();
    match KheperaDriver::from_stream(host, khepera(), TIMEOUT).await {
        Err(DriverError::Timeout(t)) => assert_eq!(t, TIMEOUT),
        other => panic!("expected a timeout, got {other:?}"),
    }
    assert_eq!(begin.elapsed(), TIMEOUT);
}
