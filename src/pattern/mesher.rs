//! Meshing a flat pattern piece into near-uniform triangles at a target edge
//! length: the boundary resampled by arclength (each outer edge into a count
//! of equal steps, which seams fix so their two sides match), a hexagonal
//! lattice of interior points, spade's constrained Delaunay triangulation
//! refined to a minimum angle without splitting the boundary, then a few
//! passes of Laplacian smoothing of the interior that never fold a triangle.

use super::outline::{resample, segment_distance, Outline};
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
}

/// Steps an edge of length `len` gets at target edge length `h` when no seam fixes it.
pub fn default_steps(len: f64, h: f64) -> usize {
    ((len / h).round() as usize).max(1)
}

/// Meshes `outline` at target edge length `h` (m); `steps[k]`, when given,
/// fixes the number of boundary steps of outer edge k.
pub fn mesh(outline: &Outline, h: f64, steps: &[Option<usize>]) -> Result<PatternMesh, MeshError> {
    let mut points: Vec<DVec2> = Vec::new();
    let mut constraint_edges: Vec<[usize; 2]> = Vec::new();
    let mut edge_vertices = Vec::new();
    let mut boundary_segments = Vec::new();
    let mut add_loop = |l: &super::outline::Loop, fixed: &[Option<usize>], record: bool, points: &mut Vec<DVec2>| {
        let start = points.len();
        let n = l.corners.len();
        // A loop needs three vertices: a two-corner loop (a lens of curves) gets at least two steps per edge.
        let least = if n < 3 { 2 } else { 1 };
        for k in 0..n {
            let pts = l.edge_points(k);
            let count = fixed.get(k).copied().flatten().unwrap_or_else(|| default_steps(super::outline::polyline_length(&pts), h).max(least));
            let r = resample(&pts, count);
            let first = points.len();
            points.extend_from_slice(&r[..r.len() - 1]);
            if record {
                let mut ids: Vec<u32> = (first..points.len()).map(|i| i as u32).collect();
                ids.push(if k + 1 == n { start as u32 } else { points.len() as u32 });
                edge_vertices.push(ids);
            }
        }
        let end = points.len();
        for i in start..end {
            let j = if i + 1 == end { start } else { i + 1 };
            constraint_edges.push([i, j]);
            boundary_segments.push((i, j));
        }
    };
    add_loop(&outline.outer, steps, true, &mut points);
    for hole in &outline.holes {
        add_loop(hole, &[], false, &mut points);
    }
    let boundary_count = points.len();

    // Interior: a hexagonal lattice at spacing h, kept where it is inside
    // and at least 0.6 h from the boundary (closer points make slivers).
    let (lo, hi) = points.iter().fold((DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
    let row = h * 3f64.sqrt() / 2.0;
    let rows = ((hi.y - lo.y) / row).floor() as i64;
    for r in 1..=rows {
        let y = lo.y + r as f64 * row;
        let shift = if r % 2 == 0 { 0.0 } else { 0.5 * h };
        let mut x = lo.x + shift;
        while x < hi.x {
            let q = DVec2::new(x, y);
            if outline.contains(q) && boundary_segments.iter().all(|&(i, j)| segment_distance(points[i], points[j], q) >= 0.6 * h) {
                points.push(q);
            }
            x += h;
        }
    }

    let vertices: Vec<Point2<f64>> = points.iter().map(|p| Point2::new(p.x, p.y)).collect();
    let mut cdt =
        ConstrainedDelaunayTriangulation::<Point2<f64>>::bulk_load_cdt(vertices, constraint_edges).map_err(|e| MeshError::Triangulation(format!("{e:?}")))?;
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
    // Vertex i of the triangulation is input point i (bulk loading keeps the
    // order); the refinement's points follow.
    let all: Vec<DVec2> = cdt.vertices().map(|v| DVec2::new(v.position().x, v.position().y)).collect();
    let mut raw = Vec::new();
    for f in cdt.inner_faces() {
        if excluded.contains(&f.fix()) {
            continue;
        }
        let [a, b, c] = f.vertices().map(|v| v.fix().index() as u32);
        raw.push([a, b, c]);
    }
    // Keep the vertices some triangle uses, in their order.
    let mut new_index = vec![u32::MAX; all.len()];
    let mut kept = Vec::new();
    for t in &raw {
        for &v in t {
            if new_index[v as usize] == u32::MAX {
                new_index[v as usize] = 0;
            }
        }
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
    for ids in &mut edge_vertices {
        ids.iter_mut().for_each(|v| *v = new_index[*v as usize]);
    }
    let boundary: Vec<bool> = (0..all.len()).filter(|&i| new_index[i] != u32::MAX).map(|i| i < boundary_count).collect();
    let mut points = kept;
    smooth(&mut points, &triangles, &boundary, 4);
    Ok(PatternMesh { points, triangles, edge_vertices, boundary })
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
    fn fixed_steps_set_the_boundary_vertex_count_of_an_edge() {
        let sq = Loop::polygon(vec![DVec2::new(0.0, 0.0), DVec2::new(0.3, 0.0), DVec2::new(0.3, 0.2), DVec2::new(0.0, 0.2)]);
        let o = Outline { outer: sq, holes: vec![] }.validated().unwrap();
        let m = mesh(&o, 0.03, &[Some(7), None, None, None]).unwrap();
        assert_eq!(m.edge_vertices[0].len(), 8);
        assert_eq!(m.edge_vertices[1].len(), default_steps(0.2, 0.03) + 1);
        // Consecutive edges share their corner.
        for k in 0..4 {
            assert_eq!(m.edge_vertices[k].last(), m.edge_vertices[(k + 1) % 4].first());
        }
    }
}
