//! `cogmap train`: trains the sensor-interpretation network for the
//! configured robot on patterns generated in the built-in training worlds
//! (paper §III-A1), and writes the versioned network file.
//!
//! Progress goes to a bar on a terminal (hidden otherwise); the error of
//! every epoch and every architecture change are logged at info.

use std::io::IsTerminal;
use std::path::PathBuf;

use cogmap_actors::neural::encoding::GridLayout;
use cogmap_actors::neural::file::TrainedNetwork;
use cogmap_actors::neural::train::{train_incremental, TrainEvent};
use cogmap_config::Config;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rand::SeedableRng;
use rand_pcg::Pcg64;
use tracing::info;

use crate::error::CommandError;
use crate::training::{dataset, worlds_for, PatternSource};

/// Arguments of `cogmap train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Configuration file (robot model, `[neural.training]`); the embedded default if absent.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Where to write the network file (default: `<robot>-network.json`).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Seed of every random draw: same seed, same network file, byte for byte.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub seed: u64,
    /// Patterns to generate (validation share included); overrides `neural.training.samples`.
    #[arg(long, value_name = "N")]
    pub samples: Option<usize>,
}

/// The configuration of `--config`, or the embedded default.
pub(crate) fn load_config(path: Option<&PathBuf>) -> Result<Config, CommandError> {
    match path {
        Some(p) => Ok(cogmap_sim::load_config(p)?),
        None => Ok(Config::embedded_default()),
    }
}

fn progress_bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(
        Some(len),
        if std::io::stderr().is_terminal() {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    if let Ok(style) = ProgressStyle::with_template("{prefix:>10} [{bar:40}] {pos}/{len} {msg}") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix(what.to_string());
    bar
}

/// Runs `cogmap train`.
pub fn execute(args: &TrainArgs) -> Result<(), CommandError> {
    let config = load_config(args.config.as_ref())?;
    let model = config.robot_model()?;
    let layout = GridLayout::new(&model).map_err(|e| CommandError::Input(e.to_string()))?;
    let mut params = config.neural.training.clone();
    if let Some(samples) = args.samples {
        params.samples = samples;
    }
    params
        .validate()
        .map_err(|e| CommandError::Input(format!("--samples / neural.{}: {}", e.key, e.message)))?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("{}-network.json", model.name)));
    // Refuse an output path in a missing directory now, not after training.
    let out_dir = out.parent().filter(|d| !d.as_os_str().is_empty());
    if let Some(dir) = out_dir.filter(|d| !d.is_dir()) {
        return Err(CommandError::Input(format!(
            "--out {}: the directory {} does not exist",
            out.display(),
            dir.display()
        )));
    }
    crate::output::check_writable(&out, "--out")?;
    let worlds = worlds_for(&model, false)?;
    let world_names: Vec<_> = worlds.iter().map(|w| w.name.clone()).collect();
    info!(robot = %model.name, worlds = ?world_names, samples = params.samples, seed = args.seed, "generating training patterns");

    let mut rng = Pcg64::seed_from_u64(args.seed);
    let robot = config.robot_file()?;
    let source = PatternSource::new(&robot, &layout, worlds)
        .map_err(|e| CommandError::Input(e.to_string()))?;
    let bar = progress_bar(params.samples as u64, "patterns");
    let patterns = source
        .generate(params.samples, params.cells_per_pose, &mut rng, &mut |n| {
            bar.set_position(n as u64)
        })
        .map_err(|e| CommandError::Input(e.to_string()))?;
    bar.finish_and_clear();
    let occupied = patterns.iter().filter(|p| p.occupied).count();
    info!(patterns = patterns.len(), occupied, "patterns generated");
    let (train, validation) = dataset(&layout, &patterns).split(params.validation_fraction);

    // The bar counts epochs against an estimate (the cycles of each
    // architecture tried are not known in advance).
    let estimate =
        (params.epochs_per_cycle * params.max_cycles * (1 + 2 * params.max_hidden_units)) as u64;
    let bar = progress_bar(estimate, "epochs");
    let mut epochs = 0u64;
    let outcome = train_incremental(
        &train,
        &validation,
        &params,
        &mut rng,
        &mut |event| match event {
            TrainEvent::Epoch {
                hidden,
                cycle,
                epoch,
                eta,
                train_error,
            } => {
                epochs += 1;
                if epochs > bar.length().unwrap_or(0) {
                    bar.set_length(epochs);
                }
                bar.set_position(epochs);
                bar.set_message(format!("{hidden:?} E={train_error:.4}"));
                // Suspended so that log lines on the terminal do not tear the bar.
                bar.suspend(|| info!(?hidden, cycle, epoch, eta, train_error, "epoch"));
            }
            TrainEvent::Cycle {
                hidden,
                cycle,
                validation_error,
            } => {
                bar.suspend(|| info!(?hidden, cycle, validation_error, "learning-rate cycle done"))
            }
            TrainEvent::Candidate {
                from,
                to,
                validation_error,
                accepted,
            } => info!(
                ?from,
                ?to,
                validation_error,
                accepted,
                "architecture change tried"
            ),
        },
    );
    bar.finish_and_clear();

    let trained = TrainedNetwork {
        network: outcome.network,
        normalization: layout.normalization,
        robot: model.name.clone(),
        seed: args.seed,
        samples: params.samples,
        final_error: outcome.validation_error,
    };
    crate::output::write_file(&out, trained.to_json())?;
    info!(path = %out.display(), hidden = ?trained.network.hidden(), final_error = trained.final_error, "network written");
    crate::output::stdout(&format!(
        "trained network for {}: hidden layers {:?}, validation cross-entropy {:.4}, training {:.4} ({} patterns, seed {}) -> {}\n",
        model.name,
        trained.network.hidden(),
        trained.final_error,
        outcome.train_error,
        params.samples,
        args.seed,
        out.display()
    ))?;
    Ok(())
}
