//! The cloth step of the CUDA techniques, written once: t2 and t3 are this
//! pipeline with their own collision stage (a [`DeviceCollision`]): image
//! space on handed-off maps (src/backends/cuda_image) or rays over BVHs (src/backends/cuda_rays).
//!
//! It owns the cloth's device state (positions with 1/m in w, velocities,
//! ping-pong pairs of each), runs forces, seams, integration, the collision
//! stage, velocity modification and the seams' rejoining, one kernel per
//! stage (kernels/cloth/cloth.cu), times stages with CUDA events on readback steps,
//! and batches quiet steps into CUDA graphs.

mod tile;
use super::{BlockMaps, BlockPlan, Bytes, ClothKernels, CudaError, StepParams, BLOCK_MAX_VERTICES};
use crate::collision::image::DepthNormalMaps;
use crate::collision::Contacts;
use crate::gpu::layout::{positions, vec4s, ClothLayout};
use crate::model::plan::{StepOp, StepPlan};
use crate::model::{Model, State};
use crate::scene::{CollisionMethod, Integrator};
use crate::technique::{Control, PlannedStage, Stage, StageTimes, Technique, TechniqueError};
use cudarc::driver::{CudaContext, CudaEvent, CudaSlice, CudaStream};
use glam::DVec3;
use std::sync::Arc;

pub type F32s = CudaSlice<f32>;
pub type U32s = CudaSlice<u32>;

/// What a collision stage sees of the cloth during a step: the positions
/// and velocities after integration (changed in place by the response) and
/// what it needs to compute the cloth's normals.
pub struct ClothView<'a> {
    /// Positions at the step's start (DeviceCollision::wants_step_start; else a stand-in).
    pub x_start: &'a F32s,
    pub x: &'a mut F32s,
    pub v: &'a mut F32s,
    pub normals: &'a mut F32s,
    pub kernels: &'a ClothKernels,
    pub mesh: NormalInputs<'a>,
}

/// What the normals kernel reads besides the positions: each vertex's
/// triangles, and the weld groups (a closed group's members share one normal).
#[derive(Clone, Copy)]
pub struct NormalInputs<'a> {
    /// Triangles of vertex i: tri_list[tri_offsets[i]..tri_offsets[i + 1]].
    pub tri_offsets: &'a U32s,
    pub tri_list: &'a U32s,
    /// Three vertex indices per triangle.
    pub triangles: &'a U32s,
    pub vertex_params: &'a CudaSlice<u8>,
    pub seam_closed: &'a U32s,
}

impl ClothView<'_> {
    /// Cloth vertex normals of the current positions into `normals`.
    pub fn compute_normals(&mut self, s: &CudaStream, p: &StepParams) -> Result<(), CudaError> {
        self.kernels.normals(s, p, self.x, self.normals, self.mesh)
    }
}

/// Per-stage timing events of a step (none on steps nobody reads back).
pub struct StageEvents {
    timing: bool,
    pub recorded: Vec<(Stage, CudaEvent, CudaEvent)>,
}

impl StageEvents {
    pub fn new(timing: bool) -> Self {
        Self { timing, recorded: Vec::new() }
    }
    /// Marks a stage's start (an event where this step is timed).
    pub fn start(&self, s: &CudaStream) -> Result<Option<CudaEvent>, CudaError> {
        if self.timing {
            s.record_event(Some(cudarc::driver::sys::CUevent_flags::CU_EVENT_DEFAULT)).map(Some).map_err(CudaError::driver("a timing event"))
        } else {
            Ok(None)
        }
    }
    /// Ends `stage` begun at `start`.
    pub fn end(&mut self, s: &CudaStream, stage: Stage, start: Option<CudaEvent>) -> Result<(), CudaError> {
        if let Some(a) = start {
            let b = s.record_event(Some(cudarc::driver::sys::CUevent_flags::CU_EVENT_DEFAULT)).map_err(CudaError::driver("a timing event"))?;
            self.recorded.push((stage, a, b));
        }
        Ok(())
    }
}

/// A CUDA technique's collision stage.
pub trait DeviceCollision {
    fn method(&self) -> CollisionMethod;
    /// How it detects, for the device line ("maps by wgpu, copy hand-off").
    fn describe(&self) -> String;
    /// Its stages, in the order they run (after integration and seams).
    fn planned(&self) -> Vec<PlannedStage>;
    /// Whether the next step needs host work (a moving body, maps or BVHs
    /// not made yet): it is then taken on its own, not in a graph batch.
    fn needs_host_step(&self) -> bool;
    /// Whether its stages compute the cloth's normals every step (else the
    /// pipeline computes them on readback steps, as t1 does).
    fn computes_normals(&self) -> bool {
        false
    }
    /// Whether `encode` reads the positions at the step's start (the
    /// proximity contact acts on the step's motion): the pipeline then
    /// copies them aside before the step's first op.
    fn wants_step_start(&self) -> bool {
        false
    }
    /// Host work before one step's kernels: the seconds it took, by stage.
    fn before_step(&mut self, s: &Arc<CudaStream>, model: &Model, control: &Control, step: u64) -> Result<Vec<(Stage, f64)>, CudaError>;
    /// Host work before the steps from `step` are taken, one or a batch
    /// (the pipeline calls it before each; twice for one step changes
    /// nothing): it may ask for the next step on its own (`needs_host_step`).
    fn before_steps(&mut self, _s: &Arc<CudaStream>, _step: u64) -> Result<(), CudaError> {
        Ok(())
    }
    /// Launches detection and response on the cloth after integration.
    /// `readback`: a download follows (keep what it hands out); `record_rays`:
    /// keep every ray.
    fn encode(&mut self, s: &Arc<CudaStream>, p: &StepParams, cloth: ClothView<'_>, events: &mut StageEvents, record_rays: bool) -> Result<(), CudaError>;
    /// After a readback step: what that step's detection found, with the
    /// positions it ran on; `state` is the step's end.
    fn download(&mut self, s: &Arc<CudaStream>, model: &Model, state: &State, contacts: &mut Contacts, made: &[(Stage, f64)]) -> Result<(), CudaError>;
    /// A line for the device description about what it did (rebuilds).
    fn report(&self) -> Option<String> {
        None
    }
    fn last_maps(&mut self) -> Option<Arc<DepthNormalMaps>> {
        None
    }
    /// Its detection as `block_steps` runs it (image space: the maps), or
    /// `None` where the block kernel cannot run it.
    fn block_maps(&self) -> Option<BlockMaps<'_>> {
        None
    }
}

/// What a readback step leaves for `download`.
struct Pending {
    events: Vec<(Stage, CudaEvent, CudaEvent)>,
    host: Vec<(Stage, f64)>,
}

/// The CUDA cloth technique with collision stage `C`.
pub struct CudaCloth<C: DeviceCollision> {
    stream: Arc<CudaStream>,
    kernels: ClothKernels,
    device_name: String,
    params: StepParams,
    x: [F32s; 2],
    v: [F32s; 2],
    vertex_params: CudaSlice<u8>,
    links: CudaSlice<u8>,
    limit_links: CudaSlice<u8>,
    seam_closed: U32s,
    normals: F32s,
    tri_offsets: U32s,
    tri_list: U32s,
    triangles: U32s,
    /// Which of x[0]/x[1] and v[0]/v[1] hold the current state.
    cur_x: usize,
    cur_v: usize,
    collision: Option<C>,
    /// Velocity-modification passes a step.
    passes: u32,
    /// The model's step plan for the collision method: the order of the launches.
    step_plan: StepPlan,
    /// The ops the last encoded step launched (tests/t2.rs checks them against the plan).
    launched: Vec<StepOp>,
    /// The plan's op codes on the device, for `block_steps` (`device_op_codes`).
    block_ops: U32s,
    /// The model's velocity-modification colour classes (a Jacobi pass reads them all).
    limit_classes: u32,
    clock: Option<(u64, f64)>,
    pending: Option<Pending>,
    times: StageTimes,
    /// Batches of steps captured as CUDA graphs, by (x parity, v parity,
    /// steps) at their start, with the parities they end on.
    graphs: std::collections::HashMap<(usize, usize, u64, [u32; 3], u32), (cudarc::driver::CudaGraph, (usize, usize))>,
    /// Why graphs are not used (a capture failed), if so: batches then launch kernel by kernel.
    graphs_off: Option<String>,
    /// Quiet batches of a small cloth in one `block_steps` launch.
    block_batches: bool,
    /// The tile-resident step for quiet steps of a plain grid piece, or why not (`None`: not asked for).
    tile: Option<Result<tile::DeviceTileStep, String>>,
    /// Stand-ins for the maps where there are none.
    stand_in: (F32s, Bytes),
    /// The positions at the step's start, where the collision reads them.
    x_start: F32s,
    name: &'static str,
}

/// The CUDA device (`--gpu N`, else ordinal 0) and a private stream on it, or why not.
pub fn open_device(technique: &str) -> Result<(Arc<CudaStream>, String), TechniqueError> {
    let unavailable = |reason: String| TechniqueError::Unavailable { technique: technique.into(), reason };
    super::driver_available().map_err(|e| e.for_technique(technique))?;
    super::nvrtc_available().map_err(|e| e.for_technique(technique))?;
    let ordinal = crate::gpu::card::cuda_ordinal();
    let ctx = CudaContext::new(ordinal).map_err(|e| unavailable(format!("no CUDA device {ordinal}: {e}")))?;
    let stream = super::private_stream(&ctx).map_err(|e| e.for_technique(technique))?;
    let name = ctx.name().unwrap_or_else(|_| "CUDA device".into());
    // The card by its bus too: on a host of eight alike, the name says nothing.
    let card = crate::gpu::card::cuda_cards().and_then(|c| c.get(ordinal).cloned());
    if let Some(c) = &card {
        crate::gpu::card::opened_on(crate::gpu::card::CardInUse::new(ordinal, c, None));
    }
    let pci = card.and_then(|c| c.pci_bus_id);
    Ok((stream, format!("{name} (card {ordinal}{})", pci.map(|p| format!(" at PCI {p}")).unwrap_or_default())))
}

impl<C: DeviceCollision> CudaCloth<C> {
    /// Compiles and loads the cloth kernels on `stream`'s device, uploads
    /// the model. `collision` is `None` for a scene with nothing to collide with.
    pub fn new(name: &'static str, stream: Arc<CudaStream>, device_name: String, model: &Model, collision: Option<C>) -> Result<Self, TechniqueError> {
        let step_plan = model.step_plan(collision.as_ref().map_or(CollisionMethod::Image, |c| c.method()));
        let failed = |message: String| TechniqueError::Failed { technique: name.into(), message };
        let kernels = ClothKernels::load(stream.context()).map_err(|e| e.for_technique(name))?;
        let layout = ClothLayout::build(model).map_err(|reason| TechniqueError::Unavailable { technique: name.into(), reason })?;
        let n = model.vertex_count();
        let up = |e: cudarc::driver::DriverError| failed(format!("device memory: {e}"));
        let x0 = flat(positions(&model.rest_positions, model));
        let bytes = |v: &[u8]| stream.clone_htod(v).map_err(up);
        let params = StepParams::for_model(model, layout.spring_slots);
        let wants_start = collision.as_ref().is_some_and(|c| c.wants_step_start());
        Ok(Self {
            x: [stream.clone_htod(&x0).map_err(up)?, stream.clone_htod(&x0).map_err(up)?],
            v: [stream.alloc_zeros::<f32>(4 * n).map_err(up)?, stream.alloc_zeros::<f32>(4 * n).map_err(up)?],
            vertex_params: bytes(bytemuck::cast_slice(&layout.vertex_params))?,
            links: bytes(bytemuck::cast_slice(&layout.links))?,
            limit_links: bytes(bytemuck::cast_slice(&layout.limit_links))?,
            seam_closed: stream.alloc_zeros::<u32>(n).map_err(up)?,
            normals: stream.alloc_zeros::<f32>(4 * n).map_err(up)?,
            tri_offsets: stream.clone_htod(&layout.tri_offsets).map_err(up)?,
            tri_list: stream.clone_htod(&layout.tri_list).map_err(up)?,
            triangles: stream.clone_htod(&layout.triangles).map_err(up)?,
            cur_x: 0,
            cur_v: 0,
            collision,
            passes: model.sim.velocity_passes,
            block_ops: stream.clone_htod(&device_op_codes(&step_plan, model.limit_classes() as u32)).map_err(up)?,
            limit_classes: model.limit_classes() as u32,
            step_plan,
            launched: Vec::new(),
            clock: None,
            pending: None,
            times: StageTimes::default(),
            graphs: Default::default(),
            graphs_off: None,
            block_batches: false,
            tile: None,
            stand_in: (stream.alloc_zeros::<f32>(1).map_err(up)?, stream.alloc_zeros::<u8>(4).map_err(up)?),
            x_start: stream.alloc_zeros::<f32>(if wants_start { 4 * n } else { 4 }).map_err(up)?,
            params,
            kernels,
            device_name,
            stream,
            name,
        })
    }

    /// Runs quiet batches of a cloth of at most BLOCK_MAX_VERTICES vertices
    /// whose detection the block kernel runs in one `block_steps` launch
    /// (else as before: CUDA graphs).
    pub fn with_block_batches(mut self, on: bool) -> Self {
        self.block_batches = on;
        self
    }

    /// Whether quiet batches run in `block_steps` now.
    fn block_resident(&self) -> bool {
        self.block_batches && self.params.n as usize <= BLOCK_MAX_VERTICES && self.collision.as_ref().is_none_or(|c| c.block_maps().is_some())
    }

    fn failed(&self, message: impl std::fmt::Display) -> TechniqueError {
        TechniqueError::Failed { technique: self.name.into(), message: message.to_string() }
    }

    fn no_state(&self, what: &'static str) -> TechniqueError {
        TechniqueError::NoState { technique: self.name.into(), what }
    }

    /// `k` quiet steps in one launch of the block-resident kernel, which reads the plan's ops.
    fn block_batch(&mut self, k: u64) -> Result<(), TechniqueError> {
        let plan = BlockPlan { ops: &self.block_ops, steps: k as u32 };
        let maps = self.collision.as_ref().and_then(|c| c.block_maps());
        let (c, d) = (self.cur_x, self.cur_v);
        self.kernels
            .block_steps(
                &self.stream,
                &self.params,
                maps,
                (&self.stand_in.0, &self.stand_in.1),
                &mut self.x[c],
                &mut self.v[d],
                &self.vertex_params,
                &self.links,
                &self.limit_links,
                &mut self.seam_closed,
                plan,
            )
            .map_err(|e| e.for_technique(self.name))
    }

    /// `k` quiet steps as one launch of a graph captured once per (slots, k).
    /// `false` where capture failed: graphs are off from then on, and the
    /// device line says why.
    fn graph_batch(&mut self, k: u64) -> Result<bool, TechniqueError> {
        // A graph holds the parameters it was captured with: gravity and the holds' rate are part of the key.
        let key = (self.cur_x, self.cur_v, k, self.params.gravity.map(f32::to_bits), self.params.hold_rate.to_bits());
        if !self.graphs.contains_key(&key) {
            let stream = self.stream.clone();
            let start = (self.cur_x, self.cur_v);
            let captured = super::capture_graph(&stream, || {
                for _ in 0..k {
                    self.encode_step(&mut StageEvents::new(false), false)?;
                }
                Ok(())
            });
            let end = (self.cur_x, self.cur_v);
            (self.cur_x, self.cur_v) = start;
            match captured {
                Ok(g) => {
                    self.graphs.insert(key, (g, end));
                }
                Err(e) => {
                    self.graphs_off = Some(e.to_string());
                    return Ok(false);
                }
            }
        }
        let (graph, end) = &self.graphs[&key];
        graph.launch().map_err(|e| self.failed(format!("graph launch: {e}")))?;
        (self.cur_x, self.cur_v) = *end;
        Ok(true)
    }

    /// The kernels of one step, in order (ping-pong as t1's plan_step).
    fn encode_step(&mut self, events: &mut StageEvents, record_rays: bool) -> Result<(), CudaError> {
        // Quiet steps (no stage times, no rays to log) of a plain grid piece: tile-resident.
        if !events.timing && !record_rays && matches!(self.tile, Some(Ok(_))) {
            return self.encode_tile_step();
        }
        self.launched.clear();
        if self.collision.as_ref().is_some_and(|c| c.wants_step_start()) {
            self.stream.memcpy_dtod(&self.x[self.cur_x], &mut self.x_start).map_err(CudaError::driver("the step's start"))?;
        }
        for at in 0..self.step_plan.ops.len() {
            let op = self.step_plan.ops[at];
            // The collision times its own stages.
            let timed = if op == StepOp::Collide { None } else { Some(events.start(&self.stream)?) };
            self.launch_op(op, events, record_rays)?;
            if let Some(a) = timed {
                events.end(&self.stream, Stage::of_op(op, self.passes), a)?;
            }
            self.launched.push(op);
        }
        Ok(())
    }

    /// The kernel of one op of the plan, reading the current x and v slots
    /// and making its outputs current.
    fn launch_op(&mut self, op: StepOp, events: &mut StageEvents, record_rays: bool) -> Result<(), CudaError> {
        let p = self.params;
        let k = &self.kernels;
        let s = &self.stream;
        let (c, d) = (self.cur_x, self.cur_v);
        // Two slots of each: take the input and output apart.
        macro_rules! pair {
            ($arr:expr, $i:expr) => {{
                let (a, b) = $arr.split_at_mut(1);
                if $i == 0 {
                    (&a[0], &mut b[0])
                } else {
                    (&b[0], &mut a[0])
                }
            }};
        }
        // Which of x and v the op writes to the other slot.
        let (moves_x, moves_v) = match op {
            StepOp::Kick => {
                let (xi, xo) = pair!(self.x, c);
                let (vi, vo) = pair!(self.v, d);
                k.forces(s, &p, xi, vi, xo, vo, &self.vertex_params, &self.links, &self.seam_closed)?;
                (p.forward_euler == 1, true)
            }
            StepOp::SeamHold => {
                let (vi, vo) = pair!(self.v, d);
                k.seam_hold(s, &p, vi, vo, &self.vertex_params, &self.seam_closed)?;
                (false, true)
            }
            StepOp::Drift => {
                let (xi, xo) = pair!(self.x, c);
                k.integrate(s, &p, xi, &self.v[d], xo)?;
                (true, false)
            }
            StepOp::SeamClose | StepOp::SeamRejoin => {
                let (xi, xo) = pair!(self.x, c);
                let (vi, vo) = pair!(self.v, d);
                k.seam_close(s, &p, xi, vi, xo, vo, &self.vertex_params, &mut self.seam_closed, op == StepOp::SeamRejoin)?;
                (true, true)
            }
            StepOp::Collide => {
                if let Some(col) = &mut self.collision {
                    let view = ClothView {
                        x_start: &self.x_start,
                        x: &mut self.x[c],
                        v: &mut self.v[d],
                        normals: &mut self.normals,
                        kernels: k,
                        mesh: NormalInputs {
                            tri_offsets: &self.tri_offsets,
                            tri_list: &self.tri_list,
                            triangles: &self.triangles,
                            vertex_params: &self.vertex_params,
                            seam_closed: &self.seam_closed,
                        },
                    };
                    col.encode(s, &p, view, events, record_rays)?;
                }
                (false, false)
            }
            StepOp::LimitClass { class, .. } => {
                let (xi, xo) = pair!(self.x, c);
                let (vi, vo) = pair!(self.v, d);
                k.velocity_modification(s, &p, crate::cuda::LimitLaunch::Class(class), xi, vi, xo, vo, &self.limit_links)?;
                (true, true)
            }
            StepOp::LimitJacobi { .. } => {
                let (xi, xo) = pair!(self.x, c);
                let (vi, vo) = pair!(self.v, d);
                k.velocity_modification(s, &p, crate::cuda::LimitLaunch::Jacobi { classes: self.limit_classes }, xi, vi, xo, vo, &self.limit_links)?;
                (true, true)
            }
        };
        self.cur_x = if moves_x { 1 - c } else { c };
        self.cur_v = if moves_v { 1 - d } else { d };
        Ok(())
    }
}

/// The plan's op codes as `block_steps` reads them: a Jacobi pass carries
/// the model's colour classes in its upper bits (a class op, its class).
fn device_op_codes(plan: &StepPlan, limit_classes: u32) -> Vec<u32> {
    plan.ops.iter().map(|op| if let StepOp::LimitJacobi { .. } = op { op.code() | (limit_classes << 8) } else { op.code() }).collect()
}

fn flat(v: Vec<[f32; 4]>) -> Vec<f32> {
    v.into_iter().flatten().collect()
}

/// Host copies of a device buffer of Vec4s as vectors (xyz).
pub fn vec3s(f: &[f32]) -> Vec<DVec3> {
    f.chunks_exact(4).map(|q| DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64)).collect()
}

impl<C: DeviceCollision> CudaCloth<C> {
    /// The plan's ops the last per-kernel step launched, in order.
    pub fn launched_ops(&self) -> &[StepOp] {
        &self.launched
    }
}

impl<C: DeviceCollision> Technique for CudaCloth<C> {
    fn name(&self) -> &'static str {
        self.name
    }

    fn collision(&self) -> CollisionMethod {
        self.collision.as_ref().map_or(CollisionMethod::Image, |c| c.method())
    }

    fn device(&self) -> String {
        let batches = match &self.graphs_off {
            _ if self.block_resident() => "batches in one block-resident launch (block_steps)".to_string(),
            None => "batches as CUDA graphs".to_string(),
            Some(why) => format!("batches kernel by kernel ({why})"),
        };
        let mut line = format!("{}, f32, CUDA (NVRTC), {batches}", self.device_name);
        match &self.tile {
            Some(Ok(t)) => line.push_str(&format!(
                "; quiet steps tile-resident: {0}x{0} tiles, halos {1}",
                t.launches.first().map_or(0, |(_, l)| l.tile),
                t.launches.iter().map(|(d, _)| d.halo.to_string()).collect::<Vec<_>>().join("/")
            )),
            Some(Err(reason)) => line.push_str(&format!("; tile-resident step not used: {reason}")),
            None => {}
        }
        if let Some(c) = &self.collision {
            line.push_str("; ");
            line.push_str(&c.describe());
            if let Some(r) = c.report() {
                line.push_str("; ");
                line.push_str(&r);
            }
        }
        line
    }

    fn stages(&self) -> Vec<PlannedStage> {
        let collision = self.collision.as_ref().map(|c| c.planned()).unwrap_or_default();
        crate::technique::stages_from_plan(&self.step_plan, collision, vec![PlannedStage::with(Stage::Normals, "recorded steps")])
    }

    fn upload(&mut self, model: &Model, state: &State) -> Result<(), TechniqueError> {
        let s = &self.stream;
        let up = |e: cudarc::driver::DriverError| TechniqueError::Failed { technique: self.name.into(), message: format!("upload: {e}") };
        s.memcpy_htod(&flat(positions(&state.x, model)), &mut self.x[0]).map_err(up)?;
        s.memcpy_htod(&flat(vec4s(&state.v)), &mut self.v[0]).map_err(up)?;
        s.memcpy_htod(&crate::gpu::layout::vertex_seam_flags(model, &state.seam_closed), &mut self.seam_closed).map_err(up)?;
        (self.cur_x, self.cur_v) = (0, 0);
        self.clock = Some((state.step, state.time));
        self.pending = None;
        Ok(())
    }

    fn step(&mut self, model: &Model, control: &Control) -> Result<(), TechniqueError> {
        let Some((step, time)) = self.clock else { return Err(self.no_state("step")) };
        let host = match &mut self.collision {
            Some(c) => {
                c.before_steps(&self.stream, step).and_then(|_| c.before_step(&self.stream, model, control, step)).map_err(|e| e.for_technique(self.name))?
            }
            None => Vec::new(),
        };
        self.params.kick = if model.sim.integrator == Integrator::Verlet && step == 0 { 0.5 * model.sim.dt } else { model.sim.dt } as f32;
        self.params.gravity = model.gravity_at_step(step).as_vec3().to_array();
        self.params.sewing_damping = model.sewing_damping_at_step(step) as f32;
        self.params.hold_rate = model.hold_rate_at_step(step) as f32;
        self.params.damping_theta = crate::model::vertex_update::damping_theta(model.sim.integrator, step) as f32;
        self.params.write_pre = control.readback as u32;
        let mut events = StageEvents::new(control.readback);
        self.encode_step(&mut events, control.record_rays && control.readback).map_err(|e| self.failed(e))?;
        if control.readback && !self.collision.as_ref().is_some_and(|c| c.computes_normals()) {
            // Recorded steps carry the normals of the step's end.
            let a = events.start(&self.stream).map_err(|e| self.failed(e))?;
            let mesh = NormalInputs {
                tri_offsets: &self.tri_offsets,
                tri_list: &self.tri_list,
                triangles: &self.triangles,
                vertex_params: &self.vertex_params,
                seam_closed: &self.seam_closed,
            };
            self.kernels.normals(&self.stream, &self.params, &self.x[self.cur_x], &mut self.normals, mesh).map_err(|e| self.failed(e))?;
            events.end(&self.stream, Stage::Normals, a).map_err(|e| self.failed(e))?;
        }
        self.clock = Some((step + 1, time + model.sim.dt));
        self.pending = control.readback.then_some(Pending { events: events.recorded, host });
        Ok(())
    }

    fn download(&mut self, model: &Model, state: &mut State, contacts: &mut Contacts) -> Result<(), TechniqueError> {
        let Some((step, time)) = self.clock else { return Err(self.no_state("download")) };
        let s = &self.stream;
        let down = |e: CudaError| TechniqueError::Failed { technique: self.name.into(), message: format!("download: {e}") };
        let copy = CudaError::driver;
        state.x = vec3s(&s.clone_dtoh(&self.x[self.cur_x]).map_err(copy("positions")).map_err(down)?);
        state.v = vec3s(&s.clone_dtoh(&self.v[self.cur_v]).map_err(copy("velocities")).map_err(down)?);
        let closed = s.clone_dtoh(&self.seam_closed).map_err(copy("seam flags")).map_err(down)?;
        state.seam_closed = crate::gpu::layout::seam_closed_of(model, &closed);
        state.step = step;
        state.time = time;
        contacts.reset(model.vertex_count());
        let Some(pending) = self.pending.take() else { return Ok(()) };
        if let Some(c) = &mut self.collision {
            c.download(s, model, state, contacts, &pending.host).map_err(down)?;
        }
        s.synchronize().map_err(copy("the stream")).map_err(down)?;
        self.times.clear();
        for (stage, secs) in &pending.host {
            self.times.add(*stage, *secs);
        }
        for (stage, a, b) in &pending.events {
            let ms = a.elapsed_ms(b).map_err(copy("a stage's time")).map_err(down)?;
            self.times.add(*stage, ms as f64 * 1e-3);
        }
        Ok(())
    }

    fn stage_times(&self) -> &StageTimes {
        &self.times
    }

    fn advance(&mut self, model: &Model, steps: u64, control: &Control) -> Result<(), TechniqueError> {
        let quiet = Control { readback: false, record_rays: false, ..control.clone() };
        let moving = model.body.is_present() && !model.body.is_static();
        let mut done = 0;
        // Steps per captured graph: small cloths are bound by launches (one
        // graph launch instead of about ten kernel launches per step).
        const BATCH: u64 = 64;
        while done < steps {
            let Some((step, time)) = self.clock else { return Err(self.no_state("advance")) };
            if let Some(c) = &mut self.collision {
                c.before_steps(&self.stream, step).map_err(|e| e.for_technique(self.name))?;
            }
            let per_step = self.collision.as_ref().is_some_and(|c| c.needs_host_step());
            if step == 0 || per_step || self.graphs_off.is_some() {
                // Verlet's half kick, the first maps or BVHs, a moving body's
                // pose (host work every step): one step at a time.
                let c = quiet.for_device_step_at(model, time, moving);
                self.step(model, &c)?;
                done += 1;
                continue;
            }
            // A batch shares one gravity: it ends where gravity switches on.
            let k = BATCH.min(steps - done).min(model.steps_before_phase_changes(step));
            self.params.kick = model.sim.dt as f32;
            self.params.gravity = model.gravity_at_step(step).as_vec3().to_array();
            self.params.sewing_damping = model.sewing_damping_at_step(step) as f32;
            self.params.hold_rate = model.hold_rate_at_step(step) as f32;
            self.params.damping_theta = crate::model::vertex_update::damping_theta(model.sim.integrator, 1) as f32;
            self.params.write_pre = 0;
            if self.block_resident() {
                self.block_batch(k)?;
            } else if !self.graph_batch(k)? {
                continue;
            }
            self.clock = Some((step + k, time + k as f64 * model.sim.dt));
            self.pending = None;
            done += k;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), TechniqueError> {
        self.stream.synchronize().map_err(|e| self.failed(e))?;
        Ok(())
    }

    fn last_maps(&mut self) -> Option<Arc<DepthNormalMaps>> {
        self.collision.as_mut().and_then(|c| c.last_maps())
    }
}
