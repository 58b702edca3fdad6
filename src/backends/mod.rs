//! Backends: the `Technique` interface (`technique`), the one registry of
//! techniques (`registry`), the f64 reference (`cpu`), the GPU devices
//! (`gpu`: wgpu, maps, shared memory; `cuda`: context, cloth pipeline, BVH)
//! and the techniques built on them, each named by what it is:
//! `wgpu_image` (t1), `cuda_image` (t2), `cuda_rays` (t3).

pub mod cpu;
pub mod cuda;
pub mod cuda_image;
pub mod cuda_rays;
pub mod gpu;
pub mod registry;
pub mod technique;
pub mod wgpu_image;
