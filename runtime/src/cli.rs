//! The `cogmap` command line (docs/architecture.md §5).

use clap::{Parser, Subcommand};

use crate::commands;

/// cogmap: learns a variable-resolution cognitive map of an indoor environment.
#[derive(Debug, Parser)]
#[command(name = "cogmap", version)]
pub struct Cli {
    /// The subcommand; none runs the daemon on the embedded default, as `cargo run` does.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The subcommands of docs/architecture.md §5.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The daemon: runs until SIGINT/SIGTERM, then stops the robot, persists the map and exits 0.
    Run(commands::run::RunArgs),
    /// One batch run in simulated time, as fast as possible.
    Sim(commands::sim::SimArgs),
    /// Trains the sensor-interpretation network for the configured robot.
    Train(commands::train::TrainArgs),
    /// Evaluates a network against a hand-made inverse sensor model.
    EvalNetwork(commands::eval_network::EvalNetworkArgs),
    /// The map that perfect perception would build.
    Ideal(commands::ideal::IdealArgs),
    /// Draws a persisted map.
    Render(commands::render::RenderArgs),
    /// Validates a config file: exit 0, or the error and exit 2.
    CheckConfig(commands::check_config::CheckConfigArgs),
    /// Lists the built-in worlds, or generates one (`worlds generate`).
    Worlds(commands::worlds::WorldsArgs),
    /// Many sim runs over a suite of worlds × seeds × variations: a table, a JSON report, a contact sheet.
    Bench(commands::bench::BenchArgs),
    /// Exports a learned map: ROS map_server PGM + YAML, or GeoJSON.
    Export(commands::export::ExportArgs),
    /// Runs the learner again on a recording (`--record`): the same map from a sim's recording.
    Replay(commands::replay::ReplayArgs),
    /// Measures the robot's IR calibration against a flat wall and writes a robot file.
    Calibrate(commands::calibrate::CalibrateArgs),
}

impl Command {
    /// Whether the command sets up logging itself (from its config's `[log]`).
    pub fn configures_logging(&self) -> bool {
        matches!(
            self,
            Command::Run(_)
                | Command::Sim(_)
                | Command::Bench(_)
                | Command::Replay(_)
                | Command::Calibrate(_)
        )
    }

    /// Runs the command.
    pub fn execute(&self) -> Result<(), crate::error::CommandError> {
        match self {
            Command::Run(a) => commands::run::execute(a),
            Command::Sim(a) => commands::sim::execute(a),
            Command::Train(a) => commands::train::execute(a),
            Command::EvalNetwork(a) => commands::eval_network::execute(a),
            Command::Ideal(a) => commands::ideal::execute(a),
            Command::Render(a) => commands::render::execute(a),
            Command::CheckConfig(a) => commands::check_config::execute(a),
            Command::Worlds(a) => commands::worlds::execute(a),
            Command::Bench(a) => commands::bench::execute(a),
            Command::Export(a) => commands::export::execute(a),
            Command::Replay(a) => commands::replay::execute(a),
            Command::Calibrate(a) => commands::calibrate::execute(a),
        }
    }
}
