//! The body's front and back depth and normal maps, rendered by wgpu render
//! passes: shared by the image-space techniques (t1 collides against the
//! textures; t2 has them handed to CUDA). The CPU reference rasterises the
//! same maps (src/collision/image.rs).

use super::GpuContext;
use crate::body::{BodyVelocity, StepPose};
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

/// f32s per body vertex in the maps' vertex buffer: position, normal, velocity.
pub const VERTEX_FLOATS: usize = 9;

/// Interleaved f32 position, normal and velocity (m/s; zero at rest) per
/// body vertex (the maps' vertex buffer layout).
fn vertex_data(mesh: &crate::geometry::TriMesh, velocity: Option<&[glam::DVec3]>) -> Vec<f32> {
    let still = glam::DVec3::ZERO;
    let velocity = |i: usize| velocity.map_or(still, |v| v[i]);
    mesh.positions
        .iter()
        .zip(&mesh.normals)
        .enumerate()
        .flat_map(|(i, (p, n))| {
            let u = velocity(i);
            [p.x as f32, p.y as f32, p.z as f32, n.x as f32, n.y as f32, n.z as f32, u.x as f32, u.y as f32, u.z as f32]
        })
        .collect()
}

/// The renderer and its six textures (front/back depth, normal and surface velocity).
pub struct MapRenderer {
    pub resolution: u32,
    pub depth: [wgpu::Texture; 2],
    pub depth_views: [wgpu::TextureView; 2],
    pub color: [wgpu::Texture; 2],
    pub color_views: [wgpu::TextureView; 2],
    /// The body's surface velocity, m/s (RGBA32 float, w unused).
    pub velocity: [wgpu::Texture; 2],
    pub velocity_views: [wgpu::TextureView; 2],
    /// The body moves: `read` hands out the velocity maps too.
    moving: bool,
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

/// The six map textures of side `res`: (front, back) depth, normal and velocity.
struct MapTextures {
    depth: [wgpu::Texture; 2],
    color: [wgpu::Texture; 2],
    velocity: [wgpu::Texture; 2],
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
            velocity: [tex("front velocity", VELOCITY_FORMAT), tex("back velocity", VELOCITY_FORMAT)],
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

/// The velocity maps' texel format (16 bytes).
const VELOCITY_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;

/// The maps' render pipeline: depth with less-than, the normal into RGBA8,
/// the surface velocity into RGBA32 float.
fn render_pipeline(device: &wgpu::Device, camera_layout: &wgpu::BindGroupLayout) -> wgpu::RenderPipeline {
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("maps"),
        source: wgpu::ShaderSource::Wgsl([super::shaders::CAMERA, super::shaders::MAPS].join("\n").into()),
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
                array_stride: 4 * VERTEX_FLOATS as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x3],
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
            targets: &[
                Some(wgpu::ColorTargetState { format: wgpu::TextureFormat::Rgba8Unorm, blend: None, write_mask: wgpu::ColorWrites::ALL }),
                Some(wgpu::ColorTargetState { format: VELOCITY_FORMAT, blend: None, write_mask: wgpu::ColorWrites::ALL }),
            ],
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
            contents: bytemuck::cast_slice(&vertex_data(&body.mesh, None)),
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::STORAGE,
        });
        // Skinned on the device where the cameras' box is fixed for the whole motion.
        let skinner = match &model.body.human {
            Some(h) if !model.body.is_static() && body.camera_bounds.is_some() => Some(super::skin::Skinner::new(gpu, h, &vertices, model.sim.dt)),
            _ => None,
        };
        let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("body indices"),
            contents: bytemuck::cast_slice(&idx),
            usage: wgpu::BufferUsages::INDEX,
        });
        let MapTextures { depth, color, velocity } = MapTextures::new(device, model.collision.map_resolution);
        let view = |t: &wgpu::Texture| t.create_view(&Default::default());
        let cameras = Cameras::new(device);
        Self {
            resolution: model.collision.map_resolution,
            depth_views: [view(&depth[0]), view(&depth[1])],
            color_views: [view(&color[0]), view(&color[1])],
            velocity_views: [view(&velocity[0]), view(&velocity[1])],
            depth,
            color,
            velocity,
            moving: !model.body.is_static(),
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

    /// Uploads the body at the end of the step that starts at `start_time`
    /// (s): its vertices and their velocities over the step (`velocity`, or
    /// skinned on the device; when it moved or was never drawn) and the
    /// camera boxes around it; returns the box.
    pub fn update_body(
        &mut self,
        gpu: &GpuContext,
        model: &Model,
        start_time: f64,
        body: &StepPose,
        velocity: Option<&BodyVelocity>,
        upload_vertices: bool,
    ) -> Aabb {
        let q = &gpu.queue;
        let bounds = camera_box_around(body.camera_bounds(), model.collision.offset);
        if upload_vertices {
            match (&mut self.skinner, body) {
                (Some(s), _) if !body.joint_transforms().is_empty() => s.set_joints(gpu, model, start_time, body.joint_transforms()),
                (_, StepPose::Whole(pose)) => {
                    let velocity = velocity.map(|v| v.per_vertex(&pose.mesh));
                    q.write_buffer(&self.vertices, 0, bytemuck::cast_slice(&vertex_data(&pose.mesh, velocity.as_deref())))
                }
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
                color_attachments: &[&m.color_views[k], &m.velocity_views[k]].map(|view| {
                    Some(wgpu::RenderPassColorAttachment {
                        view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store },
                    })
                }),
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

    /// Bytes of the planes `encode_copy_into` writes with rows of `row`
    /// bytes: four of depth and normal, then (a moving body's) two of velocity.
    pub fn copy_size(&self, row: u32) -> u64 {
        let plane = (row * self.resolution) as u64;
        4 * plane + if self.moving { 2 * 4 * plane } else { 0 }
    }

    /// Encodes copies of the maps (front depth, back depth, front normal,
    /// back normal, then for a moving body front and back velocity) into
    /// `buffer`, one plane after the other: rows of `row` bytes (at least 4
    /// x resolution, a multiple of 256) for the first four, of 4 x `row` for
    /// the velocity planes (16 bytes a texel).
    pub fn encode_copy_into(&self, enc: &mut wgpu::CommandEncoder, buffer: &wgpu::Buffer, row: u32) {
        let res = self.resolution;
        let size = (row * res) as u64;
        let mut planes = vec![(&self.depth[0], row), (&self.depth[1], row), (&self.color[0], row), (&self.color[1], row)];
        if self.moving {
            planes.extend([(&self.velocity[0], 4 * row), (&self.velocity[1], 4 * row)]);
        }
        let mut offset = 0;
        for (k, (t, bytes_per_row)) in planes.into_iter().enumerate() {
            let aspect = if k < 2 { wgpu::TextureAspect::DepthOnly } else { wgpu::TextureAspect::All };
            enc.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo { texture: t, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect },
                wgpu::TexelCopyBufferInfo {
                    buffer,
                    layout: wgpu::TexelCopyBufferLayout { offset, bytes_per_row: Some(bytes_per_row), rows_per_image: Some(res) },
                },
                wgpu::Extent3d { width: res, height: res, depth_or_array_layers: 1 },
            );
            offset += size * (bytes_per_row / row) as u64;
        }
    }

    /// The maps' resolution, pixels.
    pub fn resolution(&self) -> u32 {
        self.resolution
    }

    /// The maps copied back to the host (texture -> buffer -> host).
    pub fn read(&mut self, gpu: &GpuContext) -> Result<DepthNormalMaps, String> {
        let device = &gpu.device;
        let res = self.resolution;
        let row = (4 * res).div_ceil(256) * 256;
        let total = self.copy_size(row);
        if self.staging.as_ref().is_none_or(|b| b.size() < total) {
            self.staging = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("maps readback"),
                size: total,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        let m = &*self;
        let staging = m.staging.clone().expect("made above");
        let mut enc = device.create_command_encoder(&Default::default());
        m.encode_copy_into(&mut enc, &staging, row);
        gpu.queue.submit([enc.finish()]);
        let slice = staging.slice(..total);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| e.to_string())?;
        let data = slice.get_mapped_range().map_err(|e| e.to_string())?;
        let size = (row * res) as usize;
        // A plane's texels of `texel` bytes, rows of `row_bytes`, from byte `base`.
        let plane = |base: usize, row_bytes: usize, texel: usize| -> Vec<u8> {
            (0..res as usize).flat_map(|r| data[base + r * row_bytes..base + r * row_bytes + texel * res as usize].to_vec()).collect()
        };
        let f = |k: usize| bytemuck::cast_slice::<u8, f32>(&plane(k * size, row as usize, 4)).to_vec();
        let c = |k: usize| plane(k * size, row as usize, 4).chunks_exact(4).map(|q| [q[0], q[1], q[2], q[3]]).collect::<Vec<[u8; 4]>>();
        let velocity = |k: usize| -> Vec<[f32; 3]> {
            if !m.moving {
                return Vec::new();
            }
            let texels = plane(4 * size + k * 4 * size, 4 * row as usize, 16);
            bytemuck::cast_slice::<u8, [f32; 4]>(&texels).iter().map(|q| [q[0], q[1], q[2]]).collect()
        };
        let maps = DepthNormalMaps {
            resolution: res,
            bounds: m.bounds,
            view_axis: m.view_axis as usize,
            front_depth: f(0),
            back_depth: f(1),
            front_normal: c(2),
            back_normal: c(3),
            front_velocity: velocity(0),
            back_velocity: velocity(1),
        };
        drop(data);
        staging.unmap();
        Ok(maps)
    }
}
