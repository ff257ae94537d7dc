//! `cogmap calibrate` end to end over a real pseudo-terminal: the binary
//! opens the pty's slave with tokio-serial (as it would `/dev/ttyUSB0`)
//! while an emulated Khepera serves the master side. The emulated robot
//! stands 1 mm from a flat wall and its IR sensors have a true calibration
//! of their own (the emulator's `set_ir_calibration`), unknown to the host,
//! which knows only the nominal `khepera` robot file. Calibration must
//! recover each front sensor's gain within 10 % and offset within 10 % or
//! two noise σ (counts), write a robot
//! file the loader reads, and leave the robot stopped — also when it is
//! interrupted by SIGINT half-way. Real time, about ten seconds per test.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cogmap_config::schema::SimSection;
use cogmap_config::RobotFile;
use cogmap_khepera::{EmulatorHandle, KheperaEmulator};
use cogmap_robot::VelocityCmd;
use cogmap_sim::{Simulator, World};

use cogmap_tests::cogmap_binary as cogmap;

/// The emulated sensors' true (gain, offset), read-out order; the front
/// pair (2, 3) is what calibration can fit.
const TRUTH: [(f64, f64); 8] = [
    (0.6, 30.0),
    (1.4, -20.0),
    (0.8, 40.0),
    (1.3, -30.0),
    (1.2, 15.0),
    (0.7, 25.0),
    (1.1, -10.0),
    (0.9, 12.0),
];

fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cogmap-calibrate-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// A 0.5 × 0.4 m box; the robot faces the wall at x = 0.5 with its rim
/// 1 mm from it.
const WALL_WORLD: &str = r#"name = "calibration-wall"
bounds = [0.0, 0.0, 0.5, 0.4]
start = [0.4715, 0.2, 0.0]
"#;

/// The emulated, mis-calibrated Khepera on a fresh pty at 115200 baud,
/// reachable as `port`; and the config file that drives it.
fn set_up(dir: &Path) -> (EmulatorHandle, PathBuf) {
    let world =
        World::from_toml_str(WALL_WORLD, "calibration-wall.toml").expect("the wall world parses");
    let robot = RobotFile::resolve("khepera").expect("preset");
    let sim = Simulator::new(robot, world, &SimSection::default()).expect("simulator");
    let (emulator, slave) = KheperaEmulator::spawn_on_pty(sim, 115_200).expect("emulator");
    emulator.set_ir_calibration(Some(TRUTH));
    let port = dir.join("khepera");
    std::os::unix::fs::symlink(slave, &port).expect("symlink the port");
    let config = dir.join("calibrate.toml");
    std::fs::write(
        &config,
        format!(
            "[robot]\nmodel = \"khepera\"\n[driver]\nkind = \"khepera-serial\"\nport = \"{}\"\n\
             baud = 115200\ntimeout_ms = 300\n[log]\nfilter = \"warn\"\n",
            port.display()
        ),
    )
    .expect("write the config");
    (emulator, config)
}

fn calibrate(config: &Path, out: &Path) -> Command {
    let mut command = Command::new(cogmap());
    command
        .arg("calibrate")
        .arg("--config")
        .arg(config)
        .arg("--out")
        .arg(out)
        .args([
            "--start-gap",
            "0.001",
            "--step",
            "0.003",
            "--travel",
            "0.09",
        ])
        .args(["--speed", "0.04", "--samples", "6", "--settle-ms", "50"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    command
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

fn within(found: f64, truth: f64, tolerance: f64) -> bool {
    (found - truth).abs() <= tolerance * truth.abs()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn calibration_recovers_the_front_sensors_gain_and_offset_within_10_percent() {
    let dir = scratch("fit");
    let (emulator, config) = set_up(&dir);
    let out = dir.join("khepera-lab.toml");
    let started = Instant::now();
    let output = tokio::task::spawn_blocking(move || calibrate(&config, &out).output())
        .await
        .expect("join")
        .expect("run cogmap calibrate");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stdout}\n{stderr}");
    eprintln!(
        "{stdout}calibrated in {:.1} s",
        started.elapsed().as_secs_f64()
    );

    let path = dir.join("khepera-lab.toml");
    let text = std::fs::read_to_string(&path).expect("the robot file");
    let robot = RobotFile::from_toml_str(&text, &path.display().to_string())
        .expect("the robot file reads back through the loader");
    assert_eq!(robot.model.name, "khepera-calibrated");
    for i in [2, 3] {
        let (gain, offset) = (robot.model.sensors[i].gain, robot.model.sensors[i].offset);
        let (true_gain, true_offset) = TRUTH[i];
        // An offset is an additive constant in counts: within 10 % of it,
        // or within twice the sensor's absolute noise (one reading's σ),
        // whichever is larger — the fit's offset scatters by about that
        // from run to run (the real-time emulator's noise).
        let offset_tolerance = (0.10 * true_offset.abs()).max(2.0 * robot.physics.ir.noise_abs);
        assert!(
            within(gain, true_gain, 0.10) && (offset - true_offset).abs() <= offset_tolerance,
            "sensor {i}: gain {gain} offset {offset}, truth {true_gain} {true_offset}\n{stdout}"
        );
    }
    // The side sensors never see the wall: gain 1, and an offset that
    // makes them read their true floor as the nominal one.
    let floor = robot.model.ir.noise_floor;
    for i in [0, 5] {
        let sensor = &robot.model.sensors[i];
        let true_floor = TRUTH[i].0 * floor + TRUTH[i].1;
        assert_eq!(sensor.gain, 1.0);
        assert!(
            (floor + sensor.offset - true_floor).abs() < 3.0,
            "sensor {i}: offset {} for a floor of {true_floor}",
            sensor.offset
        );
    }
    assert!(stdout.contains("sensor 2: gain"), "{stdout}");
    assert!(text.contains("fitted against the wall"), "{text}");
    assert_left_stopped(&emulator);
    // The robot backed away from the wall, within the travel asked for.
    let travelled = 0.4715 - emulator.with_simulator(|s| s.true_pose().x);
    assert!(
        (0.08..=0.095).contains(&travelled),
        "travelled {travelled} m"
    );
    let _ = emulator.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigint_half_way_stops_the_robot_and_writes_nothing() {
    let dir = scratch("sigint");
    let (emulator, config) = set_up(&dir);
    let out = dir.join("never.toml");
    let child = calibrate(&config, &out).spawn().expect("spawn");
    // Wait until it is driving.
    let deadline = Instant::now() + Duration::from_secs(20);
    while !emulator
        .received()
        .iter()
        .any(|l| l.starts_with('D') && l != "D,0,0")
    {
        assert!(Instant::now() < deadline, "calibration never drove");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    tokio::time::sleep(Duration::from_millis(700)).await;
    let pid = nix::unistd::Pid::from_raw(i32::try_from(child.id()).expect("pid"));
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT).expect("SIGINT");
    let output = tokio::task::spawn_blocking(move || child.wait_with_output())
        .await
        .expect("join")
        .expect("wait");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "{stderr}");
    assert!(
        stderr.contains("the robot's stop was confirmed"),
        "{stderr}"
    );
    assert!(
        !out.exists(),
        "no robot file after an interrupted calibration"
    );
    assert_left_stopped(&emulator);
    let _ = emulator.close().await;
}
