//! Technique 2 (`t2`): the cloth in CUDA kernels (kernels/cloth.cu, through
//! cudarc and NVRTC), image-space collision on the body's maps rendered by
//! wgpu (the shared renderer, src/gpu/maps.rs) and handed to CUDA.
//!
//! The hand-off here is `copy`: texture -> wgpu buffer -> host -> CUDA
//! (`cuMemcpyHtoD`), timed as its own stage. The zero-copy `shared` path
//! (an exportable Vulkan buffer imported into CUDA) is not built yet: asking
//! for it is refused by the device set-up (gpu::DeviceNeeds).

use crate::collision::image::DepthNormalMaps;
use crate::collision::{Contact, Contacts};
use crate::cuda::{ClothKernels, MapParams, StepParams};
use crate::gpu::layout::{positions, vec4s, ClothLayout};
use crate::gpu::maps::MapRenderer;
use crate::gpu::{DeviceNeeds, GpuContext};
use crate::model::{Model, State, LIMIT_COLOURS};
use crate::scene::{CollisionMethod, Integrator};
use crate::technique::{Control, PlannedStage, Stage, StageTimes, Technique, TechniqueError};
use cudarc::driver::{CudaContext, CudaSlice, CudaStream};
use glam::DVec3;
use std::sync::Arc;
use std::time::Instant;

const NAME: &str = "t2";

fn failed(message: impl std::fmt::Display) -> TechniqueError {
    TechniqueError::Failed { technique: NAME.into(), message: message.to_string() }
}

fn unavailable(reason: impl std::fmt::Display) -> TechniqueError {
    TechniqueError::Unavailable { technique: NAME.into(), reason: reason.to_string() }
}

/// The body's maps: rendered by wgpu, copied to CUDA.
struct Maps {
    gpu: Arc<GpuContext>,
    renderer: MapRenderer,
    params: MapParams,
    front_depth: CudaSlice<f32>,
    back_depth: CudaSlice<f32>,
    front_normal: CudaSlice<u8>,
    back_normal: CudaSlice<u8>,
    made_once: bool,
    last: Option<Arc<DepthNormalMaps>>,
}

/// What a readback step leaves for `download`.
struct Pending {
    made_maps: bool,
    /// (stage, start, end) CUDA events, for per-stage times.
    events: Vec<(Stage, cudarc::driver::CudaEvent, cudarc::driver::CudaEvent)>,
    /// Host seconds spent rendering and handing off the maps.
    maps_s: (f64, f64),
}

pub struct CudaTechnique {
    stream: Arc<CudaStream>,
    kernels: ClothKernels,
    device_name: String,
    params: StepParams,
    x: [CudaSlice<f32>; 2],
    v: [CudaSlice<f32>; 2],
    vertex_params: CudaSlice<u8>,
    links: CudaSlice<u8>,
    limit_links: CudaSlice<u8>,
    seam_closed: CudaSlice<u32>,
    reported: CudaSlice<u32>,
    pre: CudaSlice<f32>,
    normals: CudaSlice<f32>,
    tri_offsets: CudaSlice<u32>,
    tri_list: CudaSlice<u32>,
    triangles: CudaSlice<u32>,
    /// Which of x[0]/x[1] and v[0]/v[1] hold the current state.
    cur_x: usize,
    cur_v: usize,
    maps: Option<Maps>,
    static_body: bool,
    has_seams: bool,
    has_tethers: bool,
    passes: u32,
    clock: Option<(u64, f64)>,
    pending: Option<Pending>,
    times: StageTimes,
    /// Batches of steps captured as CUDA graphs, by (x parity, v parity,
    /// steps) at their start, with the parities they end on.
    graphs: std::collections::HashMap<(usize, usize, u64), (cudarc::driver::CudaGraph, (usize, usize))>,
    /// Why graphs are not used (a capture failed), if so: batches then launch kernel by kernel.
    graphs_off: Option<String>,
}

impl CudaTechnique {
    /// Opens the CUDA device (ordinal 0) and, for a scene with a body, the
    /// wgpu device that renders its maps; compiles and loads the kernels;
    /// uploads the model.
    pub fn new(model: &Model, collision: CollisionMethod) -> Result<Self, TechniqueError> {
        if collision != CollisionMethod::Image && model.body.is_present() {
            return Err(unavailable(format!("t2 detects collisions in image space only; use --collision image (got {})", collision.name())));
        }
        crate::cuda::driver_available().map_err(unavailable)?;
        crate::cuda::nvrtc_available().map_err(unavailable)?;
        let ctx = CudaContext::new(0).map_err(|e| unavailable(format!("no CUDA device: {e}")))?;
        let stream = crate::cuda::private_stream(&ctx).map_err(failed)?;
        let kernels = ClothKernels::load(&ctx).map_err(failed)?;
        let device_name = ctx.name().unwrap_or_else(|_| "CUDA device".into());
        let layout = ClothLayout::build(model).map_err(unavailable)?;
        let n = model.vertex_count();
        let up = |e: cudarc::driver::DriverError| failed(format!("device memory: {e}"));
        let x0 = positions(&model.rest_positions, model);
        let flat = |v: &[[f32; 4]]| v.iter().flatten().copied().collect::<Vec<f32>>();
        let bytes = |v: &[u8]| stream.clone_htod(v).map_err(up);
        let x = [stream.clone_htod(&flat(&x0)).map_err(up)?, stream.clone_htod(&flat(&x0)).map_err(up)?];
        let v = [stream.alloc_zeros::<f32>(4 * n).map_err(up)?, stream.alloc_zeros::<f32>(4 * n).map_err(up)?];
        let maps = if model.body.is_present() {
            let gpu = GpuContext::shared_for(DeviceNeeds::Wgpu).map_err(|e| unavailable(format!("the maps' renderer: {e}")))?;
            let renderer = MapRenderer::new(&gpu, model);
            let texels = (model.collision.map_resolution as usize).pow(2);
            Some(Maps {
                gpu,
                renderer,
                params: MapParams { resolution: model.collision.map_resolution, view_axis: model.view_axis as u32, ..Default::default() },
                front_depth: stream.alloc_zeros::<f32>(texels).map_err(up)?,
                back_depth: stream.alloc_zeros::<f32>(texels).map_err(up)?,
                front_normal: stream.alloc_zeros::<u8>(4 * texels).map_err(up)?,
                back_normal: stream.alloc_zeros::<u8>(4 * texels).map_err(up)?,
                made_once: false,
                last: None,
            })
        } else {
            None
        };
        let g = model.sim.gravity;
        let params = StepParams {
            gravity: [g[0] as f32, g[1] as f32, g[2] as f32],
            dt: model.sim.dt as f32,
            kick: model.sim.dt as f32,
            tau: model.sim.tau as f32,
            mu: model.collision.friction_coefficient as f32,
            resilience: model.collision.resilience as f32,
            offset: model.collision.offset as f32,
            n: n as u32,
            slots: layout.spring_slots,
            forward_euler: (model.sim.integrator == Integrator::ForwardEuler) as u32,
            write_pre: 0,
        };
        Ok(Self {
            vertex_params: bytes(bytemuck::cast_slice(&layout.vertex_params))?,
            links: bytes(bytemuck::cast_slice(&layout.links))?,
            limit_links: bytes(bytemuck::cast_slice(&layout.limit_links))?,
            seam_closed: stream.alloc_zeros::<u32>(n).map_err(up)?,
            reported: stream.alloc_zeros::<u32>(n).map_err(up)?,
            pre: stream.alloc_zeros::<f32>(4 * n).map_err(up)?,
            normals: stream.alloc_zeros::<f32>(4 * n).map_err(up)?,
            tri_offsets: stream.clone_htod(&layout.tri_offsets).map_err(up)?,
            tri_list: stream.clone_htod(&layout.tri_list).map_err(up)?,
            triangles: stream.clone_htod(&layout.triangles).map_err(up)?,
            x,
            v,
            cur_x: 0,
            cur_v: 0,
            maps,
            static_body: model.body.is_static(),
            has_seams: !model.seams.is_empty(),
            has_tethers: model.limit_colour_offsets[1] > 0,
            passes: model.sim.velocity_passes,
            clock: None,
            pending: None,
            times: StageTimes::default(),
            graphs: Default::default(),
            graphs_off: None,
            params,
            kernels,
            device_name,
            stream,
        })
    }

    /// Renders the body's maps with wgpu and copies them to CUDA (the
    /// `copy` hand-off). Returns the seconds of each: the render (until the
    /// GPU finished it), and the hand-off (texture -> buffer -> host -> CUDA).
    fn update_maps(&mut self, model: &Model, control: &Control) -> Result<(f64, f64), TechniqueError> {
        let (Some(m), Some(body)) = (&mut self.maps, control.body.as_deref()) else { return Ok((0.0, 0.0)) };
        let t0 = Instant::now();
        let bounds = m.renderer.update_body(&m.gpu, model, body, control.body_moved || !m.made_once);
        let mut enc = m.gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("t2 maps") });
        m.renderer.encode(&mut enc, None);
        m.gpu.queue.submit([enc.finish()]);
        m.gpu.device.poll(wgpu::PollType::wait_indefinitely()).map_err(failed)?;
        let rendered = Instant::now();
        let maps = m.renderer.read(&m.gpu).map_err(failed)?;
        let s = &self.stream;
        let to = |e: cudarc::driver::DriverError| failed(format!("map hand-off: {e}"));
        s.memcpy_htod(&maps.front_depth, &mut m.front_depth).map_err(to)?;
        s.memcpy_htod(&maps.back_depth, &mut m.back_depth).map_err(to)?;
        s.memcpy_htod(bytemuck::cast_slice::<[u8; 4], u8>(&maps.front_normal), &mut m.front_normal).map_err(to)?;
        s.memcpy_htod(bytemuck::cast_slice::<[u8; 4], u8>(&maps.back_normal), &mut m.back_normal).map_err(to)?;
        s.synchronize().map_err(to)?;
        let (lo, hi) = (bounds.min.as_vec3(), bounds.max.as_vec3());
        m.params.box_min = [lo.x, lo.y, lo.z];
        m.params.box_max = [hi.x, hi.y, hi.z];
        m.made_once = true;
        m.last = Some(Arc::new(maps));
        Ok((rendered.duration_since(t0).as_secs_f64(), rendered.elapsed().as_secs_f64()))
    }

    /// The kernels of one step, in order (ping-pong as t1's plan_step).
    /// With `events`, each stage is bracketed by timing events.
    fn encode_step(&mut self, events: Option<&mut Vec<(Stage, cudarc::driver::CudaEvent, cudarc::driver::CudaEvent)>>) -> Result<(), TechniqueError> {
        let timing = events.is_some();
        let mut recorded = Vec::new();
        let flags = Some(cudarc::driver::sys::CUevent_flags::CU_EVENT_DEFAULT);
        // A timing event where this step is timed, else none (batched steps).
        let ev = |s: &CudaStream| s.record_event(flags).map_err(failed);
        let mark = |s: &CudaStream| if timing { ev(s).map(Some) } else { Ok(None) };
        let p = self.params;
        let k = &self.kernels;
        let s = &self.stream;
        let (mut c, mut d) = (self.cur_x, self.cur_v);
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
        let start = mark(s)?;
        {
            let (xi, xo) = pair!(self.x, c);
            let (vi, vo) = pair!(self.v, d);
            k.forces(s, &p, xi, vi, xo, vo, &self.vertex_params, &self.links, &self.seam_closed).map_err(failed)?;
        }
        d = 1 - d;
        if p.forward_euler == 1 {
            c = 1 - c;
        }
        if let Some(a) = start {
            recorded.push((Stage::Forces, a, ev(s)?));
        }
        if self.has_seams {
            let a = mark(s)?;
            let (vi, vo) = pair!(self.v, d);
            k.seam_hold(s, &p, vi, vo, &self.vertex_params, &self.seam_closed).map_err(failed)?;
            d = 1 - d;
            if let Some(a) = a {
                recorded.push((Stage::Seams, a, ev(s)?));
            }
        }
        let a = mark(s)?;
        {
            let (xi, xo) = pair!(self.x, c);
            k.integrate(s, &p, xi, &self.v[d], xo).map_err(failed)?;
        }
        c = 1 - c;
        if let Some(a) = a {
            recorded.push((Stage::Integration, a, ev(s)?));
        }
        if self.has_seams {
            let a = mark(s)?;
            let (xi, xo) = pair!(self.x, c);
            let (vi, vo) = pair!(self.v, d);
            k.seam_close(s, &p, xi, vi, xo, vo, &self.vertex_params, &mut self.seam_closed, false).map_err(failed)?;
            (c, d) = (1 - c, 1 - d);
            if let Some(a) = a {
                recorded.push((Stage::Seams, a, ev(s)?));
            }
        }
        if let Some(m) = &self.maps {
            let a = mark(s)?;
            let (xs, vs) = (&mut self.x[c], &mut self.v[d]);
            k.collide(s, &p, &m.params, (&m.front_depth, &m.back_depth, &m.front_normal, &m.back_normal), xs, vs, &mut self.reported, &mut self.pre)
                .map_err(failed)?;
            if let Some(a) = a {
                recorded.push((Stage::Collision, a, ev(s)?));
            }
        }
        let first_class = if self.has_tethers { 0 } else { 1 };
        if self.passes > 0 {
            let a = mark(s)?;
            for _ in 0..self.passes {
                for class in first_class..LIMIT_COLOURS as u32 {
                    let (xi, xo) = pair!(self.x, c);
                    let (vi, vo) = pair!(self.v, d);
                    k.velocity_modification_class(s, &p, class, xi, vi, xo, vo, &self.limit_links).map_err(failed)?;
                    (c, d) = (1 - c, 1 - d);
                }
            }
            if let Some(a) = a {
                recorded.push((Stage::VelocityModification, a, ev(s)?));
            }
        }
        if self.has_seams {
            let a = mark(s)?;
            let (xi, xo) = pair!(self.x, c);
            let (vi, vo) = pair!(self.v, d);
            k.seam_close(s, &p, xi, vi, xo, vo, &self.vertex_params, &mut self.seam_closed, true).map_err(failed)?;
            (c, d) = (1 - c, 1 - d);
            if let Some(a) = a {
                recorded.push((Stage::Seams, a, ev(s)?));
            }
        }
        self.cur_x = c;
        self.cur_v = d;
        if let Some(out) = events {
            out.extend(recorded);
        }
        Ok(())
    }
}

impl Technique for CudaTechnique {
    fn name(&self) -> &'static str {
        NAME
    }

    fn collision(&self) -> CollisionMethod {
        CollisionMethod::Image
    }

    fn device(&self) -> String {
        let batches = match &self.graphs_off {
            None => "batches as CUDA graphs".to_string(),
            Some(why) => format!("batches kernel by kernel ({why})"),
        };
        format!("{}, f32, CUDA (NVRTC), {batches}; maps by wgpu, copy hand-off", self.device_name)
    }

    fn stages(&self) -> Vec<PlannedStage> {
        let mut s = vec![PlannedStage::new(Stage::Forces), PlannedStage::new(Stage::Integration)];
        if self.has_seams {
            s.push(PlannedStage::new(Stage::Seams));
        }
        if self.maps.is_some() {
            let when = if self.static_body { "once" } else { "every step" };
            s.push(PlannedStage::with(Stage::Maps, format!("wgpu, {when}")));
            s.push(PlannedStage::with(Stage::MapHandoff, format!("copy through the host, {when}")));
            s.push(PlannedStage::with(Stage::Collision, "image space"));
            s.push(PlannedStage::new(Stage::Response));
        }
        if self.passes > 0 {
            s.push(PlannedStage::with(Stage::VelocityModification, format!("{} passes, after the response", self.passes)));
        }
        s.push(PlannedStage::with(Stage::Normals, "recorded steps"));
        s
    }

    fn upload(&mut self, model: &Model, state: &State) -> Result<(), TechniqueError> {
        let s = &self.stream;
        let up = |e: cudarc::driver::DriverError| failed(format!("upload: {e}"));
        let flat = |v: Vec<[f32; 4]>| v.into_iter().flatten().collect::<Vec<f32>>();
        s.memcpy_htod(&flat(positions(&state.x, model)), &mut self.x[0]).map_err(up)?;
        s.memcpy_htod(&flat(vec4s(&state.v)), &mut self.v[0]).map_err(up)?;
        let mut closed = vec![0u32; model.vertex_count()];
        for (p, c) in model.seams.iter().zip(&state.seam_closed) {
            if *c {
                closed[p.a as usize] = 1;
                closed[p.b as usize] = 1;
            }
        }
        s.memcpy_htod(&closed, &mut self.seam_closed).map_err(up)?;
        (self.cur_x, self.cur_v) = (0, 0);
        self.clock = Some((state.step, state.time));
        self.pending = None;
        Ok(())
    }

    fn step(&mut self, model: &Model, control: &Control) -> Result<(), TechniqueError> {
        let Some((step, time)) = self.clock else { return Err(TechniqueError::NoState { technique: NAME.into(), what: "step" }) };
        let remake = self.maps.as_ref().is_some_and(|m| !m.made_once || control.body_moved);
        let maps_s = if remake { self.update_maps(model, control)? } else { (0.0, 0.0) };
        self.params.kick = if model.sim.integrator == Integrator::Verlet && step == 0 { 0.5 * model.sim.dt } else { model.sim.dt } as f32;
        self.params.write_pre = control.readback as u32;
        let mut events = Vec::new();
        self.encode_step(control.readback.then_some(&mut events))?;
        if control.readback {
            let a = self.stream.record_event(Some(cudarc::driver::sys::CUevent_flags::CU_EVENT_DEFAULT)).map_err(failed)?;
            self.kernels
                .normals(&self.stream, &self.params, &self.x[self.cur_x], &mut self.normals, &self.tri_offsets, &self.tri_list, &self.triangles)
                .map_err(failed)?;
            let b = self.stream.record_event(Some(cudarc::driver::sys::CUevent_flags::CU_EVENT_DEFAULT)).map_err(failed)?;
            events.push((Stage::Normals, a, b));
        }
        self.clock = Some((step + 1, time + model.sim.dt));
        self.pending = control.readback.then_some(Pending { made_maps: remake, events, maps_s });
        Ok(())
    }

    fn download(&mut self, model: &Model, state: &mut State, contacts: &mut Contacts) -> Result<(), TechniqueError> {
        let Some((step, time)) = self.clock else { return Err(TechniqueError::NoState { technique: NAME.into(), what: "download" }) };
        let s = &self.stream;
        let down = |e: cudarc::driver::DriverError| failed(format!("download: {e}"));
        let v4 = |f: Vec<f32>| f.chunks_exact(4).map(|q| DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64)).collect::<Vec<_>>();
        state.x = v4(s.clone_dtoh(&self.x[self.cur_x]).map_err(down)?);
        state.v = v4(s.clone_dtoh(&self.v[self.cur_v]).map_err(down)?);
        let closed = s.clone_dtoh(&self.seam_closed).map_err(down)?;
        state.seam_closed = model.seams.iter().map(|p| closed[p.a as usize] == 1).collect();
        state.step = step;
        state.time = time;
        contacts.reset(model.vertex_count());
        let Some(pending) = self.pending.take() else { return Ok(()) };
        if let Some(m) = &self.maps {
            contacts.positions = v4(s.clone_dtoh(&self.pre).map_err(down)?);
            for (i, r) in s.clone_dtoh(&self.reported).map_err(down)?.iter().enumerate() {
                if *r == 1 {
                    // The response already happened on the device; record where it put the vertex.
                    contacts.body[i] = Some(Contact { normal: DVec3::ZERO, target: state.x[i], surface_velocity: DVec3::ZERO });
                }
            }
            if pending.made_maps {
                contacts.maps = m.last.clone();
            }
        }
        s.synchronize().map_err(down)?;
        self.times.clear();
        if pending.made_maps {
            self.times.add(Stage::Maps, pending.maps_s.0);
            self.times.add(Stage::MapHandoff, pending.maps_s.1);
        }
        for (stage, a, b) in &pending.events {
            let ms = a.elapsed_ms(b).map_err(down)?;
            self.times.add(*stage, ms as f64 * 1e-3);
        }
        Ok(())
    }

    fn stage_times(&self) -> &StageTimes {
        &self.times
    }

    fn advance(&mut self, model: &Model, steps: u64, control: &Control) -> Result<(), TechniqueError> {
        let quiet = Control { readback: false, ..control.clone() };
        let moving = self.maps.is_some() && !self.static_body;
        let mut done = 0;
        // Steps per captured graph: small cloths are bound by launches (one
        // graph launch instead of about ten kernel launches per step).
        const BATCH: u64 = 64;
        while done < steps {
            let Some((step, time)) = self.clock else { return Err(TechniqueError::NoState { technique: NAME.into(), what: "advance" }) };
            let first_maps = self.maps.as_ref().is_some_and(|m| !m.made_once);
            if step == 0 || moving || first_maps || self.graphs_off.is_some() {
                // Verlet's half kick, the first maps, a moving body's pose
                // (maps every step): one step at a time.
                let c = quiet.for_step_at(model, time, moving);
                self.step(model, &c)?;
                done += 1;
                continue;
            }
            let k = BATCH.min(steps - done);
            self.params.kick = model.sim.dt as f32;
            self.params.write_pre = 0;
            let key = (self.cur_x, self.cur_v, k);
            if !self.graphs.contains_key(&key) {
                let stream = self.stream.clone();
                let start = (self.cur_x, self.cur_v);
                let captured = crate::cuda::capture_graph(&stream, || {
                    for _ in 0..k {
                        self.encode_step(None).map_err(|e| e.to_string())?;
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
                        // Kernel by kernel from now on, and say why in the device line.
                        self.graphs_off = Some(e);
                        continue;
                    }
                }
            }
            let (graph, end) = &self.graphs[&key];
            graph.launch().map_err(|e| failed(format!("graph launch: {e}")))?;
            (self.cur_x, self.cur_v) = *end;
            self.clock = Some((step + k, time + k as f64 * model.sim.dt));
            self.pending = None;
            done += k;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), TechniqueError> {
        self.stream.synchronize().map_err(failed)?;
        Ok(())
    }

    fn last_maps(&mut self) -> Option<Arc<DepthNormalMaps>> {
        self.maps.as_ref().and_then(|m| m.last.clone())
    }
}
