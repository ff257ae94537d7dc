//! Random rectilinear worlds at a robot's scale (`cogmap worlds generate`),
//! for benchmarking the learning loop beyond the hand-made worlds.
//!
//! Every length derives from the robot description: its diameter `d`
//! (twice `body_radius`) and its perception reach (the interpreted
//! sensors' range, capped by half the local grid's extent). A world is
//! 16–26 d wide and 11–18 d high and has one of three layouts — an open
//! room, a room divided by a thin wall with doorways, or a corridor with
//! rooms off it (doorways in thin walls) — plus obstacles that stand free,
//! stand against a wall, or fill a corner.
//!
//! The passage rule, which [`passage_violations`] checks exactly from the
//! rectangles: any two solids (obstacles and the four outer walls) either
//! touch (gap 0: one solid) or leave at least [`passage_width`] = 2 d
//! between them. The free space is one 4-connected region (no pocket the
//! robot cannot reach) and the start has a clearance of at least d.
//! The same robot and seed always give the same world: the random draws
//! come from a SplitMix64 stream of the seed, not from a library whose
//! sequence could change between versions.

use cogmap_config::{Pose, Rect, RobotModel, SensorKind};

use crate::World;

/// The narrowest passage a generated world may have for `model`: twice its diameter.
pub fn passage_width(model: &RobotModel) -> f64 {
    4.0 * model.body_radius
}

/// A small deterministic random stream (SplitMix64).
#[derive(Debug, Clone)]
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform integer in [lo, hi].
    fn int(&mut self, lo: u32, hi: u32) -> u32 {
        lo + (self.next_u64() % u64::from(hi - lo + 1)) as u32
    }
}

/// The lengths a world for one robot is built from.
#[derive(Debug, Clone, Copy)]
struct Scale {
    /// Robot diameter.
    d: f64,
    /// Passage width the rule demands (2 d).
    passage: f64,
    /// Passage width the generator aims for: the rule plus a rounding quantum,
    /// so rounding coordinates never takes a passage below the rule.
    gen_passage: f64,
    /// Coordinates are multiples of this (1 mm for a Khepera, 1 cm for a Nomad 200).
    quantum: f64,
    /// Thickness of thin walls.
    wall: f64,
    /// Smallest and largest obstacle side.
    side: (f64, f64),
}

impl Scale {
    fn of(model: &RobotModel) -> Scale {
        let d = 2.0 * model.body_radius;
        // Coordinates on a decimal grid about d/20 fine: readable files.
        let quantum = 10f64.powf((d / 20.0).log10().floor());
        let reach = perception_reach(model);
        let passage = passage_width(model);
        Scale {
            d,
            passage,
            gen_passage: passage + 2.0 * quantum,
            quantum,
            wall: round_to((0.4 * d).max(quantum), quantum),
            side: ((1.5 * d).max(reach), (3.0 * d).max(2.0 * reach)),
        }
    }

    fn round(&self, v: f64) -> f64 {
        round_to(v, self.quantum)
    }
}

fn round_to(v: f64, q: f64) -> f64 {
    // Rounded through an integer count of quanta, then divided, so that the
    // same count always gives the same (shortest-printing) float.
    let n = (v / q).round();
    if q < 1.0 {
        let per = (1.0 / q).round();
        n / per
    } else {
        n * q
    }
}

/// How far the robot perceives an obstacle's shape: the interpreted
/// sensors' range, capped by half the local grid (the interpretation sees
/// no further than its grid).
fn perception_reach(model: &RobotModel) -> f64 {
    let range = match model.interpretation_kind() {
        SensorKind::Sonar => model.sonar.range_max,
        _ => model.ir.range_max,
    };
    let grid = 0.5 * f64::from(model.local_grid.cells) * model.local_grid.cell_size;
    range.min(grid)
}

/// The four outer walls as solid rectangles just outside the bounds.
fn outer_walls(bounds: &Rect) -> [Rect; 4] {
    let m = bounds.width().max(bounds.height());
    [
        Rect::from([bounds.x0 - m, bounds.y0 - m, bounds.x0, bounds.y1 + m]),
        Rect::from([bounds.x1, bounds.y0 - m, bounds.x1 + m, bounds.y1 + m]),
        Rect::from([bounds.x0 - m, bounds.y0 - m, bounds.x1 + m, bounds.y0]),
        Rect::from([bounds.x0 - m, bounds.y1, bounds.x1 + m, bounds.y1 + m]),
    ]
}

/// Every pair of solids of `world` that is neither touching nor at least
/// `width` apart: `(i, j, gap)` with obstacle indices, the outer walls
/// numbered after the obstacles (left, right, bottom, top).
pub fn passage_violations(world: &World, width: f64) -> Vec<(usize, usize, f64)> {
    let mut solids: Vec<Rect> = world.obstacle_rects().collect();
    solids.extend(outer_walls(&world.bounds));
    let mut out = Vec::new();
    for i in 0..solids.len() {
        for j in i + 1..solids.len() {
            let gap = solids[i].gap_to(&solids[j]);
            if gap > 0.0 && gap < width {
                out.push((i, j, gap));
            }
        }
    }
    out
}

fn fits(solids: &[Rect], outer: &[Rect; 4], candidate: &Rect, width: f64) -> bool {
    solids.iter().chain(outer.iter()).all(|s| {
        let gap = s.gap_to(candidate);
        !s.overlaps(candidate) && (gap == 0.0 || gap >= width)
    })
}

/// Whether the free space of `bounds` minus `solids` is one 4-connected
/// region (on the grid of every rectangle edge: exact).
pub fn free_space_connected(bounds: &Rect, solids: &[Rect]) -> bool {
    let mut xs = vec![bounds.x0, bounds.x1];
    let mut ys = vec![bounds.y0, bounds.y1];
    for r in solids {
        xs.extend([
            r.x0.clamp(bounds.x0, bounds.x1),
            r.x1.clamp(bounds.x0, bounds.x1),
        ]);
        ys.extend([
            r.y0.clamp(bounds.y0, bounds.y1),
            r.y1.clamp(bounds.y0, bounds.y1),
        ]);
    }
    let sort = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.dedup();
    };
    sort(&mut xs);
    sort(&mut ys);
    let (nx, ny) = (xs.len() - 1, ys.len() - 1);
    let free: Vec<bool> = (0..nx * ny)
        .map(|k| {
            let (i, j) = (k % nx, k / nx);
            let (cx, cy) = (0.5 * (xs[i] + xs[i + 1]), 0.5 * (ys[j] + ys[j + 1]));
            !solids.iter().any(|r| r.contains(cx, cy))
        })
        .collect();
    let Some(first) = free.iter().position(|f| *f) else {
        return false;
    };
    let mut seen = vec![false; free.len()];
    let mut stack = vec![first];
    seen[first] = true;
    while let Some(k) = stack.pop() {
        let (i, j) = (k % nx, k / nx);
        let mut visit = |n: usize| {
            if free[n] && !seen[n] {
                seen[n] = true;
                stack.push(n);
            }
        };
        if i > 0 {
            visit(k - 1);
        }
        if i + 1 < nx {
            visit(k + 1);
        }
        if j > 0 {
            visit(k - nx);
        }
        if j + 1 < ny {
            visit(k + nx);
        }
    }
    free.iter().zip(&seen).all(|(f, s)| !f || *s)
}

/// A wall from `a` to `b` along one axis at `at` (its low side), with
/// doorways: the wall pieces between the doors. `along_x`: the wall runs
/// along x (a horizontal wall).
fn wall_with_doors(
    s: &Scale,
    along_x: bool,
    at: f64,
    (a, b): (f64, f64),
    doors: &[(f64, f64)],
) -> Vec<Rect> {
    let mut pieces = Vec::new();
    let mut from = a;
    for &(d0, d1) in doors {
        if d0 > from {
            pieces.push((from, d0));
        }
        from = d1;
    }
    if b > from {
        pieces.push((from, b));
    }
    pieces
        .into_iter()
        .map(|(p0, p1)| {
            if along_x {
                Rect::from([p0, at, p1, s.round(at + s.wall)])
            } else {
                Rect::from([at, p0, s.round(at + s.wall), p1])
            }
        })
        .collect()
}

/// A doorway inside `(a, b)` (kept `margin` from both ends), or none if it does not fit.
fn door_in(rng: &mut Rng, s: &Scale, (a, b): (f64, f64), margin: f64) -> Option<(f64, f64)> {
    let width = s.round(rng.range(s.gen_passage + s.quantum, 1.4 * s.gen_passage));
    let lo = a + margin;
    let hi = b - margin - width;
    (hi > lo).then(|| {
        let d0 = s.round(rng.range(lo, hi));
        (d0, s.round(d0 + width))
    })
}

/// The thin walls of a layout, and a region where the start may go.
fn layout(rng: &mut Rng, s: &Scale, bounds: &Rect) -> (Vec<Rect>, Rect, &'static str) {
    let (w, h) = (bounds.width(), bounds.height());
    match rng.int(0, 2) {
        // A room divided by one thin wall across its longer side, with one or two doorways.
        1 => {
            let along_x = h > w;
            let (span, across) = if along_x { (w, h) } else { (h, w) };
            let at = s.round(rng.range(0.35 * across, 0.65 * across - s.wall));
            let mut doors = Vec::new();
            let n = rng.int(1, 2);
            let part = span / f64::from(n);
            for k in 0..n {
                let range = (f64::from(k) * part, f64::from(k + 1) * part);
                if let Some(door) = door_in(rng, s, range, s.gen_passage) {
                    doors.push(door);
                }
            }
            if doors.is_empty() {
                return (Vec::new(), *bounds, "open room");
            }
            let walls = wall_with_doors(s, along_x, at, (0.0, span), &doors);
            let start = if along_x {
                Rect::from([0.0, 0.0, w, at])
            } else {
                Rect::from([0.0, 0.0, at, h])
            };
            (walls, start, "divided room")
        }
        // A corridor along x with rooms off it: above it, or on both sides.
        2 => {
            let cw = s.round(rng.range(1.25 * s.gen_passage, 1.8 * s.gen_passage));
            let both = rng.unit() < 0.5 && h >= 2.0 * (4.0 * s.d + s.wall) + cw;
            let c0 = if both {
                s.round(rng.range(0.4 * h - 0.5 * cw, 0.6 * h - 0.5 * cw))
            } else {
                0.0
            };
            let c1 = s.round(c0 + cw);
            let mut walls = Vec::new();
            // The rooms: dividers every 5–9 d along x.
            let mut xs = vec![0.0];
            loop {
                let last = *xs.last().unwrap_or(&0.0);
                let next = s.round(last + rng.range(5.0 * s.d, 9.0 * s.d));
                if next + 5.0 * s.d > w {
                    break;
                }
                xs.push(next);
            }
            xs.push(w);
            let mut side = |lo_wall: f64, room_y: (f64, f64), walls: &mut Vec<Rect>| {
                let mut doors = Vec::new();
                for k in 0..xs.len() - 1 {
                    let x0 = if k == 0 { 0.0 } else { xs[k] + s.wall };
                    let room = (x0, xs[k + 1]);
                    if let Some(door) = door_in(rng, s, room, 0.5 * s.d) {
                        doors.push(door);
                    }
                }
                walls.extend(wall_with_doors(s, true, lo_wall, (0.0, w), &doors));
                for &x in &xs[1..xs.len() - 1] {
                    walls.push(Rect::from([x, room_y.0, s.round(x + s.wall), room_y.1]));
                }
            };
            // Upper side: the corridor wall at c1, rooms from c1 + wall to the top.
            let top_wall = c1;
            side(top_wall, (s.round(top_wall + s.wall), h), &mut walls);
            if both {
                // Lower side: the corridor wall just below c0, rooms from the bottom.
                let low_wall = s.round(c0 - s.wall);
                side(low_wall, (0.0, low_wall), &mut walls);
            }
            (walls, Rect::from([0.0, c0, w, c1]), "corridor with rooms")
        }
        _ => (Vec::new(), *bounds, "open room"),
    }
}

/// Generates the world for `model` and `seed`.
pub fn generate(model: &RobotModel, seed: u64) -> World {
    let s = Scale::of(model);
    // Distinct robots draw distinct worlds from the same seed.
    let salt = model.name.bytes().fold(0xCBF2_9CE4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01B3)
    });
    let mut rng = Rng(seed ^ salt);
    for attempt in 0u32.. {
        if let Some(world) = try_generate(&mut rng, &s, model, seed, attempt) {
            return world;
        }
    }
    unreachable!("the attempt loop returns a world")
}

fn try_generate(
    rng: &mut Rng,
    s: &Scale,
    model: &RobotModel,
    seed: u64,
    attempt: u32,
) -> Option<World> {
    let w = s.round(rng.range(16.0, 26.0) * s.d);
    let h = s.round(rng.range(11.0, 18.0) * s.d);
    let bounds = Rect::from([0.0, 0.0, w, h]);
    let outer = outer_walls(&bounds);
    // After a few failed attempts, the open layout: it always succeeds.
    let (mut solids, start_region, kind) = if attempt < 8 {
        layout(rng, s, &bounds)
    } else {
        (Vec::new(), bounds, "open room")
    };
    if solids
        .iter()
        .any(|r| !fits_structure(&solids, r, &outer, s))
        || !free_space_connected(&bounds, &solids)
    {
        return None;
    }
    // The start: a free point of the start region with clearance ≥ d.
    let radius = model.body_radius;
    let mut start = None;
    for _ in 0..200 {
        let x = s.round(rng.range(start_region.x0 + s.d, start_region.x1 - s.d));
        let y = s.round(rng.range(start_region.y0 + s.d, start_region.y1 - s.d));
        let probe = World::from_rects("probe", bounds, Pose::new(x, y, 0.0), solids.clone());
        if probe.clearance_at(x, y) >= 2.0 * radius {
            start = Some(Pose::new(x, y, 0.0));
            break;
        }
    }
    let start = start?;
    // Obstacles of every kind; each kept only if the passage rule holds,
    // it leaves the start's clearance and the free space stays connected.
    let target = match kind {
        "open room" => rng.int(5, 8),
        _ => rng.int(3, 6),
    };
    let mut placed = 0;
    for _ in 0..400 {
        if placed >= target {
            break;
        }
        let (a, b) = (
            s.round(rng.range(s.side.0, s.side.1)),
            s.round(rng.range(s.side.0, s.side.1)),
        );
        let (ow, oh) = if rng.unit() < 0.25 {
            // A thin partition-like obstacle.
            (s.wall.max(s.round(0.5 * s.d)), a.max(b))
        } else {
            (a, b)
        };
        let (ow, oh) = if rng.unit() < 0.5 { (ow, oh) } else { (oh, ow) };
        if ow >= w - s.gen_passage || oh >= h - s.gen_passage {
            continue;
        }
        let kind = rng.unit();
        let x0 = s.round(rng.range(0.0, w - ow));
        let y0 = s.round(rng.range(0.0, h - oh));
        let (x0, y0) = if kind < 0.4 {
            // Free-standing.
            (x0, y0)
        } else if kind < 0.75 {
            // Against one wall.
            match rng.int(0, 3) {
                0 => (0.0, y0),
                1 => (s.round(w - ow), y0),
                2 => (x0, 0.0),
                _ => (x0, s.round(h - oh)),
            }
        } else {
            // In a corner.
            let cx = if rng.unit() < 0.5 {
                0.0
            } else {
                s.round(w - ow)
            };
            let cy = if rng.unit() < 0.5 {
                0.0
            } else {
                s.round(h - oh)
            };
            (cx, cy)
        };
        let r = Rect::from([x0, y0, s.round(x0 + ow), s.round(y0 + oh)]);
        if !bounds.contains_rect(&r)
            || !fits(&solids, &outer, &r, s.gen_passage)
            || r.distance_to(start.x, start.y) < 2.0 * radius
        {
            continue;
        }
        solids.push(r);
        if free_space_connected(&bounds, &solids) {
            placed += 1;
        } else {
            solids.pop();
        }
    }
    let name = format!("generated-{}-{seed}", model.name);
    let world = World::from_rects(&name, bounds, start, solids);
    // The rule the tests check, on the final coordinates.
    (world.validate().is_ok() && passage_violations(&world, s.passage).is_empty()).then_some(world)
}

/// A structural wall piece's fit: it may touch other pieces and the outer
/// walls; anything else is at least a passage away.
fn fits_structure(solids: &[Rect], r: &Rect, outer: &[Rect; 4], s: &Scale) -> bool {
    solids
        .iter()
        .filter(|o| *o != r)
        .chain(outer.iter())
        .all(|o| {
            let gap = o.gap_to(r);
            !o.overlaps(r) && (gap == 0.0 || gap >= s.passage)
        })
}

/// The world as a world file (docs/architecture.md §5), with a header saying how it was made.
pub fn to_toml(world: &World, model: &RobotModel, seed: u64) -> String {
    format!(
        "# Generated by `cogmap worlds generate --robot {} --seed {seed}`: a random\n\
         # rectilinear world at the robot's scale. Every two solids touch or leave\n\
         # at least {} m (twice the robot's diameter) between them.\n{}",
        model.name,
        passage_width(model),
        world.to_toml()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot(name: &str) -> RobotModel {
        let text = cogmap_config::builtin::robot_preset(name).expect("preset");
        RobotModel::from_toml_str(text, name).expect("valid preset")
    }

    #[test]
    fn generated_worlds_load_and_hold_their_passages() {
        for name in ["khepera", "nomad200"] {
            let model = robot(name);
            let width = passage_width(&model);
            for seed in 1..=40 {
                let world = generate(&model, seed);
                let text = to_toml(&world, &model, seed);
                let loaded = World::from_toml_str(&text, "generated").expect("loads");
                assert_eq!(loaded, world, "{name} {seed}: the file round-trips exactly");
                assert!(
                    passage_violations(&loaded, width).is_empty(),
                    "{name} {seed}: {:?}",
                    passage_violations(&loaded, width)
                );
                let solids: Vec<Rect> = loaded.obstacle_rects().collect();
                assert!(
                    free_space_connected(&loaded.bounds, &solids),
                    "{name} {seed}"
                );
                assert!(
                    loaded.clearance_at(loaded.start.x, loaded.start.y) >= 2.0 * model.body_radius,
                    "{name} {seed}: start clearance"
                );
                assert!(
                    loaded.obstacles.len() >= 3,
                    "{name} {seed}: {}",
                    loaded.obstacles.len()
                );
                // At the robot's scale: 16–26 diameters wide.
                let d = 2.0 * model.body_radius;
                let wd = loaded.bounds.width() / d;
                assert!((15.9..=26.1).contains(&wd), "{name} {seed}: {wd} d wide");
            }
        }
    }

    #[test]
    fn a_seed_gives_the_same_world_and_seeds_differ() {
        let model = robot("khepera");
        assert_eq!(generate(&model, 7), generate(&model, 7));
        assert_ne!(generate(&model, 7), generate(&model, 8));
        assert_ne!(
            generate(&model, 7).bounds,
            generate(&robot("nomad200"), 7).bounds
        );
    }

    #[test]
    fn the_layouts_and_obstacle_kinds_all_occur() {
        let model = robot("khepera");
        let (mut against_wall, mut corner, mut free, mut thin) = (0, 0, 0, 0);
        for seed in 1..=30 {
            let w = generate(&model, seed);
            let b = w.bounds;
            for r in w.obstacle_rects() {
                let touches = [r.x0 == b.x0, r.x1 == b.x1, r.y0 == b.y0, r.y1 == b.y1];
                let n = touches.iter().filter(|t| **t).count();
                let spans = r.width() >= 0.5 * b.width() || r.height() >= 0.5 * b.height();
                match n {
                    0 => free += 1,
                    1 => against_wall += 1,
                    _ => corner += 1,
                }
                if spans || r.width().min(r.height()) < 0.6 * 2.0 * model.body_radius {
                    thin += 1;
                }
            }
        }
        assert!(
            free > 10 && against_wall > 10 && corner > 5 && thin > 10,
            "free {free}, against a wall {against_wall}, corner {corner}, thin {thin}"
        );
    }

    #[test]
    fn the_passage_check_finds_a_narrow_gap() {
        let w = World::from_rects(
            "t",
            Rect::from([0.0, 0.0, 1.0, 1.0]),
            Pose::new(0.1, 0.1, 0.0),
            [
                Rect::from([0.3, 0.3, 0.5, 0.5]),
                Rect::from([0.55, 0.3, 0.7, 0.5]),
                Rect::from([0.9, 0.0, 1.0, 0.2]),
            ],
        );
        let v = passage_violations(&w, 0.11);
        assert_eq!(v.len(), 1, "{v:?}");
        assert_eq!((v[0].0, v[0].1), (0, 1));
        assert!((v[0].2 - 0.05).abs() < 1e-12);
        // A narrow pocket against the wall: cut off by a touching chain.
        assert!(!free_space_connected(
            &w.bounds,
            &[
                Rect::from([0.0, 0.2, 0.3, 0.25]),
                Rect::from([0.3, 0.0, 0.35, 0.25])
            ]
        ));
        assert!(free_space_connected(
            &w.bounds,
            &[Rect::from([0.0, 0.2, 0.3, 0.25])]
        ));
    }
}
