//! The body each step's `Control` carries: its pose at the step's end and
//! its vertices' velocities over the step.

use crate::body::{BodyPose, StepPose};
use crate::model::Model;
use std::sync::Arc;

/// Poses the body for every step of a run. A technique that skins the body
/// on its device (the GPU techniques, for a walking human) takes only the
/// rig on steps nobody judges; the host skins the mesh, refits its BVH
/// and updates its pseudonormals only where the judge, a recording or the
/// technique itself reads them.
pub struct BodyFeed {
    /// The pose of the last step (at t = 0 before the first).
    pose: Option<StepPose>,
    moving: bool,
    /// The technique skins the mesh itself from joint transforms.
    skins_on_device: bool,
}

/// One step's body.
pub struct StepBody {
    pub pose: Option<StepPose>,
    pub moved: bool,
    pub velocity: Option<Arc<crate::body::BodyVelocity>>,
}

impl BodyFeed {
    pub fn new(model: &Model, skins_on_device: bool) -> Self {
        let pose = model.body.is_present().then(|| StepPose::from(model.body.at(0.0)));
        Self { pose, moving: model.body.is_present() && !model.body.is_static(), skins_on_device }
    }

    /// The last step's whole pose (`None` after a rig-only step).
    pub fn pose(&self) -> Option<&BodyPose> {
        self.pose.as_ref().and_then(StepPose::whole)
    }

    /// The body of the step ending at `t_end`; `judged`: this step's state
    /// is read back and judged against the body (its whole pose then).
    pub fn step(&mut self, model: &Model, t_end: f64, judged: bool) -> StepBody {
        if !self.moving {
            return StepBody { pose: self.pose.clone(), moved: false, velocity: None };
        }
        if self.skins_on_device && !judged {
            if let Some(rig) = model.body.joints_only_at(t_end) {
                self.pose = Some(StepPose::Rig(Arc::new(rig)));
                return StepBody { pose: self.pose.clone(), moved: true, velocity: None };
            }
        }
        let new = model.body.at(t_end);
        // From the last step's mesh; after a rig-only step there is none,
        // and the device has its own velocities from its skinning.
        let velocity = self.pose().map(|old| crate::technique::body_velocity_over(model, old, &new, t_end - model.sim.dt));
        self.pose = Some(new.into());
        StepBody { pose: self.pose.clone(), moved: true, velocity }
    }

    /// The whole pose at `t` (the run's end, which may have been a rig-only step).
    pub fn judged_at(&mut self, model: &Model, t: f64) -> Option<&BodyPose> {
        if let Some(StepPose::Rig(_)) = self.pose {
            self.pose = Some(model.body.at(t).into());
        }
        self.pose()
    }
}
