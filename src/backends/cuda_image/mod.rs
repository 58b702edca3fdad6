//! Technique 2 (`t2`): the cloth in CUDA kernels (the shared CUDA cloth
//! pipeline, src/backends/cuda/cloth.rs), image-space collision on the body's maps
//! rendered by wgpu (the shared renderer, src/backends/gpu/maps.rs) and handed to CUDA.
//!
//! Two hand-offs, timed as their own stage: `copy` (t2-copy): texture -> wgpu
//! buffer -> host -> CUDA (`cuMemcpyHtoD`); `shared` (t2, as the paper's T2
//! hands its maps through the graphics API; t2-shared requires it): the
//! textures copied on the GPU into an exportable Vulkan buffer
//! (src/backends/gpu/external.rs) whose memory CUDA has imported, where the kernels
//! read them in place: nothing crosses the host, nothing is copied again.
//! The GPU copy and the CUDA stream are ordered on the device by two
//! exported timeline semaphores (`t2-shared`): the copy waits for the
//! stream's last step to finish reading the planes (write after read), the
//! stream waits for the copy; the host waits for neither (on untimed steps
//! the render and the copy are one submission). `t2-shared-wait`
//! orders them on the host instead (a stream synchronize, a wait on the wgpu
//! queue): the ablation that tells what the semaphores save. Where the
//! shared hand-off cannot be had (no external memory, a map resolution not
//! a multiple of 64, the renderer on another card), t2 takes the copy and
//! its device line (the run's summary) says why.

use crate::collision::image::DepthNormalMaps;
use crate::collision::{Contact, Contacts};
use crate::cuda::cloth::{open_device, vec3s, ClothView, CudaCloth, DeviceCollision, StageEvents, U32s};
use crate::cuda::{BlockMaps, CudaError, ImportedBuffer, ImportedTimeline, MapParams, MapPlane, StepParams};
use crate::gpu::external::{submit_between, ExportedBuffer, ExportedTimeline, ExternalError, Ownership};
use crate::gpu::maps::MapRenderer;
use crate::gpu::{DeviceNeeds, GpuContext};
use crate::model::{Model, State};
use crate::scene::CollisionMethod;
use crate::technique::{Control, PlannedStage, Stage, TechniqueError};
use cudarc::driver::{CudaSlice, CudaStream};
use glam::DVec3;
use std::sync::Arc;
use std::time::Instant;

/// t2: the CUDA cloth with image-space collision on handed-off maps.
pub type CudaTechnique = CudaCloth<ImageCollision>;

/// How the maps get from wgpu to CUDA.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handoff {
    /// Texture -> wgpu buffer -> host -> CUDA.
    Copy,
    /// Texture -> exported Vulkan buffer (imported by CUDA) -> CUDA, on the device.
    Shared(SharedOrder),
    /// Shared, ordered by semaphores, where it can be had; else the copy (t2).
    SharedElseCopy,
}

/// How the shared hand-off's GPU copy and the CUDA stream are kept apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SharedOrder {
    /// Two exported timeline semaphores, waited for on the device.
    Semaphores,
    /// The host synchronizes the stream, then waits for the wgpu queue.
    HostWaits,
}

/// Opens the CUDA device (ordinal 0) and, for a scene with a body, the wgpu
/// device that renders its maps; compiles and loads the kernels; uploads
/// the model. `name` is the registry entry it is made as (t2 or an
/// ablation: `handoff` shared for t2-shared and t2-shared-wait), the name
/// it reports, records and fails under.
pub fn new(name: &'static str, model: &Model, collision: CollisionMethod, handoff: Handoff) -> Result<CudaTechnique, TechniqueError> {
    let unavailable = |reason: String| TechniqueError::Unavailable { technique: name.into(), reason };
    if collision != CollisionMethod::Image && model.body.is_present() {
        return Err(unavailable(format!("t2 detects collisions in image space only; use --collision image (got {})", collision.name())));
    }
    let (stream, device_name) = open_device(name)?;
    let image = if model.body.is_present() { Some(ImageCollision::for_handoff(name, &stream, model, handoff)?) } else { None };
    CudaCloth::new(name, stream, device_name, model, image)
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The shared hand-off's buffers: CUDA's import first, so it is dropped
/// before the Vulkan memory it maps.
struct SharedMaps {
    /// `None`: ordered by host waits.
    order: Option<Timelines>,
    imported: ImportedBuffer,
    /// Kept alive for the import; the renderer copies into its buffer.
    exported: ExportedBuffer,
    /// Whether the buffer was released to CUDA (the next copy acquires it back).
    released: bool,
}

impl SharedMaps {
    /// `copy` (ending in the copy into the shared buffer) between the
    /// queue-family ownership transfers the EXCLUSIVE buffer needs: back from
    /// CUDA after a release, then to CUDA.
    fn with_ownership(&mut self, device: &wgpu::Device, copy: wgpu::CommandBuffer) -> Result<Vec<wgpu::CommandBuffer>, CudaError> {
        let mut commands = Vec::with_capacity(3);
        if self.released {
            commands.push(self.exported.ownership_transfer(device, Ownership::Acquire).map_err(CudaError::interop("acquiring the maps' buffer from CUDA"))?);
        }
        commands.push(copy);
        commands.push(self.exported.ownership_transfer(device, Ownership::Release).map_err(CudaError::interop("releasing the maps' buffer to CUDA"))?);
        self.released = true;
        Ok(commands)
    }
}

/// Why the semaphore-ordered hand-off cannot be set up: the adapter cannot
/// export timelines (t2-shared is unavailable there; t2-shared-wait runs),
/// or a step of it failed.
enum TimelinesError {
    Unsupported(String),
    Failed(CudaError),
}

impl From<CudaError> for TimelinesError {
    fn from(e: CudaError) -> Self {
        TimelinesError::Failed(e)
    }
}

/// The two timelines of the semaphore-ordered hand-off, each exported by
/// Vulkan and imported by CUDA (imports first: dropped before the exports).
/// Hand-off k (from 1) waits for `consumed` >= k and signals `ready` = k.
struct Timelines {
    /// CUDA signals it once the steps before hand-off k stopped reading the planes.
    consumed_cuda: ImportedTimeline,
    /// CUDA's stream waits for it before the kernels read the planes.
    ready_cuda: ImportedTimeline,
    consumed: ExportedTimeline,
    ready: ExportedTimeline,
    handoffs: u64,
}

impl Timelines {
    fn new(gpu: &GpuContext, stream: &Arc<CudaStream>) -> Result<Self, TimelinesError> {
        let export = |e: ExternalError| match e {
            ExternalError::Unsupported(reason) => TimelinesError::Unsupported(reason),
            other => TimelinesError::Failed(CudaError::interop("exporting a timeline semaphore")(other)),
        };
        let mut consumed = ExportedTimeline::new(&gpu.device, "t2 maps consumed").map_err(export)?;
        let mut ready = ExportedTimeline::new(&gpu.device, "t2 maps ready").map_err(export)?;
        let fd = |t: &mut ExportedTimeline| {
            t.take_fd().ok_or_else(|| CudaError::Interop { what: "exporting a timeline semaphore".into(), message: "no descriptor".into() })
        };
        let consumed_cuda = ImportedTimeline::import(stream.context(), fd(&mut consumed)?)?;
        let ready_cuda = ImportedTimeline::import(stream.context(), fd(&mut ready)?)?;
        Ok(Self { consumed_cuda, ready_cuda, consumed, ready, handoffs: 0 })
    }

    /// Hand-off k on the device: the stream signals `consumed` = k after the
    /// work it holds, `commands` (ending in the copy into the shared buffer)
    /// wait for it and signal `ready` = k, the stream waits for that. When
    /// `timed`, the seconds the stream waited (CUDA events around its wait:
    /// how long the kernels were held for the maps; the host waits for the
    /// second event); else 0.
    fn hand_off(&mut self, s: &Arc<CudaStream>, queue: &wgpu::Queue, commands: Vec<wgpu::CommandBuffer>, timed: bool) -> Result<f64, CudaError> {
        let k = self.handoffs + 1;
        self.consumed_cuda.signal(s, k)?;
        submit_between(queue, commands, Some((&self.consumed, k)), (&self.ready, k)).map_err(CudaError::interop("the hand-off's copy"))?;
        let mut events = StageEvents::new(timed);
        let a = events.start(s)?;
        self.ready_cuda.wait(s, k)?;
        events.end(s, Stage::MapHandoff, a)?;
        self.handoffs = k;
        let Some((_, a, b)) = events.recorded.first() else { return Ok(0.0) };
        b.synchronize().map_err(CudaError::driver("map hand-off"))?;
        Ok(a.elapsed_ms(b).map_err(CudaError::driver("map hand-off"))? as f64 * 1e-3)
    }
}

/// The body's maps, rendered by wgpu and copied to CUDA, and what the
/// `collide` kernel leaves for a readback.
pub struct ImageCollision {
    gpu: Arc<GpuContext>,
    renderer: MapRenderer,
    params: MapParams,
    // The planes the kernels read (declared before `shared`: an alias into
    // the import is dropped before the import).
    front_depth: MapPlane<f32>,
    back_depth: MapPlane<f32>,
    front_normal: MapPlane<u8>,
    back_normal: MapPlane<u8>,
    /// A moving body's surface velocity, front and back (4 f32 a texel, m/s;
    /// `params` holds their addresses); `None` for a body at rest.
    velocity: Option<(MapPlane<f32>, MapPlane<f32>)>,
    /// Per vertex: 1 where the step's detection reported a contact.
    reported: U32s,
    /// The positions detection ran on (readback steps).
    pre: CudaSlice<f32>,
    static_body: bool,
    made_once: bool,
    /// The maps on the host: kept by the copy hand-off, read back only when
    /// asked for by the shared one.
    last: Option<Arc<DepthNormalMaps>>,
    /// The shared hand-off's buffers (`None`: copy).
    shared: Option<SharedMaps>,
    /// Why the copy was taken where the shared hand-off was asked for first.
    copy_because: Option<String>,
    /// The stream the kernels read on (finished before the shared buffers drop).
    stream: Arc<CudaStream>,
}

impl Drop for ImageCollision {
    fn drop(&mut self) {
        if self.shared.is_some() {
            // Neither side may still use the shared memory or timelines when they go.
            let _ = self.stream.synchronize();
            let _ = self.gpu.device.poll(wgpu::PollType::wait_indefinitely());
        }
    }
}

impl SharedMaps {
    /// The maps' planes in one buffer the renderer exports and CUDA imports,
    /// on one card, and how the two order their use of it.
    /// `moving`: the buffer holds the two velocity planes too.
    fn new(name: &'static str, gpu: &Arc<GpuContext>, stream: &Arc<CudaStream>, res: u32, moving: bool, order: SharedOrder) -> Result<Self, TechniqueError> {
        let unavailable = |reason: String| TechniqueError::Unavailable { technique: name.into(), reason };
        // What is there but does not work fails (a GPU test then fails rather than skips).
        let failed = |message: String| TechniqueError::Failed { technique: name.into(), message };
        // The planes back to back, rows unpadded: wgpu copies rows at multiples of 256 bytes.
        if !(4 * res).is_multiple_of(256) {
            return Err(unavailable(format!("the shared hand-off needs a map resolution that is a multiple of 64 (rows of 256 bytes), not {res}")));
        }
        // Memory is shared within one card: the renderer's and CUDA's must be the same.
        let vulkan = crate::gpu::external::device_uuid(&gpu.device).map_err(|e| unavailable(e.to_string()))?;
        let cuda = stream.context().uuid().map_err(|e| unavailable(format!("the CUDA device's UUID: {e}")))?.bytes.map(|b| b as u8);
        if vulkan != cuda {
            return Err(unavailable(format!(
                "the maps' renderer {} (UUID {}) is not the CUDA device (UUID {}): the shared hand-off needs both on one card (--gpu N or CUDA_VISIBLE_DEVICES picks the CUDA device and the renderer is matched to it by UUID or PCI bus id)",
                gpu.info.name,
                hex(&vulkan),
                hex(&cuda)
            )));
        }
        let texels = (res as u64).pow(2);
        let velocity_bytes = if moving { 2 * 16 * texels } else { 0 };
        let mut exported = ExportedBuffer::new(&gpu.device, 4 * 4 * texels + velocity_bytes, "t2 shared maps").map_err(|e| failed(e.to_string()))?;
        let fd = exported.take_fd().ok_or_else(|| failed("the maps' buffer exported no descriptor".into()))?;
        let imported = ImportedBuffer::import(stream.context(), fd, exported.allocation_size).map_err(|e| e.for_technique(name))?;
        let order = match order {
            // An adapter that cannot export timelines leaves the hand-off to t2-shared-wait; a CUDA import that fails is a failure.
            SharedOrder::Semaphores => Some(Timelines::new(gpu, stream).map_err(|e| match e {
                TimelinesError::Unsupported(reason) => unavailable(format!("{reason} (t2-shared-wait orders the hand-off on the host)")),
                TimelinesError::Failed(e) => e.for_technique(name),
            })?),
            SharedOrder::HostWaits => None,
        };
        Ok(SharedMaps { order, imported, exported, released: false })
    }
}

impl ImageCollision {
    /// `new`, or for SharedElseCopy the shared hand-off where it can be had
    /// and else the copy, with the reason kept for the device line.
    fn for_handoff(name: &'static str, stream: &Arc<CudaStream>, model: &Model, handoff: Handoff) -> Result<Self, TechniqueError> {
        if handoff != Handoff::SharedElseCopy {
            return Self::new(name, stream, model, handoff);
        }
        // What is unavailable falls back; what is there but fails is a failure.
        match Self::new(name, stream, model, Handoff::Shared(SharedOrder::Semaphores)) {
            Err(TechniqueError::Unavailable { reason, .. }) => {
                let mut copied = Self::new(name, stream, model, Handoff::Copy)?;
                copied.copy_because = Some(reason);
                Ok(copied)
            }
            made => made,
        }
    }

    fn new(name: &'static str, stream: &Arc<CudaStream>, model: &Model, handoff: Handoff) -> Result<Self, TechniqueError> {
        let up = |e: cudarc::driver::DriverError| TechniqueError::Failed { technique: name.into(), message: format!("device memory: {e}") };
        let needs = if handoff == Handoff::Copy { DeviceNeeds::Wgpu } else { DeviceNeeds::WgpuExternalMemory };
        // No adapter, or one without external memory: unavailable; a device that fails to open: failed.
        let gpu = GpuContext::shared_for(needs).map_err(|e| match e.for_technique(name) {
            TechniqueError::Unavailable { technique, reason } => TechniqueError::Unavailable { technique, reason: format!("the maps' renderer: {reason}") },
            TechniqueError::Failed { technique, message } => TechniqueError::Failed { technique, message: format!("the maps' renderer: {message}") },
            other => other,
        })?;
        let renderer = MapRenderer::new(&gpu, model);
        let moving = !model.body.is_static();
        let res = model.collision.map_resolution;
        let texels = (res as usize).pow(2);
        let n = model.vertex_count();
        let owned = |bytes: usize| stream.alloc_zeros::<u8>(bytes).map(MapPlane::owned).map_err(up);
        let owned_f32 = |n: usize| stream.alloc_zeros::<f32>(n).map(MapPlane::owned).map_err(up);
        let shared = match handoff {
            Handoff::Copy | Handoff::SharedElseCopy => None,
            Handoff::Shared(order) => Some(SharedMaps::new(name, &gpu, stream, res, moving, order)?),
        };
        // The shared hand-off's kernels read the imported buffer's planes in place.
        let planes = match &shared {
            None => (owned_f32(texels)?, owned_f32(texels)?, owned(4 * texels)?, owned(4 * texels)?),
            Some(sh) => {
                let plane = 4 * texels;
                let alias = |e: CudaError| e.for_technique(name);
                (
                    sh.imported.alias::<f32>(stream, 0, texels).map_err(alias)?,
                    sh.imported.alias::<f32>(stream, plane, texels).map_err(alias)?,
                    sh.imported.alias::<u8>(stream, 2 * plane, 4 * texels).map_err(alias)?,
                    sh.imported.alias::<u8>(stream, 3 * plane, 4 * texels).map_err(alias)?,
                )
            }
        };
        let (front_depth, back_depth, front_normal, back_normal) = planes;
        // A moving body's velocity planes follow the four (16 bytes a texel).
        let velocity = match (&shared, moving) {
            (_, false) => None,
            (None, true) => Some((owned_f32(4 * texels)?, owned_f32(4 * texels)?)),
            (Some(sh), true) => {
                let (plane, alias) = (4 * texels, |e: CudaError| e.for_technique(name));
                Some((
                    sh.imported.alias::<f32>(stream, 4 * plane, 4 * texels).map_err(alias)?,
                    sh.imported.alias::<f32>(stream, 8 * plane, 4 * texels).map_err(alias)?,
                ))
            }
        };
        let address = |p: &MapPlane<f32>| cudarc::driver::DevicePtr::device_ptr(&**p, stream).0;
        let (front_velocity, back_velocity) = velocity.as_ref().map_or((0, 0), |(f, b)| (address(f), address(b)));
        Ok(Self {
            velocity,
            front_depth,
            back_depth,
            front_normal,
            back_normal,
            shared,
            copy_because: None,
            stream: stream.clone(),
            gpu,
            renderer,
            params: MapParams {
                resolution: model.collision.map_resolution,
                view_axis: model.view_axis as u32,
                front_velocity,
                back_velocity,
                ..Default::default()
            },
            reported: stream.alloc_zeros::<u32>(n).map_err(up)?,
            pre: stream.alloc_zeros::<f32>(4 * n).map_err(up)?,
            static_body: model.body.is_static(),
            made_once: false,
            last: None,
        })
    }

    /// Renders the body's maps with wgpu and hands them to CUDA. Returns the
    /// seconds of each on timed steps (`control.readback`): the render (until
    /// the GPU finished it), and the hand-off (copy: texture -> buffer -> host
    /// -> CUDA; shared: the GPU copy, see `Timelines::hand_off`).
    /// `start_time`: when the step starts, s.
    fn update_maps(&mut self, s: &Arc<CudaStream>, model: &Model, control: &Control, start_time: f64) -> Result<(f64, f64), CudaError> {
        let Some(body) = control.body.as_ref() else { return Ok((0.0, 0.0)) };
        let t0 = Instant::now();
        let bounds = self.renderer.update_body(&self.gpu, model, start_time, body, control.body_velocity.as_deref(), control.body_moved || !self.made_once);
        let (lo, hi) = (bounds.min.as_vec3(), bounds.max.as_vec3());
        self.params.box_min = [lo.x, lo.y, lo.z];
        self.params.box_max = [hi.x, hi.y, hi.z];
        self.made_once = true;
        let mut enc = self.gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("t2 maps") });
        self.renderer.encode(&mut enc, None);
        let pitch = 4 * self.renderer.resolution();
        if let (Some(sh), false) = (&mut self.shared, control.readback) {
            if sh.order.is_some() {
                // An untimed step ordered by semaphores: the render and the copy in
                // one submission, and no host wait at all.
                self.renderer.encode_copy_into(&mut enc, &sh.exported.buffer, pitch);
                let commands = sh.with_ownership(&self.gpu.device, enc.finish())?;
                sh.order.as_mut().expect("checked above").hand_off(s, &self.gpu.queue, commands, false)?;
                self.last = None;
                return Ok((0.0, 0.0));
            }
        }
        self.gpu.queue.submit([enc.finish()]);
        self.gpu.device.poll(wgpu::PollType::wait_indefinitely()).map_err(CudaError::interop("rendering the maps"))?;
        let rendered = Instant::now();
        let render = rendered.duration_since(t0).as_secs_f64();
        if let Some(sh) = &mut self.shared {
            // The hand-off: the textures copied on the GPU into the memory the
            // kernels read. It starts only once the stream's last step has finished
            // reading those planes (write after read: the copy path orders this on the
            // stream, wgpu's queue knows nothing of CUDA's), and finishes before the
            // stream reads them.
            let mut enc = self.gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("t2 shared hand-off") });
            self.renderer.encode_copy_into(&mut enc, &sh.exported.buffer, pitch);
            let commands = sh.with_ownership(&self.gpu.device, enc.finish())?;
            let handoff = match &mut sh.order {
                Some(t) => t.hand_off(s, &self.gpu.queue, commands, true)?,
                None => {
                    // On the host: the render above overlapped the stream's last step.
                    s.synchronize().map_err(CudaError::driver("map hand-off"))?;
                    self.gpu.queue.submit(commands);
                    self.gpu.device.poll(wgpu::PollType::wait_indefinitely()).map_err(CudaError::interop("rendering the maps"))?;
                    rendered.elapsed().as_secs_f64()
                }
            };
            // Read back to the host only when asked for (recordings, last_maps).
            self.last = None;
            return Ok((render, handoff));
        }
        let maps = self.renderer.read(&self.gpu).map_err(CudaError::interop("reading the maps back"))?;
        let to = |e: cudarc::driver::DriverError| CudaError::Driver { what: "map hand-off".into(), error: e };
        s.memcpy_htod(&maps.front_depth, &mut *self.front_depth).map_err(to)?;
        s.memcpy_htod(&maps.back_depth, &mut *self.back_depth).map_err(to)?;
        s.memcpy_htod(bytemuck::cast_slice::<[u8; 4], u8>(&maps.front_normal), &mut *self.front_normal).map_err(to)?;
        s.memcpy_htod(bytemuck::cast_slice::<[u8; 4], u8>(&maps.back_normal), &mut *self.back_normal).map_err(to)?;
        if let Some((front, back)) = &mut self.velocity {
            let texels = |v: &[[f32; 3]]| v.iter().flat_map(|u| [u[0], u[1], u[2], 0.0]).collect::<Vec<f32>>();
            s.memcpy_htod(&texels(&maps.front_velocity), &mut **front).map_err(to)?;
            s.memcpy_htod(&texels(&maps.back_velocity), &mut **back).map_err(to)?;
        }
        s.synchronize().map_err(to)?;
        self.last = Some(Arc::new(maps));
        Ok((render, rendered.elapsed().as_secs_f64()))
    }
}

impl ImageCollision {
    /// The last maps on the host: the copy hand-off's, or read back now.
    fn host_maps(&mut self) -> Result<Option<Arc<DepthNormalMaps>>, CudaError> {
        if self.last.is_none() && self.made_once {
            self.last = Some(Arc::new(self.renderer.read(&self.gpu).map_err(CudaError::interop("reading the maps back"))?));
        }
        Ok(self.last.clone())
    }
}

impl DeviceCollision for ImageCollision {
    fn method(&self) -> CollisionMethod {
        CollisionMethod::Image
    }

    fn describe(&self) -> String {
        match self.shared {
            None => match &self.copy_because {
                None => "maps by wgpu, copy hand-off".into(),
                Some(why) => format!("maps by wgpu, copy hand-off (the shared hand-off is unavailable here: {why})"),
            },
            Some(SharedMaps { order: Some(_), .. }) => {
                "maps by wgpu, shared hand-off (copied on the GPU into an exported Vulkan buffer the kernels read in place; ordered by exported timeline semaphores)".into()
            }
            Some(SharedMaps { order: None, .. }) => {
                "maps by wgpu, shared hand-off (copied on the GPU into an exported Vulkan buffer the kernels read in place; ordered by host waits)".into()
            }
        }
    }

    fn planned(&self) -> Vec<PlannedStage> {
        let when = if self.static_body { "once" } else { "every step" };
        vec![
            PlannedStage::with(Stage::Maps, format!("wgpu, {when}")),
            PlannedStage::with(
                Stage::MapHandoff,
                match &self.shared {
                    Some(SharedMaps { order: Some(_), .. }) => format!("shared memory on the device, {when}; the stream's wait for the copy"),
                    Some(SharedMaps { order: None, .. }) => format!("shared memory on the device, {when}; host waits"),
                    None => format!("copy through the host, {when}"),
                },
            ),
            PlannedStage::with(Stage::Collision, "image space"),
            PlannedStage::new(Stage::Response),
        ]
    }

    fn needs_host_step(&self) -> bool {
        !self.made_once || !self.static_body
    }

    fn before_step(&mut self, s: &Arc<CudaStream>, model: &Model, control: &Control, step: u64) -> Result<Vec<(Stage, f64)>, CudaError> {
        if self.made_once && !control.body_moved {
            return Ok(Vec::new());
        }
        let (render, handoff) = self.update_maps(s, model, control, step as f64 * model.sim.dt)?;
        Ok(vec![(Stage::Maps, render), (Stage::MapHandoff, handoff)])
    }

    fn encode(&mut self, s: &Arc<CudaStream>, p: &StepParams, cloth: ClothView<'_>, events: &mut StageEvents, _record_rays: bool) -> Result<(), CudaError> {
        let a = events.start(s)?;
        let maps = (&*self.front_depth, &*self.back_depth, &*self.front_normal, &*self.back_normal);
        cloth.kernels.collide(s, p, &self.params, maps, cloth.x, cloth.v, &mut self.reported, &mut self.pre)?;
        events.end(s, Stage::Collision, a)
    }

    fn download(&mut self, s: &Arc<CudaStream>, _model: &Model, state: &State, contacts: &mut Contacts, made: &[(Stage, f64)]) -> Result<(), CudaError> {
        contacts.positions = vec3s(&s.clone_dtoh(&self.pre).map_err(CudaError::driver("the detection's positions"))?);
        for (i, r) in s.clone_dtoh(&self.reported).map_err(CudaError::driver("the reported contacts"))?.iter().enumerate() {
            if *r == 1 {
                // The response already happened on the device; record where it put the vertex.
                contacts.body[i] = Some(Contact { normal: DVec3::ZERO, target: state.x[i], surface_velocity: DVec3::ZERO });
            }
        }
        if made.iter().any(|(stage, _)| *stage == Stage::Maps) {
            contacts.maps = self.host_maps()?;
        }
        Ok(())
    }

    fn last_maps(&mut self) -> Option<Arc<DepthNormalMaps>> {
        self.host_maps().ok().flatten()
    }

    fn block_maps(&self) -> Option<BlockMaps<'_>> {
        Some(BlockMaps { params: &self.params, maps: (&*self.front_depth, &*self.back_depth, &*self.front_normal, &*self.back_normal) })
    }
}
