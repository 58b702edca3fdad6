//! The one interface every technique implements, the one vocabulary of
//! stages, and the device-state contract.

use crate::body::{BodyPose, BodyVelocity, StepPose};
use crate::collision::Contacts;
use crate::model::{Model, State};
use crate::scene::CollisionMethod;
use std::sync::Arc;

/// Inputs of one step that come from outside the cloth: the body at the end
/// of the step.
#[derive(Debug, Clone)]
pub struct Control {
    /// Body pose at t + dt; `None` without a body.
    pub body: Option<StepPose>,
    /// Whether the body differs from the previous step's (maps/BVH must be remade).
    pub body_moved: bool,
    /// Velocity of each body-mesh vertex over this step, m/s; `None` for a
    /// static body (at rest).
    pub body_velocity: Option<Arc<BodyVelocity>>,
    /// Keep every ray cast (for recordings); costs memory.
    pub record_rays: bool,
    /// Whether a `download` follows this step: the technique then keeps what
    /// it must hand out (contacts, the positions detection saw, per-stage
    /// times). Without it a GPU technique keeps its state on the device.
    pub readback: bool,
}

impl Control {
    /// The whole body pose at the step's end; `None` without a body or
    /// where only the rig was given (`for_device_step_at`).
    pub fn body_pose(&self) -> Option<&BodyPose> {
        self.body.as_ref().and_then(StepPose::whole)
    }

    /// The control of a single step inside a batch (`Technique::advance`)
    /// that starts at `time`: a moving body's whole pose at the step's end
    /// and its vertices' velocities over the step, else this control as it is.
    pub fn for_step_at(&self, model: &Model, time: f64, moving: bool) -> Control {
        if !moving {
            return self.clone();
        }
        let new = model.body.at(time + model.sim.dt);
        let velocity = body_velocity_over(model, &model.body.at(time), &new, time);
        Control { body: Some(new.into()), body_moved: true, body_velocity: Some(velocity), ..self.clone() }
    }

    /// `for_step_at` for a technique that skins the body on its device: a
    /// body that has a joints-only form (a walking human) gives only its
    /// joints, no mesh, BVH or velocities made on the host inside a timed batch.
    pub fn for_device_step_at(&self, model: &Model, time: f64, moving: bool) -> Control {
        match model.body.joints_only_at(time + model.sim.dt).filter(|_| moving) {
            Some(rig) => Control { body: Some(StepPose::Rig(Arc::new(rig))), body_moved: true, body_velocity: None, ..self.clone() },
            None => self.for_step_at(model, time, moving),
        }
    }
}

/// Each body-mesh vertex's velocity over a step from pose `old` to `new`
/// (dt apart, s), m/s: what a moving body's `Control` carries.
pub fn body_velocity(old: &BodyPose, new: &BodyPose, dt: f64) -> Arc<BodyVelocity> {
    Arc::new(BodyVelocity { vertices: new.mesh.positions.iter().zip(&old.mesh.positions).map(|(a, b)| (*a - *b) / dt).collect(), rigid: None })
}

/// `body_velocity` over the model's step from `t0`, with the body's rigid
/// motion where it moves rigidly (the surface velocity of an analytic shape
/// anywhere on it, rotation included).
pub fn body_velocity_over(model: &Model, old: &BodyPose, new: &BodyPose, t0: f64) -> Arc<BodyVelocity> {
    let dt = model.sim.dt;
    let mut v = Arc::unwrap_or_clone(body_velocity(old, new, dt));
    v.rigid = model.body.rigid_step(t0, t0 + dt).map(|m| (m, dt));
    Arc::new(v)
}

/// Every stage any technique runs: one vocabulary for stage lists, timings,
/// recordings and reports (each its `name()`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stage {
    /// Front/back depth and normal maps of the body (image-space collision).
    Maps,
    /// Maps moved from the renderer to the API that reads them (t2: texture
    /// -> buffer -> host -> CUDA on the copy path).
    MapHandoff,
    /// Spring, damping, gravity and open-seam forces.
    Forces,
    /// Holding, closing and rejoining seams.
    Seams,
    /// Velocity and position update of the integrator.
    Integration,
    /// The body's bounding volume hierarchy (built or refit).
    BodyBvh,
    /// The cloth's bounding volume hierarchy (refit every step).
    ClothBvh,
    /// Cloth vertex normals.
    Normals,
    /// Collision detection.
    Collision,
    /// Collision response.
    Response,
    /// Velocity modification against super-elasticity.
    VelocityModification,
    /// A whole step, where no per-stage times could be taken.
    Step,
    /// Cloth-cloth proximity contact and its continuous test (after the body's response).
    SelfContact,
}

impl Stage {
    /// The stage a step-plan op is timed as; `passes`: velocity
    /// modification's (a seam rejoin belongs to its pass, or without passes to the seams).
    pub fn of_op(op: crate::model::plan::StepOp, passes: u32) -> Stage {
        use crate::model::plan::StepOp;
        match op {
            StepOp::Kick => Stage::Forces,
            StepOp::SeamHold | StepOp::SeamClose => Stage::Seams,
            StepOp::Drift => Stage::Integration,
            StepOp::Collide => Stage::Collision,
            StepOp::LimitClass { .. } | StepOp::LimitJacobi { .. } => Stage::VelocityModification,
            StepOp::SeamRejoin if passes > 0 => Stage::VelocityModification,
            StepOp::SeamRejoin => Stage::Seams,
        }
    }

    pub const ALL: [Stage; 13] = [
        Stage::Maps,
        Stage::MapHandoff,
        Stage::Forces,
        Stage::Seams,
        Stage::Integration,
        Stage::BodyBvh,
        Stage::ClothBvh,
        Stage::Normals,
        Stage::Collision,
        Stage::Response,
        Stage::SelfContact,
        Stage::VelocityModification,
        Stage::Step,
    ];

    /// The name used in summaries, JSON, recordings and report columns.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Maps => "maps",
            Stage::MapHandoff => "map_handoff",
            Stage::Forces => "forces",
            Stage::Seams => "seams",
            Stage::Integration => "integration",
            Stage::BodyBvh => "body_bvh",
            Stage::ClothBvh => "cloth_bvh",
            Stage::Normals => "normals",
            Stage::Collision => "collision",
            Stage::Response => "response",
            Stage::VelocityModification => "velocity_modification",
            Stage::Step => "step_wall",
            Stage::SelfContact => "self_contact",
        }
    }

    pub fn from_name(name: &str) -> Option<Stage> {
        Stage::ALL.into_iter().find(|s| s.name() == name)
    }

    fn bit(self) -> u32 {
        1 << self as u32
    }
}

impl serde::Serialize for Stage {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for Stage {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        Stage::from_name(&name).ok_or_else(|| serde::de::Error::custom(format!("expected a stage name, got `{name}`")))
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A set of stages (which a fused kernel covers, which ran in a step).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StageSet(u32);

impl StageSet {
    pub const EMPTY: StageSet = StageSet(0);
    pub fn of(stages: &[Stage]) -> StageSet {
        StageSet(stages.iter().fold(0, |m, s| m | s.bit()))
    }
    pub fn insert(&mut self, stage: Stage) {
        self.0 |= stage.bit();
    }
    pub fn extend(&mut self, other: StageSet) {
        self.0 |= other.0;
    }
    pub fn contains(self, stage: Stage) -> bool {
        self.0 & stage.bit() != 0
    }
}

/// A stage a run steps, with how often or how (`maps (once)`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlannedStage {
    pub stage: Stage,
    pub detail: Option<String>,
}

impl PlannedStage {
    pub fn new(stage: Stage) -> Self {
        Self { stage, detail: None }
    }
    pub fn with(stage: Stage, detail: impl Into<String>) -> Self {
        Self { stage, detail: Some(detail.into()) }
    }
}

impl std::fmt::Display for PlannedStage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.detail {
            Some(d) => write!(f, "{} ({d})", self.stage),
            None => write!(f, "{}", self.stage),
        }
    }
}

/// A technique's stage list, derived from its step plan (the only step
/// order): the stages of the ops before detection, each where it last
/// occurs (forces, integration, seams); then the technique's own
/// `collision` stages where the plan collides; then velocity modification
/// with its pass count; then `after` (what a technique adds past the step).
pub fn stages_from_plan(plan: &crate::model::plan::StepPlan, collision: Vec<PlannedStage>, after: Vec<PlannedStage>) -> Vec<PlannedStage> {
    use crate::model::plan::StepOp;
    let passes = plan.ops.iter().filter_map(|op| if let StepOp::LimitClass { pass, .. } = op { Some(pass + 1) } else { None }).max().unwrap_or(0);
    let split = plan.prediction_len();
    let mut before: Vec<Stage> = Vec::new();
    for op in &plan.ops[..split] {
        let stage = Stage::of_op(*op, passes);
        before.retain(|s| *s != stage);
        before.push(stage);
    }
    let mut out: Vec<PlannedStage> = before.into_iter().map(PlannedStage::new).collect();
    if plan.ops.contains(&StepOp::Collide) {
        out.extend(collision);
    }
    for op in &plan.ops[split..] {
        let stage = Stage::of_op(*op, passes);
        if stage != Stage::Collision && !out.iter().any(|p| p.stage == stage) {
            let detail = (stage == Stage::VelocityModification).then(|| format!("{passes} passes, after the response"));
            out.push(PlannedStage { stage, detail });
        }
    }
    out.extend(after.into_iter().filter(|a| !out.iter().any(|p| p.stage == a.stage)).collect::<Vec<_>>());
    out
}

/// The stage list as text, for summaries and recordings.
pub fn describe_stages(stages: &[PlannedStage]) -> Vec<String> {
    stages.iter().map(|s| s.to_string()).collect()
}

/// Seconds spent per stage in the last step.
#[derive(Debug, Clone, Default)]
pub struct StageTimes(pub Vec<(Stage, f64)>);

impl StageTimes {
    pub fn clear(&mut self) {
        self.0.clear();
    }
    pub fn add(&mut self, stage: Stage, seconds: f64) {
        match self.0.iter_mut().find(|(s, _)| *s == stage) {
            Some(e) => e.1 += seconds,
            None => self.0.push((stage, seconds)),
        }
    }
    /// Adds every stage of `other` (sums over steps).
    pub fn accumulate(&mut self, other: &StageTimes) {
        for (s, t) in &other.0 {
            self.add(*s, *t);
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
    #[error("technique `{technique}`: {what} before `upload` gave it a state")]
    NoState { technique: String, what: &'static str },
}

/// A step the runner can split in two, so that it, not the technique, owns
/// the positions collision detection runs on and the judge compares with the
/// truth: the runner copies the predicted positions between the parts.
pub trait SplitStep {
    /// Forces, integration and seams of the held state; returns the
    /// predicted positions that `correct` will detect collisions on.
    fn predict(&mut self, model: &Model) -> Result<&[glam::DVec3], TechniqueError>;
    /// Collision detection on the predicted positions, the response,
    /// velocity modification and the seams' rejoining: the step's end.
    fn correct(&mut self, model: &Model, control: &Control) -> Result<(), TechniqueError>;
}

/// A technique holds the state it steps (on the host or on a device). The
/// device-state contract:
/// - `upload(state)` makes `state` the held state (the only way in);
/// - `step(control)` / `advance(steps, control)` advance the held state;
/// - `download(state, contacts)` copies the held state out. After a step with
///   `control.readback`, it also fills `contacts` with what that step's
///   detection found, `contacts.positions` being the very positions the
///   detection saw, and `stage_times` with that step's per-stage times;
///   after steps without readback only the state is valid (no contacts).
/// A technique never guesses from step numbers whether its copy is current.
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
    fn stages(&self) -> Vec<PlannedStage>;
    /// Makes `state` the state the next step starts from.
    fn upload(&mut self, model: &Model, state: &State) -> Result<(), TechniqueError>;
    /// Advances the held state by one time step to t + dt (the body of
    /// `control` is the one at t + dt).
    fn step(&mut self, model: &Model, control: &Control) -> Result<(), TechniqueError>;
    /// Copies the held state into `state` and, after a readback step, the
    /// step's contacts into `contacts` (else `contacts` is reset).
    fn download(&mut self, model: &Model, state: &mut State, contacts: &mut Contacts) -> Result<(), TechniqueError>;
    /// Per-stage times of the last readback step (valid after its `download`).
    fn stage_times(&self) -> &StageTimes;
    /// Advances `steps` steps with no readback in between (benchmarks; a
    /// static or moving body as the model says). GPU techniques batch them
    /// into few submissions; `download` waits for them.
    fn advance(&mut self, model: &Model, steps: u64, control: &Control) -> Result<(), TechniqueError> {
        for _ in 0..steps {
            self.step(model, control)?;
        }
        Ok(())
    }
    /// Waits until the device finished what was submitted (benchmarks time
    /// up to here); host techniques are always finished.
    fn finish(&mut self) -> Result<(), TechniqueError> {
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
    /// Collides with `maps` (a static body's, drawn elsewhere: a recording's)
    /// instead of making its own; whether it can (the cpu reference can).
    fn collide_with_maps(&mut self, _maps: Arc<crate::collision::image::DepthNormalMaps>) -> bool {
        false
    }
}

/// One step from a given state, through the contract: upload, step, download
/// (tests and lockstep comparisons, where every step starts from a state
/// held elsewhere).
pub fn step_from(
    tech: &mut dyn Technique,
    model: &Model,
    state_in: &State,
    state_out: &mut State,
    control: &Control,
    contacts: &mut Contacts,
) -> Result<(), TechniqueError> {
    tech.upload(model, state_in)?;
    tech.step(model, control)?;
    tech.download(model, state_out, contacts)
}

/// `steps` steps from `state` in place: upload, advance, download.
pub fn advance_from(tech: &mut dyn Technique, model: &Model, state: &mut State, steps: u64, control: &Control) -> Result<(), TechniqueError> {
    tech.upload(model, state)?;
    tech.advance(model, steps, control)?;
    tech.download(model, state, &mut Contacts::default())
}

#[cfg(test)]
mod stage_list_tests {
    use super::*;

    fn stages(scene: &str, method: crate::scene::CollisionMethod) -> Vec<String> {
        let loaded = crate::scene::LoadedScene::load(&crate::scene::resolve(scene)).unwrap();
        let model = crate::model::Model::build(&loaded).unwrap();
        describe_stages(&crate::cpu::CpuTechnique::new(&model, method).stages())
    }

    /// The stage list follows the step plan: forces, integration, seams
    /// (where it has them), the technique's detection where something
    /// collides, velocity modification with its passes, what it adds after.
    #[test]
    fn the_stage_list_is_the_step_plans() {
        use crate::scene::CollisionMethod::*;
        let skirt = stages("skirt", Exact);
        assert_eq!(skirt[..3], ["forces", "integration", "seams"], "{skirt:?}");
        assert_eq!(skirt[3..5], ["collision (exact)", "response"], "{skirt:?}");
        assert!(skirt[5].starts_with("velocity_modification (") && skirt[5].ends_with(" passes, after the response)"), "{skirt:?}");
        let rays = stages("drop-sphere", Rays);
        assert_eq!(rays[..2], ["forces", "integration"], "no seams: {rays:?}");
        assert_eq!(rays[2..6], ["body_bvh (built once)", "normals", "collision (rays)", "response"], "{rays:?}");
        let loaded = crate::scene::LoadedScene::load(&crate::scene::resolve("hang")).unwrap();
        let mut model = crate::model::Model::build(&loaded).unwrap();
        model.sim.velocity_passes = 0;
        let plan = model.step_plan(Exact);
        let after = vec![PlannedStage::with(Stage::Normals, "recorded steps")];
        assert_eq!(
            describe_stages(&stages_from_plan(&plan, vec![PlannedStage::new(Stage::Collision)], after)),
            ["forces", "integration", "normals (recorded steps)"]
        );
    }
}
