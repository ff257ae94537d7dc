//! The supervisor (docs/architecture.md §4, §8): owns the actors' tasks, notices when one
//! ends (a panic, an `Err`, or a normal exit), stops the robot FIRST, then
//! restarts it with exponential backoff according to its policy, or
//! escalates when the restart intensity is exceeded. It also holds the mode
//! machine and publishes the mode on a `watch` channel.
//!
//! Actors are restartable shells: each child is a factory closure that,
//! given an [`ActorContext`] (its cancellation token and generation), builds
//! the generation's future from channel ends the factory captured — a fresh
//! `broadcast::Sender::subscribe`, a clone of an `Arc<Mutex<mpsc::Receiver>>`
//! — so every generation gets the same wiring back.
//!
//! Cancellation is a token tree: the caller's shutdown token → the actors'
//! token → one child token per generation. On shutdown or escalation the
//! supervisor cancels the actors, waits a bounded time for them, stops the
//! robot, persists state and returns a [`SupervisorOutcome`].
//!
//! The bookkeeping (policies, backoff, intensity) is the pure
//! [`crate::restart::RestartBook`]; this module is the async shell around it.

use std::collections::{BTreeMap, HashMap};
use std::future::Future;
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use cogmap_actors::msg::{
    mode_channel, DriverHandle, ModeCause, ModeReceiver, ModeSender, StopReason,
};
use cogmap_config::schema::{RestartPolicy, SupervisorSection};
use tokio::sync::mpsc;
use tokio::task::JoinSet;
use tokio_util::sync::CancellationToken;
use tracing::Instrument;

use crate::driver_actor::DriverCounters;
use crate::fault::FaultPlan;
use crate::journal::{Journal, RuntimeEvent};
use crate::mode::ModeMachine;
use crate::persist::{persist_all, EndReason, PersistHook, SessionRecord};
use crate::restart::{ExitKind, RestartBook, RestartDecision, RestartLimits};
use crate::service::{ActorLife, Beating, Liveness};

/// The error an actor generation ends with.
pub type ActorError = Box<dyn std::error::Error + Send + Sync>;

/// One generation of an actor, ready to run.
pub type ActorFuture = Pin<Box<dyn Future<Output = Result<(), ActorError>> + Send>>;

/// A restartable actor: builds generation after generation from the same endpoints.
pub type ActorFactory = Box<dyn FnMut(ActorContext) -> ActorFuture + Send>;

/// The longest cancelled actors get to finish before they are aborted.
const DRAIN_TIMEOUT: Duration = Duration::from_millis(500);

/// What a generation is given.
#[derive(Debug, Clone)]
pub struct ActorContext {
    /// Fires on shutdown or escalation; the actor returns `Ok(())` promptly.
    pub cancel: CancellationToken,
    /// The restart count of this generation (0 = first start).
    pub generation: u32,
}

/// One supervised actor.
struct Child {
    /// For logs, policies (`supervisor.policy`) and fault injection.
    name: String,
    /// Builds each generation from the same captured endpoints.
    factory: ActorFactory,
    /// Its policy and restart history.
    book: RestartBook,
    /// Its beats for the service watchdog (permanent children only).
    life: Option<Arc<ActorLife>>,
}

/// How the supervised run ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum End {
    /// Graceful shutdown was requested.
    Shutdown,
    /// An actor exceeded the restart intensity.
    Escalated {
        /// The actor.
        actor: String,
        /// Its restarts within the intensity window, the refused one included.
        restarts_in_window: u32,
    },
}

/// What the supervisor reports when it returns.
#[derive(Debug, Clone, PartialEq)]
pub struct SupervisorOutcome {
    /// Why it returned.
    pub end: End,
    /// Restarts per actor.
    pub restarts: BTreeMap<String, u32>,
    /// Whether the final stop of the robot was confirmed by the driver.
    pub robot_stopped: bool,
    /// The first persistence failure, if any.
    pub persist_error: Option<String>,
    /// Time from the start to the shutdown request or the escalation
    /// (simulated time in a paused-time run).
    pub run_time: Duration,
}

/// Where and what to persist on exit.
struct Persistence {
    /// `state.dir`.
    dir: PathBuf,
    /// Each writes its part of the state there.
    hooks: Vec<Box<dyn PersistHook>>,
}

/// The supervisor. Build it, add children, then [`Supervisor::run`] it.
pub struct Supervisor {
    /// In start order (also the order of the restart report).
    children: Vec<Child>,
    /// Kept for the per-actor policies of children added later.
    section: SupervisorSection,
    /// Backoff and intensity, shared by every child's book.
    limits: RestartLimits,
    /// To stop the robot before every restart and on every exit path.
    driver: DriverHandle,
    /// Where starts, exits and escalation are recorded, in order.
    journal: Journal,
    /// Scheduled panics, armed into each generation.
    faults: FaultPlan,
    /// Scheduled stalls, armed into each generation.
    stalls: FaultPlan,
    /// The permanent children's beats (for the service watchdog).
    liveness: Arc<Liveness>,
    /// What to write on exit; `None` writes nothing (unit tests).
    persistence: Option<Persistence>,
    /// For the session record only.
    driver_counters: Option<Arc<DriverCounters>>,
    /// The current mode and its transition rule.
    mode: ModeMachine,
    /// Publishes the mode to whoever subscribes.
    mode_tx: ModeSender,
    /// Handed to actors that report incoherencies and modelling results.
    causes_tx: mpsc::Sender<ModeCause>,
    /// Where those reports arrive.
    causes_rx: mpsc::Receiver<ModeCause>,
}

impl Supervisor {
    /// A supervisor with these limits, stopping the robot through `driver`
    /// and journaling into `journal` (whose clock is the run's clock).
    pub fn new(section: &SupervisorSection, driver: DriverHandle, journal: Journal) -> Self {
        let mode = ModeMachine::default();
        let (mode_tx, _) = mode_channel(mode.mode());
        let (causes_tx, causes_rx) = mpsc::channel(16);
        Supervisor {
            children: Vec::new(),
            section: section.clone(),
            limits: RestartLimits::from_section(section),
            driver,
            journal,
            faults: FaultPlan::default(),
            stalls: FaultPlan::default(),
            liveness: Arc::new(Liveness::default()),
            persistence: None,
            driver_counters: None,
            mode,
            mode_tx,
            causes_tx,
            causes_rx,
        }
    }

    /// Arms these scheduled panics into the children's generations.
    pub fn with_faults(mut self, faults: FaultPlan) -> Self {
        self.faults = faults;
        self
    }

    /// Arms these scheduled stalls into the children's generations.
    pub fn with_stalls(mut self, stalls: FaultPlan) -> Self {
        self.stalls = stalls;
        self
    }

    /// Records the permanent children's beats on this board (set it before
    /// adding children).
    pub fn with_liveness(mut self, liveness: Arc<Liveness>) -> Self {
        self.liveness = liveness;
        self
    }

    /// The permanent children's beats.
    pub fn liveness(&self) -> Arc<Liveness> {
        self.liveness.clone()
    }

    /// Persists into `dir` with these hooks on every exit path.
    pub fn with_persistence(mut self, dir: PathBuf, hooks: Vec<Box<dyn PersistHook>>) -> Self {
        self.persistence = Some(Persistence { dir, hooks });
        self
    }

    /// Includes the driver actor's counters in the persisted session record.
    pub fn with_driver_counters(mut self, counters: Arc<DriverCounters>) -> Self {
        self.driver_counters = Some(counters);
        self
    }

    /// Adds a child; its policy comes from `supervisor.policy` (default permanent).
    pub fn add_child(&mut self, name: impl Into<String>, factory: ActorFactory) {
        let name = name.into();
        let policy = self
            .section
            .policy
            .get(&name)
            .copied()
            .unwrap_or(RestartPolicy::Permanent);
        let life = (policy == RestartPolicy::Permanent).then(|| self.liveness.register(&name));
        self.children.push(Child {
            name,
            factory,
            book: RestartBook::new(policy, self.limits),
            life,
        });
    }

    /// The children's names, in start order.
    pub fn child_names(&self) -> Vec<String> {
        self.children.iter().map(|c| c.name.clone()).collect()
    }

    /// The mode, as published.
    pub fn mode(&self) -> ModeReceiver {
        self.mode_tx.subscribe()
    }

    /// Where actors report incoherencies and modelling results.
    pub fn mode_causes(&self) -> mpsc::Sender<ModeCause> {
        self.causes_tx.clone()
    }

    fn spawn(
        &mut self,
        index: usize,
        delay: Duration,
        actors_cancel: &CancellationToken,
        set: &mut JoinSet<Result<(), ActorError>>,
        ids: &mut HashMap<tokio::task::Id, usize>,
    ) {
        let child = &mut self.children[index];
        let generation = child.book.generation();
        let ctx = ActorContext {
            cancel: actors_cancel.child_token(),
            generation,
        };
        let cancel = ctx.cancel.clone();
        let body = (child.factory)(ctx);
        let name = child.name.clone();
        let life = child.life.clone();
        if let Some(life) = &life {
            // Not on duty until the backoff is over and the generation runs.
            life.waiting();
        }
        let journal = self.journal.clone();
        let faults = self.faults.clone();
        let stalls = self.stalls.clone();
        let run_start = tokio::time::Instant::now() - journal.elapsed();
        let span = tracing::info_span!("actor", actor = %name, generation);
        let task = async move {
            if !delay.is_zero() {
                tokio::select! {
                    biased;
                    _ = cancel.cancelled() => return Ok(()),
                    _ = tokio::time::sleep(delay) => {}
                }
            }
            journal.record(RuntimeEvent::ActorStarted {
                actor: name.clone(),
                generation,
            });
            tracing::info!("actor started");
            let body: ActorFuture = match life {
                Some(life) => {
                    life.running();
                    Box::pin(Beating::new(body, life))
                }
                None => body,
            };
            let body = match stalls.next(&name) {
                None => body,
                Some(at) => stalling(body, run_start + at, stalls, name.clone()),
            };
            match faults.next(&name) {
                None => body.await,
                Some(at) => {
                    tokio::select! {
                        biased;
                        result = body => result,
                        _ = tokio::time::sleep_until(run_start + at) => {
                            faults.fire(&name);
                            panic!("injected panic in {name} at {:.3} s", at.as_secs_f64());
                        }
                    }
                }
            }
        }
        .instrument(span);
        let handle = set.spawn(task);
        ids.insert(handle.id(), index);
    }

    /// Stops the robot; `false` if the driver failed or did not confirm in time.
    /// (Takes a handle clone rather than `&self`, so the future stays `Send`
    /// without making the supervisor `Sync`.)
    /// The wait is the driver actor's own stop budget (its attempts, each
    /// bounded by `driver.timeout_ms`), so a slow link is waited for.
    async fn stop_robot(driver: DriverHandle, reason: StopReason) -> bool {
        let budget = driver.stop_budget();
        match tokio::time::timeout(budget, driver.stop(reason)).await {
            Ok(Ok(())) => true,
            Ok(Err(e)) => {
                tracing::error!(error = %e, "could not stop the robot");
                false
            }
            Err(_) => {
                tracing::error!(
                    timeout_ms = budget.as_millis() as u64,
                    "the robot did not confirm the stop in time"
                );
                false
            }
        }
    }

    fn apply_mode_cause(&mut self, cause: ModeCause) {
        match self.mode.apply(cause.clone()) {
            Some(t) => {
                tracing::info!(
                    from = %crate::service::mode_name(t.from),
                    to = %crate::service::mode_name(t.to),
                    cause = %t.cause,
                    "mode transition"
                );
                self.mode_tx.send(t.to);
            }
            None => {
                tracing::debug!(
                    mode = %crate::service::mode_name(self.mode.mode()),
                    %cause,
                    "mode cause ignored in this mode"
                )
            }
        }
    }

    /// Handles one ended generation; returns the escalation, if it is one.
    async fn on_exit(
        &mut self,
        index: usize,
        exit: ExitKind,
        actors_cancel: &CancellationToken,
        set: &mut JoinSet<Result<(), ActorError>>,
        ids: &mut HashMap<tokio::task::Id, usize>,
    ) -> Option<End> {
        let name = self.children[index].name.clone();
        let generation = self.children[index].book.generation();
        let span = tracing::info_span!("actor", actor = %name, generation);
        self.journal.record(RuntimeEvent::ActorExited {
            actor: name.clone(),
            generation,
            exit: exit.to_string(),
        });
        // The robot first: whatever the actor was commanding is void now.
        Self::stop_robot(
            self.driver.clone(),
            StopReason::ActorFailed {
                actor: name.clone(),
            },
        )
        .await;
        let now = self.journal.elapsed();
        match self.children[index].book.on_exit(now, &exit) {
            RestartDecision::Restart {
                generation,
                backoff,
            } => {
                span.in_scope(|| {
                    tracing::warn!(
                        restarts = generation,
                        backoff_ms = backoff.as_millis() as u64,
                        %exit,
                        "actor ended; restarting after backoff"
                    )
                });
                self.spawn(index, backoff, actors_cancel, set, ids);
                None
            }
            RestartDecision::LeaveDown => {
                span.in_scope(|| {
                    let policy = self.children[index].book.policy();
                    if exit.is_failure() {
                        tracing::warn!(?policy, %exit, "actor ended; its policy says no restart");
                    } else {
                        tracing::info!(?policy, "actor finished");
                    }
                });
                None
            }
            RestartDecision::Escalate { restarts_in_window } => {
                span.in_scope(|| {
                    tracing::error!(
                        restarts_in_window,
                        intensity_restarts = self.limits.intensity_restarts,
                        intensity_period_s = self.limits.intensity_period.as_secs_f64(),
                        %exit,
                        "restart intensity exceeded: escalating (stop, persist, exit 70)"
                    )
                });
                self.journal.record(RuntimeEvent::Escalated {
                    actor: name.clone(),
                });
                Some(End::Escalated {
                    actor: name,
                    restarts_in_window,
                })
            }
        }
    }

    /// Runs the children until `shutdown` fires or an actor escalates; then
    /// cancels them, stops the robot and persists.
    pub async fn run(mut self, shutdown: CancellationToken) -> SupervisorOutcome {
        let actors_cancel = shutdown.child_token();
        let mut set: JoinSet<Result<(), ActorError>> = JoinSet::new();
        let mut ids: HashMap<tokio::task::Id, usize> = HashMap::new();
        for index in 0..self.children.len() {
            self.spawn(index, Duration::ZERO, &actors_cancel, &mut set, &mut ids);
        }
        let end = loop {
            tokio::select! {
                biased;
                _ = shutdown.cancelled() => break End::Shutdown,
                Some(cause) = self.causes_rx.recv() => self.apply_mode_cause(cause),
                Some(joined) = set.join_next_with_id(), if !set.is_empty() => {
                    let (id, exit) = match joined {
                        Ok((id, Ok(()))) => (id, ExitKind::Normal),
                        Ok((id, Err(e))) => (id, ExitKind::Failed(e.to_string())),
                        Err(e) => {
                            let id = e.id();
                            if e.is_panic() {
                                (id, ExitKind::Panicked(panic_message(e.into_panic())))
                            } else {
                                (id, ExitKind::Failed("task cancelled".into()))
                            }
                        }
                    };
                    let Some(index) = ids.remove(&id) else { continue };
                    if let Some(end) = self
                        .on_exit(index, exit, &actors_cancel, &mut set, &mut ids)
                        .await
                    {
                        break end;
                    }
                }
            }
        };
        self.finish(end, actors_cancel, set).await
    }

    async fn finish(
        mut self,
        end: End,
        actors_cancel: CancellationToken,
        mut set: JoinSet<Result<(), ActorError>>,
    ) -> SupervisorOutcome {
        // The run's length is up to the shutdown request or the escalation,
        // not including the bounded wind-down below.
        let run_time = self.journal.elapsed();
        if end == End::Shutdown {
            self.journal.record(RuntimeEvent::ShutdownRequested);
            tracing::info!("shutdown: cancelling actors");
        }
        actors_cancel.cancel();
        let drain = async { while set.join_next().await.is_some() {} };
        if tokio::time::timeout(DRAIN_TIMEOUT, drain).await.is_err() {
            tracing::warn!(
                timeout_ms = DRAIN_TIMEOUT.as_millis() as u64,
                "actors did not stop in time; aborting them"
            );
            set.abort_all();
            while set.join_next().await.is_some() {}
        }
        let reason = match end {
            End::Shutdown => StopReason::Shutdown,
            End::Escalated { .. } => StopReason::Escalation,
        };
        let robot_stopped = Self::stop_robot(self.driver.clone(), reason).await;
        let restarts: BTreeMap<String, u32> = self
            .children
            .iter()
            .map(|c| (c.name.clone(), c.book.generation()))
            .collect();
        let mut persist_error = None;
        if let Some(p) = self.persistence.as_mut() {
            let session = SessionRecord {
                reason: match end {
                    End::Shutdown => EndReason::Shutdown,
                    End::Escalated { .. } => EndReason::Escalation,
                },
                run_time_s: run_time.as_secs_f64(),
                actor_restarts: restarts.clone(),
                driver: self
                    .driver_counters
                    .as_ref()
                    .map(|c| c.snapshot())
                    .unwrap_or_default(),
                robot_stopped,
                persist_errors: Vec::new(),
            };
            // File I/O (fsyncs included) on a blocking thread, off the runtime.
            let dir = p.dir.clone();
            let mut hooks = std::mem::take(&mut p.hooks);
            let result = tokio::task::spawn_blocking(move || {
                let result = persist_all(&dir, &mut hooks, &session);
                (hooks, result)
            })
            .await;
            match result {
                Ok((hooks, result)) => {
                    p.hooks = hooks;
                    if let Err(e) = result {
                        persist_error = Some(e.to_string());
                    }
                }
                Err(e) => persist_error = Some(format!("the persisting thread failed: {e}")),
            }
        }
        let end_text = match &end {
            End::Shutdown => "shutdown".to_string(),
            End::Escalated { actor, .. } => format!("escalated ({actor})"),
        };
        tracing::info!(
            end = %end_text,
            robot_stopped,
            run_time_s = run_time.as_secs_f64(),
            "supervisor finished"
        );
        SupervisorOutcome {
            end,
            restarts,
            robot_stopped,
            persist_error,
            run_time,
        }
    }
}

/// `body` until `at`, then frozen: never polled again but kept alive (its
/// channel ends stay open, as a deadlocked actor's would).
fn stalling(
    mut body: ActorFuture,
    at: tokio::time::Instant,
    stalls: FaultPlan,
    name: String,
) -> ActorFuture {
    Box::pin(async move {
        tokio::select! {
            biased;
            result = &mut body => return result,
            _ = tokio::time::sleep_until(at) => {}
        }
        stalls.fire(&name);
        tracing::warn!("injected stall: the actor stops making progress");
        std::future::pending::<()>().await;
        drop(body);
        Ok(())
    })
}

/// The text of a panic payload (`&str` or `String`, as `panic!` makes them).
fn panic_message(payload: Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "non-text panic payload".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driver_actor;
    use cogmap_actors::msg::Mode;
    use cogmap_config::{Pose, RobotModel};
    use cogmap_robot::BoxFuture;
    use cogmap_robot::{DriverError, RobotDriver, SensorFrame, VelocityCmd};
    use std::sync::atomic::{AtomicU32, Ordering};

    /// A driver that returns empty frames and remembers nothing: the
    /// driver actor's counters and the journal are what the tests read.
    struct NullDriver(RobotModel);

    impl RobotDriver for NullDriver {
        fn model(&self) -> &RobotModel {
            &self.0
        }
        fn read_frame(&mut self) -> BoxFuture<'_, Result<SensorFrame, DriverError>> {
            Box::pin(async {
                Ok(SensorFrame {
                    t: Duration::ZERO,
                    odometry: Pose::default(),
                    readings: vec![],
                    bumps: vec![],
                })
            })
        }
        fn command(&mut self, _cmd: VelocityCmd) -> BoxFuture<'_, Result<(), DriverError>> {
            Box::pin(async { Ok(()) })
        }
    }

    fn section(restarts: u32) -> SupervisorSection {
        SupervisorSection {
            backoff_initial_ms: 100,
            backoff_max_ms: 400,
            intensity_restarts: restarts,
            intensity_period_s: 10.0,
            ..SupervisorSection::default()
        }
    }

    fn setup(section: &SupervisorSection) -> (Supervisor, Journal, Arc<DriverCounters>) {
        let model = RobotModel::resolve("khepera").expect("preset");
        let journal = Journal::new();
        let (handle, actor) = driver_actor::spawn(Box::new(NullDriver(model)), journal.clone());
        let sup = Supervisor::new(section, handle, journal.clone());
        (sup, journal, actor.counters)
    }

    /// An actor that fails after `after` every generation, counting its starts.
    fn failing(after: Duration, starts: Arc<AtomicU32>) -> ActorFactory {
        Box::new(move |ctx: ActorContext| {
            let starts = starts.clone();
            Box::pin(async move {
                starts.fetch_add(1, Ordering::SeqCst);
                tokio::select! {
                    _ = ctx.cancel.cancelled() => Ok(()),
                    _ = tokio::time::sleep(after) => Err("link dropped".into()),
                }
            })
        })
    }

    fn idle() -> ActorFactory {
        Box::new(|ctx: ActorContext| {
            Box::pin(async move {
                ctx.cancel.cancelled().await;
                Ok(())
            })
        })
    }

    #[tokio::test(start_paused = true)]
    async fn a_failing_actor_is_stopped_then_restarted_with_doubling_backoff() {
        let (mut sup, journal, counters) = setup(&section(100));
        let starts = Arc::new(AtomicU32::new(0));
        sup.add_child("flaky", failing(Duration::from_secs(1), starts.clone()));
        sup.add_child("steady", idle());
        let shutdown = CancellationToken::new();
        let stopper = shutdown.clone();
        tokio::spawn(async move {
            tokio::time::sleep(Duration::from_millis(4_500)).await;
            stopper.cancel();
        });
        let outcome = sup.run(shutdown).await;
        assert_eq!(outcome.end, End::Shutdown);
        assert!(outcome.robot_stopped);
        // Fails at 1.0, restarts at 1.1; fails 2.1, restarts 2.3; fails 3.3, restarts 3.7.
        let started: Vec<(u32, Duration)> = journal
            .entries()
            .iter()
            .filter_map(|e| match &e.event {
                RuntimeEvent::ActorStarted { actor, generation } if actor == "flaky" => {
                    Some((*generation, e.at))
                }
                _ => None,
            })
            .collect();
        let ms = |m| Duration::from_millis(m);
        assert_eq!(
            started,
            vec![(0, ms(0)), (1, ms(1_100)), (2, ms(2_300)), (3, ms(3_700))]
        );
        assert_eq!(starts.load(Ordering::SeqCst), 4);
        assert_eq!(outcome.restarts["flaky"], 3);
        assert_eq!(outcome.restarts["steady"], 0);
        // Every restart was preceded by a stop; plus the final one.
        let entries = journal.entries();
        for generation in 1..=3 {
            let start = entries
                .iter()
                .position(|e| {
                    e.event
                        == RuntimeEvent::ActorStarted {
                            actor: "flaky".into(),
                            generation,
                        }
                })
                .expect("restart journaled");
            assert!(
                matches!(
                    &entries[start - 1].event,
                    RuntimeEvent::RobotStopped {
                        reason: StopReason::ActorFailed { actor }
                    } if actor == "flaky"
                ),
                "before generation {generation}: {:?}",
                entries[start - 1]
            );
        }
        assert_eq!(counters.snapshot().stops, 4);
    }

    #[tokio::test(start_paused = true)]
    async fn exceeding_the_intensity_escalates_and_stops_the_robot() {
        let (mut sup, journal, _) = setup(&section(2));
        sup.add_child("flaky", failing(Duration::from_millis(10), Arc::default()));
        let outcome = sup.run(CancellationToken::new()).await;
        assert_eq!(
            outcome.end,
            End::Escalated {
                actor: "flaky".into(),
                restarts_in_window: 3
            }
        );
        let events: Vec<RuntimeEvent> = journal.entries().into_iter().map(|e| e.event).collect();
        assert_eq!(
            events.last(),
            Some(&RuntimeEvent::RobotStopped {
                reason: StopReason::Escalation
            })
        );
        assert!(events.contains(&RuntimeEvent::Escalated {
            actor: "flaky".into()
        }));
    }

    #[tokio::test(start_paused = true)]
    async fn temporary_children_stay_down_and_transient_ones_finish() {
        let mut s = section(5);
        s.policy.insert("once".into(), RestartPolicy::Temporary);
        s.policy.insert("done".into(), RestartPolicy::Transient);
        let (mut sup, _, _) = setup(&s);
        let starts = Arc::new(AtomicU32::new(0));
        sup.add_child("once", failing(Duration::from_millis(10), starts.clone()));
        sup.add_child("done", Box::new(|_| Box::pin(async { Ok(()) })));
        let shutdown = CancellationToken::new();
        let stopper = shutdown.clone();
        tokio::spawn(async move {
            tokio::time::sleep(Duration::from_secs(2)).await;
            stopper.cancel();
        });
        let outcome = sup.run(shutdown).await;
        assert_eq!(outcome.end, End::Shutdown);
        assert_eq!(starts.load(Ordering::SeqCst), 1);
        assert_eq!(outcome.restarts["once"], 0);
        assert_eq!(outcome.restarts["done"], 0);
    }

    #[tokio::test(start_paused = true)]
    async fn an_injected_panic_takes_the_failure_path() {
        let (mut sup, journal, _) = setup(&section(5));
        sup.add_child("victim", idle());
        let sup = sup.with_faults(FaultPlan::new(["victim@2.5".parse().expect("valid")]));
        let shutdown = CancellationToken::new();
        let stopper = shutdown.clone();
        tokio::spawn(async move {
            tokio::time::sleep(Duration::from_secs(5)).await;
            stopper.cancel();
        });
        let outcome = sup.run(shutdown).await;
        assert_eq!(outcome.restarts["victim"], 1);
        let exited = journal
            .entries()
            .into_iter()
            .find(|e| matches!(e.event, RuntimeEvent::ActorExited { .. }))
            .expect("the panic was noticed");
        assert_eq!(exited.at, Duration::from_millis(2_500));
        assert!(
            matches!(&exited.event, RuntimeEvent::ActorExited { exit, .. } if exit.contains("injected panic")),
            "{exited:?}"
        );
    }

    #[tokio::test(start_paused = true)]
    async fn mode_causes_drive_the_published_mode() {
        let (sup, _, _) = setup(&section(5));
        let mut mode = sup.mode();
        let causes = sup.mode_causes();
        let shutdown = CancellationToken::new();
        let run = tokio::spawn(sup.run(shutdown.clone()));
        assert_eq!(mode.current(), Mode::Exploring);
        causes
            .send(ModeCause::Incoherency { at: (0.0, 0.0) })
            .await
            .expect("open");
        let now = mode.changed().await.expect("published");
        assert_eq!(now, Mode::ModellingObstacle);
        causes
            .send(ModeCause::ObstacleModelled)
            .await
            .expect("open");
        let now = mode.changed().await.expect("published");
        assert_eq!(now, Mode::Exploring);
        shutdown.cancel();
        assert_eq!(run.await.expect("no panic").end, End::Shutdown);
    }
}
