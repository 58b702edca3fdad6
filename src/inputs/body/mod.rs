//! Collision bodies: ground plane, sphere, capsule (a bar), a procedural
//! mannequin with posable shoulders and elbows, an OBJ mesh, or a rigged
//! human (skinned, posed, driven by a BVH motion); rigid and joint-angle
//! motion over time.
//!
//! Each body has an exact description (analytic primitives, or the closed
//! triangle mesh) for the ground truth, and a triangle mesh for the image and
//! ray methods.

pub mod human;
pub mod motion;
pub mod retarget;
pub mod skin;
mod step_pose;
pub use step_pose::{BodyVelocity, RigPose, StepPose};

use crate::geometry::{circumscribe_factor, inside_closed_mesh, Bvh, PseudoNormals, TriMesh};

/// (rings per hemisphere, segments around) of tessellated spheres and capsules.
const SPHERE_TESSELLATION: (u32, u32) = (16, 48);
const LIMB_TESSELLATION: (u32, u32) = (8, 32);
use crate::scene::{self, BodyKind, Keyframe, Pose};
use glam::{DMat3, DQuat, DVec3};
use std::path::Path;

#[derive(Debug, Clone, Copy)]
pub enum Primitive {
    /// Infinite half-space below the plane through `point` with outward `normal`.
    Plane {
        point: DVec3,
        normal: DVec3,
    },
    Sphere {
        center: DVec3,
        radius: f64,
    },
    Capsule {
        a: DVec3,
        b: DVec3,
        radius: f64,
    },
}

impl Primitive {
    /// Signed distance (negative inside) and outward normal at the nearest surface point.
    fn distance(&self, p: DVec3) -> (f64, DVec3) {
        match *self {
            Primitive::Plane { point, normal } => ((p - point).dot(normal), normal),
            Primitive::Sphere { center, radius } => {
                let d = p - center;
                let l = d.length();
                (l - radius, if l > 1e-12 { d / l } else { DVec3::Y })
            }
            Primitive::Capsule { a, b, radius } => {
                let ab = b - a;
                let t = if ab.length_squared() > 0.0 { ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
                let d = p - (a + ab * t);
                let l = d.length();
                (l - radius, if l > 1e-12 { d / l } else { ab.any_orthonormal_vector() })
            }
        }
    }
}

/// Distance query result against the true body geometry.
#[derive(Debug, Clone, Copy)]
pub struct SurfaceQuery {
    /// Signed distance, m (negative inside).
    pub distance: f64,
    /// Outward unit normal of the nearest surface.
    pub normal: DVec3,
    /// The nearest surface point, m.
    pub point: DVec3,
    /// Its mesh triangle, for a mesh body (the exact surface is the mesh).
    pub triangle: Option<u32>,
}

/// What [`BodyPose::proximity`] found.
#[derive(Debug, Clone, Copy)]
pub enum Proximity {
    /// The surface is within the radius asked: the exact query.
    Near(SurfaceQuery),
    /// No surface within the radius; which side of it the point is.
    Far { inside: bool },
}

/// The body at one instant, in world space.
#[derive(Debug, Clone, Default)]
pub struct BodyPose {
    /// Exact geometry; empty for an OBJ body (the mesh is exact then).
    pub primitives: Vec<Primitive>,
    /// Closed triangle mesh used by the image and ray methods.
    pub mesh: TriMesh,
    /// BVH of `mesh`, built for an OBJ body (exact queries use it).
    pub exact_mesh_bvh: Option<Bvh>,
    /// Pseudonormals of an OBJ body's mesh when it is closed and manifold:
    /// the inside test from the closest point, with no ray cast.
    pub pseudo_normals: Option<PseudoNormals>,
    /// How far the mesh may lie outside the true surface, m (tessellation).
    pub mesh_tolerance: f64,
    /// A skinned body's joint transforms (world space, rigid placement
    /// included): what the GPU skinning kernels take instead of the mesh.
    pub joint_transforms: Vec<glam::DAffine3>,
    /// The box the image method's cameras frame, when fixed for the whole
    /// motion (a skinned walking body: its maps are made on the device
    /// without the mesh's bounds); else the mesh's own bounds.
    pub camera_bounds: Option<crate::geometry::Aabb>,
}

impl BodyPose {
    /// The bounds the image method's cameras frame: the box fixed for the
    /// whole motion where there is one, else the mesh's own.
    pub fn framed_bounds(&self) -> crate::geometry::Aabb {
        self.camera_bounds.unwrap_or_else(|| self.mesh.bounds())
    }

    /// The view axis of the image method's cameras for this body: along a plane's normal (its largest
    /// component), else the thinnest axis of the body's box, z where that is
    /// within 5% of the thinnest (a mannequin is seen from the front).
    pub fn view_axis(&self) -> usize {
        for p in &self.primitives {
            if let Primitive::Plane { normal, .. } = p {
                let a = normal.abs();
                return if a.z >= a.x && a.z >= a.y {
                    2
                } else if a.y >= a.x {
                    1
                } else {
                    0
                };
            }
        }
        let b = self.mesh.bounds();
        let e = b.max - b.min;
        if !e.is_finite() || e.z <= e.min_element() * 1.05 {
            return 2;
        }
        if e.y <= e.x {
            1
        } else {
            0
        }
    }

    /// Whether queries on `n` points are worth spreading over every core:
    /// a mesh body's (BVH closest point and inside test) are, a few analytic
    /// primitives' only for large cloths (waking the threads costs more).
    pub fn parallel_worthwhile(&self, n: usize) -> bool {
        (self.exact_mesh_bvh.is_some() && n >= 64) || n >= 16_384
    }

    /// The body near p, within `radius`: the exact query when its surface is
    /// that near, else only which side p is on (a mesh body's far points
    /// need no nearest point: outside its box they are out, inside it the
    /// parity test decides). `None` when there is no body.
    pub fn proximity(&self, p: DVec3, radius: f64, hint: &mut u32) -> Option<Proximity> {
        let Some(bvh) = &self.exact_mesh_bvh else { return self.query(p).map(Proximity::Near) };
        match bvh.closest_point_within(&self.mesh.positions, &self.mesh.triangles, p, radius, *hint) {
            Some((q, t, d2)) => {
                *hint = t;
                Some(Proximity::Near(self.mesh_query(bvh, p, q, t, d2)))
            }
            None => Some(Proximity::Far { inside: bvh.bounds().contains(p) && inside_closed_mesh(bvh, &self.mesh.positions, &self.mesh.triangles, p) }),
        }
    }

    fn mesh_query(&self, bvh: &Bvh, p: DVec3, q: DVec3, t: u32, d2: f64) -> SurfaceQuery {
        let d = d2.sqrt();
        let inside = self
            .pseudo_normals
            .as_ref()
            .and_then(|pn| pn.inside(&self.mesh.positions, &self.mesh.triangles, t, p))
            .unwrap_or_else(|| inside_closed_mesh(bvh, &self.mesh.positions, &self.mesh.triangles, p));
        let mut n = if d > 1e-12 { (p - q) / d } else { DVec3::Y };
        if inside {
            n = -n;
        }
        SurfaceQuery { distance: if inside { -d } else { d }, normal: n, point: q, triangle: Some(t) }
    }

    /// Exact signed distance to the body. `None` when there is no body.
    pub fn query(&self, p: DVec3) -> Option<SurfaceQuery> {
        let mut no_hint = u32::MAX;
        self.query_hinted(p, &mut no_hint)
    }

    /// `query`, for a point that was near mesh triangle `*hint` last time
    /// (u32::MAX: no hint); `*hint` becomes this answer's triangle. Mesh
    /// bodies only use it: the search starts bounded, with the same answer.
    pub fn query_hinted(&self, p: DVec3, hint: &mut u32) -> Option<SurfaceQuery> {
        if let Some(bvh) = &self.exact_mesh_bvh {
            let (q, t, d2) = bvh.closest_point_hinted(&self.mesh.positions, &self.mesh.triangles, p, *hint)?;
            *hint = t;
            return Some(self.mesh_query(bvh, p, q, t, d2));
        }
        // Union of primitives: inside any one means inside; the nearest
        // primitive gives distance and normal (exact outside, a bound inside).
        let mut best: Option<SurfaceQuery> = None;
        for prim in &self.primitives {
            let (d, n) = prim.distance(p);
            if best.is_none_or(|b| d < b.distance) {
                best = Some(SurfaceQuery { distance: d, normal: n, point: p - n * d, triangle: None });
            }
        }
        best
    }
}

/// Limb lengths and radii of the mannequin for a height of 1.75 m.
mod mannequin {
    pub const REF_HEIGHT: f64 = 1.75;
    pub const SHOULDER: [f64; 3] = [0.20, 1.38, 0.0];
    pub const UPPER_ARM: (f64, f64) = (0.29, 0.045);
    pub const FOREARM: (f64, f64) = (0.26, 0.04);
}

/// Capsules of the mannequin (feet at the origin, y up, facing +z; its left is +x).
pub fn mannequin_capsules(height: f64, pose: &Pose) -> Vec<(DVec3, DVec3, f64)> {
    let s = height / mannequin::REF_HEIGHT;
    let v = |x: f64, y: f64, z: f64| DVec3::new(x, y, z) * s;
    let mut c = vec![
        (v(0.0, 0.98, 0.0), v(0.0, 1.30, 0.0), 0.14 * s),    // torso
        (v(-0.17, 1.38, 0.0), v(0.17, 1.38, 0.0), 0.06 * s), // shoulders
        (v(-0.08, 0.92, 0.0), v(0.08, 0.92, 0.0), 0.13 * s), // hips
        (v(0.0, 1.42, 0.0), v(0.0, 1.52, 0.0), 0.05 * s),    // neck
        (v(0.0, 1.62, 0.0), v(0.0, 1.62, 0.0), 0.10 * s),    // head
    ];
    for side in [1.0, -1.0] {
        c.push((v(0.09 * side, 0.85, 0.0), v(0.10 * side, 0.47, 0.0), 0.075 * s)); // thigh
        c.push((v(0.10 * side, 0.47, 0.0), v(0.10 * side, 0.06, 0.0), 0.055 * s)); // shin
        let (shoulder, elbow) = if side > 0.0 { (pose.left_shoulder, pose.left_elbow) } else { (pose.right_shoulder, pose.right_elbow) };
        let [flex, abduct, twist] = shoulder.map(f64::to_radians);
        // Mirror abduction and internal rotation for the right arm.
        let upper = DMat3::from_rotation_z(abduct * side) * DMat3::from_rotation_x(-flex) * DMat3::from_rotation_y(-twist * side);
        let fore = upper * DMat3::from_rotation_x(-elbow.to_radians());
        let j = v(mannequin::SHOULDER[0] * side, mannequin::SHOULDER[1], mannequin::SHOULDER[2]);
        let e = j + upper * DVec3::NEG_Y * (mannequin::UPPER_ARM.0 * s);
        let w = e + fore * DVec3::NEG_Y * (mannequin::FOREARM.0 * s);
        c.push((j, e, mannequin::UPPER_ARM.1 * s));
        c.push((e, w, mannequin::FOREARM.1 * s));
    }
    c
}

/// Rigid placement and joint angles at one time.
#[derive(Debug, Clone, Copy)]
struct Placement {
    translate: DVec3,
    rotate: DQuat,
    pose: Pose,
}

/// The body of a model: geometry and motion; `at(t)` gives the world pose.
#[derive(Debug, Clone)]
pub struct BodyModel {
    pub kind: BodyKind,
    desc: scene::Body,
    /// OBJ mesh in world space at rest (after scale/rotate/translate).
    obj_mesh: Option<TriMesh>,
    /// A human body's rest mesh, rig, pose and motion.
    pub human: Option<human::HumanBody>,
    /// The human's BVH and pseudonormal topology, from its pose at t = 0.
    human_topology: std::sync::OnceLock<(Bvh, Option<PseudoNormals>)>,
    keyframes: Vec<Keyframe>,
}

#[derive(Debug, thiserror::Error)]
pub enum BodyError {
    #[error("{path}: cannot load OBJ: {message}")]
    Obj { path: String, message: String },
    /// A human body's file (rig, poses, motion) or the scene field naming
    /// what the body lacks.
    #[error("{path}: {field}: {message}")]
    Asset { path: String, field: String, message: String },
}

/// Every `[x, y, z]` angle of a scene (a rigid body's `rotate`, an OBJ's,
/// a keyframe's, a joint's): the one convention of `skin::rotation_xyz_degrees`.
fn euler(deg: [f64; 3]) -> DQuat {
    skin::rotation_xyz_degrees(deg)
}

impl BodyModel {
    /// The body a scene's `[body]` describes (`scene_file` resolves its
    /// relative paths and is named in its messages).
    pub fn new(desc: &scene::Body, scene_file: &Path) -> Result<Self, BodyError> {
        let base_dir = scene_file.parent().unwrap_or(Path::new(""));
        let obj_mesh = match desc.kind {
            BodyKind::Obj => {
                let path = base_dir.join(desc.path.as_ref().expect("validated"));
                Some(load_obj(&path, desc.scale, desc.rotate, desc.translate)?)
            }
            // As GarmentCode places its patterns: no scale, no move.
            BodyKind::Garmentcode => {
                let name = desc.garmentcode_name();
                let body = crate::scene::garmentcode_bodies::find(name).map_err(|message| BodyError::Asset {
                    path: scene_file.display().to_string(),
                    field: "body.name".into(),
                    message,
                })?;
                Some(load_obj(&body.obj, 1.0, desc.rotate, desc.translate)?)
            }
            _ => None,
        };
        let human = if desc.kind == BodyKind::Human { Some(human::HumanBody::load(&human_spec(desc, scene_file))?) } else { None };
        Ok(Self { kind: desc.kind, desc: desc.clone(), obj_mesh, human, human_topology: Default::default(), keyframes: desc.keyframes.clone() })
    }

    pub fn is_present(&self) -> bool {
        self.kind != BodyKind::None
    }

    /// A body with no keyframes never moves; its maps and BVH are made once.
    pub fn is_static(&self) -> bool {
        self.keyframes.len() <= 1 && !self.human.as_ref().is_some_and(|h| h.moves())
    }

    fn placement(&self, t: f64) -> Placement {
        let base = Placement { translate: DVec3::ZERO, rotate: DQuat::IDENTITY, pose: self.desc.pose };
        let key = |k: &Keyframe| Placement { translate: k.translate.into(), rotate: euler(k.rotate), pose: k.pose.unwrap_or(self.desc.pose) };
        match self.keyframes.as_slice() {
            [] => base,
            [k] => key(k),
            ks => {
                if t <= ks[0].time {
                    return key(&ks[0]);
                }
                for w in ks.windows(2) {
                    if t <= w[1].time {
                        let f = (t - w[0].time) / (w[1].time - w[0].time);
                        let (a, b) = (key(&w[0]), key(&w[1]));
                        let lerp2 = |x: [f64; 3], y: [f64; 3]| [0, 1, 2].map(|i| x[i] + (y[i] - x[i]) * f);
                        return Placement {
                            translate: a.translate.lerp(b.translate, f),
                            rotate: a.rotate.slerp(b.rotate, f),
                            pose: Pose {
                                left_shoulder: lerp2(a.pose.left_shoulder, b.pose.left_shoulder),
                                right_shoulder: lerp2(a.pose.right_shoulder, b.pose.right_shoulder),
                                left_elbow: a.pose.left_elbow + (b.pose.left_elbow - a.pose.left_elbow) * f,
                                right_elbow: a.pose.right_elbow + (b.pose.right_elbow - a.pose.right_elbow) * f,
                            },
                        };
                    }
                }
                key(ks.last().unwrap())
            }
        }
    }

    /// The body at time t as the GPU techniques need it when they skin it
    /// on the device: joint transforms and the cameras' box, no mesh (a
    /// walking human whose only motion is its rig); `None` for any other
    /// body (they take `at(t)`).
    pub fn joints_only_at(&self, t: f64) -> Option<RigPose> {
        let h = self.human.as_ref()?;
        let placement = self.placement_transform(t);
        Some(RigPose { joint_transforms: h.joint_transforms(t).iter().map(|a| placement * *a).collect(), camera_bounds: self.fixed_camera_bounds(placement)? })
    }

    /// Where the body moves rigidly over [t0, t1] (keyframed placement
    /// only: no walking rig, no mannequin pose keyframes), the motion taking
    /// a point of its pose at t1 to where that point of the body was at t0.
    pub fn rigid_step(&self, t0: f64, t1: f64) -> Option<glam::DAffine3> {
        let posed = self.kind == BodyKind::Mannequin && self.keyframes.iter().any(|k| k.pose.is_some());
        if self.human.as_ref().is_some_and(|h| h.moves()) || posed {
            return None;
        }
        Some(self.placement_transform(t0) * self.placement_transform(t1).inverse())
    }

    /// The rigid placement at time t as one transform (about the pivot `center`).
    fn placement_transform(&self, t: f64) -> glam::DAffine3 {
        let pl = self.placement(t);
        let pivot = DVec3::from(self.desc.center);
        glam::DAffine3::from_translation(pivot + pl.translate) * glam::DAffine3::from_quat(pl.rotate) * glam::DAffine3::from_translation(-pivot)
    }

    /// The box a walking human stays in for its whole motion, placed: the
    /// cameras' fixed frame; `None` where the body moves otherwise or not at all.
    fn fixed_camera_bounds(&self, placement: glam::DAffine3) -> Option<crate::geometry::Aabb> {
        let h = self.human.as_ref()?;
        let b = h.sweep.filter(|_| h.moves() && self.keyframes.len() <= 1)?;
        let corner =
            |k: usize| placement.transform_point3(DVec3::new([b.min.x, b.max.x][k & 1], [b.min.y, b.max.y][(k >> 1) & 1], [b.min.z, b.max.z][(k >> 2) & 1]));
        Some((0..8).fold(crate::geometry::Aabb::EMPTY, |a, k| crate::geometry::Aabb { min: a.min.min(corner(k)), max: a.max.max(corner(k)) }))
    }

    /// A human's mesh at t = 0 in world space (what its BVH is built on).
    fn at_zero_for_topology(&self, h: &human::HumanBody) -> TriMesh {
        let placement = self.placement_transform(0.0);
        let (mut m, _) = h.mesh_at(0.0);
        for p in &mut m.positions {
            *p = placement.transform_point3(*p);
        }
        m
    }

    /// World-space body at time t (s).
    pub fn at(&self, t: f64) -> BodyPose {
        let pl = self.placement(t);
        let pivot = DVec3::from(self.desc.center);
        let xf = |p: DVec3| pivot + pl.rotate * (p - pivot) + pl.translate;
        let xn = |n: DVec3| pl.rotate * n;
        let d = &self.desc;
        let c = DVec3::from(d.center);
        let mut pose = BodyPose::default();
        match self.kind {
            BodyKind::None => {}
            BodyKind::Plane => {
                let n = DVec3::from(d.axis).normalize();
                pose.primitives.push(Primitive::Plane { point: xf(c), normal: xn(n) });
                // A finite slab below the plane stands in for it in maps and rays.
                // A rotation (determinant +1) taking the slab's +y to n: a
                // mirrored basis would turn its triangles inward.
                let u = n.any_orthonormal_vector();
                let mut slab = TriMesh::cuboid(DVec3::new(-0.5, -0.25, -0.5) * d.size, DVec3::new(0.5, 0.0, 0.5) * d.size);
                let basis = DMat3::from_cols(u, n, u.cross(n));
                for p in &mut slab.positions {
                    *p = xf(c + basis * *p);
                }
                for q in &mut slab.normals {
                    *q = xn(basis * *q);
                }
                pose.mesh = slab;
            }
            BodyKind::Sphere => {
                pose.primitives.push(Primitive::Sphere { center: xf(c), radius: d.radius });
                pose.mesh = TriMesh::sphere(xf(c), d.radius, SPHERE_TESSELLATION.0, SPHERE_TESSELLATION.1);
                pose.mesh_tolerance = d.radius * (circumscribe_factor(SPHERE_TESSELLATION.0, SPHERE_TESSELLATION.1) - 1.0);
            }
            BodyKind::Capsule => {
                let (a, b) = (xf(c), xf(c + DVec3::from(d.axis)));
                pose.primitives.push(Primitive::Capsule { a, b, radius: d.radius });
                pose.mesh = TriMesh::capsule(a, b, d.radius, LIMB_TESSELLATION.0, LIMB_TESSELLATION.1);
                pose.mesh_tolerance = d.radius * (circumscribe_factor(LIMB_TESSELLATION.0, LIMB_TESSELLATION.1) - 1.0);
            }
            BodyKind::Mannequin => {
                for (a, b, r) in mannequin_capsules(d.height, &pl.pose) {
                    let (a, b) = (xf(c + a), xf(c + b));
                    pose.primitives.push(Primitive::Capsule { a, b, radius: r });
                    pose.mesh.append(&TriMesh::capsule(a, b, r, LIMB_TESSELLATION.0, LIMB_TESSELLATION.1));
                    pose.mesh_tolerance = pose.mesh_tolerance.max(r * (circumscribe_factor(LIMB_TESSELLATION.0, LIMB_TESSELLATION.1) - 1.0));
                }
            }
            BodyKind::Obj | BodyKind::Garmentcode | BodyKind::Human => {
                let place = |mut m: TriMesh| {
                    use rayon::prelude::*;
                    m.positions.par_iter_mut().with_min_len(4096).for_each(|p| *p = xf(*p));
                    m.normals.par_iter_mut().with_min_len(4096).for_each(|n| *n = xn(*n));
                    m
                };
                match &self.human {
                    Some(h) => self.pose_human(h, t, place, &mut pose),
                    None => {
                        let m = place(self.obj_mesh.clone().expect("loaded"));
                        pose.exact_mesh_bvh = Some(Bvh::build(&m.positions, &m.triangles));
                        pose.pseudo_normals = PseudoNormals::new(&m.positions, &m.triangles);
                        pose.mesh = m;
                    }
                }
            }
        }
        pose
    }

    /// A human's pose at t: its mesh skinned and `place`d, its joints, and
    /// the BVH and pseudonormals of its pose at t = 0 refit to it.
    fn pose_human(&self, h: &human::HumanBody, t: f64, place: impl Fn(TriMesh) -> TriMesh, pose: &mut BodyPose) {
        let (m, transforms) = h.mesh_at(t);
        let m = place(m);
        // Framed for the whole walk where only the motion moves it
        // (the same box and joints the GPU techniques take: joints_only_at).
        let placement = self.placement_transform(t);
        pose.joint_transforms = transforms.iter().map(|a| placement * *a).collect();
        pose.camera_bounds = self.fixed_camera_bounds(placement);
        // A skinned mesh keeps its triangles: the BVH and the
        // pseudonormals' topology of its pose at t = 0 serve
        // every step, refit and updated (same answers, no rebuild).
        let (bvh, normals) = self.human_topology.get_or_init(|| {
            let m0 = self.at_zero_for_topology(h);
            (Bvh::build(&m0.positions, &m0.triangles), PseudoNormals::new(&m0.positions, &m0.triangles))
        });
        let mut bvh = bvh.clone();
        bvh.refit(&m.positions, &m.triangles);
        // Its topology, shared: a query makes its normals from this pose's positions.
        pose.pseudo_normals = normals.clone();
        pose.exact_mesh_bvh = Some(bvh);
        pose.mesh = m;
    }
}

/// A scene's human `[body]` in the body module's terms.
fn human_spec<'a>(desc: &'a scene::Body, scene_file: &'a Path) -> human::HumanSpec<'a> {
    let base = scene_file.parent().unwrap_or(Path::new("."));
    human::HumanSpec {
        dir: desc.directory(base),
        height: desc.height,
        named_pose: &desc.named_pose,
        joint_angles: &desc.joint_angles,
        motion: desc.motion.as_ref().map(|m| human::MotionSpec {
            path: desc.motion_path(base, &m.path),
            speed: m.speed,
            start_frame: m.start_frame,
            looped: m.looped,
            scale: m.scale,
            retarget: m.retarget.as_ref().map(|r| desc.motion_path(base, r)),
        }),
        ground: desc.ground,
        named_in: scene_file,
    }
}

pub(crate) fn load_obj(path: &Path, scale: f64, rotate: [f64; 3], translate: [f64; 3]) -> Result<TriMesh, BodyError> {
    let bytes = std::fs::read(path).map_err(|e| BodyError::Obj { path: path.display().to_string(), message: format!("cannot read: {e}") })?;
    parse_obj(path, &bytes, scale, rotate, translate)
}

/// An OBJ body's mesh from the file's bytes (`path` names it in messages;
/// materials are not read: a body needs none). Any bytes give a mesh or an
/// error naming what was wrong, never a panic (fuzzed).
pub fn parse_obj(path: &Path, bytes: &[u8], scale: f64, rotate: [f64; 3], translate: [f64; 3]) -> Result<TriMesh, BodyError> {
    let err = |m: String| BodyError::Obj { path: path.display().to_string(), message: m };
    let options = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let (models, _) =
        tobj::load_obj_buf(&mut std::io::Cursor::new(bytes), &options, |_| Err(tobj::LoadError::OpenFileFailed)).map_err(|e| err(e.to_string()))?;
    let mut mesh = TriMesh::default();
    let r = euler(rotate);
    let t = DVec3::from(translate);
    for m in models {
        let base = mesh.positions.len() as u32;
        let p = &m.mesh.positions;
        for k in 0..p.len() / 3 {
            let v = DVec3::new(p[3 * k] as f64, p[3 * k + 1] as f64, p[3 * k + 2] as f64);
            mesh.positions.push(r * (v * scale) + t);
        }
        for tri in m.mesh.indices.chunks_exact(3) {
            mesh.triangles.push([base + tri[0], base + tri[1], base + tri[2]]);
        }
    }
    if mesh.triangles.is_empty() {
        return Err(err("no triangles".into()));
    }
    if let Some(t) = mesh.triangles.iter().position(|t| t.iter().any(|&i| i as usize >= mesh.positions.len())) {
        return Err(err(format!("face {} refers to a vertex past the {} there are", t + 1, mesh.positions.len())));
    }
    if let Some(bad) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(err(format!("vertex {bad} is not finite")));
    }
    mesh.recompute_normals();
    Ok(mesh)
}
