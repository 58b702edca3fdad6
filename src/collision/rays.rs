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
                    let n = scene.body_face_normals[tri as usize];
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
