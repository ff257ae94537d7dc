//! The hand-made inverse sensor model the network is compared with: the
//! classic range-sensor model of Probabilistic Robotics, table 9.2
//! (`inverse_range_sensor_model`), on the same patterns as the network.
//!
//! For a cell at range r and bearing φ from the sensor that points most
//! nearly at it, with reading z (a range, metres), beam width β (the sensor's
//! aperture) and obstacle thickness α (one grid cell):
//! - r > min(z_max, z + α/2) or |φ| > β/2 → unknown: the prior ½;
//! - z < z_max and |r − z| < α/2 → occupied: [`InverseModelParams::p_occupied`];
//! - r ≤ z → free: [`InverseModelParams::p_free`].
//!
//! Sonar readings are ranges already. IR readings are raw values, turned into
//! a range by inverting the robot model's response table (after undoing the
//! sensor's nominal gain and offset); a value within the noise of the ambient
//! level means "nothing in range" (z = z_max).

use cogmap_config::{RobotModel, SensorKind};

use super::encoding::GridLayout;

/// The constants of the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InverseModelParams {
    /// P(occ) near the measured range.
    pub p_occupied: f64,
    /// P(occ) between the sensor and the measured range.
    pub p_free: f64,
    /// P(occ) elsewhere (the prior).
    pub p_unknown: f64,
}

impl Default for InverseModelParams {
    fn default() -> Self {
        InverseModelParams {
            p_occupied: 0.7,
            p_free: 0.3,
            p_unknown: 0.5,
        }
    }
}

/// How a raw reading becomes a range.
#[derive(Debug, Clone, PartialEq)]
enum RangeConversion {
    /// Sonar: the reading is the range; at or beyond `no_echo` nothing was seen.
    Sonar { no_echo: f64 },
    /// IR: `(value − offset)/gain` is looked up in the `[distance, value]`
    /// table; at or below `detection` nothing is in range.
    Ir {
        table: Vec<[f64; 2]>,
        detection: f64,
        gains: Vec<(f64, f64)>,
    },
}

/// Table 9.2 for one robot model and grid layout.
#[derive(Debug, Clone, PartialEq)]
pub struct InverseSensorModel {
    params: InverseModelParams,
    conversion: RangeConversion,
    /// The largest range the sensors report, metres.
    z_max: f64,
    /// Obstacle thickness α, metres.
    alpha: f64,
}

impl InverseSensorModel {
    /// The model for `model`'s range sensors, with obstacle thickness = one
    /// cell of `layout`. An IR reading counts as a detection above the noise
    /// floor plus three times `ir_noise_abs`, the additive noise σ of the IR
    /// readings in raw units (a figure of the sensors, measured on a real
    /// robot; in simulation, the robot file's `ir.noise_abs`).
    pub fn new(
        model: &RobotModel,
        layout: &GridLayout,
        ir_noise_abs: f64,
        params: InverseModelParams,
    ) -> InverseSensorModel {
        let (conversion, z_max) = match layout.sensor_kind {
            SensorKind::Ir => {
                let ir = &model.ir;
                let detection = ir.noise_floor + 3.0 * ir_noise_abs;
                let table = ir.response.clone();
                let z_max = ir_range(&table, detection).unwrap_or(ir.range_max);
                let gains = model
                    .sensors
                    .iter()
                    .filter(|s| s.kind != SensorKind::Bump)
                    .map(|s| (s.gain, s.offset))
                    .collect();
                (
                    RangeConversion::Ir {
                        table,
                        detection,
                        gains,
                    },
                    z_max,
                )
            }
            _ => {
                let sonar = &model.sonar;
                (
                    RangeConversion::Sonar {
                        no_echo: sonar.range_max - sonar.resolution,
                    },
                    sonar.range_max,
                )
            }
        };
        InverseSensorModel {
            params,
            conversion,
            z_max,
            alpha: layout.cell_size,
        }
    }

    /// The range for a raw reading of range sensor `sensor`, or `None` when nothing is in range.
    pub fn range(&self, sensor: usize, raw: f64) -> Option<f64> {
        match &self.conversion {
            RangeConversion::Sonar { no_echo } => (raw < *no_echo).then_some(raw.max(0.0)),
            RangeConversion::Ir {
                table,
                detection,
                gains,
            } => {
                let (gain, offset) = gains.get(sensor).copied().unwrap_or((1.0, 0.0));
                let gain = if gain.abs() > 1e-9 { gain } else { 1.0 };
                let value = (raw - offset) / gain;
                if value <= *detection {
                    None
                } else {
                    ir_range(table, value)
                }
            }
        }
    }

    /// P(occ) of `cell` given the raw readings of its three sensors (s1, s2, s3 of the layout).
    pub fn probability(&self, layout: &GridLayout, cell: usize, triple: [f64; 3]) -> f64 {
        let e = &layout.cells[cell];
        let sensor = e.sensors[e.nearest_slot];
        let geometry = &layout.sensors[sensor];
        let (dx, dy) = (e.center.0 - geometry.x, e.center.1 - geometry.y);
        let r = dx.hypot(dy);
        let phi = cogmap_config::geom::normalize_angle(dy.atan2(dx) - geometry.heading);
        let z = self.range(sensor, triple[e.nearest_slot]);
        let z_or_max = z.unwrap_or(self.z_max);
        if r > self.z_max.min(z_or_max + self.alpha / 2.0) || phi.abs() > geometry.aperture / 2.0 {
            self.params.p_unknown
        } else if z.is_some() && (r - z_or_max).abs() < self.alpha / 2.0 {
            self.params.p_occupied
        } else if r <= z_or_max {
            self.params.p_free
        } else {
            self.params.p_unknown
        }
    }
}

/// The distance at which a decreasing `[distance, value]` table reaches
/// `value` (linear interpolation; the first distance above the table).
fn ir_range(table: &[[f64; 2]], value: f64) -> Option<f64> {
    let first = table.first()?;
    if value >= first[1] {
        return Some(first[0]);
    }
    for pair in table.windows(2) {
        let ([d0, v0], [d1, v1]) = (pair[0], pair[1]);
        if value <= v0 && value >= v1 {
            let t = if (v0 - v1).abs() > 1e-12 {
                (v0 - value) / (v0 - v1)
            } else {
                0.0
            };
            return Some(d0 + t * (d1 - d0));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sonar_cells_are_free_before_occupied_at_and_unknown_beyond_the_echo() {
        let model = RobotModel::resolve("nomad200").expect("preset");
        let layout = GridLayout::new(&model).expect("layout");
        let inverse = InverseSensorModel::new(&model, &layout, 5.0, InverseModelParams::default());
        // Cells straight ahead along the x axis (row j = 13 is just left of it).
        let j = 13;
        let probability_at = |i: usize, range: f64| {
            let cell = layout.index(i, j);
            inverse.probability(&layout, cell, [range; 3])
        };
        // An echo at 1.0 m from the front sonar (at x = 0.25): obstacle near x = 1.25.
        let echo = 1.0;
        let (x_free, _) = layout.cell_center(20, j); // x ≈ 0.845
        let (x_hit, _) = layout.cell_center(23, j); // x ≈ 1.235
        let (x_beyond, _) = layout.cell_center(27, j); // x ≈ 1.755
        assert!(x_free - 0.25 < echo && (x_hit - 0.25 - echo).abs() < 0.065);
        assert!(x_beyond - 0.25 > echo + 0.065);
        assert_eq!(probability_at(20, echo), 0.3);
        assert_eq!(probability_at(23, echo), 0.7);
        assert_eq!(probability_at(27, echo), 0.5);
        // No echo: free all along the beam inside the grid.
        assert_eq!(probability_at(27, 6.5), 0.3);
    }

    #[test]
    fn ir_values_invert_the_response_table() {
        let model = RobotModel::resolve("khepera").expect("preset");
        let layout = GridLayout::new(&model).expect("layout");
        let inverse = InverseSensorModel::new(&model, &layout, 5.0, InverseModelParams::default());
        // Sensor 3 is the reference (gain 1, offset 0).
        let d = inverse.range(3, 450.0).expect("in range");
        assert!((d - 0.020).abs() < 1e-12);
        let d = inverse.range(3, 362.5).expect("in range");
        assert!((d - 0.025).abs() < 1e-12);
        assert_eq!(inverse.range(3, 1023.0), Some(0.008));
        assert_eq!(inverse.range(3, 82.0), None);
        // Sensor 0 reads 0.92·v + 18: its gain and offset are undone.
        let d = inverse.range(0, 0.92 * 450.0 + 18.0).expect("in range");
        assert!((d - 0.020).abs() < 1e-12);
    }
}
