//! The one interface every technique implements.

use crate::body::BodyPose;
use crate::collision::Contacts;
use crate::model::{Model, State};
use crate::scene::CollisionMethod;
use std::sync::Arc;

/// Inputs of one step that come from outside the cloth: the body at the end
/// of the step.
#[derive(Debug, Clone)]
pub struct Control {
    /// Body pose at t + dt; `None` without a body.
    pub body: Option<Arc<BodyPose>>,
    /// Whether the body differs from the previous step's (maps/BVH must be remade).
    pub body_moved: bool,
    /// Velocity of each body-mesh vertex over this step, m/s; `None` for a
    /// static body (at rest).
    pub body_velocity: Option<Arc<Vec<glam::DVec3>>>,
    /// Keep every ray cast (for recordings); costs memory.
    pub record_rays: bool,
    /// Whether `state_out` and the contacts must be filled this step. A GPU
    /// technique may leave them stale otherwise (no per-step round trip).
    pub readback: bool,
}

/// Seconds spent per stage in the last step.
#[derive(Debug, Clone, Default)]
pub struct StageTimes(pub Vec<(&'static str, f64)>);

impl StageTimes {
    pub fn clear(&mut self) {
        self.0.clear();
    }
    pub fn add(&mut self, stage: &'static str, seconds: f64) {
        match self.0.iter_mut().find(|(s, _)| *s == stage) {
            Some(e) => e.1 += seconds,
            None => self.0.push((stage, seconds)),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TechniqueError {
    #[error("technique `{technique}` is not available: {reason}")]
    Unavailable { technique: String, reason: String },
    #[error("technique `{technique}` failed: {message}")]
    Failed { technique: String, message: String },
    #[error("unknown technique `{name}`; expected one of {expected}")]
    Unknown { name: String, expected: String },
}

/// A step the runner can split in two, so that it, not the technique, owns
/// the positions collision detection runs on and the judge compares with the
/// truth: the runner copies `out.x` between the parts.
pub trait SplitStep {
    /// Forces, integration and seams: `out` from `state_in`.
    fn predict(&mut self, model: &Model, state_in: &State, out: &mut State);
    /// Collision detection on `out.x`, the response, velocity modification
    /// and the seams' rejoining, in place.
    fn correct(&mut self, model: &Model, out: &mut State, control: &Control, contacts: &mut Contacts) -> Result<(), TechniqueError>;
}

pub trait Technique {
    /// The split form of `step`, where the technique has one (the cpu reference).
    fn split(&mut self) -> Option<&mut dyn SplitStep> {
        None
    }
    fn name(&self) -> &'static str;
    fn collision(&self) -> CollisionMethod;
    /// Device and driver the technique runs on, for summaries and recordings.
    fn device(&self) -> String;
    /// The stages this run steps (only what its scene needs).
    fn stages(&self) -> Vec<String>;
    /// Advances `state_in` by one time step into `state_out`, filling
    /// `contacts` with what collision detection found.
    fn step(&mut self, model: &Model, state_in: &State, state_out: &mut State, control: &Control, contacts: &mut Contacts) -> Result<(), TechniqueError>;
    /// Per-stage times of the last step.
    fn stage_times(&self) -> &StageTimes;
    /// Advances `steps` steps with no readback in between (benchmarks), then
    /// fills `state` with the result when `control.readback` (else only waits
    /// for the device). GPU techniques batch them into few submissions.
    fn advance(&mut self, model: &Model, state: &mut State, steps: u64, control: &Control) -> Result<(), TechniqueError> {
        let mut next = state.clone();
        let mut contacts = Contacts::default();
        for _ in 0..steps {
            self.step(model, state, &mut next, control, &mut contacts)?;
            std::mem::swap(state, &mut next);
        }
        Ok(())
    }
    /// Host (CPU) seconds spent encoding and submitting batched steps, and
    /// how many steps, since the last call; GPU techniques only. Where this
    /// is close to the wall time per step, the CPU bounds the run, not the GPU.
    fn take_host_encode_time(&mut self) -> Option<(f64, u64)> {
        None
    }
    /// Depth/normal maps the technique made last (image methods), for comparison.
    fn last_maps(&mut self) -> Option<Arc<crate::collision::image::DepthNormalMaps>> {
        None
    }
}
