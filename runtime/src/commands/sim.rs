//! `cogmap sim`: one batch run of the supervised actors over the simulator,
//! in paused time on a current-thread runtime, as fast as the CPU allows
//! (docs/architecture.md §3, §5). Prints a summary, writes the JSON report (`--report`)
//! and a picture (`--svg`), shows a progress bar on a terminal.
//!
//! The run is the daemon's own learning loop (sensor-poll, motion,
//! map-update, explore, and boundary-follow modelling the obstacles that
//! map-update's incoherencies point at) starting from an empty map. The report's map figures (`partitions`, `error`,
//! `coverage`) are the learned map evaluated against the true world AFTER
//! the run (evaluation only: the learner never sees the world). The map is
//! in the odometry frame, which the simulator starts at the world's start
//! pose, so the two frames agree up to the odometry drift. Beside them: the
//! honest run figures (simulated and wall time, true distance and
//! collisions from the ground-truth probe, restarts, escalation) and U_m
//! after each target selection. Over time: every [`CURVE_PERIOD`] of
//! simulated time the learned map is taken from map-update's snapshot
//! `watch` and, after the run, evaluated against the truth
//! (`coverage_curve`, `error_curve`, `time_to_coverage` and the true
//! distance travelled by then) — evaluation only, nothing is fed back to
//! the actors. The modelling episodes are counted by outcome
//! ([`EpisodeOutcome`]). The same seed gives the same report,
//! `wall_time_s` and `speedup` apart. `cogmap sim` always drives the simulator, whatever
//! `driver.kind` says.
//!
//! It never touches a daemon's state by accident: its state directory is a
//! fresh temporary one (removed afterwards) unless `--state-dir` is given or
//! the config file itself sets `state.dir`. Output paths are checked before
//! the run; SIGINT/SIGTERM end the run early with the report so far written
//! and exit 130/143.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use crate::evaluation::evaluate;
use crate::evaluation::picture::{render_svg, Picture};
use cogmap_actors::explore::Strategy;
use cogmap_actors::map::{PartitionParams, Partitioning, TopologicalGraph};
use cogmap_actors::msg::{EpisodeOutcome, MapSnapshot};
use cogmap_config::Config;
use cogmap_sim::GroundTruth;
use cogmap_sim::World;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;

use crate::commands::run::{build_runtime, load_config};
use crate::daemon::{self, LoopOptions, Observers, RunSummary};
use crate::error::CommandError;
use crate::fault::{FaultPlan, Injection};
use crate::logging;

/// The exploration strategy to compare (paper Fig. 14).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default, clap::ValueEnum, Serialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum ExploreStrategy {
    /// Counter-based active exploration (the paper's).
    #[default]
    Active,
    /// A random walk.
    Random,
    /// The nearest free partition never entered (frontier exploration,
    /// Yamauchi 1997).
    Frontier,
}

impl From<ExploreStrategy> for Strategy {
    fn from(e: ExploreStrategy) -> Strategy {
        match e {
            ExploreStrategy::Active => Strategy::Active,
            ExploreStrategy::Random => Strategy::Random,
            ExploreStrategy::Frontier => Strategy::Frontier,
        }
    }
}

/// Arguments of `cogmap sim`.
#[derive(Debug, Clone, clap::Args)]
pub struct SimArgs {
    /// The configuration file; without it, the embedded default.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// A built-in world name or a world file (overrides `sim.world`).
    #[arg(long, value_name = "NAME|FILE")]
    pub world: Option<String>,
    /// The seed of the run (overrides `sim.seed`).
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Simulated seconds to run.
    #[arg(long, value_name = "SIM_SECONDS", default_value_t = 1800.0)]
    pub duration: f64,
    /// The exploration strategy: counter-based active exploration or a random choice of target.
    #[arg(long, value_enum, default_value_t = ExploreStrategy::Active)]
    pub explorer: ExploreStrategy,
    /// Where to write the JSON report.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Where to write the SVG picture.
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
    /// Make an actor (sensor-poll, motion, map-update, explore,
    /// boundary-follow) panic at a simulated time (fault injection); repeatable.
    #[arg(long = "inject-panic", value_name = "ACTOR@SIM_SECONDS")]
    pub inject_panic: Vec<Injection>,
    /// The state directory of the run; without it (and without `state.dir`
    /// in the config file) a fresh temporary one, removed afterwards, so a
    /// daemon's map is never touched.
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// `--record FILE.mcap` and its bounds.
    #[command(flatten)]
    pub record: crate::record::RecordArgs,
}

/// What a batch run needs beyond the configuration.
#[derive(Debug, Clone, Default)]
pub struct BatchOptions {
    /// Simulated time to run.
    pub duration: Duration,
    /// How the explore actor selects its targets.
    pub explorer: ExploreStrategy,
    /// Run the learning loop (what `cogmap sim` does); `false` (the
    /// default) runs the reactive wander alone, the baseline the supervision
    /// tests and the wander benchmark use.
    pub learning: bool,
    /// Scheduled panics.
    pub inject_panic: Vec<Injection>,
    /// Show a progress bar (only drawn on a terminal).
    pub progress: bool,
    /// Record the run (`--record`).
    pub record: Option<cogmap_replay::RecordHandle>,
}

/// The JSON report (docs/architecture.md §5 field names and units).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimReport {
    /// The world's name.
    pub world: String,
    /// The robot model's name.
    pub robot: String,
    /// The seed of the run.
    pub seed: u64,
    /// The exploration strategy.
    pub explorer: ExploreStrategy,
    /// Partitions of the learned map.
    pub partitions: u32,
    /// Free partitions of the learned map.
    pub free_partitions: u32,
    /// e = A_e / A_tot (1 for an empty map: everything is uncovered).
    pub error: f64,
    /// Fraction of the bounds covered by partitions.
    pub coverage: f64,
    /// Area the map calls free that is solid, m²: obstacles it missed or
    /// drew too small. With the two below, the parts of e's A_e.
    #[serde(default)]
    pub false_free_area_m2: f64,
    /// Area the map calls occupied that is free, m²: walls drawn too far
    /// into the room, passages bridged.
    #[serde(default)]
    pub false_occupied_area_m2: f64,
    /// Area of the bounds that no partition covers, m².
    #[serde(default)]
    pub uncovered_area_m2: f64,
    /// Simulated seconds run.
    pub sim_time_s: f64,
    /// Wall-clock seconds the run took.
    pub wall_time_s: f64,
    /// Metres truly travelled (ground truth).
    pub distance_m: f64,
    /// Obstacles modelled by boundary following.
    pub obstacles_modelled: u32,
    /// Restarts of all actors.
    pub actor_restarts: u32,
    /// U_m(t) after each exploration target selection: `[t_s, U_m]` pairs.
    pub utility_curve: Vec<[f64; 2]>,
    /// True contacts with walls or obstacles (ground truth).
    pub collisions: u64,
    /// Whether the run ended by supervisor escalation.
    pub escalated: bool,
    /// Coverage every [`CURVE_PERIOD`] of simulated time: `[t_s, coverage]`.
    pub coverage_curve: Vec<[f64; 2]>,
    /// e every [`CURVE_PERIOD`] of simulated time: `[t_s, e]`.
    pub error_curve: Vec<[f64; 2]>,
    /// How far the learner's belief (encoder odometry with its corrections)
    /// is from the true position, every [`CURVE_PERIOD`]: `[t_s, metres]`
    /// (evaluation only: the learner never sees it).
    #[serde(default)]
    pub pose_error_curve: Vec<[f64; 2]>,
    /// First sampled time at which coverage reached 50, 90 and 95 %.
    pub time_to_coverage: CoverageMarks,
    /// True metres travelled by each of those times.
    pub distance_to_coverage: CoverageMarks,
    /// The modelling episodes' outcomes.
    pub modelling: ModellingCounts,
    /// The world's lower bound on P (fewest rectangles tiling free and occupied space).
    pub p_min: u32,
    /// Partitions whose centre lies within the world's bounds (P_min is
    /// counted inside them; the walls' margin beyond them is not).
    pub partitions_in_bounds: u32,
    /// `partitions_in_bounds` / P_min of the learned map.
    pub partitions_over_p_min: f64,
    /// Simulated time over wall time.
    pub speedup: f64,
    /// What `--record` wrote (absent without it): files, messages per
    /// channel, drops.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<cogmap_replay::RecordStats>,
}

/// A figure at 50, 90 and 95 % coverage; `null` where coverage never got there.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct CoverageMarks {
    /// At 50 %.
    #[serde(rename = "50")]
    pub at_50: Option<f64>,
    /// At 90 %.
    #[serde(rename = "90")]
    pub at_90: Option<f64>,
    /// At 95 %.
    #[serde(rename = "95")]
    pub at_95: Option<f64>,
}

/// How the modelling episodes of a run went.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct ModellingCounts {
    /// Incoherencies raised (each starts an episode when the robot was exploring).
    pub incoherencies: u32,
    /// Episodes that ended with the obstacle modelled and inserted.
    pub modelled: u32,
    /// Aborted episodes by cause ([`EpisodeOutcome::name`]), every cause listed.
    pub aborted: BTreeMap<String, u32>,
}

impl ModellingCounts {
    /// The counts from the runtime's tally.
    pub fn from_tally(incoherencies: u32, tally: &BTreeMap<EpisodeOutcome, u32>) -> Self {
        let aborted = EpisodeOutcome::ALL
            .iter()
            .filter(|o| **o != EpisodeOutcome::Modelled)
            .map(|o| (o.name().to_string(), tally.get(o).copied().unwrap_or(0)))
            .collect();
        ModellingCounts {
            incoherencies,
            modelled: tally.get(&EpisodeOutcome::Modelled).copied().unwrap_or(0),
            aborted,
        }
    }

    /// Aborted episodes of every cause.
    pub fn aborted_total(&self) -> u32 {
        self.aborted.values().sum()
    }
}

/// How often the learned map is sampled for the curves (simulated time).
pub const CURVE_PERIOD: Duration = Duration::from_secs(10);

/// One sample of the run for the curves.
#[derive(Debug, Clone)]
struct Sample {
    t: Duration,
    map: Option<Arc<Partitioning>>,
    distance: f64,
    /// Belief minus truth, metres.
    pose_error: f64,
}

/// A finished batch run.
#[derive(Debug, Clone)]
pub struct BatchRun {
    /// The report.
    pub report: SimReport,
    /// The runtime's account of the run.
    pub summary: RunSummary,
    /// The truth at the end (trajectory included), for pictures and tests.
    pub truth: GroundTruth,
    /// The true world.
    pub world: World,
    /// The learned map (odometry frame).
    pub map: Partitioning,
    /// The signal (name, number) that ended the run early, if one did.
    pub interrupted: Option<(&'static str, i32)>,
}

fn progress_bar(options: &BatchOptions) -> ProgressBar {
    if !options.progress || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(
        Some(options.duration.as_secs()),
        ProgressDrawTarget::stderr(),
    );
    if let Ok(style) =
        ProgressStyle::with_template("{bar:40} {pos}/{len} sim s ({elapsed} wall, eta {eta})")
    {
        bar.set_style(style);
    }
    bar
}

/// Runs one batch inside the current (paused-time) runtime.
pub async fn run_batch(config: &Config, options: &BatchOptions) -> Result<BatchRun, CommandError> {
    run_batch_until(config, options, std::future::pending()).await
}

/// [`run_batch`], ended early (with the report so far) when `interrupt`
/// completes with a signal's name and number.
pub async fn run_batch_until(
    config: &Config,
    options: &BatchOptions,
    interrupt: impl std::future::Future<Output = (&'static str, i32)>,
) -> Result<BatchRun, CommandError> {
    let model = config.robot_model()?;
    let (driver, probe) = daemon::open_simulator(config, &model)?;
    let world = probe.world().clone();
    let bar = progress_bar(options);
    let wall = std::time::Instant::now();
    let duration = options.duration;
    let start = tokio::time::Instant::now();
    let interrupted = std::sync::Mutex::new(None);
    let (snapshots_tx, snapshots) = tokio::sync::watch::channel::<Option<MapSnapshot>>(None);
    let (correction_tx, correction_rx) =
        tokio::sync::watch::channel(cogmap_actors::msg::PoseCorrection::default());
    let mut samples: Vec<Sample> = Vec::new();
    let sample_probe = probe.clone();
    let duration_end = async {
        // One-second progress steps; the bar is hidden off a terminal but
        // the timer runs all the same, so a run is identical either way.
        // The map is sampled on the same ticks (no timer of its own).
        let mut ticks = tokio::time::interval(Duration::from_secs(1));
        let mut next_sample = Duration::ZERO;
        // The map every sample holds, shared while its partitions' shapes
        // and labels stay the same: a snapshot changes with every visit
        // counted, and keeping each one made a day's run hold gigabytes.
        let mut held: Option<Arc<Partitioning>> = None;
        let mut sample = |t: Duration| {
            let (pose, odometry) = (sample_probe.pose(), sample_probe.odometry());
            let belief = correction_rx.borrow().apply(odometry);
            let map = snapshots.borrow().as_ref().map(|s| s.partitioning.clone());
            let map = match (map, &held) {
                (Some(m), Some(h)) if same_shapes(&m, h) => Some(h.clone()),
                (m, _) => {
                    held.clone_from(&m);
                    m
                }
            };
            Sample {
                t,
                map,
                distance: sample_probe.distance(),
                pose_error: (belief.x - pose.x).hypot(belief.y - pose.y),
            }
        };
        loop {
            let remaining = duration.saturating_sub(start.elapsed());
            if remaining.is_zero() {
                break;
            }
            tokio::select! {
                biased;
                _ = tokio::time::sleep(remaining) => break,
                _ = ticks.tick() => {
                    let now = start.elapsed();
                    bar.set_position(now.as_secs());
                    // Evaluation only (the learner never sees it): where the
                    // robot truly is against where it believes it is, once a
                    // simulated second, to line a log's events up with the
                    // world (`cogmap_runtime::commands::sim=debug`).
                    if tracing::enabled!(tracing::Level::DEBUG) {
                        let truth = sample_probe.pose();
                        let belief = correction_rx.borrow().apply(sample_probe.odometry());
                        let mm = |v: f64| (v * 1000.0).round();
                        let deg = |a: f64| (a.to_degrees() * 10.0).round() / 10.0;
                        tracing::debug!(
                            true_mm = ?(mm(truth.x), mm(truth.y)),
                            true_deg = deg(truth.theta),
                            belief_mm = ?(mm(belief.x), mm(belief.y)),
                            belief_deg = deg(belief.theta),
                            "true pose against the belief"
                        );
                    }
                    while next_sample <= now {
                        samples.push(sample(next_sample));
                        next_sample += CURVE_PERIOD;
                    }
                }
            }
        }
        // The end of the run is always the curves' last point.
        if samples.last().is_none_or(|s| s.t < duration) {
            samples.push(sample(duration));
        }
    };
    let end = async {
        tokio::select! {
            () = duration_end => {}
            signal = interrupt => {
                if let Ok(mut slot) = interrupted.lock() {
                    *slot = Some(signal);
                }
            }
        }
    };
    let summary = daemon::supervise_observed(
        config,
        &model,
        Box::new(driver),
        FaultPlan::new(options.inject_panic.iter().cloned()),
        LoopOptions {
            learning: options.learning,
            strategy: options.explorer.into(),
            resume: false,
        },
        Observers {
            snapshots: Some(snapshots_tx),
            correction: Some(correction_tx),
            record: options.record.clone(),
        },
        end,
    )
    .await?;
    bar.finish_and_clear();
    let truth = probe.snapshot();
    let map = learned_map(config, &summary)?;
    let figures = evaluate(&map, &world);
    let curves = Curves::evaluate(&samples, &world);
    let wall_time_s = wall.elapsed().as_secs_f64();
    let sim_time_s = summary.run_time.as_secs_f64();
    let report = SimReport {
        world: world.name.clone(),
        robot: model.name.clone(),
        seed: config.sim.seed,
        explorer: options.explorer,
        partitions: figures.partitions as u32,
        free_partitions: figures.free_partitions as u32,
        error: figures.error,
        coverage: figures.coverage,
        false_free_area_m2: figures.false_free_area,
        false_occupied_area_m2: figures.false_occupied_area,
        uncovered_area_m2: figures.uncovered_area,
        sim_time_s,
        wall_time_s,
        distance_m: truth.distance,
        obstacles_modelled: summary.learning.obstacles_modelled,
        actor_restarts: summary.actor_restarts(),
        utility_curve: summary.learning.utility_curve.clone(),
        collisions: truth.collisions,
        escalated: summary.escalated(),
        time_to_coverage: curves.marks(|s| s.t.as_secs_f64()),
        distance_to_coverage: curves.marks(|s| s.distance),
        coverage_curve: curves.coverage,
        error_curve: curves.error,
        pose_error_curve: samples
            .iter()
            .map(|s| [s.t.as_secs_f64(), s.pose_error])
            .collect(),
        modelling: ModellingCounts::from_tally(
            summary.learning.incoherencies,
            &summary.learning.modelling,
        ),
        p_min: figures.p_min as u32,
        partitions_in_bounds: figures.partitions_in_bounds as u32,
        partitions_over_p_min: figures.p_over_p_min,
        speedup: sim_time_s / wall_time_s.max(1e-9),
        recording: None,
    };
    let interrupted = interrupted.lock().ok().and_then(|s| *s);
    Ok(BatchRun {
        report,
        summary,
        truth,
        world,
        map,
        interrupted,
    })
}

/// Whether two maps have the same partitions, shapes and labels (counters
/// and D aside): the figures of the curves would be the same.
fn same_shapes(a: &Partitioning, b: &Partitioning) -> bool {
    a.len() == b.len()
        && a.partitions()
            .zip(b.partitions())
            .all(|(p, q)| p.rect == q.rect && p.label == q.label)
}

/// The curves of a run, from its samples.
struct Curves {
    coverage: Vec<[f64; 2]>,
    error: Vec<[f64; 2]>,
    /// The samples in order, with their coverage (for the marks).
    reached: Vec<(Sample, f64)>,
}

impl Curves {
    /// Evaluates every sample against the truth; a map that did not change
    /// since the previous sample (the same `Arc`) is not evaluated again.
    fn evaluate(samples: &[Sample], world: &World) -> Curves {
        let mut coverage = Vec::with_capacity(samples.len());
        let mut error = Vec::with_capacity(samples.len());
        let mut reached = Vec::with_capacity(samples.len());
        let mut last: Option<(Arc<Partitioning>, f64, f64)> = None;
        for s in samples {
            let (c, e) = match (&s.map, &last) {
                (None, _) => (0.0, 1.0),
                (Some(m), Some((prev, c, e))) if Arc::ptr_eq(m, prev) => (*c, *e),
                (Some(m), _) => {
                    let f = evaluate(m, world);
                    last = Some((m.clone(), f.coverage, f.error));
                    (f.coverage, f.error)
                }
            };
            let t = s.t.as_secs_f64();
            coverage.push([t, c]);
            error.push([t, e]);
            reached.push((s.clone(), c));
        }
        Curves {
            coverage,
            error,
            reached,
        }
    }

    /// A figure of the first sample at each coverage level.
    fn marks(&self, figure: impl Fn(&Sample) -> f64) -> CoverageMarks {
        let at = |level: f64| {
            self.reached
                .iter()
                .find(|(_, c)| *c >= level)
                .map(|(s, _)| figure(s))
        };
        CoverageMarks {
            at_50: at(0.5),
            at_90: at(0.9),
            at_95: at(0.95),
        }
    }
}

/// The map the run learned: map-update's last saved state (the empty
/// partitioning if it never saved one).
fn learned_map(config: &Config, summary: &RunSummary) -> Result<Partitioning, CommandError> {
    match &summary.learning.map {
        Some(state) => state
            .restore()
            .map(|(map, _lines)| map)
            .map_err(|e| CommandError::Runtime(format!("the learned map: {e}"))),
        None => Ok(Partitioning::new(PartitionParams::from_config(&config.map))),
    }
}

/// The SVG picture: the learned map over the true world, with the true trajectory.
pub fn picture(
    map: &Partitioning,
    min_passage: f64,
    world: &World,
    truth: &GroundTruth,
    title: &str,
) -> String {
    let trajectory: Vec<(f64, f64)> = truth.trajectory.iter().map(|(_, p)| (p.x, p.y)).collect();
    let graph = TopologicalGraph::build(map, min_passage);
    render_svg(
        map,
        &Picture {
            world: Some(world),
            graph: Some(&graph),
            trajectory: &trajectory,
            title: Some(title),
            ..Picture::default()
        },
    )
}

fn write_file(path: &Path, text: &str) -> Result<(), CommandError> {
    crate::output::write_file(path, text)
}

/// `--duration`: any finite positive number of seconds that fits a `Duration`.
fn parse_duration(seconds: f64) -> Result<Duration, CommandError> {
    let refuse = |why: &str| {
        CommandError::Input(format!(
            "--duration {seconds:?}: {why} (simulated seconds, e.g. --duration 1800)"
        ))
    };
    if !seconds.is_finite() || seconds <= 0.0 {
        return Err(refuse("must be a finite, positive number"));
    }
    match Duration::try_from_secs_f64(seconds) {
        Ok(d) if !d.is_zero() => Ok(d),
        Ok(_) => Err(refuse("too small (under a nanosecond)")),
        Err(_) => Err(refuse(&format!(
            "too large (at most {:.3e} s)",
            Duration::MAX.as_secs_f64()
        ))),
    }
}

/// Where `cogmap sim` keeps its state: `--state-dir`, else `state.dir` if
/// the config file sets it, else `None` (a fresh temporary directory).
fn explicit_state_dir(args: &SimArgs, config: &Config) -> Option<PathBuf> {
    if let Some(dir) = &args.state_dir {
        return Some(dir.clone());
    }
    let path = args.config.as_deref()?;
    // The embedded default's `state.dir` (the daemon's) does not count: only the file's own key.
    let src = std::fs::read_to_string(path).ok()?;
    cogmap_config::span::SpanIndex::new(&src)
        .value_span("state.dir")
        .map(|_| config.state.dir.clone())
}

/// A fresh, private (0700) temporary state directory, removed on drop:
/// where a batch run keeps its state when none is configured or given (so
/// `cogmap sim`, or any batch runner, never moves a daemon's map aside).
#[derive(Debug)]
pub struct TempStateDir(PathBuf);

impl TempStateDir {
    /// Creates it under the system's temporary directory.
    pub fn create() -> Result<Self, CommandError> {
        use std::os::unix::fs::DirBuilderExt;
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0);
        let dir =
            std::env::temp_dir().join(format!("cogmap-sim-{}-{nanos:08x}", std::process::id()));
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&dir)
            .map_err(|e| {
                CommandError::Runtime(format!(
                    "cannot create a temporary state directory {}: {e}",
                    dir.display()
                ))
            })?;
        Ok(TempStateDir(dir))
    }
}

impl TempStateDir {
    /// The directory.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempStateDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The configuration of a `cogmap sim` run: the file (or default) with the
/// command line's overrides.
pub fn configure(args: &SimArgs) -> Result<(Config, BatchOptions), CommandError> {
    let mut config = match (&args.config, &args.world) {
        // The file's own world is not run: the robot need not fit it
        // (a Nomad 200's config with `--world corridor` and no `sim.world`).
        (Some(path), Some(_)) => Config::load(path)?,
        (path, _) => load_config(path.as_deref())?,
    };
    if let Some(world) = &args.world {
        // Checked here so that a bad name blames the flag, not `sim.world`.
        cogmap_sim::World::resolve(world).map_err(|e| super::from_flag(e, "--world"))?;
        // A world file on the command line is relative to the current
        // directory, not to the config file's.
        config.sim.world = match cogmap_sim::builtin::world(world) {
            Some(_) => world.clone(),
            // A generated world (`generated:ROBOT:SEED`) is no path.
            None if world.starts_with("generated:") => world.clone(),
            None => std::path::absolute(world)
                .map(|p| p.display().to_string())
                .unwrap_or_else(|_| world.clone()),
        };
    }
    if args.world.is_some() {
        let robot = config.robot_model()?;
        cogmap_sim::check_world(&config, &robot).map_err(|fault| match fault {
            cogmap_config::load::WorldFault::World(e)
            | cogmap_config::load::WorldFault::Start(e) => super::from_flag(e, "--world"),
        })?;
    }
    if let Some(seed) = args.seed {
        config.sim.seed = seed;
    }
    let duration = parse_duration(args.duration)?;
    let options = BatchOptions {
        duration,
        explorer: args.explorer,
        learning: true,
        inject_panic: args.inject_panic.clone(),
        progress: true,
        record: None,
    };
    Ok((config, options))
}

/// Runs `cogmap sim`.
pub fn execute(args: &SimArgs) -> Result<(), CommandError> {
    let (mut config, mut options) = configure(args)?;
    super::ideal::check_outputs(&args.report, &args.svg)?;
    args.record.options()?;
    logging::init(&config.log)?;
    // Never a daemon's state by accident (docs/architecture.md §5).
    let _temp_state = match explicit_state_dir(args, &config) {
        Some(dir) => {
            config.state.dir = dir;
            None
        }
        None => {
            let temp = TempStateDir::create()?;
            config.state.dir = temp.path().to_path_buf();
            Some(temp)
        }
    };
    let explorer = clap::ValueEnum::to_possible_value(&options.explorer)
        .map(|v| v.get_name().to_string())
        .unwrap_or_default();
    let recorder = args.record.start("sim", &config, &explorer, false)?;
    options.record = recorder.as_ref().and_then(|r| r.handle());
    let runtime = build_runtime(false)?;
    let run = runtime.block_on(async {
        // Every log line of the run carries the simulated time.
        logging::start_sim_clock();
        let termination = super::run::Termination::install()?;
        run_batch_until(&config, &options, termination.wait()).await
    });
    options.record = None;
    // Closed on every way out of the run, an error included.
    let recording = recorder.map(|r| r.finish());
    let mut run = run?;
    let record_line = match (&recording, &args.record.record) {
        (Some(stats), Some(path)) => Some(crate::record::stats_line(path, stats)),
        _ => None,
    };
    run.report.recording = recording;
    let r = &run.report;
    let summary_line = format!(
        "cogmap sim: {} / {} / seed {}: {:.1} sim s in {:.2} wall s ({:.0}x), {:.2} m travelled, \
         {} collisions, {} actor restarts; map: {} partitions ({} free), e = {:.4}, coverage {:.3}, \
         {} obstacles modelled ({} episodes aborted), P/P_min {:.2}{}",
        r.world,
        r.robot,
        r.seed,
        r.sim_time_s,
        r.wall_time_s,
        r.speedup,
        r.distance_m,
        r.collisions,
        r.actor_restarts,
        r.partitions,
        r.free_partitions,
        r.error,
        r.coverage,
        r.obstacles_modelled,
        r.modelling.aborted_total(),
        r.partitions_over_p_min,
        if r.escalated { ", ESCALATED" } else { "" }
    );
    if let Some(path) = &args.report {
        let json = serde_json::to_string_pretty(r)
            .map_err(|e| CommandError::Runtime(format!("encoding the report: {e}")))?;
        write_file(path, &(json + "\n"))?;
    }
    if let Some(path) = &args.svg {
        let title = format!(
            "{} / {} / seed {}: {:.0} sim s, {:.2} m",
            r.world, r.robot, r.seed, r.sim_time_s, r.distance_m
        );
        let model = config.robot_model()?;
        let min_passage = 2.0 * model.body_radius + config.map.door_margin;
        write_file(
            path,
            &picture(&run.map, min_passage, &run.world, &run.truth, &title),
        )?;
    }
    // Last, so a closed stdout loses only the summary line, not the files.
    crate::output::stdout(&(summary_line + "\n"))?;
    if let Some(line) = record_line {
        crate::output::stdout(&(line + "\n"))?;
    }
    // A signal → exit 128 + N, escalation → exit 70 (after the report is
    // written); a failed final stop or persist → exit 1.
    if let Some((signal, number)) = run.interrupted {
        return Err(CommandError::Interrupted {
            signal,
            number,
            message: format!(
                "stopped after {:.1} of {:.1} sim s; {}; the report so far was written",
                r.sim_time_s,
                options.duration.as_secs_f64(),
                run.summary.outcome_text()
            ),
        });
    }
    run.summary.into_result().map(|_| ())
}
