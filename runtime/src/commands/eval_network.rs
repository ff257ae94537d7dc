//! `cogmap eval-network`: evaluates a sensor-interpretation network on a
//! fresh test set from the built-in *test* worlds (distinct from the
//! training worlds), beside the hand-made inverse sensor model on the same
//! patterns; writes a JSON report and the per-cell mean error as SVG
//! (paper Fig. 11b).

use std::path::PathBuf;
use std::time::Instant;

use cogmap_actors::neural::encoding::GridLayout;
use cogmap_actors::neural::grid::GridInterpreter;
use cogmap_actors::neural::inverse_model::{InverseModelParams, InverseSensorModel};
use cogmap_actors::neural::picture::error_svg;
use cogmap_config::sections::neural::MAX_PATTERNS;
use cogmap_sim::scene::Scene;
use cogmap_sim::sensors::SensorSuite;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use serde::Serialize;
use tracing::info;

use super::train::load_config;
use crate::error::CommandError;
use crate::training::{evaluate, random_free_pose, resolve_network, worlds_for, PatternSource};

/// Arguments of `cogmap eval-network`.
#[derive(Debug, clap::Args)]
pub struct EvalNetworkArgs {
    /// Configuration file (robot model, `neural.network`); the embedded default if absent.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Network file to evaluate (default: `neural.network`, else the shipped one).
    #[arg(long, value_name = "FILE")]
    pub network: Option<PathBuf>,
    /// Test patterns to generate (default: `neural.training.test_patterns`, 5000).
    #[arg(long, value_name = "N")]
    pub patterns: Option<usize>,
    /// Where to write the JSON report.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Where to write the SVG of the mean error per cell.
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
}

/// The JSON report.
#[derive(Debug, Serialize)]
pub struct EvalReport {
    /// The robot model evaluated (the network must be trained for it).
    pub robot: String,
    /// The network's origin (file or `<shipped network for ROBOT>`).
    pub network: String,
    /// The test worlds the patterns come from (never training worlds).
    pub test_worlds: Vec<String>,
    /// Number of test patterns.
    pub patterns: usize,
    /// Share of test patterns whose cell is occupied.
    pub occupied_fraction: f64,
    /// Mean cross-entropy per pattern (natural log).
    pub cross_entropy: f64,
    /// Share classified right at 0.5.
    pub accuracy: f64,
    /// Mean cross-entropy of the hand-made inverse sensor model on the same patterns.
    pub baseline_cross_entropy: f64,
    /// Share the inverse sensor model classifies right at 0.5.
    pub baseline_accuracy: f64,
    /// Total number of hidden units.
    pub hidden_units: usize,
    /// Number of hidden layers.
    pub hidden_layers: usize,
    /// Hidden layer sizes.
    pub hidden: Vec<usize>,
    /// Measured time to interpret one whole local grid, microseconds (the
    /// median over 21 batches of the mean of 100 grids).
    pub grid_us: f64,
    /// Cells per side of the grid timed.
    pub grid_cells: usize,
    /// Mean |y − o| per cell, row by row (`j·n + i`).
    pub cell_mean_error: Vec<f64>,
}

/// Seed of the test set: fixed, and unlike any `cogmap train --seed`
/// default, so the test patterns are fresh.
const TEST_SEED: u64 = 0x7E57_5EED;
/// Batches of grids timed, and grids per batch: the report gives the median
/// batch's mean, which a busy machine disturbs less than one long run.
const TIMING_BATCHES: usize = 21;
const TIMING_RUNS: usize = 100;

/// Runs `cogmap eval-network`.
pub fn execute(args: &EvalNetworkArgs) -> Result<(), CommandError> {
    super::ideal::check_outputs(&args.report, &args.svg)?;
    let config = load_config(args.config.as_ref())?;
    let model = config.robot_model()?;
    let layout = GridLayout::new(&model).map_err(|e| CommandError::Input(e.to_string()))?;
    let trained = resolve_network(&config, &model, args.network.as_deref())
        .map_err(|e| CommandError::Input(e.to_string()))?;
    let origin = match (&args.network, config.neural.network.is_empty()) {
        (Some(p), _) => p.display().to_string(),
        (None, false) => config.neural.network.clone(),
        (None, true) => format!("<shipped network for {}>", model.name),
    };
    let count = args
        .patterns
        .unwrap_or(config.neural.training.test_patterns);
    if !(1..=MAX_PATTERNS).contains(&count) {
        return Err(CommandError::Input(format!(
            "--patterns must be in [1, {MAX_PATTERNS}], got {count}"
        )));
    }
    let worlds = worlds_for(&model, true)?;
    let test_worlds: Vec<String> = worlds.iter().map(|w| w.name.clone()).collect();
    info!(robot = %model.name, network = %origin, worlds = ?test_worlds, patterns = count, "evaluating network");

    let mut rng = Pcg64::seed_from_u64(TEST_SEED);
    let robot = config.robot_file()?;
    let source = PatternSource::new(&robot, &layout, worlds.clone())
        .map_err(|e| CommandError::Input(e.to_string()))?;
    let patterns = source
        .generate(
            count,
            config.neural.training.cells_per_pose,
            &mut rng,
            &mut |_| {},
        )
        .map_err(|e| CommandError::Input(e.to_string()))?;
    let inverse = InverseSensorModel::new(
        &model,
        &layout,
        robot.physics.ir.noise_abs,
        InverseModelParams::default(),
    );
    let evaluation = evaluate(&trained, &layout, &inverse, &patterns);

    // Time the whole grid on real readings from a test world.
    let interpreter = GridInterpreter::new(&trained, &layout);
    let scene = Scene::new(&worlds[0]);
    let pose = random_free_pose(&worlds[0], &scene, model.body_radius, &mut rng)
        .map_err(|e| CommandError::Input(e.to_string()))?;
    let (readings, _) = SensorSuite::new(&robot.model, &robot.physics).read(&scene, pose, &mut rng);
    let mut grid = vec![0.0; layout.cells.len()];
    let mut batches = Vec::with_capacity(TIMING_BATCHES);
    for _ in 0..TIMING_BATCHES {
        let started = Instant::now();
        for _ in 0..TIMING_RUNS {
            interpreter
                .interpret_into(std::hint::black_box(&readings), &mut grid)
                .map_err(|e| CommandError::Runtime(e.to_string()))?;
            std::hint::black_box(&grid);
        }
        batches.push(started.elapsed().as_secs_f64() * 1e6 / TIMING_RUNS as f64);
    }
    batches.sort_by(f64::total_cmp);
    let grid_us = batches[TIMING_BATCHES / 2];

    let report = EvalReport {
        robot: model.name.clone(),
        network: origin,
        test_worlds,
        patterns: evaluation.patterns,
        occupied_fraction: patterns.iter().filter(|p| p.occupied).count() as f64
            / patterns.len().max(1) as f64,
        cross_entropy: evaluation.cross_entropy,
        accuracy: evaluation.accuracy,
        baseline_cross_entropy: evaluation.baseline_cross_entropy,
        baseline_accuracy: evaluation.baseline_accuracy,
        hidden_units: trained.network.hidden_units(),
        hidden_layers: trained.network.hidden_layers(),
        hidden: trained.network.hidden(),
        grid_us,
        grid_cells: layout.n,
        cell_mean_error: evaluation.cell_mean_error.clone(),
    };
    crate::output::stdout(&format!(
        "{} on {} test patterns: network cross-entropy {:.4}, accuracy {:.4}; inverse model {:.4}, {:.4}; \
         hidden {:?}; one {}x{} grid in {:.1} us\n",
        report.robot,
        report.patterns,
        report.cross_entropy,
        report.accuracy,
        report.baseline_cross_entropy,
        report.baseline_accuracy,
        report.hidden,
        layout.n,
        layout.n,
        report.grid_us
    ))?;
    if let Some(path) = &args.report {
        let text = serde_json::to_string_pretty(&report)
            .map_err(|e| CommandError::Runtime(e.to_string()))?;
        crate::output::write_file(path, text + "\n")?;
    }
    if let Some(path) = &args.svg {
        let text = error_svg(
            layout.n,
            layout.cell_size,
            &evaluation.cell_mean_error,
            model.body_radius,
        );
        crate::output::write_file(path, text)?;
    }
    Ok(())
}
