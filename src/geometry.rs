//! Triangle meshes, a bounding volume hierarchy, ray and closest-point queries.

use glam::DVec3;
use std::sync::Arc;

/// Barycentric coordinates of p (on or near the triangle's plane) in (a, b, c).
/// Mirrored for the GPU in kernels/bvh.cuh.
pub fn barycentric(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (v0, v1, v2) = (b - a, c - a, p - a);
    let (d00, d01, d11, d20, d21) = (v0.dot(v0), v0.dot(v1), v1.dot(v1), v2.dot(v0), v2.dot(v1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() < 1e-30 {
        return DVec3::splat(1.0 / 3.0);
    }
    let v = (d11 * d20 - d01 * d21) / den;
    let w = (d00 * d21 - d01 * d20) / den;
    DVec3::new(1.0 - v - w, v, w)
}

/// Velocity of a mesh's surface at point q of triangle t, from per-vertex
/// velocities. Mirrored for the GPU in kernels/bvh.cuh.
pub fn surface_velocity(positions: &[DVec3], triangles: &[[u32; 3]], velocity: &[DVec3], t: u32, q: DVec3) -> DVec3 {
    let tri = triangles[t as usize];
    let [a, b, c] = tri.map(|i| positions[i as usize]);
    let w = barycentric(q, a, b, c);
    let [va, vb, vc] = tri.map(|i| velocity[i as usize]);
    va * w.x + vb * w.y + vc * w.z
}

/// The least and greatest of `values` ((inf, -inf) for none).
pub fn span(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    values.into_iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

/// An indexed triangle mesh with per-vertex normals.
#[derive(Debug, Clone, Default)]
pub struct TriMesh {
    pub positions: Vec<DVec3>,
    pub normals: Vec<DVec3>,
    pub triangles: Vec<[u32; 3]>,
    /// First triangle of each closed part after the first (a body made of
    /// overlapping closed meshes, such as the mannequin's capsules, is inside
    /// wherever any part is).
    pub part_starts: Vec<u32>,
}

impl TriMesh {
    /// Appends another mesh as a new closed part.
    pub fn append(&mut self, other: &TriMesh) {
        let base = self.positions.len() as u32;
        if !self.triangles.is_empty() {
            self.part_starts.push(self.triangles.len() as u32);
        }
        self.part_starts.extend(other.part_starts.iter().map(|s| s + self.triangles.len() as u32));
        self.positions.extend_from_slice(&other.positions);
        self.normals.extend_from_slice(&other.normals);
        self.triangles.extend(other.triangles.iter().map(|t| [t[0] + base, t[1] + base, t[2] + base]));
    }

    /// Area-weighted vertex normals from the triangles.
    pub fn recompute_normals(&mut self) {
        vertex_normals(&self.positions, &self.triangles, &mut self.normals);
    }

    /// Number of closed parts.
    pub fn part_count(&self) -> usize {
        self.part_starts.len() + 1
    }

    /// The closed part triangle t belongs to.
    pub fn part_of(&self, t: u32) -> usize {
        self.part_starts.partition_point(|&s| s <= t)
    }

    /// Signed volume of each closed part, m³ (positive when its triangles face outward).
    pub fn part_volumes(&self) -> Vec<f64> {
        let mut v = vec![0.0; self.part_count()];
        for (t, tri) in self.triangles.iter().enumerate() {
            let [a, b, c] = tri.map(|i| self.positions[i as usize]);
            v[self.part_of(t as u32)] += a.dot(b.cross(c)) / 6.0;
        }
        v
    }

    pub fn bounds(&self) -> Aabb {
        let mut b = Aabb::EMPTY;
        for p in &self.positions {
            b.grow(*p);
        }
        b
    }

    /// A UV sphere (closed, outward normals).
    pub fn sphere(center: DVec3, radius: f64, rings: u32, segments: u32) -> Self {
        Self::capsule(center, center, radius, rings, segments)
    }

    /// A capsule from `a` to `b` (closed, outward normals). With a == b, a sphere.
    pub fn capsule(a: DVec3, b: DVec3, radius: f64, rings: u32, segments: u32) -> Self {
        let axis = b - a;
        let w = if axis.length() > 1e-12 { axis.normalize() } else { DVec3::Y };
        let (u, v) = w.any_orthonormal_pair();
        let half = rings.max(2);
        let mut m = TriMesh::default();
        // Rows from the pole at `a` (theta = pi) to the pole at `b` (theta = 0):
        // the lower hemisphere around a, the upper around b.
        let mut rows: Vec<(DVec3, f64)> = Vec::new(); // (centre, polar angle)
        for r in 0..=half {
            let th = std::f64::consts::PI - (r as f64) * std::f64::consts::FRAC_PI_2 / half as f64;
            rows.push((a, th));
        }
        for r in 0..=half {
            let th = std::f64::consts::FRAC_PI_2 - (r as f64) * std::f64::consts::FRAC_PI_2 / half as f64;
            rows.push((b, th));
        }
        let seg = segments.max(3);
        // Push the vertices out so the faces lie outside the true surface:
        // the mesh then contains the body it stands for.
        let radius = radius * circumscribe_factor(half, seg);
        for (c, th) in &rows {
            for s in 0..seg {
                let ph = s as f64 / seg as f64 * std::f64::consts::TAU;
                let n = w * th.cos() + (u * ph.cos() + v * ph.sin()) * th.sin();
                m.positions.push(*c + n * radius);
                m.normals.push(n);
            }
        }
        for r in 0..rows.len() as u32 - 1 {
            for s in 0..seg {
                let i0 = r * seg + s;
                let i1 = r * seg + (s + 1) % seg;
                let j0 = i0 + seg;
                let j1 = i1 + seg;
                // Orientation: counter-clockwise seen from outside.
                m.triangles.push([i0, j1, j0]);
                m.triangles.push([i0, i1, j1]);
            }
        }
        m.fix_orientation();
        m
    }

    /// An axis-aligned box with outward normals (flat per face).
    pub fn cuboid(min: DVec3, max: DVec3) -> Self {
        let mut m = TriMesh::default();
        let c = [min, max];
        for axis in 0..3 {
            for side in 0..2 {
                let mut n = DVec3::ZERO;
                n[axis] = if side == 0 { -1.0 } else { 1.0 };
                let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
                let base = m.positions.len() as u32;
                for (p, q) in [(0, 0), (1, 0), (1, 1), (0, 1)] {
                    let mut x = DVec3::ZERO;
                    x[axis] = c[side][axis];
                    x[a1] = c[p][a1];
                    x[a2] = c[q][a2];
                    m.positions.push(x);
                    m.normals.push(n);
                }
                m.triangles.push([base, base + 1, base + 2]);
                m.triangles.push([base, base + 2, base + 3]);
            }
        }
        m.fix_orientation();
        m
    }

    /// Flips each triangle whose winding disagrees with its vertex normals.
    fn fix_orientation(&mut self) {
        for t in &mut self.triangles {
            let [a, b, c] = t.map(|i| self.positions[i as usize]);
            let fnormal = (b - a).cross(c - a);
            let vn = self.normals[t[0] as usize] + self.normals[t[1] as usize] + self.normals[t[2] as usize];
            if fnormal.dot(vn) < 0.0 {
                t.swap(1, 2);
            }
        }
    }
}

/// How much a tessellated sphere or capsule is enlarged so its faces lie
/// outside the true surface; its vertices then lie `radius·(factor − 1)` out.
pub fn circumscribe_factor(rings: u32, segments: u32) -> f64 {
    let (half, seg) = (rings.max(2) as f64, segments.max(3) as f64);
    1.001 / ((std::f64::consts::PI / seg).cos() * (std::f64::consts::PI / (4.0 * half)).cos())
}

/// Area-weighted vertex normals of a triangle mesh.
pub fn vertex_normals(positions: &[DVec3], triangles: &[[u32; 3]], out: &mut Vec<DVec3>) {
    vertex_normal_sums(positions, triangles, out);
    normalize_each(out);
}

/// Unit length each (zero stays zero).
pub fn normalize_each(v: &mut [DVec3]) {
    for n in v.iter_mut() {
        *n = n.normalize_or_zero();
    }
}

/// Per vertex, the sum of its triangles' area-weighted normals (twice the area, unnormalised).
pub fn vertex_normal_sums(positions: &[DVec3], triangles: &[[u32; 3]], out: &mut Vec<DVec3>) {
    out.clear();
    out.resize(positions.len(), DVec3::ZERO);
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let n = (b - a).cross(c - a);
        for &i in t {
            out[i as usize] += n;
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: DVec3,
    pub max: DVec3,
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb { min: DVec3::splat(f64::INFINITY), max: DVec3::splat(f64::NEG_INFINITY) };

    pub fn grow(&mut self, p: DVec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb { min: self.min.min(o.min), max: self.max.max(o.max) }
    }
    pub fn center(&self) -> DVec3 {
        (self.min + self.max) * 0.5
    }
    /// Distance along the ray to entering the box, if within [0, t_max].
    fn ray_enter(&self, o: DVec3, inv_d: DVec3, t_max: f64) -> Option<f64> {
        let t0 = (self.min - o) * inv_d;
        let t1 = (self.max - o) * inv_d;
        let tmin = t0.min(t1).max_element().max(0.0);
        let tmax = t0.max(t1).min_element().min(t_max);
        (tmin <= tmax).then_some(tmin)
    }
    pub fn contains(&self, p: DVec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
    fn distance_sq(&self, p: DVec3) -> f64 {
        let d = (self.min - p).max(p - self.max).max(DVec3::ZERO);
        d.length_squared()
    }
}

/// A node of the flat BVH: leaves hold `count` primitives from `first`.
#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: Aabb,
    /// Leaf: first primitive in `order`. Inner: index of the left child (right = left + 1).
    first: u32,
    /// Number of primitives (0 for an inner node).
    count: u32,
}

/// Bounding volume hierarchy over triangles, built by median split, refittable
/// when the vertices move but the topology does not.
#[derive(Debug, Clone, Default)]
pub struct Bvh {
    nodes: Vec<Node>,
    /// Triangle indices in leaf order.
    order: Vec<u32>,
    /// Parent of every node, for refitting bottom-up.
    parents: Vec<u32>,
}

const LEAF_SIZE: usize = 4;

fn tri_bounds(p: &[DVec3], t: [u32; 3]) -> Aabb {
    let mut b = Aabb::EMPTY;
    for i in t {
        b.grow(p[i as usize]);
    }
    b
}

impl Bvh {
    pub fn build(positions: &[DVec3], triangles: &[[u32; 3]]) -> Self {
        let mut bvh = Bvh { nodes: Vec::new(), order: (0..triangles.len() as u32).collect(), parents: Vec::new() };
        if triangles.is_empty() {
            return bvh;
        }
        let centroids: Vec<DVec3> = triangles.iter().map(|t| tri_bounds(positions, *t).center()).collect();
        bvh.nodes.push(Node { bounds: Aabb::EMPTY, first: 0, count: triangles.len() as u32 });
        bvh.parents.push(u32::MAX);
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let Node { first, count, .. } = bvh.nodes[ni];
            let (lo, hi) = (first as usize, (first + count) as usize);
            let mut cb = Aabb::EMPTY;
            for &t in &bvh.order[lo..hi] {
                cb.grow(centroids[t as usize]);
            }
            if hi - lo <= LEAF_SIZE {
                continue;
            }
            let ext = cb.max - cb.min;
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let mid = (lo + hi) / 2;
            bvh.order[lo..hi].select_nth_unstable_by(mid - lo, |a, b| centroids[*a as usize][axis].total_cmp(&centroids[*b as usize][axis]));
            let left = bvh.nodes.len();
            bvh.nodes.push(Node { bounds: Aabb::EMPTY, first: lo as u32, count: (mid - lo) as u32 });
            bvh.nodes.push(Node { bounds: Aabb::EMPTY, first: mid as u32, count: (hi - mid) as u32 });
            bvh.parents.push(ni as u32);
            bvh.parents.push(ni as u32);
            bvh.nodes[ni].first = left as u32;
            bvh.nodes[ni].count = 0;
            stack.push(left);
            stack.push(left + 1);
        }
        bvh.refit(positions, triangles);
        bvh
    }

    /// Recomputes every node's bounds for moved vertices (children are stored after parents).
    pub fn refit(&mut self, positions: &[DVec3], triangles: &[[u32; 3]]) {
        for ni in (0..self.nodes.len()).rev() {
            let n = self.nodes[ni];
            let b = if n.count > 0 {
                let mut b = Aabb::EMPTY;
                for &t in &self.order[n.first as usize..(n.first + n.count) as usize] {
                    b = b.union(&tri_bounds(positions, triangles[t as usize]));
                }
                b
            } else {
                self.nodes[n.first as usize].bounds.union(&self.nodes[n.first as usize + 1].bounds)
            };
            self.nodes[ni].bounds = b;
        }
    }

    /// `refit` for triangles moving from `from` to `to` over a step: each
    /// leaf's box holds its triangles at both ends, grown by `pad` (m).
    pub fn refit_swept(&mut self, from: &[DVec3], to: &[DVec3], triangles: &[[u32; 3]], pad: f64) {
        for ni in (0..self.nodes.len()).rev() {
            let n = self.nodes[ni];
            let b = if n.count > 0 {
                let mut b = Aabb::EMPTY;
                for &t in &self.order[n.first as usize..(n.first + n.count) as usize] {
                    b = b.union(&tri_bounds(from, triangles[t as usize])).union(&tri_bounds(to, triangles[t as usize]));
                }
                Aabb { min: b.min - DVec3::splat(pad), max: b.max + DVec3::splat(pad) }
            } else {
                self.nodes[n.first as usize].bounds.union(&self.nodes[n.first as usize + 1].bounds)
            };
            self.nodes[ni].bounds = b;
        }
    }

    pub fn bounds(&self) -> Aabb {
        self.nodes.first().map(|n| n.bounds).unwrap_or(Aabb::EMPTY)
    }

    /// Nearest hit of the ray o + t d, 0 <= t <= t_max, skipping triangles for
    /// which `skip` is true. Returns (t, triangle).
    pub fn ray_cast(&self, positions: &[DVec3], triangles: &[[u32; 3]], o: DVec3, d: DVec3, t_max: f64, skip: impl Fn(u32) -> bool) -> Option<(f64, u32)> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv_d = DVec3::ONE / d;
        let mut best: Option<(f64, u32)> = None;
        let mut stack = [0u32; 64];
        let mut overflow: Vec<u32> = Vec::new();
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let n = self.nodes[stack[sp] as usize];
            let limit = best.map_or(t_max, |b| b.0);
            if n.bounds.ray_enter(o, inv_d, limit).is_none() {
                continue;
            }
            if n.count > 0 {
                for &t in &self.order[n.first as usize..(n.first + n.count) as usize] {
                    if skip(t) {
                        continue;
                    }
                    let [a, b, c] = triangles[t as usize].map(|i| positions[i as usize]);
                    if let Some(th) = ray_triangle(o, d, a, b, c) {
                        if th <= best.map_or(t_max, |b| b.0) {
                            best = Some((th, t));
                        }
                    }
                }
            } else if sp + 2 <= stack.len() {
                stack[sp] = n.first;
                stack[sp + 1] = n.first + 1;
                sp += 2;
            } else {
                // Deeper than the fixed stack: spill, never drop a subtree.
                overflow.push(n.first);
                overflow.push(n.first + 1);
            }
            if sp == 0 {
                if let Some(next) = overflow.pop() {
                    stack[0] = next;
                    sp = 1;
                }
            }
        }
        best
    }

    /// Every hit of the ray o + t d, t >= 0, in one traversal: (t, triangle), unordered.
    pub fn ray_hits(&self, positions: &[DVec3], triangles: &[[u32; 3]], o: DVec3, d: DVec3, out: &mut Vec<(f64, u32)>) {
        out.clear();
        if self.nodes.is_empty() {
            return;
        }
        let inv_d = DVec3::ONE / d;
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        stack.push(0);
        while let Some(ni) = stack.pop() {
            let n = self.nodes[ni as usize];
            if n.bounds.ray_enter(o, inv_d, f64::INFINITY).is_none() {
                continue;
            }
            if n.count > 0 {
                for &t in &self.order[n.first as usize..(n.first + n.count) as usize] {
                    let [a, b, c] = triangles[t as usize].map(|i| positions[i as usize]);
                    if let Some(th) = ray_triangle(o, d, a, b, c) {
                        out.push((th, t));
                    }
                }
            } else {
                stack.push(n.first);
                stack.push(n.first + 1);
            }
        }
    }

    /// Closest point on the mesh to p: (point, triangle, squared distance).
    pub fn closest_point(&self, positions: &[DVec3], triangles: &[[u32; 3]], p: DVec3) -> Option<(DVec3, u32, f64)> {
        self.closest_point_where(positions, triangles, p, f64::INFINITY, |_| true)
    }

    /// Closest point on the mesh to p, starting from triangle `hint` (last
    /// step's answer for a moving point): its distance bounds the search from
    /// the start, so few nodes are visited. The same answer as without.
    pub fn closest_point_hinted(&self, positions: &[DVec3], triangles: &[[u32; 3]], p: DVec3, hint: u32) -> Option<(DVec3, u32, f64)> {
        self.closest_point_within(positions, triangles, p, f64::INFINITY, hint)
    }

    /// Closest point within `radius` of p, starting from triangle `hint`;
    /// `None` when no triangle is that near.
    pub fn closest_point_within(&self, positions: &[DVec3], triangles: &[[u32; 3]], p: DVec3, radius: f64, hint: u32) -> Option<(DVec3, u32, f64)> {
        let hinted = triangles.get(hint as usize).map(|tri| {
            let [a, b, c] = tri.map(|i| positions[i as usize]);
            let q = closest_point_triangle(p, a, b, c);
            (q, hint, (q - p).length_squared())
        });
        let bound = hinted.map_or(radius, |h| h.2.sqrt().min(radius));
        let found = self.closest_point_where(positions, triangles, p, bound * (1.0 + 1e-12) + 1e-15, |_| true);
        match (found, hinted) {
            (Some(f), Some(h)) if f.2 >= h.2 => Some(h),
            (Some(f), _) => Some(f),
            (None, Some(h)) if h.2 <= radius * radius => Some(h),
            _ => None,
        }
    }

    /// Closest point on the triangles for which `keep` holds, within
    /// `max_distance` of p: (point, triangle, squared distance).
    pub fn closest_point_where(
        &self,
        positions: &[DVec3],
        triangles: &[[u32; 3]],
        p: DVec3,
        max_distance: f64,
        keep: impl Fn(u32) -> bool,
    ) -> Option<(DVec3, u32, f64)> {
        if self.nodes.is_empty() {
            return None;
        }
        let limit = max_distance * max_distance;
        let mut best: Option<(DVec3, u32, f64)> = None;
        let mut stack = vec![0u32];
        while let Some(ni) = stack.pop() {
            let n = self.nodes[ni as usize];
            if n.bounds.distance_sq(p) > best.map_or(limit, |b| b.2) {
                continue;
            }
            if n.count > 0 {
                for &t in &self.order[n.first as usize..(n.first + n.count) as usize] {
                    if !keep(t) {
                        continue;
                    }
                    let [a, b, c] = triangles[t as usize].map(|i| positions[i as usize]);
                    let q = closest_point_triangle(p, a, b, c);
                    let d2 = (q - p).length_squared();
                    if d2 < best.map_or(limit, |b| b.2) {
                        best = Some((q, t, d2));
                    }
                }
            } else {
                let (l, r) = (n.first, n.first + 1);
                let (dl, dr) = (self.nodes[l as usize].bounds.distance_sq(p), self.nodes[r as usize].bounds.distance_sq(p));
                // Visit the nearer child first (pushed last).
                if dl < dr {
                    stack.push(r);
                    stack.push(l);
                } else {
                    stack.push(l);
                    stack.push(r);
                }
            }
        }
        best
    }

    /// Triangles whose bounds overlap `b`.
    pub fn overlapping(&self, b: &Aabb, out: &mut Vec<u32>) {
        out.clear();
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = vec![0u32];
        while let Some(ni) = stack.pop() {
            let n = self.nodes[ni as usize];
            let nb = n.bounds;
            if nb.min.cmpgt(b.max).any() || nb.max.cmplt(b.min).any() {
                continue;
            }
            if n.count > 0 {
                out.extend_from_slice(&self.order[n.first as usize..(n.first + n.count) as usize]);
            } else {
                stack.push(n.first);
                stack.push(n.first + 1);
            }
        }
    }
}

/// Möller–Trumbore: distance t >= 0 along d (d need not be unit) to triangle abc.
pub fn ray_triangle(o: DVec3, d: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Option<f64> {
    let e1 = b - a;
    let e2 = c - a;
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-18 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t >= 0.0).then_some(t)
}

/// Closest point on triangle abc to p (Ericson, Real-Time Collision Detection 5.1.5).
pub fn closest_point_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    closest_point_triangle_feature(p, a, b, c).0
}

/// Which part of a triangle (a, b, c) a closest point lies on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feature {
    /// Corner 0, 1 or 2.
    Vertex(u8),
    /// Edge between corners (i, j), i < j.
    Edge(u8, u8),
    Face,
}

/// Closest point of a triangle to p and the feature it lies on (Ericson,
/// Real-Time Collision Detection, 5.1.5).
pub fn closest_point_triangle_feature(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> (DVec3, Feature) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, Feature::Vertex(0));
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, Feature::Vertex(1));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return (a + ab * (d1 / (d1 - d3)), Feature::Edge(0, 1));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, Feature::Vertex(2));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return (a + ac * (d2 / (d2 - d6)), Feature::Edge(0, 2));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return (b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))), Feature::Edge(1, 2));
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (a + ab * v + ac * w, Feature::Face)
}

/// Whether segment p→q crosses triangle abc (strictly inside the segment).
pub fn segment_crosses_triangle(p: DVec3, q: DVec3, a: DVec3, b: DVec3, c: DVec3) -> bool {
    ray_triangle(p, q - p, a, b, c).is_some_and(|t| t > 1e-9 && t < 1.0 - 1e-9)
}

/// Robust inside test for a closed mesh: majority vote of ray parity along
/// three fixed, non-axis-aligned directions (a ray grazing an edge can
/// double-count; three votes outvote one such ray).
pub fn inside_closed_mesh(bvh: &Bvh, positions: &[DVec3], triangles: &[[u32; 3]], p: DVec3) -> bool {
    inside_closed_parts(bvh, positions, triangles, &[], p).is_some()
}

/// Which closed part of a mesh (parts starting at `part_starts`, as in
/// [`TriMesh`]) contains p, if any: each part's crossings are counted
/// separately along three rays, so overlapping parts do not cancel out.
pub fn inside_closed_parts(bvh: &Bvh, positions: &[DVec3], triangles: &[[u32; 3]], part_starts: &[u32], p: DVec3) -> Option<usize> {
    if !bvh.bounds().contains(p) {
        return None;
    }
    // Deliberately a little off the diagonals and axes, not 1/sqrt(2) etc.
    #[allow(clippy::approx_constant)]
    const DIRS: [[f64; 3]; 3] = [[0.5773, 0.5774, 0.5772], [-0.7071, 0.0012, 0.7071], [0.0013, -0.8944, 0.4472]];
    let parts = part_starts.len() + 1;
    let mut votes = vec![0u8; parts];
    let mut counts = vec![0u32; parts];
    let mut hits = Vec::new();
    for d in DIRS {
        let d = DVec3::from(d);
        counts.iter_mut().for_each(|c| *c = 0);
        // All crossings in one traversal; hits within 1e-9 m of the last one
        // counted are one crossing (a ray through a shared edge or vertex).
        bvh.ray_hits(positions, triangles, p, d, &mut hits);
        hits.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut last = f64::NEG_INFINITY;
        for &(t, tri) in &hits {
            if t - last > 1e-9 {
                counts[part_starts.partition_point(|&s| s <= tri)] += 1;
                last = t;
            }
        }
        for (v, c) in votes.iter_mut().zip(&counts) {
            *v += (c % 2) as u8;
        }
    }
    votes.iter().position(|&v| v >= 2)
}

/// Angle-weighted pseudonormals of a closed, manifold triangle mesh
/// (Bærentzen and Aanæs 2005): the sign of (p − q)·n at the closest point q,
/// with n the pseudonormal of the feature q lies on, says inside or outside
/// exactly, with no ray cast. Vertices at the same position (to 1 nm) are
/// welded first (OBJ files split them by normal and texture coordinate).
///
/// Only the topology is kept (shared, so a moving body's every pose has it
/// for free): a query makes the normal of the one feature it needs from the
/// positions it is given, summing its faces in triangle order as a whole
/// recomputation would (the same bits). A skinned body's judge asks a few
/// hundred features a step, not all 13,380 vertices' angles.
#[derive(Debug, Clone)]
pub struct PseudoNormals {
    topology: Arc<PseudoTopology>,
}

#[derive(Debug)]
struct PseudoTopology {
    /// Welded index of each mesh vertex.
    weld: Vec<u32>,
    /// Per triangle, the index of its edge k (corners k, k + 1) in
    /// `edge_faces`; u32::MAX for a degenerate triangle.
    triangle_edges: Vec<[u32; 3]>,
    /// Per edge, its two triangles in ascending order.
    edge_faces: Vec<[u32; 2]>,
    /// Per welded vertex, its non-degenerate triangles in ascending order
    /// (`vertex_faces[vertex_starts[w]..vertex_starts[w + 1]]`).
    vertex_starts: Vec<u32>,
    vertex_faces: Vec<u32>,
}

impl PseudoNormals {
    /// `None` when the mesh is not closed and manifold (an edge not shared by
    /// exactly two triangles): the parity test is the fallback then.
    pub fn new(positions: &[DVec3], triangles: &[[u32; 3]]) -> Option<Self> {
        // Welded on a 1 nm grid: a tessellated pole's vertices differ by
        // rounding (sin π ≠ 0), which would leave a hole of 1e-17 m.
        let mut ids: std::collections::HashMap<[i64; 3], u32> = std::collections::HashMap::new();
        let weld: Vec<u32> = positions
            .iter()
            .map(|p| {
                let n = ids.len() as u32;
                let key = (*p * 1e9).round().as_i64vec3().to_array();
                *ids.entry(key).or_insert(n)
            })
            .collect();
        let mut edge_ids: std::collections::HashMap<(u32, u32), u32> = std::collections::HashMap::new();
        let mut edge_faces: Vec<Vec<u32>> = Vec::new();
        let mut triangle_edges = Vec::with_capacity(triangles.len());
        let mut faces_of: Vec<Vec<u32>> = vec![Vec::new(); ids.len()];
        for (ti, t) in triangles.iter().enumerate() {
            let w = t.map(|i| weld[i as usize]);
            if w[0] == w[1] || w[1] == w[2] || w[0] == w[2] {
                // A degenerate triangle (a tessellated pole): no surface of its own.
                triangle_edges.push([u32::MAX; 3]);
                continue;
            }
            for &v in &w {
                faces_of[v as usize].push(ti as u32);
            }
            triangle_edges.push([0, 1, 2].map(|k| {
                let (i, j) = (w[k], w[(k + 1) % 3]);
                let e = *edge_ids.entry((i.min(j), i.max(j))).or_insert_with(|| {
                    edge_faces.push(Vec::new());
                    (edge_faces.len() - 1) as u32
                });
                edge_faces[e as usize].push(ti as u32);
                e
            }));
        }
        if edge_faces.iter().any(|f| f.len() != 2) {
            return None;
        }
        let mut vertex_starts = Vec::with_capacity(faces_of.len() + 1);
        let mut vertex_faces = Vec::new();
        for f in &faces_of {
            vertex_starts.push(vertex_faces.len() as u32);
            vertex_faces.extend_from_slice(f);
        }
        vertex_starts.push(vertex_faces.len() as u32);
        let edge_faces = edge_faces.into_iter().map(|f| [f[0], f[1]]).collect();
        Some(Self { topology: Arc::new(PseudoTopology { weld, triangle_edges, edge_faces, vertex_starts, vertex_faces }) })
    }

    /// Triangle t's unit normal at `positions`.
    fn face(positions: &[DVec3], triangles: &[[u32; 3]], t: u32) -> DVec3 {
        let [a, b, c] = triangles[t as usize].map(|i| positions[i as usize]);
        (b - a).cross(c - a).normalize_or_zero()
    }

    /// Welded vertex w's pseudonormal: its faces' normals weighted by their
    /// angles at it.
    fn vertex(&self, positions: &[DVec3], triangles: &[[u32; 3]], w: u32) -> DVec3 {
        let tp = &self.topology;
        let faces = &tp.vertex_faces[tp.vertex_starts[w as usize] as usize..tp.vertex_starts[w as usize + 1] as usize];
        let mut sum = DVec3::ZERO;
        for &t in faces {
            let tri = triangles[t as usize];
            let corners = tri.map(|i| positions[i as usize]);
            let n = Self::face(positions, triangles, t);
            for k in 0..3 {
                if tp.weld[tri[k] as usize] == w {
                    let angle = (corners[(k + 1) % 3] - corners[k]).angle_between(corners[(k + 2) % 3] - corners[k]);
                    if angle.is_finite() {
                        sum += n * angle;
                    }
                }
            }
        }
        sum
    }

    /// Whether p is inside, given its closest point on triangle t (at
    /// `positions`); `None` for a degenerate triangle (the caller falls
    /// back to the parity test).
    pub fn inside(&self, positions: &[DVec3], triangles: &[[u32; 3]], t: u32, p: DVec3) -> Option<bool> {
        let tp = &self.topology;
        let tri = triangles[t as usize];
        let [a, b, c] = tri.map(|i| positions[i as usize]);
        let (q, feature) = closest_point_triangle_feature(p, a, b, c);
        let edges = tp.triangle_edges[t as usize];
        if edges[0] == u32::MAX {
            return None;
        }
        let n = match feature {
            Feature::Face => Self::face(positions, triangles, t),
            Feature::Vertex(k) => self.vertex(positions, triangles, tp.weld[tri[k as usize] as usize]),
            Feature::Edge(i, j) => {
                // Edge k joins corners k and k + 1.
                let k = match (i.min(j), i.max(j)) {
                    (0, 1) => 0,
                    (1, 2) => 1,
                    _ => 2,
                };
                let [f0, f1] = tp.edge_faces[edges[k] as usize];
                DVec3::ZERO + Self::face(positions, triangles, f0) + Self::face(positions, triangles, f1)
            }
        };
        Some((p - q).dot(n) < 0.0)
    }
}
