//! SVG pictures in the style of the paper's figures: occupied partitions
//! grey, thin partition lines, the true obstacles (when a world is given:
//! ground truth, for evaluation only) in black, the topological graph's
//! nodes and arcs, and optionally a trajectory and a planned path.

use cogmap_actors::map::{Label, Partitioning, Point, TopologicalGraph};
use cogmap_config::Rect;
use cogmap_sim::World;
use svg::node::element::{Circle, Group, Polyline, Rectangle, Text};
use svg::Document;

/// What to draw besides the partitions.
#[derive(Debug, Clone, Copy, Default)]
pub struct Picture<'a> {
    /// The true world: its bounds and obstacles are drawn in black.
    pub world: Option<&'a World>,
    /// The graph: nodes at partition centres, arcs through boundary midpoints.
    pub graph: Option<&'a TopologicalGraph>,
    /// Where the robot went.
    pub trajectory: &'a [Point],
    /// A planned path (waypoints).
    pub path: &'a [Point],
    /// A title line.
    pub title: Option<&'a str>,
}

/// Renders the map as an SVG document (text).
pub fn render_svg(map: &Partitioning, extra: &Picture<'_>) -> String {
    let mut view = map.universe().unwrap_or(Rect::from([0.0, 0.0, 1.0, 1.0]));
    if let Some(w) = extra.world {
        view = view.union_bounds(&w.bounds);
    }
    let span = view.width().max(view.height()).max(1e-9);
    let scale = 800.0 / span;
    let margin = 20.0;
    let (w, h) = (
        view.width() * scale + 2.0 * margin,
        view.height() * scale + 2.0 * margin + 20.0,
    );
    let sx = |x: f64| margin + (x - view.x0) * scale;
    let sy = |y: f64| margin + 20.0 + (view.y1 - y) * scale;
    let thin = (span * scale / 800.0).max(0.5);

    let mut parts = Group::new().set("id", "partitions");
    for p in map.partitions() {
        let fill = match p.label {
            Label::Free => "white",
            Label::Occupied => "#b0b0b0",
        };
        parts = parts.add(
            Rectangle::new()
                .set("x", sx(p.rect.x0))
                .set("y", sy(p.rect.y1))
                .set("width", p.rect.width() * scale)
                .set("height", p.rect.height() * scale)
                .set("fill", fill)
                .set("stroke", "#404040")
                .set("stroke-width", 0.5 * thin)
                .set("data-id", p.id.to_string()),
        );
    }
    let mut doc = Document::new()
        .set("viewBox", (0.0, 0.0, w, h))
        .set("width", w)
        .set("height", h)
        .add(
            Rectangle::new()
                .set("width", w)
                .set("height", h)
                .set("fill", "white"),
        )
        .add(parts);
    if let Some(world) = extra.world {
        let mut truth = Group::new().set("id", "world");
        for r in world.obstacle_rects() {
            truth = truth.add(
                Rectangle::new()
                    .set("x", sx(r.x0))
                    .set("y", sy(r.y1))
                    .set("width", r.width() * scale)
                    .set("height", r.height() * scale)
                    .set("fill", "black")
                    .set("fill-opacity", 0.85),
            );
        }
        let b = world.bounds;
        truth = truth.add(
            Rectangle::new()
                .set("x", sx(b.x0))
                .set("y", sy(b.y1))
                .set("width", b.width() * scale)
                .set("height", b.height() * scale)
                .set("fill", "none")
                .set("stroke", "black")
                .set("stroke-width", 2.0 * thin),
        );
        doc = doc.add(truth);
    }
    if let Some(graph) = extra.graph {
        let mut g = Group::new().set("id", "graph");
        let centre = |k: usize| map.get(graph.nodes()[k]).map(|p| p.rect.center());
        for arc in graph.arcs() {
            let (Some(a), Some(b)) = (centre(arc.a), centre(arc.b)) else {
                continue;
            };
            let m = arc.boundary.midpoint();
            g = g.add(
                Polyline::new()
                    .set(
                        "points",
                        format!(
                            "{},{} {},{} {},{}",
                            sx(a.0),
                            sy(a.1),
                            sx(m.0),
                            sy(m.1),
                            sx(b.0),
                            sy(b.1)
                        ),
                    )
                    .set("fill", "none")
                    .set("stroke", "#1f5fbf")
                    .set("stroke-width", thin),
            );
        }
        for k in 0..graph.nodes().len() {
            if let Some(c) = centre(k) {
                g = g.add(
                    Circle::new()
                        .set("cx", sx(c.0))
                        .set("cy", sy(c.1))
                        .set("r", 3.0 * thin)
                        .set("fill", "#1f5fbf"),
                );
            }
        }
        doc = doc.add(g);
    }
    let polyline = |pts: &[Point], colour: &str, width: f64| {
        Polyline::new()
            .set(
                "points",
                pts.iter()
                    .map(|p| format!("{},{}", sx(p.0), sy(p.1)))
                    .collect::<Vec<_>>()
                    .join(" "),
            )
            .set("fill", "none")
            .set("stroke", colour.to_string())
            .set("stroke-width", width)
    };
    if extra.trajectory.len() > 1 {
        doc = doc.add(polyline(extra.trajectory, "#c03030", thin));
    }
    if extra.path.len() > 1 {
        doc = doc.add(polyline(extra.path, "#20a040", 2.0 * thin).set("stroke-dasharray", "6 3"));
        if let Some(e) = extra.path.last() {
            doc = doc.add(
                Circle::new()
                    .set("cx", sx(e.0))
                    .set("cy", sy(e.1))
                    .set("r", 4.0 * thin)
                    .set("fill", "#20a040"),
            );
        }
    }
    if let Some(t) = extra.title {
        doc = doc.add(
            Text::new(t)
                .set("x", margin)
                .set("y", 16.0)
                .set("font-family", "sans-serif")
                .set("font-size", 14),
        );
    }
    doc.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_every_partition_and_the_graph() {
        let p = super::super::tests::room();
        let g = TopologicalGraph::build(&p, 0.1);
        let text = render_svg(
            &p,
            &Picture {
                graph: Some(&g),
                title: Some("t"),
                ..Picture::default()
            },
        );
        assert!(text.starts_with("<svg"));
        assert_eq!(text.matches("data-id=").count(), p.len());
        // The block and the walls' margin round the room.
        let occupied = p
            .partitions()
            .filter(|q| q.label == Label::Occupied)
            .count();
        assert!(occupied > 1);
        assert_eq!(text.matches("#b0b0b0").count(), occupied);
        assert_eq!(text.matches("<circle").count(), g.nodes().len());
    }
}
