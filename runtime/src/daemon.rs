//! The daemon's wiring (DESIGN §2, §4): opens the driver, builds the
//! channels, puts the actors under the supervisor and runs them until a
//! shutdown future completes or an actor escalates.
//!
//! [`run`] is the library entry point of `cogmap run` (mini-redis style:
//! tests call it in-process with any shutdown future); [`supervise`] is the
//! same with a driver and a fault plan given, which `cogmap sim` uses to
//! keep the simulator's ground-truth probe for its report.
//!
//! Channels today: sensor-poll → `broadcast<SensorFrame>` → motion; a
//! bounded `mpsc<MotionGoal>` into motion (its senders are for the later
//! explore and boundary-follow actors); the mode `watch` from the supervisor.

use std::collections::BTreeMap;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use cogmap_actors::motion::{self, MotionEndpoints, ReactiveController};
use cogmap_actors::msg::{MotionGoal, SensorFrame, StopReason};
use cogmap_actors::sensor_poll::{self, poll_period};
use cogmap_config::schema::DriverKind;
use cogmap_config::{Config, RobotModel};
use cogmap_drivers::khepera::KheperaDriver;
use cogmap_drivers::sim::{GroundTruthProbe, SimDriver};
use cogmap_drivers::{DriverError, RobotDriver};
use tokio::sync::{broadcast, mpsc, Mutex};
use tokio_util::sync::CancellationToken;

use crate::driver_actor::{self, DriverCounts};
use crate::error::CommandError;
use crate::fault::FaultPlan;
use crate::journal::{Journal, JournalEntry};
use crate::persist::{PersistHook, SessionHook};
use crate::supervisor::{ActorContext, ActorFactory, End, Supervisor};

/// The sensor-poll actor's name (in logs, policies and `--inject-panic`).
pub const SENSOR_POLL: &str = "sensor-poll";
/// The motion actor's name.
pub const MOTION: &str = "motion";
/// Every actor the daemon runs today, in start order.
pub const ACTORS: &[&str] = &[SENSOR_POLL, MOTION];

/// Frames a slow subscriber may fall behind before it skips (it then
/// just takes the newest: frames are a live stream).
const FRAME_BUFFER: usize = 16;
/// Goals that may wait for the motion actor.
const GOAL_BUFFER: usize = 16;

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    /// Why it ended.
    pub end: End,
    /// Time until the shutdown request or the escalation (simulated in paused time).
    pub run_time: Duration,
    /// Restarts per actor.
    pub restarts: BTreeMap<String, u32>,
    /// What the driver actor executed.
    pub driver: DriverCounts,
    /// The ordered supervision events.
    pub journal: Vec<JournalEntry>,
    /// Whether the driver confirmed the final stop.
    pub robot_stopped: bool,
    /// The first persistence failure, if any.
    pub persist_error: Option<String>,
}

impl RunSummary {
    /// Restarts of all actors together.
    pub fn actor_restarts(&self) -> u32 {
        self.restarts.values().sum()
    }

    /// Whether the run ended by escalation.
    pub fn escalated(&self) -> bool {
        matches!(self.end, End::Escalated { .. })
    }

    /// The run as a command result: escalation → exit 70, an unconfirmed
    /// final stop or a failed persist → exit 1.
    pub fn into_result(self) -> Result<RunSummary, CommandError> {
        if let End::Escalated {
            actor,
            restarts_in_window,
        } = &self.end
        {
            return Err(CommandError::Escalated(format!(
                "actor {actor} restarted {restarts_in_window} times within the intensity window; \
                 the robot was stopped and the state persisted"
            )));
        }
        if !self.robot_stopped {
            return Err(CommandError::Runtime(
                "the driver did not confirm the final stop of the robot".into(),
            ));
        }
        if let Some(e) = &self.persist_error {
            return Err(CommandError::Runtime(format!(
                "persisting state failed: {e}"
            )));
        }
        Ok(self)
    }
}

fn driver_error(e: DriverError) -> CommandError {
    match e {
        DriverError::Config(m) => CommandError::Input(m),
        other => CommandError::Runtime(other.to_string()),
    }
}

/// Opens the simulator for `config` (robot model and world resolved from it).
pub fn open_simulator(
    config: &Config,
    model: &RobotModel,
) -> Result<(SimDriver, GroundTruthProbe), CommandError> {
    let world = config.world()?;
    SimDriver::new(model.clone(), world, &config.sim).map_err(driver_error)
}

/// The daemon: opens the configured driver, runs the supervised actors until
/// `shutdown` completes (or an actor escalates), stops the robot, persists.
pub async fn run(
    config: Config,
    shutdown: impl Future<Output = ()>,
) -> Result<RunSummary, CommandError> {
    let model = config.robot_model()?;
    let driver: Box<dyn RobotDriver> = match config.driver.kind {
        DriverKind::Sim => Box::new(open_simulator(&config, &model)?.0),
        DriverKind::KheperaSerial => Box::new(
            KheperaDriver::open(&config.driver, model.clone())
                .await
                .map_err(|e| {
                    CommandError::Runtime(format!(
                        "khepera-serial on {} at {} baud: {e}",
                        config.driver.port, config.driver.baud
                    ))
                })?,
        ),
    };
    supervise(&config, &model, driver, FaultPlan::default(), shutdown)
        .await?
        .into_result()
}

/// Runs the actors over `driver` under the supervisor until `shutdown`
/// completes or an actor escalates. An escalation is reported in the
/// summary (not as an error) so a batch run can still write its report;
/// errors are only for a run that could not start.
pub async fn supervise(
    config: &Config,
    model: &RobotModel,
    driver: Box<dyn RobotDriver>,
    faults: FaultPlan,
    shutdown: impl Future<Output = ()>,
) -> Result<RunSummary, CommandError> {
    if let Some(unknown) = faults
        .actors()
        .into_iter()
        .find(|a| !ACTORS.contains(&a.as_str()))
    {
        return Err(CommandError::Input(format!(
            "--inject-panic {unknown}@…: no actor named {unknown:?} (actors: {})",
            ACTORS.join(", ")
        )));
    }
    let journal = Journal::new();
    let (handle, driver_actor) = driver_actor::spawn(driver, journal.clone());
    let (frames_tx, _) = broadcast::channel::<SensorFrame>(FRAME_BUFFER);
    // The goal senders are for the later explore/boundary-follow actors;
    // holding one keeps the channel open so motion keeps its goal.
    let (_goals_tx, goals_rx) = mpsc::channel::<MotionGoal>(GOAL_BUFFER);
    let goals = Arc::new(Mutex::new(goals_rx));

    let hooks: Vec<Box<dyn PersistHook>> = vec![Box::new(SessionHook)];
    let mut supervisor = Supervisor::new(&config.supervisor, handle.clone(), journal.clone())
        .with_faults(faults)
        .with_persistence(config.state.dir.clone(), hooks)
        .with_driver_counters(driver_actor.counters.clone());

    let poll = poll_period(config.rates.sensor_poll_hz);
    let sensor_poll_factory: ActorFactory = {
        let driver = handle.clone();
        let frames = frames_tx.clone();
        Box::new(move |ctx: ActorContext| {
            let driver = driver.clone();
            let frames = frames.clone();
            Box::pin(async move {
                sensor_poll::run(driver, poll, frames, ctx.cancel)
                    .await
                    .map_err(Into::into)
            })
        })
    };
    supervisor.add_child(SENSOR_POLL, sensor_poll_factory);

    let control = poll_period(config.rates.motion_hz);
    let controller = ReactiveController::new(model, &config.motion, control);
    let motion_factory: ActorFactory = {
        let driver = handle.clone();
        let frames = frames_tx.clone();
        Box::new(move |ctx: ActorContext| {
            // A restarted controller starts fresh: no stale frame, default goal.
            let controller = controller.clone();
            let endpoints = MotionEndpoints {
                frames: frames.subscribe(),
                goals: goals.clone(),
                driver: driver.clone(),
            };
            Box::pin(async move {
                motion::run(controller, control, endpoints, ctx.cancel)
                    .await
                    .map_err(Into::into)
            })
        })
    };
    supervisor.add_child(MOTION, motion_factory);

    tracing::info!(
        robot = %model.name,
        world = %config.sim.world,
        actors = ?supervisor.child_names(),
        "daemon starting"
    );
    let stop = CancellationToken::new();
    // The supervisor runs in its own task so that even a bug in it (a
    // panic) comes back here as a `JoinError`, and the robot still gets
    // stopped below through the handle kept for that purpose.
    let mut supervisor_task = tokio::spawn(supervisor.run(stop.clone()));
    let mut shutdown = std::pin::pin!(shutdown);
    let joined = tokio::select! {
        biased;
        joined = &mut supervisor_task => joined,
        _ = &mut shutdown => {
            tracing::info!("shutdown requested");
            stop.cancel();
            supervisor_task.await
        }
    };
    let outcome = match joined {
        Ok(outcome) => outcome,
        Err(e) => {
            tracing::error!(error = %e, "the supervisor itself failed; stopping the robot");
            let stopped = handle.stop(StopReason::SupervisorFailed).await.is_ok();
            return Err(CommandError::Runtime(format!(
                "the supervisor failed ({e}); robot stopped: {stopped}"
            )));
        }
    };
    drop(handle);
    let driver = driver_actor.counters.snapshot();
    // Every handle is gone with the supervisor: the driver actor ends by itself.
    drop(driver_actor.task);
    Ok(RunSummary {
        end: outcome.end,
        run_time: outcome.run_time,
        restarts: outcome.restarts,
        driver,
        journal: journal.entries(),
        robot_stopped: outcome.robot_stopped,
        persist_error: outcome.persist_error,
    })
}
