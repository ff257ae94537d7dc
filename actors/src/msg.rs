//! Every message exchanged between actors, as Rust types (DESIGN §2: no
//! stringly-typed messages).
//!
//! - [`SensorFrame`] / [`VelocityCmd`]: the robot interface's own types,
//!   re-exported; frames travel on a `broadcast` channel from sensor-poll.
//! - [`MotionGoal`]: what the motion actor should do; explore and
//!   boundary-follow send them on the motion actor's `mpsc`.
//! - [`Mode`] / [`ModeCause`]: the supervisor's mode machine, published on a `watch`.
//! - [`DriverRequest`] / [`DriverHandle`]: the protocol of the driver actor,
//!   the one task that owns the robot driver ("actors with Tokio" style: an
//!   mpsc of requests, each with a oneshot for its reply, and a second mpsc,
//!   the stop lane, on which stops overtake everything queued).

use std::time::Duration;

use tokio::sync::{mpsc, oneshot};

pub use cogmap_drivers::{DriverError, SensorFrame, VelocityCmd};

/// Which side of the robot a wall is kept on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WallSide {
    /// The wall on the robot's left.
    Left,
    /// The wall on the robot's right.
    Right,
}

/// A goal for the motion actor. A new goal replaces the current one.
#[derive(Debug, Clone, PartialEq)]
pub enum MotionGoal {
    /// Hold this body-frame velocity, with obstacle avoidance on top. A held
    /// velocity must be refreshed within the deadman deadline (like a
    /// teleoperation stick), otherwise the robot stops.
    Velocity(VelocityCmd),
    /// Drive through these points, in the odometry frame (metres), in order,
    /// avoiding what is in the way; then stand still.
    Waypoints(Vec<(f64, f64)>),
    /// Follow the boundary on this side at the configured distance.
    FollowWall {
        /// The side the wall is kept on.
        side: WallSide,
    },
    /// Drive straight and turn away from whatever the proximity sensors see (the default).
    Wander,
    /// Stand still until another goal arrives.
    Stop,
}

/// What the robot is doing at the top level (DESIGN §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Building the map by moving to the least explored partitions.
    Exploring,
    /// Modelling a newly met obstacle by following its boundary.
    ModellingObstacle,
}

/// Why the mode changed; logged with every transition.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModeCause {
    /// Readings showed an obstacle inside a free partition (map-update).
    Incoherency,
    /// Boundary-follow closed the obstacle's polygon.
    ObstacleModelled,
    /// Boundary-follow gave up on the obstacle.
    ModellingAborted {
        /// Boundary-follow's explanation, for the log.
        reason: String,
    },
}

/// One request to the driver actor; the reply comes back on the oneshot.
#[derive(Debug)]
pub enum DriverRequest {
    /// Read every sensor and the encoders.
    ReadFrame(oneshot::Sender<Result<SensorFrame, DriverError>>),
    /// Set a velocity.
    Command(VelocityCmd, oneshot::Sender<Result<(), DriverError>>),
    /// Zero velocity, now; `reason` goes to the driver actor's log and journal.
    Stop(StopReason, oneshot::Sender<Result<(), DriverError>>),
}

/// Why the robot is being stopped (for the logs and the stop journal).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StopReason {
    /// An actor failed; the supervisor stops the robot before restarting it.
    ActorFailed {
        /// The failed actor's name.
        actor: String,
    },
    /// The restart budget is spent; the daemon is exiting with code 70.
    Escalation,
    /// SIGINT/SIGTERM or the end of a batch run.
    Shutdown,
    /// The supervisor itself failed (a bug); the daemon stops the robot and exits 1.
    SupervisorFailed,
    /// The motion actor's deadman fired.
    Deadman,
    /// A motion goal asked for it.
    Goal,
}

/// Why a driver-handle call failed.
#[derive(Debug, thiserror::Error)]
pub enum HandleError {
    /// The driver itself reported an error.
    #[error(transparent)]
    Driver(#[from] DriverError),
    /// The driver actor is gone (its task ended), so nothing reaches the robot.
    #[error("the driver actor has stopped")]
    Closed,
}

/// A cheap, cloneable handle to the driver actor. Every actor that reads
/// sensors or commands the robot holds one; the driver itself is owned by
/// exactly one task, so calls are serialised in arrival order — except
/// stops, which travel on their own lane when the driver actor has one and
/// overtake every queued (and the in-flight) request.
#[derive(Debug, Clone)]
pub struct DriverHandle {
    /// Bounded: a driver that falls behind slows its callers rather than queueing without end.
    requests: mpsc::Sender<DriverRequest>,
    /// The priority lane for stops, if the driver actor has one.
    stops: Option<mpsc::Sender<DriverRequest>>,
    /// The longest a stop may take before the driver actor gives up on it
    /// (all its attempts together).
    stop_budget: Duration,
}

/// The stop budget of a handle without a stop lane (tests' fake drivers).
pub const DEFAULT_STOP_BUDGET: Duration = Duration::from_millis(500);

impl DriverHandle {
    /// A handle that sends everything, stops included, on this channel (the
    /// driver actor owns the receiver).
    pub fn new(requests: mpsc::Sender<DriverRequest>) -> Self {
        DriverHandle {
            requests,
            stops: None,
            stop_budget: DEFAULT_STOP_BUDGET,
        }
    }

    /// A handle with a priority lane for stops, which the driver actor
    /// serves before anything else and within `stop_budget`.
    pub fn with_stop_lane(
        requests: mpsc::Sender<DriverRequest>,
        stops: mpsc::Sender<DriverRequest>,
        stop_budget: Duration,
    ) -> Self {
        DriverHandle {
            requests,
            stops: Some(stops),
            stop_budget,
        }
    }

    /// The longest the driver actor spends on one stop request, all its
    /// attempts included: what a caller should wait for its confirmation.
    pub fn stop_budget(&self) -> Duration {
        self.stop_budget
    }

    async fn call<T>(
        &self,
        make: impl FnOnce(oneshot::Sender<Result<T, DriverError>>) -> DriverRequest,
    ) -> Result<T, HandleError> {
        self.call_on(&self.requests, make).await
    }

    async fn call_on<T>(
        &self,
        lane: &mpsc::Sender<DriverRequest>,
        make: impl FnOnce(oneshot::Sender<Result<T, DriverError>>) -> DriverRequest,
    ) -> Result<T, HandleError> {
        let (reply, answer) = oneshot::channel();
        lane.send(make(reply))
            .await
            .map_err(|_| HandleError::Closed)?;
        Ok(answer.await.map_err(|_| HandleError::Closed)??)
    }

    /// Reads every sensor and the encoders.
    pub async fn read_frame(&self) -> Result<SensorFrame, HandleError> {
        self.call(DriverRequest::ReadFrame).await
    }

    /// Sets a velocity.
    pub async fn command(&self, cmd: VelocityCmd) -> Result<(), HandleError> {
        self.call(|reply| DriverRequest::Command(cmd, reply)).await
    }

    /// Zero velocity, now: on the stop lane if there is one, so it
    /// overtakes queued requests.
    pub async fn stop(&self, reason: StopReason) -> Result<(), HandleError> {
        let lane = self.stops.as_ref().unwrap_or(&self.requests);
        self.call_on(lane, |reply| DriverRequest::Stop(reason, reply))
            .await
    }
}

// ---- The learning loop (paper Fig. 5): boundary-follow → map-update → explore ----

/// Why boundary-follow gave up modelling an obstacle.
#[derive(Debug, Clone, PartialEq)]
pub enum AbortReason {
    /// The obstacle was lost (no boundary cells in the grid for too long).
    LostContact,
    /// No believable line could be fitted within the allowed travel.
    NoLine,
    /// Modelling took longer than its budget (time or corners).
    Budget,
    /// The corners do not close into a rectilinear polygon.
    BadOutline(String),
    /// The mode changed away from modelling before the outline closed.
    Cancelled,
}

/// boundary-follow → map-update: an obstacle's whole perimeter was modelled
/// (the first/second-line closing test of paper §III-C succeeded).
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleModelled {
    /// The outline, in the odometry frame (the only frame the learner has).
    pub polygon: crate::map::RectilinearPolygon,
    /// The boundary lines found, already aligned with existing ones (d_ε).
    pub lines: Vec<crate::map::AxisLine>,
}

/// The end of one modelling episode.
#[derive(Debug, Clone, PartialEq)]
pub enum ModellingOutcome {
    /// The obstacle is modelled: map-update inserts it, the mode returns to exploring.
    Modelled(ObstacleModelled),
    /// Modelling failed; the mode returns to exploring.
    Aborted(AbortReason),
}

/// map-update → supervisor: readings show an obstacle inside a free
/// partition, beyond what the reactive module absorbs; switch to modelling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Incoherency {
    /// Where the unexpected obstacle was seen, odometry frame.
    pub at: crate::map::Point,
    /// The free partition it lies in (None while P = ∅).
    pub partition: Option<crate::map::PartitionId>,
}

/// map-update → everyone (on a `watch`): the latest map, cheap to clone.
#[derive(Debug, Clone)]
pub struct MapSnapshot {
    /// Increments on every change, so readers can tell a new map from an old one.
    pub revision: u64,
    /// The partitioning P with labels, visit counters and D.
    pub partitioning: std::sync::Arc<crate::map::Partitioning>,
    /// The topological graph derived from P and D.
    pub graph: std::sync::Arc<crate::map::TopologicalGraph>,
    /// The boundary lines so far, for aligning new ones.
    pub lines: std::sync::Arc<Vec<crate::map::AxisLine>>,
}

// ---- map-update / explore ----

/// explore → map-update: what exploration learned that the map must keep.
/// map-update owns P (with its visit counters and D), so explore reports
/// instead of changing a copy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MapFeedback {
    /// A target was selected: every visit counter decays, c(p) ← λ·c(p) (paper §III-D).
    TargetSelected {
        /// The decay factor λ the selection used.
        lambda: f64,
    },
    /// The robot could not cross from `from` into `to`: (from, to, false) goes into D.
    FailedCrossing {
        /// The partition the robot was in.
        from: crate::map::PartitionId,
        /// The partition it failed to enter.
        to: crate::map::PartitionId,
    },
}
