//! The simulator's geometric world: the bounds walls and the axis-aligned
//! obstacles of a [`World`], indexed for fast queries.
//!
//! Every sensor model and the collision handling of the kinematics ask the
//! scene: ray casts (analytic slab test against each rectangle), circle
//! penetration and contact points (the round body), and the corners that
//! retro-reflect sonar pings. A uniform grid of buckets over the bounds holds
//! the obstacles and the corners; a ray walks it cell by cell (Amanatides–Woo
//! DDA) and stops as soon as the nearest hit found lies inside the cells
//! already walked, so a cast costs what the ray passes near, not what the
//! world holds. A 1,000-obstacle world stays fast.
//!
//! The scene is ground truth: only the simulator and evaluation use it.

use cogmap_config::Rect;

use crate::World;

/// Where a ray first meets a solid surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Distance from the ray's origin, metres (0 when the origin is inside a solid).
    pub distance: f64,
    /// The hit point in the world frame.
    pub point: (f64, f64),
    /// Unit normal of the surface hit, pointing out of the solid (towards the
    /// ray's origin side); sensor models derive the incidence angle from it.
    pub normal: (f64, f64),
}

impl RayHit {
    /// The angle between the reversed ray and the surface normal, radians in
    /// `[0, π/2]`: 0 at normal incidence, π/2 at grazing incidence.
    pub fn incidence(&self, ray_angle: f64) -> f64 {
        let (s, c) = ray_angle.sin_cos();
        self.incidence_cos((c, s)).acos()
    }

    /// The cosine of [`RayHit::incidence`] for a ray along the unit vector
    /// `direction`: what the sensor models need, without the angle (an
    /// `acos` per ray was 4 % of a Nomad's run).
    pub fn incidence_cos(&self, direction: (f64, f64)) -> f64 {
        (direction.0 * self.normal.0 + direction.1 * self.normal.1)
            .abs()
            .min(1.0)
    }
}

/// A vertex of the solid region's outline: where sonar pings retro-reflect.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corner {
    /// Position in the world frame, metres.
    pub x: f64,
    /// Position in the world frame, metres.
    pub y: f64,
    /// Convex (an obstacle's outer vertex, one solid quadrant around it) or
    /// concave (a room corner, three solid quadrants). Both retro-reflect.
    pub convex: bool,
}

/// Largest number of grid cells along one axis: bounds the index's memory.
const MAX_CELLS_PER_AXIS: usize = 512;

/// A uniform grid of square cells over the bounds, cell `(cx, cy)` at index
/// `cy * nx + cx`; [`Buckets`] say what each cell holds.
#[derive(Debug, Clone)]
struct Grid {
    /// The bounds' lower-left corner: cell (0, 0) starts there.
    x0: f64,
    y0: f64,
    /// Side of a cell, metres: about one obstacle per cell.
    cell: f64,
    /// Cells along x and y (together they cover the bounds).
    nx: usize,
    ny: usize,
}

/// Item indices per grid cell in compressed-row form: cell `c` holds
/// `items[starts[c]..starts[c + 1]]`. One `Vec` for all cells keeps a walk
/// along a ray cache-friendly.
#[derive(Debug, Clone, Default)]
struct Buckets {
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl Buckets {
    fn build(cells: usize, mut pairs: Vec<(usize, u32)>) -> Buckets {
        pairs.sort_unstable();
        let mut starts = vec![0u32; cells + 1];
        for &(c, _) in &pairs {
            starts[c + 1] += 1;
        }
        for c in 0..cells {
            starts[c + 1] += starts[c];
        }
        Buckets {
            starts,
            items: pairs.into_iter().map(|(_, i)| i).collect(),
        }
    }

    fn cell(&self, c: usize) -> &[u32] {
        &self.items[self.starts[c] as usize..self.starts[c + 1] as usize]
    }
}

impl Grid {
    fn new(bounds: &Rect, obstacle_count: usize) -> Grid {
        let (w, h) = (bounds.width().max(1e-9), bounds.height().max(1e-9));
        // About one obstacle per cell.
        let cell = ((w * h) / obstacle_count.max(1) as f64).sqrt();
        let cell = cell
            .max(w / MAX_CELLS_PER_AXIS as f64)
            .max(h / MAX_CELLS_PER_AXIS as f64);
        let nx = ((w / cell).ceil() as usize).clamp(1, MAX_CELLS_PER_AXIS);
        let ny = ((h / cell).ceil() as usize).clamp(1, MAX_CELLS_PER_AXIS);
        Grid {
            x0: bounds.x0,
            y0: bounds.y0,
            cell,
            nx,
            ny,
        }
    }

    fn cells(&self) -> usize {
        self.nx * self.ny
    }

    fn ix(&self, x: f64) -> usize {
        let i = ((x - self.x0) / self.cell).floor();
        if i.is_nan() || i < 0.0 {
            0
        } else {
            (i as usize).min(self.nx - 1)
        }
    }

    fn iy(&self, y: f64) -> usize {
        let i = ((y - self.y0) / self.cell).floor();
        if i.is_nan() || i < 0.0 {
            0
        } else {
            (i as usize).min(self.ny - 1)
        }
    }

    /// The inclusive cell index ranges covering a box.
    fn range(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> (usize, usize, usize, usize) {
        (self.ix(x0), self.iy(y0), self.ix(x1), self.iy(y1))
    }
}

/// The indexed world.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Outside is solid: the enclosing walls, handled analytically.
    bounds: Rect,
    /// The obstacles that reach into the bounds.
    obstacles: Vec<Rect>,
    /// Vertices of the solid outline, for sonar retro-reflection.
    corners: Vec<Corner>,
    grid: Grid,
    /// Which obstacles overlap each cell (an obstacle is in every cell it covers).
    obstacle_buckets: Buckets,
    /// Which corners lie in each cell (each corner in exactly one).
    corner_buckets: Buckets,
}

/// Offset used to probe the four quadrants around a candidate corner.
const QUADRANT_PROBE: f64 = 1e-7;

/// The slab test: where a ray from `(ox, oy)` along the unit direction
/// `(dx, dy)` meets a closed rectangle, with the normal of the face it
/// enters by; distance 0 when the origin is inside.
fn slab(r: &Rect, ox: f64, oy: f64, dx: f64, dy: f64) -> Option<(f64, (f64, f64))> {
    let (tx0, tx1) = if dx == 0.0 {
        if ox < r.x0 || ox > r.x1 {
            return None;
        }
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        let a = (r.x0 - ox) / dx;
        let b = (r.x1 - ox) / dx;
        (a.min(b), a.max(b))
    };
    let (ty0, ty1) = if dy == 0.0 {
        if oy < r.y0 || oy > r.y1 {
            return None;
        }
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        let a = (r.y0 - oy) / dy;
        let b = (r.y1 - oy) / dy;
        (a.min(b), a.max(b))
    };
    let t_enter = tx0.max(ty0);
    let t_leave = tx1.min(ty1);
    if t_leave < t_enter || t_leave < 0.0 {
        return None;
    }
    if t_enter < 0.0 {
        // The origin is inside (or on) the rectangle.
        return Some((0.0, (-dx, -dy)));
    }
    let normal = if tx0 > ty0 {
        (-dx.signum(), 0.0)
    } else {
        (0.0, -dy.signum())
    };
    Some((t_enter, normal))
}

impl Scene {
    /// Indexes a world: its bounds (outside is solid) and its obstacles.
    /// Obstacles wholly outside the bounds are dropped (they are inside the walls).
    pub fn new(world: &World) -> Scene {
        let bounds = world.bounds;
        let obstacles: Vec<Rect> = world
            .obstacle_rects()
            .filter(|r| {
                r.x1 >= bounds.x0 && r.x0 <= bounds.x1 && r.y1 >= bounds.y0 && r.y0 <= bounds.y1
            })
            .collect();
        let grid = Grid::new(&bounds, obstacles.len());
        let mut pairs = Vec::new();
        for (i, r) in obstacles.iter().enumerate() {
            let (ax, ay, bx, by) = grid.range(r.x0, r.y0, r.x1, r.y1);
            for cy in ay..=by {
                for cx in ax..=bx {
                    pairs.push((cy * grid.nx + cx, i as u32));
                }
            }
        }
        let obstacle_buckets = Buckets::build(grid.cells(), pairs);
        let mut scene = Scene {
            bounds,
            obstacles,
            corners: Vec::new(),
            grid,
            obstacle_buckets,
            corner_buckets: Buckets::default(),
        };
        scene.corners = scene.find_corners();
        let pairs = scene
            .corners
            .iter()
            .enumerate()
            .map(|(i, c)| {
                (
                    scene.grid.iy(c.y) * scene.grid.nx + scene.grid.ix(c.x),
                    i as u32,
                )
            })
            .collect();
        scene.corner_buckets = Buckets::build(scene.grid.cells(), pairs);
        scene
    }

    /// The world's bounds.
    pub fn bounds(&self) -> Rect {
        self.bounds
    }

    /// The obstacles inside (or touching) the bounds.
    pub fn obstacles(&self) -> &[Rect] {
        &self.obstacles
    }

    /// Every corner of the solid region's outline inside the closed bounds.
    pub fn corners(&self) -> &[Corner] {
        &self.corners
    }

    /// Whether a point is solid: outside the bounds or inside (or on) an obstacle.
    pub fn is_solid(&self, x: f64, y: f64) -> bool {
        if !self.bounds.contains(x, y) {
            return true;
        }
        let c = self.grid.iy(y) * self.grid.nx + self.grid.ix(x);
        self.obstacle_buckets
            .cell(c)
            .iter()
            .any(|&i| self.obstacles[i as usize].contains(x, y))
    }

    /// Candidate vertices: every rectangle vertex and every crossing of two
    /// outlines; the quadrant test keeps those where the outline turns.
    fn find_corners(&self) -> Vec<Corner> {
        let b = self.bounds;
        let mut candidates: Vec<(f64, f64)> =
            vec![(b.x0, b.y0), (b.x1, b.y0), (b.x0, b.y1), (b.x1, b.y1)];
        let mut outlines: Vec<Rect> = self.obstacles.clone();
        outlines.push(b);
        for r in &self.obstacles {
            candidates.extend([(r.x0, r.y0), (r.x1, r.y0), (r.x0, r.y1), (r.x1, r.y1)]);
        }
        let on_vertical_edge =
            |r: &Rect, x: f64, y: f64| (x == r.x0 || x == r.x1) && y >= r.y0 && y <= r.y1;
        let on_horizontal_edge =
            |r: &Rect, x: f64, y: f64| (y == r.y0 || y == r.y1) && x >= r.x0 && x <= r.x1;
        for (i, p) in outlines.iter().enumerate() {
            for q in &outlines[i + 1..] {
                if p.x1 < q.x0 || q.x1 < p.x0 || p.y1 < q.y0 || q.y1 < p.y0 {
                    continue;
                }
                for (v, h) in [(p, q), (q, p)] {
                    for x in [v.x0, v.x1] {
                        for y in [h.y0, h.y1] {
                            if on_vertical_edge(v, x, y) && on_horizontal_edge(h, x, y) {
                                candidates.push((x, y));
                            }
                        }
                    }
                }
            }
        }
        candidates.retain(|&(x, y)| b.contains(x, y));
        candidates.sort_by(|a, c| a.0.total_cmp(&c.0).then(a.1.total_cmp(&c.1)));
        candidates.dedup();
        let e = QUADRANT_PROBE * (1.0 + b.width().abs().max(b.height().abs()));
        candidates
            .into_iter()
            .filter_map(|(x, y)| {
                let q = [
                    self.is_solid(x + e, y + e),
                    self.is_solid(x - e, y + e),
                    self.is_solid(x - e, y - e),
                    self.is_solid(x + e, y - e),
                ];
                let solid = q.iter().filter(|s| **s).count();
                match solid {
                    1 => Some(Corner { x, y, convex: true }),
                    3 => Some(Corner {
                        x,
                        y,
                        convex: false,
                    }),
                    // Two solid quadrants facing each other diagonally: two
                    // convex corners meeting at a point.
                    2 if q[0] == q[2] => Some(Corner { x, y, convex: true }),
                    _ => None,
                }
            })
            .collect()
    }

    /// Where a ray leaving the origin inside the bounds meets the bounds walls.
    fn bounds_exit(&self, ox: f64, oy: f64, dx: f64, dy: f64) -> (f64, (f64, f64)) {
        let b = &self.bounds;
        let tx = if dx > 0.0 {
            (b.x1 - ox) / dx
        } else if dx < 0.0 {
            (b.x0 - ox) / dx
        } else {
            f64::INFINITY
        };
        let ty = if dy > 0.0 {
            (b.y1 - oy) / dy
        } else if dy < 0.0 {
            (b.y0 - oy) / dy
        } else {
            f64::INFINITY
        };
        if tx < ty {
            (tx.max(0.0), (-dx.signum(), 0.0))
        } else {
            (ty.max(0.0), (0.0, -dy.signum()))
        }
    }

    fn make_hit(ox: f64, oy: f64, dx: f64, dy: f64, t: f64, normal: (f64, f64)) -> RayHit {
        RayHit {
            distance: t,
            point: (ox + t * dx, oy + t * dy),
            normal,
        }
    }

    /// The first solid surface a ray meets within `max_range`, if any.
    ///
    /// `origin` in the world frame, `angle` in radians from +x. An origin
    /// outside the bounds or inside an obstacle hits at distance 0; a
    /// non-finite angle or a NaN range hits nothing.
    pub fn cast(&self, origin: (f64, f64), angle: f64, max_range: f64) -> Option<RayHit> {
        if !angle.is_finite() {
            return None;
        }
        let (dy, dx) = angle.sin_cos();
        self.cast_along(origin, (dx, dy), max_range)
    }

    /// [`Scene::cast`] for a ray along the unit vector `direction`: a
    /// sensor whose rays are fixed on the body turns them with the pose
    /// instead of taking a sine and cosine per ray (those were 18 % of a
    /// Nomad's run). A non-finite direction or a NaN range hits nothing.
    pub fn cast_along(
        &self,
        origin: (f64, f64),
        direction: (f64, f64),
        max_range: f64,
    ) -> Option<RayHit> {
        let (dx, dy) = direction;
        if !dx.is_finite() || !dy.is_finite() || max_range.is_nan() {
            return None;
        }
        let (ox, oy) = origin;
        if !self.bounds.contains(ox, oy) {
            return Some(Self::make_hit(ox, oy, dx, dy, 0.0, (-dx, -dy)));
        }
        let (t_wall, n_wall) = self.bounds_exit(ox, oy, dx, dy);
        let limit = t_wall.min(max_range);
        let g = &self.grid;
        let (mut cx, mut cy) = (g.ix(ox), g.iy(oy));
        // DDA set-up: parametric distance to the next vertical/horizontal grid line.
        let (step_x, mut t_next_x, t_delta_x) = if dx > 0.0 {
            let next = g.x0 + (cx + 1) as f64 * g.cell;
            (1isize, (next - ox) / dx, g.cell / dx)
        } else if dx < 0.0 {
            let next = g.x0 + cx as f64 * g.cell;
            (-1isize, (next - ox) / dx, -g.cell / dx)
        } else {
            (0, f64::INFINITY, f64::INFINITY)
        };
        let (step_y, mut t_next_y, t_delta_y) = if dy > 0.0 {
            let next = g.y0 + (cy + 1) as f64 * g.cell;
            (1isize, (next - oy) / dy, g.cell / dy)
        } else if dy < 0.0 {
            let next = g.y0 + cy as f64 * g.cell;
            (-1isize, (next - oy) / dy, -g.cell / dy)
        } else {
            (0, f64::INFINITY, f64::INFINITY)
        };
        let mut best: Option<(f64, (f64, f64))> = None;
        loop {
            for &i in self.obstacle_buckets.cell(cy * g.nx + cx) {
                if let Some((t, n)) = slab(&self.obstacles[i as usize], ox, oy, dx, dy) {
                    if best.is_none_or(|(bt, _)| t < bt) {
                        best = Some((t, n));
                    }
                }
            }
            let t_cell_exit = t_next_x.min(t_next_y);
            if best.is_some_and(|(bt, _)| bt <= t_cell_exit) || t_cell_exit > limit {
                break;
            }
            if t_next_x < t_next_y {
                let n = cx as isize + step_x;
                if n < 0 || n >= g.nx as isize {
                    break;
                }
                cx = n as usize;
                t_next_x += t_delta_x;
            } else {
                let n = cy as isize + step_y;
                if n < 0 || n >= g.ny as isize {
                    break;
                }
                cy = n as usize;
                t_next_y += t_delta_y;
            }
        }
        let (t, n) = match best {
            Some((t, n)) if t <= t_wall => (t, n),
            _ => (t_wall, n_wall),
        };
        (t <= max_range).then(|| Self::make_hit(ox, oy, dx, dy, t, n))
    }

    /// The same as [`Scene::cast`] by testing every obstacle: the reference
    /// the index is checked against (tests, benchmarks).
    pub fn cast_brute_force(
        &self,
        origin: (f64, f64),
        angle: f64,
        max_range: f64,
    ) -> Option<RayHit> {
        let (ox, oy) = origin;
        let (dy, dx) = angle.sin_cos();
        if !self.bounds.contains(ox, oy) {
            return Some(Self::make_hit(ox, oy, dx, dy, 0.0, (-dx, -dy)));
        }
        let (mut t, mut n) = self.bounds_exit(ox, oy, dx, dy);
        for r in &self.obstacles {
            if let Some((rt, rn)) = slab(r, ox, oy, dx, dy) {
                if rt < t {
                    (t, n) = (rt, rn);
                }
            }
        }
        (t <= max_range).then(|| Self::make_hit(ox, oy, dx, dy, t, n))
    }

    /// Calls `f` with each obstacle whose bucket overlaps the box (an
    /// obstacle may come more than once).
    fn for_obstacles_near(&self, x0: f64, y0: f64, x1: f64, y1: f64, mut f: impl FnMut(&Rect)) {
        let (ax, ay, bx, by) = self.grid.range(x0, y0, x1, y1);
        for cy in ay..=by {
            for cx in ax..=bx {
                for &i in self.obstacle_buckets.cell(cy * self.grid.nx + cx) {
                    f(&self.obstacles[i as usize]);
                }
            }
        }
    }

    /// How deep a disc of radius `r` at `(x, y)` reaches into the solid,
    /// metres; 0 when it is free (touching counts as free).
    pub fn circle_penetration(&self, x: f64, y: f64, r: f64) -> f64 {
        let b = &self.bounds;
        let mut depth = (b.x0 - (x - r))
            .max((x + r) - b.x1)
            .max(b.y0 - (y - r))
            .max((y + r) - b.y1)
            .max(0.0);
        self.for_obstacles_near(x - r, y - r, x + r, y + r, |o| {
            let d = if o.contains(x, y) {
                // The centre is inside: the whole radius plus the way out.
                r + (x - o.x0).min(o.x1 - x).min(y - o.y0).min(o.y1 - y)
            } else {
                r - o.distance_to(x, y)
            };
            depth = depth.max(d);
        });
        depth
    }

    /// Whether a disc of radius `r` at `(x, y)` overlaps the solid (touching does not).
    pub fn circle_collides(&self, x: f64, y: f64, r: f64) -> bool {
        self.circle_penetration(x, y, r) > 0.0
    }

    /// The points of the solid nearest to `(x, y)` on each wall and obstacle
    /// closer than `reach`: where a round body of radius ≈ `reach` touches.
    pub fn contact_points(&self, x: f64, y: f64, reach: f64) -> Vec<(f64, f64)> {
        let b = &self.bounds;
        let mut points = Vec::new();
        let cx = x.clamp(b.x0, b.x1);
        let cy = y.clamp(b.y0, b.y1);
        if x - b.x0 < reach {
            points.push((b.x0, cy));
        }
        if b.x1 - x < reach {
            points.push((b.x1, cy));
        }
        if y - b.y0 < reach {
            points.push((cx, b.y0));
        }
        if b.y1 - y < reach {
            points.push((cx, b.y1));
        }
        self.for_obstacles_near(x - reach, y - reach, x + reach, y + reach, |o| {
            if o.distance_to(x, y) < reach {
                let p = (x.clamp(o.x0, o.x1), y.clamp(o.y0, o.y1));
                if !points.contains(&p) {
                    points.push(p);
                }
            }
        });
        points
    }

    /// The corners within `radius` of `(x, y)`, nearest first (line of
    /// sight not checked).
    pub fn corners_within(&self, x: f64, y: f64, radius: f64) -> Vec<Corner> {
        let mut found: Vec<(f64, Corner)> = Vec::new();
        let (ax, ay, bx, by) = self
            .grid
            .range(x - radius, y - radius, x + radius, y + radius);
        for cy in ay..=by {
            for cx in ax..=bx {
                for &i in self.corner_buckets.cell(cy * self.grid.nx + cx) {
                    let c = self.corners[i as usize];
                    let d = (c.x - x).hypot(c.y - y);
                    if d <= radius {
                        found.push((d, c));
                    }
                }
            }
        }
        found.sort_by(|p, q| p.0.total_cmp(&q.0));
        found.into_iter().map(|(_, c)| c).collect()
    }

    /// The distance to the nearest corner that lies inside the cone
    /// `heading ± half_angle` from `origin`, within `max_distance`, and in
    /// line of sight (no solid in between): the retro-reflected sonar echo.
    pub fn nearest_visible_corner(
        &self,
        origin: (f64, f64),
        heading: f64,
        half_angle: f64,
        max_distance: f64,
    ) -> Option<f64> {
        let (ox, oy) = origin;
        if max_distance.is_nan() || max_distance <= 0.0 {
            return None;
        }
        // The bounding box of the circular sector.
        let a0 = heading - half_angle;
        let a1 = heading + half_angle;
        let (mut x0, mut y0, mut x1, mut y1) = (ox, oy, ox, oy);
        let mut extend = |a: f64| {
            let (s, c) = a.sin_cos();
            let (px, py) = (ox + max_distance * c, oy + max_distance * s);
            x0 = x0.min(px);
            x1 = x1.max(px);
            y0 = y0.min(py);
            y1 = y1.max(py);
        };
        extend(a0);
        extend(a1);
        let quarter = std::f64::consts::FRAC_PI_2;
        let mut k = (a0 / quarter).ceil();
        while k * quarter < a1 {
            extend(k * quarter);
            k += 1.0;
        }
        let (axis_y, axis_x) = heading.sin_cos();
        let cos_half = half_angle.min(std::f64::consts::PI).cos();
        let mut candidates: Vec<(f64, f64, f64)> = Vec::new();
        let (ax, ay, bx, by) = self.grid.range(x0, y0, x1, y1);
        for cy in ay..=by {
            for cx in ax..=bx {
                for &i in self.corner_buckets.cell(cy * self.grid.nx + cx) {
                    let c = self.corners[i as usize];
                    let (vx, vy) = (c.x - ox, c.y - oy);
                    let along = vx * axis_x + vy * axis_y;
                    if along <= 0.0 && cos_half >= 0.0 {
                        continue;
                    }
                    let d = vx.hypot(vy);
                    if d > max_distance || d == 0.0 || along < d * cos_half {
                        continue;
                    }
                    candidates.push((d, c.x, c.y));
                }
            }
        }
        candidates.sort_by(|p, q| p.0.total_cmp(&q.0));
        candidates.into_iter().find_map(|(d, cx, cy)| {
            let towards = ((cx - ox) / d, (cy - oy) / d);
            let tolerance = 1e-9 * (1.0 + d);
            match self.cast_along(origin, towards, d + tolerance) {
                Some(hit) if hit.distance < d - tolerance * 1e3 => None,
                _ => Some(d),
            }
        })
    }
}
