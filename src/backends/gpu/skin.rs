//! Skinning the body on the device (shaders/gpu/skin.wgsl) for the maps: a
//! moving human body's maps are remade each step from the joints'
//! transforms alone (163 x 48 bytes), not its 13,380 vertices. The reference
//! is `body::skin`.

use super::{workgroup_grid, GpuContext};
use crate::body::human::HumanBody;
use crate::body::skin::gpu_joint_matrices;
use glam::DAffine3;
use wgpu::util::DeviceExt;

/// A joint's transform's rate of change from `start` to `end` over `dt` (s),
/// as an affine map's parts (not itself a transform).
fn joint_rate(start: &DAffine3, end: &DAffine3, dt: f64) -> DAffine3 {
    DAffine3 { matrix3: (end.matrix3 - start.matrix3) * (1.0 / dt), translation: (end.translation - start.translation) / dt }
}

pub struct Skinner {
    _params: wgpu::Buffer,
    /// Per joint its transform, then per joint its rate of change over the step.
    joints: wgpu::Buffer,
    /// The time (s) of the transforms last uploaded and those transforms
    /// (world space): the next step starts at them if it starts then.
    last: Option<(f64, Vec<DAffine3>)>,
    /// The step, s.
    dt: f64,
    group: wgpu::BindGroup,
    pipeline: wgpu::ComputePipeline,
    groups: (u32, u32),
}

impl Skinner {
    /// Uploads the rest mesh and the weights once; `out` is the maps'
    /// vertex buffer (`VERTEX_FLOATS` f32 a vertex), written by `encode`;
    /// `dt`: the step (s).
    pub fn new(gpu: &GpuContext, human: &HumanBody, out: &wgpu::Buffer, dt: f64) -> Self {
        let device = &gpu.device;
        let n = human.rest.positions.len() as u32;
        let rest: Vec<f32> = human
            .rest
            .positions
            .iter()
            .zip(&human.rest.normals)
            .flat_map(|(p, q)| [p.x as f32, p.y as f32, p.z as f32, 1.0, q.x as f32, q.y as f32, q.z as f32, 0.0])
            .collect();
        let storage = |label: &str, bytes: &[u8], usage: wgpu::BufferUsages| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents: bytes, usage })
        };
        let rest = storage("body rest", bytemuck::cast_slice(&rest), wgpu::BufferUsages::STORAGE);
        let influences = storage("body influences", bytemuck::cast_slice(&human.rig.gpu_influences()), wgpu::BufferUsages::STORAGE);
        let joints = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("body joints"),
            size: (2 * human.rig.joints.len() * 48) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let groups = workgroup_grid(n, 64);
        let joint_count = human.rig.joints.len() as u32;
        let params = storage("skin params", bytemuck::cast_slice(&[n, groups.0 * 64, joint_count, 0]), wgpu::BufferUsages::UNIFORM);
        let shader =
            device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("skin"), source: wgpu::ShaderSource::Wgsl(super::shaders::SKIN.into()) });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("skin"),
            layout: None,
            module: &shader,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("skin"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: rest.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: influences.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: joints.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: out.as_entire_binding() },
            ],
        });
        Self { _params: params, joints, last: None, dt, group, pipeline, groups }
    }

    /// Uploads the joint transforms (world space) at the end of the step
    /// that starts at `start_time` (s), and their rates of change over it,
    /// taken in f64: the vertices' velocities are these rates skinned, the
    /// step's difference of positions over dt without f32's cancellation.
    /// The start's transforms are the last upload's where that ended at
    /// `start_time` (steps in turn), else the model's body at that time (the
    /// first step, or one after a state was uploaded).
    pub fn set_joints(&mut self, gpu: &GpuContext, model: &crate::model::Model, start_time: f64, transforms: &[DAffine3]) {
        let start = match self.last.take() {
            Some((t, joints)) if (t - start_time).abs() <= 1e-9 => joints,
            _ => model.body.joints_only_at(start_time).map_or_else(|| model.body.at(start_time).joint_transforms, |r| r.joint_transforms),
        };
        let mut data = gpu_joint_matrices(transforms);
        let rates: Vec<DAffine3> = if start.len() == transforms.len() {
            transforms.iter().zip(&start).map(|(end, start)| joint_rate(start, end, self.dt)).collect()
        } else {
            vec![DAffine3::ZERO; transforms.len()]
        };
        data.extend(gpu_joint_matrices(&rates));
        gpu.queue.write_buffer(&self.joints, 0, bytemuck::cast_slice(&data));
        self.last = Some((start_time + self.dt, transforms.to_vec()));
    }

    /// Encodes the skinning pass (before the maps' render passes); `begin`:
    /// a query set and slot to stamp its start with.
    pub fn encode(&self, enc: &mut wgpu::CommandEncoder, begin: Option<(&wgpu::QuerySet, u32)>) {
        let timestamp_writes = begin.map(|(set, slot)| wgpu::ComputePassTimestampWrites {
            query_set: set,
            beginning_of_pass_write_index: Some(slot),
            end_of_pass_write_index: None,
        });
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("skin"), timestamp_writes });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.group, &[]);
        pass.dispatch_workgroups(self.groups.0, self.groups.1, 1);
    }
}
