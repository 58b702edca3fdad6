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

impl WgpuTechnique {
    pub(super) fn build(name: &'static str, gpu: Arc<GpuContext>, model: &Model, collision: CollisionMethod) -> Result<Self, TechniqueError> {
        if collision != CollisionMethod::Image && model.body.is_present() {
            return Err(TechniqueError::Unavailable {
                technique: name.into(),
                reason: format!("t1 detects collisions in image space only; use --collision image (got {})", collision.name()),
            });
        }
        let n = model.vertex_count() as u32;
        let device = &gpu.device;
        // The largest buffer, the slot-major links (12 B a link), must fit
        // the device's limits: a cloth too big for this device is unavailable
        // here, not a validation error.
        let (slots, _) = link_slots(model);
        let largest = n as u64 * slots.max(2) as u64 * 12;
        let limits = device.limits();
        let allowed = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
        if largest > allowed {
            return Err(TechniqueError::Unavailable {
                technique: name.into(),
                reason: format!("{n} vertices need {} MiB storage buffers; {} allows {} MiB", largest >> 20, gpu.info.name, allowed >> 20),
            });
        }
        let layout = ClothLayout::build(model).map_err(|reason| TechniqueError::Unavailable { technique: name.into(), reason })?;
        let (spring_slots, limit_slots) = (layout.spring_slots, layout.limit_slots);
        let (vp, links, tri_offsets, tri_list, tris, limit_links) =
            (&layout.vertex_params, &layout.links, &layout.tri_offsets, &layout.tri_list, &layout.triangles, &layout.limit_links);
        let x0 = positions(&model.rest_positions, model);
        let zero4 = vec![[0f32; 4]; n as usize];
        let b = |l: &str, d: &[u8]| storage(device, l, d, wgpu::BufferUsages::empty());
        let x = [b("x0", bytemuck::cast_slice(&x0)), b("x1", bytemuck::cast_slice(&x0))];
        let v = [b("v0", bytemuck::cast_slice(&zero4)), b("v1", bytemuck::cast_slice(&zero4))];
        let vp_buf = b("vertex params", bytemuck::cast_slice(vp));
        let link_buf = b("links", bytemuck::cast_slice(links));
        let seam_closed = b("seam closed", bytemuck::cast_slice(&vec![0u32; n as usize]));
        let reported = b("reported", bytemuck::cast_slice(&vec![0u32; n as usize]));
        let pre = b("pre-response positions", bytemuck::cast_slice(&zero4));
        let normals = b("normals", bytemuck::cast_slice(&zero4));
        let tri_off_buf = b("triangle offsets", bytemuck::cast_slice(tri_offsets));
        let tri_list_buf = b("triangle list", bytemuck::cast_slice(tri_list));
        let tris_buf = b("triangles", bytemuck::cast_slice(tris));
        let limit_link_buf = b("limit links", bytemuck::cast_slice(limit_links));
        let params_value = Params {
            gravity_dt: [model.sim.gravity[0] as f32, model.sim.gravity[1] as f32, model.sim.gravity[2] as f32, model.sim.dt as f32],
            box_min: [0.0, 0.0, 0.0, model.collision.offset as f32],
            box_max: [1.0, 1.0, 1.0, model.collision.map_resolution as f32],
            coeffs: [model.collision.friction_coefficient as f32, model.collision.resilience as f32, model.sim.tau as f32, model.sim.dt as f32],
            // w: 1 for forward Euler (the force kernel moves x with the old v).
            counts: [n, 0, 0, (model.sim.integrator == Integrator::ForwardEuler) as u32],
            slots: [spring_slots, limit_slots, model.view_axis as u32, 0],
        };
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: bytemuck::bytes_of(&params_value),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let tile_grid = tile::grid(model);
        let tile_grid_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("tile grid"),
            contents: bytemuck::bytes_of(&tile_grid.clone().unwrap_or(bytemuck::Zeroable::zeroed())),
            usage: wgpu::BufferUsages::UNIFORM,
        });

        let storage_entry = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Storage { read_only }, has_dynamic_offset: false, min_binding_size: None },
            count: None,
        };
        let uniform_entry = |binding: u32| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
            count: None,
        };
        // 17: the grid of the tile-resident step (shaders/tile_step.wgsl).
        let mut entries = vec![uniform_entry(0), uniform_entry(17)];
        for (binding, ro) in [
            (1, true),
            (2, true),
            (3, false),
            (4, false),
            (5, true),
            (7, true),
            (8, false),
            (9, false),
            (10, false),
            (11, false),
            (12, true),
            (13, true),
            (14, true),
            (16, true),
        ] {
            entries.push(storage_entry(binding, ro));
        }
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("cloth"), entries: &entries });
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
        let maps_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("maps"),
            entries: &[tex_entry(0, true), tex_entry(1, true), tex_entry(2, false), tex_entry(3, false)],
        });
        let pl_cloth =
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor { label: Some("cloth"), bind_group_layouts: &[Some(&layout)], immediate_size: 0 });
        let pl_collide = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("collide"),
            bind_group_layouts: &[Some(&layout), Some(&maps_layout)],
            immediate_size: 0,
        });
        let module = |name: &str, src: &str| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(name), source: wgpu::ShaderSource::Wgsl(format!("{COMMON}\n{src}").into()) })
        };
        let pipeline = |m: &wgpu::ShaderModule, entry: &str, layout: &wgpu::PipelineLayout| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(layout),
                module: m,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let seams_mod = module("seams", include_str!("../../shaders/seams.wgsl"));
        let forces = pipeline(&module("forces", include_str!("../../shaders/forces.wgsl")), "main", &pl_cloth);
        // One pipeline per colour class, the class an override constant.
        let pipeline_with = |m: &wgpu::ShaderModule, entry: &str, layout: &wgpu::PipelineLayout, colour: usize| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(layout),
                module: m,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions { constants: &[("COLOUR", colour as f64)], ..Default::default() },
                cache: None,
            })
        };
        let vm_mod = module("velocity_modification", include_str!("../../shaders/velocity_modification.wgsl"));
        let velocity_modification: Vec<wgpu::ComputePipeline> = (0..model.limit_classes()).map(|c| pipeline_with(&vm_mod, "main", &pl_cloth, c)).collect();
        let integrate_src = include_str!("../../shaders/integrate.wgsl");
        let integrate = pipeline(&module("integrate", integrate_src), "integrate", &pl_cloth);
        let seam_hold = pipeline(&seams_mod, "hold", &pl_cloth);
        let seam_close = pipeline(&seams_mod, "close", &pl_cloth);
        let seam_rejoin = pipeline(&seams_mod, "rejoin", &pl_cloth);
        // Collision is compiled after integration, for the fused kernel.
        let collide_mod = module("collision_image", &[integrate_src, include_str!("../../shaders/collision_image.wgsl")].join("\n"));
        let collide = pipeline(&collide_mod, "collide", &pl_collide);
        let integrate_and_collide = pipeline(&collide_mod, "integrate_and_collide", &pl_collide);
        let normals_pipeline = pipeline(&module("normals", include_str!("../../shaders/normals.wgsl")), "main", &pl_cloth);

        let mut groups = Vec::new();
        for a in 0..2 {
            for bb in 0..2 {
                // Bindings as in shaders/common.wgsl (6 and 15, once CSR offsets, are free).
                let bufs: [(u32, &wgpu::Buffer); 14] = [
                    (1, &x[a]),
                    (2, &v[bb]),
                    (3, &x[1 - a]),
                    (4, &v[1 - bb]),
                    (5, &vp_buf),
                    (7, &link_buf),
                    (8, &seam_closed),
                    (9, &reported),
                    (10, &pre),
                    (11, &normals),
                    (12, &tri_off_buf),
                    (13, &tri_list_buf),
                    (14, &tris_buf),
                    (16, &limit_link_buf),
                ];
                let mut e = vec![
                    wgpu::BindGroupEntry { binding: 0, resource: params.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 17, resource: tile_grid_buf.as_entire_binding() },
                ];
                for (binding, buf) in bufs {
                    e.push(wgpu::BindGroupEntry { binding, resource: buf.as_entire_binding() });
                }
                groups.push(device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("cloth"), layout: &layout, entries: &e }));
            }
        }

        let maps = model.body.is_present().then(|| {
            let renderer = crate::gpu::maps::MapRenderer::new(&gpu, model);
            let collide_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("maps for collision"),
                layout: &maps_layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&renderer.depth_views[0]) },
                    wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&renderer.depth_views[1]) },
                    wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::TextureView(&renderer.color_views[0]) },
                    wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&renderer.color_views[1]) },
                ],
            });
            Maps { renderer, collide_group }
        });
        let queries = gpu.timestamps.then(|| {
            let set = device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("stage timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count: 2 * STAGES.len() as u32,
            });
            let buf = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamps"),
                size: 16 * STAGES.len() as u64,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            (set, buf)
        });
        Ok(Self {
            gpu: gpu.clone(),
            n,
            x,
            v,
            seam_closed,
            reported,
            pre,
            params,
            params_value,
            groups,
            forces,
            velocity_modification,
            integrate,
            seam_hold,
            seam_close,
            seam_rejoin,
            collide,
            integrate_and_collide,
            fusion: Fusion::IntegrateCollide,
            name,
            normals_pipeline,
            tile: Err(tile_grid.err().unwrap_or_else(|| "not asked for".into())),
            pipeline_layouts: [pl_cloth.clone(), pl_collide.clone()],
            maps,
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
            queries,
            times: StageTimes::default(),
            last_maps: None,
            ran_stages: StageSet::EMPTY,
            staging: Default::default(),
            host_encode: (0.0, 0),
        })
    }
}
