//! The whole daemon driving a Khepera over the real serial stack: the
//! emulator serves the master side of a pseudo-terminal, `daemon::run`
//! opens the slave device through tokio-serial as it would `/dev/ttyUSB0`.
//! Real time (a pty is kernel I/O), so the run is kept to a few seconds.

use std::time::Duration;

use cogmap_config::schema::DriverKind;
use cogmap_config::Config;
use cogmap_khepera::KheperaEmulator;
use cogmap_robot::VelocityCmd;
use cogmap_sim::Simulator;
use cogmap_sim::World;

fn state_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("cogmap-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_daemon_wanders_a_serial_khepera_and_stops_it_on_shutdown() {
    let mut config = Config::embedded_default();
    let robot = config.robot_file().expect("khepera preset");
    let world = World::resolve("lab").expect("lab");
    let simulator = Simulator::new(robot, world, &config.sim).expect("simulator");
    let (emulator, slave) = KheperaEmulator::spawn_on_pty(simulator, 115_200).expect("emulator");

    config.driver.kind = DriverKind::KheperaSerial;
    config.driver.port = slave.to_string_lossy().into_owned();
    config.driver.baud = 115_200;
    config.state.dir = state_dir("khepera-daemon");

    let summary = cogmap_runtime::daemon::run(config, tokio::time::sleep(Duration::from_secs(3)))
        .await
        .expect("daemon over the serial link");

    assert!(summary.robot_stopped, "the final stop was confirmed");
    assert!(summary.driver.stops >= 1);
    assert_eq!(
        summary.driver.errors, 0,
        "no failed request on a healthy link"
    );
    // 10 Hz polling for 3 s: about 30 frames and as many velocity commands.
    assert!(
        summary.driver.reads >= 20,
        "reads: {}",
        summary.driver.reads
    );
    assert!(
        summary.driver.commands >= 20,
        "commands: {}",
        summary.driver.commands
    );
    // Every one of them crossed the wire as a protocol request.
    assert!(emulator.requests() >= summary.driver.reads + summary.driver.commands);
    // The emulated robot really moved, and stands still now.
    let (distance, command) = emulator.with_simulator(|s| (s.distance_travelled(), s.command()));
    assert!(distance > 0.02, "the robot wandered {distance} m");
    assert_eq!(command, VelocityCmd::STOP);
}
