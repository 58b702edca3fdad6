//! The body a step ends at, as the technique takes it: the whole pose
//! (mesh, primitives, BVH, made on the host), or only a walking human's rig
//! for a technique that skins the mesh on its device.

use super::BodyPose;
use crate::geometry::Aabb;
use glam::DAffine3;
use std::sync::Arc;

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
            StepPose::Whole(p) => p.camera_bounds.unwrap_or_else(|| p.mesh.bounds()),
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
