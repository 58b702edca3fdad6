//! Technique 1 (`t1`): the whole simulation in wgpu compute shaders, with
//! image-space collision detection on depth/normal maps rendered by wgpu.
//!
//! The cloth state lives on the GPU; positions come back only when the runner
//! asks for a readback (recorded or checked steps, the end of the run).
//! Shaders are in `shaders/` (one file per stage, `common.wgsl` shared).

mod build;
mod readback;
mod shaders;
pub mod tile;
mod traffic;
use crate::collision::image::DepthNormalMaps;
use crate::collision::{Contact, Contacts};
pub use crate::gpu::layout::link_slots;
use crate::gpu::layout::{positions, vec4s, ClothLayout};
use crate::gpu::GpuContext;
use crate::model::plan::{StepOp, StepPlan};
use crate::model::{Model, State};
use crate::scene::{CollisionMethod, Integrator};
use crate::technique::{Control, PlannedStage, Stage, StageSet, StageTimes, Technique, TechniqueError};
use glam::DVec3;
use std::sync::Arc;
use std::time::Instant;
pub use traffic::bytes_per_vertex_step;
use wgpu::util::DeviceExt;

const COMMON: &str = shaders::PRELUDE;
const WORKGROUP: u32 = 64;

/// Stages with their own GPU timestamps (a pair of query slots each, in this order).
const STAGES: [Stage; 7] = [Stage::Maps, Stage::Forces, Stage::VelocityModification, Stage::Seams, Stage::Integration, Stage::Collision, Stage::Normals];

/// The query slot pair of a timed stage.
fn timestamp_slot(stage: Stage) -> u32 {
    STAGES.iter().position(|s| *s == stage).expect("a timed stage") as u32
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    gravity_dt: [f32; 4],
    box_min: [f32; 4],
    box_max: [f32; 4],
    coeffs: [f32; 4],
    counts: [u32; 4],
    slots: [u32; 4],
    /// x: the sewing damping rate, 1/s (Model::sewing_damping_at_step);
    /// y: the image contact band, m (ImageContactTest::band).
    extra: [f32; 4],
}

/// Which stages of a batched step share a kernel (steps with timestamps
/// always run one kernel per stage, for per-stage times; seams keep every
/// stage apart, their kernels running between integration and collision).
/// A whole step in one workgroup of one dispatch was tried and measured
/// slower on an H100 (docs/results/README.md, "Tried and dropped"); fusing
/// the last velocity-modification pass with integration and collision ended
/// when velocity modification moved after the response.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fusion {
    /// One kernel per stage: the `t1-unfused` ablation.
    None,
    /// Integration and collision in one kernel (`t1`).
    IntegrateCollide,
    /// The tile-resident step of a plain grid piece (src/backends/wgpu_image/tile.rs; the
    /// `t1-tile` ablations); other scenes fuse as `IntegrateCollide`.
    Tile(tile::TileShape),
}

/// A dispatch of one stage's kernel reading bind group (x_in, v_in).
fn kernel(op: usize, stage: Stage, pipeline: &wgpu::ComputePipeline, x_in: usize, v_in: usize, maps: bool) -> Dispatch {
    Dispatch { stage, covers: StageSet::of(&[stage]), ops: op..op + 1, pipeline: pipeline.clone(), group: x_in * 2 + v_in, maps, workgroups: None }
}

/// One kernel launch: its stage (timed as), and the ping-pong bind group it reads.
struct Dispatch {
    stage: Stage,
    /// The stages it does (more than `stage` for a fused kernel).
    covers: StageSet,
    /// The step plan's ops it does, in order (indices into the plan).
    ops: std::ops::Range<usize>,
    pipeline: wgpu::ComputePipeline,
    group: usize,
    maps: bool,
    /// Its workgroup grid; `None`: one thread per vertex in workgroups of 64.
    workgroups: Option<(u32, u32)>,
}

/// What a readback step leaves for `download`.
struct PendingReadback {
    made_maps: bool,
    timestamps: bool,
    started: Instant,
    ran: StageSet,
}

/// The body's maps (shared renderer) and their bind group for the collision kernels.
struct Maps {
    renderer: crate::gpu::maps::MapRenderer,
    collide_group: wgpu::BindGroup,
}

pub struct WgpuTechnique {
    gpu: Arc<GpuContext>,
    n: u32,
    x: [wgpu::Buffer; 2],
    v: [wgpu::Buffer; 2],
    seam_closed: wgpu::Buffer,
    reported: wgpu::Buffer,
    pre: wgpu::Buffer,
    params: wgpu::Buffer,
    params_value: Params,
    /// Bind groups by (x_in parity, v_in parity): x_out/v_out are the others.
    groups: Vec<wgpu::BindGroup>,
    /// The per-stage and fused kernels (src/backends/wgpu_image/build.rs).
    pipelines: build::Pipelines,
    fusion: Fusion,
    /// The registry entry it was made as (t1 or an ablation of it).
    name: &'static str,
    /// The tile-resident step, or why batched steps do without it.
    tile: Result<tile::TileStep, String>,
    /// (cloth, cloth + maps) pipeline layouts, for the tile step's pipelines.
    pipeline_layouts: [wgpu::PipelineLayout; 2],
    maps: Option<Maps>,
    /// Which of x[0]/x[1] and v[0]/v[1] hold the current state.
    cur_x: usize,
    cur_v: usize,
    /// Step number and time of the state on the GPU; `None` before `upload`.
    clock: Option<(u64, f64)>,
    /// What the last step left for `download` when it was a readback step.
    pending: Option<PendingReadback>,
    /// Whether the parameter buffer has been written once.
    params_written: bool,
    passes: u32,
    /// The model's step plan (image collision): the order of the dispatches.
    step_plan: StepPlan,
    /// Forward Euler: the force kernel moves x with the old v, integration only copies it.
    forward_euler: bool,
    /// Whether velocity modification's class 0 (tethers to pins) has any.
    has_seams: bool,
    maps_made_once: bool,
    static_body: bool,
    queries: Option<(wgpu::QuerySet, wgpu::Buffer)>,
    times: StageTimes,
    last_maps: Option<Arc<DepthNormalMaps>>,
    /// The stages that ran in the last encoded step.
    ran_stages: StageSet,
    /// Mappable buffer reused by every readback (grown when too small).
    staging: std::cell::RefCell<Option<wgpu::Buffer>>,
    /// Host seconds encoding + submitting batches, and their steps.
    host_encode: (f64, u64),
}

/// A failure of the technique `name` (t1 or one of its ablations).
fn failed<E: std::fmt::Display>(name: &'static str) -> impl Fn(E) -> TechniqueError {
    move |message| TechniqueError::Failed { technique: name.into(), message: message.to_string() }
}

impl WgpuTechnique {
    /// Whether this technique skins the body on the device for its maps (a
    /// moving human: only joint transforms are uploaded each step).
    pub fn skins_on_device(&self) -> bool {
        self.maps.as_ref().is_some_and(|m| m.renderer.skins_on_device())
    }

    /// Builds the pipelines and uploads the model. Only the image collision
    /// method exists on t1 (it is the technique's definition).
    /// Builds t1 on `gpu`. A backend that cannot compile or validate its
    /// shaders and pipelines (GL's GLSL loads no depth textures) makes t1
    /// unavailable with the validation error as the reason, never a panic.
    pub fn new(gpu: Arc<GpuContext>, model: &Model, collision: CollisionMethod) -> Result<Self, TechniqueError> {
        Self::named("t1", gpu, model, collision)
    }

    /// `new` for the registry entry `name` (t1 or an ablation of it): the
    /// name it reports, records and fails under.
    pub fn named(name: &'static str, gpu: Arc<GpuContext>, model: &Model, collision: CollisionMethod) -> Result<Self, TechniqueError> {
        // Shader translation fails as an internal error, a bad pipeline as a validation one.
        let validation = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let internal = gpu.device.push_error_scope(wgpu::ErrorFilter::Internal);
        let built = Self::build(name, gpu.clone(), model, collision);
        let internal = pollster::block_on(internal.pop());
        let validation = pollster::block_on(validation.pop());
        if let Some(e) = internal.or(validation) {
            return Err(TechniqueError::Unavailable {
                technique: name.into(),
                reason: format!(
                    "the {:?} backend of {} cannot run t1's shaders ({}); use Vulkan (WGPU_BACKEND=vulkan; lavapipe where there is no GPU)",
                    gpu.info.backend,
                    gpu.info.name,
                    e.to_string().lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" ")
                ),
            });
        }
        built
    }

    /// Which kernels batched steps fuse (the ablations measure what fusing saves).
    pub fn with_fusion(mut self, fusion: Fusion) -> Self {
        self.fusion = fusion;
        self
    }

    fn group(&self, x_in: usize, v_in: usize) -> &wgpu::BindGroup {
        &self.groups[x_in * 2 + v_in]
    }

    /// Makes `s` the state on the GPU (the contract's `upload`).
    fn load_state(&mut self, model: &Model, s: &State) {
        let q = &self.gpu.queue;
        self.cur_x = 0;
        self.cur_v = 0;
        q.write_buffer(&self.x[0], 0, bytemuck::cast_slice(&positions(&s.x, model)));
        q.write_buffer(&self.v[0], 0, bytemuck::cast_slice(&vec4s(&s.v)));
        q.write_buffer(&self.seam_closed, 0, bytemuck::cast_slice(&crate::gpu::layout::vertex_seam_flags(model, &s.seam_closed)));
        self.clock = Some((s.step, s.time));
        self.pending = None;
    }

    fn timestamp_writes(&self, stage: Stage) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        let k = timestamp_slot(stage);
        self.queries.as_ref().map(|(set, _)| wgpu::ComputePassTimestampWrites {
            query_set: set,
            beginning_of_pass_write_index: Some(2 * k),
            end_of_pass_write_index: Some(2 * k + 1),
        })
    }

    /// Encodes one whole step. Returns whether maps were made.
    fn encode_step(&mut self, enc: &mut wgpu::CommandEncoder, remake_maps: bool, timestamps: bool) -> bool {
        let mut made = false;
        self.ran_stages = StageSet::EMPTY;
        if let (Some(m), true) = (&self.maps, remake_maps) {
            made = true;
            let slot = self.queries.as_ref().filter(|_| timestamps).map(|(set, _)| (set, 2 * timestamp_slot(Stage::Maps)));
            m.renderer.encode(enc, slot);
        }
        if made {
            self.ran_stages.insert(Stage::Maps);
        }
        let plan = self.plan_step(!timestamps);
        for d in &plan {
            self.ran_stages.extend(d.covers);
        }
        if timestamps {
            // One pass per stage, so each stage gets its own timestamps.
            let mut k = 0;
            while k < plan.len() {
                let stage = plan[k].stage;
                let mut pass =
                    enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(stage.name()), timestamp_writes: self.timestamp_writes(stage) });
                while k < plan.len() && plan[k].stage == stage {
                    self.dispatch(&mut pass, &plan[k]);
                    k += 1;
                }
            }
        } else {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("step"), timestamp_writes: None });
            for d in &plan {
                self.dispatch(&mut pass, d);
            }
        }
        made
    }

    /// The dispatches of one step's compute stages, in order, advancing the
    /// ping-pong parities: each reads bind group (x_in, v_in) and writes the
    /// other buffers. `fused`: integration and collision in one kernel where the scene
    /// allows (steps with timestamps keep them apart, for per-stage times).
    fn plan_step(&mut self, fused: bool) -> Vec<Dispatch> {
        if fused && self.tile.is_ok() {
            return self.plan_tile_step();
        }
        let mut plan = Vec::new();
        let (mut c, mut d) = (self.cur_x, self.cur_v);
        let ops = &self.step_plan.ops;
        let fusable = fused && !self.has_seams && self.maps.is_some() && self.fusion != Fusion::None;
        let mut k = 0;
        while k < ops.len() {
            let op = ops[k];
            match op {
                // forces + velocity update: V[d] -> V[1-d] (forward Euler: X[c] -> X[1-c] too)
                StepOp::Kick => {
                    plan.push(kernel(k, Stage::Forces, &self.pipelines.forces, c, d, false));
                    d = 1 - d;
                    if self.forward_euler {
                        c = 1 - c;
                    }
                }
                StepOp::SeamHold => {
                    plan.push(kernel(k, Stage::Seams, &self.pipelines.seam_hold, c, d, false));
                    d = 1 - d;
                }
                StepOp::Drift if fusable && ops.get(k + 1) == Some(&StepOp::Collide) => {
                    // X[c], V[d] -> X[1-c], V[1-d]; counted as integration and collision.
                    plan.push(Dispatch {
                        covers: StageSet::of(&[Stage::Integration, Stage::Collision]),
                        ops: k..k + 2,
                        ..kernel(k, Stage::Integration, &self.pipelines.integrate_and_collide, c, d, true)
                    });
                    (c, d) = (1 - c, 1 - d);
                    k += 1;
                }
                StepOp::Drift => {
                    plan.push(kernel(k, Stage::Integration, &self.pipelines.integrate, c, d, false));
                    c = 1 - c;
                }
                StepOp::SeamClose => {
                    plan.push(kernel(k, Stage::Seams, &self.pipelines.seam_close, c, d, false));
                    (c, d) = (1 - c, 1 - d);
                }
                // In place on X[c], V[d]: they are the outputs of bind group (1-c, 1-d).
                StepOp::Collide => plan.push(kernel(k, Stage::Collision, &self.pipelines.collide, 1 - c, 1 - d, true)),
                // Velocity modification on the end-of-step state, class by class: X[c], V[d] -> X[1-c], V[1-d] each.
                StepOp::LimitClass { class, .. } => {
                    plan.push(kernel(k, Stage::VelocityModification, &self.pipelines.velocity_modification[class as usize], c, d, false));
                    (c, d) = (1 - c, 1 - d);
                }
                StepOp::LimitJacobi { .. } => {
                    plan.push(kernel(k, Stage::VelocityModification, &self.pipelines.velocity_modification_jacobi, c, d, false));
                    (c, d) = (1 - c, 1 - d);
                }
                StepOp::SeamRejoin => {
                    plan.push(kernel(k, Stage::of_op(op, self.passes), &self.pipelines.seam_rejoin, c, d, false));
                    (c, d) = (1 - c, 1 - d);
                }
            }
            k += 1;
        }
        self.cur_x = c;
        self.cur_v = d;
        plan
    }

    /// The tile-resident step's dispatches: each reads X[c], V[d] and writes
    /// X[1-c], V[1-d]; the head does the plan up to velocity modification,
    /// then each its passes.
    fn plan_tile_step(&mut self) -> Vec<Dispatch> {
        let Ok(t) = &self.tile else { return Vec::new() };
        let ops = &self.step_plan.ops;
        let (mut c, mut d) = (self.cur_x, self.cur_v);
        let classes = self.step_plan.limit_classes.len();
        let mut plan = Vec::new();
        let mut at = 0;
        for (k, (td, pipeline)) in t.dispatches.iter().enumerate() {
            let head = if td.head { ops[at..].iter().take_while(|op| !matches!(op, StepOp::LimitClass { .. })).count() } else { 0 };
            let covered = at..at + head + td.passes as usize * classes;
            at = covered.end;
            let mut covers = if td.head { StageSet::of(&[Stage::Forces, Stage::Integration]) } else { StageSet::EMPTY };
            if td.head && self.maps.is_some() {
                covers.extend(StageSet::of(&[Stage::Collision]));
            }
            if td.passes > 0 {
                covers.insert(Stage::VelocityModification);
            }
            let stage = if k == 0 { Stage::Forces } else { Stage::VelocityModification };
            plan.push(Dispatch { covers, ops: covered, workgroups: Some(t.tiles), ..kernel(0, stage, pipeline, c, d, self.maps.is_some()) });
            (c, d) = (1 - c, 1 - d);
        }
        self.cur_x = c;
        self.cur_v = d;
        plan
    }

    /// The plan's ops as this technique's dispatches do them, in order
    /// (`fused`: as quiet steps fuse and tile them); the state is left as it was.
    pub fn dispatched_ops(&mut self, fused: bool) -> Vec<StepOp> {
        let (x, v) = (self.cur_x, self.cur_v);
        let dispatches = self.plan_step(fused);
        let ops = dispatches.into_iter().flat_map(|d| self.step_plan.ops[d.ops].to_vec()).collect();
        (self.cur_x, self.cur_v) = (x, v);
        ops
    }

    fn dispatch(&self, pass: &mut wgpu::ComputePass<'_>, d: &Dispatch) {
        pass.set_pipeline(&d.pipeline);
        if d.maps {
            if let Some(m) = &self.maps {
                pass.set_bind_group(1, &m.collide_group, &[]);
            }
        }
        pass.set_bind_group(0, &self.groups[d.group], &[]);
        let (gx, gy) = d.workgroups.unwrap_or_else(|| crate::gpu::workgroup_grid(self.n, WORKGROUP));
        pass.dispatch_workgroups(gx, gy, 1);
    }

    fn encode_normals(&self, enc: &mut wgpu::CommandEncoder, timestamps: bool) {
        let mut p = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("normals"),
            timestamp_writes: if timestamps { self.timestamp_writes(Stage::Normals) } else { None },
        });
        p.set_pipeline(&self.pipelines.normals);
        p.set_bind_group(0, self.group(1 - self.cur_x, 0), &[]);
        let (gx, gy) = crate::gpu::workgroup_grid(self.n, WORKGROUP);
        p.dispatch_workgroups(gx, gy, 1);
    }

    /// The step's parameters: the kick (s) and damping share of the step
    /// `step` (leapfrog's first is a half kick with explicit damping).
    fn write_params(&mut self, model: &Model, step: u64, has_maps: bool, write_pre: bool) {
        let kick = if model.sim.integrator == Integrator::Verlet && step == 0 { 0.5 * model.sim.dt } else { model.sim.dt };
        let mut p = self.params_value;
        let g = model.gravity_at_step(step).as_vec3();
        p.gravity_dt = [g.x, g.y, g.z, p.gravity_dt[3]];
        p.extra[0] = model.sewing_damping_at_step(step) as f32;
        p.extra[3] = model.hold_rate_at_step(step) as f32;
        p.coeffs[3] = kick as f32;
        // shaders/wgpu_image/common.wgsl's kicked_velocity takes this share of the damping at the new velocity (f32 bits).
        p.slots[3] = (crate::model::vertex_update::damping_theta(model.sim.integrator, step) as f32).to_bits();
        p.counts[1] = has_maps as u32;
        p.counts[2] = write_pre as u32;
        if bytemuck::bytes_of(&p) != bytemuck::bytes_of(&self.params_value) || !self.params_written {
            self.params_written = true;
            self.gpu.queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&p));
            self.params_value = p;
        }
    }

    /// Uploads the body (moved) and the camera boxes.
    fn update_body(&mut self, model: &Model, control: &Control) {
        let (Some(m), Some(body)) = (&mut self.maps, control.body.as_ref()) else { return };
        let start_time = self.clock.map_or(0.0, |(_, t)| t);
        let bounds = m.renderer.update_body(&self.gpu, model, start_time, body, control.body_velocity.as_deref(), control.body_moved || !self.maps_made_once);
        let (lo, hi) = (bounds.min.as_vec3(), bounds.max.as_vec3());
        self.params_value.box_min = [lo.x, lo.y, lo.z, model.collision.offset as f32];
        self.params_value.box_max = [hi.x, hi.y, hi.z, model.collision.map_resolution as f32];
        self.gpu.queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&self.params_value));
    }
}

impl Technique for WgpuTechnique {
    fn name(&self) -> &'static str {
        self.name
    }

    fn collision(&self) -> CollisionMethod {
        CollisionMethod::Image
    }

    fn device(&self) -> String {
        let tile = match (&self.fusion, &self.tile) {
            (Fusion::Tile(_), Ok(t)) if t.batch.is_some() => {
                format!("; batched steps tile-resident: the whole piece in one workgroup, {} steps a dispatch", t.shape.batch)
            }
            (Fusion::Tile(_), Ok(t)) => format!(
                "; batched steps tile-resident: {0}x{0} tiles, halos {1}",
                t.side,
                t.dispatches.iter().map(|(d, _)| d.halo.to_string()).collect::<Vec<_>>().join("/")
            ),
            (Fusion::Tile(_), Err(reason)) => format!("; tile-resident step not used: {reason}"),
            _ => String::new(),
        };
        format!("{}, f32, wgpu compute{tile}", self.gpu.describe())
    }

    fn stages(&self) -> Vec<PlannedStage> {
        let collision = vec![
            PlannedStage::with(Stage::Maps, if self.static_body { "once" } else { "every step" }),
            PlannedStage::with(Stage::Collision, "image space"),
            PlannedStage::new(Stage::Response),
        ];
        crate::technique::stages_from_plan(&self.step_plan, collision, vec![PlannedStage::with(Stage::Normals, "recorded steps")])
    }

    fn upload(&mut self, model: &Model, state: &State) -> Result<(), TechniqueError> {
        self.load_state(model, state);
        Ok(())
    }

    fn step(&mut self, model: &Model, control: &Control) -> Result<(), TechniqueError> {
        let Some((step, time)) = self.clock else { return Err(TechniqueError::NoState { technique: self.name().into(), what: "step" }) };
        let started = Instant::now();
        let remake = self.maps.is_some() && (!self.maps_made_once || control.body_moved);
        if remake {
            self.update_body(model, control);
        }
        self.write_params(model, step, self.maps.is_some(), control.readback);
        let mut enc = self.gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("step") });
        let timestamps = control.readback && self.queries.is_some();
        let made = self.encode_step(&mut enc, remake, timestamps);
        self.maps_made_once |= made;
        if control.readback {
            self.encode_normals(&mut enc, timestamps);
        }
        self.gpu.queue.submit([enc.finish()]);
        self.clock = Some((step + 1, time + model.sim.dt));
        self.pending = control.readback.then_some(PendingReadback { made_maps: made, timestamps, started, ran: self.ran_stages });
        Ok(())
    }

    fn download(&mut self, model: &Model, state: &mut State, contacts: &mut Contacts) -> Result<(), TechniqueError> {
        let Some((step, time)) = self.clock else { return Err(TechniqueError::NoState { technique: self.name().into(), what: "download" }) };
        let n = self.n as u64;
        let pending = self.pending.take();
        contacts.reset(self.n as usize);
        let v4 = |b: &[u8]| bytemuck::cast_slice::<u8, [f32; 4]>(b).iter().map(|q| DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64)).collect::<Vec<_>>();
        let mut buffers = vec![(&self.x[self.cur_x], 16 * n), (&self.v[self.cur_v], 16 * n), (&self.seam_closed, 4 * n)];
        // The pre-response positions and reported flags exist only after a readback step.
        let detection = pending.as_ref().is_some_and(|_| self.maps.is_some());
        if detection {
            buffers.extend([(&self.pre, 16 * n), (&self.reported, 4 * n)]);
        }
        let (data, stamps) = self.read_back(&buffers, pending.as_ref().is_some_and(|p| p.timestamps))?;
        state.x = v4(&data[0]);
        state.v = v4(&data[1]);
        let closed = bytemuck::cast_slice::<u8, u32>(&data[2]);
        state.seam_closed = crate::gpu::layout::seam_closed_of(model, closed);
        state.step = step;
        state.time = time;
        let Some(pending) = pending else { return Ok(()) };
        if detection {
            contacts.positions = v4(&data[3]);
            for (i, r) in bytemuck::cast_slice::<u8, u32>(&data[4]).iter().enumerate() {
                if *r == 1 {
                    // The response already happened on the GPU; record where it put the vertex.
                    contacts.body[i] = Some(Contact { normal: DVec3::ZERO, target: state.x[i], surface_velocity: DVec3::ZERO });
                }
            }
            if pending.made_maps {
                let maps = self.read_maps()?.map(Arc::new);
                contacts.maps = maps.clone();
                self.last_maps = maps;
            }
        }
        self.times.clear();
        match stamps {
            Some(st) => {
                let period = self.gpu.queue.get_timestamp_period() as f64 * 1e-9;
                for stage in STAGES {
                    let k = 2 * timestamp_slot(stage) as usize;
                    let (a, b) = (st[k], st[k + 1]);
                    // Normals run on every readback step.
                    if (pending.ran.contains(stage) || stage == Stage::Normals) && b > a {
                        self.times.add(stage, (b - a) as f64 * period);
                    }
                }
            }
            None => self.times.add(Stage::Step, pending.started.elapsed().as_secs_f64()),
        }
        Ok(())
    }

    fn stage_times(&self) -> &StageTimes {
        &self.times
    }

    fn advance(&mut self, model: &Model, steps: u64, control: &Control) -> Result<(), TechniqueError> {
        let quiet = Control { readback: false, ..control.clone() };
        // The first step alone (Verlet's half kick, first maps), then batches.
        let moving = self.maps.is_some() && !self.static_body;
        let mut done = 0;
        const BATCH: u64 = 64;
        while done < steps {
            let Some((step, time)) = self.clock else { return Err(TechniqueError::NoState { technique: self.name().into(), what: "advance" }) };
            if step == 0 || moving || !self.maps_made_once && self.maps.is_some() {
                // The first step alone (Verlet's half kick, first maps); a
                // moving body needs its pose uploaded every step.
                let c = quiet.for_device_step_at(model, time, moving);
                self.step(model, &c)?;
                done += 1;
                continue;
            }
            // A batch shares one gravity: it ends where gravity switches on.
            let k = BATCH.min(steps - done).min(model.steps_before_phase_changes(step));
            self.write_params(model, step, self.maps.is_some(), false);
            let encode_start = std::time::Instant::now();
            let mut enc = self.gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("batch") });
            // One compute pass per step: measured on the dev machine, fewer
            // passes per step encode faster, but one pass for the whole
            // batch is slower again (CPU encode time per step with lavapipe:
            // 16.6 us with a pass per kernel, 12 with a pass per step, 18 with
            // one pass per batch).
            match &self.tile {
                // The whole piece in one workgroup: the batch in one dispatch.
                Ok(tile::TileStep { batch: Some(pipeline), tiles, shape, .. }) if k == shape.batch as u64 => {
                    // A batch of whole steps: its ops are the plan's, `shape.batch` times.
                    let d = Dispatch { workgroups: Some(*tiles), ops: 0..0, ..kernel(0, Stage::Step, pipeline, self.cur_x, self.cur_v, self.maps.is_some()) };
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("batch"), timestamp_writes: None });
                    self.dispatch(&mut pass, &d);
                    drop(pass);
                    (self.cur_x, self.cur_v) = (1 - self.cur_x, 1 - self.cur_v);
                }
                _ => {
                    for _ in 0..k {
                        self.encode_step(&mut enc, false, false);
                    }
                }
            }
            self.gpu.queue.submit([enc.finish()]);
            self.host_encode.0 += encode_start.elapsed().as_secs_f64();
            self.host_encode.1 += k;
            self.clock = Some((step + k, time + k as f64 * model.sim.dt));
            self.pending = None;
            done += k;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), TechniqueError> {
        self.gpu.device.poll(wgpu::PollType::wait_indefinitely()).map_err(failed(self.name))?;
        Ok(())
    }

    fn take_host_encode_time(&mut self) -> Option<(f64, u64)> {
        Some(std::mem::take(&mut self.host_encode))
    }

    fn last_maps(&mut self) -> Option<Arc<DepthNormalMaps>> {
        if self.last_maps.is_none() && self.maps_made_once {
            self.last_maps = self.read_maps().ok().flatten().map(Arc::new);
        }
        self.last_maps.clone()
    }
}
