//! Meshing a flat pattern piece into near-uniform triangles at a target edge
//! length: the boundary resampled by arclength (each outer edge into a count
//! of equal steps, which seams fix so their two sides match), where asked a
//! boundary layer (over each boundary step the apex of its equilateral
//! triangle), a hexagonal lattice of interior points, spade's constrained Delaunay triangulation
//! refined to a minimum angle without splitting the boundary, then a few
//! passes of Laplacian smoothing of the interior that never fold a triangle.

use super::outline::{resample, segment_distance, segments_intersect, Outline};
use glam::DVec2;
use spade::handles::FixedFaceHandle;
use spade::{AngleLimit, ConstrainedDelaunayTriangulation, Point2, RefinementParameters, Triangulation};
use std::collections::HashSet;

/// A meshed pattern piece, in its own 2-D frame (metres).
#[derive(Debug, Clone)]
pub struct PatternMesh {
    pub points: Vec<DVec2>,
    /// Counter-clockwise in the pattern plane.
    pub triangles: Vec<[u32; 3]>,
    /// For outer edge k, its vertices from corner k to corner k+1, both included.
    pub edge_vertices: Vec<Vec<u32>>,
    /// Vertices on the outer loop or a hole (never smoothed).
    pub boundary: Vec<bool>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("the triangulation failed: {0}")]
    Triangulation(String),
    #[error("the mesher left boundary vertex {0} on no triangle (edge length too large for the outline's detail?)")]
    BoundaryUnused(usize),
    /// The outline touches itself finer than the edge length, and sampled at it the touch became a crossing.
    #[error("sampled at the edge length {h} m, the boundary crosses itself near ({x:.4}, {y:.4}) m (outer edge {edge_a} and {edge_b}): a smaller edge_length, or an outline whose parts stay apart")]
    BoundaryCrosses { h: f64, x: f64, y: f64, edge_a: usize, edge_b: usize },
}

/// Steps an edge of length `len` gets at target edge length `h` when no seam fixes it.
pub fn default_steps(len: f64, h: f64) -> usize {
    ((len / h).round() as usize).max(1)
}

/// An outline's boundary, resampled: its points (outer loop first, then
/// the holes), each loop's segments, and the outer edges' vertices.
struct Boundary {
    points: Vec<DVec2>,
    /// Closed loops' consecutive point pairs: the triangulation's constraints.
    segments: Vec<[usize; 2]>,
    /// Per outer edge, its vertices from corner to corner.
    edge_vertices: Vec<Vec<u32>>,
}

impl Boundary {
    fn resample(outline: &Outline, h: f64, steps: &[Option<usize>]) -> Self {
        let mut b = Boundary { points: Vec::new(), segments: Vec::new(), edge_vertices: Vec::new() };
        b.add_loop(&outline.outer, h, steps, true);
        for hole in &outline.holes {
            b.add_loop(hole, h, &[], false);
        }
        b
    }

    /// Appends loop `l`, edge k in `fixed[k]` steps where given; `record`:
    /// keep its edges' vertices (the outer loop's). An edge of no steps
    /// (a short one: [`is_short_edge`]) is one vertex: the edge before it
    /// runs on along it to its far corner.
    fn add_loop(&mut self, l: &super::outline::Loop, h: f64, fixed: &[Option<usize>], record: bool) {
        let start = self.points.len();
        let counts = loop_steps(l, h, fixed);
        let n = counts.len();
        // Start at an edge with steps: every edge of none joins the one before it.
        let first = (0..n).find(|&k| counts[k] > 0).expect("loop_steps leaves a loop at least three steps");
        let mut edge_ids: Vec<Vec<u32>> = vec![Vec::new(); n];
        let mut k = first;
        loop {
            let mut pts = l.edge_points(k);
            let mut joined = vec![k];
            let mut next = (k + 1) % n;
            while counts[next] == 0 {
                pts.pop();
                pts.extend(l.edge_points(next));
                joined.push(next);
                next = (next + 1) % n;
            }
            let r = resample(&pts, counts[k]);
            let from = self.points.len();
            self.points.extend_from_slice(&r[..r.len() - 1]);
            // The far corner: the next edge's first point, or the loop's start.
            let end = if next == first { start } else { self.points.len() } as u32;
            let mut ids: Vec<u32> = (from..self.points.len()).map(|i| i as u32).collect();
            ids.push(end);
            edge_ids[k] = ids;
            for &z in &joined[1..] {
                edge_ids[z] = vec![end];
            }
            k = next;
            if k == first {
                break;
            }
        }
        if record {
            self.edge_vertices.extend(edge_ids);
        }
        let end = self.points.len();
        for i in start..end {
            self.segments.push([i, if i + 1 == end { start } else { i + 1 }]);
        }
    }
}

/// Whether an outline edge is short enough to get no boundary step of its
/// own: shorter than a tenth of the edge length. GarmentCode's curves often
/// meet through edges of 0.01-10 mm; a step each made springs of no rest
/// length and sliver triangles of 1/1000 of a vertex's mass, which lowered
/// dt (`fit_dt`) up to 12 times. Merged, the edge's near corner moves to
/// its far one: at half the edge length (7 mm on shirt_mean's shoulders)
/// that moved four panels' corners at an armpit apart by more than the
/// junction tolerance, and the junction never closed; a tenth keeps the
/// move within the seam tolerance. The mass floor
/// (`pattern.mass_floor`) takes care of the slivers of longer short edges.
pub fn is_short_edge(len: f64, h: f64) -> bool {
    len < 0.1 * h
}

/// Each edge's boundary steps: `fixed[k]` where given (a seam's share,
/// which may be none for a short edge), else by length, none for a short
/// edge so long as the loop keeps three steps.
fn loop_steps(l: &super::outline::Loop, h: f64, fixed: &[Option<usize>]) -> Vec<usize> {
    let n = l.corners.len();
    // A loop needs three vertices: a two-corner loop (a lens of curves) gets at least two steps per edge.
    let least = if n < 3 { 2 } else { 1 };
    let lens: Vec<f64> = (0..n).map(|k| l.edge_length(k)).collect();
    let mut counts: Vec<usize> = (0..n).map(|k| fixed.get(k).copied().flatten().unwrap_or_else(|| default_steps(lens[k], h).max(least))).collect();
    let free_short: Vec<usize> = (0..n).filter(|&k| fixed.get(k).copied().flatten().is_none() && is_short_edge(lens[k], h)).collect();
    if counts.iter().sum::<usize>() >= 3 + free_short.iter().map(|&k| counts[k]).sum::<usize>() {
        free_short.iter().for_each(|&k| counts[k] = 0);
    }
    if counts.iter().sum::<usize>() < 3 {
        // Seams gave too few: one step a free edge, as before short edges merged.
        (0..n).filter(|&k| fixed.get(k).copied().flatten().is_none()).for_each(|k| counts[k] = counts[k].max(least));
    }
    if counts.iter().sum::<usize>() < 3 {
        // A piece whose every edge is short and sewn (millimetres across):
        // a step an edge whatever its seams, which then sew unequal sides.
        counts.iter_mut().for_each(|c| *c = (*c).max(least));
    }
    counts
}

impl Boundary {
    /// The triangulation's constraints must not cross: the outline was
    /// checked finely with touches let through, so its sampled boundary is
    /// checked as it is meshed.
    fn check_simple(&self, h: f64) -> Result<(), MeshError> {
        let segs = &self.segments;
        let p = &self.points;
        let shares_end = |a: [usize; 2], b: [usize; 2]| a[0] == b[0] || a[0] == b[1] || a[1] == b[0] || a[1] == b[1];
        for (i, &a) in segs.iter().enumerate() {
            for &b in &segs[i + 1..] {
                if !shares_end(a, b) && segments_intersect(p[a[0]], p[a[1]], p[b[0]], p[b[1]]) {
                    let at = (p[a[0]] + p[a[1]]) * 0.5;
                    let (edge_a, edge_b) = (self.outer_edge_of(a[0]), self.outer_edge_of(b[0]));
                    return Err(MeshError::BoundaryCrosses { h, x: at.x, y: at.y, edge_a, edge_b });
                }
            }
        }
        Ok(())
    }

    /// The outer edge a boundary point starts a step of (its count of edges past the last one for a hole's).
    fn outer_edge_of(&self, point: usize) -> usize {
        self.edge_vertices.iter().position(|ids| ids[..ids.len() - 1].contains(&(point as u32))).unwrap_or(self.edge_vertices.len())
    }
}

/// How the interior meets the boundary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoundaryRows {
    /// The lattice runs to 0.6 h of the boundary: the first row's distance
    /// from an edge runs from 0.6 h to 1.5 h with the lattice's phase.
    Lattice,
    /// A layer of near-equilateral triangles along the boundary (over each
    /// boundary step the apex of its equilateral triangle), the lattice
    /// 1.4 h inside it: the boundary's triangles no longer depend on the
    /// lattice's phase, so a membrane given by moduli hangs alike at any
    /// edge length (a square's sag scattered by ±6% between edge lengths
    /// without it, under 2% with it: tests/material.rs).
    Layer,
}

/// Interior points: the boundary layer where asked, then a hexagonal
/// lattice at spacing h kept where it is inside and clear of the boundary
/// and the layer (closer points make slivers).
fn interior_points(outline: &Outline, h: f64, boundary: &Boundary, rows: BoundaryRows) -> Vec<DVec2> {
    let points = &boundary.points;
    let clear_of_boundary = |q: DVec2, d: f64| boundary.segments.iter().all(|&[i, j]| segment_distance(points[i], points[j], q) >= d);
    let mut out: Vec<DVec2> = Vec::new();
    for &[i, j] in boundary.segments.iter().filter(|_| rows == BoundaryRows::Layer) {
        let (a, b) = (points[i], points[j]);
        let step = (b - a).length();
        let apex = (b - a).perp().normalize_or_zero() * (step * 3f64.sqrt() / 2.0);
        let mid = (a + b) * 0.5;
        let q = if outline.contains(mid + apex * 1e-3) { mid + apex } else { mid - apex };
        if outline.contains(q) && clear_of_boundary(q, 0.6 * step) && out.iter().all(|o| (*o - q).length() >= 0.6 * h) {
            out.push(q);
        }
    }
    let layer = out.len();
    let clearance = if rows == BoundaryRows::Layer { 1.4 } else { 0.6 };
    let (lo, hi) = points.iter().fold((DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
    let row = h * 3f64.sqrt() / 2.0;
    let row_count = ((hi.y - lo.y) / row).floor() as i64;
    for r in 1..=row_count {
        let y = lo.y + r as f64 * row;
        let shift = if r % 2 == 0 { 0.0 } else { 0.5 * h };
        let mut x = lo.x + shift;
        while x < hi.x {
            let q = DVec2::new(x, y);
            if outline.contains(q) && clear_of_boundary(q, clearance * h) && out[..layer].iter().all(|o| (*o - q).length() >= 0.6 * h) {
                out.push(q);
            }
            x += h;
        }
    }
    out
}

/// A refined constrained Delaunay triangulation of `points` inside the
/// constraint loops: every vertex (input point i is vertex i, the
/// refinement's follow) and the triangles inside.
fn triangulate(points: &[DVec2], constraints: Vec<[usize; 2]>, h: f64) -> Result<(Vec<DVec2>, Vec<[u32; 3]>), MeshError> {
    let vertices: Vec<Point2<f64>> = points.iter().map(|p| Point2::new(p.x, p.y)).collect();
    let mut cdt =
        ConstrainedDelaunayTriangulation::<Point2<f64>>::bulk_load_cdt(vertices, constraints).map_err(|e| MeshError::Triangulation(format!("{e:?}")))?;
    if cdt.num_vertices() != points.len() {
        return Err(MeshError::Triangulation("two pattern points coincide".into()));
    }
    let equilateral = 3f64.sqrt() / 4.0 * h * h;
    let result = cdt.refine(
        RefinementParameters::new()
            .exclude_outer_faces(true)
            .keep_constraint_edges()
            .with_angle_limit(AngleLimit::from_deg(25.0))
            .with_max_allowed_area(1.6 * equilateral)
            .with_min_required_area(0.1 * equilateral)
            .with_max_additional_vertices(points.len() * 4 + 100),
    );
    let excluded: HashSet<FixedFaceHandle<spade::handles::InnerTag>> = result.excluded_faces.into_iter().collect();
    let all: Vec<DVec2> = cdt.vertices().map(|v| DVec2::new(v.position().x, v.position().y)).collect();
    let triangles = cdt.inner_faces().filter(|f| !excluded.contains(&f.fix())).map(|f| f.vertices().map(|v| v.fix().index() as u32)).collect();
    Ok((all, triangles))
}

/// Meshes `outline` at target edge length `h` (m); `steps[k]`, when given,
/// fixes the number of boundary steps of outer edge k; `rows`: how the
/// interior meets the boundary.
pub fn mesh(outline: &Outline, h: f64, steps: &[Option<usize>], rows: BoundaryRows) -> Result<PatternMesh, MeshError> {
    let mut boundary = Boundary::resample(outline, h, steps);
    boundary.check_simple(h)?;
    let boundary_count = boundary.points.len();
    let mut points = boundary.points.clone();
    points.extend(interior_points(outline, h, &boundary, rows));
    let (all, raw) = triangulate(&points, std::mem::take(&mut boundary.segments), h)?;
    // Keep the vertices some triangle uses, in their order.
    let mut new_index = vec![u32::MAX; all.len()];
    let mut kept = Vec::new();
    for &v in raw.iter().flatten() {
        new_index[v as usize] = 0;
    }
    for (i, slot) in new_index.iter_mut().enumerate() {
        if *slot == 0 {
            *slot = kept.len() as u32;
            kept.push(all[i]);
        } else if i < boundary_count {
            return Err(MeshError::BoundaryUnused(i));
        }
    }
    let triangles: Vec<[u32; 3]> = raw.iter().map(|t| t.map(|v| new_index[v as usize])).collect();
    let mut edge_vertices = boundary.edge_vertices;
    for ids in &mut edge_vertices {
        ids.iter_mut().for_each(|v| *v = new_index[*v as usize]);
    }
    let on_boundary: Vec<bool> = (0..all.len()).filter(|&i| new_index[i] != u32::MAX).map(|i| i < boundary_count).collect();
    let mut points = kept;
    smooth(&mut points, &triangles, &on_boundary, 4);
    Ok(PatternMesh { points, triangles, edge_vertices, boundary: on_boundary })
}

/// Laplacian smoothing of the free vertices: each moves to its neighbours'
/// mean unless that would fold one of its triangles.
fn smooth(points: &mut [DVec2], triangles: &[[u32; 3]], boundary: &[bool], passes: usize) {
    let n = points.len();
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); n];
    let mut incident: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (ti, t) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if !neighbours[a as usize].contains(&b) {
                neighbours[a as usize].push(b);
            }
            if !neighbours[b as usize].contains(&a) {
                neighbours[b as usize].push(a);
            }
            incident[t[k] as usize].push(ti);
        }
    }
    let area = |p: &[DVec2], t: &[u32; 3]| (p[t[1] as usize] - p[t[0] as usize]).perp_dot(p[t[2] as usize] - p[t[0] as usize]);
    for _ in 0..passes {
        for v in 0..n {
            if boundary[v] || neighbours[v].is_empty() {
                continue;
            }
            let old = points[v];
            let mean = neighbours[v].iter().map(|&u| points[u as usize]).sum::<DVec2>() / neighbours[v].len() as f64;
            points[v] = mean;
            if incident[v].iter().any(|&ti| area(points, &triangles[ti]) <= 0.0) {
                points[v] = old;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::outline::Loop;
    use super::*;

    #[test]
    fn a_touch_that_sampling_makes_a_crossing_is_refused_naming_where() {
        // A notch whose tip touches the opposite edge 0.3 mm past it: the
        // outline passes (a touch); sampled at 2 cm, the long notch side's
        // chord still reaches past the bottom edge and crosses it.
        let l = Loop::polygon(vec![
            DVec2::new(0.0, 0.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.5, 1.0),
            DVec2::new(0.45, -0.3e-3),
            DVec2::new(0.4, 1.0),
            DVec2::new(0.0, 1.0),
        ]);
        let o = Outline { outer: l, holes: vec![] }.validated().unwrap();
        let e = mesh(&o, 0.02, &[], BoundaryRows::Lattice).unwrap_err();
        assert!(matches!(e, MeshError::BoundaryCrosses { edge_a: 0, edge_b: 3 | 4, .. }), "{e}");
        assert!(e.to_string().contains("crosses itself near (0.45"), "{e}");
    }

    #[test]
    fn a_short_edge_where_two_edges_meet_is_one_vertex_not_a_sliver() {
        // A 1 mm edge between two 20 cm ones (GarmentCode's curves meet so)
        // at a 2 cm edge length: no step of its own, nor any step under h/2.
        let l = Loop::polygon(vec![DVec2::new(0.0, 0.0), DVec2::new(0.2, 0.0), DVec2::new(0.2, 0.2), DVec2::new(0.001, 0.2), DVec2::new(0.0, 0.199)]);
        let o = Outline { outer: l, holes: vec![] }.validated().unwrap();
        let m = mesh(&o, 0.02, &[], BoundaryRows::Lattice).unwrap();
        assert_eq!(m.edge_vertices[3].len(), 1, "{:?}", m.edge_vertices);
        for k in 0..5 {
            assert_eq!(m.edge_vertices[k].last(), m.edge_vertices[(k + 1) % 5].first(), "edges {k} and {} share a corner", (k + 1) % 5);
            for w in m.edge_vertices[k].windows(2) {
                let step = (m.points[w[1] as usize] - m.points[w[0] as usize]).length();
                assert!(step > 0.01, "edge {k} has a step of {step} m");
            }
        }
        // The edge before it runs on to its far corner.
        assert_eq!(m.points[*m.edge_vertices[2].last().unwrap() as usize], DVec2::new(0.0, 0.199));
        // Where a seam fixes the short edge's steps, it keeps them.
        let kept = mesh(&o, 0.02, &[None, None, None, Some(1), None], BoundaryRows::Lattice).unwrap();
        assert_eq!(kept.edge_vertices[3].len(), 2);
    }

    #[test]
    fn a_piece_of_short_sewn_edges_only_still_meshes() {
        // 1 mm across at a 2 cm edge length, every edge in a seam of no steps.
        let l = Loop::polygon(vec![DVec2::new(0.0, 0.0), DVec2::new(0.001, 0.0), DVec2::new(0.0, 0.001)]);
        let o = Outline { outer: l, holes: vec![] }.validated().unwrap();
        let m = mesh(&o, 0.02, &[Some(0), Some(0), Some(0)], BoundaryRows::Lattice).unwrap();
        assert_eq!(m.edge_vertices.iter().map(|e| e.len() - 1).sum::<usize>(), 3, "{:?}", m.edge_vertices);
    }

    #[test]
    fn fixed_steps_set_the_boundary_vertex_count_of_an_edge() {
        let sq = Loop::polygon(vec![DVec2::new(0.0, 0.0), DVec2::new(0.3, 0.0), DVec2::new(0.3, 0.2), DVec2::new(0.0, 0.2)]);
        let o = Outline { outer: sq, holes: vec![] }.validated().unwrap();
        let m = mesh(&o, 0.03, &[Some(7), None, None, None], BoundaryRows::Lattice).unwrap();
        assert_eq!(m.edge_vertices[0].len(), 8);
        assert_eq!(m.edge_vertices[1].len(), default_steps(0.2, 0.03) + 1);
        // Consecutive edges share their corner.
        for k in 0..4 {
            assert_eq!(m.edge_vertices[k].last(), m.edge_vertices[(k + 1) % 4].first());
        }
    }
}
