//! Cloth-cloth contact by proximity (issue 46; `[collision] self_contact =
//! "proximity"`), after Bridson, Fedkiw & Anderson 2002, "Robust treatment
//! of collisions, contact and friction for cloth animation": every
//! vertex-triangle and edge-edge pair of the cloth nearer than its
//! thickness at the start of the step gets a velocity-level repulsion (the
//! approach stopped, a tenth of the overlap pushed apart a step) with
//! Coulomb friction; then what the step's motion still carries through is
//! caught by a continuous test over the step (coplanarity times of the
//! linear motion) and stopped by an inelastic impulse, a few sweeps.
//!
//! It acts on the step's motion: `x0` where the step started, `x` where it
//! ends (after the body's response), `v` the end velocities. A change Δu of
//! a vertex's step velocity moves x by Δu dt and v by Δu. A vertex's own
//! triangles and edges, and those of the vertices welded to it (closed or
//! open seams: sewn, the same point), are not contacts.

use super::untangle::{tangled_vertices, Cut};
use crate::geometry::{barycentric, closest_point_triangle, segment_crosses_triangle, Aabb, Bvh};
use crate::model::Model;
use glam::DVec3;

/// Continuous-test sweeps at most a step (each over every candidate pair).
const CCD_SWEEPS: usize = 8;
/// Share of the overlap (thickness − distance) a repulsion pushes apart per step.
const REPULSION_SHARE: f64 = 0.1;
/// The fastest a tangled vertex is sent back through the cloth, m/s.
pub const UNTANGLE_SPEED: f64 = 0.5;

/// What one step's cloth-cloth contact did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, schemars::JsonSchema)]
pub struct SelfContactCounts {
    /// Vertex-triangle and edge-edge pairs within the thickness that got a repulsion.
    pub repulsions: usize,
    /// Pairs the continuous test caught crossing during the step (every sweep summed).
    pub impacts: usize,
    /// Pairs still crossing during the step after the last sweep (not caught).
    pub unresolved: usize,
    /// Vertices found on the wrong side of a crossing at the step's start
    /// and sent back (src/collision/untangle.rs).
    pub untangled: usize,
}

/// The cloth's contact pairs' scratch: its triangles' BVH (refit to each
/// step's swept boxes) and each vertex's weld root.
#[derive(Debug, Default)]
pub struct SelfContact {
    bvh: Option<Bvh>,
    /// Every triangle side once, as (low, high) vertex.
    edges: Vec<[u32; 2]>,
    /// Triangles of each side: sides of triangle t at 3t..3t+3 of `tri_edges`.
    tri_edges: Vec<u32>,
    candidates: Vec<u32>,
    /// This step's candidate pairs.
    pairs: Vec<Pair>,
    /// Edges through triangles at the step's start.
    cuts: Vec<Cut>,
    /// Step velocities (x − x0) / dt, changed by the impulses.
    u: Vec<DVec3>,
}

/// One contact between a point of the cloth and another: four vertices and
/// their weights (point: +1 on the first, the other side's barycentric
/// weights negated), so that the relative position is Σ w_k x_k.
#[derive(Debug, Clone, Copy)]
struct Pair {
    v: [u32; 4],
    w: [f64; 4],
    /// Vertex v[0] against triangle v[1..]; else edge v[0]v[1] against edge v[2]v[3].
    vertex_triangle: bool,
}

impl Pair {
    fn vertex_triangle(v: [u32; 4], w: [f64; 3]) -> Self {
        Pair { v, w: [1.0, -w[0], -w[1], -w[2]], vertex_triangle: true }
    }

    fn edge_edge(v: [u32; 4], s: f64, r: f64) -> Self {
        Pair { v, w: [1.0 - s, s, -(1.0 - r), -r], vertex_triangle: false }
    }

    /// Σ w_k p[v_k]: the relative position (or velocity) of the pair's two points.
    fn relative(&self, p: &[DVec3]) -> DVec3 {
        (0..4).map(|k| p[self.v[k] as usize] * self.w[k]).sum()
    }

    /// The same of the pair's own four values (p[k] for vertex v[k]).
    fn relative_of(&self, p: &[DVec3; 4]) -> DVec3 {
        (0..4).map(|k| p[k] * self.w[k]).sum()
    }

    /// Changes the pair's relative velocity along `n` by `dv` (m/s), each
    /// vertex by its inverse mass and weight; false where every vertex is pinned.
    fn apply(&self, model: &Model, n: DVec3, dv: f64, u: &mut [DVec3]) -> bool {
        let denom: f64 = (0..4).map(|k| self.w[k] * self.w[k] * model.inv_mass[self.v[k] as usize]).sum();
        if denom <= 0.0 {
            return false;
        }
        let j = dv / denom;
        for k in 0..4 {
            u[self.v[k] as usize] += n * (j * self.w[k] * model.inv_mass[self.v[k] as usize]);
        }
        true
    }
}

impl SelfContact {
    /// Repulsion within `thickness` (m) at the step's start, then the
    /// continuous test over the step; `friction`: Coulomb's coefficient.
    pub fn respond(&mut self, model: &Model, x0: &[DVec3], x: &mut [DVec3], v: &mut [DVec3], dt: f64, thickness: f64, friction: f64) -> SelfContactCounts {
        let mut counts = SelfContactCounts::default();
        if model.triangles.is_empty() || dt <= 0.0 {
            return counts;
        }
        self.prepare(model, x0);
        self.u.clear();
        self.u.extend(x.iter().zip(x0).map(|(a, b)| (*a - *b) / dt));
        let before = self.u.clone();
        // The pairs the step may bring within the thickness, gathered once
        // on the step's motion as the body's response left it.
        self.refit(model, x0, dt);
        self.gather_pairs(model, x0, dt, thickness);
        counts.untangled = self.untangle(model, x0, dt, thickness);
        counts.repulsions = self.repel(model, x0, dt, thickness, friction);
        counts.unresolved = usize::MAX;
        for _ in 0..CCD_SWEEPS {
            let caught = self.sweep_impacts(model, x0, dt, true);
            counts.impacts += caught;
            if caught == 0 {
                counts.unresolved = 0;
                break;
            }
        }
        if counts.unresolved == usize::MAX {
            counts.unresolved = self.sweep_impacts(model, x0, dt, false);
        }
        for i in 0..x.len() {
            let du = self.u[i] - before[i];
            x[i] += du * dt;
            v[i] += du;
        }
        counts
    }

    fn prepare(&mut self, model: &Model, x0: &[DVec3]) {
        if self.bvh.is_some() {
            return;
        }
        self.bvh = Some(Bvh::build(x0, &model.triangles));
        let mut index = std::collections::HashMap::new();
        for t in &model.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let key = [a.min(b), a.max(b)];
                let next = self.edges.len() as u32;
                let e = *index.entry(key).or_insert_with(|| {
                    self.edges.push(key);
                    next
                });
                self.tri_edges.push(e);
            }
        }
    }

    /// The BVH's boxes: each triangle over its start and its end of the step.
    fn refit(&mut self, model: &Model, x0: &[DVec3], dt: f64) {
        let end: Vec<DVec3> = x0.iter().zip(&self.u).map(|(p, u)| *p + *u * dt).collect();
        if let Some(b) = self.bvh.as_mut() {
            b.refit_swept(x0, &end, &model.triangles, 0.0);
        }
    }

    /// Whether vertex `a` is `b` or sewn to it.
    fn same_point(model: &Model, a: u32, b: u32) -> bool {
        a == b || {
            let r = model.weld_root(a);
            r != u32::MAX && r == model.weld_root(b)
        }
    }

    /// Every vertex-triangle and edge-edge pair whose boxes over the step
    /// come within `pad`, weighted at their nearest points at the start.
    fn gather_pairs(&mut self, model: &Model, x0: &[DVec3], dt: f64, pad: f64) {
        let mut pairs = std::mem::take(&mut self.pairs);
        pairs.clear();
        self.cuts.clear();
        let mut each = |p: Pair| pairs.push(p);
        let Some(bvh) = self.bvh.take() else { return };
        let mut candidates = std::mem::take(&mut self.candidates);
        // Each vertex's box over the step; an element's, its vertices'.
        let boxes: Vec<Aabb> = x0.iter().zip(&self.u).map(|(p, u)| Aabb { min: p.min(*p + *u * dt), max: p.max(*p + *u * dt) }).collect();
        let union = |vs: &[u32]| vs.iter().fold(Aabb::EMPTY, |b, &i| b.union(&boxes[i as usize]));
        let grown = |b: Aabb| Aabb { min: b.min - DVec3::splat(pad), max: b.max + DVec3::splat(pad) };
        let apart = |a: &Aabb, b: &Aabb| a.min.cmpgt(b.max).any() || a.max.cmplt(b.min).any();
        for p in 0..x0.len() as u32 {
            let query = grown(boxes[p as usize]);
            bvh.overlapping(&query, &mut candidates);
            for &t in &candidates {
                let tri = model.triangles[t as usize];
                if apart(&query, &union(&tri)) || tri.iter().any(|&k| Self::same_point(model, p, k)) {
                    continue;
                }
                let w = closest_on_triangle(x0[p as usize], tri.map(|k| x0[k as usize]));
                each(Pair::vertex_triangle([p, tri[0], tri[1], tri[2]], w));
            }
        }
        let mut seen: Vec<u32> = Vec::new();
        for e in 0..self.edges.len() {
            let [a, b] = self.edges[e];
            let query = grown(union(&[a, b]));
            bvh.overlapping(&query, &mut candidates);
            seen.clear();
            for &t in &candidates {
                let tri = model.triangles[t as usize];
                if !tri.iter().any(|&k| Self::same_point(model, a, k) || Self::same_point(model, b, k)) {
                    let [p, q, r] = tri.map(|k| x0[k as usize]);
                    if segment_crosses_triangle(x0[a as usize], x0[b as usize], p, q, r) {
                        self.cuts.push(Cut { edge: [a, b], triangle: tri });
                    }
                }
                for &f in &self.tri_edges[3 * t as usize..3 * t as usize + 3] {
                    // Each unordered pair once: the lower-indexed edge asks.
                    if f as usize <= e || seen.contains(&f) {
                        continue;
                    }
                    seen.push(f);
                    let [c, d] = self.edges[f as usize];
                    if apart(&query, &union(&[c, d])) || [c, d].iter().any(|&k| Self::same_point(model, a, k) || Self::same_point(model, b, k)) {
                        continue;
                    }
                    let (s, r) = closest_on_segments(x0[a as usize], x0[b as usize], x0[c as usize], x0[d as usize]);
                    each(Pair::edge_edge([a, b, c, d], s, r));
                }
            }
        }
        self.candidates = candidates;
        self.bvh = Some(bvh);
        self.pairs = pairs;
    }

    /// Sends each vertex a crossing left on the wrong side back through the
    /// nearest pierced triangle, to `h` beyond its plane, at
    /// UNTANGLE_SPEED at most, and leaves its pairs out of this step's
    /// contact (they would hold it where it is); how many it sent.
    fn untangle(&mut self, model: &Model, x0: &[DVec3], dt: f64, h: f64) -> usize {
        let tangled = tangled_vertices(model, &self.edges, &self.cuts, x0);
        if tangled.is_empty() {
            return 0;
        }
        let mut exempt = vec![false; x0.len()];
        for t in &tangled {
            let v = t.vertex as usize;
            exempt[v] = true;
            let need = h - (x0[v] - t.point).dot(t.normal);
            let target = (need / dt).min(UNTANGLE_SPEED);
            let along = self.u[v].dot(t.normal);
            if model.inv_mass[v] > 0.0 && need > 0.0 && along < target {
                self.u[v] += t.normal * (target - along);
            }
        }
        self.pairs.retain(|p| p.v.iter().all(|&k| !exempt[k as usize]));
        tangled.len()
    }

    /// The proximity pass: pairs nearer than `h` at the start, approaching
    /// faster than the repulsion's push, get it; the tangential relative
    /// velocity loses up to `friction` times the normal change.
    fn repel(&mut self, model: &Model, x0: &[DVec3], dt: f64, h: f64, friction: f64) -> usize {
        let (mut count, u) = (0, &mut self.u);
        for pair in &self.pairs {
            let gap = pair.relative(x0);
            let d = gap.length();
            if d >= h || d <= 0.0 {
                continue;
            }
            let n = gap / d;
            let rel = pair.relative(u);
            let vn = rel.dot(n);
            let target = REPULSION_SHARE * (h - d) / dt;
            if vn >= target {
                continue;
            }
            let dvn = target - vn;
            if !pair.apply(model, n, dvn, u) {
                continue;
            }
            count += 1;
            let tangential = rel - n * vn;
            let speed = tangential.length();
            if friction > 0.0 && speed > 0.0 {
                let slow = (friction * dvn).min(speed);
                pair.apply(model, tangential / speed, -slow, u);
            }
        }
        count
    }

    /// The continuous test: pairs whose linear motion over the step makes
    /// them meet get their approach along the normal where they meet
    /// stopped (when `stop`); how many met.
    fn sweep_impacts(&mut self, model: &Model, x0: &[DVec3], dt: f64, stop: bool) -> usize {
        let (mut count, u) = (0, &mut self.u);
        for pair in &self.pairs {
            let Some((hit, n)) = impact(pair, x0, u, dt) else { continue };
            count += 1;
            let vn = hit.relative(u).dot(n);
            if stop && vn < 0.0 {
                hit.apply(model, n, -vn, u);
            }
        }
        count
    }
}

/// Where the pair's four vertices, moving linearly by `u dt` from `x0`,
/// first meet during the step (coplanar, the point within the triangle or
/// the two segments' nearest points together): the pair weighted there,
/// and the unit normal there pointing to the first side's start.
fn impact(pair: &Pair, x0: &[DVec3], u: &[DVec3], dt: f64) -> Option<(Pair, DVec3)> {
    let at = |t: f64| -> [DVec3; 4] { pair.v.map(|k| x0[k as usize] + u[k as usize] * (dt * t)) };
    // Coplanarity of the four points: (p1 − p0) · ((p2 − p0) × (p3 − p0)), a cubic in t.
    let volume = |p: [DVec3; 4]| (p[1] - p[0]).dot((p[2] - p[0]).cross(p[3] - p[0]));
    let coeffs = cubic_through([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0].map(|t| volume(at(t))));
    let start = at(0.0);
    let scale = (0..4).map(|k| (u[pair.v[k] as usize] * dt).length() + (start[k] - start[0]).length()).fold(0.0, f64::max);
    let eps = 1e-6 * scale.max(1e-9);
    cubic_roots_in_unit(coeffs).into_iter().find_map(|t| {
        let p = at(t);
        let (hit, gap, normal) = if pair.vertex_triangle {
            let w = closest_on_triangle(p[0], [p[1], p[2], p[3]]);
            let hit = Pair::vertex_triangle(pair.v, w);
            (hit, hit.relative_of(&p), (p[2] - p[1]).cross(p[3] - p[1]))
        } else {
            let (s, r) = closest_on_segments(p[0], p[1], p[2], p[3]);
            let hit = Pair::edge_edge(pair.v, s, r);
            (hit, hit.relative_of(&p), (p[1] - p[0]).cross(p[3] - p[2]))
        };
        if gap.length() > eps {
            return None;
        }
        // Oriented to where the first side started; parallel edges: their start gap.
        let side = hit.relative_of(&start);
        let n = normal.try_normalize().or_else(|| side.try_normalize())?;
        Some((hit, if n.dot(side) < 0.0 { -n } else { n }))
    })
}

/// The cubic's coefficients (constant first) through its values at t = 0, 1/3, 2/3, 1.
fn cubic_through(f: [f64; 4]) -> [f64; 4] {
    // Newton's divided differences on the nodes 0, 1/3, 2/3, 1, expanded.
    let h = 1.0 / 3.0;
    let d1 = [(f[1] - f[0]) / h, (f[2] - f[1]) / h, (f[3] - f[2]) / h];
    let d2 = [(d1[1] - d1[0]) / (2.0 * h), (d1[2] - d1[1]) / (2.0 * h)];
    let d3 = (d2[1] - d2[0]) / (3.0 * h);
    // f(t) = f0 + d1 t + d2 t (t − h) + d3 t (t − h)(t − 2h)
    let (a0, a1, a2, a3) = (f[0], d1[0], d2[0], d3);
    [a0, a1 - a2 * h + a3 * 2.0 * h * h, a2 - a3 * 3.0 * h, a3]
}

/// The cubic's real roots in [0, 1], ascending: its monotone pieces between
/// the derivative's roots, each bisected where its sign changes.
fn cubic_roots_in_unit(c: [f64; 4]) -> Vec<f64> {
    let f = |t: f64| ((c[3] * t + c[2]) * t + c[1]) * t + c[0];
    // No sign change and no extremum inside: no root (most pairs).
    let (f0, f1) = (f(0.0), f(1.0));
    let (qa, qb, qc) = (3.0 * c[3], 2.0 * c[2], c[1]);
    let extremum_inside = |t: f64| t > 0.0 && t < 1.0;
    let disc = qb * qb - 4.0 * qa * qc;
    let may_turn = if qa != 0.0 {
        disc >= 0.0 && [(-qb - disc.max(0.0).sqrt()) / (2.0 * qa), (-qb + disc.max(0.0).sqrt()) / (2.0 * qa)].into_iter().any(extremum_inside)
    } else {
        qb != 0.0 && extremum_inside(-qc / qb)
    };
    if f0 != 0.0 && f1 != 0.0 && f0.signum() == f1.signum() && !may_turn {
        return Vec::new();
    }
    let mut cuts = vec![0.0];
    // f'(t) = 3 c3 t² + 2 c2 t + c1.
    if qa.abs() > 0.0 {
        if disc >= 0.0 {
            let s = disc.sqrt();
            let mut r = [(-qb - s) / (2.0 * qa), (-qb + s) / (2.0 * qa)];
            r.sort_by(f64::total_cmp);
            cuts.extend(r.into_iter().filter(|t| *t > 0.0 && *t < 1.0));
        }
    } else if qb.abs() > 0.0 {
        let t = -qc / qb;
        if t > 0.0 && t < 1.0 {
            cuts.push(t);
        }
    }
    cuts.push(1.0);
    let mut roots = Vec::new();
    for w in cuts.windows(2) {
        let (mut lo, mut hi) = (w[0], w[1]);
        let (flo, fhi) = (f(lo), f(hi));
        if flo == 0.0 {
            roots.push(lo);
            continue;
        }
        if flo.signum() == fhi.signum() {
            continue;
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if f(mid).signum() == flo.signum() {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        roots.push(0.5 * (lo + hi));
    }
    if f(1.0) == 0.0 {
        roots.push(1.0);
    }
    roots
}

/// Barycentric weights of the point of triangle `t` nearest `p`.
pub fn closest_on_triangle(p: DVec3, t: [DVec3; 3]) -> [f64; 3] {
    let [a, b, c] = t;
    barycentric(closest_point_triangle(p, a, b, c), a, b, c).to_array()
}

/// Parameters (s on p0p1, r on q0q1, both in [0, 1]) of the two segments'
/// nearest points (Ericson 5.1.9).
pub fn closest_on_segments(p0: DVec3, p1: DVec3, q0: DVec3, q1: DVec3) -> (f64, f64) {
    let (d1, d2, r) = (p1 - p0, q1 - q0, p0 - q0);
    let (a, e, f) = (d1.dot(d1), d2.dot(d2), d2.dot(r));
    if a <= f64::EPSILON && e <= f64::EPSILON {
        return (0.0, 0.0);
    }
    if a <= f64::EPSILON {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(r);
    if e <= f64::EPSILON {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(d2);
    let denom = a * e - b * b;
    let mut s = if denom > 0.0 { ((b * f - c * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cubic_roots_in_the_unit_interval_are_found_in_order() {
        // (t − 0.2)(t − 0.5)(t − 0.9)
        let f = |t: f64| (t - 0.2) * (t - 0.5) * (t - 0.9);
        let c = cubic_through([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0].map(f));
        let r = cubic_roots_in_unit(c);
        assert_eq!(r.len(), 3, "{r:?}");
        for (got, want) in r.iter().zip([0.2, 0.5, 0.9]) {
            assert!((got - want).abs() < 1e-9, "{r:?}");
        }
        // t² + 1: none.
        assert!(cubic_roots_in_unit([1.0, 0.0, 1.0, 0.0]).is_empty());
    }

    #[test]
    fn nearest_points_on_a_triangle_and_on_two_segments() {
        let t = [DVec3::ZERO, DVec3::X, DVec3::Y];
        let w = closest_on_triangle(DVec3::new(0.25, 0.25, 1.0), t);
        assert!((w[0] - 0.5).abs() < 1e-12 && (w[1] - 0.25).abs() < 1e-12 && (w[2] - 0.25).abs() < 1e-12, "{w:?}");
        let corner = closest_on_triangle(DVec3::new(-1.0, -1.0, 0.0), t);
        assert!((corner[0] - 1.0).abs() < 1e-12 && corner[1].abs() < 1e-12 && corner[2].abs() < 1e-12, "{corner:?}");
        let (s, r) = closest_on_segments(DVec3::new(-1.0, 0.0, 0.0), DVec3::new(1.0, 0.0, 0.0), DVec3::new(0.5, -1.0, 1.0), DVec3::new(0.5, 1.0, 1.0));
        assert!((s - 0.75).abs() < 1e-12 && (r - 0.5).abs() < 1e-12, "{s} {r}");
    }

    /// The edge-edge case no vertex sees: an edge dropped 1 cm in a step
    /// through another crossing it like an X is caught, where they meet,
    /// with the normal towards where the first edge started; moving apart, not.
    #[test]
    fn an_edge_moving_through_another_is_caught_by_the_continuous_test() {
        let x0 = [DVec3::new(-0.01, 0.0, 0.0), DVec3::new(0.01, 0.0, 0.0), DVec3::new(0.0, 0.005, -0.01), DVec3::new(0.0, 0.005, 0.01)];
        let down = [DVec3::ZERO, DVec3::ZERO, DVec3::new(0.0, -1.0, 0.0), DVec3::new(0.0, -1.0, 0.0)];
        let (s, r) = closest_on_segments(x0[0], x0[1], x0[2], x0[3]);
        let pair = Pair::edge_edge([0, 1, 2, 3], s, r);
        let (hit, n) = impact(&pair, &x0, &down, 0.01).expect("caught");
        assert!((n - DVec3::new(0.0, -1.0, 0.0)).length() < 1e-9, "{n}");
        assert!((hit.w[1] - 0.5).abs() < 1e-6 && (hit.w[3] + 0.5).abs() < 1e-6, "{:?}", hit.w);
        let up = down.map(|u| -u);
        assert!(impact(&pair, &x0, &up, 0.01).is_none());
        // Passing beside it (shifted 2 cm along x): coplanar once, but apart.
        let beside = x0.map(|p| if p.y > 0.0 { p + DVec3::new(0.02, 0.0, 0.0) } else { p });
        assert!(impact(&pair, &beside, &down, 0.01).is_none());
    }
}
