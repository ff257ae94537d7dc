//! The network's input encoding and the geometry of the local grid 𝒢.
//!
//! 𝒢 is `n × n` square cells centred on the robot, in the robot frame (x
//! forward, y left). Cell `(i, j)` (column `i` along x, row `j` along y) has its
//! centre at `((i + ½ − n/2)·c, (j + ½ − n/2)·c)` and index `j·n + i`.
//!
//! For each cell the input is ⟨s1, s2, s3, θ, d⟩ (paper §III-A, Fig. 2):
//! - s1, s2, s3: the readings of the three range sensors whose headings point
//!   nearest to the cell (the angle between a sensor's heading and the
//!   direction from that sensor to the cell centre; ties go to the lower read-out
//!   index), ordered counter-clockwise — by their heading relative to the
//!   cell's bearing, most clockwise first;
//! - θ: the cell centre's bearing from the robot centre, measured from the
//!   heading of the first of the three (s1), wrapped into (−π, π];
//! - d: the distance of the cell centre from the robot centre.
//!
//! Every input is normalized to [0, 1] by [`InputNormalization`], which the
//! network file stores, so a network is always fed as it was trained. The
//! per-cell sensor triple, θ and d depend only on the robot model, so they are
//! computed once here.

use cogmap_config::geom::normalize_angle;
use cogmap_config::{RobotModel, SensorKind};
use serde::{Deserialize, Serialize};

use super::network::INPUTS;

/// Why a robot model cannot be encoded for the network, or a frame not interpreted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// The network needs three range sensors of one kind per cell.
    #[error("robot `{robot}` has {found} range sensors of one kind (ir or sonar); the network needs at least 3")]
    TooFewSensors {
        /// The robot model.
        robot: String,
        /// Its largest number of range sensors of one kind.
        found: usize,
    },
    /// The grid must have cells of positive size.
    #[error("robot `{robot}`: local_grid needs cells >= 1 and cell_size > 0 (got {cells} cells of {cell_size} m)")]
    BadGrid {
        /// The robot model.
        robot: String,
        /// Cells per side as configured.
        cells: u32,
        /// Cell side as configured, metres.
        cell_size: f64,
    },
    /// The readings given do not match the model's range sensors.
    #[error("expected {expected} range readings, got {found}")]
    ReadingCount {
        /// The model's number of range sensors.
        expected: usize,
        /// The number of readings given.
        found: usize,
    },
    /// An odometry pose is NaN or infinite.
    #[error("the odometry pose is not finite")]
    NonFinitePose,
    /// A reading (or a probability) is NaN or infinite (it would poison the integrated grid).
    #[error("range reading {index} is not a finite number")]
    NonFiniteReading {
        /// Index of the reading among the range readings.
        index: usize,
    },
}

/// `[lo, hi]` per input kind: x ↦ clamp((x − lo)/(hi − lo), 0, 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputNormalization {
    /// Range of a raw sensor reading (IR: 0..max value; sonar: 0..max range, metres).
    pub sensor: [f64; 2],
    /// Range of θ, radians.
    pub theta: [f64; 2],
    /// Range of d, metres (0 to the grid's half diagonal).
    pub distance: [f64; 2],
}

fn scale(x: f64, [lo, hi]: [f64; 2]) -> f64 {
    let width = hi - lo;
    if width > 0.0 {
        ((x - lo) / width).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

impl InputNormalization {
    /// A raw sensor reading, normalized.
    pub fn sensor(&self, raw: f64) -> f64 {
        scale(raw, self.sensor)
    }

    /// θ, normalized.
    pub fn theta(&self, theta: f64) -> f64 {
        scale(theta, self.theta)
    }

    /// d, normalized.
    pub fn distance(&self, d: f64) -> f64 {
        scale(d, self.distance)
    }

    /// Whether every range is finite and increasing (a check on loaded files).
    pub fn is_valid(&self) -> bool {
        [self.sensor, self.theta, self.distance]
            .iter()
            .all(|[lo, hi]| lo.is_finite() && hi.is_finite() && lo < hi)
    }
}

/// One range sensor's placement on the body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorGeometry {
    /// Position on the body, metres (x forward, y left).
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Direction faced, radians counter-clockwise from forward.
    pub heading: f64,
    /// Full beam opening, radians.
    pub aperture: f64,
}

/// What the encoding needs to know about one cell, fixed by the robot model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellEncoding {
    /// Cell centre in the robot frame, metres.
    pub center: (f64, f64),
    /// Indices (into a frame's range readings and [`GridLayout::sensors`]) of s1, s2, s3.
    pub sensors: [usize; 3],
    /// Which of the three points most nearly at the cell (for the inverse model).
    pub nearest_slot: usize,
    /// θ, radians, and d, metres (raw).
    pub theta: f64,
    /// d: distance from the robot centre to the cell centre, metres.
    pub distance: f64,
    /// θ and d normalized.
    pub theta_input: f64,
    /// d normalized to [0, 1].
    pub distance_input: f64,
}

/// The local grid's geometry and each cell's input encoding, for one robot model.
#[derive(Debug, Clone, PartialEq)]
pub struct GridLayout {
    /// The robot model's name (a network must be trained for it).
    pub robot: String,
    /// Cells per side, n.
    pub n: usize,
    /// Side of a cell, metres.
    pub cell_size: f64,
    /// The kind of range sensor the network reads
    /// ([`RobotModel::interpretation_kind`]: the sonars when there are any, as
    /// on the paper's Nomad 200; the IR sensors otherwise).
    pub sensor_kind: SensorKind,
    /// Every range sensor (IR and sonar) in read-out order, so that the index
    /// of a sensor here is the index of its reading in a frame.
    pub sensors: Vec<SensorGeometry>,
    /// Whether each of `sensors` is of `sensor_kind` (the others are not fed to the network).
    pub used: Vec<bool>,
    /// The normalization of every input.
    pub normalization: InputNormalization,
    /// One per cell, index `j·n + i`.
    pub cells: Vec<CellEncoding>,
}

impl GridLayout {
    /// The layout for a robot model.
    pub fn new(model: &RobotModel) -> Result<GridLayout, GridError> {
        let range_sensors: Vec<_> = model
            .sensors
            .iter()
            .filter(|s| s.kind != SensorKind::Bump)
            .collect();
        let count = |kind| range_sensors.iter().filter(|s| s.kind == kind).count();
        let sensor_kind = model.interpretation_kind();
        if count(sensor_kind) < 3 {
            return Err(GridError::TooFewSensors {
                robot: model.name.clone(),
                found: count(sensor_kind),
            });
        }
        let used: Vec<bool> = range_sensors
            .iter()
            .map(|s| s.kind == sensor_kind)
            .collect();
        let n = model.local_grid.cells as usize;
        let cell_size = model.local_grid.cell_size;
        if n == 0 || !(cell_size.is_finite() && cell_size > 0.0) {
            return Err(GridError::BadGrid {
                robot: model.name.clone(),
                cells: model.local_grid.cells,
                cell_size,
            });
        }
        let sensors: Vec<SensorGeometry> = range_sensors
            .iter()
            .map(|s| SensorGeometry {
                x: s.x,
                y: s.y,
                heading: normalize_angle(s.heading_deg.to_radians()),
                aperture: s.aperture_deg.to_radians(),
            })
            .collect();
        let sensor_range = match sensor_kind {
            SensorKind::Ir => [0.0, model.ir.max_value],
            _ => [0.0, model.sonar.range_max],
        };
        let half_diagonal = n as f64 * cell_size * std::f64::consts::FRAC_1_SQRT_2;
        let normalization = InputNormalization {
            sensor: sensor_range,
            theta: [-std::f64::consts::PI, std::f64::consts::PI],
            distance: [0.0, half_diagonal],
        };
        let mut cells = Vec::with_capacity(n * n);
        for j in 0..n {
            for i in 0..n {
                let center = cell_center(n, cell_size, i, j);
                cells.push(encode_cell(&sensors, &used, &normalization, center));
            }
        }
        Ok(GridLayout {
            robot: model.name.clone(),
            n,
            cell_size,
            sensor_kind,
            sensors,
            used,
            normalization,
            cells,
        })
    }

    /// Index of cell `(i, j)`.
    pub fn index(&self, i: usize, j: usize) -> usize {
        j * self.n + i
    }

    /// Centre of cell `(i, j)` in the robot frame, metres.
    pub fn cell_center(&self, i: usize, j: usize) -> (f64, f64) {
        cell_center(self.n, self.cell_size, i, j)
    }

    /// The normalized network input of `cell` given all range readings.
    pub fn input(&self, cell: usize, readings: &[f64]) -> [f64; INPUTS] {
        let e = &self.cells[cell];
        self.input_from_triple(
            cell,
            [
                readings[e.sensors[0]],
                readings[e.sensors[1]],
                readings[e.sensors[2]],
            ],
        )
    }

    /// The normalized network input of `cell` given the raw readings of its three sensors.
    pub fn input_from_triple(&self, cell: usize, triple: [f64; 3]) -> [f64; INPUTS] {
        let e = &self.cells[cell];
        let norm = &self.normalization;
        [
            norm.sensor(triple[0]),
            norm.sensor(triple[1]),
            norm.sensor(triple[2]),
            e.theta_input,
            e.distance_input,
        ]
    }

    /// Checks that `readings` has one finite value per range sensor.
    pub fn check_readings(&self, readings: &[f64]) -> Result<(), GridError> {
        if readings.len() != self.sensors.len() {
            return Err(GridError::ReadingCount {
                expected: self.sensors.len(),
                found: readings.len(),
            });
        }
        match readings.iter().position(|r| !r.is_finite()) {
            Some(index) => Err(GridError::NonFiniteReading { index }),
            None => Ok(()),
        }
    }
}

fn cell_center(n: usize, cell_size: f64, i: usize, j: usize) -> (f64, f64) {
    let half = n as f64 / 2.0;
    (
        (i as f64 + 0.5 - half) * cell_size,
        (j as f64 + 0.5 - half) * cell_size,
    )
}

/// The three sensors nearest in direction to `center`, θ and d.
fn encode_cell(
    sensors: &[SensorGeometry],
    used: &[bool],
    normalization: &InputNormalization,
    center: (f64, f64),
) -> CellEncoding {
    let mut by_angle: Vec<(f64, usize)> = sensors
        .iter()
        .enumerate()
        .filter(|(k, _)| used[*k])
        .map(|(k, s)| {
            let toward = (center.1 - s.y).atan2(center.0 - s.x);
            (normalize_angle(toward - s.heading).abs(), k)
        })
        .collect();
    // Stable order: by angle, then by read-out index.
    by_angle.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let nearest = by_angle[0].1;
    let bearing = center.1.atan2(center.0);
    let mut triple = [by_angle[0].1, by_angle[1].1, by_angle[2].1];
    // Counter-clockwise: most clockwise (smallest heading − bearing) first.
    triple.sort_by(|&a, &b| {
        let da = normalize_angle(sensors[a].heading - bearing);
        let db = normalize_angle(sensors[b].heading - bearing);
        da.total_cmp(&db).then(a.cmp(&b))
    });
    let nearest_slot = triple.iter().position(|&k| k == nearest).unwrap_or(0);
    let theta = normalize_angle(bearing - sensors[triple[0]].heading);
    let distance = center.0.hypot(center.1);
    CellEncoding {
        center,
        sensors: triple,
        nearest_slot,
        theta,
        distance,
        theta_input: normalization.theta(theta),
        distance_input: normalization.distance(distance),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn khepera() -> RobotModel {
        RobotModel::resolve("khepera").expect("shipped preset")
    }

    #[test]
    fn cells_are_centred_on_the_robot() {
        let layout = GridLayout::new(&khepera()).expect("layout");
        assert_eq!(layout.n, 14);
        assert_eq!(layout.cells.len(), 196);
        let (x, y) = layout.cell_center(0, 0);
        assert!((x + 0.065).abs() < 1e-12 && (y + 0.065).abs() < 1e-12);
        let (x, y) = layout.cell_center(13, 7);
        assert!((x - 0.065).abs() < 1e-12 && (y - 0.005).abs() < 1e-12);
    }

    #[test]
    fn a_cell_ahead_uses_the_front_sensors() {
        let layout = GridLayout::new(&khepera()).expect("layout");
        // Straight ahead, slightly right of the axis: sensors 2 and 3 face it,
        // then 1 or 4; ordered clockwise-first, the right-hand ones come first.
        let e = layout.cells[layout.index(13, 6)];
        assert!(e.sensors.contains(&2) && e.sensors.contains(&3), "{e:?}");
        let mut sorted = e.sensors;
        sorted.sort();
        assert!(sorted == [2, 3, 4] || sorted == [1, 2, 3]);
        assert!(e.theta_input >= 0.0 && e.theta_input <= 1.0);
        assert!(e.distance_input > 0.0 && e.distance_input <= 1.0);
        // A cell to the left is seen by sensor 0 (facing +90°) first or second.
        let left = layout.cells[layout.index(7, 13)];
        assert!(left.sensors.contains(&0));
        assert_eq!(left.sensors[left.nearest_slot], 0);
    }

    #[test]
    fn inputs_are_normalized() {
        let layout = GridLayout::new(&khepera()).expect("layout");
        let readings = [0.0, 1023.0, 2000.0, -5.0, 511.5, 80.0, 80.0, 80.0];
        for cell in 0..layout.cells.len() {
            let x = layout.input(cell, &readings);
            assert!(x.iter().all(|v| (0.0..=1.0).contains(v)), "{x:?}");
        }
        let x = layout.input_from_triple(0, [511.5, 1023.0, 0.0]);
        assert!((x[0] - 0.5).abs() < 1e-12 && x[1] == 1.0 && x[2] == 0.0);
        assert!(layout.check_readings(&readings[..5]).is_err());
        let mut broken = readings;
        broken[6] = f64::NAN;
        assert_eq!(
            layout.check_readings(&broken),
            Err(GridError::NonFiniteReading { index: 6 })
        );
    }

    #[test]
    fn the_nomad_reads_its_sonars_not_its_ir_ring() {
        let model = RobotModel::resolve("nomad200").expect("shipped preset");
        let layout = GridLayout::new(&model).expect("layout");
        assert_eq!(layout.sensor_kind, SensorKind::Sonar);
        let range_sensors: Vec<_> = model
            .sensors
            .iter()
            .filter(|s| s.kind != SensorKind::Bump)
            .collect();
        assert_eq!(layout.sensors.len(), range_sensors.len());
        for e in &layout.cells {
            for &k in &e.sensors {
                assert_eq!(range_sensors[k].kind, SensorKind::Sonar);
            }
        }
        assert_eq!(layout.normalization.sensor, [0.0, model.sonar.range_max]);
    }

    #[test]
    fn models_without_three_range_sensors_are_refused() {
        let mut model = khepera();
        model.sensors.truncate(2);
        assert!(matches!(
            GridLayout::new(&model),
            Err(GridError::TooFewSensors { found: 2, .. })
        ));
    }
}
