//! Fault injection for tests and demonstrations (`cogmap sim --inject-panic
//! ACTOR@SIM_SECONDS`, `cogmap run --inject-stall ACTOR@SECONDS`): a shared
//! schedule of panics (or stalls) that the supervisor arms into each
//! generation of an actor's task.
//!
//! A stall freezes the actor: from that time on its task is never polled
//! again (it keeps its channel ends, as a deadlocked actor would), so only
//! the service watchdog notices it (`crate::service`); a cancelled stalled
//! task is aborted after the supervisor's drain timeout.
//!
//! The panic happens inside the actor's own task, so it takes the real
//! failure path: tokio catches it, the supervisor sees a `JoinError`, stops
//! the robot and restarts the actor. Each scheduled panic fires once; one
//! that falls while the actor is down (in its backoff) fires as soon as the
//! next generation starts, so several injections close together exercise the
//! restart intensity.

use std::collections::{BTreeMap, VecDeque};
use std::str::FromStr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// One scheduled panic: `actor@seconds`.
#[derive(Debug, Clone, PartialEq)]
pub struct Injection {
    /// The actor to panic.
    pub actor: String,
    /// When, in (simulated) seconds since the run began.
    pub at: Duration,
}

/// Why an `ACTOR@SECONDS` argument is malformed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{given:?}: {problem} (expected ACTOR@SECONDS, e.g. motion@5.0)")]
pub struct InjectionParseError {
    /// The argument as given.
    given: String,
    /// What is wrong with it.
    problem: &'static str,
}

impl FromStr for Injection {
    type Err = InjectionParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = |problem| InjectionParseError {
            given: s.to_string(),
            problem,
        };
        let (actor, at) = s.split_once('@').ok_or_else(|| err("no '@'"))?;
        if actor.is_empty() {
            return Err(err("no actor name"));
        }
        let seconds: f64 = at
            .trim()
            .parse()
            .map_err(|_| err("the time is not a number"))?;
        let at = Duration::try_from_secs_f64(seconds)
            .map_err(|_| err("the time must be a finite number of seconds >= 0"))?;
        Ok(Injection {
            actor: actor.to_string(),
            at,
        })
    }
}

/// The shared schedule: per actor, the pending panic times in order.
#[derive(Debug, Clone, Default)]
pub struct FaultPlan {
    /// Shared by every clone (one per armed generation), so a fired panic is gone for all.
    pending: Arc<Mutex<BTreeMap<String, VecDeque<Duration>>>>,
}

impl FaultPlan {
    /// A plan with these injections.
    pub fn new(injections: impl IntoIterator<Item = Injection>) -> Self {
        let mut pending: BTreeMap<String, Vec<Duration>> = BTreeMap::new();
        for i in injections {
            pending.entry(i.actor).or_default().push(i.at);
        }
        let pending = pending
            .into_iter()
            .map(|(actor, mut times)| {
                times.sort();
                (actor, times.into())
            })
            .collect();
        FaultPlan {
            pending: Arc::new(Mutex::new(pending)),
        }
    }

    /// The actor names that have injections (to check them against the real actors).
    pub fn actors(&self) -> Vec<String> {
        self.lock().keys().cloned().collect()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, BTreeMap<String, VecDeque<Duration>>> {
        // The map stays consistent even if a holder panicked.
        self.pending.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The next pending panic time of `actor`, if any.
    pub fn next(&self, actor: &str) -> Option<Duration> {
        self.lock().get(actor).and_then(|q| q.front().copied())
    }

    /// Marks the next pending panic of `actor` as fired.
    pub fn fire(&self, actor: &str) {
        if let Some(q) = self.lock().get_mut(actor) {
            q.pop_front();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_actor_at_seconds() {
        let i: Injection = "motion@5.5".parse().expect("valid");
        assert_eq!(i.actor, "motion");
        assert_eq!(i.at, Duration::from_millis(5500));
        assert!("motion".parse::<Injection>().is_err());
        assert!("@5".parse::<Injection>().is_err());
        assert!("motion@soon".parse::<Injection>().is_err());
        assert!("motion@-1".parse::<Injection>().is_err());
    }

    #[test]
    fn fires_in_time_order_once_each() {
        let plan = FaultPlan::new([
            "motion@7".parse().expect("valid"),
            "motion@2".parse().expect("valid"),
            "sensor-poll@1".parse().expect("valid"),
        ]);
        assert_eq!(plan.actors(), ["motion", "sensor-poll"]);
        assert_eq!(plan.next("motion"), Some(Duration::from_secs(2)));
        plan.fire("motion");
        assert_eq!(plan.next("motion"), Some(Duration::from_secs(7)));
        plan.clone().fire("motion");
        assert_eq!(plan.next("motion"), None, "clones share the schedule");
        assert_eq!(plan.next("interpret"), None);
    }
}
