//! t1's set-up: the cloth's GPU buffers, the compute pipelines (one per
//! stage and colour class, shaders/), their bind groups, the map renderer
//! and the timestamp queries.

use super::*;

fn storage(device: &wgpu::Device, label: &str, bytes: &[u8], extra: wgpu::BufferUsages) -> wgpu::Buffer {
    // wgpu refuses zero-sized bindings: pad empty arrays to one element.
    let data: Vec<u8> = if bytes.is_empty() { vec![0u8; 16] } else { bytes.to_vec() };
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: &data,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST | extra,
    })
}

/// The cloth's buffers and parameters, bound as shaders/wgpu_image/common.wgsl declares them.
struct ClothBuffers {
    x: [wgpu::Buffer; 2],
    v: [wgpu::Buffer; 2],
    /// The others, by binding (shaders/wgpu_image/common.wgsl).
    bound: Vec<(u32, wgpu::Buffer)>,
    seam_closed: wgpu::Buffer,
    reported: wgpu::Buffer,
    pre: wgpu::Buffer,
    params: wgpu::Buffer,
    params_value: Params,
    tile_grid: wgpu::Buffer,
}

/// Every compute pipeline of the per-stage and fused steps.
pub(super) struct Pipelines {
    pub(super) forces: wgpu::ComputePipeline,
    /// One per velocity-modification colour class.
    pub(super) velocity_modification: Vec<wgpu::ComputePipeline>,
    /// One Jacobi pass over every colour class.
    pub(super) velocity_modification_jacobi: wgpu::ComputePipeline,
    pub(super) integrate: wgpu::ComputePipeline,
    pub(super) seam_hold: wgpu::ComputePipeline,
    pub(super) seam_close: wgpu::ComputePipeline,
    pub(super) seam_rejoin: wgpu::ComputePipeline,
    pub(super) collide: wgpu::ComputePipeline,
    pub(super) integrate_and_collide: wgpu::ComputePipeline,
    pub(super) normals: wgpu::ComputePipeline,
}

/// The bind group layouts: the cloth's (group 0) and the maps' (group 1).
struct Layouts {
    cloth: wgpu::BindGroupLayout,
    maps: wgpu::BindGroupLayout,
    /// (cloth, cloth + maps) pipeline layouts.
    pipelines: [wgpu::PipelineLayout; 2],
}

/// t1 runs image collision only, and its largest buffer (the slot-major
/// links, 12 B a link) must fit the device: else it is unavailable here.
fn check_fits(name: &'static str, gpu: &GpuContext, model: &Model, collision: CollisionMethod) -> Result<(), TechniqueError> {
    let unavailable = |reason: String| TechniqueError::Unavailable { technique: name.into(), reason };
    if collision != CollisionMethod::Image && model.body.is_present() {
        return Err(unavailable(format!("t1 detects collisions in image space only; use --collision image (got {})", collision.name())));
    }
    let n = model.vertex_count() as u64;
    let (slots, _) = link_slots(model);
    let largest = n * slots.max(2) as u64 * 12;
    let limits = gpu.device.limits();
    let allowed = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
    if largest > allowed {
        return Err(unavailable(format!("{n} vertices need {} MiB storage buffers; {} allows {} MiB", largest >> 20, gpu.info.name, allowed >> 20)));
    }
    Ok(())
}

impl ClothBuffers {
    fn new(device: &wgpu::Device, model: &Model, layout: &ClothLayout, tile_grid: Option<&tile::TileGrid>) -> Self {
        let n = model.vertex_count();
        let x0 = positions(&model.rest_positions, model);
        let zero4 = vec![[0f32; 4]; n];
        let b = |l: &str, d: &[u8]| storage(device, l, d, wgpu::BufferUsages::empty());
        let seam_closed = b("seam closed", bytemuck::cast_slice(&vec![0u32; n]));
        let reported = b("reported", bytemuck::cast_slice(&vec![0u32; n]));
        let pre = b("pre-response positions", bytemuck::cast_slice(&zero4));
        // Bindings as in shaders/wgpu_image/common.wgsl (6 and 15, once CSR offsets, are free).
        let bound = vec![
            (5, b("vertex params", bytemuck::cast_slice(&layout.vertex_params))),
            (7, b("links", bytemuck::cast_slice(&layout.links))),
            (8, seam_closed.clone()),
            (9, reported.clone()),
            (10, pre.clone()),
            (11, b("normals", bytemuck::cast_slice(&zero4))),
            (12, b("triangle offsets", bytemuck::cast_slice(&layout.tri_offsets))),
            (13, b("triangle list", bytemuck::cast_slice(&layout.tri_list))),
            (14, b("triangles", bytemuck::cast_slice(&layout.triangles))),
            (16, b("limit links", bytemuck::cast_slice(&layout.limit_links))),
        ];
        let params_value = Params::for_model(model, layout);
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: bytemuck::bytes_of(&params_value),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let tile_grid = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("tile grid"),
            contents: bytemuck::bytes_of(&tile_grid.copied().unwrap_or(bytemuck::Zeroable::zeroed())),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        Self {
            x: [b("x0", bytemuck::cast_slice(&x0)), b("x1", bytemuck::cast_slice(&x0))],
            v: [b("v0", bytemuck::cast_slice(&zero4)), b("v1", bytemuck::cast_slice(&zero4))],
            bound,
            seam_closed,
            reported,
            pre,
            params,
            params_value,
            tile_grid,
        }
    }

    /// The bind groups by (x_in parity, v_in parity): each reads x[a], v[b]
    /// and writes the others.
    fn bind_groups(&self, device: &wgpu::Device, layout: &wgpu::BindGroupLayout) -> Vec<wgpu::BindGroup> {
        let mut groups = Vec::new();
        for a in 0..2 {
            for b in 0..2 {
                let ping_pong = [(1, &self.x[a]), (2, &self.v[b]), (3, &self.x[1 - a]), (4, &self.v[1 - b])];
                let mut e = vec![
                    wgpu::BindGroupEntry { binding: 0, resource: self.params.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 17, resource: self.tile_grid.as_entire_binding() },
                ];
                for (binding, buf) in ping_pong.into_iter().chain(self.bound.iter().map(|(k, b)| (*k, b))) {
                    e.push(wgpu::BindGroupEntry { binding, resource: buf.as_entire_binding() });
                }
                groups.push(device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("cloth"), layout, entries: &e }));
            }
        }
        groups
    }
}

impl Params {
    fn for_model(model: &Model, layout: &ClothLayout) -> Self {
        let g = model.sim.gravity;
        Params {
            gravity_dt: [g[0] as f32, g[1] as f32, g[2] as f32, model.sim.dt as f32],
            box_min: [0.0, 0.0, 0.0, model.collision.offset as f32],
            box_max: [1.0, 1.0, 1.0, model.collision.map_resolution as f32],
            coeffs: [model.collision.friction_coefficient as f32, model.collision.resilience as f32, model.sim.tau as f32, model.sim.dt as f32],
            // w: 1 for forward Euler (the force kernel moves x with the old v).
            counts: [model.vertex_count() as u32, 0, 0, (model.sim.integrator == Integrator::ForwardEuler) as u32],
            slots: [layout.spring_slots, layout.limit_slots, model.view_axis as u32, 0],
            // y: how far out of the body along the view axis image space reports a contact (m).
            extra: [0.0, model.collision.image_contact.band(model.collision.offset) as f32, model.sim.sewing_speed as f32, 0.0],
        }
    }
}

impl Layouts {
    fn new(device: &wgpu::Device) -> Self {
        let buffer_entry = |binding: u32, ty: wgpu::BufferBindingType| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
            count: None,
        };
        // 17: the grid of the tile-resident step (shaders/wgpu_image/tile_step.wgsl).
        let mut entries = vec![buffer_entry(0, wgpu::BufferBindingType::Uniform), buffer_entry(17, wgpu::BufferBindingType::Uniform)];
        let read_only = [1, 2, 5, 7, 12, 13, 14, 16];
        for binding in [1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 12, 13, 14, 16] {
            entries.push(buffer_entry(binding, wgpu::BufferBindingType::Storage { read_only: read_only.contains(&binding) }));
        }
        let cloth = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("cloth"), entries: &entries });
        let tex_entry = |binding: u32, depth: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Texture {
                sample_type: if depth { wgpu::TextureSampleType::Depth } else { wgpu::TextureSampleType::Float { filterable: false } },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        };
        let maps = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("maps"),
            entries: &[tex_entry(0, true), tex_entry(1, true), tex_entry(2, false), tex_entry(3, false), tex_entry(4, false), tex_entry(5, false)],
        });
        let pipeline_layout = |label: &str, groups: &[Option<&wgpu::BindGroupLayout>]| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor { label: Some(label), bind_group_layouts: groups, immediate_size: 0 })
        };
        let pipelines = [pipeline_layout("cloth", &[Some(&cloth)]), pipeline_layout("collide", &[Some(&cloth), Some(&maps)])];
        Self { cloth, maps, pipelines }
    }
}

impl Pipelines {
    fn new(device: &wgpu::Device, model: &Model, layouts: &Layouts) -> Self {
        let module = |name: &str, src: &str| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(name), source: wgpu::ShaderSource::Wgsl(format!("{COMMON}\n{src}").into()) })
        };
        // `constants`: override constants (the colour class of a Gauss–Seidel
        // pipeline, one per class; the classes a Jacobi pass reads).
        let pipeline_with = |m: &wgpu::ShaderModule, entry: &str, layout: &wgpu::PipelineLayout, constants: &[(&str, f64)]| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(layout),
                module: m,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions { constants, ..Default::default() },
                cache: None,
            })
        };
        let [cloth, collide_layout] = &layouts.pipelines;
        let pipeline = |m: &wgpu::ShaderModule, entry: &str, layout: &wgpu::PipelineLayout| pipeline_with(m, entry, layout, &[]);
        let seams = module("seams", shaders::SEAMS);
        let vm = module("velocity_modification", shaders::VELOCITY_MODIFICATION);
        let integrate_src = shaders::INTEGRATE;
        // Collision is compiled after integration, for the fused kernel.
        let collide = module("collision_image", &[integrate_src, shaders::COLLISION_IMAGE].join("\n"));
        Pipelines {
            forces: pipeline(&module("forces", shaders::FORCES), "main", cloth),
            velocity_modification: (0..model.limit_classes()).map(|c| pipeline_with(&vm, "main", cloth, &[("COLOUR", c as f64)])).collect(),
            velocity_modification_jacobi: pipeline_with(&vm, "jacobi", cloth, &[("CLASSES", model.limit_classes() as f64)]),
            integrate: pipeline(&module("integrate", integrate_src), "integrate", cloth),
            seam_hold: pipeline(&seams, "hold", cloth),
            seam_close: pipeline(&seams, "close", cloth),
            seam_rejoin: pipeline(&seams, "rejoin", cloth),
            collide: pipeline(&collide, "collide", collide_layout),
            integrate_and_collide: pipeline(&collide, "integrate_and_collide", collide_layout),
            normals: pipeline(&module("normals", shaders::NORMALS), "main", cloth),
        }
    }
}

/// The body's map renderer and the collision kernels' bind group on its maps.
fn body_maps(gpu: &Arc<GpuContext>, model: &Model, layout: &wgpu::BindGroupLayout) -> Option<Maps> {
    model.body.is_present().then(|| {
        let renderer = crate::gpu::maps::MapRenderer::new(gpu, model);
        let views = [
            &renderer.depth_views[0],
            &renderer.depth_views[1],
            &renderer.color_views[0],
            &renderer.color_views[1],
            &renderer.velocity_views[0],
            &renderer.velocity_views[1],
        ];
        let entries: Vec<_> =
            views.iter().enumerate().map(|(k, v)| wgpu::BindGroupEntry { binding: k as u32, resource: wgpu::BindingResource::TextureView(v) }).collect();
        let collide_group = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("maps for collision"), layout, entries: &entries });
        Maps { renderer, collide_group }
    })
}

/// A query set of two timestamps per stage and the buffer they resolve to,
/// where the device times passes.
fn timestamp_queries(gpu: &GpuContext) -> Option<(wgpu::QuerySet, wgpu::Buffer)> {
    gpu.timestamps.then(|| {
        let set = gpu.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("stage timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: 2 * STAGES.len() as u32,
        });
        let buf = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timestamps"),
            size: 16 * STAGES.len() as u64,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        (set, buf)
    })
}

impl WgpuTechnique {
    pub(super) fn build(name: &'static str, gpu: Arc<GpuContext>, model: &Model, collision: CollisionMethod) -> Result<Self, TechniqueError> {
        check_fits(name, &gpu, model, collision)?;
        let device = &gpu.device;
        let layout = ClothLayout::build(model).map_err(|reason| TechniqueError::Unavailable { technique: name.into(), reason })?;
        let tile_grid = tile::grid(model);
        let buffers = ClothBuffers::new(device, model, &layout, tile_grid.as_ref().ok());
        let layouts = Layouts::new(device);
        let pipelines = Pipelines::new(device, model, &layouts);
        let groups = buffers.bind_groups(device, &layouts.cloth);
        let ClothBuffers { x, v, seam_closed, reported, pre, params, params_value, .. } = buffers;
        Ok(Self {
            gpu: gpu.clone(),
            n: model.vertex_count() as u32,
            x,
            v,
            seam_closed,
            reported,
            pre,
            params,
            params_value,
            groups,
            pipelines,
            fusion: Fusion::IntegrateCollide,
            name,
            tile: Err(tile_grid.err().unwrap_or_else(|| "not asked for".into())),
            maps: body_maps(&gpu, model, &layouts.maps),
            pipeline_layouts: layouts.pipelines,
            cur_x: 0,
            cur_v: 0,
            clock: None,
            pending: None,
            params_written: false,
            passes: model.sim.velocity_passes,
            step_plan: model.step_plan(crate::scene::CollisionMethod::Image),
            forward_euler: model.sim.integrator == Integrator::ForwardEuler,
            has_seams: !model.seams.is_empty(),
            maps_made_once: false,
            static_body: model.body.is_static(),
            queries: timestamp_queries(&gpu),
            times: StageTimes::default(),
            last_maps: None,
            ran_stages: StageSet::EMPTY,
            staging: Default::default(),
            host_encode: (0.0, 0),
        })
    }
}
