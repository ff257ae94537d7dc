//! `cogmap render SNAPSHOT --svg FILE`: draws a persisted map (a
//! [`MapState`] JSON file, as the map-update actor writes it) with its
//! topological graph; `--world` adds the true world for comparison.

use std::path::PathBuf;

use cogmap_actors::map::picture::{render_svg, Picture};
use cogmap_actors::map::{MapState, TopologicalGraph};
use cogmap_config::schema::MapSection;
use cogmap_config::{RobotModel, World};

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
    let text = std::fs::read_to_string(&args.snapshot)
        .map_err(|e| CommandError::Input(format!("{origin}: {e}")))?;
    let state =
        MapState::from_json(&text, &origin).map_err(|e| CommandError::Input(e.to_string()))?;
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
    std::fs::write(&args.svg, svg)
        .map_err(|e| CommandError::Runtime(format!("{}: {e}", args.svg.display())))?;
    println!("{}: {} partitions drawn", args.svg.display(), map.len());
    Ok(())
}
