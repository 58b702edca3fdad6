//! Ray-casting collision detection (technique 3, and its CPU reference).
//!
//! Every vertex casts a ray along its velocity of the configured length; when
//! it hits nothing, a second ray opposite the cloth normal. Hits on body
//! triangles or on cloth triangles not incident to the vertex go into the
//! XYZW collision buffer (normal of the surface hit, distance).

use super::{Contact, Contacts, RayKind, RayRecord};
use crate::geometry::{Bvh, TriMesh};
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

/// One ray against body and cloth: (distance, outward normal of what it hit, is_body).
fn cast(model: &Model, scene: &RayScene, body: &TriMesh, x: &[DVec3], vertex: u32, o: DVec3, d: DVec3, len: f64) -> Option<(f64, DVec3, bool)> {
    let mut best =
        scene.body_bvh.ray_cast(&body.positions, &body.triangles, o, d, len, |_| false).map(|(t, tri)| (t, scene.body_face_normals[tri as usize], true));
    if let Some(cb) = &scene.cloth_bvh {
        let limit = best.map_or(len, |b| b.0);
        let tris = &model.triangles;
        if let Some((t, tri)) = cb.ray_cast(x, tris, o, d, limit, |t| tris[t as usize].contains(&vertex)) {
            let [a, b, c] = tris[tri as usize].map(|i| x[i as usize]);
            let mut n = (b - a).cross(c - a).normalize_or_zero();
            // A cloth sheet has two sides: the one facing the ray is the surface.
            if n.dot(d) > 0.0 {
                n = -n;
            }
            best = Some((t, n, false));
        }
    }
    best
}

/// Casts the two rays of every vertex and fills the collision buffer and contacts.
#[allow(clippy::too_many_arguments)]
pub fn detect(model: &Model, scene: &RayScene, body: &TriMesh, x: &[DVec3], v: &[DVec3], cloth_normals: &[DVec3], contacts: &mut Contacts, record_rays: bool) {
    let col = &model.collision;
    let dt = model.sim.dt;
    contacts.buffer.clear();
    contacts.buffer.resize(x.len(), [0.0, 0.0, 0.0, -1.0]);
    for i in 0..x.len() {
        if model.is_pinned(i) {
            continue;
        }
        let o = x[i];
        let speed = v[i].length();
        let len = match col.ray_mode {
            RayLengthMode::Fixed => col.ray_length,
            RayLengthMode::Swept => col.ray_length + speed * dt,
        };
        let rays = [(RayKind::Velocity, if speed > 1e-9 { v[i] / speed } else { DVec3::ZERO }), (RayKind::AntiNormal, -cloth_normals[i])];
        for (kind, d) in rays {
            if d == DVec3::ZERO {
                continue;
            }
            let hit = cast(model, scene, body, x, i as u32, o, d, len);
            if record_rays {
                contacts.rays.push(RayRecord { vertex: i as u32, kind, origin: o, direction: d, length: len, hit: hit.map(|h| h.0) });
            }
            if let Some((t, n, is_body)) = hit {
                contacts.buffer[i] = [n.x, n.y, n.z, t];
                let h = o + d * t;
                let facing = n.dot(d);
                let target = if facing < 0.0 {
                    // Approaching from outside: keep the vertex where it is
                    // unless it is nearer the surface than the offset.
                    let gap = t * -facing;
                    if gap < col.offset {
                        o + n * (col.offset - gap)
                    } else {
                        o
                    }
                } else {
                    // The ray leaves through the surface: the vertex is inside.
                    h + n * col.offset
                };
                let c = Some(Contact { normal: n, target });
                if is_body {
                    contacts.body[i] = c;
                } else {
                    contacts.cloth[i] = c;
                }
                break;
            }
        }
    }
}
