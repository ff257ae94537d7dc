//! The daemon's wiring (docs/architecture.md §2, §4): opens the driver, builds the
//! channels, puts the actors under the supervisor and runs them until a
//! shutdown future completes or an actor escalates.
//!
//! [`run`] is the library entry point of `cogmap run` (mini-redis style:
//! tests call it in-process with any shutdown future); [`supervise`] is the
//! same with a driver and a fault plan given, which `cogmap sim` uses to
//! keep the simulator's ground-truth probe for its report.
//!
//! Channels (docs/architecture.md §2): sensor-poll → `broadcast<SensorFrame>` → motion,
//! map-update, explore, boundary-follow; explore and boundary-follow →
//! bounded `mpsc<MotionGoal>` → motion; explore → `mpsc<MapFeedback>` →
//! map-update (decay, failed crossings); boundary-follow (interpretation
//! runs inside it) → `mpsc<ModellingOutcome>` → map-update; map-update →
//! `watch<Option<MapSnapshot>>` → explore and boundary-follow; map-update →
//! the supervisor's `mpsc<ModeCause>` (incoherency, modelled, aborted) → the
//! mode `watch` read by map-update, explore and boundary-follow. Without
//! [`LoopOptions::learning`] only sensor-poll and motion run (the wander).
//! The map is persisted through a [`FileMapStore`] under `state.dir`,
//! which [`open_state`] locks (one daemon per directory) and checks (no
//! symlink in it; a `map.json` of this robot and frame, see
//! [`map_identity`]) BEFORE any driver is opened.
//!
//! Between map-update and the supervisor a small forwarding task counts
//! every mode cause by its [`EpisodeOutcome`] (the `modelling` figures of a
//! report); a batch run may also pass its own snapshot `watch` in
//! [`Observers`] to sample the learned map over time (evaluation only:
//! nothing flows back into the actors).

use std::collections::BTreeMap;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use cogmap_actors::boundary_follow::{self, BoundaryFollowEndpoints, ModellerParams};
use cogmap_actors::explore::{self, ExploreEndpoints, ExploreParams, Strategy};
use cogmap_actors::interpret::Interpreter;
use cogmap_actors::map::{ExplorationUtility, MapState, PartitionParams};
use cogmap_actors::map_update::{
    self, IncoherencyParams, LocalizationParams, MapUpdateEndpoints, MapUpdateParams,
};
use cogmap_actors::motion::{self, ContactSense, MotionEndpoints, ReactiveController};
use cogmap_actors::msg::{
    EpisodeOutcome, MapFeedback, MapSnapshot, Mode, ModeCause, ModellingOutcome, MotionGoal,
    PoseCorrection, SensorFrame, StopReason,
};
use cogmap_actors::sensor_poll::{self, poll_period};
use cogmap_config::schema::DriverKind;
use cogmap_config::{Config, RobotFile, RobotModel};
use cogmap_khepera::KheperaDriver;
use cogmap_robot::{DriverError, RobotDriver};
use cogmap_sim::World;
use cogmap_sim::{GroundTruthProbe, SimDriver};
use std::sync::atomic::{AtomicU32, Ordering};
use tokio::sync::{broadcast, mpsc, watch, Mutex};
use tokio_util::sync::CancellationToken;

use crate::driver_actor::{self, DriverCounts};
use crate::error::CommandError;
use crate::fault::FaultPlan;
use crate::journal::{Journal, JournalEntry};
use crate::persist::{
    FileMapStore, MapHook, MapIdentity, MapStart, PersistError, PersistHook, SessionHook, StateLock,
};
use crate::service::{self, Duty, HeartbeatInputs, LastEvent, Liveness, Notifier};
use crate::supervisor::{ActorContext, ActorFactory, End, Supervisor};

/// The sensor-poll actor's name (in logs, policies and `--inject-panic`).
pub const SENSOR_POLL: &str = "sensor-poll";
/// The motion actor's name.
pub const MOTION: &str = "motion";
/// The map-update actor's name.
pub const MAP_UPDATE: &str = "map-update";
/// The explore actor's name.
pub const EXPLORE: &str = "explore";
/// The boundary-follow actor's name (interpretation runs inside it).
pub const BOUNDARY_FOLLOW: &str = "boundary-follow";
/// Every actor the daemon can run, in start order (the last three only with the learning loop).
pub const ACTORS: &[&str] = &[SENSOR_POLL, MOTION, MAP_UPDATE, EXPLORE, BOUNDARY_FOLLOW];

/// How many of motion's escapes (`motion.escape_duration_s` each) explore
/// lets a robot pressed against something make before it gives the trip
/// up ([`ExploreParams::contact_patience`]).
const CONTACT_ESCAPES: f64 = 5.0;

/// How long explore waits for progress towards a coverage waypoint inside
/// the target ([`ExploreParams::coverage_patience`]): two of the manoeuvres
/// by which the reactive module gets round what holds the robot off, each a
/// half turn at the avoidance turn rate and a diameter's drive at cruise
/// speed (Khepera about 6 s, Nomad 200 about 14 s).
fn coverage_patience(
    model: &RobotModel,
    motion: &cogmap_config::sections::motion::MotionSection,
) -> Duration {
    let turn_rate = model.drive.max_turn_rate * motion.turn_rate_fraction;
    let speed = model.drive.max_speed * motion.cruise_speed_fraction;
    let manoeuvre = std::f64::consts::PI / turn_rate + 2.0 * model.body_radius / speed;
    Duration::from_secs_f64(2.0 * manoeuvre)
}

/// A modelling episode without an outcome this long after boundary-follow's
/// own budget is aborted by map-update (so a boundary-follow generation that
/// died mid-episode cannot hold the robot in modelling mode for ever).
const MODELLING_GRACE: Duration = Duration::from_secs(30);
/// Feedback messages that may wait for map-update.
const FEEDBACK_BUFFER: usize = 16;
/// Mode causes that may wait in the counting tap.
const CAUSE_BUFFER: usize = 16;

/// The actors of the learning loop (paper Fig. 5), started after sensor-poll and motion.
pub const LEARNING_ACTORS: &[&str] = &[MAP_UPDATE, EXPLORE, BOUNDARY_FOLLOW];

/// How the learning loop runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LoopOptions {
    /// Run the learning loop (map-update, explore, boundary-follow). Without
    /// it only sensor-poll and motion run: the reactive wander alone (a
    /// baseline, and the plain set-up the supervision tests use).
    pub learning: bool,
    /// Active or random target selection.
    pub strategy: Strategy,
    /// Continue the map persisted under `state.dir` (the daemon); batch
    /// runs start from an empty map so a seed always gives the same run.
    pub resume: bool,
}

/// What the learning loop produced.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LearningSummary {
    /// The learned map at the end (None if map-update never ran).
    pub map: Option<MapState>,
    /// Obstacles inserted during this run.
    pub obstacles_modelled: u32,
    /// U_m after each target selection: `[t_s, U_m]`.
    pub utility_curve: Vec<[f64; 2]>,
    /// Incoherencies raised (each may start a modelling episode).
    pub incoherencies: u32,
    /// How the modelling episodes ended, counted by outcome.
    pub modelling: BTreeMap<EpisodeOutcome, u32>,
}

/// What a batch run observes of the loop (evaluation only).
#[derive(Debug, Default)]
pub struct Observers {
    /// Publish the map snapshots on this `watch` instead of a private one,
    /// so that the caller can sample the learned map as it grows.
    pub snapshots: Option<watch::Sender<Option<MapSnapshot>>>,
    /// Publish odometry's correction on this `watch` instead of a private
    /// one, so that an evaluation can compare the learner's belief with the
    /// truth.
    pub correction: Option<watch::Sender<PoseCorrection>>,
    /// Record the run (`--record`): the driver's frames and commands, the
    /// modes, causes, outcomes and map changes (see [`crate::record`]).
    pub record: Option<cogmap_replay::RecordHandle>,
}

/// The modelling figures the cause tap counts.
#[derive(Debug, Default)]
struct CauseCounts {
    incoherencies: u32,
    modelling: BTreeMap<EpisodeOutcome, u32>,
}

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
    /// The learned map and the exploration figures.
    pub learning: LearningSummary,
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

    /// What happened to the robot and the state at the end, in words that
    /// are true: whether the stop was confirmed, whether state was persisted.
    pub fn outcome_text(&self) -> String {
        let stop = if self.robot_stopped {
            "the robot's stop was confirmed"
        } else {
            "the robot's stop was NOT confirmed (check the robot)"
        };
        match &self.persist_error {
            None => format!("{stop}; the state was persisted"),
            Some(e) => format!("{stop}; persisting the state FAILED: {e}"),
        }
    }

    /// The run as a command result: escalation → exit 70, an unconfirmed
    /// final stop or a failed persist → exit 1. Each message says what was
    /// and was not done.
    pub fn into_result(self) -> Result<RunSummary, CommandError> {
        if let End::Escalated {
            actor,
            restarts_in_window,
        } = &self.end
        {
            return Err(CommandError::Escalated(format!(
                "actor {actor} restarted {restarts_in_window} times within the intensity window; {}",
                self.outcome_text()
            )));
        }
        if !self.robot_stopped || self.persist_error.is_some() {
            return Err(CommandError::Runtime(format!(
                "shutdown: {}",
                self.outcome_text()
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

/// The robot driver `config.driver.kind` names: the simulator in the
/// configured world, or a Khepera on its serial port (an error names the
/// port and the speed).
pub(crate) async fn open_driver(
    config: &Config,
    model: &RobotModel,
) -> Result<Box<dyn RobotDriver>, CommandError> {
    Ok(match config.driver.kind {
        DriverKind::Sim => Box::new(open_simulator(config, model)?.0),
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
    })
}

/// Opens the simulator for `config` (robot model and world resolved from it).
pub fn open_simulator(
    config: &Config,
    model: &RobotModel,
) -> Result<(SimDriver, GroundTruthProbe), CommandError> {
    let world = World::of_config(config)?;
    // The simulator's sensor noise comes from the same robot file.
    let robot = RobotFile {
        model: model.clone(),
        physics: config.robot_file()?.physics,
    };
    SimDriver::new(robot, world, &config.sim).map_err(driver_error)
}

/// How `cogmap run` treats the state directory, and its fault injection.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunOptions {
    /// Start a new map: an existing `map.json` is kept as a backup, not resumed.
    pub fresh: bool,
    /// Scheduled panics (times since the start).
    pub inject_panic: Vec<crate::fault::Injection>,
    /// Scheduled stalls (times since the start): the actor stops making
    /// progress, which only the service watchdog notices.
    pub inject_stall: Vec<crate::fault::Injection>,
    /// Tell a service manager (`NOTIFY_SOCKET`): `READY=1` after the first
    /// sensor frame, `STATUS=` with every heartbeat, and `WATCHDOG=1` while
    /// every actor on duty shows life when `WATCHDOG_USEC` asks for it.
    pub notify: bool,
}

/// What a run tells a service manager, and the stalls it injects.
#[derive(Debug, Clone, Default)]
struct ServiceOptions {
    /// Sends to the service manager (or not at all).
    notifier: Notifier,
    /// Scheduled stalls.
    stalls: FaultPlan,
    /// The live view's address (`[view] listen`; `cogmap run` only).
    view: Option<std::net::SocketAddr>,
}

/// What the map of this configuration maps: the robot, and the world (in
/// the simulator) or `state.site` (a real robot; `"default"` when unset).
pub fn map_identity(config: &Config, model: &RobotModel) -> Result<MapIdentity, CommandError> {
    let frame = match config.driver.kind {
        DriverKind::Sim => World::of_config(config)?.name,
        DriverKind::KheperaSerial => config
            .state
            .site
            .clone()
            .unwrap_or_else(|| "default".into()),
    };
    Ok(MapIdentity {
        robot: model.name.clone(),
        frame,
    })
}

/// A persistence problem as a command error: a state directory or map
/// that cannot be used as it is → exit 2 (fix the input); other I/O → 1.
pub fn persist_error(e: PersistError) -> CommandError {
    match e {
        PersistError::Symlink { .. }
        | PersistError::NotADirectory { .. }
        | PersistError::BadMap { .. }
        | PersistError::Mismatch { .. } => CommandError::Input(e.to_string()),
        PersistError::Io { .. } | PersistError::Locked { .. } | PersistError::Encode { .. } => {
            CommandError::Runtime(e.to_string())
        }
    }
}

/// The daemon: opens the configured driver, runs the supervised actors until
/// `shutdown` completes (or an actor escalates), stops the robot, persists.
pub async fn run(
    config: Config,
    shutdown: impl Future<Output = ()>,
) -> Result<RunSummary, CommandError> {
    run_with(config, RunOptions::default(), shutdown).await
}

/// [`run`] with options.
pub async fn run_with(
    config: Config,
    run_options: RunOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<RunSummary, CommandError> {
    run_recorded(config, run_options, None, shutdown).await
}

/// [`run_with`], recording the run to `record` when given (`--record`).
pub async fn run_recorded(
    config: Config,
    run_options: RunOptions,
    record: Option<cogmap_replay::RecordHandle>,
    shutdown: impl Future<Output = ()>,
) -> Result<RunSummary, CommandError> {
    let model = config.robot_model()?;
    let options = LoopOptions {
        learning: true,
        strategy: Strategy::Active,
        resume: !run_options.fresh,
    };
    let faults = FaultPlan::new(run_options.inject_panic.iter().cloned());
    check_faults(&faults, options, "--inject-panic")?;
    let stalls = FaultPlan::new(run_options.inject_stall.iter().cloned());
    check_faults(&stalls, options, "--inject-stall")?;
    let service = ServiceOptions {
        notifier: if run_options.notify {
            Notifier::from_env()
        } else {
            Notifier::disabled()
        },
        stalls,
        view: config.view.address(),
    };
    // The state directory before the robot: a start that cannot keep its
    // map must not start driving.
    let state = open_state(&config, &model, options.resume)?;
    let driver = open_driver(&config, &model).await?;
    supervise_in(
        state,
        &config,
        &model,
        driver,
        faults,
        options,
        Observers {
            record,
            ..Observers::default()
        },
        service,
        shutdown,
    )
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
    options: LoopOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<RunSummary, CommandError> {
    supervise_observed(
        config,
        model,
        driver,
        faults,
        options,
        Observers::default(),
        shutdown,
    )
    .await
}

/// [`supervise`] with observers (a batch run's evaluation taps).
pub async fn supervise_observed(
    config: &Config,
    model: &RobotModel,
    driver: Box<dyn RobotDriver>,
    faults: FaultPlan,
    options: LoopOptions,
    observers: Observers,
    shutdown: impl Future<Output = ()>,
) -> Result<RunSummary, CommandError> {
    check_faults(&faults, options, "--inject-panic")?;
    let state = open_state(config, model, options.resume)?;
    supervise_in(
        state,
        config,
        model,
        driver,
        faults,
        options,
        observers,
        ServiceOptions::default(),
        shutdown,
    )
    .await
}

/// The state directory, held: its lock (one daemon per directory) and the
/// map store opened on it.
pub struct HeldState {
    /// Held while this lives (the kernel drops it on any death).
    _lock: StateLock,
    /// The map store (resumed, or fresh with the old map backed up).
    store: Arc<FileMapStore>,
}

/// Locks `state.dir` and opens its map store: resumed with `resume` (a map
/// of another robot or frame is refused, exit 2), else fresh. Done before
/// any driver is opened, so a start that cannot keep its map never moves
/// (or even talks to) the robot.
pub fn open_state(
    config: &Config,
    model: &RobotModel,
    resume: bool,
) -> Result<HeldState, CommandError> {
    let lock = StateLock::acquire(&config.state.dir).map_err(persist_error)?;
    let identity = map_identity(config, model)?;
    let start = if resume {
        MapStart::Resume
    } else {
        MapStart::Fresh
    };
    let store =
        Arc::new(FileMapStore::open(&config.state.dir, start, identity).map_err(persist_error)?);
    let dir = std::path::absolute(&config.state.dir).unwrap_or_else(|_| config.state.dir.clone());
    match store.latest() {
        Some(map) => tracing::info!(
            state_dir = %dir.display(),
            partitions = map.partitions.len(),
            "resuming the map of the state directory"
        ),
        None => {
            tracing::info!(state_dir = %dir.display(), "starting a new map in the state directory")
        }
    }
    Ok(HeldState { _lock: lock, store })
}

/// Refuses an injection (of `flag`) naming an actor that does not run (exit 2).
fn check_faults(faults: &FaultPlan, options: LoopOptions, flag: &str) -> Result<(), CommandError> {
    if let Some(unknown) = faults.actors().into_iter().find(|a| {
        !ACTORS.contains(&a.as_str())
            || (!options.learning && LEARNING_ACTORS.contains(&a.as_str()))
    }) {
        let running: Vec<&str> = ACTORS
            .iter()
            .copied()
            .filter(|a| options.learning || !LEARNING_ACTORS.contains(a))
            .collect();
        return Err(CommandError::Input(format!(
            "{flag} {unknown}@…: no actor named {unknown:?} in this run (actors: {})",
            running.join(", ")
        )));
    }
    Ok(())
}

/// [`supervise`] on a state directory already held.
// Private wiring: every argument is one independent input of the run.
#[allow(clippy::too_many_arguments)]
async fn supervise_in(
    state: HeldState,
    config: &Config,
    model: &RobotModel,
    driver: Box<dyn RobotDriver>,
    faults: FaultPlan,
    options: LoopOptions,
    observers: Observers,
    service: ServiceOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<RunSummary, CommandError> {
    let store = state.store.clone();
    let journal = Journal::new();
    // The recording's time origin: the driver's, as near as the runtime can tell.
    let record_start = tokio::time::Instant::now();
    let record = observers.record;
    let driver: Box<dyn RobotDriver> = match &record {
        Some(r) => Box::new(crate::record::RecordingDriver::new(
            driver,
            r.clone(),
            record_start,
        )),
        None => driver,
    };
    let (handle, driver_actor) = driver_actor::spawn(driver, journal.clone());
    let (frames_tx, _) = broadcast::channel::<SensorFrame>(FRAME_BUFFER);
    // Explore sends goals; the sender kept here is for boundary-follow and
    // keeps the channel open so motion keeps its goal.
    let (goals_tx, goals_rx) = mpsc::channel::<MotionGoal>(GOAL_BUFFER);
    // With the live view on, a tap keeps the latest goal (path, target).
    let (goals_tx, view_goals) = match service.view {
        Some(_) => {
            let (tx, latest) = crate::view::goal_tap(goals_tx);
            (tx, Some(latest))
        }
        None => (goals_tx, None),
    };
    let goals = Arc::new(Mutex::new(goals_rx));
    // boundary-follow → map-update (which tells the supervisor).
    let (outcomes_tx, outcomes_rx) = mpsc::channel::<ModellingOutcome>(GOAL_BUFFER);
    let outcomes = Arc::new(Mutex::new(outcomes_rx));
    let (feedback_tx, feedback_rx) = mpsc::channel::<MapFeedback>(FEEDBACK_BUFFER);
    let feedback = Arc::new(Mutex::new(feedback_rx));

    let partition_params = PartitionParams::from_config(&config.map);
    let min_passage = 2.0 * model.body_radius + config.map.door_margin;
    let incoherency = IncoherencyParams::for_model(model);
    // map-update publishes the first snapshot when it starts (resumed or empty).
    let (snapshots_tx, snapshots_rx) = match observers.snapshots {
        Some(tx) => {
            let rx = tx.subscribe();
            (tx, rx)
        }
        None => watch::channel::<Option<MapSnapshot>>(None),
    };
    let heartbeat_snapshots = snapshots_rx.clone();
    let tap_snapshots = snapshots_rx.clone();
    let obstacles_modelled = Arc::new(AtomicU32::new(0));
    let utility_curve = Arc::new(std::sync::Mutex::new(Vec::<[f64; 2]>::new()));

    // The map first: the session record then says whether it was persisted.
    let hooks: Vec<Box<dyn PersistHook>> =
        vec![Box::new(MapHook(store.clone())), Box::new(SessionHook)];
    // boundary-follow idles while exploring: it must show life only while modelling.
    let liveness = Arc::new(Liveness::default());
    liveness.set_duty(BOUNDARY_FOLLOW, Duty::InMode(Mode::ModellingObstacle));
    let mut supervisor = Supervisor::new(&config.supervisor, handle.clone(), journal.clone())
        .with_liveness(liveness.clone())
        .with_faults(faults)
        .with_stalls(service.stalls.clone())
        .with_persistence(config.state.dir.clone(), hooks)
        .with_driver_counters(driver_actor.counters.clone());
    let counts = Arc::new(std::sync::Mutex::new(CauseCounts::default()));
    let last_event = LastEvent::default();
    let (causes_tx, cause_tap) = cause_tap(
        supervisor.mode_causes(),
        counts.clone(),
        last_event.clone(),
        journal.clone(),
        record.clone().map(|r| (r, record_start)),
    );

    let poll = poll_period(config.rates.sensor_poll_hz);
    // Odometry's heading-drift correction: boundary-follow measures it,
    // sensor-poll applies it. The watch outlives every generation of both.
    let (correction_tx, correction_rx) = match observers.correction {
        Some(tx) => {
            let rx = tx.subscribe();
            (tx, rx)
        }
        None => watch::channel(PoseCorrection::default()),
    };
    let correction_tx = std::sync::Arc::new(correction_tx);
    let sensor_poll_factory: ActorFactory = {
        let driver = handle.clone();
        let frames = frames_tx.clone();
        Box::new(move |ctx: ActorContext| {
            let driver = driver.clone();
            let frames = frames.clone();
            let correction = correction_rx.clone();
            Box::pin(async move {
                sensor_poll::run(driver, poll, frames, correction, ctx.cancel)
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

    if options.learning {
        let network = crate::training::resolve_network(config, model, None)
            .map_err(|e| CommandError::Input(e.to_string()))?;
        let interpreter = Interpreter::new(model, &network, config.neural.l_max)
            .map_err(|e| CommandError::Input(format!("the interpretation network: {e}")))?;
        let modeller_params = ModellerParams::new(model, &config.map, &config.motion);
        let map_update_params = MapUpdateParams {
            partition: partition_params,
            min_passage,
            incoherency,
            model: model.clone(),
            modelling_budget: modeller_params.max_duration + MODELLING_GRACE,
            report_incoherency: true,
            localization: config.map.localization.then(|| LocalizationParams {
                poll_period: poll,
                time_constant: Duration::from_secs_f64(config.map.localization_time_constant_s),
            }),
            face_resolution: if config.motion.wall_tracking_for(model) {
                model.local_grid.cell_size
            } else {
                0.0
            },
        };
        // Map-update shifts the same correction (map-matching localization).
        let map_correction = correction_tx.clone();
        let boundary_follow_factory: ActorFactory = {
            let frames = frames_tx.clone();
            let mode = supervisor.mode();
            let map = snapshots_rx.clone();
            let goals = goals_tx.clone();
            Box::new(move |ctx: ActorContext| {
                // A restarted generation starts with an empty local grid.
                let mut interpreter = interpreter.clone();
                interpreter.reset();
                let endpoints = BoundaryFollowEndpoints {
                    frames: frames.subscribe(),
                    mode: mode.clone(),
                    map: map.clone(),
                    goals: goals.clone(),
                    outcomes: outcomes_tx.clone(),
                    correction: correction_tx.clone(),
                };
                let params = modeller_params.clone();
                Box::pin(async move {
                    boundary_follow::run(params, interpreter, endpoints, ctx.cancel)
                        .await
                        .map_err(Into::into)
                })
            })
        };

        let map_update_factory: ActorFactory = {
            let frames = frames_tx.clone();
            let mode = supervisor.mode();
            let causes = causes_tx.clone();
            let store = store.clone();
            let obstacles_modelled = obstacles_modelled.clone();
            let correction = map_correction;
            Box::new(move |ctx: ActorContext| {
                let endpoints = MapUpdateEndpoints {
                    frames: frames.subscribe(),
                    outcomes: outcomes.clone(),
                    feedback: feedback.clone(),
                    snapshots: snapshots_tx.clone(),
                    causes: causes.clone(),
                    mode: mode.clone(),
                    store: store.clone(),
                    obstacles_modelled: obstacles_modelled.clone(),
                    correction: correction.clone(),
                };
                let params = map_update_params.clone();
                Box::pin(async move {
                    map_update::run(params, endpoints, ctx.cancel)
                        .await
                        .map_err(Into::into)
                })
            })
        };
        supervisor.add_child(MAP_UPDATE, map_update_factory);

        let explorer = ExplorationUtility::from_config(&config.explore);
        let seed = config.sim.seed;
        let body_radius = model.body_radius;
        let contact = ContactSense::new(model, &config.motion);
        let contact_patience =
            Duration::from_secs_f64(CONTACT_ESCAPES * config.motion.escape_duration_s);
        let coverage_patience = coverage_patience(model, &config.motion);
        let explore_factory: ActorFactory = {
            let frames = frames_tx.clone();
            let mode = supervisor.mode();
            let utility_curve = utility_curve.clone();
            Box::new(move |ctx: ActorContext| {
                let endpoints = ExploreEndpoints {
                    frames: frames.subscribe(),
                    snapshots: snapshots_rx.clone(),
                    mode: mode.clone(),
                    goals: goals_tx.clone(),
                    feedback: feedback_tx.clone(),
                    utility_curve: utility_curve.clone(),
                };
                // A restarted generation draws other directions than the one that failed.
                let mut params = ExploreParams::for_robot(
                    explorer,
                    options.strategy,
                    body_radius,
                    seed ^ u64::from(ctx.generation).wrapping_mul(0x9E37_79B9_7F4A_7C15),
                );
                // A few of motion's escapes: pressed against something that long, the trip is given up.
                params.contact_patience = contact_patience;
                params.coverage_patience = coverage_patience;
                let contact = contact.clone();
                Box::pin(async move {
                    explore::run(params, contact, endpoints, ctx.cancel)
                        .await
                        .map_err(Into::into)
                })
            })
        };
        supervisor.add_child(EXPLORE, explore_factory);
        supervisor.add_child(BOUNDARY_FOLLOW, boundary_follow_factory);
    }

    if let Some(listen) = service.view {
        let taps = crate::view::Taps {
            frames: frames_tx.subscribe(),
            snapshots: heartbeat_snapshots.clone(),
            mode: supervisor.mode(),
            goals: view_goals,
            interpreter: crate::view::interpreter(config, model),
        };
        crate::view::spawn(listen, taps).await?;
    }
    let driver_text = match config.driver.kind {
        DriverKind::Sim => format!("sim (world {})", config.sim.world),
        DriverKind::KheperaSerial => format!(
            "khepera-serial on {} at {} baud",
            config.driver.port, config.driver.baud
        ),
    };
    tracing::info!(
        robot = %model.name,
        driver = %driver_text,
        actors = %supervisor.child_names().join(", "),
        "daemon starting"
    );
    let notifier = service.notifier.clone();
    let heartbeat_stop = CancellationToken::new();
    let heartbeat_task = tokio::spawn(service::heartbeat(
        frames_tx.subscribe(),
        HeartbeatInputs {
            mode: supervisor.mode(),
            snapshots: heartbeat_snapshots,
            driver: driver_actor.counters.clone(),
            utility: utility_curve.clone(),
            last_event,
            interval: Duration::from_secs_f64(config.log.status_interval_s),
            watchdog: sd_notify::watchdog_enabled()
                .filter(|_| notifier.enabled())
                .map(|period| (period, liveness)),
        },
        notifier.clone(),
        heartbeat_stop.clone(),
    ));
    let record_taps = record
        .clone()
        .map(|r| crate::record::spawn_taps(r, record_start, supervisor.mode(), tap_snapshots));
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
    heartbeat_stop.cancel();
    let _ = heartbeat_task.await;
    if let Some(taps) = record_taps {
        taps.abort();
    }
    if let Some(r) = &record {
        let (run_time, end) = match &joined {
            Ok(o) => (
                o.run_time,
                match o.end {
                    End::Shutdown => "shutdown",
                    End::Escalated { .. } => "escalated",
                },
            ),
            Err(_) => (record_start.elapsed(), "supervisor-failed"),
        };
        r.end(
            cogmap_replay::schema::nanos(record_start.elapsed()),
            cogmap_replay::schema::nanos(run_time),
            end,
        );
    }
    let outcome = match joined {
        Ok(outcome) => outcome,
        Err(e) => {
            tracing::error!(error = %e, "the supervisor itself failed; stopping the robot");
            let stopped = handle.stop(StopReason::SupervisorFailed).await.is_ok();
            let map = store.clone();
            let persisted = tokio::task::spawn_blocking(move || map.write_latest()).await;
            let persisted = match persisted {
                Ok(Ok(())) => "the map was persisted".to_string(),
                Ok(Err(e)) => format!("persisting the map FAILED: {e}"),
                Err(e) => format!("persisting the map FAILED: {e}"),
            };
            return Err(CommandError::Runtime(format!(
                "the supervisor failed ({e}); the robot's stop was {}confirmed; {persisted}",
                if stopped { "" } else { "NOT " }
            )));
        }
    };
    drop(handle);
    // Every sender is gone with the supervisor's factories: the tap has
    // forwarded all it got; it is stopped in case a cause is still queued.
    drop(causes_tx);
    cause_tap.abort();
    let (incoherencies, modelling) = match counts.lock() {
        Ok(c) => (c.incoherencies, c.modelling.clone()),
        Err(e) => {
            let c = e.into_inner();
            (c.incoherencies, c.modelling.clone())
        }
    };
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
        learning: LearningSummary {
            map: store.latest(),
            obstacles_modelled: obstacles_modelled.load(Ordering::Relaxed),
            utility_curve: utility_curve.lock().map(|c| c.clone()).unwrap_or_default(),
            incoherencies,
            modelling,
        },
    })
}

/// A sender for map-update's mode causes that counts each one, then
/// forwards it to the supervisor unchanged and in order.
/// It also keeps the last one, in words, for the heartbeat.
fn cause_tap(
    supervisor: mpsc::Sender<ModeCause>,
    counts: Arc<std::sync::Mutex<CauseCounts>>,
    last_event: LastEvent,
    journal: Journal,
    record: Option<(cogmap_replay::RecordHandle, tokio::time::Instant)>,
) -> (mpsc::Sender<ModeCause>, tokio::task::JoinHandle<()>) {
    let (tx, mut rx) = mpsc::channel::<ModeCause>(CAUSE_BUFFER);
    let task = tokio::spawn(async move {
        while let Some(cause) = rx.recv().await {
            if let Some((r, start)) = &record {
                crate::record::record_cause(r, *start, &cause);
            }
            let what = match EpisodeOutcome::of_cause(&cause) {
                None => "incoherency".to_string(),
                Some(EpisodeOutcome::Modelled) => "obstacle modelled".to_string(),
                Some(outcome) => format!("modelling aborted ({})", outcome.name()),
            };
            last_event.set(journal.elapsed(), what);
            {
                // Plain counters: a poisoned lock still holds them.
                let mut c = counts.lock().unwrap_or_else(|e| e.into_inner());
                match EpisodeOutcome::of_cause(&cause) {
                    None => c.incoherencies += 1,
                    Some(outcome) => *c.modelling.entry(outcome).or_insert(0) += 1,
                }
            }
            if supervisor.send(cause).await.is_err() {
                break;
            }
        }
    });
    (tx, task)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cogmap_config::sections::motion::MotionSection;

    /// The coverage patience follows the robot's speed, turn rate and
    /// size: about 6 s for the Khepera, about 14 s for the slower-turning,
    /// ten times larger Nomad 200 — both well under the 20 s crossing
    /// timeout they replace inside a target.
    #[test]
    fn the_coverage_patience_is_two_avoidance_manoeuvres_of_the_robot() {
        let motion = MotionSection::default();
        let patience = |name: &str| {
            let model = RobotModel::resolve(name).expect("preset");
            coverage_patience(&model, &motion).as_secs_f64()
        };
        let (khepera, nomad) = (patience("khepera"), patience("nomad200"));
        assert!((5.0..7.0).contains(&khepera), "khepera {khepera} s");
        assert!((12.0..16.0).contains(&nomad), "nomad200 {nomad} s");
        // Slower motion, more patience.
        let slow = MotionSection {
            cruise_speed_fraction: motion.cruise_speed_fraction / 2.0,
            ..motion.clone()
        };
        let model = RobotModel::resolve("khepera").expect("preset");
        assert!(coverage_patience(&model, &slow).as_secs_f64() > khepera);
    }
}
