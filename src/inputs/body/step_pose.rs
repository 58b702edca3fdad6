//! The body a step ends at, as the technique takes it: the whole pose
//! (mesh, primitives, BVH, made on the host), or only a walking human's rig
//! for a technique that skins the mesh on its device.

use super::BodyPose;
use crate::geometry::{Aabb, TriMesh};
use glam::{DAffine3, DVec3};
use std::sync::Arc;

/// A moving body's velocity over one step (what a step's `Control` carries).
#[derive(Debug, Clone, Default)]
pub struct BodyVelocity {
    /// Each body-mesh vertex's, m/s.
    pub vertices: Vec<DVec3>,
    /// Where the body moves rigidly over the step: the motion taking a point
    /// of its end pose to where it was at the start, and the step (s). Its
    /// surface velocity anywhere, rotation included, follows from it.
    pub rigid: Option<(DAffine3, f64)>,
}

impl std::ops::Deref for BodyVelocity {
    type Target = Vec<DVec3>;
    fn deref(&self) -> &Vec<DVec3> {
        &self.vertices
    }
}

impl BodyVelocity {
    /// Each vertex's velocity of the end pose `mesh`, m/s: the rigid
    /// motion's at the vertex where there is one (interpolated over a
    /// triangle it is then exact, the motion being affine), else the mesh's.
    pub fn per_vertex(&self, mesh: &TriMesh) -> Vec<DVec3> {
        match self.rigid {
            Some((to_start, dt)) => mesh.positions.iter().map(|q| (*q - to_start.transform_point3(*q)) / dt).collect(),
            None if self.vertices.len() == mesh.positions.len() => self.vertices.clone(),
            None => vec![DVec3::ZERO; mesh.positions.len()],
        }
    }

    /// The surface's velocity at its point `q` (m/s) of the end pose `mesh`:
    /// the rigid motion's where there is one; else the mesh vertices'
    /// interpolated over `triangle` (barycentric), or the nearest vertex's
    /// where the point lies on an analytic shape that is not rigid.
    pub fn at(&self, mesh: &TriMesh, triangle: Option<u32>, q: DVec3) -> DVec3 {
        if let Some((to_start, dt)) = self.rigid {
            return (q - to_start.transform_point3(q)) / dt;
        }
        if self.vertices.len() != mesh.positions.len() || self.vertices.is_empty() {
            return DVec3::ZERO;
        }
        match triangle {
            Some(t) => crate::geometry::surface_velocity(&mesh.positions, &mesh.triangles, &self.vertices, t, q),
            None => {
                let nearest =
                    mesh.positions.iter().enumerate().min_by(|a, b| a.1.distance_squared(q).total_cmp(&b.1.distance_squared(q))).map_or(0, |(i, _)| i);
                self.vertices[nearest]
            }
        }
    }
}

/// A skinned body's rig at one instant: what the GPU skinning kernels take.
#[derive(Debug, Clone)]
pub struct RigPose {
    /// Joint transforms, world space (the rigid placement included).
    pub joint_transforms: Vec<DAffine3>,
    /// The box the image method's cameras frame for the whole motion, m.
    pub camera_bounds: Aabb,
}

/// The body at a step's end.
#[derive(Debug, Clone)]
pub enum StepPose {
    /// The whole pose.
    Whole(Arc<BodyPose>),
    /// A walking human's joints only: no mesh was made on the host.
    Rig(Arc<RigPose>),
}

impl StepPose {
    /// The whole pose; `None` for a rig-only one.
    pub fn whole(&self) -> Option<&BodyPose> {
        match self {
            StepPose::Whole(p) => Some(p.as_ref()),
            StepPose::Rig(_) => None,
        }
    }

    /// The joint transforms a device skins with; empty for a body without a rig.
    pub fn joint_transforms(&self) -> &[DAffine3] {
        match self {
            StepPose::Whole(p) => &p.joint_transforms,
            StepPose::Rig(r) => &r.joint_transforms,
        }
    }

    /// The bounds the image method's cameras frame: fixed over a walk, else the mesh's.
    pub fn camera_bounds(&self) -> Aabb {
        match self {
            StepPose::Whole(p) => p.framed_bounds(),
            StepPose::Rig(r) => r.camera_bounds,
        }
    }
}

impl From<Arc<BodyPose>> for StepPose {
    fn from(p: Arc<BodyPose>) -> Self {
        StepPose::Whole(p)
    }
}

impl From<BodyPose> for StepPose {
    fn from(p: BodyPose) -> Self {
        StepPose::Whole(Arc::new(p))
    }
}
