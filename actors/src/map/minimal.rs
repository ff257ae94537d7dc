//! Minimum rectangle partitions (docs/architecture.md §9): a rectilinear region with r
//! reflex corners, h holes and a largest set of L pairwise non-crossing
//! chords (segments inside the region joining two reflex corners) needs
//! exactly r − L − h + 1 rectangles. L is a maximum independent set of the
//! bipartite horizontal/vertical chord-intersection graph: chords − maximum
//! matching (König).
//!
//! Used twice: to count the lower bound p_min of a world (free plus
//! occupied regions inside its bounds) and, for the `minimal` strategy, to
//! cut a labelled grid into that many rectangles (the chosen chords, then
//! one cut from every remaining reflex corner).

use super::grid::{CellGrid, Dir};

/// A chord between two reflex corners on one grid line: `line` is the row
/// index of a horizontal chord's y (or column of a vertical chord's x),
/// `from..to` the grid points it spans.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Chord {
    horizontal: bool,
    line: usize,
    from: usize,
    to: usize,
}

fn point_walls(grid: &CellGrid, i: usize, j: usize) -> [bool; 4] {
    // Right, Up, Left, Down.
    Dir::ALL.map(|d| grid.edge(i, j, d) != Some(false))
}

/// Every chord of the grid's faces, found from its left (or lower) end.
fn chords(grid: &CellGrid) -> Vec<Chord> {
    let mut out = Vec::new();
    for j in 1..grid.ny {
        for i in 1..grid.nx {
            if !grid.is_reflex(i, j) {
                continue;
            }
            for (d, back) in [(Dir::Right, Dir::Left), (Dir::Up, Dir::Down)] {
                // The chord continues the wall arriving from `back`.
                if grid.edge(i, j, back) != Some(true) || grid.edge(i, j, d) != Some(false) {
                    continue;
                }
                let (mut ci, mut cj) = (i, j);
                loop {
                    if grid.edge(ci, cj, d) != Some(false) {
                        break;
                    }
                    match d {
                        Dir::Right => ci += 1,
                        _ => cj += 1,
                    }
                    let w = point_walls(grid, ci, cj);
                    let touching = w.iter().filter(|&&x| x).count();
                    if touching == 0 {
                        continue;
                    }
                    // A reflex end: the wall ahead and one perpendicular wall.
                    let ahead = match d {
                        Dir::Right => w[0],
                        _ => w[1],
                    };
                    if grid.is_reflex(ci, cj) && ahead {
                        out.push(match d {
                            Dir::Right => Chord {
                                horizontal: true,
                                line: j,
                                from: i,
                                to: ci,
                            },
                            _ => Chord {
                                horizontal: false,
                                line: i,
                                from: j,
                                to: cj,
                            },
                        });
                    }
                    break;
                }
            }
        }
    }
    out
}

fn crosses(h: &Chord, v: &Chord) -> bool {
    // Chords sharing an end point count as crossing: both cannot be used.
    v.line >= h.from && v.line <= h.to && h.line >= v.from && h.line <= v.to
}

/// A maximum set of pairwise non-crossing chords (maximum independent set
/// of the bipartite intersection graph, via a maximum matching and König).
fn independent_chords(all: &[Chord]) -> Vec<Chord> {
    let hs: Vec<Chord> = all.iter().copied().filter(|c| c.horizontal).collect();
    let vs: Vec<Chord> = all.iter().copied().filter(|c| !c.horizontal).collect();
    let adj: Vec<Vec<usize>> = hs
        .iter()
        .map(|h| (0..vs.len()).filter(|&k| crosses(h, &vs[k])).collect())
        .collect();
    let mut match_v: Vec<Option<usize>> = vec![None; vs.len()];
    let mut match_h: Vec<Option<usize>> = vec![None; hs.len()];
    fn augment(
        u: usize,
        adj: &[Vec<usize>],
        seen: &mut [bool],
        match_v: &mut [Option<usize>],
        match_h: &mut [Option<usize>],
    ) -> bool {
        for &v in &adj[u] {
            if seen[v] {
                continue;
            }
            seen[v] = true;
            if match_v[v].is_none_or(|w| augment(w, adj, seen, match_v, match_h)) {
                match_v[v] = Some(u);
                match_h[u] = Some(v);
                return true;
            }
        }
        false
    }
    for u in 0..hs.len() {
        let mut seen = vec![false; vs.len()];
        augment(u, &adj, &mut seen, &mut match_v, &mut match_h);
    }
    // König: Z = vertices reachable from unmatched horizontals by
    // alternating paths; the independent set is (H ∩ Z) ∪ (V \ Z).
    let mut zh = vec![false; hs.len()];
    let mut zv = vec![false; vs.len()];
    let mut stack: Vec<usize> = (0..hs.len()).filter(|&u| match_h[u].is_none()).collect();
    for &u in &stack {
        zh[u] = true;
    }
    while let Some(u) = stack.pop() {
        for &v in &adj[u] {
            if zv[v] {
                continue;
            }
            zv[v] = true;
            if let Some(w) = match_v[v] {
                if !zh[w] {
                    zh[w] = true;
                    stack.push(w);
                }
            }
        }
    }
    let mut out: Vec<Chord> = (0..hs.len()).filter(|&u| zh[u]).map(|u| hs[u]).collect();
    out.extend((0..vs.len()).filter(|&v| !zv[v]).map(|v| vs[v]));
    out
}

/// Cuts the grid's faces into the minimum number of rectangles: walls along
/// a maximum set of non-crossing chords, then a cut from each reflex corner left.
pub(crate) fn cut_optimally(grid: &mut CellGrid) {
    for c in independent_chords(&chords(grid)) {
        for k in c.from..c.to {
            if c.horizontal {
                grid.set_hwall(k, c.line);
            } else {
                grid.set_vwall(c.line, k);
            }
        }
    }
    grid.cut_all_reflex(&[]);
}

/// The minimum number of rectangles that partition every face of the grid
/// (faces as bounded by its walls): Σ over faces of r − L − h + 1.
pub(crate) fn min_rectangles(grid: &CellGrid) -> usize {
    let (face, count) = grid.faces();
    let reflex: usize = (1..grid.ny)
        .flat_map(|j| (1..grid.nx).map(move |i| (i, j)))
        .filter(|&(i, j)| grid.is_reflex(i, j))
        .count();
    let l = independent_chords(&chords(grid)).len();
    // Holes: every face's boundary loops beyond its outer one.
    let mut holes = 0;
    for f in 0..count {
        let loops = grid.boundary_loops(&|i, j| face[grid.cell(i, j)] == f);
        holes += loops.len().saturating_sub(1);
    }
    (reflex + count as usize) - l - holes
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labelled(rows: &[&str]) -> CellGrid {
        // rows top to bottom; '#' and '.' are the two labels.
        let ny = rows.len();
        let nx = rows[0].len();
        let mut g = CellGrid::new(
            (0..=nx).map(|k| k as f64).collect(),
            (0..=ny).map(|k| k as f64).collect(),
        );
        let mut class = vec![0u32; nx * ny];
        for (r, row) in rows.iter().enumerate() {
            for (i, ch) in row.chars().enumerate() {
                class[(ny - 1 - r) * nx + i] = u32::from(ch == '#');
            }
        }
        g.wall_between_classes(&class);
        g
    }

    #[test]
    fn counts_of_classic_shapes() {
        // A square hole in a square: free ring needs 4, hole 1.
        assert_eq!(min_rectangles(&labelled(&["...", ".#.", "..."])), 5);
        // An L: 2 free + the occupied corner 1.
        assert_eq!(min_rectangles(&labelled(&["#.", ".."])), 3);
        // A plus-shaped free region: a chord joins the two reflex corners
        // of each arm pair: r = 4, L = 2 (two parallel chords), 3 rectangles;
        // the four occupied corners are 4 more.
        assert_eq!(min_rectangles(&labelled(&["#.#", "...", "#.#"])), 7);
    }

    #[test]
    fn optimal_cut_reaches_the_count() {
        for rows in [
            &["...", ".#.", "..."][..],
            &["#.#", "...", "#.#"],
            &["..#..", ".....", "#...#", "..#.."],
        ] {
            let g0 = labelled(rows);
            let expected = min_rectangles(&g0);
            let mut g = g0.clone();
            cut_optimally(&mut g);
            assert_eq!(g.face_rects().len(), expected, "{rows:?}");
        }
    }
}
