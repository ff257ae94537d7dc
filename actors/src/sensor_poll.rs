//! The sensor-poll actor (docs/architecture.md §2): reads the driver at the configured
//! rate and publishes every [`SensorFrame`] on a `broadcast` channel, so
//! that motion, interpret and map-update each get every frame without the
//! driver being read more than once per period.
//!
//! There is no algorithm here, only timing and one transform: every frame's
//! odometry is moved into the map frame with the latest [`PoseCorrection`]
//! (boundary-follow's measured heading drift) before it is published. The
//! shell is [`run`], which the supervisor restarts with the same broadcast
//! sender and correction watch.
//! [`poll_period`] turns the configured rate into a period.

use std::time::Duration;

use tokio::sync::broadcast;
use tokio_util::sync::CancellationToken;

use crate::msg::{DriverHandle, HandleError, PoseCorrection, SensorFrame};
use tokio::sync::watch;

/// Why sensor-poll ended.
#[derive(Debug, thiserror::Error)]
pub enum SensorPollError {
    /// Reading the robot failed (the link dropped, a bad reply).
    #[error("sensor-poll could not read the robot: {0}")]
    Driver(#[from] HandleError),
}

/// The period of a rate in Hz. The config loader has already refused rates
/// out of range; a bad value here (non-positive, or so small that the period
/// overflows a `Duration`) falls back to 10 Hz rather than panicking.
pub fn poll_period(rate_hz: f64) -> Duration {
    if rate_hz.is_finite() && rate_hz > 0.0 {
        Duration::try_from_secs_f64(1.0 / rate_hz).unwrap_or(Duration::from_millis(100))
    } else {
        Duration::from_millis(100)
    }
}

/// The sensor-poll actor's shell: reads a frame every `period`, moves its
/// odometry into the map frame with the latest `correction`, and broadcasts
/// it, until `cancel` fires or the driver fails.
pub async fn run(
    driver: DriverHandle,
    period: Duration,
    frames: broadcast::Sender<SensorFrame>,
    correction: watch::Receiver<PoseCorrection>,
    cancel: CancellationToken,
) -> Result<(), SensorPollError> {
    let mut ticks = tokio::time::interval(period);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    tracing::info!(period_ms = period.as_millis() as u64, "sensor-poll started");
    loop {
        tokio::select! {
            biased;
            _ = cancel.cancelled() => return Ok(()),
            _ = ticks.tick() => {
                let mut frame = driver.read_frame().await?;
                frame.odometry = correction.borrow().apply(frame.odometry);
                // No subscriber yet (or none left) is not an error: frames are
                // a live stream, not a queue.
                let _ = frames.send(frame);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::DriverRequest;
    use cogmap_config::Pose;
    use tokio::sync::mpsc;

    #[test]
    fn period_from_rate() {
        assert_eq!(poll_period(10.0), Duration::from_millis(100));
        assert_eq!(poll_period(0.0), Duration::from_millis(100));
        assert_eq!(poll_period(50.0), Duration::from_millis(20));
        assert_eq!(poll_period(1e-300), Duration::from_millis(100));
    }

    /// A stand-in for the driver actor that answers every read with a frame
    /// stamped with the (paused) time of the read.
    async fn fake_driver(mut requests: mpsc::Receiver<DriverRequest>) {
        let start = tokio::time::Instant::now();
        while let Some(request) = requests.recv().await {
            if let DriverRequest::ReadFrame(reply) = request {
                let _ = reply.send(Ok(SensorFrame {
                    t: start.elapsed(),
                    odometry: Pose::default(),
                    readings: vec![],
                    bumps: vec![],
                }));
            }
        }
    }

    #[tokio::test(start_paused = true)]
    async fn publishes_one_frame_per_period_until_cancelled() {
        let (tx, rx) = mpsc::channel(4);
        tokio::spawn(fake_driver(rx));
        let (frames, mut sub) = broadcast::channel(16);
        let cancel = CancellationToken::new();
        let (_correct, correction) = watch::channel(PoseCorrection::default());
        let actor = tokio::spawn(run(
            DriverHandle::new(tx),
            Duration::from_millis(100),
            frames,
            correction,
            cancel.clone(),
        ));
        let mut stamps = Vec::new();
        for _ in 0..4 {
            stamps.push(sub.recv().await.expect("a frame").t);
        }
        assert_eq!(
            stamps,
            [0, 100, 200, 300].map(Duration::from_millis).to_vec()
        );
        cancel.cancel();
        let result = actor.await.expect("no panic");
        assert!(result.is_ok());
    }
}
