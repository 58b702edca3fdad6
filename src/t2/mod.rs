//! Technique 2 (`t2`): the cloth in CUDA kernels (the shared CUDA cloth
//! pipeline, src/cuda/cloth.rs), image-space collision on the body's maps
//! rendered by wgpu (the shared renderer, src/gpu/maps.rs) and handed to CUDA.
//!
//! The hand-off here is `copy`: texture -> wgpu buffer -> host -> CUDA
//! (`cuMemcpyHtoD`), timed as its own stage. The zero-copy `shared` path
//! (an exportable Vulkan buffer imported into CUDA) is not built yet: asking
//! for it is refused by the device set-up (gpu::DeviceNeeds).

use crate::collision::image::DepthNormalMaps;
use crate::collision::{Contact, Contacts};
use crate::cuda::cloth::{open_device, vec3s, ClothView, CudaCloth, DeviceCollision, StageEvents, U32s};
use crate::cuda::{BlockMaps, MapParams, StepParams};
use crate::gpu::maps::MapRenderer;
use crate::gpu::{DeviceNeeds, GpuContext};
use crate::model::{Model, State};
use crate::scene::CollisionMethod;
use crate::technique::{Control, PlannedStage, Stage, TechniqueError};
use cudarc::driver::{CudaSlice, CudaStream};
use glam::DVec3;
use std::sync::Arc;
use std::time::Instant;

const NAME: &str = "t2";

/// t2: the CUDA cloth with image-space collision on handed-off maps.
pub type CudaTechnique = CudaCloth<ImageCollision>;

/// Opens the CUDA device (ordinal 0) and, for a scene with a body, the wgpu
/// device that renders its maps; compiles and loads the kernels; uploads
/// the model.
pub fn new(model: &Model, collision: CollisionMethod) -> Result<CudaTechnique, TechniqueError> {
    let unavailable = |reason: String| TechniqueError::Unavailable { technique: NAME.into(), reason };
    if collision != CollisionMethod::Image && model.body.is_present() {
        return Err(unavailable(format!("t2 detects collisions in image space only; use --collision image (got {})", collision.name())));
    }
    let (stream, device_name) = open_device(NAME)?;
    let image = if model.body.is_present() { Some(ImageCollision::new(&stream, model)?) } else { None };
    CudaCloth::new(NAME, stream, device_name, model, image)
}

/// The body's maps, rendered by wgpu and copied to CUDA, and what the
/// `collide` kernel leaves for a readback.
pub struct ImageCollision {
    gpu: Arc<GpuContext>,
    renderer: MapRenderer,
    params: MapParams,
    front_depth: CudaSlice<f32>,
    back_depth: CudaSlice<f32>,
    front_normal: CudaSlice<u8>,
    back_normal: CudaSlice<u8>,
    /// Per vertex: 1 where the step's detection reported a contact.
    reported: U32s,
    /// The positions detection ran on (readback steps).
    pre: CudaSlice<f32>,
    static_body: bool,
    made_once: bool,
    last: Option<Arc<DepthNormalMaps>>,
}

impl ImageCollision {
    fn new(stream: &Arc<CudaStream>, model: &Model) -> Result<Self, TechniqueError> {
        let up = |e: cudarc::driver::DriverError| TechniqueError::Failed { technique: NAME.into(), message: format!("device memory: {e}") };
        let gpu = GpuContext::shared_for(DeviceNeeds::Wgpu)
            .map_err(|e| TechniqueError::Unavailable { technique: NAME.into(), reason: format!("the maps' renderer: {e}") })?;
        let renderer = MapRenderer::new(&gpu, model);
        let texels = (model.collision.map_resolution as usize).pow(2);
        let n = model.vertex_count();
        Ok(Self {
            gpu,
            renderer,
            params: MapParams { resolution: model.collision.map_resolution, view_axis: model.view_axis as u32, ..Default::default() },
            front_depth: stream.alloc_zeros::<f32>(texels).map_err(up)?,
            back_depth: stream.alloc_zeros::<f32>(texels).map_err(up)?,
            front_normal: stream.alloc_zeros::<u8>(4 * texels).map_err(up)?,
            back_normal: stream.alloc_zeros::<u8>(4 * texels).map_err(up)?,
            reported: stream.alloc_zeros::<u32>(n).map_err(up)?,
            pre: stream.alloc_zeros::<f32>(4 * n).map_err(up)?,
            static_body: model.body.is_static(),
            made_once: false,
            last: None,
        })
    }

    /// Renders the body's maps with wgpu and copies them to CUDA (the
    /// `copy` hand-off). Returns the seconds of each: the render (until the
    /// GPU finished it), and the hand-off (texture -> buffer -> host -> CUDA).
    fn update_maps(&mut self, s: &Arc<CudaStream>, model: &Model, control: &Control) -> Result<(f64, f64), String> {
        let Some(body) = control.body.as_deref() else { return Ok((0.0, 0.0)) };
        let t0 = Instant::now();
        let bounds = self.renderer.update_body(&self.gpu, model, body, control.body_moved || !self.made_once);
        let mut enc = self.gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("t2 maps") });
        self.renderer.encode(&mut enc, None);
        self.gpu.queue.submit([enc.finish()]);
        self.gpu.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| e.to_string())?;
        let rendered = Instant::now();
        let maps = self.renderer.read(&self.gpu).map_err(|e| e.to_string())?;
        let to = |e: cudarc::driver::DriverError| format!("map hand-off: {e}");
        s.memcpy_htod(&maps.front_depth, &mut self.front_depth).map_err(to)?;
        s.memcpy_htod(&maps.back_depth, &mut self.back_depth).map_err(to)?;
        s.memcpy_htod(bytemuck::cast_slice::<[u8; 4], u8>(&maps.front_normal), &mut self.front_normal).map_err(to)?;
        s.memcpy_htod(bytemuck::cast_slice::<[u8; 4], u8>(&maps.back_normal), &mut self.back_normal).map_err(to)?;
        s.synchronize().map_err(to)?;
        let (lo, hi) = (bounds.min.as_vec3(), bounds.max.as_vec3());
        self.params.box_min = [lo.x, lo.y, lo.z];
        self.params.box_max = [hi.x, hi.y, hi.z];
        self.made_once = true;
        self.last = Some(Arc::new(maps));
        Ok((rendered.duration_since(t0).as_secs_f64(), rendered.elapsed().as_secs_f64()))
    }
}

impl DeviceCollision for ImageCollision {
    fn method(&self) -> CollisionMethod {
        CollisionMethod::Image
    }

    fn describe(&self) -> String {
        "maps by wgpu, copy hand-off".into()
    }

    fn planned(&self) -> Vec<PlannedStage> {
        let when = if self.static_body { "once" } else { "every step" };
        vec![
            PlannedStage::with(Stage::Maps, format!("wgpu, {when}")),
            PlannedStage::with(Stage::MapHandoff, format!("copy through the host, {when}")),
            PlannedStage::with(Stage::Collision, "image space"),
            PlannedStage::new(Stage::Response),
        ]
    }

    fn needs_host_step(&self) -> bool {
        !self.made_once || !self.static_body
    }

    fn before_step(&mut self, s: &Arc<CudaStream>, model: &Model, control: &Control, _step: u64) -> Result<Vec<(Stage, f64)>, String> {
        if self.made_once && !control.body_moved {
            return Ok(Vec::new());
        }
        let (render, handoff) = self.update_maps(s, model, control)?;
        Ok(vec![(Stage::Maps, render), (Stage::MapHandoff, handoff)])
    }

    fn encode(&mut self, s: &Arc<CudaStream>, p: &StepParams, cloth: ClothView<'_>, events: &mut StageEvents, _record_rays: bool) -> Result<(), String> {
        let a = events.start(s)?;
        let maps = (&self.front_depth, &self.back_depth, &self.front_normal, &self.back_normal);
        cloth.kernels.collide(s, p, &self.params, maps, cloth.x, cloth.v, &mut self.reported, &mut self.pre)?;
        events.end(s, Stage::Collision, a)
    }

    fn download(&mut self, s: &Arc<CudaStream>, _model: &Model, state: &State, contacts: &mut Contacts, made: &[(Stage, f64)]) -> Result<(), String> {
        contacts.positions = vec3s(&s.clone_dtoh(&self.pre).map_err(|e| e.to_string())?);
        for (i, r) in s.clone_dtoh(&self.reported).map_err(|e| e.to_string())?.iter().enumerate() {
            if *r == 1 {
                // The response already happened on the device; record where it put the vertex.
                contacts.body[i] = Some(Contact { normal: DVec3::ZERO, target: state.x[i], surface_velocity: DVec3::ZERO });
            }
        }
        if made.iter().any(|(stage, _)| *stage == Stage::Maps) {
            contacts.maps = self.last.clone();
        }
        Ok(())
    }

    fn last_maps(&mut self) -> Option<Arc<DepthNormalMaps>> {
        self.last.clone()
    }

    fn block_maps(&self) -> Option<BlockMaps<'_>> {
        Some(BlockMaps { params: &self.params, maps: (&self.front_depth, &self.back_depth, &self.front_normal, &self.back_normal) })
    }
}
