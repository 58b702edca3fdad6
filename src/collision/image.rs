//! Image-space collision detection (techniques 1 and 2, and its CPU reference).
//!
//! Two orthographic cameras sit on the front (view axis max) and back (min)
//! faces of the body's bounding box, looking at its centre; near plane = the
//! face the camera is on, far plane = the opposite face. Each renders a depth
//! map (depth normalised to [0, 1] across the box, 1 = nothing) and a normal
//! map (world normals encoded as colours, RGBA8, alpha 0 = nothing).
//!
//! The view axis is chosen from the body ([`BodyPose::view_axis`](crate::body::BodyPose::view_axis)): along a plane's
//! normal, else the box's thinnest axis (z on ties). Camera coordinates are a
//! cyclic permutation of world ones, (horizontal, vertical, depth) = (x, y, z)
//! for z, (z, x, y) for y and (y, z, x) for x, so handedness is kept.
//!
//! Pixel layout, shared with the wgpu renderer: row 0 is the top (vertical
//! max). The front camera's column 0 is at horizontal min; the back camera
//! looks the other way, so its column 0 is at horizontal max (each map is its
//! own camera's image).

use super::{Contact, Contacts};
use crate::body::BodyPose;
use crate::geometry::{Aabb, TriMesh};
use glam::DVec3;

#[derive(Debug, Clone, PartialEq)]
pub struct DepthNormalMaps {
    /// Side of the square maps, pixels.
    pub resolution: u32,
    /// The box the cameras sit on, m (world coordinates).
    pub bounds: Aabb,
    /// World axis the cameras look along (0 x, 1 y, 2 z).
    pub view_axis: usize,
    /// Front camera depth, row-major, 1.0 where nothing was drawn.
    pub front_depth: Vec<f32>,
    pub back_depth: Vec<f32>,
    /// Normals as colours: ((n + 1) / 2 · 255) in RGB, A = 255 where drawn.
    pub front_normal: Vec<[u8; 4]>,
    pub back_normal: Vec<[u8; 4]>,
    /// The body's surface velocity seen by each camera, m/s, row-major
    /// (zero where nothing was drawn); empty for a body at rest.
    pub front_velocity: Vec<[f32; 3]>,
    pub back_velocity: Vec<[f32; 3]>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Camera {
    Front,
    Back,
}

/// The box the cameras are placed on: the body's bounds plus a margin, so no
/// surface lies exactly on a near or far plane.
pub fn camera_box(body: &BodyPose, offset: f64) -> Aabb {
    camera_box_around(body.framed_bounds(), offset)
}

/// The cameras' box around bounds `b` (m): `camera_box`'s margin.
pub fn camera_box_around(b: Aabb, offset: f64) -> Aabb {
    let margin = 0.02 * (b.max - b.min).max_element() + 2.0 * offset + 1e-4;
    Aabb { min: b.min - DVec3::splat(margin), max: b.max + DVec3::splat(margin) }
}

/// A world point in camera coordinates (horizontal, vertical, depth axis).
pub fn to_camera(p: DVec3, axis: usize) -> DVec3 {
    match axis {
        0 => DVec3::new(p.y, p.z, p.x),
        1 => DVec3::new(p.z, p.x, p.y),
        _ => p,
    }
}

/// Whether image-space detection can represent the body with cameras
/// looking along `axis` (the model's view axis): a surface parallel to it
/// is invisible to both cameras, so a body most of whose area is seen
/// edge-on is refused (with a message naming the axis) rather than run into
/// a blow-up.
pub fn check_representable(body: &crate::body::BodyPose, axis: usize) -> Result<usize, String> {
    let (mut seen, mut total) = (0.0, 0.0);
    for t in &body.mesh.triangles {
        let [a, b, c] = t.map(|i| body.mesh.positions[i as usize]);
        let n = (b - a).cross(c - a);
        let area = n.length();
        total += area;
        if area > 0.0 && (n[axis] / area).abs() > 0.1 {
            seen += area;
        }
    }
    if total > 0.0 && seen < 0.25 * total {
        return Err(format!(
            "image-space collision cannot represent this body: the cameras look along {} and only {:.0}% of its surface faces them (at least 25% needed); look along another axis (`collision.view_axis`) or use --collision exact or rays",
            ["x", "y", "z"][axis],
            100.0 * seen / total
        ));
    }
    Ok(axis)
}

/// Encodes a unit normal as a colour.
pub fn encode_normal(n: DVec3) -> [u8; 4] {
    let c = |x: f64| ((x.clamp(-1.0, 1.0) * 0.5 + 0.5) * 255.0).round() as u8;
    [c(n.x), c(n.y), c(n.z), 255]
}

/// Decodes a colour back to a unit normal.
pub fn decode_normal(c: [u8; 4]) -> DVec3 {
    let d = |x: u8| x as f64 / 255.0 * 2.0 - 1.0;
    DVec3::new(d(c[0]), d(c[1]), d(c[2])).normalize_or_zero()
}

impl DepthNormalMaps {
    /// Window coordinates of a world point for a camera: (column, row) in
    /// pixels (continuous) and depth in [0, 1].
    pub fn project(bounds: &Aabb, axis: usize, res: u32, cam: Camera, p: DVec3) -> (f64, f64, f64) {
        let (lo, hi, p) = (to_camera(bounds.min, axis), to_camera(bounds.max, axis), to_camera(p, axis));
        let ext = hi - lo;
        let r = res as f64;
        let row = (hi.y - p.y) / ext.y * r;
        match cam {
            Camera::Front => ((p.x - lo.x) / ext.x * r, row, (hi.z - p.z) / ext.z),
            Camera::Back => ((hi.x - p.x) / ext.x * r, row, (p.z - lo.z) / ext.z),
        }
    }

    /// Rasterises a body at rest into both cameras' maps on the CPU.
    pub fn render(mesh: &TriMesh, bounds: Aabb, view_axis: usize, res: u32) -> Self {
        Self::render_moving(mesh, None, bounds, view_axis, res)
    }

    /// Rasterises the body mesh into both cameras' maps on the CPU;
    /// `velocity`: each mesh vertex's, m/s, for a moving body (then the
    /// velocity maps hold it interpolated as the normals are).
    pub fn render_moving(mesh: &TriMesh, velocity: Option<&[DVec3]>, bounds: Aabb, view_axis: usize, res: u32) -> Self {
        let n = (res * res) as usize;
        let planes = if velocity.is_some() { n } else { 0 };
        let mut maps = DepthNormalMaps {
            resolution: res,
            bounds,
            view_axis,
            front_depth: vec![1.0; n],
            back_depth: vec![1.0; n],
            front_normal: vec![[0; 4]; n],
            back_normal: vec![[0; 4]; n],
            front_velocity: vec![[0.0; 3]; planes],
            back_velocity: vec![[0.0; 3]; planes],
        };
        for cam in [Camera::Front, Camera::Back] {
            let (depth, normal, surface_velocity) = match cam {
                Camera::Front => (&mut maps.front_depth, &mut maps.front_normal, &mut maps.front_velocity),
                Camera::Back => (&mut maps.back_depth, &mut maps.back_normal, &mut maps.back_velocity),
            };
            let win: Vec<(f64, f64, f64)> = mesh.positions.iter().map(|p| Self::project(&bounds, view_axis, res, cam, *p)).collect();
            for t in &mesh.triangles {
                let [a, b, c] = t.map(|i| win[i as usize]);
                let area = edge(a, b, (c.0, c.1));
                if area.abs() < 1e-12 {
                    continue;
                }
                let (lo_x, hi_x) = (a.0.min(b.0).min(c.0), a.0.max(b.0).max(c.0));
                let (lo_y, hi_y) = (a.1.min(b.1).min(c.1), a.1.max(b.1).max(c.1));
                let c0 = (lo_x - 0.5).ceil().max(0.0) as i64;
                let c1 = ((hi_x - 0.5).floor() as i64).min(res as i64 - 1);
                let r0 = (lo_y - 0.5).ceil().max(0.0) as i64;
                let r1 = ((hi_y - 0.5).floor() as i64).min(res as i64 - 1);
                for row in r0..=r1 {
                    for col in c0..=c1 {
                        let p = (col as f64 + 0.5, row as f64 + 0.5);
                        let w0 = edge(b, c, p) / area;
                        let w1 = edge(c, a, p) / area;
                        let w2 = edge(a, b, p) / area;
                        if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                            continue;
                        }
                        let d = (w0 * a.2 + w1 * b.2 + w2 * c.2) as f32;
                        let k = row as usize * res as usize + col as usize;
                        if (0.0..1.0).contains(&d) && d < depth[k] {
                            depth[k] = d;
                            let nrm = mesh.normals[t[0] as usize] * w0 + mesh.normals[t[1] as usize] * w1 + mesh.normals[t[2] as usize] * w2;
                            normal[k] = encode_normal(nrm.normalize_or_zero());
                            if let Some(vel) = velocity {
                                let u = vel[t[0] as usize] * w0 + vel[t[1] as usize] * w1 + vel[t[2] as usize] * w2;
                                surface_velocity[k] = u.as_vec3().to_array();
                            }
                        }
                    }
                }
            }
        }
        maps
    }

    /// Contact test of one vertex against the maps: the contact if the
    /// vertex's depth lies between the front and back surfaces at its pixel
    /// or, with `band` > 0 (m, [`ImageContactTest::band`](crate::scene::ImageContactTest::band)),
    /// it is out of the nearer one by at most `band` along the view axis
    /// and `offset` along its normal; the nearer surface's normal and
    /// velocity drive the response.
    pub fn test(&self, p: DVec3, offset: f64, band: f64) -> Option<Contact> {
        let res = self.resolution;
        let (fx, fy, d) = Self::project(&self.bounds, self.view_axis, res, Camera::Front, p);
        if !(fx >= 0.0 && fy >= 0.0 && fx < res as f64 && fy < res as f64) {
            return None;
        }
        let (col, row) = (fx as usize, fy as usize);
        let front = row * res as usize + col;
        let back = row * res as usize + (res as usize - 1 - col);
        let (f, b) = (self.front_depth[front] as f64, self.back_depth[back] as f64);
        if f >= 1.0 || b >= 1.0 {
            return None;
        }
        let back_in_front_depth = 1.0 - b;
        let axis = self.view_axis;
        let depth_z = self.bounds.max[axis] - self.bounds.min[axis];
        let (normal, pen_z, velocity) = if d - f <= back_in_front_depth - d {
            (decode_normal(self.front_normal[front]), (d - f) * depth_z, self.front_velocity.get(front))
        } else {
            (decode_normal(self.back_normal[back]), (back_in_front_depth - d) * depth_z, self.back_velocity.get(back))
        };
        if normal == DVec3::ZERO {
            return None;
        }
        // Penetration along the normal, to first order: the depth difference
        // along the view axis times the normal's component along it.
        let depth = pen_z * normal[axis].abs();
        // Inside the nearer surface (its penetration along the view axis not
        // negative), or out of it by at most `band` along the view axis and
        // the offset along the normal (ImageContactTest).
        if pen_z < -band || depth < -offset {
            return None;
        }
        // The nearer surface's velocity: the response acts relative to it.
        let surface_velocity = velocity.map_or(DVec3::ZERO, |u| glam::Vec3::from_array(*u).as_dvec3());
        Some(Contact { normal, target: p + normal * (depth + offset), surface_velocity })
    }
}

fn edge(a: (f64, f64, f64), b: (f64, f64, f64), p: (f64, f64)) -> f64 {
    (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0)
}

/// `band`: how far out of the body along the view axis a contact may be, m ([`DepthNormalMaps::test`]).
pub fn detect(maps: &DepthNormalMaps, x: &[DVec3], offset: f64, band: f64, contacts: &mut Contacts) {
    for (i, p) in x.iter().enumerate() {
        contacts.body[i] = maps.test(*p, offset, band);
    }
}
