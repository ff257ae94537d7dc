//! Generation of the neural network's training and test patterns from the
//! simulator's sensor models (paper §III-A1), and evaluation of a network
//! against the hand-made inverse sensor model on such patterns.
//!
//! A pattern is made as in the paper: the robot is placed and oriented at
//! random in a known world (uniformly over the free space, its body clear of
//! every solid), the simulator's own sensor models read the world with their
//! noise (so the network learns what it will see), cells of the local grid
//! are sampled at random, and the target is whether the cell — a square
//! rotated with the robot — intersects an obstacle or the outside of the
//! bounds (an exact separating-axis test; touching does not count).
//!
//! The worlds are `cogmap_sim::builtin::training_worlds` for training and
//! `test_worlds` (distinct ones) for evaluation. This is ground truth: only
//! training and evaluation see it, never the learner.

use cogmap_actors::neural::encoding::GridLayout;
use cogmap_actors::neural::file::TrainedNetwork;
use cogmap_actors::neural::inverse_model::InverseSensorModel;
use cogmap_actors::neural::network::cross_entropy;
use cogmap_actors::neural::train::Dataset;
use std::path::{Path, PathBuf};

use cogmap_actors::neural::file::NetworkFileError;
use cogmap_config::geom::Rect;
use cogmap_config::{Config, Pose, RobotFile, RobotModel};
use cogmap_sim::scene::Scene;
use cogmap_sim::sensors::SensorSuite;
use cogmap_sim::World;
use rand::Rng;

/// Why patterns could not be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PatternError {
    /// No world to place the robot in.
    #[error("no world to generate patterns in")]
    NoWorld,
    /// The robot found no free pose in a world after many tries.
    #[error("world `{world}`: found no pose where a robot of radius {radius} m fits")]
    NoFreePose {
        /// The world's name.
        world: String,
        /// The robot's body radius, metres.
        radius: f64,
    },
}

/// Why the sensor-interpretation network could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum NetworkLoadError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The path as tried.
        path: PathBuf,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// The file was read but refused (corrupt, wrong version, other robot).
    #[error("{origin}: {source}")]
    Refused {
        /// The file, or `<shipped network for ROBOT>`.
        origin: String,
        /// Why the file was refused.
        #[source]
        source: NetworkFileError,
    },
    /// No file was given and no network ships for this robot model.
    #[error(
        "no network ships for robot `{0}`: train one with `cogmap train` and set `neural.network`"
    )]
    NoneShipped(String),
}

/// Reads and checks a network file for `model`.
pub fn load_network_file(
    path: &Path,
    model: &RobotModel,
) -> Result<TrainedNetwork, NetworkLoadError> {
    let text = std::fs::read_to_string(path).map_err(|source| NetworkLoadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    TrainedNetwork::from_json(&text, &model.name).map_err(|source| NetworkLoadError::Refused {
        origin: path.display().to_string(),
        source,
    })
}

/// The network the daemon uses for `model`: `explicit` if given (a command's
/// `--network`), else `neural.network` of the config (relative to the config
/// file's directory), else the network shipped for the model.
pub fn resolve_network(
    config: &Config,
    model: &RobotModel,
    explicit: Option<&Path>,
) -> Result<TrainedNetwork, NetworkLoadError> {
    if let Some(path) = explicit {
        return load_network_file(path, model);
    }
    if !config.neural.network.is_empty() {
        let path = Path::new(&config.neural.network);
        let path = match &config.base_dir {
            Some(dir) if path.is_relative() => dir.join(path),
            _ => path.to_path_buf(),
        };
        return load_network_file(&path, model);
    }
    let text = cogmap_config::networks::shipped(&model.name)
        .ok_or_else(|| NetworkLoadError::NoneShipped(model.name.clone()))?;
    TrainedNetwork::from_json(text, &model.name).map_err(|source| NetworkLoadError::Refused {
        origin: format!("<shipped network for {}>", model.name),
        source,
    })
}

/// The training (or test) worlds of a robot: the built-in set of its preset,
/// or for a robot file of another name the set of its scale.
pub fn worlds_for(
    model: &RobotModel,
    test: bool,
) -> Result<Vec<World>, cogmap_config::ConfigError> {
    use cogmap_sim::builtin;
    let by_name = if test {
        builtin::test_worlds(&model.name)
    } else {
        builtin::training_worlds(&model.name)
    };
    match by_name {
        Ok(worlds) => Ok(worlds),
        Err(_) if test => builtin::test_worlds_for_radius(model.body_radius),
        Err(_) => builtin::training_worlds_for_radius(model.body_radius),
    }
}

/// One pattern: a cell of the local grid, the raw readings of its three
/// sensors, and the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pattern {
    /// Cell index `j·n + i` in the layout.
    pub cell: usize,
    /// Raw readings of the cell's s1, s2, s3.
    pub triple: [f64; 3],
    /// Whether the cell intersects an obstacle (or the outside of the bounds).
    pub occupied: bool,
}

/// Tries to find a free pose before giving up on a world.
const MAX_PLACEMENT_TRIES: usize = 10_000;

/// A random pose in `world` where the body (plus a 2 % margin) touches nothing.
pub fn random_free_pose(
    world: &World,
    scene: &Scene,
    radius: f64,
    rng: &mut impl Rng,
) -> Result<Pose, PatternError> {
    let b = world.bounds;
    let margin = radius * 1.02;
    if b.width() > 2.0 * margin && b.height() > 2.0 * margin {
        for _ in 0..MAX_PLACEMENT_TRIES {
            let x = rng.random_range(b.x0 + margin..b.x1 - margin);
            let y = rng.random_range(b.y0 + margin..b.y1 - margin);
            if !scene.circle_collides(x, y, margin) {
                let theta = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                return Ok(Pose::new(x, y, theta));
            }
        }
    }
    Err(PatternError::NoFreePose {
        world: world.name.clone(),
        radius,
    })
}

/// The corners of a robot-frame cell centred at `center` with side `size`, in the world.
fn cell_corners(pose: Pose, center: (f64, f64), size: f64) -> [(f64, f64); 4] {
    let h = size / 2.0;
    [(-h, -h), (h, -h), (h, h), (-h, h)]
        .map(|(dx, dy)| pose.transform_point(center.0 + dx, center.1 + dy))
}

/// Whether the convex polygon `corners` and the rectangle overlap with positive
/// area (separating axis theorem over the rectangle's and the square's axes).
fn square_overlaps_rect(corners: &[(f64, f64); 4], theta: f64, r: &Rect) -> bool {
    let rect_corners = [(r.x0, r.y0), (r.x1, r.y0), (r.x1, r.y1), (r.x0, r.y1)];
    let (s, c) = theta.sin_cos();
    let axes = [(1.0, 0.0), (0.0, 1.0), (c, s), (-s, c)];
    axes.iter().all(|&(ax, ay)| {
        let project = |points: &[(f64, f64); 4]| {
            points
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    let v = p.0 * ax + p.1 * ay;
                    (lo.min(v), hi.max(v))
                })
        };
        let (a0, a1) = project(corners);
        let (b0, b1) = project(&rect_corners);
        // Strict: projections that only touch are separated.
        a0 < b1 - 1e-12 && b0 < a1 - 1e-12
    })
}

/// The target: whether the robot-frame cell at `center` intersects the solid.
pub fn cell_occupied(world: &World, pose: Pose, center: (f64, f64), size: f64) -> bool {
    let corners = cell_corners(pose, center, size);
    let b = world.bounds;
    let outside = corners.iter().any(|&(x, y)| {
        x < b.x0 - 1e-12 || x > b.x1 + 1e-12 || y < b.y0 - 1e-12 || y > b.y1 + 1e-12
    });
    outside
        || world
            .obstacle_rects()
            .any(|r| square_overlaps_rect(&corners, pose.theta, &r))
}

/// The worlds, each with its ray-casting scene.
pub struct PatternSource {
    layout: GridLayout,
    suite: SensorSuite,
    body_radius: f64,
    worlds: Vec<(World, Scene)>,
}

impl PatternSource {
    /// Prepares generation for the robot of `robot` (its sensors simulated
    /// with the file's noise) in `worlds`.
    pub fn new(
        robot: &RobotFile,
        layout: &GridLayout,
        worlds: Vec<World>,
    ) -> Result<PatternSource, PatternError> {
        if worlds.is_empty() {
            return Err(PatternError::NoWorld);
        }
        Ok(PatternSource {
            layout: layout.clone(),
            suite: SensorSuite::new(&robot.model, &robot.physics),
            body_radius: robot.model.body_radius,
            worlds: worlds
                .into_iter()
                .map(|w| {
                    let scene = Scene::new(&w);
                    (w, scene)
                })
                .collect(),
        })
    }

    /// `count` patterns, `cells_per_pose` random cells per random pose;
    /// `on_pose` is told how many patterns exist so far (for a progress bar).
    pub fn generate(
        &self,
        count: usize,
        cells_per_pose: usize,
        rng: &mut impl Rng,
        on_progress: &mut dyn FnMut(usize),
    ) -> Result<Vec<Pattern>, PatternError> {
        let cells = self.layout.cells.len();
        let mut patterns = Vec::with_capacity(count);
        while patterns.len() < count {
            let (world, scene) = &self.worlds[rng.random_range(0..self.worlds.len())];
            let pose = random_free_pose(world, scene, self.body_radius, rng)?;
            let (readings, _bumps) = self.suite.read(scene, pose, rng);
            for _ in 0..cells_per_pose.min(count - patterns.len()) {
                let cell = rng.random_range(0..cells);
                let e = &self.layout.cells[cell];
                patterns.push(Pattern {
                    cell,
                    triple: e.sensors.map(|k| readings[k]),
                    occupied: cell_occupied(world, pose, e.center, self.layout.cell_size),
                });
            }
            on_progress(patterns.len());
        }
        Ok(patterns)
    }
}

/// Normalized network inputs and targets of `patterns`.
pub fn dataset(layout: &GridLayout, patterns: &[Pattern]) -> Dataset {
    let mut data = Dataset::default();
    for p in patterns {
        data.push(layout.input_from_triple(p.cell, p.triple), p.occupied);
    }
    data
}

/// A network and the inverse model compared on the same patterns.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// Mean cross-entropy (natural log, per pattern) of the network.
    pub cross_entropy: f64,
    /// Share of patterns the network classifies right at 0.5.
    pub accuracy: f64,
    /// The same for the inverse sensor model.
    pub baseline_cross_entropy: f64,
    /// Share of patterns the inverse sensor model classifies right at 0.5.
    pub baseline_accuracy: f64,
    /// Mean |y − o| of the network per cell (`j·n + i`); 0 where no pattern fell.
    pub cell_mean_error: Vec<f64>,
    /// Patterns evaluated.
    pub patterns: usize,
}

/// Evaluates `trained` and `inverse` on `patterns`.
pub fn evaluate(
    trained: &TrainedNetwork,
    layout: &GridLayout,
    inverse: &InverseSensorModel,
    patterns: &[Pattern],
) -> Evaluation {
    let mut layout = layout.clone();
    layout.normalization = trained.normalization;
    for e in &mut layout.cells {
        e.theta_input = layout.normalization.theta(e.theta);
        e.distance_input = layout.normalization.distance(e.distance);
    }
    let cells = layout.cells.len();
    let (mut ce, mut right, mut base_ce, mut base_right) = (0.0, 0usize, 0.0, 0usize);
    let mut error_sum = vec![0.0; cells];
    let mut error_count = vec![0usize; cells];
    for p in patterns {
        let target = if p.occupied { 1.0 } else { 0.0 };
        let y = trained
            .network
            .predict(&layout.input_from_triple(p.cell, p.triple));
        let b = inverse.probability(&layout, p.cell, p.triple);
        ce += cross_entropy(y, target);
        base_ce += cross_entropy(b, target);
        right += usize::from((y > 0.5) == p.occupied);
        base_right += usize::from((b > 0.5) == p.occupied);
        error_sum[p.cell] += (y - target).abs();
        error_count[p.cell] += 1;
    }
    let n = patterns.len().max(1) as f64;
    Evaluation {
        cross_entropy: ce / n,
        accuracy: right as f64 / n,
        baseline_cross_entropy: base_ce / n,
        baseline_accuracy: base_right as f64 / n,
        cell_mean_error: error_sum
            .iter()
            .zip(&error_count)
            .map(|(s, &c)| if c > 0 { s / c as f64 } else { 0.0 })
            .collect(),
        patterns: patterns.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cogmap_sim::Obstacle;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    fn world() -> World {
        World {
            name: "box".into(),
            bounds: Rect::from([0.0, 0.0, 1.0, 1.0]),
            start: Pose::new(0.5, 0.5, 0.0),
            obstacles: vec![Obstacle {
                rect: Rect::from([0.6, 0.4, 0.8, 0.6]),
            }],
        }
    }

    #[test]
    fn the_target_is_the_exact_cell_obstacle_intersection() {
        let w = world();
        let pose = Pose::new(0.5, 0.5, 0.0);
        // A 0.1 m cell centred 0.1 ahead: spans x 0.55..0.65, hits the obstacle.
        assert!(cell_occupied(&w, pose, (0.1, 0.0), 0.1));
        // Touching the obstacle's face exactly does not count.
        assert!(!cell_occupied(&w, pose, (0.05, 0.0), 0.1));
        // Rotated 45°, a cell whose bounding box reaches into the obstacle
        // but whose square does not: centre (0.55, 0.65), half-diagonal 0.0707.
        let turned = Pose::new(0.5, 0.5, std::f64::consts::FRAC_PI_4);
        let (bx, by) = turned.inverse_transform_point(0.55, 0.67);
        assert!(!cell_occupied(&w, turned, (bx, by), 0.1));
        let (bx, by) = turned.inverse_transform_point(0.60, 0.62);
        assert!(cell_occupied(&w, turned, (bx, by), 0.1));
        // Reaching out of the bounds counts as occupied.
        assert!(cell_occupied(&w, pose, (0.46, -0.2), 0.1));
    }

    #[test]
    fn patterns_come_from_free_poses_with_both_classes() {
        let robot = RobotFile::resolve("khepera").expect("preset");
        let layout = GridLayout::new(&robot.model).expect("layout");
        let worlds = cogmap_sim::builtin::training_worlds("khepera").expect("built-in");
        let source = PatternSource::new(&robot, &layout, worlds).expect("worlds");
        let mut rng = Pcg64::seed_from_u64(1);
        let patterns = source
            .generate(2_000, 16, &mut rng, &mut |_| {})
            .expect("free space");
        assert_eq!(patterns.len(), 2_000);
        let occupied = patterns.iter().filter(|p| p.occupied).count();
        assert!(occupied > 50 && occupied < 1_500, "{occupied} occupied");
        // Close readings (high IR values) go with occupied cells near the robot more often.
        assert!(patterns.iter().all(|p| p.cell < layout.cells.len()));
        let again = source
            .generate(2_000, 16, &mut Pcg64::seed_from_u64(1), &mut |_| {})
            .expect("free space");
        assert_eq!(again, patterns);
    }

    #[test]
    fn evaluation_scores_a_constant_network_exactly() {
        use cogmap_actors::neural::network::{sigmoid, Network};
        let model = RobotModel::resolve("khepera").expect("preset");
        let layout = GridLayout::new(&model).expect("layout");
        // Zero weights everywhere and an output bias of 2: y = sigmoid(2) for every input.
        let mut network = Network::random(&[1], 0.0, &mut Pcg64::seed_from_u64(1));
        network.layers[1].bias[0] = 2.0;
        let y = sigmoid(2.0);
        let trained = TrainedNetwork {
            network,
            normalization: layout.normalization,
            robot: "khepera".into(),
            seed: 0,
            samples: 0,
            final_error: 0.0,
        };
        let patterns: Vec<Pattern> = (0..10)
            .map(|k| Pattern {
                cell: k,
                triple: [80.0; 3],
                occupied: k < 3,
            })
            .collect();
        let inverse = InverseSensorModel::new(
            &model,
            &layout,
            5.0,
            cogmap_actors::neural::inverse_model::InverseModelParams::default(),
        );
        let e = evaluate(&trained, &layout, &inverse, &patterns);
        // y > 0.5 everywhere: right on the 3 occupied cells only.
        assert!((e.accuracy - 0.3).abs() < 1e-12);
        let expected = (3.0 * -(y.ln()) + 7.0 * -((1.0 - y).ln())) / 10.0;
        assert!((e.cross_entropy - expected).abs() < 1e-9);
        assert!((e.cell_mean_error[0] - (1.0 - y)).abs() < 1e-9);
        assert!((e.cell_mean_error[5] - y).abs() < 1e-9);
        assert_eq!(e.cell_mean_error[50], 0.0);
        assert_eq!(e.patterns, 10);
    }
}
