//! The simulator's pure core: one robot in one world, stepped in fixed
//! physics steps, with the true pose beside the encoder odometry.
//!
//! [`Simulator`] owns the scene, the sensor suite, the drive and the one
//! seeded RNG every random draw of a run comes from (slip, sensor noise,
//! phantoms), so a seed gives the same run bit for bit. Time is whatever the
//! caller says: [`Simulator::advance`] integrates whole `step_ms` steps and
//! carries the remainder, so the async driver can follow a tokio clock,
//! paused or real, and tests can step it directly.
//!
//! Collisions: each step's true motion is probed every half body radius
//! along its arc (no tunnelling through thin obstacles, whatever `step_ms`)
//! and shortened by bisection on the step's fraction so that the body never
//! penetrates a solid; the robot stops at contact, and the bump switches
//! then read pressed.
//!
//! [`Simulator::true_pose`], [`Simulator::distance_travelled`] and
//! [`Simulator::collisions`] are ground truth for evaluation only; what a
//! robot would report goes out through [`Simulator::sense`].

use std::time::Duration;

use cogmap_config::schema::SimSection;
use cogmap_config::{Pose, RobotFile, RobotModel};

use crate::World;
use rand::SeedableRng;
use rand_pcg::Pcg64;

use super::kinematics::{integrate_arc, Drive};
use super::scene::Scene;
use super::sensors::SensorSuite;
use cogmap_robot::{DriverError, SensorFrame, VelocityCmd};

/// Bisection rounds to find the collision-free fraction of a blocked step:
/// 2⁻⁴⁰ of a step is far below a micrometre.
const CONTACT_BISECTION_ROUNDS: u32 = 40;

/// One simulated robot in one world.
#[derive(Debug, Clone)]
pub struct Simulator {
    model: RobotModel,
    world: World,
    scene: Scene,
    sensors: SensorSuite,
    drive: Drive,
    /// The one source of randomness of the run.
    rng: Pcg64,
    /// The physics step.
    step: Duration,
    /// Simulated time integrated so far (a whole number of steps).
    now: Duration,
    /// Time requested by `advance` but not yet a whole step.
    pending: Duration,
    true_pose: Pose,
    odometry: Pose,
    distance: f64,
    collisions: u64,
    /// Whether the last step was blocked: a collision counts once per contact.
    blocked: bool,
    command: VelocityCmd,
}

impl Simulator {
    /// A robot at the world's start pose, odometry at the same pose. The
    /// robot file's [`cogmap_config::SensorPhysics`] drive the sensor noise;
    /// frames carry only what its [`RobotModel`] describes.
    ///
    /// Fails when the step is zero, when the drive parameters or odometry
    /// errors are unusable, or when the body does not fit at the start pose.
    pub fn new(robot: RobotFile, world: World, sim: &SimSection) -> Result<Simulator, DriverError> {
        let RobotFile { model, physics } = robot;
        if sim.step_ms == 0 {
            return Err(DriverError::Config("sim.step_ms must be positive".into()));
        }
        let radius = model.body_radius;
        if !(radius.is_finite() && radius > 0.0) {
            return Err(DriverError::Config(format!(
                "robot {}: body_radius must be positive, got {radius}",
                model.name
            )));
        }
        let scene = Scene::new(&world);
        let start = world.start;
        let depth = scene.circle_penetration(start.x, start.y, radius);
        if depth > 0.0 {
            return Err(DriverError::Config(format!(
                "world {}: the start pose ({}, {}) puts the {} body (radius {radius} m) {depth:.4} m into a wall or obstacle",
                world.name, start.x, start.y, model.name
            )));
        }
        let drive = Drive::new(&model.drive, &sim.odometry, radius)?;
        Ok(Simulator {
            sensors: SensorSuite::new(&model, &physics),
            scene,
            drive,
            rng: Pcg64::seed_from_u64(sim.seed),
            step: Duration::from_millis(sim.step_ms),
            now: Duration::ZERO,
            pending: Duration::ZERO,
            true_pose: start,
            odometry: start,
            distance: 0.0,
            collisions: 0,
            blocked: false,
            command: VelocityCmd::STOP,
            model,
            world,
        })
    }

    /// Sets the velocity command; it holds until the next one.
    pub fn set_command(&mut self, cmd: VelocityCmd) {
        self.command = cmd;
        self.drive.set_command(cmd);
    }

    /// Sets the wheel speeds of a differential drive in command units, as
    /// a Khepera's `D,l,r`: limited by the hardware (±127 units), not by
    /// the model's `max_speed`. No effect on another drive. The recorded
    /// [`Simulator::command`] is the body velocity of those units.
    pub fn set_wheel_units(&mut self, left: i32, right: i32) {
        if let Drive::Differential(d) = &mut self.drive {
            d.set_wheel_units(left, right);
            let (l, r) = d.wheel_units();
            let unit = self.model.drive.speed_unit;
            let base = self.model.drive.wheel_base;
            let (l, r) = (f64::from(l) * unit, f64::from(r) * unit);
            self.command = VelocityCmd {
                v: 0.5 * (l + r),
                omega: if base > 0.0 { (r - l) / base } else { 0.0 },
            };
        }
    }

    /// The last command given.
    pub fn command(&self) -> VelocityCmd {
        self.command
    }

    /// Integrates `dt` more of simulated time in whole physics steps; a
    /// remainder shorter than a step waits for the next call.
    pub fn advance(&mut self, dt: Duration) {
        self.pending += dt;
        while self.pending >= self.step {
            self.pending -= self.step;
            self.physics_step();
        }
    }

    /// Integrates up to the simulated time `t` (no-op if it is not later).
    pub fn advance_to(&mut self, t: Duration) {
        let requested = self.now + self.pending;
        if t > requested {
            self.advance(t - requested);
        }
    }

    fn physics_step(&mut self) {
        let dt = self.step.as_secs_f64();
        let planned = self.drive.plan(dt, &mut self.rng);
        let r = self.model.body_radius;
        let collides = |p: Pose| self.scene.circle_collides(p.x, p.y, r);
        // Probe the arc every half radius so that no long step tunnels
        // through a thin obstacle, then bisect inside the first blocked piece.
        let pieces = (planned.ds.abs() / (0.5 * r)).ceil().clamp(1.0, 1e6) as u32;
        let mut fraction = 1.0;
        for k in 1..=pieces {
            let end = k as f64 / pieces as f64;
            if collides(integrate_arc(self.true_pose, planned.scaled(end))) {
                let (mut free, mut blocked) = ((k - 1) as f64 / pieces as f64, end);
                for _ in 0..CONTACT_BISECTION_ROUNDS {
                    let mid = 0.5 * (free + blocked);
                    if collides(integrate_arc(self.true_pose, planned.scaled(mid))) {
                        blocked = mid;
                    } else {
                        free = mid;
                    }
                }
                fraction = free;
                break;
            }
        }
        let actual = planned.scaled(fraction);
        self.true_pose = integrate_arc(self.true_pose, actual);
        self.distance += actual.ds.abs();
        let odometry = self.drive.commit(fraction);
        self.odometry = integrate_arc(self.odometry, odometry);
        let blocked = fraction < 1.0;
        if blocked && !self.blocked {
            self.collisions += 1;
        }
        self.blocked = blocked;
        self.now += self.step;
    }

    /// Reads every sensor at the true pose and the encoders, as a robot
    /// would report them at time `t`.
    pub fn sense(&mut self, t: Duration) -> SensorFrame {
        let (readings, bumps) = self
            .sensors
            .read(&self.scene, self.true_pose, &mut self.rng);
        SensorFrame {
            t,
            odometry: self.odometry,
            readings,
            bumps,
        }
    }

    /// The pose odometry believes (integrated from the encoders).
    pub fn odometry(&self) -> Pose {
        self.odometry
    }

    /// Simulated time integrated so far.
    pub fn time(&self) -> Duration {
        self.now
    }

    /// The robot model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// The sensor models of the robot.
    pub fn sensors(&self) -> &SensorSuite {
        &self.sensors
    }

    /// The drive's state (wheel units, encoder counters).
    pub fn drive(&self) -> &Drive {
        &self.drive
    }

    /// Ground truth (evaluation only): the world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Ground truth (evaluation only): the indexed world.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Ground truth (evaluation only): the true pose.
    pub fn true_pose(&self) -> Pose {
        self.true_pose
    }

    /// Ground truth (evaluation only): metres the body truly travelled.
    pub fn distance_travelled(&self) -> f64 {
        self.distance
    }

    /// Ground truth (evaluation only): how many times the body ran into a
    /// solid (each contact counts once, however long it is pushed).
    pub fn collisions(&self) -> u64 {
        self.collisions
    }

    /// Ground truth (evaluation only): whether the last step was stopped by contact.
    pub fn in_contact(&self) -> bool {
        self.blocked
    }
}
