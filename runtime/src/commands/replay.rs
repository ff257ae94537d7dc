//! `cogmap replay FILE.mcap [--config FILE] [--report FILE] [--svg FILE]
//! [--state-dir DIR]`: runs the learner again on a recording's frames
//! (docs/architecture.md §2, §5), through the replay driver
//! ([`cogmap_replay::ReplayDriver`]) instead of a robot or the simulator.
//!
//! The run is the daemon's own supervised learning loop, in paused time on a
//! current-thread runtime, started from an empty map, configured by the
//! recorded configuration (or `--config`). The driver hands out each
//! recorded frame at its recorded time and compares every command the
//! learner sends with the recorded one (it executes none); the run ends at
//! the recorded run time, the way `cogmap sim` ends at its duration. So a
//! replayed `cogmap sim` recording, under its own configuration, rebuilds
//! the same `map.json` byte for byte, and `commands.matching == sent`.
//!
//! There is no ground truth: the report holds what the learner knows
//! (partitions, obstacles modelled, the odometry distance, U_m, the
//! modelling episodes) and the picture is the learned map with the
//! odometry trajectory. The state directory is a fresh temporary one
//! unless `--state-dir` is given.

use std::path::{Path, PathBuf};
use std::time::Duration;

use cogmap_actors::explore::Strategy;
use cogmap_actors::map::{PartitionParams, Partitioning, TopologicalGraph};
use cogmap_config::Config;
use cogmap_replay::{CommandCheck, Recording, ReplayDriver};
use serde::Serialize;

use crate::commands::run::build_runtime;
use crate::commands::sim::{ExploreStrategy, ModellingCounts, TempStateDir};
use crate::daemon::{self, LoopOptions, Observers};
use crate::error::CommandError;
use crate::evaluation::picture::{render_svg, Picture};
use crate::fault::FaultPlan;
use crate::logging;

/// Arguments of `cogmap replay`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The recording (`cogmap run|sim --record FILE.mcap`); its later parts
    /// (FILE.1.mcap, …) are read after it.
    #[arg(value_name = "FILE.mcap")]
    pub recording: PathBuf,
    /// Learn with this configuration instead of the recorded one (the same
    /// robot; other map or exploration parameters give another map).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Where to write the JSON report.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Where to write the SVG of the learned map.
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
    /// The state directory (where `map.json` is written); without it a
    /// fresh temporary one, removed afterwards.
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
}

/// The replay's JSON report: what the learner knows, no ground truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    /// The files read.
    pub recording: Vec<PathBuf>,
    /// The recorded command (`sim` or `run`).
    pub recorded_command: String,
    /// The robot model's name.
    pub robot: String,
    /// The exploration strategy.
    pub explorer: String,
    /// Frames in the recording.
    pub frames_recorded: u64,
    /// Frames handed to the learner.
    pub frames_replayed: u64,
    /// The recorded run's length, s.
    pub recorded_time_s: f64,
    /// The replay's length (simulated), s.
    pub replay_time_s: f64,
    /// Wall-clock seconds the replay took.
    pub wall_time_s: f64,
    /// Whether the recording is whole: its end message is there and the
    /// recorder dropped nothing.
    pub recording_complete: bool,
    /// Messages the recorder dropped (its queue was full).
    pub recording_dropped: u64,
    /// Partitions of the learned map.
    pub partitions: u32,
    /// Free partitions of the learned map.
    pub free_partitions: u32,
    /// Arcs of the topological graph.
    pub graph_arcs: u32,
    /// Obstacles modelled by boundary following.
    pub obstacles_modelled: u32,
    /// The modelling episodes' outcomes.
    pub modelling: ModellingCounts,
    /// Metres travelled by odometry (the recorded frames' poses).
    pub distance_odometry_m: f64,
    /// U_m after the last target selection.
    pub utility_final: Option<f64>,
    /// U_m(t) after each target selection: `[t_s, U_m]`.
    pub utility_curve: Vec<[f64; 2]>,
    /// Restarts of all actors.
    pub actor_restarts: u32,
    /// Whether the run ended by supervisor escalation.
    pub escalated: bool,
    /// The learner's commands against the recorded ones.
    pub commands: CommandCheck,
}

/// The recorded configuration, or `--config`.
fn configure(args: &ReplayArgs, recording: &Recording) -> Result<Config, CommandError> {
    if let Some(path) = &args.config {
        return Ok(cogmap_sim::load_config(path)?);
    }
    let mut config: Config = toml::from_str(&recording.session.config_toml).map_err(|e| {
        CommandError::Input(format!(
            "{}: the recorded configuration does not parse: {e}",
            args.recording.display()
        ))
    })?;
    config.base_dir = recording.session.base_dir.as_ref().map(PathBuf::from);
    Ok(config)
}

/// The metres between successive odometry positions.
fn odometry_distance(recording: &Recording) -> f64 {
    recording
        .frames
        .windows(2)
        .map(|w| {
            let (a, b) = (&w[0].odometry, &w[1].odometry);
            (b.x - a.x).hypot(b.y - a.y)
        })
        .filter(|d| d.is_finite())
        .sum()
}

/// Runs `cogmap replay`.
pub fn execute(args: &ReplayArgs) -> Result<(), CommandError> {
    super::ideal::check_outputs(&args.report, &args.svg)?;
    let recording =
        Recording::open(&args.recording).map_err(|e| CommandError::Input(e.to_string()))?;
    let mut config = configure(args, &recording)?;
    logging::init(&config.log)?;
    let _temp_state = match &args.state_dir {
        Some(dir) => {
            config.state.dir = dir.clone();
            None
        }
        None => {
            let temp = TempStateDir::create()?;
            config.state.dir = temp.path().to_path_buf();
            Some(temp)
        }
    };
    let model = config.robot_model()?;
    let strategy: Strategy =
        <ExploreStrategy as clap::ValueEnum>::from_str(&recording.session.explorer, false)
            .map_err(|_| {
                CommandError::Input(format!(
                    "{}: the recorded explorer {:?} is not one this cogmap knows",
                    args.recording.display(),
                    recording.session.explorer
                ))
            })?
            .into();
    let duration = recording.run_time();
    let wall = std::time::Instant::now();
    let runtime = build_runtime(false)?;
    let (summary, check, served, interrupted) = runtime.block_on(async {
        logging::start_sim_clock();
        let termination = super::run::Termination::install()?;
        // Made where `cogmap sim` makes its simulator: the clocks agree.
        let driver = ReplayDriver::new(&recording, model.clone())
            .map_err(|e| CommandError::Input(format!("{}: {e}", args.recording.display())))?;
        let progress = driver.progress();
        let start = tokio::time::Instant::now();
        let interrupted = std::sync::Mutex::new(None);
        // The same timers as `cogmap sim`'s end of run (one-second ticks and
        // the end itself), so the run ends at the same point among the
        // actors' own wake-ups.
        let duration_end = async {
            let mut ticks = tokio::time::interval(Duration::from_secs(1));
            loop {
                let remaining = duration.saturating_sub(start.elapsed());
                if remaining.is_zero() {
                    break;
                }
                tokio::select! {
                    biased;
                    _ = tokio::time::sleep(remaining) => break,
                    _ = ticks.tick() => {}
                }
            }
        };
        let end = async {
            tokio::select! {
                () = duration_end => {}
                () = progress.wait_exhausted() => {
                    tracing::warn!("the recording ran out of frames before its end");
                }
                signal = termination.wait() => {
                    if let Ok(mut slot) = interrupted.lock() {
                        *slot = Some(signal);
                    }
                }
            }
        };
        let summary = daemon::supervise_observed(
            &config,
            &model,
            Box::new(driver),
            FaultPlan::new(std::iter::empty()),
            LoopOptions {
                learning: true,
                strategy,
                resume: false,
            },
            Observers::default(),
            end,
        )
        .await?;
        let interrupted = interrupted.lock().ok().and_then(|s| *s);
        Ok::<_, CommandError>((
            summary,
            progress.command_check(),
            progress.frames_served(),
            interrupted,
        ))
    })?;
    let map = match &summary.learning.map {
        Some(state) => state
            .restore()
            .map(|(map, _)| map)
            .map_err(|e| CommandError::Runtime(format!("the learned map: {e}")))?,
        None => Partitioning::new(PartitionParams::from_config(&config.map)),
    };
    let min_passage = 2.0 * model.body_radius + config.map.door_margin;
    let graph = TopologicalGraph::build(&map, min_passage);
    let dropped = recording.end.as_ref().map(|e| e.dropped).unwrap_or(0);
    let report = ReplayReport {
        recording: recording.files.clone(),
        recorded_command: recording.session.command.clone(),
        robot: model.name.clone(),
        explorer: recording.session.explorer.clone(),
        frames_recorded: recording.frames.len() as u64,
        frames_replayed: served,
        recorded_time_s: duration.as_secs_f64(),
        replay_time_s: summary.run_time.as_secs_f64(),
        wall_time_s: wall.elapsed().as_secs_f64(),
        recording_complete: recording.end.is_some() && dropped == 0,
        recording_dropped: dropped,
        partitions: map.len() as u32,
        free_partitions: map.free_partitions().count() as u32,
        graph_arcs: graph.arcs().len() as u32,
        obstacles_modelled: summary.learning.obstacles_modelled,
        modelling: ModellingCounts::from_tally(
            summary.learning.incoherencies,
            &summary.learning.modelling,
        ),
        distance_odometry_m: odometry_distance(&recording),
        utility_final: summary.learning.utility_curve.last().map(|p| p[1]),
        utility_curve: summary.learning.utility_curve.clone(),
        actor_restarts: summary.actor_restarts(),
        escalated: summary.escalated(),
        commands: check,
    };
    if let Some(path) = &args.report {
        let json = serde_json::to_string_pretty(&report)
            .map_err(|e| CommandError::Runtime(format!("encoding the report: {e}")))?;
        crate::output::write_file(path, &(json + "\n"))?;
    }
    if let Some(path) = &args.svg {
        write_svg(path, &map, &graph, &recording, &report)?;
    }
    let line = format!(
        "cogmap replay: {} ({} file(s)): {} of {} frames over {:.1} s in {:.2} wall s; map: {} partitions ({} free), {} obstacles modelled, {:.2} m by odometry; commands {} of {} as recorded{}",
        args.recording.display(),
        report.recording.len(),
        report.frames_replayed,
        report.frames_recorded,
        report.replay_time_s,
        report.wall_time_s,
        report.partitions,
        report.free_partitions,
        report.obstacles_modelled,
        report.distance_odometry_m,
        report.commands.matching,
        report.commands.sent,
        if report.recording_complete { "" } else { "; the recording is INCOMPLETE (cut off, or messages dropped)" }
    );
    crate::output::stdout(&(line + "\n"))?;
    if let Some((signal, number)) = interrupted {
        return Err(CommandError::Interrupted {
            signal,
            number,
            message: format!(
                "stopped after {:.1} of {:.1} s; {}",
                report.replay_time_s,
                report.recorded_time_s,
                summary.outcome_text()
            ),
        });
    }
    summary.into_result().map(|_| ())
}

fn write_svg(
    path: &Path,
    map: &Partitioning,
    graph: &TopologicalGraph,
    recording: &Recording,
    report: &ReplayReport,
) -> Result<(), CommandError> {
    let trajectory: Vec<(f64, f64)> = recording
        .frames
        .iter()
        .map(|f| (f.odometry.x, f.odometry.y))
        .collect();
    let title = format!(
        "replay of {}: {} / {:.0} s, {:.2} m by odometry",
        recording.session.command, report.robot, report.replay_time_s, report.distance_odometry_m
    );
    let svg = render_svg(
        map,
        &Picture {
            world: None,
            graph: Some(graph),
            trajectory: &trajectory,
            title: Some(&title),
            ..Picture::default()
        },
    );
    crate::output::write_file(path, &svg)
}
