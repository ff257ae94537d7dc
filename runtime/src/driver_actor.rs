//! The driver actor: the one task that owns the robot driver
//! (`Box<dyn RobotDriver>`), serving [`DriverRequest`]s ("actors with
//! Tokio" style). Everyone else holds a cheap, cloneable [`DriverHandle`].
//!
//! It is not a supervised child: it is the supervisor's own resource, the
//! thing that must still work to stop the robot when an actor has failed.
//! It counts every request and logs and journals every stop it executes, so
//! tests can check that the robot was stopped before a restart.
//!
//! **The stop has priority.** Reads and velocity commands arrive on one
//! queue, served in order; stops arrive on a lane of their own, and:
//! - a stop is served before any queued request;
//! - a stop overtakes the request in flight: that exchange is dropped at
//!   once (the Khepera driver is cancel-safe and knows the abandoned
//!   exchange's reply is owed), so on a 9600-baud link the `D,0,0` goes on
//!   the wire without waiting for the `N`+`H` in progress;
//! - velocity commands queued (or in flight) when a stop is executed are
//!   superseded: they are answered `Ok` without being sent — the robot
//!   ends stopped, as if they had run just before the stop — so a command
//!   issued before a stop cannot set the robot moving after it. A read
//!   overtaken by a stop is served after it;
//! - a stop is retried until the robot confirms it, [`STOP_ATTEMPTS`]
//!   times at most, each attempt bounded by the driver's own exchange
//!   bound ([`RobotDriver::request_timeout`]: 2 × `driver.timeout_ms` for
//!   the Khepera, whose stop may wait behind the reply of the exchange it
//!   overtook); after that the link is declared dead
//!   ([`RobotDriver::declare_link_dead`]: the Khepera driver drops it and
//!   reconnects, stop first, at the next call) and the failure is reported. The
//!   handle's [`DriverHandle::stop_budget`] is that whole bound, so the
//!   supervisor's wait follows `driver.timeout_ms` too.
//!
//! It also measures, for every velocity command, the time since the last
//! sensor frame was handed out ([`DriverCounts::frame_to_command`]): the
//! sensor-frame → velocity-command latency of the running daemon as the
//! robot sees it.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use cogmap_actors::msg::{DriverHandle, DriverRequest};
use cogmap_robot::{DriverError, LinkStats, RobotDriver};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tokio::time::Instant;

use crate::journal::{Journal, RuntimeEvent};

/// Requests that may wait for the driver actor before senders block.
const QUEUE: usize = 32;
/// Stops that may wait on the priority lane.
const STOP_QUEUE: usize = 8;
/// Attempts at one stop before the link is declared dead for it.
pub const STOP_ATTEMPTS: u32 = 3;
/// Bound of one stop attempt for a driver without an exchange timeout
/// (the simulator answers at once; this only guards against a hung driver).
const DEFAULT_ATTEMPT: Duration = Duration::from_millis(500);
/// Width of one latency histogram bucket, microseconds.
const BUCKET_US: u64 = 10;
/// Buckets of the latency histogram (10 µs each, up to 1 s); longer
/// latencies go to the last one.
const BUCKETS: usize = 100_000;

/// A fixed-bucket latency histogram that tasks can add to concurrently.
#[derive(Debug)]
pub struct LatencyHistogram {
    /// Counts per [`BUCKET_US`]-wide bucket.
    buckets: Box<[AtomicU64]>,
    /// Samples added.
    samples: AtomicU64,
    /// The longest sample, microseconds.
    max_us: AtomicU64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        LatencyHistogram {
            buckets: (0..BUCKETS).map(|_| AtomicU64::new(0)).collect(),
            samples: AtomicU64::new(0),
            max_us: AtomicU64::new(0),
        }
    }
}

/// Percentiles of a [`LatencyHistogram`], microseconds (bucket upper bounds).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct LatencySummary {
    /// Samples.
    pub samples: u64,
    /// Median.
    pub p50_us: u64,
    /// 99th percentile.
    pub p99_us: u64,
    /// Longest sample.
    pub max_us: u64,
}

impl LatencyHistogram {
    /// Adds one sample.
    pub fn record(&self, latency: Duration) {
        let us = u64::try_from(latency.as_micros()).unwrap_or(u64::MAX);
        let bucket = usize::try_from(us / BUCKET_US)
            .unwrap_or(BUCKETS - 1)
            .min(BUCKETS - 1);
        self.buckets[bucket].fetch_add(1, Ordering::Relaxed);
        self.samples.fetch_add(1, Ordering::Relaxed);
        self.max_us.fetch_max(us, Ordering::Relaxed);
    }

    /// The percentiles so far.
    pub fn summary(&self) -> LatencySummary {
        let samples = self.samples.load(Ordering::Relaxed);
        let quantile = |q: f64| -> u64 {
            if samples == 0 {
                return 0;
            }
            let rank = ((samples as f64) * q).ceil().max(1.0) as u64;
            let mut seen = 0;
            for (i, bucket) in self.buckets.iter().enumerate() {
                seen += bucket.load(Ordering::Relaxed);
                if seen >= rank {
                    return (i as u64 + 1) * BUCKET_US;
                }
            }
            self.max_us.load(Ordering::Relaxed)
        };
        LatencySummary {
            samples,
            p50_us: quantile(0.5),
            p99_us: quantile(0.99),
            max_us: self.max_us.load(Ordering::Relaxed),
        }
    }
}

/// Live counters of what the driver actor has executed (atomics: the
/// driver actor writes them while reports and the session record read them
/// from other tasks).
#[derive(Debug, Default)]
pub struct DriverCounters {
    /// Sensor frames read.
    reads: AtomicU64,
    /// Velocity commands sent (stops apart).
    commands: AtomicU64,
    /// Stops executed: what "the robot was stopped before the restart" is checked against.
    stops: AtomicU64,
    /// Stop attempts that failed (each stop makes up to [`STOP_ATTEMPTS`]).
    stop_retries: AtomicU64,
    /// Velocity commands a stop superseded (answered without being sent).
    superseded: AtomicU64,
    /// Requests the driver failed.
    errors: AtomicU64,
    /// Sensor frame handed out → next velocity command executed.
    frame_to_command: LatencyHistogram,
    /// The driver's link counters, copied after every request.
    link: LinkCounters,
    /// Odometry distance travelled, from the frames' poses.
    odometry: std::sync::Mutex<OdometryTrack>,
}

/// The distance the odometry says the robot travelled (the heartbeat's figure).
#[derive(Debug, Default)]
struct OdometryTrack {
    /// The previous frame's position.
    last: Option<(f64, f64)>,
    /// Metres so far.
    distance: f64,
}

/// [`LinkStats`] as atomics.
#[derive(Debug, Default)]
struct LinkCounters {
    discarded: AtomicU64,
    late: AtomicU64,
    timeouts: AtomicU64,
    link_failures: AtomicU64,
    reconnects: AtomicU64,
}

/// The serial link's health as the driver counted it (all 0 for the simulator).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct LinkCounts {
    /// Lines discarded as answering nothing pending (stray, garbage, banner).
    pub discarded_lines: u64,
    /// Late replies of abandoned exchanges, skipped.
    pub late_replies: u64,
    /// Exchanges that timed out.
    pub timeouts: u64,
    /// Link failures (I/O error, hang-up, port gone, declared dead).
    pub link_failures: u64,
    /// Reconnections after a failure.
    pub reconnects: u64,
}

/// A snapshot of [`DriverCounters`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct DriverCounts {
    /// Sensor frames read.
    pub reads: u64,
    /// Velocity commands sent (stops not included).
    pub commands: u64,
    /// Stops executed.
    pub stops: u64,
    /// Failed stop attempts (retried, or the stop given up).
    pub stop_retries: u64,
    /// Velocity commands a stop superseded.
    pub superseded: u64,
    /// Requests the driver failed.
    pub errors: u64,
    /// Time from a sensor frame being handed out to the next velocity
    /// command reaching the driver.
    pub frame_to_command: LatencySummary,
    /// The serial link's health.
    pub link: LinkCounts,
}

impl DriverCounters {
    /// Adds the step from the previous frame's odometry position to `(x, y)`.
    fn note_position(&self, x: f64, y: f64) {
        // Plain figures: a poisoned lock still holds them.
        let mut track = self.odometry.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((px, py)) = track.last {
            let step = (x - px).hypot(y - py);
            if step.is_finite() {
                track.distance += step;
            }
        }
        track.last = Some((x, y));
    }

    /// The odometry distance travelled so far, metres.
    pub fn odometry_distance(&self) -> f64 {
        self.odometry
            .lock()
            .map(|t| t.distance)
            .unwrap_or_else(|e| e.into_inner().distance)
    }

    /// The current values.
    pub fn snapshot(&self) -> DriverCounts {
        DriverCounts {
            reads: self.reads.load(Ordering::Relaxed),
            commands: self.commands.load(Ordering::Relaxed),
            stops: self.stops.load(Ordering::Relaxed),
            stop_retries: self.stop_retries.load(Ordering::Relaxed),
            superseded: self.superseded.load(Ordering::Relaxed),
            errors: self.errors.load(Ordering::Relaxed),
            frame_to_command: self.frame_to_command.summary(),
            link: LinkCounts {
                discarded_lines: self.link.discarded.load(Ordering::Relaxed),
                late_replies: self.link.late.load(Ordering::Relaxed),
                timeouts: self.link.timeouts.load(Ordering::Relaxed),
                link_failures: self.link.link_failures.load(Ordering::Relaxed),
                reconnects: self.link.reconnects.load(Ordering::Relaxed),
            },
        }
    }

    fn copy_link(&self, stats: Option<LinkStats>) {
        let Some(s) = stats else { return };
        let l = &self.link;
        l.discarded.store(s.discarded, Ordering::Relaxed);
        l.late.store(s.late, Ordering::Relaxed);
        l.timeouts.store(s.timeouts, Ordering::Relaxed);
        l.link_failures.store(s.link_failures, Ordering::Relaxed);
        l.reconnects.store(s.reconnects, Ordering::Relaxed);
    }
}

/// The running driver actor.
pub struct DriverActor {
    /// Ends when every handle is dropped, giving the driver back.
    pub task: JoinHandle<Box<dyn RobotDriver>>,
    /// What it has executed so far.
    pub counters: Arc<DriverCounters>,
}

/// Spawns the driver actor on the current runtime.
pub fn spawn(driver: Box<dyn RobotDriver>, journal: Journal) -> (DriverHandle, DriverActor) {
    let (tx, rx) = mpsc::channel(QUEUE);
    let (stop_tx, stop_rx) = mpsc::channel(STOP_QUEUE);
    let attempt = driver.request_timeout().unwrap_or(DEFAULT_ATTEMPT);
    // Every attempt, plus a little for the scheduling between them.
    let budget = attempt * STOP_ATTEMPTS + Duration::from_millis(50);
    let counters = Arc::new(DriverCounters::default());
    let actor = Serve {
        driver,
        journal,
        counters: counters.clone(),
        attempt,
        deferred: VecDeque::new(),
        last_frame: None,
    };
    let task = tokio::spawn(actor.run(rx, stop_rx));
    (
        DriverHandle::with_stop_lane(tx, stop_tx, budget),
        DriverActor { task, counters },
    )
}

fn count_error<T, E>(counters: &DriverCounters, result: &Result<T, E>) {
    if result.is_err() {
        counters.errors.fetch_add(1, Ordering::Relaxed);
    }
}

/// What became of a request raced against the stop lane.
enum Raced<T> {
    /// It completed.
    Done(T),
    /// A stop came first; the request was dropped mid-way.
    Overtaken(DriverRequest),
}

/// The driver actor's state.
struct Serve {
    driver: Box<dyn RobotDriver>,
    journal: Journal,
    counters: Arc<DriverCounters>,
    /// Bound of one stop attempt.
    attempt: Duration,
    /// Reads overtaken by a stop, served next (before the queue).
    deferred: VecDeque<DriverRequest>,
    /// When the last sensor frame was handed out.
    last_frame: Option<Instant>,
}

impl Serve {
    async fn run(
        mut self,
        mut requests: mpsc::Receiver<DriverRequest>,
        mut stops: mpsc::Receiver<DriverRequest>,
    ) -> Box<dyn RobotDriver> {
        let mut stops_open = true;
        loop {
            let next = if let Ok(stop) = stops.try_recv() {
                stop
            } else if let Some(deferred) = self.deferred.pop_front() {
                deferred
            } else {
                tokio::select! {
                    biased;
                    stop = stops.recv(), if stops_open => match stop {
                        Some(stop) => stop,
                        None => {
                            stops_open = false;
                            continue;
                        }
                    },
                    request = requests.recv() => match request {
                        Some(request) => request,
                        // Every handle is gone (both lanes close together).
                        None => break,
                    },
                }
            };
            self.serve(next, &mut requests, &mut stops, &mut stops_open)
                .await;
            self.counters.copy_link(self.driver.link_stats());
        }
        self.driver
    }

    async fn serve(
        &mut self,
        request: DriverRequest,
        requests: &mut mpsc::Receiver<DriverRequest>,
        stops: &mut mpsc::Receiver<DriverRequest>,
        stops_open: &mut bool,
    ) {
        // A dropped reply channel means the caller gave up (its task was
        // cancelled or panicked): the request still ran, nothing to do.
        match request {
            DriverRequest::ReadFrame(reply) => {
                let raced = {
                    let read = self.driver.read_frame();
                    race(read, stops, stops_open).await
                };
                match raced {
                    Raced::Done(result) => {
                        self.counters.reads.fetch_add(1, Ordering::Relaxed);
                        count_error(&self.counters, &result);
                        if let Ok(frame) = &result {
                            self.last_frame = Some(Instant::now());
                            self.counters
                                .note_position(frame.odometry.x, frame.odometry.y);
                        }
                        let _ = reply.send(result);
                    }
                    Raced::Overtaken(stop) => {
                        // Read again once the robot is stopped.
                        self.deferred.push_front(DriverRequest::ReadFrame(reply));
                        Box::pin(self.serve(stop, requests, stops, stops_open)).await;
                    }
                }
            }
            DriverRequest::Command(cmd, reply) => {
                if let Some(frame) = self.last_frame.take() {
                    self.counters.frame_to_command.record(frame.elapsed());
                }
                let raced = {
                    let command = self.driver.command(cmd);
                    race(command, stops, stops_open).await
                };
                match raced {
                    Raced::Done(result) => {
                        self.counters.commands.fetch_add(1, Ordering::Relaxed);
                        count_error(&self.counters, &result);
                        let _ = reply.send(result);
                    }
                    Raced::Overtaken(stop) => {
                        self.counters.superseded.fetch_add(1, Ordering::Relaxed);
                        let _ = reply.send(Ok(()));
                        Box::pin(self.serve(stop, requests, stops, stops_open)).await;
                    }
                }
            }
            DriverRequest::Stop(reason, reply) => {
                let result = self.stop().await;
                self.counters.stops.fetch_add(1, Ordering::Relaxed);
                count_error(&self.counters, &result);
                match &result {
                    Ok(()) => tracing::info!(%reason, "robot stopped (zero velocity)"),
                    Err(e) => tracing::error!(%reason, error = %e, "stopping the robot failed"),
                }
                self.journal.record(RuntimeEvent::RobotStopped { reason });
                let _ = reply.send(result);
                self.supersede_queued(requests);
            }
        }
    }

    /// Zero velocity, retried until confirmed or [`STOP_ATTEMPTS`] failed.
    async fn stop(&mut self) -> Result<(), DriverError> {
        let mut last = None;
        for attempt in 1..=STOP_ATTEMPTS {
            let outcome = tokio::time::timeout(self.attempt, self.driver.stop()).await;
            let error = match outcome {
                Ok(Ok(())) => return Ok(()),
                Ok(Err(e)) => e,
                Err(_) => DriverError::Timeout(self.attempt),
            };
            self.counters.stop_retries.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(attempt, error = %error, "stop attempt failed");
            last = Some(error);
        }
        let error = last.unwrap_or(DriverError::Timeout(self.attempt));
        self.driver.declare_link_dead();
        Err(DriverError::Link(format!(
            "the robot did not confirm the stop in {STOP_ATTEMPTS} attempts; \
             link declared dead: {error}"
        )))
    }

    /// After a stop: velocity commands already queued were issued before
    /// it, so they are superseded rather than sent after it; reads wait
    /// their turn.
    fn supersede_queued(&mut self, requests: &mut mpsc::Receiver<DriverRequest>) {
        while let Ok(request) = requests.try_recv() {
            match request {
                DriverRequest::Command(_, reply) => {
                    self.counters.superseded.fetch_add(1, Ordering::Relaxed);
                    let _ = reply.send(Ok(()));
                }
                other => self.deferred.push_back(other),
            }
        }
    }
}

/// Runs `work` unless a stop arrives first; the stop lane is watched only
/// while it is open.
async fn race<T>(
    work: impl std::future::Future<Output = T>,
    stops: &mut mpsc::Receiver<DriverRequest>,
    stops_open: &mut bool,
) -> Raced<T> {
    tokio::pin!(work);
    if *stops_open {
        tokio::select! {
            biased;
            stop = stops.recv() => match stop {
                Some(stop) => return Raced::Overtaken(stop),
                // The lane closed: nothing can overtake any more.
                None => *stops_open = false,
            },
            done = &mut work => return Raced::Done(done),
        }
    }
    Raced::Done(work.await)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cogmap_actors::msg::StopReason;
    use cogmap_config::schema::{DriverKind, DriverSection, SimSection};
    use cogmap_config::RobotFile;
    use cogmap_khepera::{KheperaDriver, KheperaEmulator};
    use cogmap_robot::VelocityCmd;
    use cogmap_sim::Simulator;
    use cogmap_sim::World;

    #[test]
    fn histogram_percentiles_are_bucket_upper_bounds() {
        let h = LatencyHistogram::default();
        assert_eq!(h.summary(), LatencySummary::default());
        for us in 1..=100 {
            h.record(Duration::from_micros(us * 10 - 5));
        }
        h.record(Duration::from_secs(5));
        let s = h.summary();
        assert_eq!(s.samples, 101);
        assert_eq!(s.p50_us, 510);
        assert_eq!(s.p99_us, 1_000);
        assert_eq!(s.max_us, 5_000_000);
    }

    /// A Khepera on a 9600-baud pty that answers every request 0.3 s late,
    /// with four frames and a velocity command queued and one frame in
    /// flight: the stop overtakes them all.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_stop_overtakes_queued_and_in_flight_requests_on_a_slow_link() {
        let robot = RobotFile::resolve("khepera").expect("preset");
        let model = robot.model.clone();
        let sim = Simulator::new(
            robot,
            World::resolve("lab").expect("lab"),
            &SimSection::default(),
        )
        .expect("sim");
        let (emulator, slave) = KheperaEmulator::spawn_on_pty(sim, 9600).expect("emulator");
        let section = DriverSection {
            kind: DriverKind::KheperaSerial,
            port: slave.to_string_lossy().into_owned(),
            baud: 9600,
            timeout_ms: 500,
        };
        let driver = KheperaDriver::open(&section, model).await.expect("opens");
        emulator.set_reply_delay(Duration::from_millis(300));
        let (handle, actor) = spawn(Box::new(driver), Journal::new());
        assert_eq!(handle.stop_budget(), Duration::from_millis(3_050));
        let mut queued = Vec::new();
        for _ in 0..4 {
            let h = handle.clone();
            queued.push(tokio::spawn(async move {
                h.read_frame().await.map(|_| ()).map_err(|e| e.to_string())
            }));
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let h = handle.clone();
        let command = tokio::spawn(async move {
            h.command(VelocityCmd {
                v: 0.05,
                omega: 0.0,
            })
            .await
        });
        tokio::time::sleep(Duration::from_millis(100)).await;
        let begin = Instant::now();
        handle
            .stop(StopReason::Shutdown)
            .await
            .expect("stop confirmed");
        let waited = begin.elapsed();
        // The in-flight `N`'s reply (≈0.35 s) then the `d` (≈0.32 s) — not
        // the ≈3 s of the four queued frames.
        assert!(waited < Duration::from_millis(900), "stop took {waited:?}");
        command
            .await
            .expect("task")
            .expect("superseded, answered Ok");
        for read in queued {
            read.await
                .expect("task")
                .expect("reads are served after the stop");
        }
        let counts = actor.counters.snapshot();
        assert_eq!((counts.stops, counts.superseded), (1, 1));
        // The superseded command never reached the robot: only stops did.
        let speeds: Vec<String> = emulator
            .received()
            .into_iter()
            .filter(|line| line.starts_with('D'))
            .collect();
        assert_eq!(speeds, ["D,0,0", "D,0,0"], "the open's stop and this one");
    }
}
