//! `cogmap render SNAPSHOT --svg FILE`: draws a persisted map (a
//! `map.json` as the daemon writes it, or a bare map state) with its
//! topological graph; `--world` adds the true world for comparison.

use std::path::PathBuf;

use crate::evaluation::picture::{render_svg, Picture};
use cogmap_actors::map::TopologicalGraph;
use cogmap_config::schema::MapSection;
use cogmap_config::RobotModel;
use cogmap_sim::World;

use crate::error::CommandError;

/// Arguments of `cogmap render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// A persisted map state (JSON).
    pub snapshot: PathBuf,
    /// Write the SVG picture here.
    #[arg(long, value_name = "FILE")]
    pub svg: PathBuf,
    /// Draw this world's true obstacles too (a built-in name or a world file).
    #[arg(long, value_name = "NAME|FILE")]
    pub world: Option<String>,
    /// The robot whose diameter decides which passages are graph arcs.
    #[arg(long, value_name = "NAME|FILE", default_value = "khepera")]
    pub robot: String,
}

/// Runs `cogmap render`.
pub fn execute(args: &RenderArgs) -> Result<(), CommandError> {
    let origin = args.snapshot.display().to_string();
    crate::output::check_writable(&args.svg, "--svg")?;
    // `map.json` as the daemon writes it (the map with its robot and
    // frame) or a bare map state.
    let (state, _identity) = crate::persist::read_map_file(&args.snapshot)
        .map_err(|e| CommandError::Input(e.to_string()))?;
    let (map, _lines) = state
        .restore()
        .map_err(|e| CommandError::Input(format!("{origin}: {e}")))?;
    let world = args.world.as_deref().map(World::resolve).transpose()?;
    let robot = RobotModel::resolve(&args.robot)?;
    let graph = TopologicalGraph::build(
        &map,
        2.0 * robot.body_radius + MapSection::default().door_margin,
    );
    let title = format!(
        "{origin}: P = {}, {} free",
        map.len(),
        map.free_partitions().count()
    );
    let svg = render_svg(
        &map,
        &Picture {
            world: world.as_ref(),
            graph: Some(&graph),
            title: Some(&title),
            ..Picture::default()
        },
    );
    crate::output::write_file(&args.svg, svg.as_bytes())?;
    crate::output::stdout(&format!(
        "{}: {} partitions drawn\n",
        args.svg.display(),
        map.len()
    ))?;
    Ok(())
}
