//! Map-matching localization (beyond the paper, which names self-localization
//! as its method's weak point, §V): while the robot explores, every range
//! reading that falls near a wall face the map already holds says how far
//! odometry has drifted across that face. Over many frames the drift in x
//! (from vertical faces) and in y (from horizontal ones) is estimated and
//! removed a little at a time, so that a map learnt in the first half hour
//! is still the map the robot is in hours later, and the obstacles it models
//! then are put where the old ones are, not beside them.
//!
//! - Faces: the boundaries between a free partition and an occupied one, and
//!   the universe's sides once the walls are modelled ([`wall_faces`]).
//! - Each trusted reading (the wall tracker's inversion of the robot's own
//!   response, [`crate::wall_tracker::WallTracker::beams`]) is cast from its
//!   sensor; the first face it would meet at an incidence within 60° of the
//!   face's normal is its face, and the reading counts if its end lies within
//!   the gate (one body radius) of that face — farther is an obstacle the map
//!   does not hold, or a reading of another face.
//! - The frame's mean residual per axis is applied with the gain
//!   `poll period / time constant` (a first-order filter: the noise of single
//!   readings averages out, the slow drift of encoders is followed).
//!
//! - Heading: on a side whose beams matched a face, the wall fitted to that
//!   side's readings ([`crate::wall_tracker::WallTracker::estimate`]) has
//!   the face's axis direction; the difference is odometry's heading drift,
//!   followed with the same gain and turned about the robot.
//!
//! Pure and synchronous: the map-update actor
//! runs it on its frames while the mode is exploring and publishes the
//! shift on the odometry correction that sensor-poll applies.

use std::time::Duration;

use cogmap_config::RobotModel;

use crate::map::{AxisSegment, Label, Orientation, Partitioning};
use cogmap_config::geom::normalize_angle;

use crate::msg::{SensorFrame, WallSide};
use crate::wall_tracker::WallTracker;

/// A reading counts only when it meets its face within 20° of square:
/// the response tables are measured square to a surface, and at an angle a
/// reading is weaker (the range comes out long) and a small heading error
/// moves its end along the face.
const MIN_INCIDENCE_COS: f64 = 0.94;

/// The faces of the map's walls: every boundary between a free and an
/// occupied partition, and, once the map is enclosed, every side of a free
/// partition that lies on the universe's edge.
pub fn wall_faces(p: &Partitioning) -> Vec<AxisSegment> {
    let mut faces = Vec::new();
    for q in p.partitions().filter(|q| q.label == Label::Occupied) {
        for (n, seg) in p.neighbours(q.id) {
            if p.get(n).is_some_and(|n| n.label == Label::Free) {
                faces.push(seg);
            }
        }
    }
    if let Some(u) = p.walls() {
        for q in p.free_partitions() {
            let r = q.rect;
            let sides = [
                (r.x0 == u.x0, Orientation::Vertical, r.x0, r.y0, r.y1),
                (r.x1 == u.x1, Orientation::Vertical, r.x1, r.y0, r.y1),
                (r.y0 == u.y0, Orientation::Horizontal, r.y0, r.x0, r.x1),
                (r.y1 == u.y1, Orientation::Horizontal, r.y1, r.x0, r.x1),
            ];
            for (on_edge, orientation, at, from, to) in sides {
                if on_edge {
                    faces.push(AxisSegment {
                        orientation,
                        at,
                        from,
                        to,
                    });
                }
            }
        }
    }
    faces
}

/// A wall beside the robot whose fitted direction is within this of an
/// axis is taken for that axis-parallel face of the map (10°): farther off,
/// it is not a mapped face or the fit is poor.
const MAX_HEADING_RESIDUAL: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// A sensor whose facing is within this of square to a side (±50°) is on
/// that side (as in the wall tracker's fit).
const SIDE_CONE: f64 = 50.0 * std::f64::consts::PI / 180.0;

/// What one frame says about odometry's drift.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Registration {
    /// The rotation to add to the heading, radians, about the robot
    /// (already scaled by the gain).
    pub dtheta: f64,
    /// The shift to add to the map-frame position, metres (already scaled
    /// by the gain).
    pub dx: f64,
    /// The shift to add to the map-frame position, metres.
    pub dy: f64,
    /// Readings matched to vertical faces (they measure x).
    pub matches_x: usize,
    /// Readings matched to horizontal faces (they measure y).
    pub matches_y: usize,
}

/// The map-matching core for one robot.
#[derive(Debug, Clone)]
pub struct MapLocalizer {
    /// Turns readings into ranges (the robot's own response).
    tracker: WallTracker,
    /// A reading's end farther than this from its face is not that face,
    /// metres: one body radius (drift between corrections is far smaller;
    /// an unmodelled obstacle in front of a face is usually farther). Half
    /// of it lost the map for good after the first jump of a few
    /// centimetres (a bump, a modelling episode): no reading matched again
    /// and the belief drifted on (lab at 7,200 s: seeds 6, 9 and 10 worse
    /// than at 1,800 s; with one radius every seed keeps its map).
    gate: f64,
    /// Fraction of a frame's mean residual applied: poll period over the
    /// time constant.
    gain: f64,
    /// The wall faces of the map last given.
    faces: Vec<AxisSegment>,
    /// The map revision `faces` were taken from.
    revision: Option<u64>,
}

impl MapLocalizer {
    /// A localizer for `model`, fed a frame every `poll_period`, following
    /// drift with `time_constant`.
    pub fn new(model: &RobotModel, poll_period: Duration, time_constant: Duration) -> Self {
        let gain = if time_constant.is_zero() {
            1.0
        } else {
            (poll_period.as_secs_f64() / time_constant.as_secs_f64()).min(1.0)
        };
        MapLocalizer {
            tracker: WallTracker::new(model),
            gate: model.body_radius,
            gain,
            faces: Vec::new(),
            revision: None,
        }
    }

    /// Takes the wall faces of map `revision` (once per revision).
    pub fn set_map(&mut self, p: &Partitioning, revision: u64) {
        if self.revision != Some(revision) {
            self.faces = wall_faces(p);
            self.revision = Some(revision);
        }
    }

    /// The wall faces in use.
    pub fn faces(&self) -> &[AxisSegment] {
        &self.faces
    }

    /// What `frame` (its pose in the map frame) says: the shift that moves
    /// the robot towards agreement with the map, or `None` when no reading
    /// matched a face (or a bump switch is pressed: the body is against
    /// something and the readings are of it).
    pub fn on_frame(&self, frame: &SensorFrame) -> Option<Registration> {
        if self.faces.is_empty() || frame.bumps.iter().any(|&b| b) {
            return None;
        }
        let pose = frame.odometry;
        let (sin_h, cos_h) = pose.theta.sin_cos();
        let (mut sum_x, mut sum_y) = (0.0, 0.0);
        let (mut matches_x, mut matches_y) = (0usize, 0usize);
        // Per side (left, right): the orientations of the faces its beams matched.
        let mut side_faces = [[false; 2]; 2];
        for beam in self.tracker.beams(frame) {
            let sx = pose.x + cos_h * beam.x - sin_h * beam.y;
            let sy = pose.y + sin_h * beam.x + cos_h * beam.y;
            let facing = pose.theta + beam.facing;
            let Some((face, along_normal)) = self.first_face((sx, sy), facing, beam.half_cone)
            else {
                continue;
            };
            // The reading's end across the face: where the face should be.
            let (dir_x, dir_y) = along_normal;
            let (residual, sum, count) = match face.orientation {
                Orientation::Horizontal => (
                    face.at - (sy + beam.range * dir_y),
                    &mut sum_y,
                    &mut matches_y,
                ),
                Orientation::Vertical => (
                    face.at - (sx + beam.range * dir_x),
                    &mut sum_x,
                    &mut matches_x,
                ),
            };
            if residual.abs() > self.gate {
                continue;
            }
            *sum += residual;
            *count += 1;
            let orientation = usize::from(face.orientation == Orientation::Vertical);
            for (k, square) in [std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2]
                .into_iter()
                .enumerate()
            {
                if normalize_angle(beam.facing - square).abs() <= SIDE_CONE {
                    side_faces[k][orientation] = true;
                }
            }
        }
        if matches_x + matches_y == 0 {
            return None;
        }
        let mean = |sum: f64, n: usize| if n == 0 { 0.0 } else { sum / n as f64 };
        Some(Registration {
            dtheta: self.gain * self.heading_residual(frame, side_faces).unwrap_or(0.0),
            dx: self.gain * mean(sum_x, matches_x),
            dy: self.gain * mean(sum_y, matches_y),
            matches_x,
            matches_y,
        })
    }

    /// Heading drift from the walls beside the robot: a side whose beams
    /// matched a face of the map has that face's direction (an axis); the
    /// wall fitted to that side's readings gives the direction odometry
    /// believes it has. The mean of the sides' differences (radians, to add
    /// to the heading); `None` without a side to measure.
    fn heading_residual(&self, frame: &SensorFrame, side_faces: [[bool; 2]; 2]) -> Option<f64> {
        let mut residuals = Vec::with_capacity(2);
        for (k, side) in [WallSide::Left, WallSide::Right].into_iter().enumerate() {
            let Some(wall) = self.tracker.estimate(frame, side) else {
                continue;
            };
            if wall.points < 2 {
                continue;
            }
            let direction = frame.odometry.theta + wall.angle;
            let quarter = std::f64::consts::FRAC_PI_2;
            let axis = normalize_angle((direction / quarter).round() * quarter);
            // Along x (0 or π) the face is horizontal; along y vertical.
            let orientation = usize::from(axis.sin().abs() > 0.5);
            let off = normalize_angle(direction - axis);
            if side_faces[k][orientation] && off.abs() <= MAX_HEADING_RESIDUAL {
                residuals.push(-off);
            }
        }
        (!residuals.is_empty()).then(|| residuals.iter().sum::<f64>() / residuals.len() as f64)
    }

    /// The face a beam from `from` facing `facing` (cone half-width
    /// `half_cone`) meets first, with the beam's direction towards it (the
    /// direction in the cone nearest to the face's normal).
    ///
    /// The direction depends only on which of the four axis normals the face
    /// has, so it is computed once per normal, not once per face (a sine
    /// and cosine per face and beam were 16 % of a Nomad's run); a face
    /// farther across than the best range so far cannot be nearer along the
    /// beam (range = gap / incidence ≥ gap) and is skipped.
    fn first_face(
        &self,
        from: (f64, f64),
        facing: f64,
        half_cone: f64,
    ) -> Option<(AxisSegment, (f64, f64))> {
        use std::f64::consts::{FRAC_PI_2, PI};
        // Indexed by the face's normal: +y, −y, +x, −x.
        const NORMALS: [f64; 4] = [FRAC_PI_2, -FRAC_PI_2, 0.0, PI];
        let mut directions: [Option<(f64, f64)>; 4] = [None; 4];
        let mut best: Option<(f64, AxisSegment, (f64, f64))> = None;
        for face in &self.faces {
            let (across, along) = match face.orientation {
                Orientation::Horizontal => (from.1, from.0),
                Orientation::Vertical => (from.0, from.1),
            };
            let gap = face.at - across;
            if gap == 0.0 || best.as_ref().is_some_and(|(r, _, _)| gap.abs() >= *r) {
                continue;
            }
            // The face's normal from the sensor towards it.
            let normal = match (face.orientation, gap > 0.0) {
                (Orientation::Horizontal, true) => 0,
                (Orientation::Horizontal, false) => 1,
                (Orientation::Vertical, true) => 2,
                (Orientation::Vertical, false) => 3,
            };
            let (dx, dy) = *directions[normal].get_or_insert_with(|| {
                let off = normalize_angle(NORMALS[normal] - facing);
                let (dy, dx) = (facing + off.clamp(-half_cone, half_cone)).sin_cos();
                (dx, dy)
            });
            let (toward, sideways) = match face.orientation {
                Orientation::Horizontal => (dy, dx),
                Orientation::Vertical => (dx, dy),
            };
            // toward has the sign of gap when the beam heads at the face.
            let incidence = toward * gap.signum();
            if incidence < MIN_INCIDENCE_COS {
                continue;
            }
            let range = gap.abs() / incidence;
            let hit = along + range * sideways;
            if hit < face.from || hit > face.to {
                continue;
            }
            if best.as_ref().is_none_or(|(r, _, _)| range < *r) {
                best = Some((range, *face, (dx, dy)));
            }
        }
        best.map(|(_, face, dir)| (face, dir))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::fixtures;
    use crate::wall_tracker::readings_for_wall;
    use cogmap_config::Pose;

    fn khepera() -> RobotModel {
        RobotModel::resolve("khepera").expect("preset")
    }

    fn localizer(faces: Vec<AxisSegment>) -> MapLocalizer {
        let mut l = MapLocalizer::new(
            &khepera(),
            Duration::from_millis(100),
            Duration::from_millis(100),
        );
        l.faces = faces;
        l.revision = Some(0);
        l
    }

    /// `first_face` as it was: a sine and cosine per face, every face
    /// tried. The cached, pruned version must give the same face and
    /// direction bit for bit (the suites' maps depend on it).
    fn first_face_per_face(
        faces: &[AxisSegment],
        from: (f64, f64),
        facing: f64,
        half_cone: f64,
    ) -> Option<(AxisSegment, (f64, f64))> {
        let mut best: Option<(f64, AxisSegment, (f64, f64))> = None;
        for face in faces {
            let (across, along) = match face.orientation {
                Orientation::Horizontal => (from.1, from.0),
                Orientation::Vertical => (from.0, from.1),
            };
            let gap = face.at - across;
            if gap == 0.0 {
                continue;
            }
            let normal = match (face.orientation, gap > 0.0) {
                (Orientation::Horizontal, true) => std::f64::consts::FRAC_PI_2,
                (Orientation::Horizontal, false) => -std::f64::consts::FRAC_PI_2,
                (Orientation::Vertical, true) => 0.0,
                (Orientation::Vertical, false) => std::f64::consts::PI,
            };
            let off = normalize_angle(normal - facing);
            let (dy, dx) = (facing + off.clamp(-half_cone, half_cone)).sin_cos();
            let (toward, sideways) = match face.orientation {
                Orientation::Horizontal => (dy, dx),
                Orientation::Vertical => (dx, dy),
            };
            let incidence = toward * gap.signum();
            if incidence < MIN_INCIDENCE_COS {
                continue;
            }
            let range = gap.abs() / incidence;
            let hit = along + range * sideways;
            if hit < face.from || hit > face.to {
                continue;
            }
            if best.as_ref().is_none_or(|(r, _, _)| range < *r) {
                best = Some((range, *face, (dx, dy)));
            }
        }
        best.map(|(_, face, dir)| (face, dir))
    }

    proptest::proptest! {
        #[test]
        fn first_face_matches_the_per_face_computation(
            faces in proptest::collection::vec(
                (proptest::bool::ANY, -2.0..2.0f64, -2.0..2.0f64, 0.05..2.0f64),
                0..40,
            ),
            from in (-2.0..2.0f64, -2.0..2.0f64),
            facing in -7.0..7.0f64,
            half_cone in 0.0..0.5f64,
        ) {
            let faces: Vec<AxisSegment> = faces
                .into_iter()
                .map(|(vertical, at, from, length)| AxisSegment {
                    orientation: if vertical { Orientation::Vertical } else { Orientation::Horizontal },
                    at,
                    from,
                    to: from + length,
                })
                .collect();
            let reference = first_face_per_face(&faces, from, facing, half_cone);
            let l = localizer(faces);
            proptest::prop_assert_eq!(l.first_face(from, facing, half_cone), reference);
        }
    }

    /// A horizontal face at y = 0.1 spanning x ∈ [−1, 1].
    fn wall_above() -> AxisSegment {
        AxisSegment {
            orientation: Orientation::Horizontal,
            at: 0.1,
            from: -1.0,
            to: 1.0,
        }
    }

    /// Readings of a true wall 0.04 m to the robot's left (it faces +x),
    /// given to a localizer whose pose is `believed_y` (the wall's face in
    /// the map is at believed_y + 0.04 only when the belief is right).
    fn frame_beside_wall(believed_y: f64) -> SensorFrame {
        let model = khepera();
        // The wall in the body frame: a line through (0, 0.04), parallel.
        let readings = readings_for_wall(&model, (0.0, 0.04), 0.0);
        SensorFrame {
            t: Duration::ZERO,
            odometry: Pose {
                x: 0.0,
                y: believed_y,
                theta: 0.0,
            },
            readings,
            bumps: vec![
                false;
                model
                    .sensors
                    .iter()
                    .filter(|s| s.kind == cogmap_config::SensorKind::Bump)
                    .count()
            ],
        }
    }

    #[test]
    fn a_robot_where_the_map_says_needs_no_shift() {
        let l = localizer(vec![wall_above()]);
        let r = l
            .on_frame(&frame_beside_wall(0.06))
            .expect("the wall is seen");
        assert!(r.matches_y >= 1, "{r:?}");
        assert_eq!(r.matches_x, 0);
        assert!(r.dy.abs() < 2e-3, "{r:?}");
        assert_eq!(r.dx, 0.0);
    }

    #[test]
    fn drift_across_a_face_is_measured_with_its_sign() {
        let l = localizer(vec![wall_above()]);
        // Odometry believes the robot 6 mm lower than it is: the wall
        // appears at 0.054 + 0.04 = 0.094, below the face at 0.1: shift up.
        let up = l.on_frame(&frame_beside_wall(0.054)).expect("seen");
        assert!((up.dy - 0.006).abs() < 2e-3, "{up:?}");
        // 6 mm too high: shift down.
        let down = l.on_frame(&frame_beside_wall(0.066)).expect("seen");
        assert!((down.dy + 0.006).abs() < 2e-3, "{down:?}");
        // 2 cm (more than half the Khepera's body radius: what one bump or
        // one modelling episode can leave): still measured, so the belief
        // is pulled back instead of losing the map for good.
        let far = l.on_frame(&frame_beside_wall(0.04)).expect("seen 2 cm off");
        assert!((far.dy - 0.02).abs() < 3e-3, "{far:?}");
        // A parallel wall beside a parallel robot: no heading drift.
        assert!(
            up.dtheta.abs() < 1e-3 && down.dtheta.abs() < 1e-3,
            "{up:?} {down:?}"
        );
    }

    #[test]
    fn readings_far_from_every_face_are_an_unknown_obstacle_not_drift() {
        // The map's face is 5 cm beyond the wall the robot sees: more than
        // a body radius, so the readings are of something else.
        let l = localizer(vec![AxisSegment {
            at: 0.15,
            ..wall_above()
        }]);
        assert_eq!(l.on_frame(&frame_beside_wall(0.06)), None);
        // A face the beams cannot reach along their facing (beside the
        // robot's path, not in front of the sensors) is not matched.
        let l = localizer(vec![AxisSegment {
            from: 0.5,
            to: 1.0,
            ..wall_above()
        }]);
        assert_eq!(l.on_frame(&frame_beside_wall(0.06)), None);
    }

    #[test]
    fn the_gain_scales_the_shift_and_a_bump_suppresses_it() {
        let mut l = MapLocalizer::new(
            &khepera(),
            Duration::from_millis(100),
            Duration::from_secs(2),
        );
        l.faces = vec![wall_above()];
        let r = l.on_frame(&frame_beside_wall(0.054)).expect("seen");
        assert!((r.dy - 0.05 * 0.006).abs() < 0.05 * 2e-3, "{r:?}");
        let mut bumped = frame_beside_wall(0.054);
        if let Some(b) = bumped.bumps.first_mut() {
            *b = true;
            assert_eq!(l.on_frame(&bumped), None);
        }
    }

    #[test]
    fn faces_are_the_free_occupied_boundaries_and_the_enclosed_universe() {
        let p = fixtures::room();
        let faces = wall_faces(&p);
        assert!(!faces.is_empty());
        // Every face lies on a free partition's side.
        for f in &faces {
            let touches_free = p.free_partitions().any(|q| {
                let r = q.rect;
                match f.orientation {
                    Orientation::Horizontal => {
                        (r.y0 == f.at || r.y1 == f.at) && r.x0 <= f.from && f.to <= r.x1
                    }
                    Orientation::Vertical => {
                        (r.x0 == f.at || r.x1 == f.at) && r.y0 <= f.from && f.to <= r.y1
                    }
                }
            });
            assert!(touches_free, "{f:?}");
        }
    }
}
