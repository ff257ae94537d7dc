//! `cogmap export STATE_OR_MAP --format ros|geojson [--resolution M] --out
//! NAME`: hands a learned map to other tools (docs/architecture.md §5).
//!
//! - `ros`: `NAME.pgm` + `NAME.yaml` in the ROS `map_server` format
//!   (`nav2_map_server` loads them): a binary PGM (P5) whose top row is the
//!   map's largest y, occupied = 0 (black), free = 254, unknown = 205 (the
//!   conventional grey), and a YAML with `image`, `resolution`, `origin`
//!   (the lower-left pixel's pose `[x, y, yaw]`), `negate: 0`,
//!   `occupied_thresh: 0.65`, `free_thresh: 0.196`. Each pixel takes the
//!   label of the partition holding its centre ([`Partitioning::partition_at`]:
//!   on a shared edge the free one); pixels beyond the map's universe (the
//!   last column and row when the universe is not a whole number of pixels)
//!   are unknown.
//! - `geojson`: `NAME.geojson`, a FeatureCollection in the map's own frame
//!   (metres, odometry frame; not WGS84): one Polygon per partition
//!   (properties `kind = "partition"`, `id`, `label`, `visits`), one Point
//!   per graph node at its partition's centre (`kind = "node"`, `id`) and
//!   one LineString per graph arc from centre to centre through the middle
//!   of the shared boundary (`kind = "edge"`, `from`, `to`, `width_m`).
//!
//! The input is a state directory (its `map.json`) or a `map.json` (or a
//! bare map state) file. The default resolution is a quarter of the
//! robot's local-grid cell (2.5 mm for the Khepera's 1 cm cells, 3.25 cm
//! for the Nomad 200's 13 cm); the robot is
//! `--robot`, else the one `map.json` names.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use cogmap_actors::map::{Label, Partitioning, TopologicalGraph};
use cogmap_config::schema::MapSection;
use cogmap_config::{Rect, RobotModel};

use crate::error::CommandError;
use crate::persist::{read_map_file, MAP_FILE};

/// PGM value of an occupied pixel (black).
pub const OCCUPIED: u8 = 0;
/// PGM value of a free pixel (the conventional near-white).
pub const FREE: u8 = 254;
/// PGM value of an unknown pixel (the conventional grey).
pub const UNKNOWN: u8 = 205;
/// The most pixels an image may have (a typo in `--resolution` must not
/// fill the disk): 100 million, 10,000 × 10,000.
pub const MAX_PIXELS: u64 = 100_000_000;

/// The output formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// ROS `map_server`: NAME.pgm + NAME.yaml.
    Ros,
    /// GeoJSON: NAME.geojson with the partitions and the topological graph.
    Geojson,
}

/// Arguments of `cogmap export`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// A state directory (its map.json is read) or a map.json file.
    #[arg(value_name = "STATE_OR_MAP")]
    pub input: PathBuf,
    /// The output format.
    #[arg(long, value_enum)]
    pub format: Format,
    /// Metres per pixel (ros only); default: a quarter of the robot's local-grid cell.
    #[arg(long, value_name = "M")]
    pub resolution: Option<f64>,
    /// The output name: NAME.pgm + NAME.yaml, or NAME.geojson.
    #[arg(long, value_name = "NAME")]
    pub out: PathBuf,
    /// The robot (default resolution, graph passages); default: the one map.json names.
    #[arg(long, value_name = "NAME|FILE")]
    pub robot: Option<String>,
}

/// A map rasterised for `map_server`.
#[derive(Debug, Clone, PartialEq)]
pub struct Raster {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Metres per pixel.
    pub resolution: f64,
    /// The lower-left corner of the lower-left pixel, metres.
    pub origin: (f64, f64),
    /// Row-major, the first row is the top (largest y).
    pub pixels: Vec<u8>,
}

impl Raster {
    /// Rasterises `map` over its universe at `resolution` metres per pixel.
    pub fn of(map: &Partitioning, resolution: f64) -> Result<Raster, String> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(format!(
                "--resolution {resolution}: must be a positive number of metres"
            ));
        }
        let Some(universe) = map.universe() else {
            return Err("the map is empty (no partition yet): nothing to export".into());
        };
        let (w, h) = (universe.x1 - universe.x0, universe.y1 - universe.y0);
        // A hair of tolerance so that 1.0 m at 0.1 m is 10 pixels, not 11.
        let cols = ((w / resolution) - 1e-9).ceil().max(1.0);
        let rows = ((h / resolution) - 1e-9).ceil().max(1.0);
        if cols * rows > MAX_PIXELS as f64 {
            return Err(format!(
                "--resolution {resolution}: {cols} × {rows} pixels for a {w:.3} × {h:.3} m map \
                 is more than {MAX_PIXELS}; choose a coarser resolution"
            ));
        }
        let (width, height) = (cols as usize, rows as usize);
        let mut pixels = Vec::with_capacity(width * height);
        for row in 0..height {
            let y = universe.y0 + ((height - row) as f64 - 0.5) * resolution;
            for col in 0..width {
                let x = universe.x0 + (col as f64 + 0.5) * resolution;
                pixels.push(pixel_value(map, &universe, x, y));
            }
        }
        Ok(Raster {
            width,
            height,
            resolution,
            origin: (universe.x0, universe.y0),
            pixels,
        })
    }

    /// The binary PGM (P5, maxval 255).
    pub fn pgm(&self) -> Vec<u8> {
        let mut bytes = format!("P5\n{} {}\n255\n", self.width, self.height).into_bytes();
        bytes.extend_from_slice(&self.pixels);
        bytes
    }

    /// The `map_server` YAML naming `image` (a path relative to the YAML).
    pub fn yaml(&self, image: &str) -> String {
        // A YAML double-quoted string is a JSON string.
        let image = serde_json::Value::from(image).to_string();
        format!(
            "image: {image}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\n\
             occupied_thresh: 0.65\nfree_thresh: 0.196\n",
            self.resolution, self.origin.0, self.origin.1
        )
    }
}

/// The value of the pixel centred at (x, y).
fn pixel_value(map: &Partitioning, universe: &Rect, x: f64, y: f64) -> u8 {
    if x > universe.x1 || y > universe.y1 {
        return UNKNOWN;
    }
    match map.partition_at(x, y).map(|p| p.label) {
        Some(Label::Free) => FREE,
        Some(Label::Occupied) => OCCUPIED,
        None => UNKNOWN,
    }
}

/// The GeoJSON FeatureCollection of the partitions and the graph.
pub fn geojson(map: &Partitioning, graph: &TopologicalGraph) -> serde_json::Value {
    use serde_json::json;
    let centre = |r: &Rect| [(r.x0 + r.x1) / 2.0, (r.y0 + r.y1) / 2.0];
    let mut features = Vec::new();
    for p in map.partitions() {
        let r = &p.rect;
        // Counter-clockwise exterior ring, closed (RFC 7946 §3.1.6).
        let ring = [
            [r.x0, r.y0],
            [r.x1, r.y0],
            [r.x1, r.y1],
            [r.x0, r.y1],
            [r.x0, r.y0],
        ];
        features.push(json!({
            "type": "Feature",
            "id": p.id.0,
            "geometry": { "type": "Polygon", "coordinates": [ring] },
            "properties": {
                "kind": "partition",
                "id": p.id.0,
                "label": match p.label { Label::Free => "free", Label::Occupied => "occupied" },
                "visits": p.visits,
            },
        }));
    }
    let nodes = graph.nodes();
    for id in nodes {
        if let Some(p) = map.get(*id) {
            features.push(json!({
                "type": "Feature",
                "geometry": { "type": "Point", "coordinates": centre(&p.rect) },
                "properties": { "kind": "node", "id": id.0 },
            }));
        }
    }
    for arc in graph.arcs() {
        let (Some(a), Some(b)) = (
            nodes.get(arc.a).and_then(|id| map.get(*id)),
            nodes.get(arc.b).and_then(|id| map.get(*id)),
        ) else {
            continue;
        };
        let mid = arc.boundary.midpoint();
        features.push(json!({
            "type": "Feature",
            "geometry": {
                "type": "LineString",
                "coordinates": [centre(&a.rect), [mid.0, mid.1], centre(&b.rect)],
            },
            "properties": {
                "kind": "edge",
                "from": a.id.0,
                "to": b.id.0,
                "width_m": arc.boundary.length(),
            },
        }));
    }
    json!({ "type": "FeatureCollection", "features": features })
}

/// The map file an input names: `DIR/map.json` for a directory, else the file itself.
pub fn map_path(input: &Path) -> PathBuf {
    if input.is_dir() {
        input.join(MAP_FILE)
    } else {
        input.to_path_buf()
    }
}

/// `NAME` with `extension` appended (`lab` → `lab.pgm`; `maps/lab.v2` → `maps/lab.v2.pgm`).
fn with_extension(name: &Path, extension: &str) -> PathBuf {
    let mut s = name.as_os_str().to_owned();
    s.push(".");
    s.push(extension);
    PathBuf::from(s)
}

/// Runs `cogmap export`.
pub fn execute(args: &ExportArgs) -> Result<(), CommandError> {
    let path = map_path(&args.input);
    if args.input.is_dir() && !path.is_file() {
        return Err(CommandError::Input(format!(
            "{}: a state directory without a {MAP_FILE} (no map learned there yet)",
            args.input.display()
        )));
    }
    let (state, identity) = read_map_file(&path).map_err(|e| CommandError::Input(e.to_string()))?;
    let (map, _lines) = state
        .restore()
        .map_err(|e| CommandError::Input(format!("{}: {e}", path.display())))?;
    let robot_name = match (&args.robot, &identity) {
        (Some(r), _) => r.clone(),
        (None, Some(id)) => id.robot.clone(),
        (None, None) => "khepera".into(),
    };
    let robot = RobotModel::resolve(&robot_name).map_err(|e| match args.robot {
        Some(_) => CommandError::from(crate::commands::from_flag(e, "--robot")),
        None => CommandError::Input(format!(
            "{}: the map's robot {robot_name:?} is not a preset; name it with --robot FILE ({e})",
            path.display()
        )),
    })?;
    match args.format {
        Format::Ros => {
            if args.robot.is_none() && identity.is_none() && args.resolution.is_none() {
                tracing::info!("the map names no robot: default resolution for a khepera");
            }
            let resolution = args.resolution.unwrap_or(robot.local_grid.cell_size / 4.0);
            let raster = Raster::of(&map, resolution)
                .map_err(|e| CommandError::Input(format!("{}: {e}", path.display())))?;
            let pgm = with_extension(&args.out, "pgm");
            let yaml = with_extension(&args.out, "yaml");
            crate::output::check_writable(&pgm, "--out")?;
            crate::output::check_writable(&yaml, "--out")?;
            let image = pgm
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default();
            crate::output::write_file(&pgm, raster.pgm())?;
            crate::output::write_file(&yaml, raster.yaml(&image))?;
            let mut text = String::new();
            let _ = writeln!(
                text,
                "{} + {}: {} × {} pixels at {} m, origin ({:.3}, {:.3}), {} partitions",
                pgm.display(),
                yaml.display(),
                raster.width,
                raster.height,
                raster.resolution,
                raster.origin.0,
                raster.origin.1,
                map.len()
            );
            crate::output::stdout(&text)
        }
        Format::Geojson => {
            if args.resolution.is_some() {
                return Err(CommandError::Input(
                    "--resolution applies to --format ros only".into(),
                ));
            }
            let out = if args.out.extension().is_some_and(|e| e == "geojson") {
                args.out.clone()
            } else {
                with_extension(&args.out, "geojson")
            };
            crate::output::check_writable(&out, "--out")?;
            let graph = TopologicalGraph::build(
                &map,
                2.0 * robot.body_radius + MapSection::default().door_margin,
            );
            let value = geojson(&map, &graph);
            let text = serde_json::to_string_pretty(&value)
                .map_err(|e| CommandError::Runtime(format!("encoding GeoJSON: {e}")))?;
            crate::output::write_file(&out, text)?;
            crate::output::stdout(&format!(
                "{}: {} partitions, {} graph nodes, {} graph edges\n",
                out.display(),
                map.len(),
                graph.nodes().len(),
                graph.arcs().len()
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cogmap_actors::map::NegativeExperiences;
    use cogmap_actors::map::{Partition, PartitionId, PartitionParams};

    /// A 1 × 0.5 m room: free left half, occupied right half.
    fn two_halves() -> Partitioning {
        let part = |id, rect: [f64; 4], label| Partition {
            id: PartitionId(id),
            rect: rect.into(),
            label,
            visits: 0.0,
        };
        Partitioning::from_parts(
            PartitionParams::from_config(&MapSection::default()),
            Some([0.0, 0.0, 1.0, 0.5].into()),
            true,
            None,
            vec![
                part(0, [0.0, 0.0, 0.5, 0.5], Label::Free),
                part(1, [0.5, 0.0, 1.0, 0.5], Label::Occupied),
            ],
            2,
            NegativeExperiences::new(),
        )
        .expect("a valid tiling")
    }

    #[test]
    fn the_top_row_is_the_largest_y_and_labels_follow_the_partitions() {
        let r = Raster::of(&two_halves(), 0.1).expect("rasterised");
        assert_eq!((r.width, r.height), (10, 5));
        assert_eq!(r.origin, (0.0, 0.0));
        for row in 0..5 {
            assert_eq!(&r.pixels[row * 10..row * 10 + 5], &[FREE; 5]);
            assert_eq!(&r.pixels[row * 10 + 5..row * 10 + 10], &[OCCUPIED; 5]);
        }
        assert!(r.pgm().starts_with(b"P5\n10 5\n255\n"));
        let yaml = r.yaml("lab.pgm");
        assert!(yaml.contains("image: \"lab.pgm\"\n"), "{yaml}");
        assert!(yaml.contains("origin: [0, 0, 0.0]\n"), "{yaml}");
    }

    #[test]
    fn a_partial_pixel_beyond_the_universe_is_unknown() {
        let r = Raster::of(&two_halves(), 0.3).expect("rasterised");
        assert_eq!((r.width, r.height), (4, 2));
        // Top row's centres are at y = 0.45 (inside), last column at x = 1.05 (outside).
        assert_eq!(r.pixels[3], UNKNOWN);
        assert_eq!(r.pixels[0], FREE);
        assert_eq!(r.pixels[2], OCCUPIED);
    }

    #[test]
    fn bad_resolutions_and_empty_maps_are_refused() {
        assert!(Raster::of(&two_halves(), 0.0).is_err());
        assert!(Raster::of(&two_halves(), f64::NAN).is_err());
        assert!(Raster::of(&two_halves(), 1e-7)
            .unwrap_err()
            .contains("coarser"));
        let empty = Partitioning::new(PartitionParams::from_config(&MapSection::default()));
        assert!(Raster::of(&empty, 0.1).unwrap_err().contains("empty"));
    }

    #[test]
    fn geojson_has_closed_rings_nodes_and_edges() {
        let map = two_halves();
        let graph = TopologicalGraph::build(&map, 0.06);
        let v = geojson(&map, &graph);
        let features = v["features"].as_array().expect("features");
        assert_eq!(features.len(), 3, "two partitions, one node, no edge");
        let ring = &features[0]["geometry"]["coordinates"][0];
        assert_eq!(ring[0], ring[4]);
        assert_eq!(features[0]["properties"]["label"], "free");
        assert_eq!(features[2]["properties"]["kind"], "node");
    }
}
