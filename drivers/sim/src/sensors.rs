//! Sensor models: what the IR proximity sensors, the sonars and the bump
//! switches of a [`RobotModel`] read at a true pose in a [`Scene`].
//!
//! Pure and synchronous: [`SensorSuite::read`] takes the scene, the true
//! pose and the one RNG, and returns raw readings in the sensors' own units
//! (IR counts, sonar metres) and bump flags, exactly what a real robot's
//! driver returns. The simulator calls it for every frame; the neural
//! engineer calls it to generate training data.
//!
//! Models (figures from the robot model, docs/architecture.md §7):
//! - **IR**: the aperture is sampled by `rays` rays, evenly spread over
//!   `heading ± aperture/2`. Each ray's excess over the noise floor is the
//!   response table at its hit distance (linear interpolation, nothing beyond
//!   `range_max`), times a Gaussian beam profile (σ = aperture/4, weight 1 on
//!   the axis) and a Lambertian factor cos(incidence). The sensor reads the
//!   noise floor plus the *largest* ray excess (the strongest return
//!   dominates a photodiode), then per-sensor gain and offset, then
//!   multiplicative and additive Gaussian noise, clamped to `[0, max_value]`.
//! - **Sonar**: a cone of `rays` rays over the aperture. A ray returns an
//!   echo from a wall only if the incidence angle is within the critical
//!   angle (specular reflection otherwise sends the ping away); a corner of
//!   the outline (convex or concave) in line of sight inside the cone
//!   returns an echo whatever the incidence (a corner counts if it is no
//!   farther than the beam's farthest ray hit plus [`CORNER_REACH_MARGIN`]:
//!   the rays sample the beam). The first echo is the reading;
//!   with `phantom_probability` it is replaced by a longer phantom (uniform
//!   between it and `range_max`: a multiple reflection); then Gaussian
//!   relative noise (σ = `noise_rel`), quantization to `resolution`
//!   (rounded to nearest) and clamping to `[range_min, range_max]`. No echo
//!   reads `range_max` exactly.
//! - **Bump**: a switch covers the arc `heading ± aperture/2` of the body's
//!   perimeter and is pressed while a solid lies within the contact
//!   tolerance of the body in that arc.
//!
//! Each read draws the same number of random numbers whatever the scene
//! (see [`SensorSuite::read`]), so one frame's noise never shifts the next
//! frame's draws depending on what was seen.

use cogmap_config::geom::normalize_angle;
use cogmap_config::robot::{IrModel, SensorPhysics, SonarModel};
use cogmap_config::{Pose, RobotModel, SensorKind};
use rand::Rng;
use rand_distr::StandardNormal;

use super::scene::Scene;

/// How close a solid must come to the body to press a bump switch, as a
/// fraction of the body radius (Khepera ≈ 0.55 mm, Nomad 200 ≈ 5 mm).
pub const CONTACT_TOLERANCE_FRACTION: f64 = 0.02;

/// How far beyond the farthest ray hit of a sonar beam a corner still
/// counts as inside the beam, metres: a corner is the end of the surface a
/// ray hits, so it lies a little beyond that hit.
pub const CORNER_REACH_MARGIN: f64 = 0.05;

/// One ray of a beam: its weight in the beam profile and its direction.
#[derive(Debug, Clone, Copy, PartialEq)]
struct BeamRay {
    weight: f64,
    /// The ray's direction in the body frame (cosine, sine of the sensor's
    /// heading plus the ray's offset from it): turned by the pose, not
    /// recomputed per read.
    body_direction: (f64, f64),
}

/// A ranging sensor (IR or sonar) prepared for reading.
#[derive(Debug, Clone, PartialEq)]
struct RangeSensor {
    kind: SensorKind,
    /// Mount position in the body frame, metres.
    x: f64,
    y: f64,
    /// Axis in the body frame, radians.
    heading: f64,
    half_aperture: f64,
    gain: f64,
    offset: f64,
    rays: Vec<BeamRay>,
}

/// A bump switch prepared for reading.
#[derive(Debug, Clone, Copy, PartialEq)]
struct BumpSwitch {
    /// Centre of the covered arc in the body frame, radians.
    heading: f64,
    half_arc: f64,
}

/// Every sensor of one robot model, ready to read.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorSuite {
    /// IR and sonar sensors in model order (the order of the readings).
    ranging: Vec<RangeSensor>,
    /// Bump switches in model order.
    bumps: Vec<BumpSwitch>,
    ir: IrModel,
    sonar: SonarModel,
    physics: SensorPhysics,
    body_radius: f64,
    contact_tolerance: f64,
}

/// A body-frame direction (cosine, sine) turned into the world frame by a
/// pose whose heading has sine and cosine `turn`.
fn world_direction((c, s): (f64, f64), (sin_t, cos_t): (f64, f64)) -> (f64, f64) {
    (cos_t * c - sin_t * s, sin_t * c + cos_t * s)
}

/// `n` directions evenly spread over `±half` (one ray on the axis when `n` is 1).
fn spread(n: u32, half: f64) -> Vec<f64> {
    let n = n.max(1);
    if n == 1 {
        return vec![0.0];
    }
    (0..n)
        .map(|i| -half + 2.0 * half * i as f64 / (n - 1) as f64)
        .collect()
}

impl SensorSuite {
    /// Prepares the sensors of a model (ray directions, beam weights), with
    /// the noise and beam sampling of `physics` (the robot file's).
    pub fn new(model: &RobotModel, physics: &SensorPhysics) -> SensorSuite {
        let mut ranging = Vec::new();
        let mut bumps = Vec::new();
        for spec in &model.sensors {
            let heading = spec.heading_deg.to_radians();
            let half = 0.5 * spec.aperture_deg.to_radians().abs();
            match spec.kind {
                SensorKind::Bump => bumps.push(BumpSwitch {
                    heading,
                    half_arc: half,
                }),
                SensorKind::Ir | SensorKind::Sonar => {
                    let n = if spec.kind == SensorKind::Ir {
                        physics.ir.rays
                    } else {
                        physics.sonar.rays
                    };
                    let sigma = 0.5 * half;
                    let rays = spread(n, half)
                        .into_iter()
                        .map(|offset| BeamRay {
                            weight: if sigma > 0.0 {
                                (-0.5 * (offset / sigma).powi(2)).exp()
                            } else {
                                1.0
                            },
                            body_direction: {
                                let (s, c) = (heading + offset).sin_cos();
                                (c, s)
                            },
                        })
                        .collect::<Vec<_>>();
                    // Normalize so the strongest ray has weight 1 (even ray counts
                    // have no ray on the axis).
                    let top = rays.iter().map(|r| r.weight).fold(0.0, f64::max);
                    let rays = rays
                        .into_iter()
                        .map(|r| BeamRay {
                            weight: if top > 0.0 { r.weight / top } else { 1.0 },
                            ..r
                        })
                        .collect();
                    ranging.push(RangeSensor {
                        kind: spec.kind,
                        x: spec.x,
                        y: spec.y,
                        heading,
                        half_aperture: half,
                        gain: spec.gain,
                        offset: spec.offset,
                        rays,
                    });
                }
            }
        }
        SensorSuite {
            ranging,
            bumps,
            ir: model.ir.clone(),
            sonar: model.sonar.clone(),
            physics: physics.clone(),
            body_radius: model.body_radius,
            contact_tolerance: CONTACT_TOLERANCE_FRACTION * model.body_radius,
        }
    }

    /// Number of readings a frame carries (IR and sonar sensors).
    pub fn reading_count(&self) -> usize {
        self.ranging.len()
    }

    /// Number of bump flags a frame carries.
    pub fn bump_count(&self) -> usize {
        self.bumps.len()
    }

    /// The distance within which a solid presses a bump switch, metres.
    pub fn contact_tolerance(&self) -> f64 {
        self.contact_tolerance
    }

    /// Reads every sensor with the robot at `true_pose` in `scene`.
    ///
    /// ```
    /// use cogmap_config::{Pose, RobotFile};
    /// use cogmap_sim::{Scene, SensorSuite, World};
    /// use rand::SeedableRng;
    ///
    /// let robot = RobotFile::resolve("khepera").unwrap();
    /// let scene = Scene::new(&World::resolve("lab").unwrap());
    /// let suite = SensorSuite::new(&robot.model, &robot.physics);
    /// let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    /// let (readings, bumps) = suite.read(&scene, Pose::new(0.1, 0.1, 0.0), &mut rng);
    /// assert_eq!(readings.len(), 8); // the Khepera's 8 IR sensors, in model order
    /// assert!(bumps.is_empty()); // it has no bump switches
    /// ```
    ///
    /// Returns the readings of the IR and sonar sensors in model order (bump
    /// sensors skipped; IR in raw counts, higher = closer; sonar in metres)
    /// and one flag per bump sensor in model order. Noise comes from `rng`:
    /// two normal draws per IR sensor; one uniform, one uniform and one
    /// normal draw per sonar; nothing for bumps. The same RNG state gives
    /// the same readings.
    pub fn read(
        &self,
        scene: &Scene,
        true_pose: Pose,
        rng: &mut impl Rng,
    ) -> (Vec<f64>, Vec<bool>) {
        let readings = self
            .ranging
            .iter()
            .map(|s| match s.kind {
                SensorKind::Sonar => self.read_sonar(s, scene, true_pose, rng),
                _ => self.read_ir(s, scene, true_pose, rng),
            })
            .collect();
        (readings, self.read_bumps(scene, true_pose))
    }

    /// The noise-free IR response at `distance`: the table interpolated,
    /// the noise floor beyond `range_max`, above the table's last distance
    /// and for an empty table.
    pub fn ir_response(&self, distance: f64) -> f64 {
        self.ir.response_at(distance)
    }

    fn read_ir(&self, s: &RangeSensor, scene: &Scene, pose: Pose, rng: &mut impl Rng) -> f64 {
        let origin = pose.transform_point(s.x, s.y);
        let turn = pose.theta.sin_cos();
        let floor = self.ir.noise_floor;
        let mut excess: f64 = 0.0;
        for ray in &s.rays {
            let direction = world_direction(ray.body_direction, turn);
            if let Some(hit) = scene.cast_along(origin, direction, self.ir.range_max) {
                let e = (self.ir.response_at(hit.distance) - floor).max(0.0);
                excess = excess.max(e * ray.weight * hit.incidence_cos(direction));
            }
        }
        let clean = s.gain * (floor + excess) + s.offset;
        let rel: f64 = rng.sample(StandardNormal);
        let abs: f64 = rng.sample(StandardNormal);
        let noise = &self.physics.ir;
        let noisy = clean * (1.0 + noise.noise_rel * rel) + noise.noise_abs * abs;
        noisy.clamp(0.0, self.ir.max_value.max(0.0))
    }

    fn read_sonar(&self, s: &RangeSensor, scene: &Scene, pose: Pose, rng: &mut impl Rng) -> f64 {
        let m = &self.sonar;
        let p = &self.physics.sonar;
        let origin = pose.transform_point(s.x, s.y);
        let axis = pose.theta + s.heading;
        let turn = pose.theta.sin_cos();
        // Within the critical angle: its cosine or more.
        let critical_cos = p.critical_angle_deg.to_radians().cos();
        let mut echo: Option<f64> = None;
        // How far the beam's rays reach before meeting anything: corners
        // farther than every ray are out of the sampled beam.
        let mut beam_reach: f64 = 0.0;
        for ray in &s.rays {
            let direction = world_direction(ray.body_direction, turn);
            match scene.cast_along(origin, direction, m.range_max) {
                Some(hit) => {
                    beam_reach = beam_reach.max(hit.distance);
                    if hit.incidence_cos(direction) >= critical_cos
                        && echo.is_none_or(|e| hit.distance < e)
                    {
                        echo = Some(hit.distance);
                    }
                }
                None => beam_reach = m.range_max,
            }
        }
        let corner_reach = echo
            .unwrap_or(m.range_max)
            .min(beam_reach + CORNER_REACH_MARGIN);
        if let Some(d) = scene.nearest_visible_corner(origin, axis, s.half_aperture, corner_reach) {
            echo = Some(echo.map_or(d, |e| e.min(d)));
        }
        let phantom_draw: f64 = rng.random();
        let phantom_len: f64 = rng.random();
        let noise: f64 = rng.sample(StandardNormal);
        let Some(mut range) = echo else {
            return m.range_max;
        };
        if phantom_draw < p.phantom_probability {
            range += phantom_len * (m.range_max - range).max(0.0);
        }
        range *= 1.0 + p.noise_rel * noise;
        if m.resolution > 0.0 {
            range = (range / m.resolution).round() * m.resolution;
        }
        range.clamp(m.range_min, m.range_max.max(m.range_min))
    }

    fn read_bumps(&self, scene: &Scene, pose: Pose) -> Vec<bool> {
        if self.bumps.is_empty() {
            return Vec::new();
        }
        let contacts =
            scene.contact_points(pose.x, pose.y, self.body_radius + self.contact_tolerance);
        let bearings: Vec<f64> = contacts
            .iter()
            .map(|&(cx, cy)| normalize_angle((cy - pose.y).atan2(cx - pose.x) - pose.theta))
            .collect();
        self.bumps
            .iter()
            .map(|b| {
                bearings
                    .iter()
                    .any(|&a| normalize_angle(a - b.heading).abs() <= b.half_arc)
            })
            .collect()
    }
}
