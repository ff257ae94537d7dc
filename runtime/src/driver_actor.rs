//! The driver actor: the one task that owns the robot driver
//! (`Box<dyn RobotDriver>`), serving [`DriverRequest`]s in arrival order
//! ("actors with Tokio" style). Everyone else holds a cheap, cloneable
//! [`DriverHandle`].
//!
//! It is not a supervised child: it is the supervisor's own resource, the
//! thing that must still work to stop the robot when an actor has failed.
//! It counts every request and logs and journals every stop it executes, so
//! tests can check that the robot was stopped before a restart.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use cogmap_actors::msg::{DriverHandle, DriverRequest};
use cogmap_drivers::RobotDriver;
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use crate::journal::{Journal, RuntimeEvent};

/// Requests that may wait for the driver actor before senders block.
const QUEUE: usize = 32;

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
    /// Requests the driver failed.
    errors: AtomicU64,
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
    /// Requests the driver failed.
    pub errors: u64,
}

impl DriverCounters {
    /// The current values.
    pub fn snapshot(&self) -> DriverCounts {
        DriverCounts {
            reads: self.reads.load(Ordering::Relaxed),
            commands: self.commands.load(Ordering::Relaxed),
            stops: self.stops.load(Ordering::Relaxed),
            errors: self.errors.load(Ordering::Relaxed),
        }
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
    let counters = Arc::new(DriverCounters::default());
    let task = tokio::spawn(serve(driver, rx, journal, counters.clone()));
    (DriverHandle::new(tx), DriverActor { task, counters })
}

fn count_error<T, E>(counters: &DriverCounters, result: &Result<T, E>) {
    if result.is_err() {
        counters.errors.fetch_add(1, Ordering::Relaxed);
    }
}

async fn serve(
    mut driver: Box<dyn RobotDriver>,
    mut requests: mpsc::Receiver<DriverRequest>,
    journal: Journal,
    counters: Arc<DriverCounters>,
) -> Box<dyn RobotDriver> {
    while let Some(request) = requests.recv().await {
        // A dropped reply channel means the caller gave up (its task was
        // cancelled or panicked): the request still ran, nothing to do.
        match request {
            DriverRequest::ReadFrame(reply) => {
                let result = driver.read_frame().await;
                counters.reads.fetch_add(1, Ordering::Relaxed);
                count_error(&counters, &result);
                let _ = reply.send(result);
            }
            DriverRequest::Command(cmd, reply) => {
                let result = driver.command(cmd).await;
                counters.commands.fetch_add(1, Ordering::Relaxed);
                count_error(&counters, &result);
                let _ = reply.send(result);
            }
            DriverRequest::Stop(reason, reply) => {
                let result = driver.stop().await;
                counters.stops.fetch_add(1, Ordering::Relaxed);
                count_error(&counters, &result);
                match &result {
                    Ok(()) => tracing::info!(?reason, "robot stopped (zero velocity)"),
                    Err(e) => tracing::error!(?reason, error = %e, "stopping the robot failed"),
                }
                journal.record(RuntimeEvent::RobotStopped { reason });
                let _ = reply.send(result);
            }
        }
    }
    driver
}
