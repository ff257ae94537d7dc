//! The runtime's ordered journal of supervision events: actor starts,
//! failures, robot stops, escalation and shutdown, each stamped with the
//! time since the run began.
//!
//! It exists so that what the supervisor promises ("the robot was stopped
//! BEFORE the restart") can be checked after a run, in order, instead of
//! being inferred from logs. Only rare events go in (no per-period
//! commands), and it keeps the latest [`Journal::CAPACITY`] entries, so a
//! daemon running for months does not grow without bound.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use cogmap_actors::msg::StopReason;

/// One supervision event.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RuntimeEvent {
    /// A generation of an actor started running (after its backoff, for a restart).
    ActorStarted {
        /// The actor's name.
        actor: String,
        /// Its restart count.
        generation: u32,
    },
    /// A generation of an actor ended (failure, or a normal exit).
    ActorExited {
        /// The actor's name.
        actor: String,
        /// The generation that ended.
        generation: u32,
        /// How it ended, for people.
        exit: String,
    },
    /// The driver actor executed a stop (zero velocity).
    RobotStopped {
        /// Who asked and why.
        reason: StopReason,
    },
    /// The restart budget of an actor was spent.
    Escalated {
        /// The actor whose restarts were exhausted.
        actor: String,
    },
    /// Graceful shutdown began.
    ShutdownRequested,
}

/// A stamped event.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JournalEntry {
    /// Time since the run began (simulated time in a paused-time run).
    pub at: Duration,
    /// What happened.
    pub event: RuntimeEvent,
}

/// A cheap, cloneable, bounded, ordered journal shared by the supervisor and the driver actor.
#[derive(Debug, Clone)]
pub struct Journal {
    /// Time zero of the run: entries are stamped relative to it.
    start: tokio::time::Instant,
    /// Shared by every clone; a std mutex because it is never held across an await.
    entries: Arc<Mutex<VecDeque<JournalEntry>>>,
}

impl Journal {
    /// The journal keeps this many latest entries.
    pub const CAPACITY: usize = 4096;

    /// An empty journal whose clock starts now.
    pub fn new() -> Self {
        // A supervised run exists: panic backtraces wait for its robot stop.
        crate::logging::note_stop_path();
        Journal {
            start: tokio::time::Instant::now(),
            entries: Arc::new(Mutex::new(VecDeque::new())),
        }
    }

    /// Time since the journal was created.
    pub fn elapsed(&self) -> Duration {
        self.start.elapsed()
    }

    /// Appends an event stamped with the current time.
    pub fn record(&self, event: RuntimeEvent) {
        if matches!(event, RuntimeEvent::RobotStopped { .. }) {
            // A panic's backtrace waits for this before it is printed.
            crate::logging::note_robot_stopped();
        }
        let entry = JournalEntry {
            at: self.elapsed(),
            event,
        };
        // A poisoned lock only means another thread panicked mid-push; the
        // deque itself is still consistent, so keep journaling.
        let mut entries = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        if entries.len() == Self::CAPACITY {
            entries.pop_front();
        }
        entries.push_back(entry);
    }

    /// A copy of the entries, oldest first.
    pub fn entries(&self) -> Vec<JournalEntry> {
        let entries = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        entries.iter().cloned().collect()
    }
}

impl Default for Journal {
    fn default() -> Self {
        Journal::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test(start_paused = true)]
    async fn keeps_order_and_time_and_stays_bounded() {
        let journal = Journal::new();
        journal.record(RuntimeEvent::ShutdownRequested);
        tokio::time::sleep(Duration::from_millis(250)).await;
        journal.record(RuntimeEvent::RobotStopped {
            reason: StopReason::Shutdown,
        });
        let e = journal.entries();
        assert_eq!(e[0].at, Duration::ZERO);
        assert_eq!(e[1].at, Duration::from_millis(250));
        assert_eq!(e[0].event, RuntimeEvent::ShutdownRequested);
        for _ in 0..Journal::CAPACITY {
            journal.record(RuntimeEvent::ShutdownRequested);
        }
        let e = journal.entries();
        assert_eq!(e.len(), Journal::CAPACITY);
        assert!(e.iter().all(|x| x.event == RuntimeEvent::ShutdownRequested));
    }
}
