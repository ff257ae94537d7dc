//! The local occupancy grid 𝒢 (paper §III-A2): one network activation per
//! cell, integrated over time with Bayes' rule, registered by odometry.
//!
//! - [`GridInterpreter`] evaluates the network on every cell of the n×n grid
//!   for one set of readings. It is batched and precomputed: θ and d of a cell
//!   never change, so their contribution to the first hidden layer (plus its
//!   bias) is computed once per cell; a frame then costs three multiply-adds
//!   per first-layer unit per cell, plus the upper layers.
//! - [`OccupancyGrid`] integrates successive interpretations in log-odds,
//!   l ← clamp(l + ln(p/(1−p)), ±l_max) (docs/architecture.md §9), which for an unclamped
//!   cell is exactly the paper's product formula.
//!
//! **Registration choice: a world-fixed patch.** The integrated log-odds live
//! in a `2n × 2n` patch of cells of the grid's size, axis-aligned in the
//! odometry frame. Each update moves the patch by whole cells to stay centred
//! on the robot (an exact shift, no resampling blur), then updates every patch
//! cell whose centre lies inside the robot's current n×n footprint with the
//! probability of the local cell it falls in — each patch cell once per frame.
//! The robot-frame view that moves and rotates with the robot (what boundary
//! following reads) is sampled from the patch on demand. Resampling an
//! integrated robot-frame grid at every step instead would smear it and, for
//! motions under half a cell, drag static walls along with the robot. The
//! price of the fixed patch is quantization: a local cell maps to the patch
//! cell holding its centre, so a boundary can appear up to half a cell off.

use cogmap_config::Pose;

use super::encoding::{GridError, GridLayout};
use super::file::TrainedNetwork;
#[cfg(doc)]
use super::network::sigmoid;
use super::network::Network;

/// The network, precomputed for one grid layout.
///
/// Evaluation runs unit by unit over all cells at once (structure of arrays),
/// so the inner loops are plain element-wise loops the compiler vectorizes,
/// in `f32` (twice the lanes of `f64`) with [`fast_sigmoid_f32`]; the
/// probabilities agree with [`Network::predict`] to about 1e-6, far below
/// what the network's own error makes meaningful.
#[derive(Debug, Clone)]
pub struct GridInterpreter {
    layout: GridLayout,
    /// First hidden layer size.
    first_units: usize,
    /// Unit-major: `cell_offsets[u·cells + c]` = bias_u + w_uθ·θ_c + w_ud·d_c,
    /// the part of unit u's input that never changes for cell c.
    cell_offsets: Vec<f32>,
    /// Per first-layer unit: the weights of s1, s2, s3.
    sensor_weights: Vec<[f32; 3]>,
    /// Upper layers (after the first hidden one): units, inputs, row-major weights, biases.
    upper: Vec<UpperLayer>,
}

/// A layer above the first hidden one, flattened for the grid loop.
#[derive(Debug, Clone)]
struct UpperLayer {
    units: usize,
    inputs: usize,
    /// Row-major `units × inputs`.
    weights: Vec<f32>,
    bias: Vec<f32>,
}

/// e^x in `f32` for |x| ≤ 87 by range reduction to 2^k·e^r, |r| ≤ ln2/2,
/// and a degree-6 Taylor polynomial (relative error about 2e-7);
/// branch-free so that loops over cells vectorize.
#[inline]
fn fast_exp_f32(x: f32) -> f32 {
    // 1.5·2^23: adding it rounds to an integer and leaves that integer in the
    // low mantissa bits, without a call to `round` (not inlined on baseline
    // x86-64) or a float-to-int conversion (which does not vectorize).
    const SHIFTER: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 87.0);
    let shifted = x * std::f32::consts::LOG2_E + SHIFTER;
    let k = shifted - SHIFTER;
    let r = x - k * std::f32::consts::LN_2;
    let mut p = 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    // 2^k: (2^22 + k + 127) shifted into the exponent field keeps k + 127.
    p * f32::from_bits(shifted.to_bits().wrapping_add(127) << 23)
}

/// The logistic function in `f32`; agrees with [`sigmoid`] to about 1e-7.
#[inline]
pub fn fast_sigmoid_f32(a: f32) -> f32 {
    1.0 / (1.0 + fast_exp_f32(-a))
}

impl GridInterpreter {
    /// Prepares `trained` for the grid of `layout` (same robot, checked when the file was loaded).
    pub fn new(trained: &TrainedNetwork, layout: &GridLayout) -> GridInterpreter {
        let mut layout = layout.clone();
        // Feed the network exactly as it was trained.
        layout.normalization = trained.normalization;
        for e in &mut layout.cells {
            e.theta_input = layout.normalization.theta(e.theta);
            e.distance_input = layout.normalization.distance(e.distance);
        }
        Self::from_network(&trained.network, layout)
    }

    /// Prepares a bare network for a layout whose normalization it was trained with.
    pub fn from_network(network: &Network, layout: GridLayout) -> GridInterpreter {
        let first = &network.layers[0];
        let first_units = first.units();
        let mut cell_offsets = Vec::with_capacity(layout.cells.len() * first_units);
        for u in 0..first_units {
            for e in &layout.cells {
                cell_offsets.push(
                    (first.bias[u]
                        + first.weights[(u, 3)] * e.theta_input
                        + first.weights[(u, 4)] * e.distance_input) as f32,
                );
            }
        }
        let sensor_weights = (0..first_units)
            .map(|u| {
                [
                    first.weights[(u, 0)] as f32,
                    first.weights[(u, 1)] as f32,
                    first.weights[(u, 2)] as f32,
                ]
            })
            .collect();
        let upper = network.layers[1..]
            .iter()
            .map(|l| UpperLayer {
                units: l.units(),
                inputs: l.inputs(),
                weights: (0..l.units())
                    .flat_map(|r| (0..l.inputs()).map(move |c| (r, c)))
                    .map(|(r, c)| l.weights[(r, c)] as f32)
                    .collect(),
                bias: l.bias.iter().map(|&b| b as f32).collect(),
            })
            .collect();
        GridInterpreter {
            layout,
            first_units,
            cell_offsets,
            sensor_weights,
            upper,
        }
    }

    /// The grid layout (with the network's normalization).
    pub fn layout(&self) -> &GridLayout {
        &self.layout
    }

    /// Prob(occ | s) of every cell (index `j·n + i`) into `out`, for the range
    /// readings of one frame (in read-out order, bumps left out).
    pub fn interpret_into(&self, readings: &[f64], out: &mut [f64]) -> Result<(), GridError> {
        self.layout.check_readings(readings)?;
        let cells = self.layout.cells.len();
        if out.len() != cells {
            return Err(GridError::ReadingCount {
                expected: cells,
                found: out.len(),
            });
        }
        let norm = &self.layout.normalization;
        // s1, s2, s3 of every cell, gathered once.
        let mut s = vec![0.0f32; 3 * cells];
        {
            let (s1, rest) = s.split_at_mut(cells);
            let (s2, s3) = rest.split_at_mut(cells);
            for (e, ((v1, v2), v3)) in self
                .layout
                .cells
                .iter()
                .zip(s1.iter_mut().zip(s2.iter_mut()).zip(s3.iter_mut()))
            {
                *v1 = norm.sensor(readings[e.sensors[0]]) as f32;
                *v2 = norm.sensor(readings[e.sensors[1]]) as f32;
                *v3 = norm.sensor(readings[e.sensors[2]]) as f32;
            }
        }
        let (s1, rest) = s.split_at(cells);
        let (s2, s3) = rest.split_at(cells);
        let mut below = vec![0.0f32; self.first_units * cells];
        for ((w, offsets), act) in self
            .sensor_weights
            .iter()
            .zip(self.cell_offsets.chunks_exact(cells))
            .zip(below.chunks_exact_mut(cells))
        {
            for ((((a, off), x1), x2), x3) in act.iter_mut().zip(offsets).zip(s1).zip(s2).zip(s3) {
                *a = fast_sigmoid_f32(off + w[0] * x1 + w[1] * x2 + w[2] * x3);
            }
        }
        for layer in &self.upper {
            let mut above = vec![0.0f32; layer.units * cells];
            for ((acc, row), &bias) in above
                .chunks_exact_mut(cells)
                .zip(layer.weights.chunks_exact(layer.inputs))
                .zip(&layer.bias)
            {
                acc.iter_mut().for_each(|a| *a = bias);
                for (&w, input) in row.iter().zip(below.chunks_exact(cells)) {
                    for (a, x) in acc.iter_mut().zip(input) {
                        *a += w * x;
                    }
                }
                acc.iter_mut().for_each(|a| *a = fast_sigmoid_f32(*a));
            }
            below = above;
        }
        for (o, &p) in out.iter_mut().zip(&below[..cells]) {
            *o = f64::from(p);
        }
        Ok(())
    }

    /// Prob(occ | s) of every cell, allocated.
    pub fn interpret(&self, readings: &[f64]) -> Result<Vec<f64>, GridError> {
        let mut out = vec![0.0; self.layout.cells.len()];
        self.interpret_into(readings, &mut out)?;
        Ok(out)
    }
}

/// ln(p / (1 − p)), with p kept inside (0, 1).
pub fn log_odds(p: f64) -> f64 {
    let p = p.clamp(1e-9, 1.0 - 1e-9);
    (p / (1.0 - p)).ln()
}

/// P = 1 − 1/(1 + e^l).
pub fn probability(l: f64) -> f64 {
    1.0 - 1.0 / (1.0 + l.exp())
}

/// The time-integrated local grid, registered by odometry (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    /// Cells per side of the local grid (the patch is `2n`).
    n: usize,
    /// Side of a cell, metres.
    cell_size: f64,
    /// Log-odds clamp.
    l_max: f64,
    /// Cells per side of the patch.
    side: usize,
    /// Odometry-frame cell coordinates of the patch's cell (0, 0).
    origin: (i64, i64),
    /// Log-odds, `side × side`, index `row·side + col`; 0 = unknown (P = ½).
    log_odds: Vec<f64>,
    /// The pose of the last update, for the robot-frame view.
    pose: Option<Pose>,
}

impl OccupancyGrid {
    /// An empty grid (every cell P = ½) for `n × n` cells of `cell_size` metres.
    pub fn new(n: usize, cell_size: f64, l_max: f64) -> OccupancyGrid {
        let side = 2 * n.max(1);
        OccupancyGrid {
            n,
            cell_size,
            l_max,
            side,
            origin: (0, 0),
            log_odds: vec![0.0; side * side],
            pose: None,
        }
    }

    /// Cells per side of the local grid.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Side of a cell, metres.
    pub fn cell_size(&self) -> f64 {
        self.cell_size
    }

    /// The odometry pose of the last update.
    pub fn pose(&self) -> Option<Pose> {
        self.pose
    }

    /// Forgets everything (e.g. when a new obstacle is modelled).
    pub fn clear(&mut self) {
        self.log_odds.iter_mut().for_each(|l| *l = 0.0);
        self.pose = None;
    }

    fn world_cell(&self, x: f64, y: f64) -> (i64, i64) {
        (
            (x / self.cell_size).floor() as i64,
            (y / self.cell_size).floor() as i64,
        )
    }

    fn patch_index(&self, (cx, cy): (i64, i64)) -> Option<usize> {
        let col = cx - self.origin.0;
        let row = cy - self.origin.1;
        let side = self.side as i64;
        (0..side)
            .contains(&col)
            .then_some(())
            .filter(|_| (0..side).contains(&row))
            .map(|_| (row * side + col) as usize)
    }

    /// Moves the patch by whole cells so that it is centred on `pose`.
    fn recentre(&mut self, pose: Pose) {
        let (rx, ry) = self.world_cell(pose.x, pose.y);
        let half = (self.side / 2) as i64;
        let new_origin = (rx - half, ry - half);
        if new_origin == self.origin {
            return;
        }
        let side = self.side as i64;
        let mut shifted = vec![0.0; self.log_odds.len()];
        for row in 0..side {
            for col in 0..side {
                let world = (new_origin.0 + col, new_origin.1 + row);
                if let Some(old) = self.patch_index(world) {
                    shifted[(row * side + col) as usize] = self.log_odds[old];
                }
            }
        }
        self.log_odds = shifted;
        self.origin = new_origin;
    }

    /// Integrates one interpretation: `probabilities` (index `j·n + i`, robot
    /// frame) seen at odometry pose `pose`.
    pub fn update(&mut self, pose: Pose, probabilities: &[f64]) -> Result<(), GridError> {
        if probabilities.len() != self.n * self.n {
            return Err(GridError::ReadingCount {
                expected: self.n * self.n,
                found: probabilities.len(),
            });
        }
        if let Some(index) = probabilities.iter().position(|p| !p.is_finite()) {
            return Err(GridError::NonFiniteReading { index });
        }
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite()) {
            return Err(GridError::NonFinitePose);
        }
        if self.pose.is_none() {
            self.origin = {
                let (rx, ry) = self.world_cell(pose.x, pose.y);
                let half = (self.side / 2) as i64;
                (rx - half, ry - half)
            };
        }
        self.recentre(pose);
        let half_extent = self.n as f64 * self.cell_size / 2.0;
        let side = self.side as i64;
        let evidence: Vec<f64> = probabilities.iter().map(|&p| log_odds(p)).collect();
        let (sin, cos) = pose.theta.sin_cos();
        // Only patch cells within the footprint's bounding circle can fall in it.
        let reach = half_extent * std::f64::consts::SQRT_2;
        let (lo_x, lo_y) = self.world_cell(pose.x - reach, pose.y - reach);
        let (hi_x, hi_y) = self.world_cell(pose.x + reach, pose.y + reach);
        let cols = (lo_x - self.origin.0).max(0)..=(hi_x - self.origin.0).min(side - 1);
        let rows = (lo_y - self.origin.1).max(0)..=(hi_y - self.origin.1).min(side - 1);
        for row in rows {
            let wy = (self.origin.1 + row) as f64 * self.cell_size + self.cell_size / 2.0 - pose.y;
            for col in cols.clone() {
                let wx =
                    (self.origin.0 + col) as f64 * self.cell_size + self.cell_size / 2.0 - pose.x;
                // The world point in the robot frame (Pose::inverse_transform_point).
                let bx = cos * wx + sin * wy;
                let by = -sin * wx + cos * wy;
                if bx.abs() >= half_extent || by.abs() >= half_extent {
                    continue;
                }
                let i = (((bx + half_extent) / self.cell_size) as usize).min(self.n - 1);
                let j = (((by + half_extent) / self.cell_size) as usize).min(self.n - 1);
                let l = &mut self.log_odds[(row * side + col) as usize];
                *l = (*l + evidence[j * self.n + i]).clamp(-self.l_max, self.l_max);
            }
        }
        self.pose = Some(pose);
        Ok(())
    }

    /// The integrated P(occ) of the odometry-frame point `(x, y)`; ½ where nothing is known.
    pub fn probability_at(&self, x: f64, y: f64) -> f64 {
        self.patch_index(self.world_cell(x, y))
            .map_or(0.5, |k| probability(self.log_odds[k]))
    }

    /// The integrated grid in the robot frame of the last update (index
    /// `j·n + i`, as the interpretation): the view that moves and rotates with
    /// the robot. All ½ before the first update.
    pub fn robot_frame(&self) -> Vec<f64> {
        let Some(pose) = self.pose else {
            return vec![0.5; self.n * self.n];
        };
        let half = self.n as f64 / 2.0;
        let mut out = Vec::with_capacity(self.n * self.n);
        for j in 0..self.n {
            for i in 0..self.n {
                let bx = (i as f64 + 0.5 - half) * self.cell_size;
                let by = (j as f64 + 0.5 - half) * self.cell_size;
                let (wx, wy) = pose.transform_point(bx, by);
                out.push(self.probability_at(wx, wy));
            }
        }
        out
    }
}

/// The pure core of the interpretation actor: the network run over the
/// whole grid for each frame, integrated into the registered grid.
#[derive(Debug, Clone)]
pub struct LocalGridBuilder {
    interpreter: GridInterpreter,
    grid: OccupancyGrid,
    /// The latest single-frame interpretation (reused buffer).
    latest: Vec<f64>,
}

impl LocalGridBuilder {
    /// A builder for `trained` on `layout`, clamping log-odds at ±`l_max`.
    pub fn new(trained: &TrainedNetwork, layout: &GridLayout, l_max: f64) -> LocalGridBuilder {
        let interpreter = GridInterpreter::new(trained, layout);
        let n = layout.n;
        LocalGridBuilder {
            interpreter,
            grid: OccupancyGrid::new(n, layout.cell_size, l_max),
            latest: vec![0.5; n * n],
        }
    }

    /// Interprets one frame's range readings (read-out order, bumps left
    /// out) taken at odometry pose `pose`, and integrates them.
    pub fn observe(&mut self, pose: Pose, readings: &[f64]) -> Result<(), GridError> {
        self.interpreter
            .interpret_into(readings, &mut self.latest)?;
        self.grid.update(pose, &self.latest)
    }

    /// The integrated grid in the robot frame of the last frame (index `j·n + i`).
    pub fn robot_frame(&self) -> Vec<f64> {
        self.grid.robot_frame()
    }

    /// The latest frame's interpretation alone (no integration).
    pub fn latest(&self) -> &[f64] {
        &self.latest
    }

    /// The integrated, registered grid.
    pub fn grid(&self) -> &OccupancyGrid {
        &self.grid
    }

    /// Starts afresh (a new obstacle to model).
    pub fn clear(&mut self) {
        self.grid.clear();
        self.latest.iter_mut().for_each(|p| *p = 0.5);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cogmap_config::geom::Rect;
    use cogmap_config::RobotModel;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    #[test]
    fn batched_grid_matches_the_plain_forward_pass() {
        let model = RobotModel::resolve("nomad200").expect("preset");
        let layout = GridLayout::new(&model).expect("layout");
        let network = Network::random(&[3, 2], 1.0, &mut Pcg64::seed_from_u64(5));
        let interpreter = GridInterpreter::from_network(&network, layout.clone());
        let readings: Vec<f64> = (0..layout.sensors.len())
            .map(|k| 0.2 + 0.37 * (k % 16) as f64)
            .collect();
        let grid = interpreter
            .interpret(&readings)
            .expect("one reading per range sensor");
        assert_eq!(grid.len(), 28 * 28);
        for (cell, p) in grid.iter().enumerate() {
            let expected = network.predict(&layout.input(cell, &readings));
            assert!(
                (p - expected).abs() < 1e-5,
                "cell {cell}: {p} vs {expected}"
            );
        }
        assert!(interpreter.interpret(&readings[..15]).is_err());
        // The IR ring's readings (after the sonars) do not move the network's grid.
        let mut ir_changed = readings.clone();
        for (k, used) in layout.used.iter().enumerate() {
            if !used {
                ir_changed[k] = 0.0;
            }
        }
        assert_eq!(
            interpreter.interpret(&ir_changed).expect("same count"),
            grid
        );
    }

    #[test]
    fn fast_sigmoid_is_the_logistic_function() {
        for k in -4000..=4000 {
            let a = k as f64 * 0.01;
            let exact = crate::neural::network::sigmoid(a);
            assert!(
                (f64::from(fast_sigmoid_f32(a as f32)) - exact).abs() < 1e-6,
                "a = {a}"
            );
        }
        assert!(fast_sigmoid_f32(-1e30) >= 0.0 && fast_sigmoid_f32(1e30) <= 1.0);
    }

    #[test]
    fn bayes_integration_agrees_with_the_product_formula() {
        let ps = [0.7, 0.6, 0.8, 0.35, 0.9];
        let mut grid = OccupancyGrid::new(2, 1.0, 100.0);
        let pose = Pose::new(0.3, 0.3, 0.0);
        for p in ps {
            grid.update(pose, &[p; 4]).expect("4 cells");
        }
        let product: f64 = ps.iter().map(|p| p / (1.0 - p)).product();
        let paper = 1.0 - 1.0 / (1.0 + product);
        for p in grid.robot_frame() {
            assert!((p - paper).abs() < 1e-12, "{p} vs {paper}");
        }
    }

    #[test]
    fn clamping_keeps_the_grid_changeable() {
        let mut grid = OccupancyGrid::new(2, 1.0, 2.0);
        let pose = Pose::new(0.0, 0.0, 0.0);
        for _ in 0..50 {
            grid.update(pose, &[0.99; 4]).expect("4 cells");
        }
        assert!((grid.robot_frame()[0] - probability(2.0)).abs() < 1e-12);
        // Two free readings bring it back below ½ at once.
        grid.update(pose, &[0.1; 4]).expect("4 cells");
        assert!(grid.robot_frame()[0] < 0.5);
    }

    /// Exact perception of a wall: P = 0.9 for local cells whose centre lies in
    /// the wall, 0.2 elsewhere.
    fn perceive(wall: &Rect, truth: Pose, n: usize, cell: f64) -> Vec<f64> {
        let half = n as f64 / 2.0;
        let mut out = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (wx, wy) = truth.transform_point(
                    (i as f64 + 0.5 - half) * cell,
                    (j as f64 + 0.5 - half) * cell,
                );
                out.push(if wall.contains(wx, wy) { 0.9 } else { 0.2 });
            }
        }
        out
    }

    #[test]
    fn registration_keeps_a_static_wall_in_the_same_world_cells() {
        let (n, cell) = (14, 0.01);
        let wall = Rect::from([0.0, 0.05, 0.30, 0.07]);
        let mut grid = OccupancyGrid::new(n, cell, 4.6);
        // The robot drives along the wall in small steps (a third of a cell),
        // wobbling in heading.
        for step in 0..60 {
            let t = step as f64;
            let pose = Pose::new(0.05 + t * 0.0033, 0.0, 0.15 * (t * 0.3).sin());
            grid.update(pose, &perceive(&wall, pose, n, cell))
                .expect("n² cells");
        }
        let pose = grid.pose().expect("updated");
        // In the world: cells well inside the wall and in its reach are
        // occupied, cells well away from it are free.
        for k in 0..10 {
            let x = pose.x - 0.04 + 0.008 * k as f64;
            assert!(grid.probability_at(x, 0.06) > 0.9, "wall at x = {x}");
            assert!(grid.probability_at(x, 0.02) < 0.1, "free at x = {x}");
        }
        // In the robot frame view: every cell over 0.5 lies on the wall (±1 cell).
        let view = grid.robot_frame();
        let half = n as f64 / 2.0;
        let mut occupied = 0;
        for j in 0..n {
            for i in 0..n {
                if view[j * n + i] > 0.5 {
                    occupied += 1;
                    let (wx, wy) = pose.transform_point(
                        (i as f64 + 0.5 - half) * cell,
                        (j as f64 + 0.5 - half) * cell,
                    );
                    assert!(wall.distance_to(wx, wy) <= cell * 1.5, "({wx}, {wy})");
                }
            }
        }
        assert!(
            occupied >= n,
            "the wall shows in the view ({occupied} cells)"
        );

        // Turning on the spot by a quarter turn to the left keeps the wall
        // where it is in the world, and the view turns with the robot: the
        // wall, on the view's left (+y) before, is now in front (+x).
        let before: Vec<f64> = (0..10)
            .map(|k| grid.probability_at(pose.x - 0.04 + 0.008 * k as f64, 0.06))
            .collect();
        for step in 1..=20 {
            let angle = pose.theta + step as f64 * std::f64::consts::FRAC_PI_2 / 20.0;
            let turned = Pose::new(pose.x, pose.y, angle);
            grid.update(turned, &perceive(&wall, turned, n, cell))
                .expect("n² cells");
        }
        for (k, p) in before.iter().enumerate() {
            let x = pose.x - 0.04 + 0.008 * k as f64;
            assert!(
                *p > 0.9 && grid.probability_at(x, 0.06) > 0.9,
                "wall at x = {x}"
            );
            assert!(grid.probability_at(x, 0.02) < 0.1, "free at x = {x}");
        }
        let view = grid.robot_frame();
        let occupied: Vec<usize> = (0..n * n).filter(|&c| view[c] > 0.5).collect();
        let in_front = occupied.iter().filter(|&&c| c % n >= n / 2).count();
        assert!(occupied.len() >= n, "{} occupied", occupied.len());
        assert_eq!(in_front, occupied.len(), "the wall is ahead now");
    }
}
