//! The body each step's `Control` carries: its pose at the step's end and
//! its vertices' velocities over the step.

use crate::body::BodyPose;
use crate::model::Model;
use std::sync::Arc;

/// Poses the body for every step of a run. A technique that skins the body
/// on its device (the GPU techniques, for a walking human) takes only the
/// joints on steps nobody judges; the host skins the mesh, refits its BVH
/// and updates its pseudonormals only where the judge, a recording or the
/// technique itself reads them.
pub struct BodyFeed {
    /// The pose of the last step (at t = 0 before the first).
    pose: Option<Arc<BodyPose>>,
    moving: bool,
    /// The technique skins the mesh itself from joint transforms.
    skins_on_device: bool,
}

/// One step's body.
pub struct StepBody {
    pub pose: Option<Arc<BodyPose>>,
    pub moved: bool,
    pub velocity: Option<Arc<Vec<glam::DVec3>>>,
}

impl BodyFeed {
    pub fn new(model: &Model, skins_on_device: bool) -> Self {
        let pose = model.body.is_present().then(|| Arc::new(model.body.at(0.0)));
        Self { pose, moving: model.body.is_present() && !model.body.is_static(), skins_on_device }
    }

    /// The last step's pose: the whole mesh wherever the step was judged.
    pub fn pose(&self) -> Option<&Arc<BodyPose>> {
        self.pose.as_ref()
    }

    /// The body of the step ending at `t_end`; `judged`: this step's state
    /// is read back and judged against the body (its whole mesh then).
    pub fn step(&mut self, model: &Model, t_end: f64, judged: bool) -> StepBody {
        if !self.moving {
            return StepBody { pose: self.pose.clone(), moved: false, velocity: None };
        }
        if self.skins_on_device && !judged {
            if let Some(joints) = model.body.joints_only_at(t_end) {
                self.pose = Some(Arc::new(joints));
                return StepBody { pose: self.pose.clone(), moved: true, velocity: None };
            }
        }
        let new = model.body.at(t_end);
        // From the last step's mesh; after a joints-only step there is none,
        // and the device has its own velocities from its skinning.
        let velocity = self
            .pose
            .as_ref()
            .filter(|old| old.mesh.positions.len() == new.mesh.positions.len())
            .map(|old| crate::technique::body_velocity(old, &new, model.sim.dt));
        self.pose = Some(Arc::new(new));
        StepBody { pose: self.pose.clone(), moved: true, velocity }
    }

    /// The whole pose at `t` (the run's end, which may have been a joints-only step).
    pub fn judged_at(&mut self, model: &Model, t: f64) -> Option<Arc<BodyPose>> {
        if self.pose.as_ref().is_some_and(|p| p.mesh.positions.is_empty() && !p.joint_transforms.is_empty()) {
            self.pose = Some(Arc::new(model.body.at(t)));
        }
        self.pose.clone()
    }
}
