//! `cogmap check-config FILE`: loads and validates a configuration file the
//! way the daemon would (every section, the robot model and world it names,
//! the robot's room at the start pose) and reports the outcome.
//!
//! Beyond what [`cogmap_sim::load_config`] checks, it also tries what the daemon would
//! only find out later: that `log.filter` is a valid tracing filter, that the
//! sensor-interpretation network (`neural.network`, else the shipped one)
//! loads for the robot, that `state.dir` passes the daemon's checks (not a
//! file, no symlink inside, a `map.json` there of this robot and frame), and that a
//! `khepera-serial` driver gets a robot the Khepera protocol can serve.
//!
//! Success prints a one-line summary and exits 0; any problem is a
//! [`CommandError::Config`] naming file, line, column and key (exit 2).

use std::path::PathBuf;

use cogmap_config::load::invalid_at;
use cogmap_config::schema::DriverKind;
use cogmap_config::{Config, RobotModel, SensorKind};
use cogmap_khepera::driver::WheelGeometry;
use cogmap_sim::World;
use tracing_subscriber::EnvFilter;

use crate::commands::worlds::metres;
use crate::error::CommandError;
use crate::training::resolve_network;

/// Arguments of `cogmap check-config`.
#[derive(Debug, clap::Args)]
pub struct CheckConfigArgs {
    /// The configuration file to check.
    pub file: PathBuf,
}

/// Runs `cogmap check-config`.
pub fn execute(args: &CheckConfigArgs) -> Result<(), CommandError> {
    let config = cogmap_sim::load_config(&args.file)?;
    let robot = config.robot_model()?;
    let world = World::of_config(&config)?;
    let origin = args.file.display().to_string();
    // `load_config` has read the file; reading it again only fails if it
    // vanished in between, and then there is no text to place errors in.
    let src = std::fs::read_to_string(&args.file).unwrap_or_default();
    let at =
        |key: &str, message: String| CommandError::Config(invalid_at(&src, &origin, key, message));
    if let Err(e) = EnvFilter::try_new(&config.log.filter) {
        return Err(at(
            "log.filter",
            format!("{:?} is not a tracing filter: {e}", config.log.filter),
        ));
    }
    if let Err(e) = resolve_network(&config, &robot, None) {
        return Err(at("neural.network", e.to_string()));
    }
    // The daemon's own state-directory checks (a file in the way, a
    // symlink inside), and the map it would resume: parseable, and of this
    // robot and frame.
    if let Err(e) = crate::persist::check_state_dir(&config.state.dir) {
        return Err(at("state.dir", e.to_string()));
    }
    let map_file = config.state.dir.join(crate::persist::MAP_FILE);
    if map_file.exists() {
        let identity = crate::daemon::map_identity(&config, &robot)?;
        match crate::persist::read_map_file(&map_file) {
            Err(e) => return Err(at("state.dir", e.to_string())),
            Ok((_, Some(stored))) if stored != identity => {
                return Err(at(
                    "state.dir",
                    crate::persist::PersistError::Mismatch {
                        path: map_file,
                        stored,
                        current: identity,
                    }
                    .to_string(),
                ))
            }
            Ok(_) => {}
        }
    }
    if config.driver.kind == DriverKind::KheperaSerial {
        if let Err(e) = WheelGeometry::of(&robot) {
            return Err(at(
                "robot.model",
                format!("not usable over khepera-serial: {e}"),
            ));
        }
    }
    crate::output::stdout(&format!(
        "{}\n",
        summary(&args.file.display().to_string(), &config, &robot, &world)
    ))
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
