//! `cogmap check-config FILE`: loads and validates a configuration file the
//! way the daemon would (every section, the robot model and world it names,
//! the robot's room at the start pose) and reports the outcome.
//!
//! Success prints a one-line summary and exits 0; any problem is a
//! [`CommandError::Config`] naming file, line, column and key (exit 2).

use std::path::PathBuf;

use cogmap_config::schema::DriverKind;
use cogmap_config::{Config, RobotModel, SensorKind, World};

use crate::commands::worlds::metres;
use crate::error::CommandError;

/// Arguments of `cogmap check-config`.
#[derive(Debug, clap::Args)]
pub struct CheckConfigArgs {
    /// The configuration file to check.
    pub file: PathBuf,
}

/// Runs `cogmap check-config`.
pub fn execute(args: &CheckConfigArgs) -> Result<(), CommandError> {
    let config = Config::load(&args.file)?;
    let robot = config.robot_model()?;
    let world = config.world()?;
    println!(
        "{}",
        summary(&args.file.display().to_string(), &config, &robot, &world)
    );
    Ok(())
}

/// The one-line report of a valid configuration.
pub fn summary(origin: &str, config: &Config, robot: &RobotModel, world: &World) -> String {
    let count = |kind: SensorKind| robot.sensors.iter().filter(|s| s.kind == kind).count();
    let sensors = [
        (SensorKind::Ir, "IR"),
        (SensorKind::Sonar, "sonar"),
        (SensorKind::Bump, "bump"),
    ]
    .iter()
    .filter(|(kind, _)| count(*kind) > 0)
    .map(|(kind, label)| format!("{} {label}", count(*kind)))
    .collect::<Vec<_>>()
    .join(", ");
    let driver = match config.driver.kind {
        DriverKind::Sim => format!(
            "simulated in `{}` ({} × {} m, {} obstacles), seed {}, {} time",
            world.name,
            metres(world.bounds.width()),
            metres(world.bounds.height()),
            world.obstacles.len(),
            config.sim.seed,
            if config.sim.real_time {
                "real"
            } else {
                "paused"
            }
        ),
        DriverKind::KheperaSerial => format!(
            "khepera-serial on {} at {} baud",
            config.driver.port, config.driver.baud
        ),
    };
    format!(
        "{origin}: OK: robot `{}` ({sensors}), {driver}, state in {}",
        robot.name,
        config.state.dir.display()
    )
}
