//! Ray-casting collision detection (technique 3, and its CPU reference).
//!
//! Every vertex casts a ray along its velocity of the configured length; when
//! it hits nothing, a second ray opposite the cloth normal. Hits on body
//! triangles or on cloth triangles not incident to the vertex go into the
//! XYZW collision buffer (normal of the surface hit, distance).

use super::{Contact, Contacts, RayHitCounts, RayKind, RayRecord};
use crate::geometry::{inside_closed_parts, Bvh, TriMesh};
use crate::model::Model;
use crate::scene::RayLengthMode;
use glam::DVec3;

/// BVHs the rays are traced over (scratch of the technique).
#[derive(Debug, Default)]
pub struct RayScene {
    pub body_bvh: Bvh,
    /// Outward face normals of the body triangles (precomputed per body pose).
    pub body_face_normals: Vec<DVec3>,
    /// Cloth BVH, refit every step when self-collision is on.
    pub cloth_bvh: Option<Bvh>,
}

fn face_normals(mesh: &TriMesh) -> Vec<DVec3> {
    mesh.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            (b - a).cross(c - a).normalize_or_zero()
        })
        .collect()
}

impl RayScene {
    pub fn build_body(&mut self, mesh: &TriMesh) {
        self.body_bvh = Bvh::build(&mesh.positions, &mesh.triangles);
        self.body_face_normals = face_normals(mesh);
    }

    /// Refit for a moved body (same triangles, new positions).
    pub fn refit_body(&mut self, mesh: &TriMesh) {
        self.body_bvh.refit(&mesh.positions, &mesh.triangles);
        self.body_face_normals = face_normals(mesh);
    }

    pub fn update_cloth(&mut self, model: &Model, x: &[DVec3]) {
        match &mut self.cloth_bvh {
            Some(b) => b.refit(x, &model.triangles),
            None => self.cloth_bvh = Some(Bvh::build(x, &model.triangles)),
        }
    }
}

pub use crate::geometry::{barycentric, surface_velocity};

/// Below this distance (m) to its nearest surface point, an inside vertex's
/// direction to that point is too uncertain in f32 (coordinates of ~1 m
/// round by ~1e-7 m) and its recovery takes the face's normal instead.
pub const RECOVERY_DIRECTION_MIN: f64 = 1e-4;

/// The outward normal of the recovery of a vertex at `o` inside the body,
/// whose nearest surface point is `q` on a face of normal `face_normal`: the
/// direction from `o` to `q`. It is the face's normal where `q` is inside a
/// face, and where `q` is on an edge or a corner it is the same whichever
/// face the nearest-point query returned (the f32 and f64 queries tie there
/// and went to different faces: targets 0.36 mm apart on human-walk).
/// The face's normal where `o` is too near `q` for a direction, or where the
/// direction leaves through the face's back (a parity test that said
/// inside for a vertex just outside). Mirrored in kernels/bvh/rays.cuh.
pub fn recovery_normal(o: DVec3, q: DVec3, face_normal: DVec3) -> DVec3 {
    let to_surface = q - o;
    let d = to_surface.length();
    if d < RECOVERY_DIRECTION_MIN || to_surface.dot(face_normal) <= 0.0 {
        return face_normal;
    }
    to_surface / d
}

/// Where the response puts a vertex at `o` whose ray along `d` hit a surface
/// of outward normal `n` at distance `t`. Mirrored for the GPU in kernels/bvh.cuh.
pub fn ray_target(o: DVec3, d: DVec3, t: f64, n: DVec3, offset: f64) -> DVec3 {
    let facing = n.dot(d);
    if facing < 0.0 {
        // Approaching from outside: keep the vertex where it is unless it
        // is nearer the surface than the offset.
        let gap = t * -facing;
        if gap < offset {
            o + n * (offset - gap)
        } else {
            o
        }
    } else {
        // The ray leaves through the surface: the vertex is inside.
        o + d * t + n * offset
    }
}

/// What one ray hit: distance, outward normal, and the surface's velocity.
struct Hit {
    t: f64,
    normal: DVec3,
    surface_velocity: DVec3,
    is_body: bool,
}

/// One ray against body and cloth.
#[allow(clippy::too_many_arguments)]
fn cast(
    model: &Model,
    scene: &RayScene,
    body: &TriMesh,
    body_velocity: Option<&[DVec3]>,
    x: &[DVec3],
    v: &[DVec3],
    vertex: u32,
    o: DVec3,
    d: DVec3,
    len: f64,
) -> Option<Hit> {
    let mut best = scene.body_bvh.ray_cast(&body.positions, &body.triangles, o, d, len, |_| false).map(|(t, tri)| Hit {
        t,
        normal: scene.body_face_normals[tri as usize],
        surface_velocity: body_velocity.map_or(DVec3::ZERO, |bv| surface_velocity(&body.positions, &body.triangles, bv, tri, o + d * t)),
        is_body: true,
    });
    if let Some(cb) = &scene.cloth_bvh {
        let limit = best.as_ref().map_or(len, |b| b.t);
        let tris = &model.triangles;
        // A vertex's own triangles are not an obstacle, nor those of its
        // weld group's members: once sewn they are one point of the garment.
        let root = model.weld_root(vertex);
        let own = |v: u32| v == vertex || (root != u32::MAX && model.weld_root(v) == root);
        if let Some((t, tri)) = cb.ray_cast(x, tris, o, d, limit, |t| tris[t as usize].iter().any(|&v| own(v))) {
            let [a, b, c] = tris[tri as usize].map(|i| x[i as usize]);
            let mut n = (b - a).cross(c - a).normalize_or_zero();
            // A cloth sheet has two sides: the one facing the ray is the surface.
            if n.dot(d) > 0.0 {
                n = -n;
            }
            best = Some(Hit { t, normal: n, surface_velocity: surface_velocity(x, tris, v, tri, o + d * t), is_body: false });
        }
    }
    best
}

/// Casts the two rays of every vertex and fills the collision buffer and contacts.
///
/// A vertex already inside the body (inside test against the body's BVH,
/// part by part) is pushed out to the nearest surface of the part it is in,
/// plus the offset, whatever its rays would hit. Rays are cast along the
/// velocity relative to the body's surface nearest the vertex (within reach
/// of the ray), and each contact carries the velocity of the surface it hit
/// (the body's from `body_velocity`, per body-mesh vertex, m/s; a cloth
/// triangle's from its vertices), so the response acts on relative velocity.
#[allow(clippy::too_many_arguments)]
pub fn detect(
    model: &Model,
    scene: &RayScene,
    body: &TriMesh,
    body_velocity: Option<&[DVec3]>,
    x: &[DVec3],
    v: &[DVec3],
    cloth_normals: &[DVec3],
    contacts: &mut Contacts,
    record_rays: bool,
) {
    let col = &model.collision;
    let dt = model.sim.dt;
    contacts.buffer.clear();
    contacts.buffer.resize(x.len(), [0.0, 0.0, 0.0, -1.0]);
    let has_body = !body.triangles.is_empty();
    let mut counts = RayHitCounts::default();
    for i in 0..x.len() {
        if model.is_pinned(i) {
            continue;
        }
        let o = x[i];
        if has_body {
            if let Some(part) = inside_closed_parts(&scene.body_bvh, &body.positions, &body.triangles, &body.part_starts, o) {
                if let Some((q, tri, d2)) = scene.body_bvh.closest_point_where(&body.positions, &body.triangles, o, f64::INFINITY, |t| body.part_of(t) == part)
                {
                    let n = recovery_normal(o, q, scene.body_face_normals[tri as usize]);
                    contacts.buffer[i] = [n.x, n.y, n.z, d2.sqrt()];
                    let sv = body_velocity.map_or(DVec3::ZERO, |bv| surface_velocity(&body.positions, &body.triangles, bv, tri, q));
                    contacts.body[i] = Some(Contact { normal: n, target: q + n * col.offset, surface_velocity: sv });
                    counts.body += 1;
                    counts.inside += 1;
                    continue;
                }
            }
        }
        let reach = col.ray_length + (v[i].length() + 1.0) * dt;
        let body_here = match body_velocity {
            Some(bv) if has_body => scene
                .body_bvh
                .closest_point_where(&body.positions, &body.triangles, o, reach * 4.0, |_| true)
                .map_or(DVec3::ZERO, |(q, tri, _)| surface_velocity(&body.positions, &body.triangles, bv, tri, q)),
            _ => DVec3::ZERO,
        };
        let relative = v[i] - body_here;
        let speed = relative.length();
        let len = match col.ray_mode {
            RayLengthMode::Fixed => col.ray_length,
            RayLengthMode::Swept => col.ray_length + speed * dt,
        };
        let rays = [(RayKind::Velocity, if speed > 1e-9 { relative / speed } else { DVec3::ZERO }), (RayKind::AntiNormal, -cloth_normals[i])];
        for (kind, d) in rays {
            if d == DVec3::ZERO {
                continue;
            }
            let hit = cast(model, scene, body, body_velocity, x, v, i as u32, o, d, len);
            if record_rays {
                contacts.rays.push(RayRecord { vertex: i as u32, kind, origin: o, direction: d, length: len, hit: hit.as_ref().map(|h| h.t) });
            }
            if let Some(Hit { t, normal: n, surface_velocity, is_body }) = hit {
                contacts.buffer[i] = [n.x, n.y, n.z, t];
                let target = ray_target(o, d, t, n, col.offset);
                let c = Some(Contact { normal: n, target, surface_velocity });
                if is_body {
                    contacts.body[i] = c;
                    counts.body += 1;
                } else {
                    contacts.cloth[i] = c;
                    counts.cloth += 1;
                }
                counts.second_ray += (kind == RayKind::AntiNormal) as usize;
                break;
            }
        }
    }
    contacts.ray_hits = Some(counts);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two faces meeting at the x axis in a shallow valley (each tilted 5°
    /// up from it), a vertex 2 mm below the edge: its nearest point is on
    /// the edge, and its recovery goes straight up whichever face the query
    /// returned, where the faces' own normals are 10° apart.
    #[test]
    fn recovery_at_an_edge_does_not_depend_on_the_face_returned() {
        let tilt = 5f64.to_radians();
        let (left, right) = (DVec3::new(0.0, tilt.cos(), tilt.sin()), DVec3::new(0.0, tilt.cos(), -tilt.sin()));
        let (o, q) = (DVec3::new(0.3, -0.002, 0.0), DVec3::new(0.3, 0.0, 0.0));
        let (a, b) = (recovery_normal(o, q, left), recovery_normal(o, q, right));
        assert!((a - b).length() < 1e-12, "{a} against {b}");
        assert!((a - DVec3::Y).length() < 1e-12, "{a}");
        assert!((left - right).length() > 0.17, "the faces' normals are apart: the case tests something");
    }

    /// Inside a face the direction is the face's normal; too near the
    /// surface, or leaving through the face's back, the face's normal.
    #[test]
    fn recovery_takes_the_face_normal_where_the_direction_says_nothing() {
        let n = DVec3::new(0.0, 0.6, 0.8);
        let q = DVec3::new(1.0, 2.0, 3.0);
        assert!((recovery_normal(q - n * 0.003, q, n) - n).length() < 1e-12);
        assert_eq!(recovery_normal(q - n * 0.5 * RECOVERY_DIRECTION_MIN, q, n), n);
        assert_eq!(recovery_normal(q + n * 0.003, q, n), n);
    }
}
