//! The supervisor's restart bookkeeping as a pure, synchronous core
//! (docs/architecture.md §4, §8): restart policies, doubling backoff and the OTP-style
//! restart intensity, as data and plain functions of the time they are told.
//!
//! Time is a [`Duration`] since the supervisor started, so tests drive it
//! with fake instants; the async supervisor passes `Instant::now() - start`.

use std::collections::VecDeque;
use std::time::Duration;

use cogmap_config::schema::{RestartPolicy, SupervisorSection};

/// How an actor's task ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ExitKind {
    /// It returned `Ok(())`.
    Normal,
    /// It returned an error (shown in the log).
    Failed(String),
    /// It panicked (the panic message).
    Panicked(String),
}

impl ExitKind {
    /// Whether this is a failure (error or panic) rather than a normal exit.
    pub fn is_failure(&self) -> bool {
        !matches!(self, ExitKind::Normal)
    }
}

impl std::fmt::Display for ExitKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExitKind::Normal => f.write_str("exited normally"),
            ExitKind::Failed(e) => write!(f, "failed: {e}"),
            ExitKind::Panicked(p) => write!(f, "panicked: {p}"),
        }
    }
}

/// Backoff and intensity limits shared by every child.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RestartLimits {
    /// Delay before the first restart in a quiet period.
    pub backoff_initial: Duration,
    /// The delay doubles per restart in the window up to this cap.
    pub backoff_max: Duration,
    /// More than this many restarts of one child within `intensity_period` escalates.
    pub intensity_restarts: u32,
    /// The sliding window of the intensity limit.
    pub intensity_period: Duration,
}

impl RestartLimits {
    /// The limits of a `[supervisor]` section.
    pub fn from_section(s: &SupervisorSection) -> Self {
        RestartLimits {
            backoff_initial: Duration::from_millis(s.backoff_initial_ms),
            backoff_max: Duration::from_millis(s.backoff_max_ms.max(s.backoff_initial_ms)),
            intensity_restarts: s.intensity_restarts,
            intensity_period: Duration::try_from_secs_f64(s.intensity_period_s)
                .unwrap_or(Duration::from_secs(10)),
        }
    }

    /// The delay before a restart, given how many restarts already happened in the window.
    pub fn backoff(&self, restarts_in_window: u32) -> Duration {
        let factor = 2u32.saturating_pow(restarts_in_window.min(31));
        self.backoff_initial
            .saturating_mul(factor)
            .min(self.backoff_max)
    }
}

/// What the supervisor does about an ended child.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RestartDecision {
    /// Start generation `generation` after `backoff`.
    Restart {
        /// The new generation number (= restarts so far).
        generation: u32,
        /// How long to wait first.
        backoff: Duration,
    },
    /// The policy says this exit is final; the child stays down.
    LeaveDown,
    /// The restart intensity is exceeded: stop, persist, exit 70.
    Escalate {
        /// Restarts within the window, this one included.
        restarts_in_window: u32,
    },
}

/// One child's restart history.
#[derive(Debug, Clone)]
pub struct RestartBook {
    policy: RestartPolicy,
    limits: RestartLimits,
    /// Generation currently running (0 = never restarted).
    generation: u32,
    /// Times of the restarts inside the current intensity window.
    recent: VecDeque<Duration>,
}

impl RestartBook {
    /// A fresh history for a child with this policy.
    pub fn new(policy: RestartPolicy, limits: RestartLimits) -> Self {
        RestartBook {
            policy,
            limits,
            generation: 0,
            recent: VecDeque::new(),
        }
    }

    /// The running generation (number of restarts so far).
    pub fn generation(&self) -> u32 {
        self.generation
    }

    /// The child's policy.
    pub fn policy(&self) -> RestartPolicy {
        self.policy
    }

    /// Decides about an exit at `now` and records the restart if there is one.
    pub fn on_exit(&mut self, now: Duration, exit: &ExitKind) -> RestartDecision {
        let restart = match self.policy {
            RestartPolicy::Permanent => true,
            RestartPolicy::Transient => exit.is_failure(),
            RestartPolicy::Temporary => false,
        };
        if !restart {
            return RestartDecision::LeaveDown;
        }
        let window = self.limits.intensity_period;
        while let Some(&t) = self.recent.front() {
            if now.saturating_sub(t) >= window {
                self.recent.pop_front();
            } else {
                break;
            }
        }
        let before = self.recent.len() as u32;
        if before + 1 > self.limits.intensity_restarts {
            return RestartDecision::Escalate {
                restarts_in_window: before + 1,
            };
        }
        self.recent.push_back(now);
        self.generation += 1;
        RestartDecision::Restart {
            generation: self.generation,
            backoff: self.limits.backoff(before),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(restarts: u32) -> RestartLimits {
        RestartLimits {
            backoff_initial: Duration::from_millis(100),
            backoff_max: Duration::from_millis(1_000),
            intensity_restarts: restarts,
            intensity_period: Duration::from_secs(10),
        }
    }

    fn secs(s: f64) -> Duration {
        Duration::from_secs_f64(s)
    }

    fn panic() -> ExitKind {
        ExitKind::Panicked("boom".into())
    }

    #[test]
    fn backoff_doubles_and_caps() {
        let mut book = RestartBook::new(RestartPolicy::Permanent, limits(100));
        let backoffs: Vec<u64> = (0..6)
            .map(|i| match book.on_exit(secs(i as f64 * 0.01), &panic()) {
                RestartDecision::Restart {
                    backoff,
                    generation,
                } => {
                    assert_eq!(generation, i + 1);
                    backoff.as_millis() as u64
                }
                other => panic!("expected a restart, got {other:?}"),
            })
            .collect();
        assert_eq!(backoffs, [100, 200, 400, 800, 1000, 1000]);
    }

    #[test]
    fn backoff_resets_once_the_window_is_quiet() {
        let mut book = RestartBook::new(RestartPolicy::Permanent, limits(5));
        book.on_exit(secs(0.0), &panic());
        book.on_exit(secs(1.0), &panic());
        let later = book.on_exit(secs(30.0), &panic());
        assert_eq!(
            later,
            RestartDecision::Restart {
                generation: 3,
                backoff: Duration::from_millis(100)
            }
        );
    }

    #[test]
    fn more_than_r_restarts_within_t_escalates() {
        let mut book = RestartBook::new(RestartPolicy::Permanent, limits(3));
        for i in 0..3 {
            assert!(matches!(
                book.on_exit(secs(i as f64), &panic()),
                RestartDecision::Restart { .. }
            ));
        }
        assert_eq!(
            book.on_exit(secs(3.0), &panic()),
            RestartDecision::Escalate {
                restarts_in_window: 4
            }
        );
    }

    #[test]
    fn restarts_spread_wider_than_the_window_never_escalate() {
        let mut book = RestartBook::new(RestartPolicy::Permanent, limits(3));
        // One restart every 4 s: at most 3 fall in any 10 s window.
        for i in 0..20 {
            let d = book.on_exit(secs(i as f64 * 4.0), &panic());
            assert!(
                matches!(d, RestartDecision::Restart { .. }),
                "at {i}: {d:?}"
            );
        }
        assert_eq!(book.generation(), 20);
    }

    #[test]
    fn policies_decide_which_exits_restart() {
        let normal = ExitKind::Normal;
        let failed = ExitKind::Failed("link".into());
        let mut permanent = RestartBook::new(RestartPolicy::Permanent, limits(5));
        assert!(matches!(
            permanent.on_exit(secs(0.0), &normal),
            RestartDecision::Restart { .. }
        ));
        let mut transient = RestartBook::new(RestartPolicy::Transient, limits(5));
        assert_eq!(
            transient.on_exit(secs(0.0), &normal),
            RestartDecision::LeaveDown
        );
        assert!(matches!(
            transient.on_exit(secs(0.0), &failed),
            RestartDecision::Restart { .. }
        ));
        let mut temporary = RestartBook::new(RestartPolicy::Temporary, limits(5));
        assert_eq!(
            temporary.on_exit(secs(0.0), &panic()),
            RestartDecision::LeaveDown
        );
        assert_eq!(temporary.generation(), 0);
    }

    #[test]
    fn limits_from_the_config_section() {
        let l = RestartLimits::from_section(&SupervisorSection::default());
        assert_eq!(l.backoff_initial, Duration::from_millis(100));
        assert_eq!(l.backoff_max, Duration::from_millis(5_000));
        assert_eq!(l.intensity_restarts, 5);
        assert_eq!(l.intensity_period, Duration::from_secs(10));
    }
}
