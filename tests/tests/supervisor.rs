//! Supervision end to end, in-process, in paused time over the real
//! simulator: an injected panic takes the real failure path (tokio catches
//! it, the supervisor sees the `JoinError`), the robot is stopped BEFORE the
//! restart, the restart waits its backoff, the restarted actor drives again;
//! too many restarts escalate with the robot stopped and state persisted;
//! a dead sensor-poll trips the motion deadman.

use std::path::PathBuf;
use std::time::Duration;

use cogmap_actors::msg::StopReason;
use cogmap_config::Config;
use cogmap_runtime::commands::sim::{run_batch, BatchOptions, BatchRun};
use cogmap_runtime::journal::RuntimeEvent;
use cogmap_runtime::supervisor::End;

fn state_dir(tag: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("cogmap-it-supervisor-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn config(tag: &str) -> Config {
    let mut config = Config::default();
    config.sim.real_time = false;
    config.state.dir = state_dir(tag);
    config
}

async fn batch(config: &Config, seconds: u64, injections: &[&str]) -> BatchRun {
    let options = BatchOptions {
        duration: Duration::from_secs(seconds),
        inject_panic: injections
            .iter()
            .map(|s| s.parse().expect("a valid injection"))
            .collect(),
        ..BatchOptions::default()
    };
    run_batch(config, &options).await.expect("the run starts")
}

fn position(run: &BatchRun, wanted: &RuntimeEvent) -> usize {
    run.summary
        .journal
        .iter()
        .position(|e| &e.event == wanted)
        .unwrap_or_else(|| panic!("{wanted:?} not in the journal: {:#?}", run.summary.journal))
}

#[tokio::test(start_paused = true)]
async fn a_panic_in_motion_is_restarted_after_the_backoff_with_the_robot_stopped_first() {
    let config = config("restart");
    let run = batch(&config, 10, &["motion@5.0"]).await;
    assert_eq!(run.summary.end, End::Shutdown);
    assert_eq!(run.summary.restarts["motion"], 1);
    assert_eq!(run.summary.restarts["sensor-poll"], 0);
    assert_eq!(run.report.actor_restarts, 1);

    let exited = position(
        &run,
        &RuntimeEvent::ActorExited {
            actor: "motion".into(),
            generation: 0,
            exit: "panicked: injected panic in motion at 5.000 s".into(),
        },
    );
    let stopped = position(
        &run,
        &RuntimeEvent::RobotStopped {
            reason: StopReason::ActorFailed {
                actor: "motion".into(),
            },
        },
    );
    let restarted = position(
        &run,
        &RuntimeEvent::ActorStarted {
            actor: "motion".into(),
            generation: 1,
        },
    );
    assert!(
        exited < stopped && stopped < restarted,
        "order: {exited} {stopped} {restarted}"
    );
    let journal = &run.summary.journal;
    assert_eq!(journal[exited].at, Duration::from_secs(5));
    // The default backoff_initial is 100 ms.
    assert_eq!(journal[restarted].at, Duration::from_millis(5_100));
    // One stop for the failure, one at shutdown: the driver actor counted both.
    assert_eq!(run.summary.driver.stops, 2);

    // The restarted generation drives again: the robot moves after 6 s.
    let after: Vec<_> = run
        .truth
        .trajectory
        .iter()
        .filter(|(t, _)| *t >= Duration::from_secs(6))
        .map(|(_, p)| *p)
        .collect();
    let first = after.first().expect("samples after the restart");
    let last = after.last().expect("samples after the restart");
    assert!(
        first.distance_to(last) > 0.05,
        "the robot did not move after the restart: {first:?} → {last:?}"
    );
    assert_eq!(run.report.collisions, 0);
    let _ = std::fs::remove_dir_all(&config.state.dir);
}

#[tokio::test(start_paused = true)]
async fn exceeding_the_restart_intensity_escalates_stops_and_persists() {
    let mut config = config("escalate");
    config.supervisor.intensity_restarts = 2;
    let run = batch(&config, 30, &["motion@1.0", "motion@1.2", "motion@1.4"]).await;
    assert_eq!(
        run.summary.end,
        End::Escalated {
            actor: "motion".into(),
            restarts_in_window: 3
        }
    );
    assert!(run.report.escalated);
    // The run ended at the third panic, not after 30 s.
    assert_eq!(run.summary.run_time, Duration::from_millis(1_400));
    assert_eq!(run.report.sim_time_s, 1.4);
    let last = run.summary.journal.last().expect("events");
    assert_eq!(
        last.event,
        RuntimeEvent::RobotStopped {
            reason: StopReason::Escalation
        }
    );
    let session: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(config.state.dir.join("session.json")).expect("state persisted"),
    )
    .expect("json");
    assert_eq!(session["reason"], "escalation");
    assert_eq!(session["actor_restarts"]["motion"], 2);
    let err = run.summary.into_result().unwrap_err();
    assert_eq!(err.exit_code(), 70);
    let _ = std::fs::remove_dir_all(&config.state.dir);
}

#[tokio::test(start_paused = true)]
async fn without_frames_the_motion_deadman_stops_the_robot() {
    let mut config = config("deadman");
    // sensor-poll stays down for 3 s after its panic: motion runs on, frameless.
    config.supervisor.backoff_initial_ms = 3_000;
    let run = batch(&config, 8, &["sensor-poll@2.0"]).await;
    let failed = position(
        &run,
        &RuntimeEvent::RobotStopped {
            reason: StopReason::ActorFailed {
                actor: "sensor-poll".into(),
            },
        },
    );
    let deadman = position(
        &run,
        &RuntimeEvent::RobotStopped {
            reason: StopReason::Deadman,
        },
    );
    assert!(failed < deadman);
    let at = run.summary.journal[deadman].at;
    // Last frame at 1.9 s; 3 periods later (2.2 s) it is stale, noticed at the next tick.
    assert!(
        at > Duration::from_millis(2_200) && at <= Duration::from_millis(2_400),
        "deadman at {at:?}"
    );
    // The robot really stood still while frames were missing: the true pose
    // at the deadman stop equals the one at sensor-poll's first read after
    // its restart (5.0 s).
    let trajectory = &run.truth.trajectory;
    let at_stop = trajectory
        .iter()
        .rev()
        .find(|(t, _)| *t <= at)
        .expect("a sample at the stop")
        .1;
    let at_restart = trajectory
        .iter()
        .find(|(t, _)| *t >= Duration::from_secs(5))
        .expect("a sample after the restart")
        .1;
    assert!(
        at_stop.distance_to(&at_restart) < 1e-9,
        "{at_stop:?} → {at_restart:?}"
    );
    let _ = std::fs::remove_dir_all(&config.state.dir);
}
