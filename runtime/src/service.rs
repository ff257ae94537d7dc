//! The daemon as a service: what it tells a systemd-style service manager
//! (through the `sd-notify` crate) and what it tells its log.
//!
//! - [`Notifier`]: `READY=1` (after the state directory is locked and
//!   checked, the driver opened and the first sensor frame published),
//!   `STATUS=` (mode, partitions, distance), `WATCHDOG=1`, `STOPPING=1`.
//!   Without `NOTIFY_SOCKET` every call does nothing; a failed send is
//!   logged once, never fatal.
//! - [`Liveness`]: the watchdog's rule. Every permanent actor's task
//!   records a beat each time it is polled (it is woken by a frame, a
//!   timer, a message: every actor that is on duty wakes at least once per
//!   sensor period). The watchdog pinger ([`spawn_watchdog`], a thread of
//!   its own, so that a blocked runtime stops the pings too) sends
//!   `WATCHDOG=1` every half `WATCHDOG_USEC` only while every on-duty
//!   actor has beaten within that half period ([`stalled`], a pure
//!   function). A stalled actor therefore stops the pings within one
//!   watchdog period, and the service manager restarts the daemon. An actor
//!   waiting out its restart backoff is not on duty (the supervisor is
//!   handling it), nor is one on call for a mode that is not current
//!   (boundary-follow idles while exploring: [`Duty::InMode`]).
//! - [`heartbeat`]: a task that waits for the first sensor frame (then
//!   `READY=1`), and every `log.status_interval_s` logs one info line —
//!   mode, partitions, free partitions, odometry distance, U_m, the last
//!   mode event — and sends it as `STATUS=`.

use std::collections::BTreeMap;
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use cogmap_actors::msg::{MapSnapshot, Mode, ModeReceiver, SensorFrame};
use sd_notify::NotifyState;
use tokio::sync::{broadcast, watch};
use tokio_util::sync::CancellationToken;

use crate::driver_actor::DriverCounters;

/// The short name of a mode, for logs and `STATUS=`.
pub fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Exploring => "exploring",
        Mode::ModellingObstacle => "modelling",
    }
}

/// Tells the service manager about the daemon (a no-op when disabled or
/// without `NOTIFY_SOCKET`).
#[derive(Debug, Clone, Default)]
pub struct Notifier {
    /// Whether to send at all (`cogmap run` does; batch runs do not).
    enabled: bool,
    /// Set after the first failed send, so a missing socket is logged once.
    failed: Arc<AtomicBool>,
}

impl Notifier {
    /// A notifier that sends when `NOTIFY_SOCKET` is set.
    pub fn from_env() -> Self {
        Notifier {
            enabled: std::env::var_os("NOTIFY_SOCKET").is_some(),
            failed: Arc::default(),
        }
    }

    /// A notifier that never sends.
    pub fn disabled() -> Self {
        Notifier::default()
    }

    /// Whether it sends.
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    fn send(&self, states: &[NotifyState<'_>]) {
        if !self.enabled {
            return;
        }
        if let Err(e) = sd_notify::notify(states) {
            if !self.failed.swap(true, Ordering::Relaxed) {
                tracing::warn!(error = %e, "could not notify the service manager");
            }
        }
    }

    /// `READY=1` with a status line.
    pub fn ready(&self, status: &str) {
        self.send(&[NotifyState::Ready, NotifyState::Status(status)]);
    }

    /// `STATUS=…`.
    pub fn status(&self, status: &str) {
        self.send(&[NotifyState::Status(status)]);
    }

    /// `WATCHDOG=1`.
    pub fn watchdog(&self) {
        self.send(&[NotifyState::Watchdog]);
    }

    /// `STOPPING=1`.
    pub fn stopping(&self) {
        self.send(&[NotifyState::Stopping]);
    }
}

/// When an actor must show life.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Duty {
    /// Always (it reads every frame or ticks a timer).
    Always,
    /// Only while the mode is this one (it idles in the others).
    InMode(Mode),
}

/// Where a watched actor is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum LifeState {
    /// Not started yet, or waiting out a restart backoff: not on duty.
    Waiting = 0,
    /// Its generation runs: on duty.
    Running = 1,
}

/// One watched actor's beats (written by its task, read by the pinger).
#[derive(Debug)]
pub struct ActorLife {
    /// The actor's name.
    name: String,
    /// When it must show life.
    duty: Duty,
    /// The last beat, ms since the board's epoch.
    last_ms: AtomicU64,
    /// A [`LifeState`].
    state: AtomicU8,
    /// The board's epoch.
    epoch: Instant,
}

impl ActorLife {
    /// Records a beat now.
    pub fn beat(&self) {
        let ms = self.epoch.elapsed().as_millis() as u64;
        self.last_ms.store(ms, Ordering::Relaxed);
    }

    /// The generation runs from now on.
    pub fn running(&self) {
        self.beat();
        self.state
            .store(LifeState::Running as u8, Ordering::Relaxed);
    }

    /// The actor is down, waiting for its restart.
    pub fn waiting(&self) {
        self.state
            .store(LifeState::Waiting as u8, Ordering::Relaxed);
    }

    fn view(&self) -> LifeView {
        LifeView {
            name: self.name.clone(),
            duty: self.duty,
            running: self.state.load(Ordering::Relaxed) == LifeState::Running as u8,
            last_ms: self.last_ms.load(Ordering::Relaxed),
        }
    }
}

/// What the rule sees of one actor.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LifeView {
    /// The actor.
    pub name: String,
    /// When it must show life.
    pub duty: Duty,
    /// Whether a generation runs (not waiting out a backoff).
    pub running: bool,
    /// Its last beat, ms since the epoch.
    pub last_ms: u64,
}

/// The actors that stalled: on duty, running, and without a beat for more
/// than `window_ms` (at `now_ms`; the mode is `mode`, current since
/// `mode_since_ms`). An actor on call for a mode is judged from the later
/// of its last beat and the mode's start.
pub fn stalled(
    lives: &[LifeView],
    now_ms: u64,
    window_ms: u64,
    mode: Mode,
    mode_since_ms: u64,
) -> Vec<(String, u64)> {
    lives
        .iter()
        .filter(|l| l.running)
        .filter_map(|l| {
            let since = match l.duty {
                Duty::Always => l.last_ms,
                Duty::InMode(m) if m == mode => l.last_ms.max(mode_since_ms),
                Duty::InMode(_) => return None,
            };
            let silent = now_ms.saturating_sub(since);
            (silent > window_ms).then(|| (l.name.clone(), silent))
        })
        .collect()
}

/// The watched actors (the supervisor's permanent children).
#[derive(Debug)]
pub struct Liveness {
    /// Real time: the watchdog is the service manager's, in real seconds.
    epoch: Instant,
    /// By name.
    actors: Mutex<BTreeMap<String, Arc<ActorLife>>>,
    /// Duties set before the actors are registered.
    duties: Mutex<BTreeMap<String, Duty>>,
}

impl Default for Liveness {
    fn default() -> Self {
        Liveness {
            epoch: Instant::now(),
            actors: Mutex::default(),
            duties: Mutex::default(),
        }
    }
}

impl Liveness {
    /// Says when `actor` must show life (default [`Duty::Always`]).
    pub fn set_duty(&self, actor: &str, duty: Duty) {
        if let Ok(mut d) = self.duties.lock() {
            d.insert(actor.to_string(), duty);
        }
    }

    /// Watches `actor` (waiting until its first generation runs).
    pub fn register(&self, actor: &str) -> Arc<ActorLife> {
        let duty = self
            .duties
            .lock()
            .ok()
            .and_then(|d| d.get(actor).copied())
            .unwrap_or(Duty::Always);
        let life = Arc::new(ActorLife {
            name: actor.to_string(),
            duty,
            last_ms: AtomicU64::new(0),
            state: AtomicU8::new(LifeState::Waiting as u8),
            epoch: self.epoch,
        });
        if let Ok(mut a) = self.actors.lock() {
            a.insert(actor.to_string(), life.clone());
        }
        life
    }

    /// ms since the epoch.
    pub fn now_ms(&self) -> u64 {
        self.epoch.elapsed().as_millis() as u64
    }

    /// Every watched actor, as the rule sees it.
    pub fn views(&self) -> Vec<LifeView> {
        self.actors
            .lock()
            .map(|a| a.values().map(|l| l.view()).collect())
            .unwrap_or_default()
    }
}

/// An actor generation's future that beats each time it is polled.
pub struct Beating<F> {
    /// The generation.
    inner: F,
    /// Where the beats go.
    life: Arc<ActorLife>,
}

impl<F> Beating<F> {
    /// Wraps `inner`.
    pub fn new(inner: F, life: Arc<ActorLife>) -> Self {
        Beating { inner, life }
    }
}

impl<F: Future + Unpin> Future for Beating<F> {
    type Output = F::Output;

    fn poll(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        self.life.beat();
        Pin::new(&mut self.inner).poll(cx)
    }
}

/// Stops the watchdog pinger when dropped.
#[derive(Debug)]
pub struct WatchdogGuard {
    /// Dropping it wakes and ends the thread.
    _stop: std::sync::mpsc::Sender<()>,
}

/// Starts the watchdog pinger for a `period` (`WATCHDOG_USEC`): every half
/// period it applies [`stalled`] with a window of half the period, and
/// sends `WATCHDOG=1` only when no actor stalled. Runs until the guard drops.
pub fn spawn_watchdog(
    period: Duration,
    liveness: Arc<Liveness>,
    mode: ModeReceiver,
    notifier: Notifier,
) -> std::io::Result<WatchdogGuard> {
    let (stop, stopped) = std::sync::mpsc::channel::<()>();
    let interval = (period / 2).max(Duration::from_millis(1));
    let window_ms = interval.as_millis() as u64;
    tracing::info!(
        watchdog_ms = period.as_millis() as u64,
        ping_ms = interval.as_millis() as u64,
        "service watchdog enabled: pings while every actor on duty shows life"
    );
    std::thread::Builder::new()
        .name("cogmap-watchdog".into())
        .spawn(move || {
            let mut current = mode.current();
            let mut since = liveness.now_ms();
            let mut withheld = false;
            loop {
                let now = liveness.now_ms();
                let m = mode.current();
                if m != current {
                    current = m;
                    since = now;
                }
                let late = stalled(&liveness.views(), now, window_ms, current, since);
                if late.is_empty() {
                    if withheld {
                        tracing::info!("every actor shows life again: watchdog pings resumed");
                        withheld = false;
                    }
                    notifier.watchdog();
                } else if !withheld {
                    withheld = true;
                    let names: Vec<String> = late
                        .iter()
                        .map(|(name, ms)| format!("{name} ({ms} ms)"))
                        .collect();
                    tracing::error!(
                        stalled = %names.join(", "),
                        window_ms,
                        "an actor shows no life: withholding the watchdog ping so that the service manager restarts the daemon"
                    );
                }
                match stopped.recv_timeout(interval) {
                    Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                    _ => break,
                }
            }
        })?;
    Ok(WatchdogGuard { _stop: stop })
}

/// The last mode event (a cause from map-update or boundary-follow), for the heartbeat.
#[derive(Debug, Clone, Default)]
pub struct LastEvent(Arc<Mutex<Option<(Duration, String)>>>);

impl LastEvent {
    /// Records `what` at `at` (run time).
    pub fn set(&self, at: Duration, what: String) {
        if let Ok(mut e) = self.0.lock() {
            *e = Some((at, what));
        }
    }

    /// `"<what> at <t> s"`, or `"none"`.
    pub fn text(&self) -> String {
        match self.0.lock().ok().and_then(|e| e.clone()) {
            Some((at, what)) => format!("{what} at {:.1} s", at.as_secs_f64()),
            None => "none".into(),
        }
    }
}

/// What the heartbeat reads.
pub struct HeartbeatInputs {
    /// The mode.
    pub mode: ModeReceiver,
    /// The latest map.
    pub snapshots: watch::Receiver<Option<MapSnapshot>>,
    /// Odometry distance.
    pub driver: Arc<DriverCounters>,
    /// U_m after each target selection.
    pub utility: Arc<Mutex<Vec<[f64; 2]>>>,
    /// The last mode event.
    pub last_event: LastEvent,
    /// `log.status_interval_s`.
    pub interval: Duration,
    /// The watchdog to start after `READY=1`: `WATCHDOG_USEC`'s period and
    /// the actors' beats (None: no watchdog).
    pub watchdog: Option<(Duration, Arc<Liveness>)>,
}

/// One heartbeat's figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    /// The mode.
    pub mode: Mode,
    /// Partitions in the map.
    pub partitions: usize,
    /// Free partitions.
    pub free_partitions: usize,
    /// Odometry distance travelled this run, metres.
    pub distance_m: f64,
    /// The latest U_m (None before the first target selection).
    pub u_m: Option<f64>,
}

impl Status {
    /// The `STATUS=` text.
    pub fn line(&self) -> String {
        format!(
            "{}, {} partitions ({} free), {:.2} m travelled",
            mode_name(self.mode),
            self.partitions,
            self.free_partitions,
            self.distance_m
        )
    }
}

impl HeartbeatInputs {
    fn status(&self) -> Status {
        let (partitions, free_partitions) = self
            .snapshots
            .borrow()
            .as_ref()
            .map(|s| {
                (
                    s.partitioning.len(),
                    s.partitioning.free_partitions().count(),
                )
            })
            .unwrap_or((0, 0));
        Status {
            mode: self.mode.current(),
            partitions,
            free_partitions,
            distance_m: self.driver.odometry_distance(),
            u_m: self
                .utility
                .lock()
                .ok()
                .and_then(|c| c.last().map(|p| p[1])),
        }
    }
}

/// The heartbeat task: `READY=1` after the first sensor frame (on
/// `first_frame`, subscribed before the actors start so that it cannot be
/// missed), then the watchdog pinger if one is asked for, and every
/// `interval` a heartbeat line and `STATUS=`, until `stop` (which also
/// ends the pinger).
pub async fn heartbeat(
    mut first_frame: broadcast::Receiver<SensorFrame>,
    mut inputs: HeartbeatInputs,
    notifier: Notifier,
    stop: CancellationToken,
) {
    let first = tokio::select! {
        biased;
        _ = stop.cancelled() => return,
        first = first_frame.recv() => first,
    };
    // Lagged still means a frame came; Closed means none ever will.
    if matches!(first, Err(broadcast::error::RecvError::Closed)) {
        return;
    }
    // No subscriber any more: frames are never kept for the heartbeat.
    drop(first_frame);
    let status = inputs.status();
    if notifier.enabled() {
        tracing::info!(status = %status.line(), "first sensor frame: READY=1 sent to the service manager");
    }
    notifier.ready(&status.line());
    let _watchdog = match inputs.watchdog.take() {
        None => None,
        Some((period, liveness)) => {
            match spawn_watchdog(period, liveness, inputs.mode.clone(), notifier.clone()) {
                Ok(guard) => Some(guard),
                Err(e) => {
                    tracing::error!(error = %e, "cannot start the watchdog thread: no WATCHDOG=1 will be sent");
                    None
                }
            }
        }
    };
    let start = tokio::time::Instant::now();
    let mut ticks = tokio::time::interval_at(start + inputs.interval, inputs.interval);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            biased;
            _ = stop.cancelled() => return,
            _ = ticks.tick() => {}
        }
        let s = inputs.status();
        let u_m = s
            .u_m
            .map(|u| format!("{u:.3}"))
            .unwrap_or_else(|| "none".into());
        tracing::info!(
            mode = %mode_name(s.mode),
            partitions = s.partitions,
            free_partitions = s.free_partitions,
            distance_m = %format!("{:.2}", s.distance_m),
            u_m = %u_m,
            last_event = %inputs.last_event.text(),
            "heartbeat"
        );
        notifier.status(&s.line());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(name: &str, duty: Duty, running: bool, last_ms: u64) -> LifeView {
        LifeView {
            name: name.into(),
            duty,
            running,
            last_ms,
        }
    }

    #[test]
    fn an_actor_silent_for_longer_than_the_window_has_stalled() {
        let lives = [
            view("sensor-poll", Duty::Always, true, 990),
            view("motion", Duty::Always, true, 400),
        ];
        let late = stalled(&lives, 1_000, 500, Mode::Exploring, 0);
        assert_eq!(late, vec![("motion".to_string(), 600)]);
        assert!(stalled(&lives, 900, 500, Mode::Exploring, 0).is_empty());
    }

    #[test]
    fn an_actor_in_backoff_is_not_on_duty() {
        let lives = [view("motion", Duty::Always, false, 0)];
        assert!(stalled(&lives, 10_000, 500, Mode::Exploring, 0).is_empty());
    }

    #[test]
    fn an_actor_on_call_is_judged_only_in_its_mode_and_from_its_start() {
        let on_call = Duty::InMode(Mode::ModellingObstacle);
        let lives = [view("boundary-follow", on_call, true, 100)];
        // Idle while exploring, however long.
        assert!(stalled(&lives, 60_000, 500, Mode::Exploring, 0).is_empty());
        // Modelling since 59.8 s: still within the window.
        assert!(stalled(&lives, 60_000, 500, Mode::ModellingObstacle, 59_800).is_empty());
        // Modelling since 59 s without a beat: stalled.
        assert_eq!(
            stalled(&lives, 60_000, 500, Mode::ModellingObstacle, 59_000),
            vec![("boundary-follow".to_string(), 1_000)]
        );
    }

    #[test]
    fn beating_futures_record_their_polls() {
        let board = Liveness::default();
        let life = board.register("motion");
        assert!(!board.views()[0].running);
        life.running();
        assert!(board.views()[0].running);
        let mut fut = Beating::new(Box::pin(async { 7 }), life.clone());
        let mut cx = Context::from_waker(std::task::Waker::noop());
        assert_eq!(Pin::new(&mut fut).poll(&mut cx), Poll::Ready(7));
        assert_eq!(board.views()[0].name, "motion");
    }

    #[test]
    fn a_disabled_notifier_sends_nothing_and_the_status_reads_well() {
        Notifier::disabled().ready("x");
        let s = Status {
            mode: Mode::ModellingObstacle,
            partitions: 12,
            free_partitions: 8,
            distance_m: 6.084,
            u_m: Some(1.5),
        };
        assert_eq!(
            s.line(),
            "modelling, 12 partitions (8 free), 6.08 m travelled"
        );
    }
}
