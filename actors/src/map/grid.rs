//! A compressed cell grid: the exact, robust substrate of every rectangle
//! operation of the map (splitting a partition by an obstacle outline,
//! re-partitioning a region optimally, counting p_min, tracing a world's
//! outlines).
//!
//! The grid lines are the distinct coordinates of the input (partition
//! edges, polygon corners), so every cell is uniformly inside or outside
//! everything and all geometry becomes integer arithmetic on indices.
//! *Walls* are cell edges that separate faces: region boundaries and cuts.
//! A grid point where exactly two perpendicular walls meet is a *reflex*
//! corner of the face spanning the other three cells; cutting from every
//! reflex corner to the closest wall leaves rectangular faces only.

use std::collections::VecDeque;

/// A direction along the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Dir {
    Up,
    Down,
    Left,
    Right,
}

impl Dir {
    pub(crate) const ALL: [Dir; 4] = [Dir::Right, Dir::Up, Dir::Left, Dir::Down];

    pub(crate) fn opposite(self) -> Dir {
        match self {
            Dir::Up => Dir::Down,
            Dir::Down => Dir::Up,
            Dir::Left => Dir::Right,
            Dir::Right => Dir::Left,
        }
    }

    pub(crate) fn is_horizontal(self) -> bool {
        matches!(self, Dir::Left | Dir::Right)
    }
}

/// A grid of `nx × ny` cells between sorted coordinates `xs` and `ys`, with
/// the walls between them. The outer boundary is always walled.
#[derive(Debug, Clone)]
pub(crate) struct CellGrid {
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
    pub nx: usize,
    pub ny: usize,
    /// Vertical edge at `xs[i]` spanning `ys[j]..ys[j+1]`: index `j * (nx+1) + i`.
    vwall: Vec<bool>,
    /// Horizontal edge at `ys[j]` spanning `xs[i]..xs[i+1]`: index `j * nx + i`.
    hwall: Vec<bool>,
}

/// Sorted distinct values (exact comparison), NaN-free input assumed.
pub(crate) fn sorted_unique(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// The index of an exact grid coordinate.
pub(crate) fn coord_index(coords: &[f64], v: f64) -> Option<usize> {
    coords
        .binary_search_by(|c| c.partial_cmp(&v).unwrap_or(std::cmp::Ordering::Less))
        .ok()
}

/// The index of the cell interval `[c[k], c[k+1])` holding `v`, clamped.
pub(crate) fn interval_of(coords: &[f64], v: f64) -> usize {
    let k = coords.partition_point(|&c| c <= v);
    k.saturating_sub(1).min(coords.len().saturating_sub(2))
}

impl CellGrid {
    /// A grid on sorted distinct coordinates (at least two of each), with
    /// walls on the outer boundary only.
    pub(crate) fn new(xs: Vec<f64>, ys: Vec<f64>) -> CellGrid {
        let nx = xs.len() - 1;
        let ny = ys.len() - 1;
        let mut g = CellGrid {
            xs,
            ys,
            nx,
            ny,
            vwall: vec![false; (nx + 1) * ny],
            hwall: vec![false; nx * (ny + 1)],
        };
        for j in 0..ny {
            g.vwall[j * (nx + 1)] = true;
            g.vwall[j * (nx + 1) + nx] = true;
        }
        for i in 0..nx {
            g.hwall[i] = true;
            g.hwall[ny * nx + i] = true;
        }
        g
    }

    /// Cell index of `(i, j)`.
    pub(crate) fn cell(&self, i: usize, j: usize) -> usize {
        j * self.nx + i
    }

    /// The centre of cell `(i, j)`.
    pub(crate) fn centre(&self, i: usize, j: usize) -> (f64, f64) {
        (
            0.5 * (self.xs[i] + self.xs[i + 1]),
            0.5 * (self.ys[j] + self.ys[j + 1]),
        )
    }

    /// Area of cell `(i, j)`.
    pub(crate) fn cell_area(&self, i: usize, j: usize) -> f64 {
        (self.xs[i + 1] - self.xs[i]) * (self.ys[j + 1] - self.ys[j])
    }

    /// Walls every edge between cells of different `class`.
    pub(crate) fn wall_between_classes(&mut self, class: &[u32]) {
        for j in 0..self.ny {
            for i in 1..self.nx {
                if class[self.cell(i - 1, j)] != class[self.cell(i, j)] {
                    self.vwall[j * (self.nx + 1) + i] = true;
                }
            }
        }
        for j in 1..self.ny {
            for i in 0..self.nx {
                if class[self.cell(i, j - 1)] != class[self.cell(i, j)] {
                    self.hwall[j * self.nx + i] = true;
                }
            }
        }
    }

    /// Walls the vertical edge at `xs[i]` over cell row `j`.
    pub(crate) fn set_vwall(&mut self, i: usize, j: usize) {
        self.vwall[j * (self.nx + 1) + i] = true;
    }

    /// Walls the horizontal edge at `ys[j]` over cell column `i`.
    pub(crate) fn set_hwall(&mut self, i: usize, j: usize) {
        self.hwall[j * self.nx + i] = true;
    }

    /// Whether the vertical edge at `xs[i]` over row `j` is a wall.
    pub(crate) fn vwall(&self, i: usize, j: usize) -> bool {
        self.vwall[j * (self.nx + 1) + i]
    }

    /// Whether the horizontal edge at `ys[j]` over column `i` is a wall.
    pub(crate) fn hwall(&self, i: usize, j: usize) -> bool {
        self.hwall[j * self.nx + i]
    }

    /// The edge leaving grid point `(i, j)` in `d`: `Some(is_wall)`, or
    /// `None` off the grid.
    pub(crate) fn edge(&self, i: usize, j: usize, d: Dir) -> Option<bool> {
        match d {
            Dir::Up => (j < self.ny).then(|| self.vwall(i, j)),
            Dir::Down => (j > 0).then(|| self.vwall(i, j - 1)),
            Dir::Right => (i < self.nx).then(|| self.hwall(i, j)),
            Dir::Left => (i > 0).then(|| self.hwall(i - 1, j)),
        }
    }

    fn set_edge(&mut self, i: usize, j: usize, d: Dir) {
        match d {
            Dir::Up => self.set_vwall(i, j),
            Dir::Down => self.set_vwall(i, j - 1),
            Dir::Right => self.set_hwall(i, j),
            Dir::Left => self.set_hwall(i - 1, j),
        }
    }

    fn step(i: usize, j: usize, d: Dir) -> (usize, usize) {
        match d {
            Dir::Up => (i, j + 1),
            Dir::Down => (i, j - 1),
            Dir::Right => (i + 1, j),
            Dir::Left => (i - 1, j),
        }
    }

    fn is_interior_point(&self, i: usize, j: usize) -> bool {
        i > 0 && i < self.nx && j > 0 && j < self.ny
    }

    /// The walls at an interior grid point: how many, and the first two
    /// in [`Dir::ALL`] order (no allocation: this runs for every grid point
    /// on every pass of a cut).
    fn walls_at(&self, i: usize, j: usize) -> (usize, [Dir; 2]) {
        let mut n = 0;
        let mut first = [Dir::Right; 2];
        for d in Dir::ALL {
            if self.edge(i, j, d) == Some(true) {
                if n < 2 {
                    first[n] = d;
                }
                n += 1;
            }
        }
        (n, first)
    }

    /// If `(i, j)` is a reflex corner (two perpendicular walls) or a dangling
    /// wall end (one wall), the directions a cut may take from it (at most
    /// two; the count first).
    pub(crate) fn cut_candidates(&self, i: usize, j: usize) -> (usize, [Dir; 2]) {
        if !self.is_interior_point(i, j) {
            return (0, [Dir::Right; 2]);
        }
        match self.walls_at(i, j) {
            (1, [a, _]) => (1, [a.opposite(), a.opposite()]),
            (2, [a, b]) if a.is_horizontal() != b.is_horizontal() => {
                // Horizontal cut first: on equal length the tie goes to it.
                let (h, v) = if a.is_horizontal() { (a, b) } else { (b, a) };
                (2, [h.opposite(), v.opposite()])
            }
            _ => (0, [Dir::Right; 2]),
        }
    }

    /// Whether `(i, j)` is a reflex corner of some face.
    pub(crate) fn is_reflex(&self, i: usize, j: usize) -> bool {
        if !self.is_interior_point(i, j) {
            return false;
        }
        matches!(self.walls_at(i, j), (2, [a, b]) if a.is_horizontal() != b.is_horizontal())
    }

    /// Walks from `(i, j)` along `d` over open edges until the first grid
    /// point that already touches a wall; returns the length, the steps and
    /// whether the cut ends on another reflex corner that it resolves too
    /// (a chord).
    fn trace_cut(&self, i: usize, j: usize, d: Dir) -> Option<(f64, usize, bool)> {
        let (mut ci, mut cj) = (i, j);
        let mut steps = 0;
        while let Some(false) = self.edge(ci, cj, d) {
            (ci, cj) = Self::step(ci, cj, d);
            steps += 1;
            let touches_wall = Dir::ALL
                .into_iter()
                .filter(|&e| e != d.opposite())
                .any(|e| self.edge(ci, cj, e) != Some(false));
            if touches_wall {
                break;
            }
        }
        if steps == 0 {
            return None;
        }
        let len = match d {
            Dir::Left | Dir::Right => (self.xs[ci] - self.xs[i]).abs(),
            Dir::Up | Dir::Down => (self.ys[cj] - self.ys[j]).abs(),
        };
        let chord = self.is_reflex(ci, cj) && self.edge(ci, cj, d) == Some(true);
        Some((len, steps, chord))
    }

    fn commit_cut(&mut self, i: usize, j: usize, d: Dir, steps: usize) {
        let (mut ci, mut cj) = (i, j);
        for _ in 0..steps {
            self.set_edge(ci, cj, d);
            (ci, cj) = Self::step(ci, cj, d);
        }
    }

    /// Cuts from `(i, j)` to the closest wall if it is a reflex corner (the
    /// paper's "connect the corner to the closest perpendicular edge").
    /// One refinement: a cut that ends on another reflex corner (a chord)
    /// goes first, as it settles two corners with one cut; among equals the
    /// shorter wins, then the horizontal one. Returns whether a cut was made.
    pub(crate) fn cut_reflex_at(&mut self, i: usize, j: usize) -> bool {
        let mut best: Option<(bool, f64, usize, Dir)> = None;
        let (n, dirs) = self.cut_candidates(i, j);
        for &d in &dirs[..n] {
            if let Some((len, steps, chord)) = self.trace_cut(i, j, d) {
                let better =
                    best.is_none_or(|(bc, bl, _, _)| (chord && !bc) || (chord == bc && len < bl));
                if better {
                    best = Some((chord, len, steps, d));
                }
            }
        }
        match best {
            Some((_, _, steps, d)) => {
                self.commit_cut(i, j, d, steps);
                true
            }
            None => false,
        }
    }

    /// Cuts every reflex corner: first those listed in `first` (in order,
    /// e.g. an obstacle's corners in tracing order), then any left, scanning
    /// row by row, until every face is a rectangle.
    pub(crate) fn cut_all_reflex(&mut self, first: &[(usize, usize)]) {
        for &(i, j) in first {
            self.cut_reflex_at(i, j);
        }
        loop {
            let mut cut = false;
            for j in 1..self.ny {
                for i in 1..self.nx {
                    cut |= self.cut_reflex_at(i, j);
                }
            }
            if !cut {
                break;
            }
        }
    }

    /// Faces: cells connected through open edges. Returns the face of every
    /// cell and the number of faces (numbered in row-major order of their
    /// first cell).
    pub(crate) fn faces(&self) -> (Vec<u32>, u32) {
        let mut face = vec![u32::MAX; self.nx * self.ny];
        let mut count = 0;
        let mut queue = VecDeque::new();
        for j0 in 0..self.ny {
            for i0 in 0..self.nx {
                if face[self.cell(i0, j0)] != u32::MAX {
                    continue;
                }
                face[self.cell(i0, j0)] = count;
                queue.push_back((i0, j0));
                while let Some((i, j)) = queue.pop_front() {
                    let mut visit = |ni: usize, nj: usize, open: bool, q: &mut VecDeque<_>| {
                        let c = nj * self.nx + ni;
                        if open && face[c] == u32::MAX {
                            face[c] = count;
                            q.push_back((ni, nj));
                        }
                    };
                    if i + 1 < self.nx {
                        visit(i + 1, j, !self.vwall(i + 1, j), &mut queue);
                    }
                    if i > 0 {
                        visit(i - 1, j, !self.vwall(i, j), &mut queue);
                    }
                    if j + 1 < self.ny {
                        visit(i, j + 1, !self.hwall(i, j + 1), &mut queue);
                    }
                    if j > 0 {
                        visit(i, j - 1, !self.hwall(i, j), &mut queue);
                    }
                }
                count += 1;
            }
        }
        (face, count)
    }

    /// The faces as cell-index rectangles `(i0, j0, i1, j1)` (exclusive
    /// ends), in face order. A face that is not a rectangle (only possible
    /// if reflex corners were left uncut) is split into row runs so that the
    /// result still tiles the grid.
    pub(crate) fn face_rects(&self) -> Vec<(usize, usize, usize, usize)> {
        let (face, count) = self.faces();
        let n = count as usize;
        let mut bbox = vec![(usize::MAX, usize::MAX, 0usize, 0usize); n];
        let mut cells = vec![0usize; n];
        for j in 0..self.ny {
            for i in 0..self.nx {
                let f = face[self.cell(i, j)] as usize;
                let b = &mut bbox[f];
                b.0 = b.0.min(i);
                b.1 = b.1.min(j);
                b.2 = b.2.max(i + 1);
                b.3 = b.3.max(j + 1);
                cells[f] += 1;
            }
        }
        let mut out = Vec::with_capacity(n);
        for f in 0..n {
            let (i0, j0, i1, j1) = bbox[f];
            if (i1 - i0) * (j1 - j0) == cells[f] {
                out.push(bbox[f]);
                continue;
            }
            for j in j0..j1 {
                let mut i = i0;
                while i < i1 {
                    if face[self.cell(i, j)] as usize != f {
                        i += 1;
                        continue;
                    }
                    let start = i;
                    while i < i1
                        && face[self.cell(i, j)] as usize == f
                        && (i == start || !self.vwall(i, j))
                    {
                        i += 1;
                    }
                    out.push((start, j, i, j + 1));
                }
            }
        }
        out
    }

    /// Closed boundary loops of the cells where `member` holds (taken as
    /// 4-connected), each as grid points in order with the region on the
    /// left (outer loops counter-clockwise, holes clockwise). Collinear
    /// points are dropped, so consecutive points turn.
    pub(crate) fn boundary_loops(
        &self,
        member: &dyn Fn(usize, usize) -> bool,
    ) -> Vec<Vec<(usize, usize)>> {
        // Directed boundary edges, region on the left, keyed by start point.
        // At a point several may start; at most 2 (a pinch).
        let pts = (self.nx + 1) * (self.ny + 1);
        let pid = |i: usize, j: usize| j * (self.nx + 1) + i;
        let mut out_edges: Vec<Vec<Dir>> = vec![Vec::new(); pts];
        let inside = |i: isize, j: isize| {
            i >= 0
                && j >= 0
                && (i as usize) < self.nx
                && (j as usize) < self.ny
                && member(i as usize, j as usize)
        };
        for j in 0..self.ny {
            for i in 0..self.nx {
                if !member(i, j) {
                    continue;
                }
                let (ii, jj) = (i as isize, j as isize);
                if !inside(ii, jj - 1) {
                    out_edges[pid(i, j)].push(Dir::Right);
                }
                if !inside(ii + 1, jj) {
                    out_edges[pid(i + 1, j)].push(Dir::Up);
                }
                if !inside(ii, jj + 1) {
                    out_edges[pid(i + 1, j + 1)].push(Dir::Left);
                }
                if !inside(ii - 1, jj) {
                    out_edges[pid(i, j + 1)].push(Dir::Down);
                }
            }
        }
        let left_of = |d: Dir| match d {
            Dir::Right => Dir::Up,
            Dir::Up => Dir::Left,
            Dir::Left => Dir::Down,
            Dir::Down => Dir::Right,
        };
        // Each boundary edge's successor is fixed by the turn preference
        // (left, straight, right) among the edges leaving its end point:
        // left first keeps a loop tight around the region's cells, so a
        // pinch point (two cells touching at a corner) separates loops.
        let successor = |i: usize, j: usize, d: Dir| -> Option<usize> {
            let here = &out_edges[pid(i, j)];
            [left_of(d), d, left_of(left_of(left_of(d)))]
                .iter()
                .find_map(|p| here.iter().position(|e| e == p))
        };
        let mut used: Vec<Vec<bool>> = out_edges.iter().map(|e| vec![false; e.len()]).collect();
        let mut loops = Vec::new();
        for sj in 0..=self.ny {
            for si in 0..=self.nx {
                for k0 in 0..out_edges[pid(si, sj)].len() {
                    if used[pid(si, sj)][k0] {
                        continue;
                    }
                    let mut corners = Vec::new();
                    let (mut i, mut j, mut k) = (si, sj, k0);
                    let mut d_in: Option<Dir> = None;
                    loop {
                        used[pid(i, j)][k] = true;
                        let d = out_edges[pid(i, j)][k];
                        if d_in != Some(d) {
                            corners.push((i, j));
                        }
                        (i, j) = Self::step(i, j, d);
                        d_in = Some(d);
                        let Some(next) = successor(i, j, d) else {
                            break;
                        };
                        if used[pid(i, j)][next] {
                            // Closed. The start is no corner if the loop runs straight through it.
                            if out_edges[pid(i, j)][next] == d && corners.first() == Some(&(i, j)) {
                                corners.remove(0);
                            }
                            break;
                        }
                        k = next;
                    }
                    loops.push(corners);
                }
            }
        }
        loops
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> CellGrid {
        let c: Vec<f64> = (0..=n).map(|k| k as f64).collect();
        CellGrid::new(c.clone(), c)
    }

    #[test]
    fn square_hole_gives_four_plus_one_faces() {
        let mut g = grid(3);
        let class: Vec<u32> = (0..9).map(|c| u32::from(c == 4)).collect();
        g.wall_between_classes(&class);
        assert_eq!(g.faces().1, 2);
        g.cut_all_reflex(&[]);
        assert_eq!(g.face_rects().len(), 5);
    }

    #[test]
    fn cut_goes_to_closest_wall() {
        // An L-shaped wall corner at (1,1) on a 4x2 grid: the vertical cut
        // down (1 long) beats the horizontal one left (1 long) only on ties
        // going horizontal, so make the horizontal one longer.
        let c: Vec<f64> = vec![0.0, 3.0, 4.0];
        let mut g = CellGrid::new(c.clone(), vec![0.0, 1.0, 2.0]);
        // Walls up and right of point (1,1): the cell (1,1) is separated.
        g.set_vwall(1, 1);
        g.set_hwall(1, 1);
        assert!(g.is_reflex(1, 1));
        assert!(g.cut_reflex_at(1, 1));
        // The cut went down (length 1), not left (length 3).
        assert!(g.vwall(1, 0));
        assert!(!g.hwall(0, 1));
    }

    #[test]
    fn loops_of_a_ring() {
        let g = grid(3);
        let loops = g.boundary_loops(&|i, j| !(i == 1 && j == 1));
        assert_eq!(loops.len(), 2);
        let mut sizes: Vec<usize> = loops.iter().map(|l| l.len()).collect();
        sizes.sort();
        assert_eq!(sizes, vec![4, 4]);
    }
}
