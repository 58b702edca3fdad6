//! The body's front and back depth and normal maps, rendered by wgpu render
//! passes: shared by the image-space techniques (t1 collides against the
//! textures; t2 has them handed to CUDA). The CPU reference rasterises the
//! same maps (src/collision/image.rs).

use super::GpuContext;
use crate::body::StepPose;
use crate::collision::image::{camera_box_around, DepthNormalMaps};
use crate::geometry::Aabb;
use crate::model::Model;
use wgpu::util::DeviceExt;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CameraUniform {
    box_min: [f32; 4],
    box_max: [f32; 4],
    back: [f32; 4],
}

/// Interleaved f32 position and normal per body vertex (the maps' vertex buffer layout).
fn vertex_data(mesh: &crate::geometry::TriMesh) -> Vec<f32> {
    mesh.positions.iter().zip(&mesh.normals).flat_map(|(p, n)| [p.x as f32, p.y as f32, p.z as f32, n.x as f32, n.y as f32, n.z as f32]).collect()
}

/// The renderer and its four textures (front/back depth, front/back normal).
pub struct MapRenderer {
    pub resolution: u32,
    pub depth: [wgpu::Texture; 2],
    pub depth_views: [wgpu::TextureView; 2],
    pub color: [wgpu::Texture; 2],
    pub color_views: [wgpu::TextureView; 2],
    cameras: [wgpu::Buffer; 2],
    camera_groups: [wgpu::BindGroup; 2],
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    pipeline: wgpu::RenderPipeline,
    /// The camera box of the last `update_body`.
    pub bounds: Aabb,
    /// World axis the cameras look along (Model::view_axis).
    pub view_axis: u32,
    staging: Option<wgpu::Buffer>,
    /// A moving human body: skinned on the device into `vertices`.
    skinner: Option<super::skin::Skinner>,
}

/// The four map textures of side `res`: (front, back) depth and normal, and their views.
struct MapTextures {
    depth: [wgpu::Texture; 2],
    color: [wgpu::Texture; 2],
}

impl MapTextures {
    fn new(device: &wgpu::Device, res: u32) -> Self {
        let tex = |label: &str, format: wgpu::TextureFormat| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width: res, height: res, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            })
        };
        Self {
            depth: [tex("front depth", wgpu::TextureFormat::Depth32Float), tex("back depth", wgpu::TextureFormat::Depth32Float)],
            color: [tex("front normal", wgpu::TextureFormat::Rgba8Unorm), tex("back normal", wgpu::TextureFormat::Rgba8Unorm)],
        }
    }
}

/// The front and back cameras' uniforms, their layout and bind groups.
struct Cameras {
    layout: wgpu::BindGroupLayout,
    buffers: [wgpu::Buffer; 2],
    groups: [wgpu::BindGroup; 2],
}

impl Cameras {
    fn new(device: &wgpu::Device) -> Self {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("camera"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            }],
        });
        let buffers = [0, 1].map(|k| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(if k == 0 { "front camera" } else { "back camera" }),
                size: std::mem::size_of::<CameraUniform>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        });
        let groups = [0, 1].map(|k| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("camera"),
                layout: &layout,
                entries: &[wgpu::BindGroupEntry { binding: 0, resource: buffers[k].as_entire_binding() }],
            })
        });
        Self { layout, buffers, groups }
    }
}

/// The maps' render pipeline: depth with less-than, the normal into RGBA8.
fn render_pipeline(device: &wgpu::Device, camera_layout: &wgpu::BindGroupLayout) -> wgpu::RenderPipeline {
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("maps"),
        source: wgpu::ShaderSource::Wgsl(concat!(include_str!("../../shaders/camera.wgsl"), "\n", include_str!("../../shaders/maps.wgsl")).into()),
    });
    let layout =
        device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor { label: Some("maps"), bind_group_layouts: &[Some(camera_layout)], immediate_size: 0 });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("maps"),
        layout: Some(&layout),
        vertex: wgpu::VertexState {
            module: &shader,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: 24,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3],
            })],
        },
        primitive: wgpu::PrimitiveState { topology: wgpu::PrimitiveTopology::TriangleList, cull_mode: None, ..Default::default() },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: wgpu::TextureFormat::Depth32Float,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &shader,
            entry_point: Some("fs"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState { format: wgpu::TextureFormat::Rgba8Unorm, blend: None, write_mask: wgpu::ColorWrites::ALL })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

impl MapRenderer {
    /// The renderer for the model's body (at t = 0; `update_body` moves it).
    pub fn new(gpu: &GpuContext, model: &Model) -> Self {
        let device = &gpu.device;
        let body = model.body.at(0.0);
        let idx: Vec<u32> = body.mesh.triangles.iter().flatten().copied().collect();
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("body vertices"),
            contents: bytemuck::cast_slice(&vertex_data(&body.mesh)),
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::STORAGE,
        });
        // Skinned on the device where the cameras' box is fixed for the whole motion.
        let skinner = match &model.body.human {
            Some(h) if !model.body.is_static() && body.camera_bounds.is_some() => Some(super::skin::Skinner::new(gpu, h, &vertices)),
            _ => None,
        };
        let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("body indices"),
            contents: bytemuck::cast_slice(&idx),
            usage: wgpu::BufferUsages::INDEX,
        });
        let MapTextures { depth, color } = MapTextures::new(device, model.collision.map_resolution);
        let view = |t: &wgpu::Texture| t.create_view(&Default::default());
        let cameras = Cameras::new(device);
        Self {
            resolution: model.collision.map_resolution,
            depth_views: [view(&depth[0]), view(&depth[1])],
            color_views: [view(&color[0]), view(&color[1])],
            depth,
            color,
            pipeline: render_pipeline(device, &cameras.layout),
            cameras: cameras.buffers,
            camera_groups: cameras.groups,
            vertices,
            indices,
            index_count: idx.len() as u32,
            bounds: Aabb::EMPTY,
            view_axis: model.view_axis as u32,
            staging: None,
            skinner,
        }
    }

    /// Whether the body is skinned on the device (only its joints are uploaded).
    pub fn skins_on_device(&self) -> bool {
        self.skinner.is_some()
    }

    /// Uploads the body's vertices (when it moved or was never drawn) and
    /// the camera boxes around it; returns the box.
    pub fn update_body(&mut self, gpu: &GpuContext, model: &Model, body: &StepPose, upload_vertices: bool) -> Aabb {
        let q = &gpu.queue;
        let bounds = camera_box_around(body.camera_bounds(), model.collision.offset);
        if upload_vertices {
            match (&self.skinner, body) {
                (Some(s), _) if !body.joint_transforms().is_empty() => s.set_joints(gpu, body.joint_transforms()),
                (_, StepPose::Whole(pose)) => q.write_buffer(&self.vertices, 0, bytemuck::cast_slice(&vertex_data(&pose.mesh))),
                (_, StepPose::Rig(_)) => unreachable!("a rig-only pose goes only to a technique that skins on its device"),
            }
        }
        self.bounds = bounds;
        let (lo, hi) = (bounds.min.as_vec3(), bounds.max.as_vec3());
        for k in 0..2 {
            let cam = CameraUniform { box_min: [lo.x, lo.y, lo.z, 0.0], box_max: [hi.x, hi.y, hi.z, 0.0], back: [k as f32, self.view_axis as f32, 0.0, 0.0] };
            q.write_buffer(&self.cameras[k], 0, bytemuck::bytes_of(&cam));
        }
        bounds
    }

    /// Encodes the front and back render passes; `timestamps`: a query set
    /// and the slot pair the front pass opens and the back pass closes.
    pub fn encode(&self, enc: &mut wgpu::CommandEncoder, timestamps: Option<(&wgpu::QuerySet, u32)>) {
        let m = self;
        // The skinning pass opens the maps' time where there is one.
        if let Some(s) = &m.skinner {
            s.encode(enc, timestamps);
        }
        let skinned = m.skinner.is_some();
        let tw = |k: u32| -> Option<wgpu::RenderPassTimestampWrites<'_>> {
            let (begin, end) = (k == 0 && !skinned, k == 1);
            timestamps.filter(|_| begin || end).map(|(set, slot)| wgpu::RenderPassTimestampWrites {
                query_set: set,
                beginning_of_pass_write_index: begin.then_some(slot),
                end_of_pass_write_index: end.then_some(slot + 1),
            })
        };
        for k in 0..2 {
            let mut rp = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some(if k == 0 { "front maps" } else { "back maps" }),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &m.color_views[k],
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &m.depth_views[k],
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Store }),
                    stencil_ops: None,
                }),
                timestamp_writes: tw(k as u32),
                occlusion_query_set: None,
                multiview_mask: None,
            });
            rp.set_pipeline(&m.pipeline);
            rp.set_bind_group(0, &m.camera_groups[k], &[]);
            rp.set_vertex_buffer(0, m.vertices.slice(..));
            rp.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
            rp.draw_indexed(0..m.index_count, 0, 0..1);
        }
    }

    /// Encodes copies of the four maps (front depth, back depth, front
    /// normal, back normal) into `buffer`, one plane of `row` x resolution
    /// bytes after the other (`row`: at least 4 x resolution, a multiple of 256).
    pub fn encode_copy_into(&self, enc: &mut wgpu::CommandEncoder, buffer: &wgpu::Buffer, row: u32) {
        let res = self.resolution;
        let size = (row * res) as u64;
        let textures = [&self.depth[0], &self.depth[1], &self.color[0], &self.color[1]];
        for (k, t) in textures.iter().enumerate() {
            let aspect = if k < 2 { wgpu::TextureAspect::DepthOnly } else { wgpu::TextureAspect::All };
            enc.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo { texture: t, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect },
                wgpu::TexelCopyBufferInfo {
                    buffer,
                    layout: wgpu::TexelCopyBufferLayout { offset: k as u64 * size, bytes_per_row: Some(row), rows_per_image: Some(res) },
                },
                wgpu::Extent3d { width: res, height: res, depth_or_array_layers: 1 },
            );
        }
    }

    /// The maps' resolution, pixels.
    pub fn resolution(&self) -> u32 {
        self.resolution
    }

    /// The four maps copied back to the host (texture -> buffer -> host).
    pub fn read(&mut self, gpu: &GpuContext) -> Result<DepthNormalMaps, String> {
        let device = &gpu.device;
        let res = self.resolution;
        let row = (4 * res).div_ceil(256) * 256;
        let size = (row * res) as u64;
        if self.staging.as_ref().is_none_or(|b| b.size() < 4 * size) {
            self.staging = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("maps readback"),
                size: 4 * size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        let m = &*self;
        let staging = m.staging.clone().expect("made above");
        let mut enc = device.create_command_encoder(&Default::default());
        m.encode_copy_into(&mut enc, &staging, row);
        gpu.queue.submit([enc.finish()]);
        let slice = staging.slice(..4 * size);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| e.to_string())?;
        let data = slice.get_mapped_range().map_err(|e| e.to_string())?;
        let plane = |k: usize| -> Vec<u8> {
            let base = k * size as usize;
            (0..res as usize).flat_map(|r| data[base + r * row as usize..base + r * row as usize + 4 * res as usize].to_vec()).collect()
        };
        let f = |k: usize| bytemuck::cast_slice::<u8, f32>(&plane(k)).to_vec();
        let c = |k: usize| plane(k).chunks_exact(4).map(|q| [q[0], q[1], q[2], q[3]]).collect::<Vec<[u8; 4]>>();
        let maps = DepthNormalMaps {
            resolution: res,
            bounds: m.bounds,
            view_axis: m.view_axis as usize,
            front_depth: f(0),
            back_depth: f(1),
            front_normal: c(2),
            back_normal: c(3),
        };
        drop(data);
        staging.unmap();
        Ok(maps)
    }
}
