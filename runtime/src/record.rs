//! Recording a run to MCAP (`--record FILE.mcap`, docs/architecture.md §2):
//! the runtime's taps on its own channels, feeding the `cogmap-replay`
//! recorder thread. Nothing here changes what an actor does or when.
//!
//! - [`RecordingDriver`] wraps the robot driver inside the driver actor:
//!   every frame it hands out (raw, before sensor-poll's pose correction:
//!   what a replay driver must hand out again) and every velocity command
//!   and stop that reaches it.
//! - [`spawn_taps`]: a task that records every mode the supervisor
//!   publishes and every change of the learned partitioning (with its
//!   graph), from receivers of the existing mode channel and snapshot
//!   `watch`.
//! - [`record_cause`]: the daemon's cause tap (map-update → supervisor)
//!   records every mode cause and every modelling outcome.
//!
//! Every send is a non-blocking `try_send` into a bounded queue; a full
//! queue drops and counts. The recorder's JSON encoding and file I/O run
//! on its own thread.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use cogmap_actors::msg::{EpisodeOutcome, MapSnapshot, Mode, ModeCause, ModeReceiver};
use cogmap_config::Config;
use cogmap_replay::schema::{
    nanos, CauseMsg, CommandMsg, FrameMsg, ModeMsg, OutcomeMsg, SessionMsg, Topic,
};
use cogmap_replay::{RecordHandle, RecordOptions, RecordStats, Recorder};
use cogmap_robot::{
    BoxFuture, DriverError, LinkStats, RobotDriver, RobotModel, SensorFrame, VelocityCmd,
};
use serde::Serialize;
use tokio::sync::watch;
use tokio::time::Instant;

use crate::error::CommandError;

/// The recording flags of `cogmap run` and `cogmap sim`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RecordArgs {
    /// Record every sensor frame, velocity command, mode change, modelling
    /// outcome and map change to this MCAP file (JSON messages).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// The most megabytes (10^6 bytes) one recording file may hold; the
    /// recording then goes on in FILE.1.mcap, FILE.2.mcap, …
    #[arg(long, value_name = "MB", default_value_t = 512.0, requires = "record")]
    pub record_max_mb: f64,
    /// The most recording files; at this many the recording stops with a
    /// warning (the run goes on).
    #[arg(long, value_name = "N", default_value_t = 8, requires = "record")]
    pub record_max_files: u32,
}

impl RecordArgs {
    /// The bounds, checked (exit 2 on a bad value).
    pub fn options(&self) -> Result<RecordOptions, CommandError> {
        let mb = self.record_max_mb;
        let min_mb = cogmap_replay::record::MIN_BYTES as f64 / 1e6;
        if !mb.is_finite() || mb < min_mb || mb > 1e9 {
            return Err(CommandError::Input(format!(
                "--record-max-mb {mb}: must be a number of megabytes from {min_mb} up"
            )));
        }
        if self.record_max_files == 0 {
            return Err(CommandError::Input(
                "--record-max-files 0: a recording needs at least one file".into(),
            ));
        }
        Ok(RecordOptions {
            max_bytes: (mb * 1e6) as u64,
            max_files: self.record_max_files,
        })
    }

    /// Starts the recorder if `--record` was given (before the run, so that
    /// an unwritable path fails the start, exit 2).
    pub fn start(
        &self,
        command: &str,
        config: &Config,
        explorer: &str,
        resumed: bool,
    ) -> Result<Option<Recorder>, CommandError> {
        let Some(path) = &self.record else {
            return Ok(None);
        };
        let options = self.options()?;
        let session = session(command, config, explorer, resumed)?;
        Recorder::start(path, options, session)
            .map(Some)
            .map_err(|e| CommandError::Input(format!("--record: {e}")))
    }
}

/// The session message of a run: the effective configuration and what ran.
pub fn session(
    command: &str,
    config: &Config,
    explorer: &str,
    resumed: bool,
) -> Result<SessionMsg, CommandError> {
    let config_toml = toml::to_string(config)
        .map_err(|e| CommandError::Runtime(format!("encoding the configuration: {e}")))?;
    let started_unix_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(nanos)
        .unwrap_or(0);
    Ok(SessionMsg {
        version: env!("CARGO_PKG_VERSION").to_string(),
        command: command.to_string(),
        part: 0,
        config_toml,
        base_dir: config.base_dir.as_ref().map(|d| d.display().to_string()),
        explorer: explorer.to_string(),
        resumed,
        started_unix_ns,
    })
}

/// One line about a finished recording, for the command's output.
pub fn stats_line(path: &Path, stats: &RecordStats) -> String {
    let total: u64 = stats.messages.values().sum();
    let per: Vec<String> = stats
        .messages
        .iter()
        .map(|(topic, n)| format!("{topic} {n}"))
        .collect();
    let mut line = format!(
        "recorded {total} messages in {} file(s) from {} ({:.2} MB): {}; dropped {} (queue full), {} (bound reached)",
        stats.files.len(),
        path.display(),
        stats.bytes as f64 / 1e6,
        per.join(", "),
        stats.dropped,
        stats.dropped_at_limit
    );
    if let Some(e) = &stats.error {
        line.push_str(&format!("; ERROR: {e}"));
    }
    line
}

/// The robot driver with every frame handed out and every command and stop
/// received recorded. Times are since the wrapper was made (with the
/// driver, before the run).
pub struct RecordingDriver {
    inner: Box<dyn RobotDriver>,
    record: RecordHandle,
    start: Instant,
}

impl RecordingDriver {
    /// Wraps `inner`; `start` is the run's time origin.
    pub fn new(inner: Box<dyn RobotDriver>, record: RecordHandle, start: Instant) -> Self {
        RecordingDriver {
            inner,
            record,
            start,
        }
    }

    fn note_command(&self, cmd: VelocityCmd, stop: bool) {
        let t = self.start.elapsed();
        self.record
            .send(Topic::Command, nanos(t), CommandMsg::new(t, cmd, stop));
    }
}

impl RobotDriver for RecordingDriver {
    fn model(&self) -> &RobotModel {
        self.inner.model()
    }

    fn read_frame(&mut self) -> BoxFuture<'_, Result<SensorFrame, DriverError>> {
        let record = self.record.clone();
        let read = self.inner.read_frame();
        Box::pin(async move {
            let frame = read.await?;
            record.send(Topic::Frame, nanos(frame.t), FrameMsg::from(&frame));
            Ok(frame)
        })
    }

    fn command(&mut self, cmd: VelocityCmd) -> BoxFuture<'_, Result<(), DriverError>> {
        self.note_command(cmd, false);
        self.inner.command(cmd)
    }

    fn stop(&mut self) -> BoxFuture<'_, Result<(), DriverError>> {
        self.note_command(VelocityCmd::STOP, true);
        self.inner.stop()
    }

    fn request_timeout(&self) -> Option<std::time::Duration> {
        self.inner.request_timeout()
    }

    fn link_stats(&self) -> Option<LinkStats> {
        self.inner.link_stats()
    }

    fn declare_link_dead(&mut self) {
        self.inner.declare_link_dead()
    }
}

/// A mode's name on `/cogmap/mode`.
fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Exploring => "exploring",
        Mode::ModellingObstacle => "modelling-obstacle",
    }
}

/// Records a mode cause (and, for the end of an episode, its outcome).
pub fn record_cause(record: &RecordHandle, start: Instant, cause: &ModeCause) {
    let t_ns = nanos(start.elapsed());
    let (name, at, reason) = match cause {
        ModeCause::Incoherency { at } => ("incoherency", Some([at.0, at.1]), None),
        ModeCause::ObstacleModelled => ("obstacle-modelled", None, None),
        ModeCause::ModellingAborted { reason } => ("modelling-aborted", None, Some(reason.clone())),
    };
    record.send(
        Topic::Cause,
        t_ns,
        CauseMsg {
            t_ns,
            cause: name.to_string(),
            at,
            reason: reason.clone(),
        },
    );
    if let Some(outcome) = EpisodeOutcome::of_cause(cause) {
        record.send(
            Topic::Outcome,
            t_ns,
            OutcomeMsg {
                t_ns,
                outcome: outcome.name().to_string(),
                reason,
            },
        );
    }
}

/// `/cogmap/map`: the partitioning and its graph's arcs (partition ids).
#[derive(Serialize)]
struct MapMsg<'a> {
    t_ns: u64,
    revision: u64,
    partitions: Vec<&'a cogmap_actors::map::Partition>,
    arcs: Vec<[u64; 2]>,
}

fn encode_map(t_ns: u64, snapshot: &MapSnapshot) -> Result<Vec<u8>, serde_json::Error> {
    let graph = &snapshot.graph;
    let nodes = graph.nodes();
    let arcs = graph
        .arcs()
        .iter()
        .filter_map(|a| Some([nodes.get(a.a)?.0, nodes.get(a.b)?.0]))
        .collect();
    serde_json::to_vec(&MapMsg {
        t_ns,
        revision: snapshot.revision,
        partitions: snapshot.partitioning.partitions().collect(),
        arcs,
    })
}

/// Records every mode published and every change of the partitioning
/// until the channels close (or the task is aborted).
pub fn spawn_taps(
    record: RecordHandle,
    start: Instant,
    mut mode: ModeReceiver,
    mut snapshots: watch::Receiver<Option<MapSnapshot>>,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let send_mode = |m: Mode| {
            let t_ns = nanos(start.elapsed());
            record.send(
                Topic::Mode,
                t_ns,
                ModeMsg {
                    t_ns,
                    mode: mode_name(m).to_string(),
                },
            );
        };
        send_mode(mode.current());
        let mut last: Option<Arc<cogmap_actors::map::Partitioning>> = None;
        loop {
            tokio::select! {
                m = mode.changed() => match m {
                    Ok(m) => send_mode(m),
                    Err(_) => break,
                },
                changed = snapshots.changed() => {
                    if changed.is_err() {
                        break;
                    }
                    let snapshot = snapshots.borrow_and_update().clone();
                    let Some(snapshot) = snapshot else { continue };
                    if last.as_ref().is_some_and(|p| Arc::ptr_eq(p, &snapshot.partitioning)) {
                        continue;
                    }
                    last = Some(snapshot.partitioning.clone());
                    let t_ns = nanos(start.elapsed());
                    record.send_with(Topic::Map, t_ns, move || encode_map(t_ns, &snapshot));
                }
            }
        }
    })
}
