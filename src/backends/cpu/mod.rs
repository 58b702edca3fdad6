//! The `cpu` technique: every algorithm in f64, the reference for every error
//! figure. Collision detection is `exact`, `image` (maps rasterised on CPU) or
//! `rays` (BVH ray casting on CPU), chosen per run.

use crate::collision::{self, image::DepthNormalMaps, rays::RayScene, Contacts};
mod chebyshev;
mod seams;
pub use chebyshev::{CHEBYSHEV_DELAY, CHEBYSHEV_RHO};

use seams::weld_normal_sums;
pub use seams::{add_seam_forces, close_seams, hold_closed_seams, rejoin_closed_seams};

use crate::geometry::{normalize_each, vertex_normal_sums};
use crate::model::plan::{StepOp, StepPlan};
use crate::model::vertex_update::{damping_theta, hold_force, kicked_velocity};
use crate::model::{spring_force, tether_modification, velocity_modification, Model, State};
use crate::scene::{CollisionMethod, Integrator, VelocityModification};
use crate::technique::{Control, PlannedStage, SplitStep, Stage, StageTimes, Technique, TechniqueError};
use glam::DVec3;
use std::sync::Arc;
use std::time::Instant;

/// Scratch memory of the CPU pipeline (never part of the state).
#[derive(Debug, Default)]
struct Scratch {
    force: Vec<DVec3>,
    normals: Vec<DVec3>,
}

pub struct CpuTechnique {
    method: CollisionMethod,
    has_body: bool,
    static_body: bool,
    self_collision: bool,
    scratch: Scratch,
    /// The cloth's proximity contact (`collision.self_contact`), if on.
    self_contact: Option<crate::collision::proximity::SelfContact>,
    maps: MapSource,
    rays: Option<RayScene>,
    times: StageTimes,
    /// The held state (`upload`), and the one the step being made writes.
    state: Option<State>,
    next: State,
    /// What the last step's detection found.
    contacts: Contacts,
    /// The model's step plan, and where its detection starts.
    plan: StepPlan,
    plan_detection: usize,
    /// The ops the last step executed (tests/plan.rs checks them against the plan).
    executed: Vec<StepOp>,
    /// Another ray detection in place of `collision::rays::detect` (`with_ray_detection`).
    ray_detection: Option<RayDetection>,
    /// Another cloth-cloth contact in place of the reference's (`with_self_contact`).
    self_contact_step: Option<SelfContactStep>,
    /// The passes' Chebyshev acceleration (`velocity_modification = "jacobi_chebyshev"`).
    chebyshev: Option<chebyshev::Chebyshev>,
}

/// A cloth-cloth contact over a step in place of the reference's: from the
/// step's start positions `x0` (m) to its end `x` and velocities `v` after
/// the body's response, which it changes; what it did.
pub type SelfContactStep = Box<dyn FnMut(&Model, &[DVec3], &mut [DVec3], &mut [DVec3]) -> crate::collision::proximity::SelfContactCounts>;

/// What a step's ray detection is given: the body (empty when none) and its
/// per-vertex velocity (m/s) when it moves, the cloth's positions (m) and
/// velocities (m/s) after integration, its vertex normals as the step made them.
pub struct RayInputs<'a> {
    pub body: &'a crate::geometry::TriMesh,
    pub body_velocity: Option<&'a [DVec3]>,
    pub x: &'a [DVec3],
    pub v: &'a [DVec3],
    pub normals: &'a [DVec3],
}

/// A ray detection that fills `contacts` (reset to the vertex count) from a
/// step's inputs, in place of the reference's own.
pub type RayDetection = Box<dyn FnMut(&Model, &RayInputs<'_>, &mut Contacts)>;

impl CpuTechnique {
    pub fn new(model: &Model, method: CollisionMethod) -> Self {
        let has_body = model.body.is_present();
        let plan = model.step_plan(method);
        Self {
            method,
            has_body,
            static_body: model.body.is_static(),
            self_collision: method == CollisionMethod::Rays && model.collision.self_collision,
            scratch: Scratch::default(),
            self_contact: model.self_contact().then(Default::default),
            maps: MapSource::None,
            rays: None,
            times: StageTimes::default(),
            state: None,
            next: State::default(),
            contacts: Contacts::default(),
            plan_detection: plan.prediction_len(),
            plan,
            executed: Vec::new(),
            ray_detection: None,
            self_contact_step: None,
            chebyshev: (model.sim.velocity_modification == VelocityModification::JacobiChebyshev).then(Default::default),
        }
    }

    /// The reference's step with `contact` as its cloth-cloth contact (a
    /// scene with `collision.self_contact`), everything else as before:
    /// cross-checks of another contact (t3's kernels built for the host,
    /// tests/cuda_proximity.rs) over whole runs.
    pub fn with_self_contact(mut self, contact: SelfContactStep) -> Self {
        self.self_contact_step = Some(contact);
        self
    }

    /// The reference's step with `detect` as its ray detection, everything
    /// else f64 as before: cross-checks of another detection (t3's kernel
    /// header built for the host, tests/ray_contacts.rs) over whole steps.
    pub fn with_ray_detection(mut self, detect: RayDetection) -> Self {
        self.ray_detection = Some(detect);
        self
    }

    /// Image collision with these maps from now on instead of maps rasterised
    /// here (for a moving body, hand in each step's maps before the step).
    /// Lets a test compare a GPU technique's arithmetic with this reference
    /// on the very maps the GPU drew: rasterisers differ at sub-pixel level.
    pub fn use_maps(&mut self, maps: Arc<DepthNormalMaps>) {
        self.maps = MapSource::Given { maps, unreported: true };
    }
}

/// Where image collision's depth and normal maps come from.
#[derive(Debug)]
enum MapSource {
    /// None made yet: rasterised at the first image-collision step.
    None,
    /// Rasterised here; remade whenever the body moves.
    Rasterised(Arc<DepthNormalMaps>),
    /// Handed in by `use_maps`, never rasterised over; `unreported` until handed
    /// to the observers once (so recordings log the maps used).
    Given { maps: Arc<DepthNormalMaps>, unreported: bool },
}

fn timed<T>(times: &mut StageTimes, stage: Stage, f: impl FnOnce() -> T) -> T {
    let t0 = Instant::now();
    let r = f();
    times.add(stage, t0.elapsed().as_secs_f64());
    r
}

/// Sum of spring, damping, gravity and open-seam forces on every vertex
/// (the seams' bounded for a kick of `kick` s).
pub fn accumulate_forces(model: &Model, state: &State, kick: f64, force: &mut Vec<DVec3>) {
    let (g, sewing) = (model.gravity_at_step(state.step), model.sewing_damping_at_step(state.step));
    force.clear();
    force.extend(state.v.iter().enumerate().map(|(i, v)| -*v * (model.damping[i] + sewing * model.mass[i]) + g * model.mass[i]));
    for s in &model.springs {
        let f = spring_force(state.x[s.i as usize], state.x[s.j as usize], s.rest, s.k);
        force[s.i as usize] += f;
        force[s.j as usize] -= f;
    }
    add_seam_forces(model, &state.seam_closed, &state.x, &state.v, kick, force);
    let rate = model.hold_rate_at_step(state.step);
    if rate > 0.0 {
        for h in &model.holds {
            let i = h.vertex as usize;
            force[i] += hold_force(state.x[i], state.v[i], h.axis, h.at, model.mass[i], rate);
        }
    }
}

/// One Gauss–Seidel pass of velocity modification over every constraint
/// (tethers, then the stretch and shear springs), class by class: a class's
/// constraints share no moving vertex, so each corrects both its ends in
/// place from what the classes before it left, in any order (the GPU runs a
/// class per dispatch, each vertex gathering its one constraint of the class).
///
/// It runs on the end-of-step state, after the collision response (which
/// moves contact vertices onto the surface and would otherwise stretch their
/// springs past (1+τ)L: on a convex body every projection outward lengthens
/// the springs between contacts). With symplectic Euler and leapfrog a
/// vertex's step is x = x_start + v·dt, so the pass predicts from
/// x_start = x − v·dt and moves x with every velocity change: the step ends
/// within τ. Forward Euler moved x with the old v: the pass limits the next
/// move, predicted from x.
/// Returns whether any velocity changed (when none did, further passes would
/// change nothing either). One pass alone: `jacobi_chebyshev`'s
/// extrapolation across passes is the technique's step's (it keeps the
/// states); here it is a plain Jacobi pass.
pub fn velocity_modification_pass(model: &Model, x: &mut [DVec3], v: &mut [DVec3]) -> bool {
    if model.sim.velocity_modification.is_jacobi() {
        return velocity_modification_jacobi(model, x, v);
    }
    (0..model.limit_classes()).fold(false, |changed, class| velocity_modification_class(model, class, x, v) | changed)
}

/// One Jacobi pass (`simulation.velocity_modification = "jacobi"`): every
/// limited spring's two corrections from the pass's start (no spring sees
/// another's, so the pass reaches one vertex further and the springs can go
/// in any order or all at once), then each vertex the mean of the
/// corrections it got (their sum would overshoot where several springs pull
/// one vertex the same way); whether any velocity changed.
pub fn velocity_modification_jacobi(model: &Model, x: &mut [DVec3], v: &mut [DVec3]) -> bool {
    let (tau, dt) = (model.sim.tau, model.sim.dt);
    let lag = if model.sim.integrator != Integrator::ForwardEuler { dt } else { 0.0 };
    let mut gathered = vec![(DVec3::ZERO, 0u32); x.len()];
    let tethers = model.limit_colour_offsets[0] as usize..model.limit_colour_offsets[1] as usize;
    for (k, &(i, j, rest)) in model.limited_springs.iter().enumerate() {
        let limit = if tethers.contains(&k) { tether_modification } else { velocity_modification };
        let (i, j) = (i as usize, j as usize);
        let (wi, wj) = (model.inv_mass[i], model.inv_mass[j]);
        let (si, sj) = (x[i] - v[i] * lag, x[j] - v[j] * lag);
        for (a, b, wa, wb, sa, sb) in [(i, j, wi, wj, si, sj), (j, i, wj, wi, sj, si)] {
            let dv = limit(sa, sb, v[a], v[b], wa, wb, rest, tau, dt);
            if dv != DVec3::ZERO {
                gathered[a].0 += dv;
                gathered[a].1 += 1;
            }
        }
    }
    let mut changed = false;
    for (k, (sum, n)) in gathered.into_iter().enumerate().filter(|(_, g)| g.1 > 0) {
        let dv = sum / n as f64;
        v[k] += dv;
        x[k] += dv * lag;
        changed = true;
    }
    changed
}

/// One colour class of a velocity-modification pass (class 0: the tethers);
/// whether any velocity changed.
pub fn velocity_modification_class(model: &Model, class: usize, x: &mut [DVec3], v: &mut [DVec3]) -> bool {
    let (tau, dt) = (model.sim.tau, model.sim.dt);
    let moves_x = model.sim.integrator != Integrator::ForwardEuler;
    let lag = if moves_x { dt } else { 0.0 };
    let mut changed = false;
    let limit = if class == 0 { tether_modification } else { velocity_modification };
    let range = model.limit_colour_offsets[class] as usize..model.limit_colour_offsets[class + 1] as usize;
    for &(i, j, rest) in &model.limited_springs[range] {
        let (i, j) = (i as usize, j as usize);
        let (wi, wj) = (model.inv_mass[i], model.inv_mass[j]);
        let (si, sj) = (x[i] - v[i] * lag, x[j] - v[j] * lag);
        let dvi = limit(si, sj, v[i], v[j], wi, wj, rest, tau, dt);
        let dvj = limit(sj, si, v[j], v[i], wj, wi, rest, tau, dt);
        if dvi != DVec3::ZERO || dvj != DVec3::ZERO {
            changed = true;
            v[i] += dvi;
            v[j] += dvj;
            x[i] += dvi * lag;
            x[j] += dvj * lag;
        }
    }
    changed
}

/// Velocity modification: up to `passes` Gauss–Seidel passes, stopping once
/// a pass finds every constraint within its limit. Returns the passes run.
/// With `closed` seams, each pass ends by rejoining them: a sewn pair is one
/// point of the garment, and a pass corrects each end on its own, so
/// rejoining only after the last pass would halve every correction at a seam
/// (a T-shirt's underarm junctions ended at strain 0.125 with τ = 0.1; 0.106 so).
pub fn modify_velocities(model: &Model, x: &mut [DVec3], v: &mut [DVec3], closed: Option<&[bool]>, passes: u32) -> u32 {
    for k in 0..passes {
        let mut changed = velocity_modification_pass(model, x, v);
        if let Some(closed) = closed {
            // A rejoin that moved a seam's ends can put a spring past its
            // limit again: the pass is not a fixed point then.
            changed |= rejoin_closed_seams(model, closed, x, v);
        }
        if !changed {
            return k + 1;
        }
    }
    passes
}

/// The part of a step before collision detection (forces, integration,
/// seams): `out` from `state_in`, the plan's ops before `Collide`. Forward
/// Euler moves x with the old v; symplectic Euler and leapfrog with the new one.
pub fn cloth_step(model: &Model, state_in: &State, out: &mut State, force: &mut Vec<DVec3>, times: &mut StageTimes) {
    // The prediction's ops do not depend on the collision method.
    let plan = model.step_plan(CollisionMethod::Exact);
    predict(model, &plan.ops[..plan.prediction_len()], state_in, out, force, times);
}

/// The ops of a step before detection, `out` from `state_in`.
fn predict(model: &Model, ops: &[StepOp], state_in: &State, out: &mut State, force: &mut Vec<DVec3>, times: &mut StageTimes) {
    let dt = model.sim.dt;
    let n = model.vertex_count();
    let integrator = model.sim.integrator;
    out.x.clone_from(&state_in.x);
    out.seam_closed.clone_from(&state_in.seam_closed);
    out.v.resize(n, DVec3::ZERO);
    for op in ops {
        match op {
            StepOp::Kick => {
                // Leapfrog's first step is a half kick, from v(0) to v(dt/2).
                let kick = if integrator == Integrator::Verlet && state_in.step == 0 { 0.5 * dt } else { dt };
                timed(times, Stage::Forces, || accumulate_forces(model, state_in, kick, force));
                timed(times, Stage::Integration, || {
                    let theta = damping_theta(integrator, state_in.step);
                    let sewing = model.sewing_damping_at_step(state_in.step);
                    for i in 0..n {
                        let damping = model.damping[i] + sewing * model.mass[i];
                        out.v[i] = kicked_velocity(state_in.v[i], force[i], model.inv_mass[i], damping, kick, theta);
                        if integrator == Integrator::ForwardEuler {
                            out.x[i] = state_in.x[i] + state_in.v[i] * dt;
                        }
                    }
                });
            }
            StepOp::SeamHold => {
                timed(times, Stage::Seams, || hold_closed_seams(model, &out.seam_closed, &mut out.v));
            }
            StepOp::Drift if integrator != Integrator::ForwardEuler => timed(times, Stage::Integration, || {
                for i in 0..n {
                    out.x[i] = state_in.x[i] + out.v[i] * dt;
                }
            }),
            // Forward Euler moved x in the kick.
            StepOp::Drift => {}
            StepOp::SeamClose => timed(times, Stage::Seams, || close_seams(model, &mut out.x, &mut out.v, &mut out.seam_closed)),
            StepOp::Collide | StepOp::LimitClass { .. } | StepOp::LimitJacobi { .. } | StepOp::SeamRejoin => unreachable!("{op:?} comes after detection"),
        }
    }
}

impl Technique for CpuTechnique {
    fn collide_with_maps(&mut self, maps: Arc<DepthNormalMaps>) -> bool {
        self.use_maps(maps);
        true
    }

    fn name(&self) -> &'static str {
        "cpu"
    }

    fn collision(&self) -> CollisionMethod {
        self.method
    }

    fn device(&self) -> String {
        format!("CPU ({} {}), f64, single thread", std::env::consts::ARCH, std::env::consts::OS)
    }

    fn stages(&self) -> Vec<PlannedStage> {
        crate::technique::stages_from_plan(&self.plan, self.collision_stages(), Vec::new())
    }

    /// Each step of a batch with the body of its own time: a moving body
    /// moves here as in single steps (the trait's default would hold the
    /// batch's one pose, and the bench's reference on a walking body stood
    /// still: 7.8 cm from every GPU technique on human-walk).
    fn advance(&mut self, model: &Model, steps: u64, control: &Control) -> Result<(), TechniqueError> {
        let moving = self.has_body && !model.body.is_static();
        for _ in 0..steps {
            let time = self.state.as_ref().ok_or(TechniqueError::NoState { technique: "cpu".into(), what: "advance" })?.time;
            self.step(model, &control.for_step_at(model, time, moving))?;
        }
        Ok(())
    }

    fn split(&mut self) -> Option<&mut dyn SplitStep> {
        Some(self)
    }

    fn upload(&mut self, _model: &Model, state: &State) -> Result<(), TechniqueError> {
        match &mut self.state {
            Some(held) => held.clone_from(state),
            None => self.state = Some(state.clone()),
        }
        Ok(())
    }

    fn step(&mut self, model: &Model, control: &Control) -> Result<(), TechniqueError> {
        self.predict(model)?;
        self.correct(model, control)
    }

    fn download(&mut self, _model: &Model, state: &mut State, contacts: &mut Contacts) -> Result<(), TechniqueError> {
        let held = self.state.as_ref().ok_or(TechniqueError::NoState { technique: "cpu".into(), what: "download" })?;
        state.clone_from(held);
        // The next step resets what it swaps in.
        std::mem::swap(contacts, &mut self.contacts);
        Ok(())
    }

    fn stage_times(&self) -> &StageTimes {
        &self.times
    }
}

impl SplitStep for CpuTechnique {
    fn predict(&mut self, model: &Model) -> Result<&[DVec3], TechniqueError> {
        let state_in = self.state.as_ref().ok_or(TechniqueError::NoState { technique: "cpu".into(), what: "step" })?;
        self.times.clear();
        let out = &mut self.next;
        predict(model, &self.plan.ops[..self.plan_detection], state_in, out, &mut self.scratch.force, &mut self.times);
        self.executed.clear();
        self.executed.extend_from_slice(&self.plan.ops[..self.plan_detection]);
        out.time = state_in.time + model.sim.dt;
        out.step = state_in.step + 1;
        Ok(&self.next.x)
    }

    fn correct(&mut self, model: &Model, control: &Control) -> Result<(), TechniqueError> {
        self.contacts.reset(model.vertex_count());
        if self.has_body || self.self_collision {
            self.contacts.positions.clone_from(&self.next.x);
        }
        let ops = std::mem::take(&mut self.plan.ops);
        let start = self.plan_detection;
        // A pass that changed nothing ends velocity modification: the passes
        // after it would change nothing either.
        let (mut pass, mut pass_changed, mut done) = (None, false, false);
        for &op in &ops[start..] {
            match op {
                StepOp::Collide => self.collide(model, control),
                StepOp::LimitClass { pass: p, .. } | StepOp::LimitJacobi { pass: p } => {
                    if pass != Some(p) {
                        done |= pass.is_some() && !pass_changed;
                        (pass, pass_changed) = (Some(p), false);
                    }
                    if done {
                        continue;
                    }
                    let out = &mut self.next;
                    let chebyshev = &mut self.chebyshev;
                    pass_changed |= timed(&mut self.times, Stage::VelocityModification, || match op {
                        StepOp::LimitClass { class, .. } => velocity_modification_class(model, class as usize, &mut out.x, &mut out.v),
                        _ => match chebyshev {
                            None => velocity_modification_jacobi(model, &mut out.x, &mut out.v),
                            Some(c) => {
                                c.pass_starts(&out.x, &out.v);
                                let changed = velocity_modification_jacobi(model, &mut out.x, &mut out.v);
                                // A pass that found every spring within its limit ends
                                // the passes: extrapolating it would only move off that.
                                if changed {
                                    c.pass_ended(p, &mut out.x, &mut out.v);
                                }
                                changed
                            }
                        },
                    });
                }
                StepOp::SeamRejoin if done => continue,
                // The response and velocity modification move each end on its
                // own. A rejoin that moved a seam's ends can put a spring past
                // its limit again: its pass changed something, so the next
                // pass runs, as on the GPUs.
                StepOp::SeamRejoin => {
                    let out = &mut self.next;
                    pass_changed |= timed(&mut self.times, Stage::Seams, || rejoin_closed_seams(model, &out.seam_closed, &mut out.x, &mut out.v));
                }
                StepOp::Kick | StepOp::SeamHold | StepOp::Drift | StepOp::SeamClose => unreachable!("{op:?} comes before detection"),
            }
            self.executed.push(op);
        }
        self.plan.ops = ops;
        if let Some(held) = self.state.as_mut() {
            std::mem::swap(held, &mut self.next);
        }
        Ok(())
    }
}

impl CpuTechnique {
    /// The plan's `Collide`: detection by the technique's method, then the response.
    fn collide(&mut self, model: &Model, control: &Control) {
        let scratch = &mut self.scratch;
        let out = &mut self.next;
        let contacts = &mut self.contacts;
        let offset = model.collision.offset;
        if let Some(body) = control.body_pose() {
            match self.method {
                CollisionMethod::Exact => {
                    let velocity = control.body_velocity.as_deref();
                    timed(&mut self.times, Stage::Collision, || collision::exact::detect(body, velocity, &out.x, offset, contacts))
                }
                CollisionMethod::Image => {
                    let maps = match &mut self.maps {
                        MapSource::Given { maps, unreported } => {
                            if std::mem::take(unreported) {
                                contacts.maps = Some(maps.clone());
                            }
                            maps.clone()
                        }
                        MapSource::Rasterised(maps) if !control.body_moved => maps.clone(),
                        source => {
                            let maps = timed(&mut self.times, Stage::Maps, || {
                                let bounds = collision::image::camera_box(&body, offset);
                                let velocity = control.body_velocity.as_ref().map(|v| v.per_vertex(&body.mesh));
                                Arc::new(DepthNormalMaps::render_moving(
                                    &body.mesh,
                                    velocity.as_deref(),
                                    bounds,
                                    model.view_axis,
                                    model.collision.map_resolution,
                                ))
                            });
                            contacts.maps = Some(maps.clone());
                            *source = MapSource::Rasterised(maps.clone());
                            maps
                        }
                    };
                    let band = model.collision.image_contact.band(offset);
                    timed(&mut self.times, Stage::Collision, || collision::image::detect(&maps, &out.x, offset, band, contacts));
                }
                CollisionMethod::Rays => {}
            }
        }
        if self.method == CollisionMethod::Rays && (self.has_body || self.self_collision) {
            let rays = self.rays.get_or_insert_with(RayScene::default);
            let empty = Default::default();
            let body_mesh = control.body_pose().map_or(&empty, |b| &b.mesh);
            timed(&mut self.times, Stage::BodyBvh, || {
                if rays.body_face_normals.len() != body_mesh.triangles.len() {
                    rays.build_body(body_mesh);
                } else if control.body_moved {
                    rays.refit_body(body_mesh);
                }
            });
            if self.self_collision {
                timed(&mut self.times, Stage::ClothBvh, || rays.update_cloth(model, &out.x));
            }
            timed(&mut self.times, Stage::Normals, || {
                vertex_normal_sums(&out.x, &model.triangles, &mut scratch.normals);
                weld_normal_sums(model, &out.seam_closed, &mut scratch.normals);
                normalize_each(&mut scratch.normals);
            });
            let body_velocity = control.body_velocity.as_deref().map(|v| v.as_slice());
            timed(&mut self.times, Stage::Collision, || match self.ray_detection.as_mut() {
                Some(detect) => detect(model, &RayInputs { body: body_mesh, body_velocity, x: &out.x, v: &out.v, normals: &scratch.normals }, contacts),
                None => collision::rays::detect(model, rays, body_mesh, body_velocity, &out.x, &out.v, &scratch.normals, contacts, control.record_rays),
            });
        }
        if self.has_body || self.self_collision {
            timed(&mut self.times, Stage::Response, || collision::respond(model, contacts, &mut out.x, &mut out.v));
        }
        if let (Some(sc), Some(start)) = (self.self_contact.as_mut(), self.state.as_ref()) {
            let c = &model.collision;
            let counts = timed(&mut self.times, Stage::SelfContact, || match self.self_contact_step.as_mut() {
                Some(contact) => contact(model, &start.x, &mut out.x, &mut out.v),
                None => sc.respond(model, &start.x, &mut out.x, &mut out.v, model.sim.dt, c.self_thickness, c.friction_coefficient),
            });
            contacts.self_contact = Some(counts);
        }
    }

    /// The ops the last step executed, in order (velocity modification's
    /// early exit leaves out the passes after one that changed nothing).
    pub fn executed_ops(&self) -> &[StepOp] {
        &self.executed
    }
}

impl CpuTechnique {
    /// Detection and response as this technique runs them (the plan's `Collide`).
    fn collision_stages(&self) -> Vec<PlannedStage> {
        let mut s = Vec::new();
        if self.has_body {
            let when = if self.static_body { "once" } else { "every step" };
            match self.method {
                CollisionMethod::Exact => s.push(PlannedStage::with(Stage::Collision, "exact")),
                CollisionMethod::Image => {
                    s.push(PlannedStage::with(Stage::Maps, when));
                    s.push(PlannedStage::with(Stage::Collision, "image space"));
                }
                CollisionMethod::Rays => {
                    s.push(PlannedStage::with(Stage::BodyBvh, if self.static_body { "built once" } else { "refit every step" }));
                    s.push(PlannedStage::new(Stage::Normals));
                    s.push(PlannedStage::with(Stage::Collision, "rays"));
                }
            }
        }
        if self.self_collision {
            if !self.has_body {
                s.push(PlannedStage::new(Stage::Normals));
                s.push(PlannedStage::with(Stage::Collision, "rays"));
            }
            s.push(PlannedStage::with(Stage::ClothBvh, "refit every step"));
        }
        if self.has_body || self.self_collision {
            s.push(PlannedStage::new(Stage::Response));
        }
        if self.self_contact.is_some() {
            s.push(PlannedStage::with(Stage::SelfContact, "proximity and a continuous test"));
        }
        s
    }
}
