//! Which vertices a crossing has put on the wrong side, and where each
//! should go back to (issue 46): a simplified global intersection analysis
//! (Baraff, Witkin & Kass 2003, "Untangling cloth"). The cloth's edges that
//! pass through one of its triangles cut its mesh along the intersection
//! curve; where the cut parts a connected piece (its seams' welds joining
//! panels), the largest part is taken as right and the others as tangled.
//! Each tangled vertex is sent back through the nearest pierced triangle
//! to the side of the cut edge's end that is right.

use crate::model::Model;
use glam::DVec3;

/// An edge of the cloth through one of its triangles.
#[derive(Debug, Clone, Copy)]
pub struct Cut {
    pub edge: [u32; 2],
    pub triangle: [u32; 3],
}

/// A vertex on the wrong side of a crossing: where the nearest pierced
/// triangle is (its centroid, m) and its unit normal towards the right side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tangled {
    pub vertex: u32,
    pub point: DVec3,
    pub normal: DVec3,
}

/// Union-find over vertex indices.
struct Parts(Vec<u32>);

impl Parts {
    fn new(n: usize) -> Self {
        Parts((0..n as u32).collect())
    }

    fn root(&mut self, mut v: u32) -> u32 {
        while self.0[v as usize] != v {
            self.0[v as usize] = self.0[self.0[v as usize] as usize];
            v = self.0[v as usize];
        }
        v
    }

    fn join(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.root(a), self.root(b));
        if ra != rb {
            self.0[ra.max(rb) as usize] = ra.min(rb);
        }
    }
}

/// The `n` vertices joined by their weld groups and by `edges`.
fn joined(model: &Model, n: usize, edges: impl Iterator<Item = [u32; 2]>) -> Parts {
    let mut parts = Parts::new(n);
    for g in &model.weld_groups {
        for w in g.members.windows(2) {
            parts.join(w[0], w[1]);
        }
    }
    for [a, b] in edges {
        parts.join(a, b);
    }
    parts
}

/// Each vertex's connected piece of cloth (its edges and seams' welds), as
/// the lowest vertex of the piece: what the cut parts are parts of. t3
/// computes it once (it does not change over a run).
pub fn pieces(model: &Model, edges: &[[u32; 2]]) -> Vec<u32> {
    let n = model.vertex_count();
    let mut whole = joined(model, n, edges.iter().copied());
    (0..n as u32).map(|v| whole.root(v)).collect()
}

/// The tangled vertices at positions `x`, given the cloth's edges (each
/// once) and the cuts found there; none without cuts.
pub fn tangled_vertices(model: &Model, edges: &[[u32; 2]], cuts: &[Cut], x: &[DVec3]) -> Vec<Tangled> {
    if cuts.is_empty() {
        return Vec::new();
    }
    let n = x.len();
    let cut: std::collections::HashSet<[u32; 2]> = cuts.iter().map(|c| [c.edge[0].min(c.edge[1]), c.edge[0].max(c.edge[1])]).collect();
    let mut whole = joined(model, n, edges.iter().copied());
    let mut parts = joined(model, n, edges.iter().copied().filter(|&[a, b]| !cut.contains(&[a.min(b), a.max(b)])));
    // The largest part of each piece is right.
    let mut size = vec![0usize; n];
    for v in 0..n as u32 {
        size[parts.root(v) as usize] += 1;
    }
    let mut largest = vec![u32::MAX; n];
    for v in 0..n as u32 {
        let (w, p) = (whole.root(v) as usize, parts.root(v));
        if largest[w] == u32::MAX || size[p as usize] > size[largest[w] as usize] {
            largest[w] = p;
        }
    }
    let wrong = |parts: &mut Parts, whole: &mut Parts, v: u32| parts.root(v) != largest[whole.root(v) as usize];
    // Each cut between a tangled part and a right one, oriented to the right end's side.
    let mut sides: Vec<(u32, DVec3, DVec3)> = Vec::new();
    for c in cuts {
        let [a, b] = c.edge;
        let (wa, wb) = (wrong(&mut parts, &mut whole, a), wrong(&mut parts, &mut whole, b));
        if wa == wb {
            continue;
        }
        let (bad, good) = if wa { (a, b) } else { (b, a) };
        let [p, q, r] = c.triangle.map(|k| x[k as usize]);
        let (centroid, normal) = ((p + q + r) / 3.0, (q - p).cross(r - p).normalize_or_zero());
        let towards = if (x[good as usize] - centroid).dot(normal) >= 0.0 { normal } else { -normal };
        sides.push((parts.root(bad), centroid, towards));
    }
    let mut out = Vec::new();
    for v in 0..n as u32 {
        if !wrong(&mut parts, &mut whole, v) {
            continue;
        }
        let part = parts.root(v);
        let nearest =
            sides.iter().filter(|s| s.0 == part).min_by(|a, b| (x[v as usize] - a.1).length_squared().total_cmp(&(x[v as usize] - b.1).length_squared()));
        if let Some(&(_, point, normal)) = nearest {
            out.push(Tangled { vertex: v, point, normal });
        }
    }
    out
}
