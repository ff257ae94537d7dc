//! The thin async shell around [`Simulator`]: a [`RobotDriver`] whose
//! physics follows the tokio clock.
//!
//! On every call the driver first integrates the physics up to
//! `tokio::time::Instant::now()` (elapsed since the driver was built). In a
//! paused-time runtime tokio jumps the clock whenever every task is idle, so
//! the same actor code runs as fast as the CPU allows; in a real-time
//! runtime the robot moves in real time.
//!
//! Ground truth never crosses the [`RobotDriver`] interface. It goes out
//! only through the [`GroundTruthProbe`] returned beside the driver, which
//! the runtime keeps for reports and pictures and never hands to actors.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use cogmap_config::schema::SimSection;
use cogmap_config::{Config, Pose, RobotFile, RobotModel};

use crate::World;

use super::simulator::Simulator;
use cogmap_robot::{BoxFuture, DriverError, RobotDriver, SensorFrame, VelocityCmd};

/// Simulated time between two recorded trajectory samples, at first.
pub const TRAJECTORY_SPACING: Duration = Duration::from_millis(100);

/// The most trajectory samples kept. A daemon runs for days: past this the
/// trajectory is thinned to every other sample and the spacing doubles, so
/// memory stays bounded while the picture still shows the whole path.
pub const MAX_TRAJECTORY_SAMPLES: usize = 20_000;

/// What the probe holds: the truth as of the driver's last call.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GroundTruth {
    /// Simulated time of the last update.
    pub t: Duration,
    /// The true pose.
    pub pose: Pose,
    /// The pose odometry believed at the same time (to measure drift).
    pub odometry: Pose,
    /// Metres truly travelled.
    pub distance: f64,
    /// Contacts with walls or obstacles so far.
    pub collisions: u64,
    /// True poses, at most one every `trajectory_spacing`, for pictures.
    pub trajectory: Vec<(Duration, Pose)>,
    /// The current sample spacing: [`TRAJECTORY_SPACING`], doubled each
    /// time the trajectory is thinned.
    pub trajectory_spacing: Duration,
}

impl GroundTruth {
    /// Appends a trajectory sample when one is due, thinning past
    /// [`MAX_TRAJECTORY_SAMPLES`].
    fn record_trajectory(&mut self) {
        let spacing = self.trajectory_spacing.max(TRAJECTORY_SPACING);
        let due = self
            .trajectory
            .last()
            .is_none_or(|&(last, _)| self.t >= last + spacing);
        if !due {
            return;
        }
        self.trajectory.push((self.t, self.pose));
        if self.trajectory.len() > MAX_TRAJECTORY_SAMPLES {
            let mut i = 0;
            self.trajectory.retain(|_| {
                i += 1;
                i % 2 == 1
            });
            self.trajectory_spacing = spacing * 2;
        }
    }
}

/// The evaluation-only view of a simulated robot's truth. Cheap to clone.
#[derive(Debug, Clone)]
pub struct GroundTruthProbe {
    truth: Arc<Mutex<GroundTruth>>,
    world: Arc<World>,
}

impl GroundTruthProbe {
    fn lock(&self) -> MutexGuard<'_, GroundTruth> {
        // A panic elsewhere while holding the lock leaves plain data behind:
        // still readable.
        self.truth.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The true world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The true pose as of the driver's last call.
    pub fn pose(&self) -> Pose {
        self.lock().pose
    }

    /// The pose odometry believes (raw encoders), at the same time as [`GroundTruthProbe::pose`].
    pub fn odometry(&self) -> Pose {
        self.lock().odometry
    }

    /// Metres truly travelled.
    pub fn distance(&self) -> f64 {
        self.lock().distance
    }

    /// Contacts with walls or obstacles so far.
    pub fn collisions(&self) -> u64 {
        self.lock().collisions
    }

    /// The recorded true trajectory.
    pub fn trajectory(&self) -> Vec<(Duration, Pose)> {
        self.lock().trajectory.clone()
    }

    /// Everything at once.
    pub fn snapshot(&self) -> GroundTruth {
        self.lock().clone()
    }
}

/// A simulated robot behind the [`RobotDriver`] interface.
#[derive(Debug)]
pub struct SimDriver {
    sim: Simulator,
    /// The tokio instant that is simulated time zero.
    start: tokio::time::Instant,
    probe: GroundTruthProbe,
}

impl SimDriver {
    /// A driver for the robot of `robot` in `world` with the simulator settings `sim`,
    /// and the ground-truth probe that goes with it. Simulated time zero is
    /// the tokio clock's now.
    pub fn new(
        robot: RobotFile,
        world: World,
        sim: &SimSection,
    ) -> Result<(SimDriver, GroundTruthProbe), DriverError> {
        let probe = GroundTruthProbe {
            truth: Arc::new(Mutex::new(GroundTruth::default())),
            world: Arc::new(world.clone()),
        };
        let mut driver = SimDriver {
            sim: Simulator::new(robot, world, sim)?,
            start: tokio::time::Instant::now(),
            probe: probe.clone(),
        };
        driver.publish();
        Ok((driver, probe))
    }

    /// Integrates the physics to the tokio clock's now; returns that time.
    fn sync(&mut self) -> Duration {
        let t = tokio::time::Instant::now().saturating_duration_since(self.start);
        self.sim.advance_to(t);
        self.publish();
        t
    }

    fn publish(&mut self) {
        let mut truth = self.probe.lock();
        truth.t = self.sim.time();
        truth.pose = self.sim.true_pose();
        truth.odometry = self.sim.odometry();
        truth.distance = self.sim.distance_travelled();
        truth.collisions = self.sim.collisions();
        truth.record_trajectory();
    }
}

impl RobotDriver for SimDriver {
    fn model(&self) -> &RobotModel {
        self.sim.model()
    }

    fn read_frame(&mut self) -> BoxFuture<'_, Result<SensorFrame, DriverError>> {
        let t = self.sync();
        let frame = self.sim.sense(t);
        Box::pin(async move { Ok(frame) })
    }

    fn command(&mut self, cmd: VelocityCmd) -> BoxFuture<'_, Result<(), DriverError>> {
        self.sync();
        self.sim.set_command(cmd);
        Box::pin(async { Ok(()) })
    }
}

/// Opens the simulator driver of a configuration: `robot` and `world` as
/// resolved from `config.robot.model` and `config.sim.world`, the rest from
/// `config.sim`.
pub fn open_sim(
    config: &Config,
    robot: RobotFile,
    world: World,
) -> Result<(SimDriver, GroundTruthProbe), DriverError> {
    SimDriver::new(robot, world, &config.sim)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_trajectory_stays_bounded_and_spans_the_whole_run() {
        let mut truth = GroundTruth::default();
        let steps = 5 * MAX_TRAJECTORY_SAMPLES as u64;
        for i in 0..=steps {
            truth.t = TRAJECTORY_SPACING * i as u32;
            truth.pose = Pose::new(i as f64, 0.0, 0.0);
            truth.record_trajectory();
        }
        assert!(truth.trajectory.len() <= MAX_TRAJECTORY_SAMPLES);
        assert!(truth.trajectory.len() > MAX_TRAJECTORY_SAMPLES / 4);
        assert_eq!(truth.trajectory[0].0, Duration::ZERO, "the start is kept");
        let last = truth.trajectory.last().expect("samples").0;
        assert!(last >= TRAJECTORY_SPACING * (steps as u32) - truth.trajectory_spacing);
        assert!(truth.trajectory_spacing > TRAJECTORY_SPACING);
    }
}
