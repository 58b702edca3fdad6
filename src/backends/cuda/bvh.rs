//! t3's BVH and ray kernels (kernels/bvh/bvh.cu) with one typed, safe method
//! per kernel, and a linear BVH on the device built from them: Morton codes,
//! bitonic sort, Karras's hierarchy, bottom-up refit.

use super::cloth::{F32s, U32s};
use super::proximity::ProximityKernels;
use super::CudaError;
use super::{launched, vertex_grid, StepParams};
use cudarc::driver::{CudaFunction, CudaSlice, CudaStream, LaunchConfig, PushKernelArg};
use std::sync::Arc;

/// kernels/bvh/bvh.cuh's `Box3`, m.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Box3 {
    pub lo: [f32; 3],
    pub hi: [f32; 3],
}

impl Box3 {
    /// The box of points given as floats `stride` apart.
    pub fn of(points: &[f32], stride: usize) -> Box3 {
        let mut b = Box3 { lo: [f32::MAX; 3], hi: [f32::MIN; 3] };
        for p in points.chunks_exact(stride) {
            for k in 0..3 {
                b.lo[k] = b.lo[k].min(p[k]);
                b.hi[k] = b.hi[k].max(p[k]);
            }
        }
        b
    }
}

/// kernels/bvh/rays.cuh's `RayParams` (same order, 4-byte fields).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RayParams {
    /// m
    pub ray_length: f32,
    pub swept: u32,
    pub has_body: u32,
    pub has_body_velocity: u32,
    pub self_collision: u32,
    pub record_rays: u32,
    pub part_start_count: u32,
}

// SAFETY: repr(C) structs of 4-byte scalars, laid out as the kernels'
// structs of the same names (tests/ray_contacts.rs compares the sizes).
unsafe impl cudarc::driver::DeviceRepr for Box3 {}
unsafe impl cudarc::driver::DeviceRepr for RayParams {}

/// Floats per `BvhNode` (4 ints, a Box3).
pub const NODE_FLOATS: usize = 10;

/// Counters `ray_contacts` keeps per step (kernels/bvh/bvh.cu's COUNT_*).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RayCounts {
    pub body: u32,
    pub cloth: u32,
    pub second_ray: u32,
    pub inside: u32,
    pub overflowed: u32,
}

impl RayCounts {
    pub const LEN: usize = 5;
    pub fn from_slice(c: &[u32]) -> Self {
        Self { body: c[0], cloth: c[1], second_ray: c[2], inside: c[3], overflowed: c[4] }
    }
}

pub struct BvhKernels {
    morton_codes: CudaFunction,
    bitonic_pass: CudaFunction,
    karras_hierarchy: CudaFunction,
    refit: CudaFunction,
    face_normals: CudaFunction,
    skin_body: CudaFunction,
    internal_area: CudaFunction,
    ray_contacts: CudaFunction,
    ray_response: CudaFunction,
    refit_swept: CudaFunction,
    /// The cloth-cloth proximity contact's kernels (kernels/bvh/proximity.cuh), launched by t3.
    pub proximity: ProximityKernels,
}

/// The buffers `ray_contacts` reads and writes, by name.
pub struct RayBuffers<'a> {
    pub x: &'a F32s,
    pub v: &'a F32s,
    pub normals: &'a F32s,
    pub body_nodes: &'a F32s,
    pub body_positions: &'a F32s,
    pub body_triangles: &'a U32s,
    pub body_normals: &'a F32s,
    pub body_velocity: &'a F32s,
    pub part_starts: &'a U32s,
    pub cloth_nodes: &'a F32s,
    pub cloth_triangles: &'a U32s,
    /// Per cloth vertex, its weld group's root (u32::MAX: none).
    pub cloth_weld_root: &'a U32s,
    pub buffer: &'a mut F32s,
    pub target: &'a mut F32s,
    pub surface: &'a mut F32s,
    pub rays: &'a mut F32s,
    pub counters: &'a mut U32s,
    pub pre: &'a mut F32s,
}

impl BvhKernels {
    pub fn load(ctx: &Arc<cudarc::driver::CudaContext>) -> Result<Self, CudaError> {
        let module = ctx
            .load_module(super::compiled_once("bvh", super::device_arch(ctx)?, super::compile_bvh)?)
            .map_err(CudaError::driver("loading the BVH kernels"))?;
        let f = |name: &str| module.load_function(name).map_err(CudaError::driver(format!("kernel `{name}`")));
        Ok(Self {
            morton_codes: f("morton_codes")?,
            bitonic_pass: f("bitonic_pass")?,
            karras_hierarchy: f("karras_hierarchy")?,
            refit: f("refit")?,
            face_normals: f("face_normals")?,
            skin_body: f("skin_body")?,
            internal_area: f("internal_area")?,
            ray_contacts: f("ray_contacts")?,
            ray_response: f("ray_response")?,
            refit_swept: f("refit_swept")?,
            proximity: ProximityKernels::load(&f)?,
        })
    }

    /// Face normals of `n` body triangles (positions 3 floats apart) into `out`.
    pub fn face_normals(&self, s: &Arc<CudaStream>, n: u32, pos: &F32s, tris: &U32s, out: &mut F32s) -> Result<(), CudaError> {
        let mut b = s.launch_builder(&self.face_normals);
        b.arg(&n).arg(pos).arg(tris).arg(out);
        // SAFETY: `face_normals`' arguments in order; tris holds 3n indices
        // into pos, out 3n floats.
        launched(unsafe { b.launch(vertex_grid(n)) })
    }

    /// Skins `n` body vertices (rest: 3 floats each; influences: 16 words
    /// each, `Rig::gpu_influences`; joints: 12 floats each,
    /// `gpu_joint_matrices`) into `pos`, and their velocity from what `pos`
    /// held into `velocity`.
    #[allow(clippy::too_many_arguments)]
    pub fn skin_body(
        &self,
        s: &Arc<CudaStream>,
        n: u32,
        rest: &F32s,
        influences: &U32s,
        joints: &F32s,
        inv_dt: f32,
        pos: &mut F32s,
        velocity: &mut F32s,
    ) -> Result<(), CudaError> {
        let mut b = s.launch_builder(&self.skin_body);
        b.arg(&n).arg(rest).arg(influences).arg(joints).arg(&inv_dt).arg(pos).arg(velocity);
        // SAFETY: `skin_body`'s arguments in order; rest, pos and velocity
        // hold 3n floats, influences 16n words whose joint indices are below
        // the joints' count (parse_rig checks them), joints 12 floats each.
        launched(unsafe { b.launch(vertex_grid(n)) })
    }

    pub fn ray_contacts(&self, s: &Arc<CudaStream>, p: &StepParams, r: &RayParams, b: RayBuffers<'_>) -> Result<(), CudaError> {
        let mut l = s.launch_builder(&self.ray_contacts);
        l.arg(p).arg(r).arg(b.x).arg(b.v).arg(b.normals);
        l.arg(b.body_nodes).arg(b.body_positions).arg(b.body_triangles).arg(b.body_normals).arg(b.body_velocity).arg(b.part_starts);
        l.arg(b.cloth_nodes).arg(b.cloth_triangles).arg(b.buffer).arg(b.target).arg(b.surface).arg(b.rays).arg(b.counters).arg(b.pre).arg(b.cloth_weld_root);
        // SAFETY: `ray_contacts`' arguments in order. Per-vertex buffers hold
        // p.n Vec4s (rays 4 p.n when r.record_rays); the body's buffers are
        // read only when r.has_body (its BVH over the body's triangles, the
        // velocity only when r.has_body_velocity), the cloth's nodes only
        // when r.self_collision; counters holds RayCounts::LEN; cloth_weld_root p.n u32s.
        launched(unsafe { l.launch(vertex_grid(p.n)) })
    }

    #[allow(clippy::too_many_arguments)]
    pub fn ray_response(
        &self,
        s: &Arc<CudaStream>,
        p: &StepParams,
        x: &mut F32s,
        v: &mut F32s,
        buffer: &F32s,
        target: &F32s,
        surface: &F32s,
    ) -> Result<(), CudaError> {
        let mut b = s.launch_builder(&self.ray_response);
        b.arg(p).arg(x).arg(v).arg(buffer).arg(target).arg(surface);
        // SAFETY: `ray_response`'s arguments in order; p.n Vec4s each.
        launched(unsafe { b.launch(vertex_grid(p.n)) })
    }
}

/// A linear BVH over triangles on the device (kernels/bvh/bvh.cuh's layout:
/// internal nodes 0..n-1, leaves after).
pub struct DeviceBvh {
    /// Triangles.
    pub n: u32,
    n_pow2: u32,
    pub nodes: F32s,
    codes: U32s,
    order: CudaSlice<i32>,
    boxes: F32s,
    counters: U32s,
    area: F32s,
}

impl DeviceBvh {
    /// Buffers for a BVH over `n` triangles (n > 0).
    pub fn alloc(s: &Arc<CudaStream>, n: u32) -> Result<Self, CudaError> {
        let n_pow2 = n.next_power_of_two();
        let e = |e: cudarc::driver::DriverError| CudaError::Driver { what: "BVH memory".into(), error: e };
        Ok(Self {
            n,
            n_pow2,
            nodes: s.alloc_zeros::<f32>(NODE_FLOATS * (2 * n as usize - 1)).map_err(e)?,
            codes: s.alloc_zeros::<u32>(n_pow2 as usize).map_err(e)?,
            order: s.alloc_zeros::<i32>(n_pow2 as usize).map_err(e)?,
            boxes: s.alloc_zeros::<f32>(6 * n as usize).map_err(e)?,
            counters: s.alloc_zeros::<u32>((n as usize).saturating_sub(1).max(1)).map_err(e)?,
            area: s.alloc_zeros::<f32>(1).map_err(e)?,
        })
    }

    /// Builds the hierarchy over the triangles at `pos` (floats `stride`
    /// apart) with Morton codes in `scene`, and fits its boxes.
    pub fn build(&mut self, k: &BvhKernels, s: &Arc<CudaStream>, pos: &F32s, stride: u32, tris: &U32s, scene: Box3) -> Result<(), CudaError> {
        let (n, n2) = (self.n, self.n_pow2);
        {
            let mut b = s.launch_builder(&k.morton_codes);
            b.arg(&n).arg(&n2).arg(pos).arg(&stride).arg(tris).arg(&scene).arg(&mut self.codes).arg(&mut self.order).arg(&mut self.boxes);
            // SAFETY: `morton_codes`' arguments in order: codes and order
            // hold n_pow2 entries, boxes n, tris 3n indices into pos.
            launched(unsafe { b.launch(vertex_grid(n2)) })?;
        }
        let mut size = 2u32;
        while size <= n2 {
            let mut j = size / 2;
            while j >= 1 {
                let mut b = s.launch_builder(&k.bitonic_pass);
                b.arg(&n2).arg(&mut self.codes).arg(&mut self.order).arg(&j).arg(&size);
                // SAFETY: `bitonic_pass`' arguments in order over n_pow2 entries.
                launched(unsafe { b.launch(vertex_grid(n2)) })?;
                j /= 2;
            }
            size *= 2;
        }
        {
            let mut b = s.launch_builder(&k.karras_hierarchy);
            b.arg(&n).arg(&self.codes).arg(&self.order).arg(&self.boxes).arg(&mut self.nodes).arg(&mut self.counters);
            // SAFETY: `karras_hierarchy`'s arguments in order: 2n - 1 nodes,
            // n - 1 counters, n sorted codes.
            launched(unsafe { b.launch(vertex_grid(n)) })?;
        }
        self.refit(k, s, pos, stride, tris)
    }

    /// Refits the boxes to the triangles' current positions.
    pub fn refit(&mut self, k: &BvhKernels, s: &Arc<CudaStream>, pos: &F32s, stride: u32, tris: &U32s) -> Result<(), CudaError> {
        let n = self.n;
        let mut b = s.launch_builder(&k.refit);
        b.arg(&n).arg(pos).arg(&stride).arg(tris).arg(&mut self.nodes).arg(&mut self.counters);
        // SAFETY: `refit`'s arguments in order; the nodes were built over
        // these n triangles; every counter is 0 between refits (the second
        // arrival at a node resets it).
        launched(unsafe { b.launch(vertex_grid(n)) })
    }

    /// Refits the boxes to each triangle over two positions (Vec4s), the
    /// step's start `a` and its end `b`: the proximity contact's swept tree.
    pub fn refit_swept(&mut self, k: &BvhKernels, s: &Arc<CudaStream>, a: &F32s, b: &F32s, tris: &U32s) -> Result<(), CudaError> {
        let n = self.n;
        let mut l = s.launch_builder(&k.refit_swept);
        l.arg(&n).arg(a).arg(b).arg(tris).arg(&mut self.nodes).arg(&mut self.counters);
        // SAFETY: `refit_swept`'s arguments in order; a and b hold a Vec4 for
        // every vertex the n triangles index; the nodes were built over them;
        // every counter is 0 between refits.
        launched(unsafe { l.launch(vertex_grid(n)) })
    }

    /// The rebuild rule's measure: the sum of the internal nodes' surface
    /// areas, m² (waits for the device); 0 for a single leaf.
    pub fn internal_area(&mut self, k: &BvhKernels, s: &Arc<CudaStream>) -> Result<f64, CudaError> {
        if self.n < 2 {
            return Ok(0.0);
        }
        let internal = self.n - 1;
        s.memset_zeros(&mut self.area).map_err(CudaError::driver("the BVH's area"))?;
        let mut b = s.launch_builder(&k.internal_area);
        b.arg(&internal).arg(&self.nodes).arg(&mut self.area);
        let cfg = LaunchConfig { grid_dim: (internal.div_ceil(super::BLOCK), 1, 1), block_dim: (super::BLOCK, 1, 1), shared_mem_bytes: 0 };
        // SAFETY: `internal_area`'s arguments in order over the tree's n - 1
        // internal nodes; its shared array holds BLOCK (128) floats, the
        // block size here; area holds a float.
        launched(unsafe { b.launch(cfg) })?;
        Ok(s.clone_dtoh(&self.area).map_err(CudaError::driver("the BVH's area"))?[0] as f64)
    }

    /// The root's box (waits for the device).
    pub fn root_box(&self, s: &Arc<CudaStream>) -> Result<Box3, CudaError> {
        let root = s.clone_dtoh(&self.nodes.slice(0..NODE_FLOATS)).map_err(CudaError::driver("the BVH's root box"))?;
        Ok(Box3 { lo: [root[4], root[5], root[6]], hi: [root[7], root[8], root[9]] })
    }
}
