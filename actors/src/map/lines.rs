//! Boundary lines (paper §III-B, docs/architecture.md §9): the χ² straight-line fit of
//! boundary points (Numerical Recipes' `fit`, round-off-stable form, with
//! the goodness of fit Q from the incomplete gamma function), the rule that
//! accepts a fit and snaps it to the nearest axis (the paper's orthogonal
//! world), the alignment of a new line with an existing one closer than d_ε,
//! and the corners and closed polygon of a modelled obstacle.
//!
//! Pure functions; the boundary-follow actor feeds them boundary cells of
//! the local grid and hands the polygon to [`super::Partitioning`].

use serde::{Deserialize, Serialize};

use super::geom::{Orientation, Point, RectilinearPolygon};
use super::MapError;

/// The result of a χ² fit of `y = a + b·x`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    /// Intercept.
    pub a: f64,
    /// Slope.
    pub b: f64,
    /// Standard deviation of `a`.
    pub sigma_a: f64,
    /// Standard deviation of `b`.
    pub sigma_b: f64,
    /// χ² of the fit.
    pub chi2: f64,
    /// Goodness of fit Q = gammq((N−2)/2, χ²/2): the probability that a χ²
    /// this large arises by chance (Q > 0.1 believable, Q < 0.001 reject).
    pub q: f64,
    /// Number of points.
    pub n: usize,
}

/// Fits `y = a + b·x` to points with standard deviations `sigmas` (NR `fit`
/// with `mwt = 1`), in the round-off-stable form t_i = (x_i − Sx/S)/σ_i.
///
/// Needs at least 3 points (Q has N − 2 degrees of freedom), positive finite
/// σ and not all x equal.
pub fn fit_line(points: &[Point], sigmas: &[f64]) -> Result<LineFit, MapError> {
    let n = points.len();
    if n < 3 {
        return Err(MapError::Fit(format!(
            "a line fit needs at least 3 points, got {n}"
        )));
    }
    if sigmas.len() != n {
        return Err(MapError::Fit(format!(
            "{n} points but {} sigmas",
            sigmas.len()
        )));
    }
    if sigmas.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(MapError::Fit("every sigma must be finite and > 0".into()));
    }
    if points.iter().any(|p| !p.0.is_finite() || !p.1.is_finite()) {
        return Err(MapError::Fit("every point must be finite".into()));
    }
    let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for (&(x, y), &sig) in points.iter().zip(sigmas) {
        let w = 1.0 / (sig * sig);
        s += w;
        sx += x * w;
        sy += y * w;
    }
    let sxoss = sx / s;
    let (mut st2, mut b) = (0.0, 0.0);
    for (&(x, y), &sig) in points.iter().zip(sigmas) {
        let t = (x - sxoss) / sig;
        st2 += t * t;
        b += t * y / sig;
    }
    if st2 <= 0.0 {
        return Err(MapError::Fit(
            "all points have the same x: fit x on y instead".into(),
        ));
    }
    b /= st2;
    let a = (sy - sx * b) / s;
    let sigma_a = ((1.0 + sx * sx / (s * st2)) / s).sqrt();
    let sigma_b = (1.0 / st2).sqrt();
    let chi2: f64 = points
        .iter()
        .zip(sigmas)
        .map(|(&(x, y), &sig)| ((y - a - b * x) / sig).powi(2))
        .sum();
    let q = gammq(0.5 * (n as f64 - 2.0), 0.5 * chi2)?;
    Ok(LineFit {
        a,
        b,
        sigma_a,
        sigma_b,
        chi2,
        q,
        n,
    })
}

/// ln Γ(x) for x > 0 (Lanczos, as NR `gammln`).
pub fn ln_gamma(x: f64) -> f64 {
    const COF: [f64; 6] = [
        76.180_091_729_471_46,
        -86.505_320_329_416_77,
        24.014_098_240_830_91,
        -1.231_739_572_450_155,
        0.120_865_097_386_617_9e-2,
        -0.539_523_938_495_3e-5,
    ];
    let mut y = x;
    let tmp = x + 5.5;
    let tmp = tmp - (x + 0.5) * tmp.ln();
    let mut ser = 1.000_000_000_190_015;
    for c in COF {
        y += 1.0;
        ser += c / y;
    }
    -tmp + (2.506_628_274_631_000_5 * ser / x).ln()
}

const GAMMA_ITMAX: usize = 1000;
const GAMMA_EPS: f64 = 3.0e-16;
const GAMMA_FPMIN: f64 = 1.0e-300;

/// The regularized upper incomplete gamma function Q(a, x) = 1 − P(a, x)
/// (NR `gammq`): the series for x < a + 1, the continued fraction beyond.
pub fn gammq(a: f64, x: f64) -> Result<f64, MapError> {
    if !(x >= 0.0 && a > 0.0 && x.is_finite()) {
        return Err(MapError::Fit(format!(
            "gammq needs a > 0 and finite x >= 0, got a={a}, x={x}"
        )));
    }
    if x < a + 1.0 {
        Ok(1.0 - gamma_series(a, x)?)
    } else {
        gamma_continued_fraction(a, x)
    }
}

/// P(a, x) by its series (NR `gser`).
fn gamma_series(a: f64, x: f64) -> Result<f64, MapError> {
    if x == 0.0 {
        return Ok(0.0);
    }
    let mut ap = a;
    let mut del = 1.0 / a;
    let mut sum = del;
    for _ in 0..GAMMA_ITMAX {
        ap += 1.0;
        del *= x / ap;
        sum += del;
        if del.abs() < sum.abs() * GAMMA_EPS {
            return Ok(sum * (-x + a * x.ln() - ln_gamma(a)).exp());
        }
    }
    Err(MapError::Fit(format!(
        "gamma series did not converge (a={a}, x={x})"
    )))
}

/// Q(a, x) by its continued fraction, modified Lentz (NR `gcf`).
fn gamma_continued_fraction(a: f64, x: f64) -> Result<f64, MapError> {
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / GAMMA_FPMIN;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..=GAMMA_ITMAX {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < GAMMA_FPMIN {
            d = GAMMA_FPMIN;
        }
        c = b + an / c;
        if c.abs() < GAMMA_FPMIN {
            c = GAMMA_FPMIN;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < GAMMA_EPS {
            return Ok((-x + a * x.ln() - ln_gamma(a)).exp() * h);
        }
    }
    Err(MapError::Fit(format!(
        "gamma continued fraction did not converge (a={a}, x={x})"
    )))
}

/// A fit of a boundary, oriented: near-horizontal boundaries are fitted as
/// y on x, near-vertical ones as x on y (so the slope stays small).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundaryFit {
    /// `Horizontal`: `fit` is y = a + b·x; `Vertical`: x = a + b·y.
    pub orientation: Orientation,
    /// The χ² fit in that orientation.
    pub fit: LineFit,
    /// Extent of the points along the line (x for horizontal, y for vertical): low end.
    pub from: f64,
    /// High end of the points along the line.
    pub to: f64,
    /// The mean of the points' coordinate along the line, where the snapped
    /// line takes its offset.
    pub centroid: f64,
}

/// Fits boundary points, all with the same σ, choosing the orientation by
/// the points' spread: wider in x than in y is a horizontal boundary.
pub fn fit_boundary(points: &[Point], sigma: f64) -> Result<BoundaryFit, MapError> {
    if points.is_empty() {
        return Err(MapError::Fit("no boundary points".into()));
    }
    let spread = |f: fn(&Point) -> f64| {
        let lo = points.iter().map(f).fold(f64::INFINITY, f64::min);
        let hi = points.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    };
    let (x0, x1) = spread(|p| p.0);
    let (y0, y1) = spread(|p| p.1);
    let sigmas = vec![sigma; points.len()];
    let (orientation, along) = if x1 - x0 >= y1 - y0 {
        (Orientation::Horizontal, points.to_vec())
    } else {
        (
            Orientation::Vertical,
            points.iter().map(|&(x, y)| (y, x)).collect::<Vec<_>>(),
        )
    };
    let fit = fit_line(&along, &sigmas)?;
    let (from, to) = match orientation {
        Orientation::Horizontal => (x0, x1),
        Orientation::Vertical => (y0, y1),
    };
    let centroid = along.iter().map(|p| p.0).sum::<f64>() / along.len() as f64;
    Ok(BoundaryFit {
        orientation,
        fit,
        from,
        to,
        centroid,
    })
}

/// A boundary line snapped to an axis: the map's model of one obstacle edge.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisLine {
    /// Horizontal (constant y) or vertical (constant x): the world is orthogonal.
    pub orientation: Orientation,
    /// The constant coordinate: y of a horizontal line, x of a vertical one.
    pub offset: f64,
    /// Where the evidence for it starts along the line.
    pub from: f64,
    /// Where the evidence for it ends along the line.
    pub to: f64,
}

impl AxisLine {
    /// Distance from `pt` to the segment the line's evidence spans.
    pub fn distance_to(&self, pt: Point) -> f64 {
        let (a, b) = match self.orientation {
            Orientation::Horizontal => ((self.from, self.offset), (self.to, self.offset)),
            Orientation::Vertical => ((self.offset, self.from), (self.offset, self.to)),
        };
        cogmap_config::geom::box_distance(pt, a, b)
    }
}

/// When a fit is good enough to become a line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineAcceptance {
    /// Fewer points are not evidence of a straight boundary.
    pub min_points: usize,
    /// Goodness of fit Q below this rejects the line.
    pub min_goodness: f64,
    /// |slope| against the axis above this rejects the line: the world is orthogonal.
    pub max_slope: f64,
}

impl LineAcceptance {
    /// The thresholds of a `[map]` config section.
    pub fn from_config(c: &cogmap_config::schema::MapSection) -> Self {
        LineAcceptance {
            min_points: c.min_line_points,
            min_goodness: c.min_goodness,
            max_slope: c.max_slope,
        }
    }

    /// Accepts a fit and snaps it onto its axis: the offset is the fitted
    /// line's value at the points' centroid (where it is best determined).
    pub fn accept(&self, f: &BoundaryFit) -> Result<AxisLine, MapError> {
        if f.fit.n < self.min_points {
            return Err(MapError::LineRejected(format!(
                "{} points, need {}",
                f.fit.n, self.min_points
            )));
        }
        if f.fit.q < self.min_goodness {
            return Err(MapError::LineRejected(format!(
                "goodness of fit Q = {:.3e} below {:.3e}",
                f.fit.q, self.min_goodness
            )));
        }
        if f.fit.b.abs() > self.max_slope {
            return Err(MapError::LineRejected(format!(
                "slope {:.3} steeper than {:.3}: not axis-parallel",
                f.fit.b, self.max_slope
            )));
        }
        Ok(AxisLine {
            orientation: f.orientation,
            offset: f.fit.a + f.fit.b * f.centroid,
            from: f.from,
            to: f.to,
        })
    }
}

/// Alignment (paper §III-B): if an existing line of the same orientation
/// lies closer than `d_epsilon` across, the new line is moved onto the
/// closest such line (ties: the earliest). Returns the line and the index
/// of the line it was aligned with.
pub fn align(line: AxisLine, existing: &[AxisLine], d_epsilon: f64) -> (AxisLine, Option<usize>) {
    let mut best: Option<(usize, f64)> = None;
    for (i, l) in existing.iter().enumerate() {
        if l.orientation != line.orientation {
            continue;
        }
        let d = (l.offset - line.offset).abs();
        if d < d_epsilon && best.is_none_or(|(_, bd)| d < bd) {
            best = Some((i, d));
        }
    }
    match best {
        Some((i, _)) => (
            AxisLine {
                offset: existing[i].offset,
                ..line
            },
            Some(i),
        ),
        None => (line, None),
    }
}

/// Drops the second copy of any run of four or more lines that the trace
/// holds twice in a row (the same orientations and offsets: alignment
/// snapped the second lap onto the first). A follower that passed a room's
/// doorway on its first lap round the room goes round it again and leaves
/// by the doorway on the second: its lines hold the room's walls twice, and
/// the outline built from them overlaps itself, which the path check then
/// refuses (`office`, a 1 m doorway for the Nomad 200: a building's
/// 2,800 s trace thrown away). With one copy the outline goes round the
/// room once and out of the doorway where the robot left by it. Returns
/// how many lines were dropped.
pub fn drop_repeated_laps(lines: &mut Vec<AxisLine>) -> usize {
    let same = |a: &AxisLine, b: &AxisLine| a.orientation == b.orientation && a.offset == b.offset;
    let before = lines.len();
    'again: loop {
        let n = lines.len();
        for k in 4..=n / 2 {
            for i in 0..=n - 2 * k {
                if (0..k).all(|j| same(&lines[i + j], &lines[i + k + j])) {
                    lines.drain(i + k..i + 2 * k);
                    continue 'again;
                }
            }
        }
        break;
    }
    before - lines.len()
}

/// The corner where two consecutive, perpendicular lines meet.
pub fn corner(a: &AxisLine, b: &AxisLine) -> Result<Point, MapError> {
    match (a.orientation, b.orientation) {
        (Orientation::Horizontal, Orientation::Vertical) => Ok((b.offset, a.offset)),
        (Orientation::Vertical, Orientation::Horizontal) => Ok((a.offset, b.offset)),
        _ => Err(MapError::BadPolygon(format!(
            "consecutive lines are parallel ({:?} at {} and {})",
            a.orientation, a.offset, b.offset
        ))),
    }
}

/// The closed polygon of an obstacle whose edges were modelled by `lines`
/// in tracing order: corner i is where line i meets line i+1 (cyclically).
///
/// A line whose two neighbours ended up at the same offset (alignment made
/// them collinear) is an edge of zero length: it and the second neighbour
/// are dropped, joining the two collinear edges into one.
///
/// A lap traced twice in a row (see [`drop_repeated_laps`]) counts once.
pub fn polygon_from_lines(lines: &[AxisLine]) -> Result<RectilinearPolygon, MapError> {
    let mut lines = lines.to_vec();
    drop_repeated_laps(&mut lines);
    while lines.len() >= 4 {
        let n = lines.len();
        let Some(i) = (0..n).find(|&i| {
            let (before, after) = (&lines[(i + n - 1) % n], &lines[(i + 1) % n]);
            before.orientation == after.orientation && before.offset == after.offset
        }) else {
            break;
        };
        // Remove the higher index first so the lower one stays valid.
        let (a, b) = (i, (i + 1) % n);
        lines.remove(a.max(b));
        lines.remove(a.min(b));
    }
    let lines = &lines[..];
    let n = lines.len();
    if n < 4 {
        return Err(MapError::BadPolygon(format!(
            "a closed outline needs at least 4 lines, got {n}"
        )));
    }
    let corners = (0..n)
        .map(|i| corner(&lines[i], &lines[(i + 1) % n]))
        .collect::<Result<Vec<_>, _>>()?;
    RectilinearPolygon::new(corners)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A corridor (y 4–6, x 0–10) with a room below it (x 3–7, y 0–3.8)
    /// whose doorway (x 4–5) the robot passed on its first lap round the
    /// room and left by on the second: the outline is the one traced once.
    #[test]
    fn a_room_lapped_twice_is_outlined_once() {
        let h = |y: f64| AxisLine {
            orientation: Orientation::Horizontal,
            offset: y,
            from: 0.0,
            to: 0.0,
        };
        let v = |x: f64| AxisLine {
            orientation: Orientation::Vertical,
            offset: x,
            from: 0.0,
            to: 0.0,
        };
        let room = [h(3.8), v(3.0), h(0.0), v(7.0)];
        let mut once = vec![h(6.0), v(0.0), h(4.0), v(4.0)];
        once.extend(room);
        once.extend([h(3.8), v(5.0), h(4.0), v(10.0)]);
        let mut twice = vec![h(6.0), v(0.0), h(4.0), v(4.0)];
        twice.extend(room);
        twice.extend(room);
        twice.extend([h(3.8), v(5.0), h(4.0), v(10.0)]);

        let mut dropped = twice.clone();
        assert_eq!(drop_repeated_laps(&mut dropped), 4);
        assert_eq!(dropped, once);
        let polygon = polygon_from_lines(&twice).unwrap();
        assert_eq!(polygon, polygon_from_lines(&once).unwrap());
        // The room and the corridor are inside, the doorway's jambs not.
        assert!(polygon.contains(5.0, 2.0) && polygon.contains(8.0, 5.0));
        assert!(!polygon.contains(3.5, 3.9) && !polygon.contains(6.0, 3.9));
        // Nothing repeated: nothing dropped (a room's top wall met twice
        // apart, either side of its doorway, is two edges).
        let mut kept = once.clone();
        assert_eq!(drop_repeated_laps(&mut kept), 0);
        assert_eq!(kept, once);
    }

    #[test]
    fn fit_matches_hand_computed_values() {
        // Points (0,1), (1,3), (2,4), σ = 1:
        // S = 3, Sx = 3, Sy = 8, Sxx = 5, Sxy = 11, Δ = 3·5 − 9 = 6,
        // a = (5·8 − 3·11)/6 = 7/6, b = (3·11 − 3·8)/6 = 3/2,
        // σ_a² = 5/6, σ_b² = 3/6, residuals −1/6, 1/3, −1/6 → χ² = 1/6,
        // Q = gammq(1/2, 1/12) = erfc(√(1/12)).
        let f = fit_line(&[(0.0, 1.0), (1.0, 3.0), (2.0, 4.0)], &[1.0; 3]).unwrap();
        assert!((f.a - 7.0 / 6.0).abs() < 1e-12);
        assert!((f.b - 1.5).abs() < 1e-12);
        assert!((f.sigma_a - (5.0f64 / 6.0).sqrt()).abs() < 1e-12);
        assert!((f.sigma_b - 0.5f64.sqrt()).abs() < 1e-12);
        assert!((f.chi2 - 1.0 / 6.0).abs() < 1e-12);
        // erfc(0.288675...) = 0.683091...
        assert!((f.q - 0.683_091_398_2).abs() < 1e-8, "q = {}", f.q);
    }

    #[test]
    fn weights_follow_sigmas() {
        // σ = 2 everywhere scales χ² by 1/4 and σ_a, σ_b by 2, leaves a, b.
        let pts = [(0.0, 1.0), (1.0, 3.0), (2.0, 4.0)];
        let f = fit_line(&pts, &[2.0; 3]).unwrap();
        assert!((f.a - 7.0 / 6.0).abs() < 1e-12);
        assert!((f.chi2 - 1.0 / 24.0).abs() < 1e-12);
        assert!((f.sigma_b - 2.0 * 0.5f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn gammq_known_values() {
        // Q(1, x) = e^{−x}; Q(0.5, x) = erfc(√x).
        assert!((gammq(1.0, 2.0).unwrap() - (-2.0f64).exp()).abs() < 1e-12);
        assert!((gammq(1.0, 0.3).unwrap() - (-0.3f64).exp()).abs() < 1e-12);
        assert!((gammq(0.5, 1.0).unwrap() - 0.157_299_207_050_285_1).abs() < 1e-10);
        // Q(3, 5) = e^{−5}(1 + 5 + 12.5)
        assert!((gammq(3.0, 5.0).unwrap() - (-5.0f64).exp() * 18.5).abs() < 1e-12);
        assert!(gammq(-1.0, 1.0).is_err());
        assert!((ln_gamma(5.0) - 24.0f64.ln()).abs() < 1e-10);
    }

    #[test]
    fn vertical_boundary_is_fitted_x_on_y() {
        let pts: Vec<Point> = (0..6)
            .map(|i| (0.5 + 0.001 * (i % 2) as f64, 0.1 * i as f64))
            .collect();
        let f = fit_boundary(&pts, 0.001).unwrap();
        assert_eq!(f.orientation, Orientation::Vertical);
        assert!(f.fit.b.abs() < 0.01);
        let line = LineAcceptance {
            min_points: 4,
            min_goodness: 0.001,
            max_slope: 0.1,
        }
        .accept(&f)
        .unwrap();
        assert!((line.offset - 0.5005).abs() < 1e-3);
        assert_eq!((line.from, line.to), (0.0, 0.5));
    }

    #[test]
    fn acceptance_rejects_scatter_slope_and_few_points() {
        let rule = LineAcceptance {
            min_points: 4,
            min_goodness: 0.001,
            max_slope: 0.1,
        };
        let steep: Vec<Point> = (0..5).map(|i| (i as f64, 0.5 * i as f64)).collect();
        assert!(rule.accept(&fit_boundary(&steep, 0.01).unwrap()).is_err());
        let zigzag: Vec<Point> = (0..8)
            .map(|i| (i as f64, if i % 2 == 0 { 0.0 } else { 1.0 }))
            .collect();
        let f = fit_boundary(&zigzag, 0.01).unwrap();
        assert!(f.fit.q < 1e-10);
        assert!(rule.accept(&f).is_err());
        let three: Vec<Point> = (0..3).map(|i| (i as f64, 0.0)).collect();
        assert!(rule.accept(&fit_boundary(&three, 0.01).unwrap()).is_err());
    }

    #[test]
    fn alignment_moves_onto_closest_same_orientation_line() {
        let existing = [
            AxisLine {
                orientation: Orientation::Horizontal,
                offset: 1.00,
                from: 0.0,
                to: 1.0,
            },
            AxisLine {
                orientation: Orientation::Vertical,
                offset: 1.01,
                from: 0.0,
                to: 1.0,
            },
            AxisLine {
                orientation: Orientation::Horizontal,
                offset: 1.03,
                from: 3.0,
                to: 4.0,
            },
        ];
        let new = AxisLine {
            orientation: Orientation::Horizontal,
            offset: 1.02,
            from: 1.5,
            to: 2.5,
        };
        let (aligned, with) = align(new, &existing, 0.05);
        assert_eq!(with, Some(2));
        assert_eq!(aligned.offset, 1.03);
        assert_eq!((aligned.from, aligned.to), (1.5, 2.5));
        let (kept, with) = align(new, &existing, 0.005);
        assert_eq!(with, None);
        assert_eq!(kept.offset, 1.02);
    }

    #[test]
    fn polygon_from_traced_lines() {
        let h = |y| AxisLine {
            orientation: Orientation::Horizontal,
            offset: y,
            from: 0.0,
            to: 0.0,
        };
        let v = |x| AxisLine {
            orientation: Orientation::Vertical,
            offset: x,
            from: 0.0,
            to: 0.0,
        };
        let p = polygon_from_lines(&[h(0.0), v(2.0), h(1.0), v(0.0)]).unwrap();
        assert_eq!(
            p.vertices(),
            &[(2.0, 0.0), (2.0, 1.0), (0.0, 1.0), (0.0, 0.0)]
        );
        assert!(polygon_from_lines(&[h(0.0), h(1.0), v(0.0), v(1.0)]).is_err());
        // A zero-length edge (its neighbours aligned to one offset) joins
        // the two collinear edges: the rectangle again.
        let notch = polygon_from_lines(&[h(0.0), v(2.0), h(1.0), v(1.5), h(1.0), v(0.0)])
            .expect("the degenerate notch is dropped");
        assert_eq!(notch.vertices().len(), 4, "{notch:?}");
        assert_eq!(notch.signed_area().abs(), 2.0);
    }
}
