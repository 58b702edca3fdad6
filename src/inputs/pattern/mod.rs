//! Sewing-pattern pieces: shaped 2-D outlines (from the scene or an SVG
//! file), meshed into near-uniform triangles, given springs and masses from
//! the flat pattern, and placed round the body before the seams pull them
//! together.

pub mod garmentcode;
pub mod membrane;
pub mod mesher;
pub mod outline;
pub mod place;
pub mod svg;

pub use mesher::{mesh, BoundaryRows, MeshError, PatternMesh};
pub use outline::{Loop, Outline, OutlineError};
pub use place::Placement;

use glam::{DVec2, DVec3};
use std::collections::HashMap;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PatternError {
    #[error("cannot read SVG file {0}: {1}")]
    Read(String, String),
    #[error("SVG file {0}: {1}")]
    Svg(String, svg::SvgError),
    #[error(transparent)]
    Outline(#[from] OutlineError),
}

/// The outline moved so its bounding box starts at (0, 0).
pub fn to_origin(mut o: Outline) -> Outline {
    let lo = o.outer.points().iter().fold(DVec2::splat(f64::INFINITY), |lo, p| lo.min(*p));
    if !lo.is_finite() {
        return o;
    }
    for l in std::iter::once(&mut o.outer).chain(o.holes.iter_mut()) {
        l.corners.iter_mut().for_each(|p| *p -= lo);
        l.edges.iter_mut().for_each(|e| e.between.iter_mut().for_each(|p| *p -= lo));
    }
    o
}

/// The outer edges a run [first corner, last corner] covers, going forward.
pub fn run_edges(corners: usize, run: [usize; 2]) -> Vec<usize> {
    let mut e = Vec::new();
    let mut k = run[0];
    while k != run[1] {
        e.push(k);
        k = (k + 1) % corners;
    }
    e
}

/// The smallest cylinder radius at which every point of the piece lies at
/// least `clearance` outside the body (`distance`: the body's signed
/// distance, m): scanned up from the clearance in 1 cm steps to 3 m, then
/// halved down to 0.2 mm. `None` when no radius up to 3 m clears it.
pub fn fit_radius(place: &Placement, points: &[DVec2], clearance: f64, distance: impl Fn(DVec3) -> Option<f64>) -> Option<f64> {
    let Placement::Wrap { origin, axis, front, angle, centre_x, .. } = *place else { return None };
    let clear = |radius: f64| {
        let p = Placement::Wrap { origin, axis, front, radius, angle, centre_x };
        points.iter().all(|q| distance(p.place(*q)).is_none_or(|d| d >= clearance))
    };
    let step = 0.01;
    let mut r = clearance.max(step);
    while !clear(r) {
        r += step;
        if r > 3.0 {
            return None;
        }
    }
    let (mut lo, mut hi) = ((r - step).max(0.0), r);
    while hi - lo > 2e-4 {
        let mid = 0.5 * (lo + hi);
        if clear(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}

/// Springs of an irregular triangle mesh, by vertex pair: a stretch spring
/// on every edge, and for every edge two triangles share a bend spring
/// between the two vertices opposite it. Pairs in first-seen order, each once.
pub fn mesh_springs(triangles: &[[u32; 3]]) -> (Vec<[u32; 2]>, Vec<[u32; 2]>) {
    let mut edge_owner: HashMap<(u32, u32), (usize, u32)> = HashMap::new();
    let mut stretch = Vec::new();
    let mut bend = Vec::new();
    let mut bend_seen = std::collections::HashSet::new();
    for t in triangles {
        for k in 0..3 {
            let (a, b, opposite) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            let key = (a.min(b), a.max(b));
            match edge_owner.get(&key) {
                None => {
                    edge_owner.insert(key, (stretch.len(), opposite));
                    stretch.push([key.0, key.1]);
                }
                Some(&(_, other)) => {
                    let pair = (other.min(opposite), other.max(opposite));
                    // Two quads' diagonals can name the same pair: one spring each.
                    if other != opposite && bend_seen.insert(pair) {
                        bend.push([pair.0, pair.1]);
                    }
                }
            }
        }
    }
    (stretch, bend)
}

/// The area each bend spring of [`mesh_springs`] stands for, m²: the two
/// triangles whose shared edge it spans (stretch springs take theirs from
/// the membrane fit, [`membrane::edge_stiffness`]).
pub fn bend_areas(points: &[DVec2], triangles: &[[u32; 3]], bend: &[[u32; 2]]) -> Vec<f64> {
    let area = |t: &[u32; 3]| {
        let [a, b, c] = t.map(|v| points[v as usize]);
        0.5 * (b - a).perp_dot(c - a).abs()
    };
    // Per edge: its triangles' area, and the vertex opposite it in each.
    let mut edges: HashMap<(u32, u32), (f64, Vec<u32>)> = HashMap::new();
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let e = edges.entry((a.min(b), a.max(b))).or_default();
            e.0 += area(t);
            e.1.push(t[(k + 2) % 3]);
        }
    }
    let mut spans: HashMap<(u32, u32), f64> = HashMap::new();
    for (a, o) in edges.values() {
        if let [p, q] = o[..] {
            spans.insert((p.min(q), p.max(q)), *a);
        }
    }
    bend.iter().map(|e| spans.get(&(e[0], e[1])).copied().unwrap_or(0.0)).collect()
}

/// Vertex masses from triangle areas: each vertex a third of its
/// triangles' mass, kg, and at least `floor` (a share) of a regular mesh
/// vertex's at edge length `h` (m): six equilateral triangles, a third each
/// (`pattern.mass_floor`).
pub fn vertex_masses(points: &[DVec2], triangles: &[[u32; 3]], density: f64, h: f64, floor: f64) -> Vec<f64> {
    let mut m = vec![0.0; points.len()];
    for t in triangles {
        let [a, b, c] = t.map(|v| points[v as usize]);
        let area = 0.5 * (b - a).perp_dot(c - a).abs();
        for &v in t {
            m[v as usize] += density * area / 3.0;
        }
    }
    let least = floor * density * 3f64.sqrt() / 2.0 * h * h;
    m.iter_mut().for_each(|v| *v = v.max(least));
    m
}

/// A greedy colouring of springs (as vertex pairs) into classes that share
/// no vertex: at most 2 Δ − 1 classes, Δ + 1 or so in practice on a triangle mesh.
pub fn colour_springs(pairs: &[[u32; 2]], vertices: usize) -> Vec<u8> {
    let mut used: Vec<u64> = vec![0; vertices];
    pairs
        .iter()
        .map(|&[a, b]| {
            let taken = used[a as usize] | used[b as usize];
            let c = (!taken).trailing_zeros().min(63);
            used[a as usize] |= 1 << c;
            used[b as usize] |= 1 << c;
            c as u8
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quad_of_two_triangles_has_five_stretch_springs_and_one_bend() {
        let tris = [[0, 1, 2], [0, 2, 3]];
        let (s, b) = mesh_springs(&tris);
        assert_eq!(s.len(), 5);
        assert_eq!(b, vec![[1, 3]]);
    }

    #[test]
    fn colouring_gives_no_two_springs_of_a_class_a_shared_vertex() {
        let tris: Vec<[u32; 3]> = (0..6).map(|k| [6, k, (k + 1) % 6]).collect();
        let (s, _) = mesh_springs(&tris);
        let c = colour_springs(&s, 7);
        for i in 0..s.len() {
            for j in i + 1..s.len() {
                if c[i] == c[j] {
                    assert!(s[i].iter().all(|v| !s[j].contains(v)), "{:?} {:?} share class {}", s[i], s[j], c[i]);
                }
            }
        }
        // The hub has degree 6: at least 6 classes.
        assert!(*c.iter().max().unwrap() >= 5);
    }

    #[test]
    fn masses_sum_to_density_times_area() {
        let p = [DVec2::ZERO, DVec2::new(2.0, 0.0), DVec2::new(2.0, 1.0), DVec2::new(0.0, 1.0)];
        let m = vertex_masses(&p, &[[0, 1, 2], [0, 2, 3]], 0.2, 1e-3, 0.2);
        assert!((m.iter().sum::<f64>() - 0.4).abs() < 1e-12);
    }

    #[test]
    fn a_sliver_vertex_gets_the_floor_and_no_floor_keeps_its_area() {
        // A 1 mm strip's corner stands for far less than a regular vertex at 2 cm.
        let p = [DVec2::ZERO, DVec2::new(0.02, 0.0), DVec2::new(0.02, 0.001), DVec2::new(0.0, 0.001)];
        let t = [[0, 1, 2], [0, 2, 3]];
        let regular = 0.15 * 3f64.sqrt() / 2.0 * 0.02 * 0.02;
        let floored = vertex_masses(&p, &t, 0.15, 0.02, 0.2);
        assert!(floored.iter().all(|&m| (m - 0.2 * regular).abs() < 1e-15), "{floored:?}");
        let exact = vertex_masses(&p, &t, 0.15, 0.02, 0.0);
        assert!((exact.iter().sum::<f64>() - 0.15 * 0.02 * 0.001).abs() < 1e-15);
    }

    #[test]
    fn runs_wrap_past_the_last_corner() {
        assert_eq!(run_edges(5, [3, 1]), vec![3, 4, 0]);
        assert_eq!(run_edges(5, [1, 3]), vec![1, 2]);
    }
}
