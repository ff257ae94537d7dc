//! `cogmap-replay`: recording a run to MCAP, and replaying it — the robot
//! interface's third implementation ([`ReplayDriver`]), beside the
//! simulator (`cogmap-sim`) and the Khepera (`cogmap-khepera`).
//!
//! - [`schema`]: the topics, their JSON messages and JSON Schemas.
//! - [`record`]: the [`Recorder`], a thread fed by a bounded queue that
//!   never blocks the sender, with per-file bounds and rotation.
//! - [`Recording::open`]: reads a recording back (every part of a rotated
//!   one), with a clear error naming the file when it is not a valid MCAP.
//! - [`ReplayDriver`]: hands out the recorded frames, each at its recorded
//!   time (in paused time the clock jumps there), and checks the commands
//!   sent to it against the recorded ones (it never executes them).
//!
//! A replay is exact when the learner receives the same frames at the same
//! times: its behaviour depends on nothing else (docs/architecture.md §3),
//! so a replayed `cogmap sim` recording rebuilds the same map, byte for
//! byte. The runtime taps its channels to record (it never changes what
//! the actors do); the actors never depend on this crate.

#![warn(missing_docs)]

pub mod record;
pub mod schema;

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use cogmap_robot::{BoxFuture, DriverError, RobotDriver, RobotModel, SensorFrame, VelocityCmd};

pub use record::{part_path, RecordHandle, RecordOptions, RecordStats, Recorder};
use schema::{CommandMsg, EndMsg, FrameMsg, SessionMsg, Topic};

/// A recording or replay failure.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A file could not be read or written.
    #[error("{}: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A file is not a valid cogmap recording.
    #[error("{}: not a valid cogmap MCAP recording: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// The recording's bounds are unusable.
    #[error("recording options: {0}")]
    Options(String),
}

/// A recording read back: every part of it, in order.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The files read (`FILE.mcap`, `FILE.1.mcap`, …).
    pub files: Vec<PathBuf>,
    /// The session of the first part.
    pub session: SessionMsg,
    /// Every frame, in recorded order.
    pub frames: Vec<SensorFrame>,
    /// Every command and stop, in recorded order.
    pub commands: Vec<CommandMsg>,
    /// The end of the run, if the recording has it (a crash or a full
    /// bound can cut it off).
    pub end: Option<EndMsg>,
    /// Messages per topic name, over all parts.
    pub messages: BTreeMap<String, u64>,
}

impl Recording {
    /// Reads the recording at `path` and the parts after it
    /// (`STEM.1.EXT`, `STEM.2.EXT`, … while they exist).
    pub fn open(path: &Path) -> Result<Recording, ReplayError> {
        let mut files = Vec::new();
        let mut session = None;
        let mut frames = Vec::new();
        let mut commands = Vec::new();
        let mut end = None;
        let mut messages = BTreeMap::new();
        let mut k = 0u32;
        loop {
            let file = part_path(path, k);
            if k > 0 && !file.exists() {
                break;
            }
            let bytes = std::fs::read(&file).map_err(|e| ReplayError::Io {
                path: file.clone(),
                message: format!("cannot read the recording: {e}"),
            })?;
            let invalid = |message: String| ReplayError::Invalid {
                path: file.clone(),
                message,
            };
            let stream = mcap::MessageStream::new_with_options(
                &bytes,
                mcap::read::Options::IgnoreEndMagic.into(),
            )
            .map_err(|e| invalid(e.to_string()))?;
            for message in stream {
                let message = message.map_err(|e| invalid(e.to_string()))?;
                let Some(topic) = Topic::of_name(&message.channel.topic) else {
                    continue;
                };
                *messages.entry(topic.name().to_string()).or_insert(0u64) += 1;
                let decode_error = |e: serde_json::Error| {
                    invalid(format!(
                        "a {} message (sequence {}): {e}",
                        topic.name(),
                        message.sequence
                    ))
                };
                match topic {
                    Topic::Session if session.is_none() => {
                        session = Some(
                            serde_json::from_slice::<SessionMsg>(&message.data)
                                .map_err(decode_error)?,
                        );
                    }
                    Topic::Frame => frames.push(SensorFrame::from(
                        serde_json::from_slice::<FrameMsg>(&message.data).map_err(decode_error)?,
                    )),
                    Topic::Command => commands.push(
                        serde_json::from_slice::<CommandMsg>(&message.data)
                            .map_err(decode_error)?,
                    ),
                    Topic::End => {
                        end = Some(
                            serde_json::from_slice::<EndMsg>(&message.data)
                                .map_err(decode_error)?,
                        )
                    }
                    _ => {}
                }
            }
            files.push(file);
            k += 1;
        }
        let session = session.ok_or_else(|| ReplayError::Invalid {
            path: path.to_path_buf(),
            message: format!(
                "no {} message (not a cogmap recording?)",
                Topic::Session.name()
            ),
        })?;
        Ok(Recording {
            files,
            session,
            frames,
            commands,
            end,
            messages,
        })
    }

    /// How long a replay runs: the recorded run time (the end message's),
    /// but at least until just past the last frame, so that every
    /// recorded frame is replayed (a run stopped by a signal read its last
    /// frame at the instant it stopped; a cut-off recording has no end).
    pub fn run_time(&self) -> Duration {
        let past_last = self
            .frames
            .last()
            .map(|f| f.t + Duration::from_nanos(1))
            .unwrap_or_default();
        match &self.end {
            Some(end) => Duration::from_nanos(end.run_time_ns).max(past_last),
            None => past_last,
        }
    }
}

/// How the commands sent during a replay compared with the recorded ones.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct CommandCheck {
    /// Commands (stops included) the replayed learner sent.
    pub sent: u64,
    /// Of those, equal to the recorded command at the same place in the
    /// sequence (the same speeds, stop or not), sent within
    /// [`COMMAND_TIME_TOLERANCE`] of its recorded time (a replayed `sim`
    /// recording's commands come at exactly the recorded times; a real-time
    /// recording's came with the scheduler's jitter).
    pub matching: u64,
    /// The time (s since the start) of the first command that differed,
    /// if one did.
    pub first_mismatch_s: Option<f64>,
}

/// How far from its recorded time a replayed command may come and still match.
pub const COMMAND_TIME_TOLERANCE: Duration = Duration::from_millis(50);

/// What a [`ReplayDriver`] shares with its owner while it runs.
#[derive(Debug, Default)]
pub struct ReplayProgress {
    frames_served: AtomicU64,
    exhausted: AtomicBool,
    notify: tokio::sync::Notify,
    check: std::sync::Mutex<CommandCheck>,
}

impl ReplayProgress {
    /// Frames handed out so far.
    pub fn frames_served(&self) -> u64 {
        self.frames_served.load(Ordering::Relaxed)
    }

    /// Whether a read found no frame left.
    pub fn exhausted(&self) -> bool {
        self.exhausted.load(Ordering::Relaxed)
    }

    /// Completes when a read has found no frame left.
    pub async fn wait_exhausted(&self) {
        loop {
            let notified = self.notify.notified();
            if self.exhausted() {
                return;
            }
            notified.await;
        }
    }

    /// The command comparison so far.
    pub fn command_check(&self) -> CommandCheck {
        *self.check.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The replay driver: the recorded frames at their recorded times; the
/// commands sent to it are compared with the recording, never executed.
#[derive(Debug)]
pub struct ReplayDriver {
    model: RobotModel,
    frames: VecDeque<SensorFrame>,
    commands: VecDeque<CommandMsg>,
    start: tokio::time::Instant,
    progress: Arc<ReplayProgress>,
}

impl ReplayDriver {
    /// A driver over `recording`'s frames for `model`; its clock starts now
    /// (create it where the recorded run created its driver). Refuses a
    /// recording whose frames do not fit the model (a frame with another
    /// number of readings or bumps).
    pub fn new(recording: &Recording, model: RobotModel) -> Result<ReplayDriver, DriverError> {
        let readings = model
            .sensors
            .iter()
            .filter(|s| !matches!(s.kind, cogmap_robot::SensorKind::Bump))
            .count();
        let bumps = model.sensors.len() - readings;
        if let Some((i, f)) = recording
            .frames
            .iter()
            .enumerate()
            .find(|(_, f)| f.readings.len() != readings || f.bumps.len() != bumps)
        {
            return Err(DriverError::Config(format!(
                "recorded frame {i} has {} readings and {} bumps; robot {:?} has {readings} and {bumps}",
                f.readings.len(),
                f.bumps.len(),
                model.name
            )));
        }
        Ok(ReplayDriver {
            model,
            frames: recording.frames.iter().cloned().collect(),
            commands: recording.commands.iter().copied().collect(),
            start: tokio::time::Instant::now(),
            progress: Arc::new(ReplayProgress::default()),
        })
    }

    /// The progress the owner can watch.
    pub fn progress(&self) -> Arc<ReplayProgress> {
        self.progress.clone()
    }

    fn check(&mut self, cmd: VelocityCmd, stop: bool) {
        let now = self.start.elapsed();
        let sent = CommandMsg::new(now, cmd, stop);
        let expected = self.commands.pop_front();
        let mut check = self
            .progress
            .check
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        check.sent += 1;
        match expected {
            Some(e)
                if e.v == sent.v
                    && e.omega == sent.omega
                    && e.stop == sent.stop
                    && e.t_ns.abs_diff(sent.t_ns) <= schema::nanos(COMMAND_TIME_TOLERANCE) =>
            {
                check.matching += 1
            }
            _ => {
                check.first_mismatch_s.get_or_insert(now.as_secs_f64());
            }
        }
    }
}

impl RobotDriver for ReplayDriver {
    fn model(&self) -> &RobotModel {
        &self.model
    }

    fn read_frame(&mut self) -> BoxFuture<'_, Result<SensorFrame, DriverError>> {
        let next = self.frames.pop_front();
        let start = self.start;
        let progress = self.progress.clone();
        Box::pin(async move {
            match next {
                Some(frame) => {
                    // A frame recorded later than now waits for its time;
                    // one due (the usual case) is handed out at once.
                    if start.elapsed() < frame.t {
                        tokio::time::sleep_until(start + frame.t).await;
                    }
                    progress.frames_served.fetch_add(1, Ordering::Relaxed);
                    Ok(frame)
                }
                None => {
                    progress.exhausted.store(true, Ordering::Relaxed);
                    progress.notify.notify_waiters();
                    Err(DriverError::Link("the recording has no frame left".into()))
                }
            }
        })
    }

    fn command(&mut self, cmd: VelocityCmd) -> BoxFuture<'_, Result<(), DriverError>> {
        self.check(cmd, false);
        Box::pin(async { Ok(()) })
    }

    fn stop(&mut self) -> BoxFuture<'_, Result<(), DriverError>> {
        self.check(VelocityCmd::STOP, true);
        Box::pin(async { Ok(()) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn session() -> SessionMsg {
        SessionMsg {
            version: "test".into(),
            command: "sim".into(),
            part: 0,
            config_toml: String::new(),
            base_dir: None,
            explorer: "active".into(),
            resumed: false,
            started_unix_ns: 0,
        }
    }

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("cogmap-replay-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir
    }

    fn frame(i: u64) -> SensorFrame {
        SensorFrame {
            t: Duration::from_millis(100 * i),
            odometry: cogmap_robot::Pose {
                x: i as f64 * 0.001,
                y: 0.5,
                theta: 0.1,
            },
            readings: vec![i as f64; 8],
            bumps: vec![],
        }
    }

    #[test]
    fn a_recording_reads_back_with_every_frame() {
        let dir = temp("roundtrip");
        let path = dir.join("run.mcap");
        let recorder = Recorder::start(&path, RecordOptions::default(), session()).expect("starts");
        let handle = recorder.handle().expect("handle");
        for i in 0..100 {
            let f = frame(i);
            handle.send(Topic::Frame, schema::nanos(f.t), FrameMsg::from(&f));
        }
        handle.end(10_000_000_000, 10_000_000_000, "shutdown");
        drop(handle);
        let stats = recorder.finish();
        assert_eq!(stats.messages.get("/robot/frame"), Some(&100));
        assert_eq!(stats.dropped, 0);
        let rec = Recording::open(&path).expect("reads");
        assert_eq!(rec.frames.len(), 100);
        assert_eq!(rec.frames[42], frame(42));
        assert_eq!(rec.run_time(), Duration::from_secs(10));
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_small_bound_rotates_and_then_stops() {
        let dir = temp("rotate");
        let path = dir.join("run.mcap");
        let options = RecordOptions {
            max_bytes: record::MIN_BYTES,
            max_files: 3,
        };
        let recorder = Recorder::start(&path, options, session()).expect("starts");
        let handle = recorder.handle().expect("handle");
        for i in 0..5000 {
            let f = frame(i);
            handle.send(Topic::Frame, schema::nanos(f.t), FrameMsg::from(&f));
        }
        drop(handle);
        let stats = recorder.finish();
        assert_eq!(stats.files.len(), 3, "{stats:?}");
        assert!(stats.dropped_at_limit > 0);
        for f in &stats.files {
            let len = std::fs::metadata(f).expect("file").len();
            assert!(len <= options.max_bytes, "{} is {len} bytes", f.display());
        }
        let rec = Recording::open(&path).expect("reads every part");
        assert_eq!(rec.files.len(), 3);
        assert!(rec.end.is_none(), "the end fell beyond the bound");
        assert_eq!(
            rec.run_time(),
            rec.frames[rec.frames.len() - 1].t + Duration::from_nanos(1)
        );
        let written = stats.messages.get("/robot/frame").copied().unwrap_or(0);
        assert_eq!(rec.frames.len() as u64, written);
        assert_eq!(
            rec.frames[..],
            (0..written).map(frame).collect::<Vec<_>>()[..]
        );
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_corrupt_file_is_an_error_naming_it() {
        let dir = temp("corrupt");
        let path = dir.join("bad.mcap");
        std::fs::write(&path, b"\x89MCAP0\r\nthis is not an mcap file at all").expect("write");
        let e = Recording::open(&path).expect_err("refused");
        assert!(e.to_string().contains("bad.mcap"), "{e}");
        std::fs::write(&path, b"").expect("write");
        let e = Recording::open(&path).expect_err("refused");
        assert!(e.to_string().contains("bad.mcap"), "{e}");
        let _ = std::fs::remove_dir_all(dir);
    }
}
