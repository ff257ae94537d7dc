//! SVG pictures of the local grid, for debugging and for the paper's figures:
//! the occupancy grid (Fig. 3b: the darker a cell, the higher P(occ)) and the
//! mean error per cell of a network on a test set (Fig. 11b: the darker, the
//! higher the error).
//!
//! Pictures are drawn in the robot frame with x (forward) to the right and y
//! (left) up; the robot is the circle in the middle, its heading the line.
//! They are returned as text; the caller writes the file.

use svg::node::element::{Circle, Line, Rectangle, Text};
use svg::Document;

/// Pixels per cell side.
const CELL_PX: f64 = 20.0;
/// Height of the caption band under the grid.
const CAPTION_PX: f64 = 28.0;

/// Grey level (0 = black … 255 = white) of a value in [0, max].
fn grey(value: f64, max: f64) -> u8 {
    let t = if max > 0.0 {
        (value / max).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (255.0 * (1.0 - t)).round() as u8
}

fn shaded_grid(
    n: usize,
    values: &[f64],
    max: f64,
    robot_radius_cells: f64,
    caption: &str,
) -> String {
    let side = n as f64 * CELL_PX;
    let mut doc = Document::new()
        .set("viewBox", (0.0, 0.0, side, side + CAPTION_PX))
        .set("width", side)
        .set("height", side + CAPTION_PX)
        .add(
            Rectangle::new()
                .set("width", side)
                .set("height", side + CAPTION_PX)
                .set("fill", "white"),
        );
    for j in 0..n {
        for i in 0..n {
            let v = values.get(j * n + i).copied().unwrap_or(0.0);
            let g = grey(v, max);
            doc = doc.add(
                Rectangle::new()
                    .set("x", i as f64 * CELL_PX)
                    .set("y", (n - 1 - j) as f64 * CELL_PX)
                    .set("width", CELL_PX)
                    .set("height", CELL_PX)
                    .set("fill", format!("rgb({g},{g},{g})"))
                    .set("stroke", "#bbbbbb")
                    .set("stroke-width", 0.5),
            );
        }
    }
    let centre = side / 2.0;
    let radius = robot_radius_cells * CELL_PX;
    doc = doc
        .add(
            Circle::new()
                .set("cx", centre)
                .set("cy", centre)
                .set("r", radius)
                .set("fill", "none")
                .set("stroke", "#d62728")
                .set("stroke-width", 2),
        )
        .add(
            Line::new()
                .set("x1", centre)
                .set("y1", centre)
                .set("x2", centre + radius)
                .set("y2", centre)
                .set("stroke", "#d62728")
                .set("stroke-width", 2),
        )
        .add(
            Text::new(caption)
                .set("x", 4)
                .set("y", side + CAPTION_PX * 0.7)
                .set("font-family", "sans-serif")
                .set("font-size", 12),
        );
    doc.to_string()
}

/// Fig. 3(b): the grid's P(occ) (index `j·n + i`), darker = more likely occupied.
pub fn occupancy_svg(n: usize, cell_size: f64, probabilities: &[f64], robot_radius: f64) -> String {
    shaded_grid(
        n,
        probabilities,
        1.0,
        robot_radius / cell_size,
        &format!("P(occ), {n}x{n} cells of {cell_size} m; black = 1"),
    )
}

/// Fig. 11(b): mean error per cell (index `j·n + i`), darker = higher error.
pub fn error_svg(n: usize, cell_size: f64, mean_errors: &[f64], robot_radius: f64) -> String {
    let max = mean_errors.iter().copied().fold(0.0, f64::max);
    shaded_grid(
        n,
        mean_errors,
        max,
        robot_radius / cell_size,
        &format!("mean |y - o| per cell; black = {max:.3}"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn darker_means_higher() {
        assert_eq!(grey(1.0, 1.0), 0);
        assert_eq!(grey(0.0, 1.0), 255);
        let text = occupancy_svg(2, 0.1, &[1.0, 0.0, 0.5, 0.0], 0.05);
        assert!(text.starts_with("<svg"));
        // Four cells, one black (cell 0), two white, one mid grey.
        assert_eq!(text.matches("rgb(0,0,0)").count(), 1);
        assert_eq!(text.matches("rgb(255,255,255)").count(), 2);
        assert_eq!(text.matches("rgb(128,128,128)").count(), 1);
        let errors = error_svg(2, 0.1, &[0.2, 0.1, 0.0, 0.0], 0.05);
        assert!(errors.contains("black = 0.200"));
        assert_eq!(errors.matches("rgb(0,0,0)").count(), 1);
    }
}
