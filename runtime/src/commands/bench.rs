//! `cogmap bench`: many `cogmap sim` runs over a suite of worlds × seeds ×
//! variations × explorers ([`cogmap_config::Suite`]), a table of the
//! figures per world and variation, a JSON report of every run with the
//! suite's summary, and an SVG contact sheet of the learned maps.
//!
//! Every run is [`run_batch`] on its own current-thread, paused-time
//! runtime in its own thread, with its own fresh temporary state
//! directory (removed afterwards) holding the run's world file, so runs
//! are independent and each is as deterministic as `cogmap sim` with the
//! same seed. `--jobs` runs go at once (default: the number of CPUs).
//! Whether a run passes is decided from the suite's criteria alone
//! ([`judge`]); the summary ([`summarize`]) is a pure function of the
//! runs, so both are unit-tested on synthetic reports.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use crate::evaluation::picture::{render_svg, Picture};
use cogmap_actors::map::TopologicalGraph;
use cogmap_config::suite::{Criteria, Variation};
use cogmap_config::{builtin, Config, Pose, RobotModel, Suite};
use cogmap_sim::World;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;

use crate::commands::run::build_runtime;
use crate::commands::sim::{run_batch, BatchOptions, BatchRun, ExploreStrategy, SimReport};
use crate::error::CommandError;
use crate::logging;

/// Arguments of `cogmap bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// The configuration every run starts from; without it, the embedded default.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// A shipped suite (khepera, nomad200, smoke) or a suite file.
    #[arg(long, value_name = "NAME|FILE", default_value = "khepera")]
    pub suite: String,
    /// Seeds 1..=N per world and variation (default: the suite's, else 10).
    #[arg(long, value_name = "N")]
    pub seeds: Option<u32>,
    /// Runs at once (default: the number of CPUs).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// The exploration strategies to run, comma-separated.
    #[arg(
        long,
        value_name = "LIST",
        value_enum,
        value_delimiter = ',',
        default_value = "active"
    )]
    pub explorer: Vec<ExploreStrategy>,
    /// Where to write the JSON report (every run's report and the summary).
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Where to write the SVG contact sheet (one thumbnail per run).
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
}

/// One planned run.
#[derive(Debug, Clone)]
pub struct RunPlan {
    /// The world as the suite names it.
    pub world: String,
    /// The variation's name.
    pub variation: String,
    /// The seed.
    pub seed: u64,
    /// The exploration strategy.
    pub explorer: ExploreStrategy,
    /// The world after the variation.
    world_data: World,
    /// The run's configuration (state dir and world file set at run time).
    config: Config,
}

/// One run in the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunRecord {
    /// The world as the suite names it.
    pub world: String,
    /// The variation's name.
    pub variation: String,
    /// The seed.
    pub seed: u64,
    /// The exploration strategy.
    pub explorer: ExploreStrategy,
    /// Whether it met every criterion.
    pub pass: bool,
    /// The criteria it missed, for people.
    pub failed: Vec<String>,
    /// Why the run could not run (then `report` is null and the run fails).
    pub run_error: Option<String>,
    /// The run's own report, as `cogmap sim --report` writes it.
    pub report: Option<SimReport>,
}

/// Median and range of a figure over a group's runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// The median.
    pub median: f64,
    /// The smallest value.
    pub min: f64,
    /// The largest value.
    pub max: f64,
}

/// The figures of one world × variation × explorer over its seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupSummary {
    /// The world as the suite names it.
    pub world: String,
    /// The variation.
    pub variation: String,
    /// The exploration strategy.
    pub explorer: ExploreStrategy,
    /// Runs in the group.
    pub runs: usize,
    /// Runs that passed.
    pub passed: usize,
    /// passed / runs.
    pub pass_rate: f64,
    /// e over the runs that ran.
    pub error: Option<Spread>,
    /// P / P_min.
    pub partitions_over_p_min: Option<Spread>,
    /// Coverage.
    pub coverage: Option<Spread>,
    /// Time to 90 % coverage over the runs that got there.
    pub time_to_90: Option<Spread>,
    /// Runs that got to 90 % coverage.
    pub reached_90: usize,
    /// True contacts, all runs together.
    pub collisions: u64,
    /// Simulated over wall time.
    pub speedup: Option<Spread>,
    /// Incoherencies raised, all runs together.
    pub incoherencies: u32,
    /// Modelling outcomes, all runs together: `modelled` and each abort cause.
    pub modelling: BTreeMap<String, u32>,
    /// Coverage(t) over the seeds: `[t_s, q25, median, q75]` every 10 simulated s.
    pub coverage_band: Vec<[f64; 4]>,
    /// U_m(t) over the seeds (each run's last value at or before t, from
    /// the first target selection on): `[t_s, q25, median, q75]`.
    pub utility_band: Vec<[f64; 4]>,
}

/// The suite's summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Every run.
    pub runs: usize,
    /// Runs that passed.
    pub passed: usize,
    /// passed / runs.
    pub pass_rate: f64,
    /// Per world × variation × explorer, in plan order.
    pub groups: Vec<GroupSummary>,
}

/// The JSON report of `cogmap bench`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    /// The suite's name.
    pub suite: String,
    /// Simulated seconds per run.
    pub duration_s: f64,
    /// Seeds per world and variation (1..=N).
    pub seeds: u32,
    /// The explorers run.
    pub explorers: Vec<ExploreStrategy>,
    /// The pass criteria.
    pub criteria: CriteriaReport,
    /// Wall-clock seconds the whole bench took.
    pub wall_time_s: f64,
    /// The summary.
    pub summary: Summary,
    /// Every run, in plan order.
    pub runs: Vec<RunRecord>,
}

/// The criteria as reported (null where a criterion is not set).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CriteriaReport {
    /// Coverage at least.
    pub min_coverage: Option<f64>,
    /// e at most.
    pub max_error: Option<f64>,
    /// P / P_min at most.
    pub max_p_over_p_min: Option<f64>,
    /// Contacts at most.
    pub max_collisions: Option<u64>,
}

impl From<Criteria> for CriteriaReport {
    fn from(c: Criteria) -> Self {
        CriteriaReport {
            min_coverage: c.min_coverage,
            max_error: c.max_error,
            max_p_over_p_min: c.max_p_over_p_min,
            max_collisions: c.max_collisions,
        }
    }
}

/// Whether a report meets the criteria, and the criteria it misses.
pub fn judge(criteria: &Criteria, report: &SimReport) -> (bool, Vec<String>) {
    let mut failed = Vec::new();
    if report.escalated {
        failed.push("the run escalated".to_string());
    }
    if let Some(min) = criteria.min_coverage {
        if report.coverage.is_nan() || report.coverage < min {
            failed.push(format!("coverage {:.3} < {min}", report.coverage));
        }
    }
    if let Some(max) = criteria.max_error {
        if report.error.is_nan() || report.error > max {
            failed.push(format!("e {:.4} > {max}", report.error));
        }
    }
    if let Some(max) = criteria.max_p_over_p_min {
        if report.partitions_over_p_min.is_nan() || report.partitions_over_p_min > max {
            failed.push(format!(
                "P/P_min {:.2} > {max}",
                report.partitions_over_p_min
            ));
        }
    }
    if let Some(max) = criteria.max_collisions {
        if report.collisions > max {
            failed.push(format!("{} contacts > {max}", report.collisions));
        }
    }
    (failed.is_empty(), failed)
}

/// The median and range of `values` (None when empty); NaNs are left out.
pub fn spread(values: impl IntoIterator<Item = f64>) -> Option<Spread> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| !x.is_nan()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    };
    Some(Spread {
        median,
        min: v[0],
        max: v[n - 1],
    })
}

/// The `q`-quantile of sorted values (linear between order statistics).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (pos - lo as f64) * (sorted[hi] - sorted[lo])
}

/// A curve's last value at or before `t` (None before its first point).
fn value_at(curve: &[[f64; 2]], t: f64) -> Option<f64> {
    let n = curve.partition_point(|p| p[0] <= t);
    (n > 0).then(|| curve[n - 1][1])
}

/// The quartiles over the runs of a figure on the coverage curves' time
/// grid; times where no run has a finite value are left out.
fn band(reports: &[&SimReport], figure: impl Fn(&SimReport, f64) -> Option<f64>) -> Vec<[f64; 4]> {
    let grid: Vec<f64> = reports
        .iter()
        .max_by_key(|r| r.coverage_curve.len())
        .map(|r| r.coverage_curve.iter().map(|p| p[0]).collect())
        .unwrap_or_default();
    grid.into_iter()
        .filter_map(|t| {
            let mut v: Vec<f64> = reports
                .iter()
                .filter_map(|r| figure(r, t))
                .filter(|x| x.is_finite())
                .collect();
            if v.is_empty() {
                return None;
            }
            v.sort_by(f64::total_cmp);
            Some([t, quantile(&v, 0.25), quantile(&v, 0.5), quantile(&v, 0.75)])
        })
        .collect()
}

/// The summary of the runs: per world × variation × explorer in the order
/// first met, and over all.
pub fn summarize(runs: &[RunRecord]) -> Summary {
    let mut order: Vec<(String, String, ExploreStrategy)> = Vec::new();
    let mut groups: BTreeMap<(String, String, ExploreStrategy), Vec<&RunRecord>> = BTreeMap::new();
    for r in runs {
        let key = (r.world.clone(), r.variation.clone(), r.explorer);
        if !groups.contains_key(&key) {
            order.push(key.clone());
        }
        groups.entry(key).or_default().push(r);
    }
    let groups = order
        .into_iter()
        .map(|key| {
            let members = &groups[&key];
            let reports: Vec<&SimReport> =
                members.iter().filter_map(|r| r.report.as_ref()).collect();
            let passed = members.iter().filter(|r| r.pass).count();
            let mut modelling: BTreeMap<String, u32> = BTreeMap::new();
            for rep in &reports {
                *modelling.entry("modelled".into()).or_insert(0) += rep.modelling.modelled;
                for (cause, n) in &rep.modelling.aborted {
                    *modelling.entry(cause.clone()).or_insert(0) += n;
                }
            }
            let t90: Vec<f64> = reports
                .iter()
                .filter_map(|r| r.time_to_coverage.at_90)
                .collect();
            GroupSummary {
                world: key.0.clone(),
                variation: key.1.clone(),
                explorer: key.2,
                runs: members.len(),
                passed,
                pass_rate: passed as f64 / members.len().max(1) as f64,
                error: spread(reports.iter().map(|r| r.error)),
                partitions_over_p_min: spread(reports.iter().map(|r| r.partitions_over_p_min)),
                coverage: spread(reports.iter().map(|r| r.coverage)),
                reached_90: t90.len(),
                time_to_90: spread(t90),
                collisions: reports.iter().map(|r| r.collisions).sum(),
                speedup: spread(reports.iter().map(|r| r.speedup)),
                incoherencies: reports.iter().map(|r| r.modelling.incoherencies).sum(),
                modelling,
                coverage_band: band(&reports, |r, t| value_at(&r.coverage_curve, t)),
                utility_band: band(&reports, |r, t| value_at(&r.utility_curve, t)),
            }
        })
        .collect();
    let passed = runs.iter().filter(|r| r.pass).count();
    Summary {
        runs: runs.len(),
        passed,
        pass_rate: passed as f64 / runs.len().max(1) as f64,
        groups,
    }
}

/// A robot or network reference of a suite: presets stay names, files
/// become absolute paths (relative ones taken from the suite's directory).
fn suite_path(reference: &str, dir: Option<&Path>, preset: bool) -> String {
    if preset {
        return reference.to_string();
    }
    let path = Path::new(reference);
    let path = match dir {
        Some(d) if path.is_relative() => d.join(path),
        _ => path.to_path_buf(),
    };
    std::path::absolute(&path)
        .unwrap_or(path)
        .display()
        .to_string()
}

/// The world of a run: the suite's world with the variation applied.
fn vary_world(world: &World, v: &Variation) -> World {
    let mut w = match v.scale {
        Some(s) => world.scaled(s),
        None => world.clone(),
    };
    if let Some(start) = v.start {
        w.start = start;
    }
    if let Some(heading) = v.heading {
        w.start = Pose::new(w.start.x, w.start.y, heading);
    }
    w
}

/// Plans every run of the suite: each world of each variation × seeds × explorers.
pub fn plan(
    base: &Config,
    suite: &Suite,
    suite_dir: Option<&Path>,
    seeds: u32,
    explorers: &[ExploreStrategy],
) -> Result<Vec<RunPlan>, CommandError> {
    let mut out = Vec::new();
    let mut worlds: BTreeMap<String, World> = BTreeMap::new();
    for v in suite.variations() {
        let mut config = base.clone();
        if let Some(robot) = v.robot.as_ref().or(suite.robot.as_ref()) {
            config.robot.model =
                suite_path(robot, suite_dir, builtin::robot_preset(robot).is_some());
            // Another robot brings its own network (the one shipped for
            // its name) unless the variation names one.
            if v.robot.is_some() || suite.robot.as_deref() != Some(base.robot.model.as_str()) {
                config.neural.network.clear();
            }
        }
        if let Some(network) = &v.network {
            config.neural.network = suite_path(network, suite_dir, false);
        }
        if let Some(o) = v.odometry {
            let odo = &mut config.sim.odometry;
            odo.wheel_diameter_ratio = o.wheel_diameter_ratio.unwrap_or(odo.wheel_diameter_ratio);
            odo.wheel_base_ratio = o.wheel_base_ratio.unwrap_or(odo.wheel_base_ratio);
            odo.slip = o.slip.unwrap_or(odo.slip);
        }
        let model: RobotModel = config.robot_model()?;
        for spec in suite.worlds_of(&v) {
            let world = match worlds.get(spec) {
                Some(w) => w.clone(),
                None => {
                    let w = World::resolve_in(spec, suite_dir)?;
                    worlds.insert(spec.clone(), w.clone());
                    w
                }
            };
            let varied = vary_world(&world, &v);
            varied.validate().map_err(|e| {
                CommandError::Input(format!(
                    "suite {}: variation {} of world {spec}: {}: {}",
                    suite.name, v.name, e.key, e.message
                ))
            })?;
            if let Some(problem) = varied.start_clearance_problem(model.body_radius) {
                return Err(CommandError::Input(format!(
                    "suite {}: variation {}: {problem}",
                    suite.name, v.name
                )));
            }
            for seed in 1..=u64::from(seeds) {
                for &explorer in explorers {
                    let mut c = config.clone();
                    c.sim.seed = seed;
                    out.push(RunPlan {
                        world: spec.clone(),
                        variation: v.name.clone(),
                        seed,
                        explorer,
                        world_data: varied.clone(),
                        config: c,
                    });
                }
            }
        }
    }
    Ok(out)
}

/// What a worker hands back for one run.
struct Finished {
    record: RunRecord,
    /// The contact-sheet thumbnail (an SVG document), when asked for.
    thumbnail: Option<String>,
}

/// The most trajectory points a thumbnail draws.
const THUMBNAIL_TRAJECTORY: usize = 400;

fn thumbnail(run: &BatchRun, config: &Config, label: &str) -> String {
    let step = run
        .truth
        .trajectory
        .len()
        .div_ceil(THUMBNAIL_TRAJECTORY)
        .max(1);
    let trajectory: Vec<(f64, f64)> = run
        .truth
        .trajectory
        .iter()
        .step_by(step)
        .map(|(_, p)| (p.x, p.y))
        .collect();
    let min_passage = config
        .robot_model()
        .map(|m| 2.0 * m.body_radius + config.map.door_margin)
        .unwrap_or(0.0);
    let graph = TopologicalGraph::build(&run.map, min_passage);
    render_svg(
        &run.map,
        &Picture {
            world: Some(&run.world),
            graph: Some(&graph),
            trajectory: &trajectory,
            title: Some(label),
            ..Picture::default()
        },
    )
}

fn label_of(plan: &RunPlan, report: Option<&SimReport>, pass: bool) -> String {
    let verdict = if pass { "PASS" } else { "FAIL" };
    match report {
        Some(r) => format!(
            "{} / {} / seed {}: e {:.3}, coverage {:.2}, {verdict}",
            plan.world, plan.variation, plan.seed, r.error, r.coverage
        ),
        None => format!(
            "{} / {} / seed {}: did not run, {verdict}",
            plan.world, plan.variation, plan.seed
        ),
    }
}

/// Runs one planned run in a fresh temporary directory, on its own runtime.
fn execute_one(
    index: usize,
    plan: &RunPlan,
    duration: Duration,
    criteria: &Criteria,
    want_svg: bool,
) -> Finished {
    let dir = std::env::temp_dir().join(format!("cogmap-bench-{}-{index}", std::process::id()));
    let outcome = (|| -> Result<BatchRun, CommandError> {
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)
            .map_err(|e| CommandError::Runtime(format!("{}: {e}", dir.display())))?;
        let world_file = dir.join("world.toml");
        std::fs::write(&world_file, plan.world_data.to_toml())
            .map_err(|e| CommandError::Runtime(format!("{}: {e}", world_file.display())))?;
        let mut config = plan.config.clone();
        config.sim.world = world_file.display().to_string();
        config.state.dir = dir.join("state");
        let options = BatchOptions {
            duration,
            explorer: plan.explorer,
            learning: true,
            inject_panic: Vec::new(),
            progress: false,
            record: None,
        };
        let runtime = build_runtime(false)?;
        runtime.block_on(run_batch(&config, &options))
    })();
    let outcome = outcome.map(|run| {
        let (pass, failed) = judge(criteria, &run.report);
        let label = label_of(plan, Some(&run.report), pass);
        let thumb = want_svg.then(|| thumbnail(&run, &plan.config, &label));
        (run.report, pass, failed, thumb)
    });
    let _ = std::fs::remove_dir_all(&dir);
    match outcome {
        Ok((report, pass, failed, thumbnail)) => Finished {
            record: RunRecord {
                world: plan.world.clone(),
                variation: plan.variation.clone(),
                seed: plan.seed,
                explorer: plan.explorer,
                pass,
                failed,
                run_error: None,
                report: Some(report),
            },
            thumbnail,
        },
        Err(e) => Finished {
            record: RunRecord {
                world: plan.world.clone(),
                variation: plan.variation.clone(),
                seed: plan.seed,
                explorer: plan.explorer,
                pass: false,
                failed: vec!["the run did not complete".into()],
                run_error: Some(e.to_string()),
                report: None,
            },
            thumbnail: None,
        },
    }
}

/// Runs the plans on `jobs` threads; results come back in plan order.
fn run_all(
    plans: &[RunPlan],
    jobs: usize,
    duration: Duration,
    criteria: &Criteria,
    want_svg: bool,
) -> Vec<Finished> {
    let bar = if std::io::stderr().is_terminal() {
        let bar =
            ProgressBar::with_draw_target(Some(plans.len() as u64), ProgressDrawTarget::stderr());
        if let Ok(style) = ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs ({elapsed} wall, eta {eta}) {msg}",
        ) {
            bar.set_style(style);
        }
        bar
    } else {
        ProgressBar::hidden()
    };
    let next = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel::<(usize, Finished)>();
    let mut slots: Vec<Option<Finished>> = (0..plans.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        for worker in 0..jobs.max(1).min(plans.len().max(1)) {
            let tx = tx.clone();
            let next = &next;
            let spawned = std::thread::Builder::new()
                .name(format!("bench-{worker}"))
                // The actors' futures live on this thread's stack while polled.
                .stack_size(16 * 1024 * 1024)
                .spawn_scoped(scope, move || loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(plan) = plans.get(i) else { break };
                    let finished = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        execute_one(i, plan, duration, criteria, want_svg)
                    }))
                    .unwrap_or_else(|_| Finished {
                        record: RunRecord {
                            world: plan.world.clone(),
                            variation: plan.variation.clone(),
                            seed: plan.seed,
                            explorer: plan.explorer,
                            pass: false,
                            failed: vec!["the run did not complete".into()],
                            run_error: Some("the run panicked".into()),
                            report: None,
                        },
                        thumbnail: None,
                    });
                    if tx.send((i, finished)).is_err() {
                        break;
                    }
                });
            if let Err(e) = spawned {
                tracing::error!(error = %e, "cannot start a bench worker thread");
            }
        }
        drop(tx);
        for (i, finished) in rx {
            bar.set_message(format!(
                "{} / {} / seed {}",
                plans[i].world, plans[i].variation, plans[i].seed
            ));
            bar.inc(1);
            slots[i] = Some(finished);
        }
    });
    bar.finish_and_clear();
    slots
        .into_iter()
        .zip(plans)
        .map(|(slot, plan)| {
            slot.unwrap_or_else(|| Finished {
                record: RunRecord {
                    world: plan.world.clone(),
                    variation: plan.variation.clone(),
                    seed: plan.seed,
                    explorer: plan.explorer,
                    pass: false,
                    failed: vec!["the run did not complete".into()],
                    run_error: Some("no worker ran it".into()),
                    report: None,
                },
                thumbnail: None,
            })
        })
        .collect()
}

fn fmt_spread(s: Option<Spread>, digits: usize) -> String {
    match s {
        Some(s) => format!("{:.d$} [{:.d$}–{:.d$}]", s.median, s.min, s.max, d = digits),
        None => "–".into(),
    }
}

/// The modelling outcomes of a group that happened, largest first.
fn histogram_text(modelling: &BTreeMap<String, u32>) -> String {
    let mut items: Vec<(&String, &u32)> = modelling.iter().filter(|(_, n)| **n > 0).collect();
    items.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    if items.is_empty() {
        return "none".into();
    }
    items
        .iter()
        .map(|(k, n)| format!("{k} {n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The table `cogmap bench` prints.
pub fn table(report: &BenchReport) -> String {
    let s = &report.summary;
    let explorers = report.explorers.len() > 1;
    let mut out = format!(
        "cogmap bench: suite {} — {} runs ({} s each, seeds 1–{}), {} passed ({:.0} %), {:.1} wall s\n",
        report.suite,
        s.runs,
        report.duration_s,
        report.seeds,
        s.passed,
        100.0 * s.pass_rate,
        report.wall_time_s
    );
    let c = &report.criteria;
    let mut crit = Vec::new();
    if let Some(v) = c.min_coverage {
        crit.push(format!("coverage ≥ {v}"));
    }
    if let Some(v) = c.max_error {
        crit.push(format!("e ≤ {v}"));
    }
    if let Some(v) = c.max_p_over_p_min {
        crit.push(format!("P/P_min ≤ {v}"));
    }
    if let Some(v) = c.max_collisions {
        crit.push(format!("contacts ≤ {v}"));
    }
    out.push_str(&format!(
        "pass: {}\n\n",
        if crit.is_empty() {
            "no criteria".into()
        } else {
            crit.join(", ")
        }
    ));
    let header = [
        "world",
        "variation",
        "pass",
        "e median [range]",
        "P/P_min",
        "coverage",
        "t90 s (reached)",
        "contacts",
        "speed-up",
        "modelling outcomes",
    ];
    let mut rows: Vec<Vec<String>> = vec![header.iter().map(|h| h.to_string()).collect()];
    for g in &s.groups {
        let variation = if explorers {
            format!("{} ({:?})", g.variation, g.explorer).to_lowercase()
        } else {
            g.variation.clone()
        };
        rows.push(vec![
            g.world.clone(),
            variation,
            format!("{}/{}", g.passed, g.runs),
            fmt_spread(g.error, 3),
            fmt_spread(g.partitions_over_p_min, 2),
            fmt_spread(g.coverage, 2),
            format!(
                "{} ({}/{})",
                g.time_to_90
                    .map_or("–".into(), |t| format!("{:.0}", t.median)),
                g.reached_90,
                g.runs
            ),
            g.collisions.to_string(),
            g.speedup
                .map_or("–".into(), |v| format!("{:.0}×", v.median)),
            histogram_text(&g.modelling),
        ]);
    }
    let widths: Vec<usize> = (0..header.len())
        .map(|i| rows.iter().map(|r| r[i].chars().count()).max().unwrap_or(0))
        .collect();
    for (k, row) in rows.iter().enumerate() {
        let line: Vec<String> = row
            .iter()
            .zip(&widths)
            .map(|(cell, w)| format!("{cell}{}", " ".repeat(w - cell.chars().count())))
            .collect();
        out.push_str(line.join("  ").trim_end());
        out.push('\n');
        if k == 0 {
            let rule: Vec<String> = widths.iter().map(|w| "-".repeat(*w)).collect();
            out.push_str(&rule.join("  "));
            out.push('\n');
        }
    }
    // The histogram of modelling outcomes over the whole suite.
    let mut total: BTreeMap<String, u32> = BTreeMap::new();
    for g in &s.groups {
        for (k, n) in &g.modelling {
            *total.entry(k.clone()).or_insert(0) += n;
        }
    }
    let episodes: u32 = total.values().sum();
    out.push_str(&format!("\nmodelling episodes: {episodes}\n"));
    let peak = total.values().copied().max().unwrap_or(0).max(1);
    let mut items: Vec<(&String, &u32)> = total.iter().filter(|(_, n)| **n > 0).collect();
    items.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    let name_width = items.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
    for (k, n) in items {
        let bar = "#".repeat(((f64::from(*n) / f64::from(peak)) * 40.0).ceil() as usize);
        out.push_str(&format!("  {k:<name_width$} {n:>6} {bar}\n"));
    }
    let broken: Vec<&RunRecord> = report
        .runs
        .iter()
        .filter(|r| r.run_error.is_some())
        .collect();
    for r in broken {
        out.push_str(&format!(
            "run {} / {} / seed {} did not complete: {}\n",
            r.world,
            r.variation,
            r.seed,
            r.run_error.as_deref().unwrap_or("")
        ));
    }
    out
}

/// The attribute `name="…"` of an SVG document's root element.
fn root_attribute<'a>(svg: &'a str, name: &str) -> Option<&'a str> {
    let start = svg.find("<svg")?;
    let end = start + svg[start..].find('>')?;
    let tag = &svg[start..end];
    let key = format!(" {name}=\"");
    let at = tag.find(&key)? + key.len();
    let len = tag[at..].find('"')?;
    Some(&tag[at..at + len])
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Colours of the explorers in the curves.
fn explorer_colour(e: ExploreStrategy) -> &'static str {
    match e {
        ExploreStrategy::Active => "#1f5fbf",
        ExploreStrategy::Random => "#d0651a",
        ExploreStrategy::Frontier => "#2e9e4a",
    }
}

/// One plot of a figure over time: the median line and the interquartile
/// band per explorer, with axes, ticks, units and a legend.
fn plot(
    out: &mut String,
    (x, y, w, h): (f64, f64, f64, f64),
    title: &str,
    y_label: &str,
    series: &[(ExploreStrategy, &[[f64; 4]])],
) {
    let t_max = series
        .iter()
        .flat_map(|(_, b)| b.iter().map(|p| p[0]))
        .fold(0.0_f64, f64::max)
        .max(1.0);
    let v_max = series
        .iter()
        .flat_map(|(_, b)| b.iter().map(|p| p[3]))
        .fold(0.0_f64, f64::max);
    let v_max = if v_max > 0.0 { v_max } else { 1.0 };
    let (px, py, pw, ph) = (x + 50.0, y + 20.0, w - 60.0, h - 50.0);
    let sx = |t: f64| px + t / t_max * pw;
    let sy = |v: f64| py + ph - (v / v_max).clamp(0.0, 1.0) * ph;
    out.push_str(&format!(
        "<g class=\"plot\">\n<text x=\"{px}\" y=\"{}\" font-family=\"sans-serif\" font-size=\"12\">{}</text>\n\
         <rect x=\"{px}\" y=\"{py}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"#333\"/>\n",
        y + 14.0,
        escape(title)
    ));
    for k in 0..=4 {
        let f = f64::from(k) / 4.0;
        out.push_str(&format!(
            "<text x=\"{}\" y=\"{}\" font-family=\"sans-serif\" font-size=\"9\" text-anchor=\"middle\">{:.0}</text>\n\
             <text x=\"{}\" y=\"{}\" font-family=\"sans-serif\" font-size=\"9\" text-anchor=\"end\">{}</text>\n",
            px + f * pw,
            py + ph + 11.0,
            f * t_max,
            px - 3.0,
            py + ph - f * ph + 3.0,
            compact(f * v_max)
        ));
    }
    out.push_str(&format!(
        "<text x=\"{}\" y=\"{}\" font-family=\"sans-serif\" font-size=\"10\" text-anchor=\"middle\">simulated time (s)</text>\n\
         <text x=\"{}\" y=\"{}\" font-family=\"sans-serif\" font-size=\"10\" text-anchor=\"middle\" transform=\"rotate(-90 {} {})\">{}</text>\n",
        px + 0.5 * pw,
        py + ph + 24.0,
        x + 12.0,
        py + 0.5 * ph,
        x + 12.0,
        py + 0.5 * ph,
        escape(y_label)
    ));
    for (i, (explorer, b)) in series.iter().enumerate() {
        let colour = explorer_colour(*explorer);
        if !b.is_empty() {
            let point = |t: f64, v: f64| format!("{:.1},{:.1}", sx(t), sy(v));
            let upper: Vec<String> = b.iter().map(|p| point(p[0], p[3])).collect();
            let lower: Vec<String> = b.iter().rev().map(|p| point(p[0], p[1])).collect();
            let median: Vec<String> = b.iter().map(|p| point(p[0], p[2])).collect();
            out.push_str(&format!(
                "<polygon class=\"band\" points=\"{} {}\" fill=\"{colour}\" fill-opacity=\"0.2\" stroke=\"none\"/>\n\
                 <polyline class=\"median\" points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\"/>\n",
                upper.join(" "),
                lower.join(" "),
                median.join(" ")
            ));
        }
        let ly = py + 10.0 + 12.0 * i as f64;
        out.push_str(&format!(
            "<line x1=\"{}\" y1=\"{ly}\" x2=\"{}\" y2=\"{ly}\" stroke=\"{colour}\" stroke-width=\"2\"/>\n\
             <text x=\"{}\" y=\"{}\" font-family=\"sans-serif\" font-size=\"10\">{} (median, quartiles)</text>\n",
            px + pw - 150.0,
            px + pw - 135.0,
            px + pw - 130.0,
            ly + 3.0,
            format!("{explorer:?}").to_lowercase()
        ));
    }
    out.push_str("</g>\n");
}

/// A tick label: plain for ordinary values, exponent form for huge or tiny ones.
fn compact(v: f64) -> String {
    if v == 0.0 || (0.01..10_000.0).contains(&v.abs()) {
        format!("{v:.2}")
    } else {
        format!("{v:.1e}")
    }
}

/// The curves (paper Fig. 14): per world and variation, U_m(t) and
/// coverage(t), one colour per explorer; with the height they take.
pub fn curves(summary: &Summary) -> (String, f64) {
    const PLOT_W: f64 = 520.0;
    const PLOT_H: f64 = 200.0;
    let mut keys: Vec<(String, String)> = Vec::new();
    for g in &summary.groups {
        let key = (g.world.clone(), g.variation.clone());
        if !keys.contains(&key) {
            keys.push(key);
        }
    }
    let mut out = String::from("<g class=\"curves\">\n");
    for (row, (world, variation)) in keys.iter().enumerate() {
        let groups: Vec<&GroupSummary> = summary
            .groups
            .iter()
            .filter(|g| &g.world == world && &g.variation == variation)
            .collect();
        let y = row as f64 * PLOT_H;
        let utility: Vec<(ExploreStrategy, &[[f64; 4]])> = groups
            .iter()
            .map(|g| (g.explorer, g.utility_band.as_slice()))
            .collect();
        let coverage: Vec<(ExploreStrategy, &[[f64; 4]])> = groups
            .iter()
            .map(|g| (g.explorer, g.coverage_band.as_slice()))
            .collect();
        plot(
            &mut out,
            (0.0, y, PLOT_W, PLOT_H),
            &format!("{world} / {variation}: U_m(t)"),
            "U_m (mean exploration utility)",
            &utility,
        );
        plot(
            &mut out,
            (PLOT_W, y, PLOT_W, PLOT_H),
            &format!("{world} / {variation}: coverage(t)"),
            "coverage (fraction of the bounds)",
            &coverage,
        );
    }
    out.push_str("</g>\n");
    (out, keys.len() as f64 * PLOT_H)
}

/// The contact sheet: one thumbnail per run (the learned map over the true
/// world, as `cogmap sim --svg` draws it), labelled, in plan order.
pub fn contact_sheet(suite: &str, runs: &[RunRecord], thumbnails: &[Option<String>]) -> String {
    contact_sheet_with(suite, runs, thumbnails, None)
}

/// The contact sheet, with the curves of `summary` above it when given.
pub fn contact_sheet_with(
    suite: &str,
    runs: &[RunRecord],
    thumbnails: &[Option<String>],
    summary: Option<&Summary>,
) -> String {
    const COLUMNS: usize = 6;
    const CELL_W: f64 = 260.0;
    const THUMB_H: f64 = 200.0;
    const LABEL_H: f64 = 34.0;
    const TITLE_H: f64 = 30.0;
    let rows = runs.len().div_ceil(COLUMNS).max(1);
    let (curves_svg, curves_h) = summary.map(curves).unwrap_or_default();
    let width = COLUMNS as f64 * CELL_W;
    let top = TITLE_H + curves_h;
    let height = top + rows as f64 * (THUMB_H + LABEL_H);
    let mut out = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" \
         viewBox=\"0 0 {width} {height}\">\n<rect width=\"{width}\" height=\"{height}\" fill=\"white\"/>\n\
         <text x=\"8\" y=\"20\" font-family=\"sans-serif\" font-size=\"16\">cogmap bench: suite {} ({} runs)</text>\n",
        escape(suite),
        runs.len()
    );
    if curves_h > 0.0 {
        out.push_str(&format!(
            "<g transform=\"translate(0 {TITLE_H})\">\n{curves_svg}</g>\n"
        ));
    }
    for (i, (run, thumb)) in runs.iter().zip(thumbnails).enumerate() {
        let (col, row) = (i % COLUMNS, i / COLUMNS);
        let (x, y) = (col as f64 * CELL_W, top + row as f64 * (THUMB_H + LABEL_H));
        out.push_str(&format!(
            "<g class=\"thumbnail\" data-run=\"{i}\" data-pass=\"{}\">\n",
            run.pass
        ));
        match thumb.as_deref().map(|t| (t, root_attribute(t, "viewBox"))) {
            Some((t, Some(view_box))) => {
                let body = t.find("<svg").map_or(t, |k| &t[k..]);
                out.push_str(&format!(
                    "<svg x=\"{}\" y=\"{y}\" width=\"{}\" height=\"{THUMB_H}\" viewBox=\"{view_box}\">\n{body}\n</svg>\n",
                    x + 4.0,
                    CELL_W - 8.0
                ));
            }
            _ => out.push_str(&format!(
                "<rect x=\"{}\" y=\"{y}\" width=\"{}\" height=\"{THUMB_H}\" fill=\"#fdd\"/>\n",
                x + 4.0,
                CELL_W - 8.0
            )),
        }
        let (figures, colour) = match &run.report {
            Some(r) => (
                format!("e {:.3}  coverage {:.2}", r.error, r.coverage),
                if run.pass { "#1a7f1a" } else { "#c01010" },
            ),
            None => ("did not run".to_string(), "#c01010"),
        };
        out.push_str(&format!(
            "<text x=\"{}\" y=\"{}\" font-family=\"sans-serif\" font-size=\"11\">{} / {} / seed {}</text>\n\
             <text x=\"{}\" y=\"{}\" font-family=\"sans-serif\" font-size=\"11\" fill=\"{colour}\">{figures}  {}</text>\n</g>\n",
            x + 6.0,
            y + THUMB_H + 13.0,
            escape(&run.world),
            escape(&run.variation),
            run.seed,
            x + 6.0,
            y + THUMB_H + 27.0,
            if run.pass { "PASS" } else { "FAIL" }
        ));
    }
    out.push_str("</svg>\n");
    out
}

fn write_file(path: &Path, text: &str) -> Result<(), CommandError> {
    std::fs::write(path, text)
        .map_err(|e| CommandError::Runtime(format!("{}: cannot write: {e}", path.display())))
}

/// Runs `cogmap bench`.
pub fn execute(args: &BenchArgs) -> Result<(), CommandError> {
    // The suite names the robot and the worlds: the file's own `sim.world`
    // is not run, and each run's start is checked against its robot below.
    let config = match &args.config {
        Some(path) => Config::load(path)?,
        None => Config::embedded_default(),
    };
    // Many runs log at once: errors only, unless RUST_LOG asks for more.
    let mut log = config.log.clone();
    log.filter = "error".into();
    logging::init(&log)?;
    let (suite, suite_dir) =
        Suite::resolve(&args.suite).map_err(|e| super::from_flag(e, "--suite"))?;
    let seeds = args.seeds.or(suite.seeds).unwrap_or(10);
    if seeds == 0 {
        return Err(CommandError::Input(
            "--seeds 0: at least one seed is needed".into(),
        ));
    }
    let jobs = match args.jobs {
        Some(0) => {
            return Err(CommandError::Input(
                "--jobs 0: at least one job is needed".into(),
            ))
        }
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let mut explorers = args.explorer.clone();
    explorers.dedup();
    let duration = Duration::from_secs_f64(suite.duration);
    let plans = plan(&config, &suite, suite_dir.as_deref(), seeds, &explorers)?;
    let wall = std::time::Instant::now();
    let finished = run_all(&plans, jobs, duration, &suite.criteria, args.svg.is_some());
    let wall_time_s = wall.elapsed().as_secs_f64();
    let (runs, thumbnails): (Vec<RunRecord>, Vec<Option<String>>) = finished
        .into_iter()
        .map(|f| (f.record, f.thumbnail))
        .unzip();
    let report = BenchReport {
        suite: suite.name.clone(),
        duration_s: suite.duration,
        seeds,
        explorers,
        criteria: suite.criteria.into(),
        wall_time_s,
        summary: summarize(&runs),
        runs,
    };
    print!("{}", table(&report));
    if let Some(path) = &args.report {
        let json = serde_json::to_string_pretty(&report)
            .map_err(|e| CommandError::Runtime(format!("encoding the report: {e}")))?;
        write_file(path, &(json + "\n"))?;
    }
    if let Some(path) = &args.svg {
        // The curves of paper Fig. 14 when explorers are compared.
        let summary = (report.explorers.len() > 1).then_some(&report.summary);
        write_file(
            path,
            &contact_sheet_with(&report.suite, &report.runs, &thumbnails, summary),
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::commands::sim::{CoverageMarks, ModellingCounts};

    fn report(error: f64, coverage: f64, t90: Option<f64>) -> SimReport {
        SimReport {
            recording: None,
            world: "w".into(),
            robot: "khepera".into(),
            seed: 1,
            explorer: ExploreStrategy::Active,
            partitions: 20,
            free_partitions: 12,
            error,
            coverage,
            false_free_area_m2: 0.0,
            false_occupied_area_m2: error,
            uncovered_area_m2: 0.0,
            sim_time_s: 3600.0,
            wall_time_s: 1.0,
            distance_m: 50.0,
            obstacles_modelled: 3,
            actor_restarts: 0,
            utility_curve: Vec::new(),
            collisions: 1,
            escalated: false,
            coverage_curve: Vec::new(),
            error_curve: Vec::new(),
            pose_error_curve: Vec::new(),
            time_to_coverage: CoverageMarks {
                at_90: t90,
                ..CoverageMarks::default()
            },
            distance_to_coverage: CoverageMarks::default(),
            modelling: ModellingCounts {
                incoherencies: 4,
                modelled: 3,
                aborted: [("lost-contact".to_string(), 1), ("budget".to_string(), 0)]
                    .into_iter()
                    .collect(),
            },
            p_min: 19,
            partitions_in_bounds: 20,
            partitions_over_p_min: 20.0 / 19.0,
            speedup: 3600.0,
        }
    }

    fn record(world: &str, seed: u64, criteria: &Criteria, r: SimReport) -> RunRecord {
        let (pass, failed) = judge(criteria, &r);
        RunRecord {
            world: world.into(),
            variation: "base".into(),
            seed,
            explorer: ExploreStrategy::Active,
            pass,
            failed,
            run_error: None,
            report: Some(r),
        }
    }

    const KHEPERA: Criteria = Criteria {
        min_coverage: Some(0.9),
        max_error: Some(0.15),
        max_p_over_p_min: None,
        max_collisions: None,
    };

    #[test]
    fn a_run_passes_only_when_every_criterion_holds() {
        assert_eq!(judge(&KHEPERA, &report(0.10, 0.95, None)), (true, vec![]));
        // The bounds themselves pass.
        assert!(judge(&KHEPERA, &report(0.15, 0.9, None)).0);
        let (pass, failed) = judge(&KHEPERA, &report(0.2, 0.95, None));
        assert!(!pass);
        assert_eq!(failed, vec!["e 0.2000 > 0.15".to_string()]);
        let (pass, failed) = judge(&KHEPERA, &report(0.3, 0.5, None));
        assert!(!pass);
        assert_eq!(failed.len(), 2, "{failed:?}");
        assert!(!judge(&KHEPERA, &report(f64::NAN, 0.95, None)).0);
        let mut escalated = report(0.1, 0.95, None);
        escalated.escalated = true;
        assert!(!judge(&KHEPERA, &escalated).0);
        // Criteria not set are not checked; those set are.
        let none = Criteria::default();
        assert!(judge(&none, &report(0.9, 0.1, None)).0);
        let strict = Criteria {
            max_p_over_p_min: Some(1.01),
            max_collisions: Some(0),
            ..Criteria::default()
        };
        let (pass, failed) = judge(&strict, &report(0.0, 1.0, None));
        assert!(!pass);
        assert_eq!(failed.len(), 2, "{failed:?}");
    }

    #[test]
    fn the_summary_counts_passes_and_takes_medians_per_group() {
        let runs = vec![
            record("lab", 1, &KHEPERA, report(0.10, 0.95, Some(900.0))),
            record("lab", 2, &KHEPERA, report(0.20, 0.97, Some(1200.0))),
            record("lab", 3, &KHEPERA, report(0.12, 0.91, None)),
            record("maze", 1, &KHEPERA, report(0.50, 0.40, None)),
            RunRecord {
                pass: false,
                failed: vec!["the run did not complete".into()],
                run_error: Some("boom".into()),
                report: None,
                ..record("maze", 2, &KHEPERA, report(0.0, 1.0, None))
            },
        ];
        let s = summarize(&runs);
        assert_eq!((s.runs, s.passed), (5, 2));
        assert!((s.pass_rate - 0.4).abs() < 1e-12);
        assert_eq!(s.groups.len(), 2);
        let lab = &s.groups[0];
        assert_eq!((lab.world.as_str(), lab.runs, lab.passed), ("lab", 3, 2));
        assert_eq!(
            lab.error,
            Some(Spread {
                median: 0.12,
                min: 0.10,
                max: 0.20
            })
        );
        assert_eq!(lab.reached_90, 2);
        assert_eq!(lab.time_to_90.map(|t| t.median), Some(1050.0));
        assert_eq!(lab.collisions, 3);
        assert_eq!(lab.modelling.get("modelled"), Some(&9));
        assert_eq!(lab.modelling.get("lost-contact"), Some(&3));
        assert_eq!(lab.incoherencies, 12);
        let maze = &s.groups[1];
        // The run that did not complete counts as a run and a failure, without figures.
        assert_eq!((maze.runs, maze.passed), (2, 0));
        assert_eq!(maze.error.map(|e| e.median), Some(0.5));
        assert_eq!(maze.time_to_90, None);
        assert_eq!(spread(Vec::<f64>::new()), None);
    }

    #[test]
    fn bands_are_quartiles_over_the_seeds_on_the_curve_grid() {
        let mut runs = Vec::new();
        for (seed, (c, u)) in [(0.2, 1.0), (0.4, 2.0), (0.6, 3.0), (0.8, 4.0)]
            .into_iter()
            .enumerate()
        {
            let mut r = report(0.1, c, None);
            r.coverage_curve = vec![[0.0, 0.0], [10.0, c], [20.0, c]];
            // U_m exists from the first selection (t = 15) on.
            r.utility_curve = vec![[15.0, u], [17.0, 2.0 * u]];
            runs.push(record("lab", seed as u64 + 1, &KHEPERA, r));
        }
        let s = summarize(&runs);
        let g = &s.groups[0];
        assert_eq!(g.coverage_band.len(), 3);
        let [t, q25, median, q75] = g.coverage_band[1];
        assert_eq!(t, 10.0);
        assert!((median - 0.5).abs() < 1e-12, "{median}");
        assert!(
            (q25 - 0.35).abs() < 1e-12 && (q75 - 0.65).abs() < 1e-12,
            "{q25} {q75}"
        );
        // Before t = 15 no run has U_m: the band starts at 20 s with each run's last value.
        assert_eq!(g.utility_band.len(), 1);
        assert_eq!(g.utility_band[0][0], 20.0);
        assert!((g.utility_band[0][2] - 5.0).abs() < 1e-12);
        let (svg, height) = curves(&s);
        assert_eq!(svg.matches("class=\"plot\"").count(), 2);
        assert_eq!(svg.matches("class=\"median\"").count(), 2);
        assert!(svg.contains("simulated time (s)") && svg.contains("active (median, quartiles)"));
        assert!(height > 0.0);
    }

    #[test]
    fn the_table_and_the_sheet_show_every_group_and_run() {
        let runs = vec![
            record("lab", 1, &KHEPERA, report(0.10, 0.95, Some(900.0))),
            record("lab", 2, &KHEPERA, report(0.20, 0.97, Some(1200.0))),
        ];
        let report = BenchReport {
            suite: "t".into(),
            duration_s: 3600.0,
            seeds: 2,
            explorers: vec![ExploreStrategy::Active],
            criteria: KHEPERA.into(),
            wall_time_s: 1.0,
            summary: summarize(&runs),
            runs: runs.clone(),
        };
        let text = table(&report);
        let row = text.lines().find(|l| l.starts_with("lab")).expect("row");
        assert!(row.contains("1/2"), "{row}");
        assert!(row.contains("0.150 [0.100–0.200]"), "{row}");
        assert!(row.contains("1050 (2/2)"), "{row}");
        assert!(row.contains("modelled 6, lost-contact 2"), "{row}");
        let thumb = "<?xml version=\"1.0\"?><svg viewBox=\"0 0 10 20\" width=\"10\"><rect/></svg>";
        let sheet = contact_sheet("t", &runs, &[Some(thumb.into()), None]);
        assert_eq!(sheet.matches("class=\"thumbnail\"").count(), 2);
        assert!(sheet.contains("viewBox=\"0 0 10 20\""));
        assert!(!sheet.contains("<?xml version=\"1.0\"?><svg viewBox"));
        assert!(sheet.contains("PASS") && sheet.contains("FAIL"));
    }
}
