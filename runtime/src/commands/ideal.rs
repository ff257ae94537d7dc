//! `cogmap ideal`: the map perfect perception would build. The true free
//! space's outlines (the perimeter around the start and each obstacle
//! cluster) go through the learner's own insertion code
//! ([`Partitioning::insert_obstacle`](cogmap_actors::map::Partitioning::insert_obstacle)),
//! in the given or a seeded random order; the command prints a summary
//! and optionally writes a JSON report and an SVG picture.

use std::path::PathBuf;

use crate::evaluation::evaluate;
use crate::evaluation::ideal::{ideal_map, InsertionOrder};
use crate::evaluation::picture::{render_svg, Picture};
use cogmap_actors::map::{planner, PartitionParams, Partitioning, TopologicalGraph};
use cogmap_config::schema::MapSection;
use cogmap_config::sections::map::PartitionStrategy;
use cogmap_config::RobotModel;
use cogmap_sim::World;
use serde::Serialize;

use crate::error::CommandError;

/// Insertion order of the outlines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OrderArg {
    /// The perimeter first, then the obstacle clusters in world-file order.
    Given,
    /// Shuffled with `--seed`.
    Random,
}

/// Partitioning strategy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StrategyArg {
    /// The paper's rule (corners to the closest perpendicular edge, then merges).
    Paper,
    /// Every label region re-partitioned into the fewest rectangles.
    Minimal,
    /// The paper's rule, then the touched region re-partitioned into the fewest rectangles.
    Local,
}

/// Arguments of `cogmap ideal`.
#[derive(Debug, clap::Args)]
pub struct IdealArgs {
    /// A built-in world (`lab`, `office`, `corridor`) or a world file.
    #[arg(long, value_name = "NAME|FILE")]
    pub world: String,
    /// Insertion order of the outlines.
    #[arg(long, value_enum, default_value = "given")]
    pub order: OrderArg,
    /// Seed of the random order.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub seed: u64,
    /// Partitioning strategy.
    #[arg(long, value_enum, default_value = "local")]
    pub strategy: StrategyArg,
    /// The robot whose diameter decides which passages become graph arcs.
    #[arg(long, value_name = "NAME|FILE", default_value = "khepera")]
    pub robot: String,
    /// Write the JSON report here.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Write an SVG picture here.
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
}

/// The JSON report of `cogmap ideal`.
#[derive(Debug, Serialize)]
struct IdealReport<'a> {
    world: &'a str,
    robot: &'a str,
    strategy: &'a str,
    order: &'a str,
    seed: u64,
    partitions: usize,
    free_partitions: usize,
    p_min: usize,
    p_over_p_min: f64,
    error: f64,
    coverage: f64,
    false_free_area: f64,
    false_occupied_area: f64,
    uncovered_area: f64,
    unreachable_free_area: f64,
    graph_nodes: usize,
    graph_arcs: usize,
    negative_experiences: usize,
    outlines: usize,
}

/// The low-level plan from the start to the farthest reachable partition,
/// drawn in the picture to show the planner on the ideal map (empty if the
/// start is in no free partition).
fn demo_route(
    map: &Partitioning,
    graph: &TopologicalGraph,
    start: (f64, f64),
    clearance: f64,
) -> Vec<(f64, f64)> {
    let Ok(from) = planner::start_partition(map, start) else {
        return Vec::new();
    };
    let comps = graph.components();
    let Some(from_node) = graph.index_of(from) else {
        return Vec::new();
    };
    let far = graph
        .nodes()
        .iter()
        .enumerate()
        .filter(|(k, _)| comps[*k] == comps[from_node])
        .filter_map(|(_, &id)| map.get(id).map(|p| (id, p.rect.center())))
        .max_by(|a, b| {
            let d = |c: (f64, f64)| (c.0 - start.0).abs() + (c.1 - start.1).abs();
            d(a.1).total_cmp(&d(b.1)).then(b.0.cmp(&a.0))
        });
    let Some((target, _)) = far else {
        return Vec::new();
    };
    planner::shortest_path(map, graph, start, target)
        .and_then(|plan| planner::waypoints(map, start, &plan, clearance))
        .map(|w| std::iter::once(start).chain(w).collect())
        .unwrap_or_default()
}

/// Runs `cogmap ideal`.
pub fn execute(args: &IdealArgs) -> Result<(), CommandError> {
    check_outputs(&args.report, &args.svg)?;
    let world = World::resolve(&args.world).map_err(|e| super::from_flag(e, "--world"))?;
    let robot = RobotModel::resolve(&args.robot).map_err(|e| super::from_flag(e, "--robot"))?;
    let section = MapSection {
        strategy: match args.strategy {
            StrategyArg::Paper => PartitionStrategy::Paper,
            StrategyArg::Minimal => PartitionStrategy::Minimal,
            StrategyArg::Local => PartitionStrategy::Local,
        },
        ..MapSection::default()
    };
    let order = match args.order {
        OrderArg::Given => InsertionOrder::Given,
        OrderArg::Random => InsertionOrder::Random,
    };
    let (map, outlines) = ideal_map(
        &world,
        PartitionParams::from_config(&section),
        order,
        args.seed,
    )
    .map_err(|e| CommandError::Input(format!("{}: {e}", args.world)))?;
    let graph = TopologicalGraph::build(&map, 2.0 * robot.body_radius + section.door_margin);
    let eval = evaluate(&map, &world);
    let strategy = match args.strategy {
        StrategyArg::Paper => "paper",
        StrategyArg::Minimal => "minimal",
        StrategyArg::Local => "local",
    };
    let order_name = match args.order {
        OrderArg::Given => "given",
        OrderArg::Random => "random",
    };
    let report = IdealReport {
        world: &world.name,
        robot: &args.robot,
        strategy,
        order: order_name,
        seed: args.seed,
        partitions: eval.partitions,
        free_partitions: eval.free_partitions,
        p_min: eval.p_min,
        p_over_p_min: eval.p_over_p_min,
        error: eval.error,
        coverage: eval.coverage,
        false_free_area: eval.false_free_area,
        false_occupied_area: eval.false_occupied_area,
        uncovered_area: eval.uncovered_area,
        unreachable_free_area: outlines.unreachable_free_area,
        graph_nodes: graph.nodes().len(),
        graph_arcs: graph.arcs().len(),
        negative_experiences: map.negative().len(),
        outlines: 1 + outlines.obstacles.len(),
    };
    crate::output::stdout(&format!(
        "world {}  strategy {strategy}  order {order_name}  seed {}\n\
         P = {}  free = {}  p_min = {}  P/p_min = {:.3}\n\
         error = {:.4}  coverage = {:.4}  graph: {} nodes, {} arcs\n",
        world.name,
        args.seed,
        report.partitions,
        report.free_partitions,
        report.p_min,
        report.p_over_p_min,
        report.error,
        report.coverage,
        report.graph_nodes,
        report.graph_arcs
    ))?;
    if let Some(path) = &args.report {
        let text = serde_json::to_string_pretty(&report)
            .map_err(|e| CommandError::Runtime(format!("report: {e}")))?;
        crate::output::write_file(path, text + "\n")?;
    }
    if let Some(path) = &args.svg {
        let route = demo_route(
            &map,
            &graph,
            (world.start.x, world.start.y),
            robot.body_radius,
        );
        let title = format!(
            "ideal {} ({strategy}, {order_name}): P = {}, p_min = {}, e = {:.4}",
            world.name, report.partitions, report.p_min, report.error
        );
        let text = render_svg(
            &map,
            &Picture {
                world: Some(&world),
                graph: Some(&graph),
                path: &route,
                title: Some(&title),
                ..Picture::default()
            },
        );
        crate::output::write_file(path, text)?;
    }
    Ok(())
}

/// Checks `--report` and `--svg` before any work (exit 2, "cannot write FILE").
pub(crate) fn check_outputs(
    report: &Option<std::path::PathBuf>,
    svg: &Option<std::path::PathBuf>,
) -> Result<(), CommandError> {
    if let Some(path) = report {
        crate::output::check_writable(path, "--report")?;
    }
    if let Some(path) = svg {
        crate::output::check_writable(path, "--svg")?;
    }
    Ok(())
}
