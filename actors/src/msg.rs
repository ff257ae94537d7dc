//! Every message exchanged between actors, as Rust types (docs/architecture.md §2: no
//! stringly-typed messages).
//!
//! - [`SensorFrame`] / [`VelocityCmd`]: the robot interface's own types,
//!   re-exported; frames travel on a `broadcast` channel from sensor-poll.
//! - [`MotionGoal`]: what the motion actor should do; explore and
//!   boundary-follow send them on the motion actor's `mpsc`.
//! - [`Mode`] / [`ModeCause`]: the supervisor's mode machine, published on a
//!   [`mode_channel`] (latest value plus change events in a fixed order).
//! - [`DriverRequest`] / [`DriverHandle`]: the protocol of the driver actor,
//!   the one task that owns the robot driver ("actors with Tokio" style: an
//!   mpsc of requests, each with a oneshot for its reply, and a second mpsc,
//!   the stop lane, on which stops overtake everything queued).

use std::time::Duration;

use tokio::sync::{broadcast, mpsc, oneshot, watch};

pub use cogmap_robot::{DriverError, SensorFrame, VelocityCmd};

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

/// What the robot is doing at the top level (docs/architecture.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Building the map by moving to the least explored partitions.
    Exploring,
    /// Modelling a newly met obstacle by following its boundary.
    ModellingObstacle,
}

/// How many mode changes a receiver may fall behind before it skips to the
/// latest (it reads the latest value anyway; the events only wake it).
const MODE_EVENTS: usize = 16;

/// The publishing end of the mode (the supervisor's).
///
/// Why not a plain `tokio::sync::watch`: a watch wakes its waiters in an
/// order drawn from the runtime's random generator, so after every mode
/// change the actors would run — and then queue on the frame broadcast —
/// in a different order from one run to the next, and a simulated run with
/// a given seed would not give one map. Here the latest value sits in a
/// watch (read without waiting) and the changes go out on a broadcast,
/// whose waiters wake in the order they queued.
#[derive(Debug, Clone)]
pub struct ModeSender {
    latest: std::sync::Arc<watch::Sender<Mode>>,
    events: broadcast::Sender<Mode>,
}

/// A receiving end of the mode: cheap to clone, one per actor.
#[derive(Debug)]
pub struct ModeReceiver {
    latest: watch::Receiver<Mode>,
    events: broadcast::Receiver<Mode>,
}

/// Every sender of a mode channel is gone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the mode channel is closed")]
pub struct ModeClosed;

/// A mode channel starting at `initial`.
pub fn mode_channel(initial: Mode) -> (ModeSender, ModeReceiver) {
    let (latest, latest_rx) = watch::channel(initial);
    let (events, events_rx) = broadcast::channel(MODE_EVENTS);
    (
        ModeSender {
            latest: std::sync::Arc::new(latest),
            events,
        },
        ModeReceiver {
            latest: latest_rx,
            events: events_rx,
        },
    )
}

impl ModeSender {
    /// Publishes `mode` (also when it equals the current one: a receiver
    /// waiting in [`ModeReceiver::changed`] wakes either way).
    pub fn send(&self, mode: Mode) {
        self.latest.send_replace(mode);
        // No receiver is not an error: the mode is still recorded.
        let _ = self.events.send(mode);
    }

    /// A new receiver; it sees changes from now on.
    pub fn subscribe(&self) -> ModeReceiver {
        ModeReceiver {
            latest: self.latest.subscribe(),
            events: self.events.subscribe(),
        }
    }

    /// The current mode.
    pub fn current(&self) -> Mode {
        *self.latest.borrow()
    }
}

impl Clone for ModeReceiver {
    fn clone(&self) -> Self {
        ModeReceiver {
            latest: self.latest.clone(),
            events: self.events.resubscribe(),
        }
    }
}

impl ModeReceiver {
    /// The latest mode published.
    pub fn current(&self) -> Mode {
        *self.latest.borrow()
    }

    /// Waits for the next change; returns the mode then current.
    pub async fn changed(&mut self) -> Result<Mode, ModeClosed> {
        match self.events.recv().await {
            Ok(_) | Err(broadcast::error::RecvError::Lagged(_)) => Ok(self.current()),
            Err(broadcast::error::RecvError::Closed) => Err(ModeClosed),
        }
    }

    /// Waits until the mode satisfies `accept` (at once if it does now).
    pub async fn wait_for(&mut self, accept: impl Fn(Mode) -> bool) -> Result<Mode, ModeClosed> {
        loop {
            let mode = self.current();
            if accept(mode) {
                return Ok(mode);
            }
            self.changed().await?;
        }
    }
}

/// Why the mode changed; logged with every transition.
#[derive(Debug, Clone, PartialEq)]
pub enum ModeCause {
    /// Readings showed an obstacle inside a free partition (map-update).
    Incoherency {
        /// Where the unexpected obstacle was seen, odometry frame (the
        /// snapshot's [`MapSnapshot::incoherency`] holds the same point).
        at: crate::map::Point,
    },
    /// Boundary-follow closed the obstacle's polygon.
    ObstacleModelled,
    /// Boundary-follow gave up on the obstacle.
    ModellingAborted {
        /// Boundary-follow's explanation, for the log.
        reason: String,
    },
}

/// How one modelling episode ended, by a stable name: what reports count
/// (`cogmap sim`'s `modelling`, `cogmap bench`'s histogram).
///
/// The abort reasons travel as free text inside
/// [`ModeCause::ModellingAborted`] (boundary-follow's [`AbortReason`] in
/// its `Debug` form, or map-update's own wording); this is the one place
/// that maps that text to a cause, so the modeller can reword its
/// explanations without breaking the reports' keys — a reason no rule knows
/// is counted as [`EpisodeOutcome::Other`], never dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum EpisodeOutcome {
    /// The obstacle was modelled and inserted into the map.
    Modelled,
    /// The obstacle was lost ([`AbortReason::LostContact`]).
    LostContact,
    /// No believable line was fitted ([`AbortReason::NoLine`]).
    NoLine,
    /// boundary-follow's own time or corner budget ran out ([`AbortReason::Budget`]).
    Budget,
    /// Two consecutive parallel edges with no corner between.
    ParallelEdges,
    /// A corner far from where the edge ended: another boundary was chained.
    CornerFar,
    /// The robot's path strayed from, or crossed, the traced outline.
    PathOffOutline,
    /// Any other outline that does not close into a rectilinear polygon.
    BadOutline,
    /// The mode changed away from modelling first ([`AbortReason::Cancelled`]).
    Cancelled,
    /// The outline closed but the map refused to insert it.
    OutlineRejected,
    /// No outcome within map-update's modelling budget.
    EpisodeTimeout,
    /// A reason no rule above recognises.
    Other,
}

impl EpisodeOutcome {
    /// Every outcome, in report order.
    pub const ALL: [EpisodeOutcome; 12] = [
        EpisodeOutcome::Modelled,
        EpisodeOutcome::LostContact,
        EpisodeOutcome::NoLine,
        EpisodeOutcome::Budget,
        EpisodeOutcome::ParallelEdges,
        EpisodeOutcome::CornerFar,
        EpisodeOutcome::PathOffOutline,
        EpisodeOutcome::BadOutline,
        EpisodeOutcome::Cancelled,
        EpisodeOutcome::OutlineRejected,
        EpisodeOutcome::EpisodeTimeout,
        EpisodeOutcome::Other,
    ];

    /// The stable name (a report key).
    pub fn name(self) -> &'static str {
        match self {
            EpisodeOutcome::Modelled => "modelled",
            EpisodeOutcome::LostContact => "lost-contact",
            EpisodeOutcome::NoLine => "no-line",
            EpisodeOutcome::Budget => "budget",
            EpisodeOutcome::ParallelEdges => "parallel-edges",
            EpisodeOutcome::CornerFar => "corner-far",
            EpisodeOutcome::PathOffOutline => "path-off-outline",
            EpisodeOutcome::BadOutline => "bad-outline",
            EpisodeOutcome::Cancelled => "cancelled",
            EpisodeOutcome::OutlineRejected => "outline-rejected",
            EpisodeOutcome::EpisodeTimeout => "episode-timeout",
            EpisodeOutcome::Other => "other",
        }
    }

    /// The outcome a mode cause reports; `None` for an incoherency (which
    /// starts an episode rather than ending one).
    pub fn of_cause(cause: &ModeCause) -> Option<EpisodeOutcome> {
        match cause {
            ModeCause::Incoherency { .. } => None,
            ModeCause::ObstacleModelled => Some(EpisodeOutcome::Modelled),
            ModeCause::ModellingAborted { reason } => Some(EpisodeOutcome::of_reason_text(reason)),
        }
    }

    /// The cause of boundary-follow's abort.
    pub fn of_reason(reason: &AbortReason) -> EpisodeOutcome {
        match reason {
            AbortReason::LostContact => EpisodeOutcome::LostContact,
            AbortReason::NoLine => EpisodeOutcome::NoLine,
            AbortReason::Budget => EpisodeOutcome::Budget,
            AbortReason::Cancelled => EpisodeOutcome::Cancelled,
            AbortReason::BadOutline(why) => EpisodeOutcome::of_outline_text(why),
        }
    }

    /// The cause of an abort given as text: an [`AbortReason`] in its
    /// `Debug` form or map-update's wording.
    pub fn of_reason_text(text: &str) -> EpisodeOutcome {
        let t = text.trim();
        let lower = t.to_ascii_lowercase();
        match t {
            "LostContact" => return EpisodeOutcome::LostContact,
            "NoLine" => return EpisodeOutcome::NoLine,
            "Budget" => return EpisodeOutcome::Budget,
            "Cancelled" => return EpisodeOutcome::Cancelled,
            _ => {}
        }
        if let Some(inner) = t.strip_prefix("BadOutline(") {
            return EpisodeOutcome::of_outline_text(inner);
        }
        if lower.starts_with("outline rejected") {
            EpisodeOutcome::OutlineRejected
        } else if lower.contains("modelling budget") {
            EpisodeOutcome::EpisodeTimeout
        } else {
            EpisodeOutcome::Other
        }
    }

    /// The kind of a bad outline from its explanation.
    fn of_outline_text(why: &str) -> EpisodeOutcome {
        let why = why.to_ascii_lowercase();
        if why.contains("parallel edges") {
            EpisodeOutcome::ParallelEdges
        } else if why.contains("corner") && why.contains("from where the edge ended") {
            EpisodeOutcome::CornerFar
        } else if why.contains("from the outline") || why.contains("crosses the outline") {
            EpisodeOutcome::PathOffOutline
        } else {
            EpisodeOutcome::BadOutline
        }
    }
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

/// For logs: the variant's name, `ActorFailed(motion)` for a failed actor.
impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::ActorFailed { actor } => write!(f, "ActorFailed({actor})"),
            other => write!(f, "{other:?}"),
        }
    }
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
    /// The side of the outline the robot's path ran on while tracing it:
    /// inside (`Enclosure`, the walls traced from within) or outside
    /// (`Obstacle`); `None` if no point of it was clear of the outline.
    /// The whole trace says which side is free; the pose at the end alone
    /// can lie a hair across the line it closed on.
    pub side: Option<crate::map::BoundaryKind>,
}

/// The end of one modelling episode.
#[derive(Debug, Clone, PartialEq)]
pub enum ModellingOutcome {
    /// The obstacle is modelled: map-update inserts it, the mode returns to exploring.
    Modelled(ObstacleModelled),
    /// Modelling failed; the mode returns to exploring.
    Aborted(AbortReason),
}

/// A one-line summary for logs: `modelled: 4 corners in x 295..498 mm,
/// y 119..350 mm, 4 lines` or `aborted: lost contact` — never the polygon.
impl std::fmt::Display for ModellingOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ModellingOutcome::Modelled(m) => {
                let b = m.polygon.bounds();
                let mm = |v: f64| (v * 1000.0).round();
                write!(
                    f,
                    "modelled: {} corners in x {}..{} mm, y {}..{} mm, {} lines",
                    m.polygon.vertices().len(),
                    mm(b.x0),
                    mm(b.x1),
                    mm(b.y0),
                    mm(b.y1),
                    m.lines.len()
                )
            }
            ModellingOutcome::Aborted(AbortReason::BadOutline(why)) => {
                write!(f, "aborted: bad outline ({why})")
            }
            ModellingOutcome::Aborted(reason) => write!(f, "aborted: {reason:?}"),
        }
    }
}

/// A one-line cause for logs: `incoherency`, `obstacle modelled`, `modelling aborted: …`.
impl std::fmt::Display for ModeCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ModeCause::Incoherency { .. } => f.write_str("incoherency"),
            ModeCause::ObstacleModelled => f.write_str("obstacle modelled"),
            ModeCause::ModellingAborted { reason } => write!(f, "modelling aborted: {reason}"),
        }
    }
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
    /// Where the latest incoherency was seen (odometry frame): the obstacle
    /// the next modelling episode must model (boundary-follow reads it when
    /// the mode switches; the supervisor gets the same point in
    /// [`ModeCause::Incoherency`]).
    pub incoherency: Option<crate::map::Point>,
    /// The latest sensor frame map-update has applied (visits counted,
    /// incoherency checked); None before the first. Map-update marks every
    /// frame here, so explore acts on a frame only once the map of that
    /// frame is known, whichever task the runtime polls first.
    pub applied: Option<FrameApplied>,
}

/// map-update's mark of one applied sensor frame (in [`MapSnapshot::applied`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameApplied {
    /// The frame's time.
    pub t: std::time::Duration,
    /// The frame showed an incoherency: the supervisor is being told to
    /// switch to modelling.
    pub incoherency: bool,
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
    /// The robot covered its target (the coverage route done inside it):
    /// one visit more (paper Fig. 5, step 4, "explores it exhaustively") —
    /// also when the trip began inside the target, which no entry counts.
    TargetCovered {
        /// The target partition.
        target: crate::map::PartitionId,
    },
    /// The robot could not cross from `from` into `to`: (from, to, false) goes
    /// into D, unless the robot saw what held it (then an incoherency there).
    FailedCrossing {
        /// The partition the robot was in.
        from: crate::map::PartitionId,
        /// The partition it failed to enter.
        to: crate::map::PartitionId,
    },
}

// ---- boundary-follow → sensor-poll ----

/// The learner's correction of encoder odometry: the pose every actor sees
/// is `R(dtheta)·odometry + (tx, ty)`. Encoder odometry drifts in heading
/// (unequal wheels, an uncertain wheel base); while following a wall whose
/// line is known to be axis-parallel the robot measures that drift, and
/// boundary-follow rotates the frame about the robot so that its further
/// motion agrees with the map again. Sensor-poll applies it to every frame
/// before publishing, so motion, explore, interpret and map-update work in
/// one frame — the map's.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseCorrection {
    /// Rotation of odometry into the map frame, radians.
    pub dtheta: f64,
    /// Translation after the rotation, metres.
    pub tx: f64,
    /// Translation after the rotation, metres.
    pub ty: f64,
}

impl PoseCorrection {
    /// `pose` (raw odometry) in the map frame.
    pub fn apply(&self, pose: cogmap_config::Pose) -> cogmap_config::Pose {
        let (s, c) = self.dtheta.sin_cos();
        cogmap_config::Pose {
            x: c * pose.x - s * pose.y + self.tx,
            y: s * pose.x + c * pose.y + self.ty,
            theta: cogmap_config::geom::normalize_angle(pose.theta + self.dtheta),
        }
    }

    /// This correction followed by a shift of the belief by `(dx, dy)`
    /// metres: a drift measured against something known in the map frame.
    pub fn shifted(&self, (dx, dy): (f64, f64)) -> PoseCorrection {
        PoseCorrection {
            tx: self.tx + dx,
            ty: self.ty + dy,
            ..*self
        }
    }

    /// This correction followed by a rotation of `delta` about `at` (a map
    /// frame point, the robot's position): the robot stays where it is, its
    /// heading and everything it does next turn by `delta`.
    pub fn rotated_about(&self, at: (f64, f64), delta: f64) -> PoseCorrection {
        let (s, c) = delta.sin_cos();
        let (dx, dy) = (self.tx - at.0, self.ty - at.1);
        PoseCorrection {
            dtheta: cogmap_config::geom::normalize_angle(self.dtheta + delta),
            tx: c * dx - s * dy + at.0,
            ty: s * dx + c * dy + at.1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn abort_reasons_keep_their_cause_through_the_mode_cause_text() {
        // map-update forwards boundary-follow's reason as `format!("{reason:?}")`.
        let reasons = [
            (AbortReason::LostContact, EpisodeOutcome::LostContact),
            (AbortReason::NoLine, EpisodeOutcome::NoLine),
            (AbortReason::Budget, EpisodeOutcome::Budget),
            (AbortReason::Cancelled, EpisodeOutcome::Cancelled),
            (
                AbortReason::BadOutline(
                    "two consecutive parallel edges at 0.100 and 0.300 m with no corner between"
                        .into(),
                ),
                EpisodeOutcome::ParallelEdges,
            ),
            (
                AbortReason::BadOutline(
                    "corner (0.1, 0.2) lies 0.090 m from where the edge ended: another boundary"
                        .into(),
                ),
                EpisodeOutcome::CornerFar,
            ),
            (
                AbortReason::BadOutline(
                    "the robot's path crosses the outline (3 points inside, 4 outside)".into(),
                ),
                EpisodeOutcome::PathOffOutline,
            ),
            (
                AbortReason::BadOutline("a closed outline needs at least 4 lines, got 3".into()),
                EpisodeOutcome::BadOutline,
            ),
        ];
        for (reason, want) in reasons {
            assert_eq!(EpisodeOutcome::of_reason(&reason), want, "{reason:?}");
            let cause = ModeCause::ModellingAborted {
                reason: format!("{reason:?}"),
            };
            assert_eq!(EpisodeOutcome::of_cause(&cause), Some(want), "{cause:?}");
        }
        let text = |t: &str| EpisodeOutcome::of_reason_text(t);
        assert_eq!(
            text("outline rejected: the polygon overlaps"),
            EpisodeOutcome::OutlineRejected
        );
        assert_eq!(
            text("no outcome within the modelling budget"),
            EpisodeOutcome::EpisodeTimeout
        );
        assert_eq!(text("something new"), EpisodeOutcome::Other);
        assert_eq!(
            EpisodeOutcome::of_cause(&ModeCause::Incoherency { at: (0.5, 0.25) }),
            None
        );
        assert_eq!(
            EpisodeOutcome::of_cause(&ModeCause::ObstacleModelled),
            Some(EpisodeOutcome::Modelled)
        );
    }

    #[test]
    fn outcome_names_are_distinct() {
        let mut names: Vec<&str> = EpisodeOutcome::ALL.iter().map(|o| o.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), EpisodeOutcome::ALL.len());
    }

    /// The order in which a mode change wakes its waiters is the order in
    /// which they subscribed, in every runtime (a `watch` draws it at
    /// random per runtime, which made seeded runs differ).
    #[test]
    fn a_mode_change_wakes_its_waiters_in_one_order_in_every_runtime() {
        let wake_order = || {
            let runtime = tokio::runtime::Builder::new_current_thread()
                .enable_time()
                .start_paused(true)
                .build()
                .expect("runtime");
            runtime.block_on(async {
                let (tx, rx) = mode_channel(Mode::Exploring);
                let woken = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
                let mut tasks = Vec::new();
                for k in 0..8 {
                    let mut rx = rx.clone();
                    let woken = woken.clone();
                    tasks.push(tokio::spawn(async move {
                        let mode = rx.changed().await.expect("open");
                        woken.lock().expect("lock").push((k, mode));
                    }));
                }
                // Let every task queue its waiter.
                tokio::task::yield_now().await;
                tx.send(Mode::ModellingObstacle);
                for t in tasks {
                    t.await.expect("task");
                }
                let order = woken.lock().expect("lock").clone();
                order
            })
        };
        let first = wake_order();
        assert_eq!(first.len(), 8);
        assert!(first.iter().all(|(_, m)| *m == Mode::ModellingObstacle));
        for _ in 0..20 {
            assert_eq!(wake_order(), first);
        }
    }

    #[test]
    fn a_mode_receiver_reads_the_latest_and_waits_for_a_mode() {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .build()
            .expect("runtime");
        runtime.block_on(async {
            let (tx, mut rx) = mode_channel(Mode::Exploring);
            assert_eq!(rx.current(), Mode::Exploring);
            tx.send(Mode::ModellingObstacle);
            tx.send(Mode::Exploring);
            // Both changes are events; the value read is the latest.
            assert_eq!(rx.changed().await, Ok(Mode::Exploring));
            assert_eq!(
                rx.wait_for(|m| m == Mode::Exploring).await,
                Ok(Mode::Exploring)
            );
            let mut late = tx.subscribe();
            tx.send(Mode::ModellingObstacle);
            assert_eq!(
                late.wait_for(|m| m == Mode::ModellingObstacle).await,
                Ok(Mode::ModellingObstacle)
            );
            drop(tx);
            // The change it accepted without waiting is still queued, then the end.
            assert_eq!(late.changed().await, Ok(Mode::ModellingObstacle));
            assert_eq!(late.changed().await, Err(ModeClosed));
        });
    }
}
