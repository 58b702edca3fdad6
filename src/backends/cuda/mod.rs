//! CUDA through cudarc (dynamic loading): finding the libraries, compiling
//! the kernels in `kernels/` with NVRTC. The CUDA techniques (t2, t3) share
//! it. The one module allowed `unsafe` (the crate denies it everywhere
//! else): cudarc's library probes and kernel launches are unsafe calls, and
//! the CUDA–Vulkan hand-off will be too; each block says why it is sound.
#![allow(unsafe_code)]

pub mod bvh;
pub mod cloth;
mod error;
pub mod proximity;
pub use error::CudaError;

/// The kernels' headers, by the name they are included as.
const HEADERS: &[(&str, &str)] = &[
    ("cloth.cuh", include_str!("../../../kernels/cloth/cloth.cuh")),
    ("tile.cuh", include_str!("../../../kernels/cloth/tile.cuh")),
    ("bvh.cuh", include_str!("../../../kernels/bvh/bvh.cuh")),
    ("rays.cuh", include_str!("../../../kernels/bvh/rays.cuh")),
    ("proximity.cuh", include_str!("../../../kernels/bvh/proximity.cuh")),
    ("skin.cuh", include_str!("../../../kernels/bvh/skin.cuh")),
];

/// `source` with its `#include "X.cuh"` lines replaced by the headers, each
/// once (NVRTC is given one string, no include path).
fn inline_headers(source: &str, done: &mut Vec<&'static str>) -> String {
    let mut out = String::new();
    for line in source.lines() {
        let included = line.trim().strip_prefix("#include \"").and_then(|r| r.strip_suffix('"'));
        match included.and_then(|name| HEADERS.iter().find(|(n, _)| *n == name)) {
            Some((name, text)) => {
                if !done.contains(name) {
                    done.push(name);
                    out.push_str(&inline_headers(text, done));
                }
            }
            None => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    out
}

/// The cloth kernels' source as NVRTC compiles it: kernels/cloth/cloth.cu with
/// kernels/cloth/cloth.cuh inlined.
pub fn cloth_source() -> String {
    inline_headers(include_str!("../../../kernels/cloth/cloth.cu"), &mut Vec::new())
}

/// Names of every kernel in `cloth_source`, which a technique loads.
pub const CLOTH_KERNELS: &[&str] = &[
    "forces",
    "integrate",
    "collide",
    "velocity_modification_class",
    "velocity_modification_jacobi",
    "seam_hold",
    "seam_close",
    "normals",
    "block_steps",
    "tile_step",
];

/// The BVH and ray kernels' source (kernels/bvh/bvh.cu with its headers inlined), for t3.
pub fn bvh_source() -> String {
    inline_headers(include_str!("../../../kernels/bvh/bvh.cu"), &mut Vec::new())
}

/// Names of every kernel in `bvh_source`.
pub const BVH_KERNELS: &[&str] = &[
    "morton_codes",
    "bitonic_pass",
    "karras_hierarchy",
    "refit",
    "face_normals",
    "skin_body",
    "internal_area",
    "ray_contacts",
    "ray_response",
    "refit_swept",
    "proximity_begin",
    "proximity_pairs",
    "proximity_repel",
    "proximity_impacts",
    "proximity_mean",
    "proximity_end",
];

/// The BVH kernels compiled to PTX for `arch`, without contracting
/// multiply-adds (`--fmad=false`): the watertight ray-triangle test's
/// edge functions must round as the CPU build of the header does
/// (build.rs: -ffp-contract=off), so that a ray through an edge shared by
/// two triangles hits one of them from either side; NVRTC contracts by default.
pub fn compile_bvh(arch: &'static str) -> Result<cudarc::nvrtc::Ptx, CudaError> {
    nvrtc_available()?;
    let opts = cudarc::nvrtc::CompileOptions { arch: Some(arch), name: Some("bvh.cu".into()), fmad: Some(false), ..Default::default() };
    cudarc::nvrtc::compile_ptx_with_opts(bvh_source(), opts).map_err(|e| CudaError::Compile { file: "bvh/bvh.cu", arch, log: e.to_string() })
}

/// Where cudarc looks for a CUDA library, for the "unavailable" message.
fn looked_for(lib: &str) -> String {
    let names = cudarc::get_lib_name_candidates(lib);
    format!(
        "looked for {} on the loader path (LD_LIBRARY_PATH={})",
        names.iter().filter(|n| n.contains(".so") && !n.contains("64")).cloned().collect::<Vec<_>>().join(", "),
        std::env::var("LD_LIBRARY_PATH").unwrap_or_default()
    )
}

/// Whether NVRTC can be loaded, or where it was looked for. Must be asked
/// before any other NVRTC call: cudarc panics where the library is missing.
pub fn nvrtc_available() -> Result<(), CudaError> {
    // SAFETY: is_culib_present only tries to dlopen the candidate library
    // names (libloading) and drops what it opened; no symbol is called.
    if unsafe { cudarc::nvrtc::sys::is_culib_present() } {
        Ok(())
    } else {
        Err(CudaError::Missing(format!("no NVRTC library: {} (pip install nvidia-cuda-nvrtc, or the CUDA toolkit's lib64)", looked_for("nvrtc"))))
    }
}

/// The loaded NVRTC's (major, minor) version: the kernels must compile with
/// the GPU machine's (13.0), which refuses what newer ones accept.
pub fn nvrtc_version() -> Result<(i32, i32), CudaError> {
    nvrtc_available()?;
    let (mut major, mut minor) = (0, 0);
    // SAFETY: nvrtcVersion writes two ints through the pointers it is given.
    let status = unsafe { cudarc::nvrtc::sys::nvrtcVersion(&mut major, &mut minor) };
    if status == cudarc::nvrtc::sys::nvrtcResult::NVRTC_SUCCESS {
        Ok((major, minor))
    } else {
        Err(CudaError::Missing(format!("nvrtcVersion answered {status:?}")))
    }
}

/// Whether the CUDA driver library can be loaded (a GPU machine), or where
/// it was looked for.
pub fn driver_available() -> Result<(), CudaError> {
    // SAFETY: as for NVRTC: only dlopen attempts.
    if unsafe { cudarc::driver::sys::is_culib_present() } {
        Ok(())
    } else {
        Err(CudaError::Missing(format!("no CUDA driver library: {}", looked_for("cuda"))))
    }
}

/// The cloth kernels compiled to PTX for `arch` (for example
/// "compute_90"), or NVRTC's log.
pub fn compile_cloth(arch: &'static str) -> Result<cudarc::nvrtc::Ptx, CudaError> {
    nvrtc_available()?;
    let opts = cudarc::nvrtc::CompileOptions { arch: Some(arch), name: Some("cloth.cu".into()), ..Default::default() };
    cudarc::nvrtc::compile_ptx_with_opts(cloth_source(), opts).map_err(|e| CudaError::Compile { file: "cloth/cloth.cu", arch, log: e.to_string() })
}

/// Step parameters as kernels/cloth/cloth.cu's `StepParams` (same field order, all 4 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepParams {
    pub gravity: [f32; 3],
    pub dt: f32,
    pub kick: f32,
    pub tau: f32,
    pub mu: f32,
    pub resilience: f32,
    pub offset: f32,
    pub n: u32,
    pub slots: u32,
    pub forward_euler: u32,
    pub write_pre: u32,
    /// The share of the viscous force at the kick's new velocity (model::vertex_update::damping_theta).
    pub damping_theta: f32,
    /// 1/s (Model::sewing_damping_at_step).
    pub sewing_damping: f32,
    /// m: how far out of the body along the view axis an image contact may be (ImageContactTest::band).
    pub image_band: f32,
    /// m/s (simulation.sewing_speed).
    pub sewing_speed: f32,
    /// 1/s (Model::hold_rate_at_step).
    pub hold_rate: f32,
}

/// The maps' size and camera box as kernels/cloth/cloth.cu's `MapParams`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MapParams {
    pub resolution: u32,
    pub view_axis: u32,
    pub box_min: [f32; 3],
    pub box_max: [f32; 3],
    /// Device addresses of the front and back velocity planes (4 f32 a
    /// texel, m/s); 0 for a body at rest.
    pub front_velocity: u64,
    pub back_velocity: u64,
}

impl StepParams {
    /// A batched step's parameters for `model` (the kick dt; no pre-response
    /// positions), `slots` spring slots per vertex.
    pub fn for_model(model: &crate::model::Model, slots: u32) -> Self {
        let g = model.sim.gravity;
        Self {
            gravity: [g[0] as f32, g[1] as f32, g[2] as f32],
            dt: model.sim.dt as f32,
            kick: model.sim.dt as f32,
            tau: model.sim.tau as f32,
            mu: model.collision.friction_coefficient as f32,
            resilience: model.collision.resilience as f32,
            offset: model.collision.offset as f32,
            n: model.vertex_count() as u32,
            slots,
            forward_euler: (model.sim.integrator == crate::scene::Integrator::ForwardEuler) as u32,
            write_pre: 0,
            // A batched step is never leapfrog's first.
            damping_theta: crate::model::vertex_update::damping_theta(model.sim.integrator, 1) as f32,
            sewing_damping: 0.0,
            image_band: model.collision.image_contact.band(model.collision.offset) as f32,
            sewing_speed: model.sim.sewing_speed as f32,
            hold_rate: 0.0,
        }
    }
}

// SAFETY: all four are repr(C) structs of 4-byte scalars, laid out exactly
// as the kernels' structs of the same names (no pointers, no padding; the
// tile structs' sizes are checked against the header in tests/cuda_tile.rs).
unsafe impl cudarc::driver::DeviceRepr for StepParams {}
unsafe impl cudarc::driver::DeviceRepr for MapParams {}
unsafe impl cudarc::driver::DeviceRepr for crate::gpu::tile::TileGrid {}
unsafe impl cudarc::driver::DeviceRepr for crate::gpu::tile::TileLaunch {}

use cudarc::driver::{CudaFunction, CudaSlice, CudaStream, LaunchConfig, PushKernelArg};
use std::sync::Arc;

/// The cloth kernels of kernels/cloth/cloth.cu, loaded, with one safe method per
/// kernel: each takes exactly the kernel's arguments, typed, so a launch
/// cannot pass the wrong buffers.
pub struct ClothKernels {
    forces: CudaFunction,
    integrate: CudaFunction,
    collide: CudaFunction,
    velocity_modification_class: CudaFunction,
    velocity_modification_jacobi: CudaFunction,
    seam_hold: CudaFunction,
    seam_close: CudaFunction,
    normals: CudaFunction,
    block_steps: CudaFunction,
    /// The most threads a block of `block_steps` can have, as loaded (its
    /// registers decide; `__launch_bounds__(1024)` asks for 1024).
    block_max_threads: u32,
    tile_step: CudaFunction,
    /// Shared memory a `tile_step` block may take on this device, bytes.
    pub tile_shared_bytes: u32,
}

/// Region cells `tile_step` takes: kernels/cloth/tile.cuh's TILE_THREADS x TILE_CELLS_PER_THREAD.
pub const TILE_MAX_CELLS: u32 = 256 * 32;

/// What one velocity-modification launch runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitLaunch {
    /// One colour class of a Gauss–Seidel pass (0: the tethers).
    Class(u32),
    /// A Jacobi pass over the model's `classes` colour classes.
    Jacobi { classes: u32 },
}

/// The most vertices `block_steps` takes: 4 per thread of a 1024-thread
/// block (kernels/cloth/cloth.cu's BLOCK_VERTICES_PER_THREAD), x and v in 128 KiB
/// of shared memory.
pub const BLOCK_MAX_VERTICES: usize = 4096;

/// The maps `block_steps` reads (image collision), as `collide` takes them.
pub struct BlockMaps<'a> {
    pub params: &'a MapParams,
    /// Front depth, back depth, front normal, back normal.
    pub maps: (&'a F32s, &'a F32s, &'a Bytes, &'a Bytes),
}

/// What `block_steps` runs: the step plan's op codes (StepPlan::op_codes,
/// on the device), `steps` times.
#[derive(Debug, Clone, Copy)]
pub struct BlockPlan<'a> {
    pub ops: &'a U32s,
    pub steps: u32,
}

/// Threads per block (as t1's workgroups).
pub const BLOCK: u32 = 128;

/// A launch over `n` vertices: one thread each, the grid in two dimensions
/// past 65535 blocks (as gpu::workgroup_grid; kernels' `vertex_index`).
pub fn vertex_grid(n: u32) -> LaunchConfig {
    let (gx, gy) = crate::gpu::workgroup_grid(n, BLOCK);
    LaunchConfig { grid_dim: (gx, gy, 1), block_dim: (BLOCK, 1, 1), shared_mem_bytes: 0 }
}

use cloth::{F32s, U32s};
pub type Bytes = CudaSlice<u8>;

pub(crate) fn launched(r: Result<Option<(cudarc::driver::CudaEvent, cudarc::driver::CudaEvent)>, cudarc::driver::DriverError>) -> Result<(), CudaError> {
    r.map(|_| ()).map_err(CudaError::driver("kernel launch"))
}

/// `compile(arch)` once per process for each (source, arch): a bench or a
/// test suite makes a technique many times, and NVRTC takes seconds.
fn compiled_once(
    source: &'static str,
    arch: &'static str,
    compile: fn(&'static str) -> Result<cudarc::nvrtc::Ptx, CudaError>,
) -> Result<cudarc::nvrtc::Ptx, CudaError> {
    type Cache = Vec<(&'static str, &'static str, cudarc::nvrtc::Ptx)>;
    static CACHE: std::sync::Mutex<Cache> = std::sync::Mutex::new(Vec::new());
    let mut cache = CACHE.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((_, _, ptx)) = cache.iter().find(|(s, a, _)| *s == source && *a == arch) {
        return Ok(ptx.clone());
    }
    let ptx = compile(arch)?;
    cache.push((source, arch, ptx.clone()));
    Ok(ptx)
}

/// The context's device as an NVRTC architecture ("compute_90").
pub fn device_arch(ctx: &Arc<cudarc::driver::CudaContext>) -> Result<&'static str, CudaError> {
    let (major, minor) = (
        ctx.attribute(cudarc::driver::sys::CUdevice_attribute::CU_DEVICE_ATTRIBUTE_COMPUTE_CAPABILITY_MAJOR)
            .map_err(CudaError::driver("the device's compute capability"))?,
        ctx.attribute(cudarc::driver::sys::CUdevice_attribute::CU_DEVICE_ATTRIBUTE_COMPUTE_CAPABILITY_MINOR)
            .map_err(CudaError::driver("the device's compute capability"))?,
    );
    // NVRTC takes a &'static str; one per architecture a process meets.
    static ARCHS: std::sync::Mutex<Vec<&'static str>> = std::sync::Mutex::new(Vec::new());
    let name = format!("compute_{major}{minor}");
    let mut archs = ARCHS.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(a) = archs.iter().find(|a| **a == name) {
        return Ok(a);
    }
    let leaked: &'static str = Box::leak(name.into_boxed_str());
    archs.push(leaked);
    Ok(leaked)
}

impl ClothKernels {
    /// Compiles the kernels for the context's device and loads them.
    pub fn load(ctx: &Arc<cudarc::driver::CudaContext>) -> Result<Self, CudaError> {
        let module = ctx.load_module(compiled_once("cloth", device_arch(ctx)?, compile_cloth)?).map_err(CudaError::driver("loading the cloth kernels"))?;
        let f = |name: &str| module.load_function(name).map_err(CudaError::driver(format!("kernel `{name}`")));
        // The tile step's regions may take all the shared memory a block can opt in to.
        let tile_shared = ctx
            .attribute(cudarc::driver::sys::CUdevice_attribute::CU_DEVICE_ATTRIBUTE_MAX_SHARED_MEMORY_PER_BLOCK_OPTIN)
            .map_err(CudaError::driver("the device's shared memory per block"))?
            .max(0) as u32;
        // Loaded once: its shared memory set, its thread limit read from the same function.
        let block_steps = f("block_steps")?;
        block_steps
            .set_attribute(cudarc::driver::sys::CUfunction_attribute_enum::CU_FUNC_ATTRIBUTE_MAX_DYNAMIC_SHARED_SIZE_BYTES, (32 * BLOCK_MAX_VERTICES) as i32)
            .map_err(CudaError::driver("block_steps' shared memory"))?;
        Ok(Self {
            forces: f("forces")?,
            integrate: f("integrate")?,
            collide: f("collide")?,
            velocity_modification_class: f("velocity_modification_class")?,
            velocity_modification_jacobi: f("velocity_modification_jacobi")?,
            seam_hold: f("seam_hold")?,
            seam_close: f("seam_close")?,
            normals: f("normals")?,
            block_max_threads: block_steps
                .get_attribute(cudarc::driver::sys::CUfunction_attribute_enum::CU_FUNC_ATTRIBUTE_MAX_THREADS_PER_BLOCK)
                .map_err(CudaError::driver("block_steps' most threads a block"))?
                .max(0) as u32,
            block_steps,
            tile_step: {
                let k = f("tile_step")?;
                k.set_attribute(cudarc::driver::sys::CUfunction_attribute_enum::CU_FUNC_ATTRIBUTE_MAX_DYNAMIC_SHARED_SIZE_BYTES, tile_shared as i32)
                    .map_err(CudaError::driver("tile_step's shared memory"))?;
                k
            },
            tile_shared_bytes: tile_shared,
        })
    }

    #[allow(clippy::too_many_arguments)]
    pub fn forces(
        &self,
        s: &CudaStream,
        p: &StepParams,
        x_in: &F32s,
        v_in: &F32s,
        x_out: &mut F32s,
        v_out: &mut F32s,
        vp: &Bytes,
        links: &Bytes,
        closed: &U32s,
    ) -> Result<(), CudaError> {
        let mut b = s.launch_builder(&self.forces);
        b.arg(p).arg(x_in).arg(v_in).arg(x_out).arg(v_out).arg(vp).arg(links).arg(closed);
        // SAFETY: the arguments are those of `forces` in kernels/cloth/cloth.cu, in
        // order; every buffer holds p.n vertices (links p.slots x p.n), which
        // the kernel does not index past.
        launched(unsafe { b.launch(vertex_grid(p.n)) })
    }

    pub fn integrate(&self, s: &CudaStream, p: &StepParams, x_in: &F32s, v_in: &F32s, x_out: &mut F32s) -> Result<(), CudaError> {
        let mut b = s.launch_builder(&self.integrate);
        b.arg(p).arg(x_in).arg(v_in).arg(x_out);
        // SAFETY: `integrate`'s arguments in order; p.n vertices each.
        launched(unsafe { b.launch(vertex_grid(p.n)) })
    }

    /// `maps`: front depth, back depth, front normal, back normal.
    #[allow(clippy::too_many_arguments)]
    pub fn collide(
        &self,
        s: &CudaStream,
        p: &StepParams,
        m: &MapParams,
        maps: (&F32s, &F32s, &Bytes, &Bytes),
        x: &mut F32s,
        v: &mut F32s,
        reported: &mut U32s,
        pre: &mut F32s,
    ) -> Result<(), CudaError> {
        let mut b = s.launch_builder(&self.collide);
        b.arg(p).arg(m).arg(maps.0).arg(maps.1).arg(maps.2).arg(maps.3).arg(x).arg(v).arg(reported).arg(pre);
        // SAFETY: `collide`'s arguments in order; the maps hold m.resolution²
        // texels (4 bytes each for normals), the rest p.n vertices.
        launched(unsafe { b.launch(vertex_grid(p.n)) })
    }

    /// One velocity-modification launch: a colour class of a Gauss–Seidel
    /// pass, or a whole Jacobi pass over every class.
    #[allow(clippy::too_many_arguments)]
    pub fn velocity_modification(
        &self,
        s: &CudaStream,
        p: &StepParams,
        pass: LimitLaunch,
        x_in: &F32s,
        v_in: &F32s,
        x_out: &mut F32s,
        v_out: &mut F32s,
        limit_links: &Bytes,
    ) -> Result<(), CudaError> {
        let (kernel, classes) = match pass {
            LimitLaunch::Class(colour) => (&self.velocity_modification_class, colour),
            LimitLaunch::Jacobi { classes } => (&self.velocity_modification_jacobi, classes),
        };
        let mut b = s.launch_builder(kernel);
        b.arg(p).arg(&classes).arg(x_in).arg(v_in).arg(x_out).arg(v_out).arg(limit_links);
        // SAFETY: either kernel's arguments in order; limit_links holds
        // Model::limit_classes() x p.n links, the colour below that count and
        // a Jacobi pass's classes that count.
        launched(unsafe { b.launch(vertex_grid(p.n)) })
    }

    pub fn seam_hold(&self, s: &CudaStream, p: &StepParams, v_in: &F32s, v_out: &mut F32s, vp: &Bytes, closed: &U32s) -> Result<(), CudaError> {
        let mut b = s.launch_builder(&self.seam_hold);
        b.arg(p).arg(v_in).arg(v_out).arg(vp).arg(closed);
        // SAFETY: `seam_hold`'s arguments in order; p.n vertices each.
        launched(unsafe { b.launch(vertex_grid(p.n)) })
    }

    /// `rejoin`: re-merge closed pairs (else close pairs under tolerance).
    #[allow(clippy::too_many_arguments)]
    pub fn seam_close(
        &self,
        s: &CudaStream,
        p: &StepParams,
        x_in: &F32s,
        v_in: &F32s,
        x_out: &mut F32s,
        v_out: &mut F32s,
        vp: &Bytes,
        closed: &mut U32s,
        rejoin: bool,
    ) -> Result<(), CudaError> {
        let rejoin = rejoin as u32;
        let mut b = s.launch_builder(&self.seam_close);
        b.arg(p).arg(x_in).arg(v_in).arg(x_out).arg(v_out).arg(vp).arg(closed).arg(&rejoin);
        // SAFETY: `seam_close`'s arguments in order; p.n vertices each.
        launched(unsafe { b.launch(vertex_grid(p.n)) })
    }

    pub fn normals(&self, s: &CudaStream, p: &StepParams, x: &F32s, out: &mut F32s, mesh: cloth::NormalInputs) -> Result<(), CudaError> {
        let mut b = s.launch_builder(&self.normals);
        b.arg(p).arg(x).arg(out).arg(mesh.tri_offsets).arg(mesh.tri_list).arg(mesh.triangles).arg(mesh.vertex_params).arg(mesh.seam_closed);
        // SAFETY: `normals`' arguments in order; tri_offsets holds p.n + 1
        // offsets into tri_list, whose entries index `triangles`; the
        // vertex params and seam flags hold p.n entries, their rings index them.
        launched(unsafe { b.launch(vertex_grid(p.n)) })
    }

    /// `plan.steps` quiet steps of the whole cloth (at most
    /// BLOCK_MAX_VERTICES vertices) in one launch of one block, in place on
    /// (x, v).
    #[allow(clippy::too_many_arguments)]
    pub fn block_steps(
        &self,
        s: &CudaStream,
        p: &StepParams,
        maps: Option<BlockMaps<'_>>,
        stand_in: (&F32s, &Bytes),
        x: &mut F32s,
        v: &mut F32s,
        vp: &Bytes,
        links: &Bytes,
        limit_links: &Bytes,
        closed: &mut U32s,
        plan: BlockPlan<'_>,
    ) -> Result<(), CudaError> {
        let n = p.n as usize;
        if n > BLOCK_MAX_VERTICES {
            return Err(CudaError::Invalid(format!("block_steps takes at most {BLOCK_MAX_VERTICES} vertices, not {n}")));
        }
        let none = MapParams::default();
        let (m, (fd, bd, fnm, bnm)) = match &maps {
            Some(b) => (b.params, b.maps),
            None => (&none, (stand_in.0, stand_in.0, stand_in.1, stand_in.1)),
        };
        let has_maps = maps.is_some() as u32;
        let op_count = plan.ops.len() as u32;
        let mut b = s.launch_builder(&self.block_steps);
        b.arg(p).arg(m).arg(fd).arg(bd).arg(fnm).arg(bnm).arg(&has_maps).arg(x).arg(v).arg(vp).arg(links).arg(limit_links).arg(closed);
        b.arg(plan.ops).arg(&op_count).arg(&plan.steps);
        // One vertex a thread up to 1024, then up to 4.
        let threads = (n.div_ceil(32) * 32).clamp(32, 1024) as u32;
        if threads > self.block_max_threads {
            return Err(CudaError::Invalid(format!(
                "block_steps would launch {threads} threads a block for {n} vertices, but the loaded kernel takes at most {}",
                self.block_max_threads
            )));
        }
        let cfg = LaunchConfig { grid_dim: (1, 1, 1), block_dim: (threads, 1, 1), shared_mem_bytes: (32 * n) as u32 };
        // SAFETY: `block_steps`' arguments in order; n <= BLOCK_MAX_VERTICES
        // = 4 x 1024 so each of `threads` threads holds at most 4 vertices;
        // the dynamic shared memory is x and v (32 n bytes, within the
        // attribute set at load); the maps are read only when has_maps.
        launched(unsafe { b.launch(cfg) })
    }
}

impl ClothKernels {
    /// One dispatch of the tile-resident step (kernels/cloth/tile.cuh): a block of
    /// TILE_THREADS threads per tile, its region in dynamic shared memory,
    /// (x_in, v_in) -> (x_out, v_out).
    #[allow(clippy::too_many_arguments)]
    pub fn tile_step(
        &self,
        s: &CudaStream,
        p: &StepParams,
        maps: Option<BlockMaps<'_>>,
        stand_in: (&F32s, &Bytes),
        (x_in, v_in): (&F32s, &F32s),
        (x_out, v_out): (&mut F32s, &mut F32s),
        reported: &mut U32s,
        limit_links: &Bytes,
        grid: &crate::gpu::tile::TileGrid,
        launch: &crate::gpu::tile::TileLaunch,
        tiles: (u32, u32),
    ) -> Result<(), CudaError> {
        let side = (launch.tile + 2 * launch.halo) as u32;
        let bytes = side * side * 32;
        if side * side > TILE_MAX_CELLS || bytes > self.tile_shared_bytes {
            return Err(CudaError::Invalid(format!(
                "a tile region of {side}x{side} cells ({bytes} B) exceeds tile_step's {TILE_MAX_CELLS} cells or the device's {} B",
                self.tile_shared_bytes
            )));
        }
        let none = MapParams::default();
        let (m, (fd, bd, fnm, bnm)) = match &maps {
            Some(b) => (b.params, b.maps),
            None => (&none, (stand_in.0, stand_in.0, stand_in.1, stand_in.1)),
        };
        let has_maps = maps.is_some() as u32;
        let mut b = s.launch_builder(&self.tile_step);
        b.arg(p).arg(m).arg(fd).arg(bd).arg(fnm).arg(bnm).arg(&has_maps).arg(x_in).arg(v_in).arg(x_out).arg(v_out).arg(reported).arg(limit_links);
        b.arg(grid).arg(launch);
        let cfg = LaunchConfig { grid_dim: (tiles.0, tiles.1, 1), block_dim: (crate::gpu::tile::THREADS, 1, 1), shared_mem_bytes: bytes };
        // SAFETY: `tile_step`'s arguments in order; x, v and their outputs
        // hold p.n vec4s, limit_links LIMIT_COLOURS * p.n links, reported
        // p.n flags; the grid covers vertices first..first + m n of them;
        // the region (side² cells, at most TILE_MAX_CELLS so each thread's
        // scratch holds its cells) fits the shared memory set at load; the
        // maps are read only when has_maps.
        launched(unsafe { b.launch(cfg) })
    }
}

/// A stream for a technique that keeps all its device memory to itself:
/// not the legacy default stream (which CUDA graphs cannot capture), with
/// cudarc's per-buffer event tracking off (it would record and wait on
/// events around every launch, and inside a capture).
pub fn private_stream(ctx: &Arc<cudarc::driver::CudaContext>) -> Result<Arc<CudaStream>, CudaError> {
    // SAFETY: tracking off only affects buffers allocated afterwards, and
    // the technique calling this allocates, uses and frees every one of its
    // buffers on the one stream returned here, in stream order.
    unsafe { ctx.disable_event_tracking() };
    ctx.new_stream().map_err(CudaError::driver("a CUDA stream"))
}

/// Records what `encode` launches on `stream` into a CUDA graph (nothing
/// runs until the graph is launched); the capture is ended on an error too.
pub fn capture_graph(stream: &Arc<CudaStream>, encode: impl FnOnce() -> Result<(), CudaError>) -> Result<cudarc::driver::CudaGraph, CudaError> {
    use cudarc::driver::sys;
    stream.begin_capture(sys::CUstreamCaptureMode::CU_STREAM_CAPTURE_MODE_THREAD_LOCAL).map_err(CudaError::driver("graph capture"))?;
    let encoded = encode();
    let ended = stream.end_capture(sys::CUgraphInstantiate_flags(0)).map_err(CudaError::driver("graph capture"));
    encoded?;
    ended?.ok_or_else(|| CudaError::Invalid("graph capture recorded nothing".into()))
}

/// Memory another API exported as an opaque file descriptor, imported and
/// mapped into this CUDA context (t2's shared hand-off: the exportable
/// Vulkan buffer the maps are copied into, src/backends/gpu/external.rs).
pub struct ImportedBuffer {
    memory: cudarc::driver::sys::CUexternalMemory,
    /// The whole allocation mapped as one device range.
    device_ptr: cudarc::driver::sys::CUdeviceptr,
    len: usize,
    ctx: Arc<cudarc::driver::CudaContext>,
}

impl ImportedBuffer {
    /// Imports `fd`, an opaque descriptor of a dedicated allocation of
    /// `allocation_size` bytes (taken over: CUDA closes it), with
    /// `CUDA_EXTERNAL_MEMORY_DEDICATED`: Vulkan made the allocation for one
    /// buffer (VkMemoryDedicatedAllocateInfo), and CUDA's external-memory
    /// rules ask the import to say so. cudarc's safe import passes no flags,
    /// so the driver is called here directly.
    pub fn import(ctx: &Arc<cudarc::driver::CudaContext>, fd: std::os::fd::OwnedFd, allocation_size: u64) -> Result<Self, CudaError> {
        use cudarc::driver::sys;
        use std::os::fd::{AsRawFd, IntoRawFd};
        ctx.bind_to_thread().map_err(CudaError::driver("importing the maps' memory"))?;
        let desc = sys::CUDA_EXTERNAL_MEMORY_HANDLE_DESC {
            type_: sys::CUexternalMemoryHandleType::CU_EXTERNAL_MEMORY_HANDLE_TYPE_OPAQUE_FD,
            handle: sys::CUDA_EXTERNAL_MEMORY_HANDLE_DESC_st__bindgen_ty_1 { fd: fd.as_raw_fd() },
            size: allocation_size,
            flags: sys::CUDA_EXTERNAL_MEMORY_DEDICATED,
            reserved: [0; 16],
        };
        let mut memory: sys::CUexternalMemory = std::ptr::null_mut();
        // SAFETY: `fd` is a live opaque descriptor of a dedicated Vulkan
        // allocation of exactly `allocation_size` bytes (ExportedBuffer),
        // exported once and owned by this call, on this context's thread; on
        // success the driver owns the descriptor, on failure it is still ours
        // (dropped, so closed, with `fd`).
        unsafe { sys::cuImportExternalMemory(&mut memory, &desc) }.result().map_err(CudaError::driver("importing the maps' memory (dedicated)"))?;
        let _owned_by_cuda = fd.into_raw_fd();
        let buffer = sys::CUDA_EXTERNAL_MEMORY_BUFFER_DESC { offset: 0, size: allocation_size, flags: 0, reserved: [0; 16] };
        let mut device_ptr: sys::CUdeviceptr = 0;
        // SAFETY: `memory` is the live import above; the range is the whole allocation.
        let mapped = unsafe { sys::cuExternalMemoryGetMappedBuffer(&mut device_ptr, memory, &buffer) }.result();
        if let Err(e) = mapped {
            // SAFETY: the import above, mapped nowhere, destroyed once.
            let _ = unsafe { sys::cuDestroyExternalMemory(memory) };
            return Err(CudaError::Driver { what: "mapping the maps' memory".into(), error: e });
        }
        Ok(Self { memory, device_ptr, len: allocation_size as usize, ctx: ctx.clone() })
    }

    /// `len` elements of T from byte `offset` on, as a plane the kernels
    /// read in place (no copy): an alias into the import, never freed itself.
    pub fn alias<T: cudarc::driver::DeviceRepr>(&self, s: &Arc<CudaStream>, offset: usize, len: usize) -> Result<MapPlane<T>, CudaError> {
        let bytes = len * std::mem::size_of::<T>();
        if offset + bytes > self.len || !offset.is_multiple_of(std::mem::align_of::<T>().max(256)) {
            return Err(CudaError::Invalid(format!("bytes {offset}..{} of an imported buffer of {} (offsets 256-aligned)", offset + bytes, self.len)));
        }
        let base = self.device_ptr;
        // SAFETY: the range lies within the mapping (checked above) and is
        // aligned; the slice is marked aliased, so it is leaked, never freed,
        // and its owner drops it before this import (ImageCollision's field order).
        let slice = unsafe { s.upgrade_device_ptr::<T>(base + offset as u64, len) };
        Ok(MapPlane { slice: Some(slice), aliased: true })
    }
}

impl Drop for ImportedBuffer {
    fn drop(&mut self) {
        use cudarc::driver::sys;
        // Kernels reading the planes may still run: wait for the context
        // before the mapping goes (errors have nowhere to go in a drop).
        let _ = self.ctx.bind_to_thread();
        let _ = self.ctx.synchronize();
        // SAFETY: the mapping and the import made in `import`, each freed
        // once, in that order (a mapping before its memory object); the
        // aliases into it were dropped first (ImageCollision's field order).
        unsafe {
            let _ = sys::cuMemFree_v2(self.device_ptr);
            let _ = sys::cuDestroyExternalMemory(self.memory);
        }
    }
}

/// A Vulkan timeline semaphore imported into CUDA (exported by
/// `gpu::external::ExportedTimeline`): a stream waits for a value the Vulkan
/// queue signals, or signals one the queue waits for, with no host wait.
pub struct ImportedTimeline {
    raw: cudarc::driver::sys::CUexternalSemaphore,
    ctx: Arc<cudarc::driver::CudaContext>,
}

impl ImportedTimeline {
    /// Imports `fd`, an opaque descriptor of a Vulkan timeline semaphore
    /// (taken over: CUDA closes it once imported).
    pub fn import(ctx: &Arc<cudarc::driver::CudaContext>, fd: std::os::fd::OwnedFd) -> Result<Self, CudaError> {
        use cudarc::driver::sys;
        use std::os::fd::{AsRawFd, IntoRawFd};
        ctx.bind_to_thread().map_err(CudaError::driver("importing a timeline semaphore"))?;
        let desc = timeline_handle_desc(fd.as_raw_fd());
        let mut raw: sys::CUexternalSemaphore = std::ptr::null_mut();
        // SAFETY: `desc` describes a live opaque descriptor of a timeline
        // semaphore (ExportedTimeline), on this context's thread; on success
        // the driver owns the descriptor, on failure it is still ours.
        unsafe { sys::cuImportExternalSemaphore(&mut raw, &desc) }.result().map_err(CudaError::driver("importing a timeline semaphore"))?;
        let _owned_by_cuda = fd.into_raw_fd();
        Ok(Self { raw, ctx: ctx.clone() })
    }

    /// Makes `s` wait, on the device, until the timeline reaches `value`.
    pub fn wait(&self, s: &CudaStream, value: u64) -> Result<(), CudaError> {
        use cudarc::driver::sys;
        let params = fence_wait_params(value);
        // SAFETY: `raw` is a live import on the stream's context; one semaphore, one parameter set.
        unsafe { sys::cuWaitExternalSemaphoresAsync(&self.raw, &params, 1, s.cu_stream()) }
            .result()
            .map_err(CudaError::driver("waiting on a timeline semaphore"))
    }

    /// Signals `value` once the work `s` holds so far is done.
    pub fn signal(&self, s: &CudaStream, value: u64) -> Result<(), CudaError> {
        use cudarc::driver::sys;
        let params = fence_signal_params(value);
        // SAFETY: as in `wait`.
        unsafe { sys::cuSignalExternalSemaphoresAsync(&self.raw, &params, 1, s.cu_stream()) }
            .result()
            .map_err(CudaError::driver("signalling a timeline semaphore"))
    }
}

// The descriptors are written out field by field, never `mem::zeroed`: the
// handle type is a Rust enum with no zero variant, so an all-zero descriptor
// is invalid and `zeroed` aborts the process (it killed t2-shared on the GPU).

/// The import descriptor of an opaque fd of a Vulkan timeline semaphore.
fn timeline_handle_desc(fd: std::os::fd::RawFd) -> cudarc::driver::sys::CUDA_EXTERNAL_SEMAPHORE_HANDLE_DESC {
    use cudarc::driver::sys;
    sys::CUDA_EXTERNAL_SEMAPHORE_HANDLE_DESC {
        type_: sys::CUexternalSemaphoreHandleType::CU_EXTERNAL_SEMAPHORE_HANDLE_TYPE_TIMELINE_SEMAPHORE_FD,
        handle: sys::CUDA_EXTERNAL_SEMAPHORE_HANDLE_DESC_st__bindgen_ty_1 { fd },
        flags: 0,
        reserved: [0; 16],
    }
}

/// Wait until a timeline reaches `value` (no NvSciSync, no keyed mutex).
fn fence_wait_params(value: u64) -> cudarc::driver::sys::CUDA_EXTERNAL_SEMAPHORE_WAIT_PARAMS {
    use cudarc::driver::sys;
    sys::CUDA_EXTERNAL_SEMAPHORE_WAIT_PARAMS {
        params: sys::CUDA_EXTERNAL_SEMAPHORE_WAIT_PARAMS_st__bindgen_ty_1 {
            fence: sys::CUDA_EXTERNAL_SEMAPHORE_WAIT_PARAMS_st__bindgen_ty_1__bindgen_ty_1 { value },
            nvSciSync: sys::CUDA_EXTERNAL_SEMAPHORE_WAIT_PARAMS_st__bindgen_ty_1__bindgen_ty_2 { reserved: 0 },
            keyedMutex: sys::CUDA_EXTERNAL_SEMAPHORE_WAIT_PARAMS_st__bindgen_ty_1__bindgen_ty_3 { key: 0, timeoutMs: 0 },
            reserved: [0; 10],
        },
        flags: 0,
        reserved: [0; 16],
    }
}

/// Signal `value` on a timeline (no NvSciSync, no keyed mutex).
fn fence_signal_params(value: u64) -> cudarc::driver::sys::CUDA_EXTERNAL_SEMAPHORE_SIGNAL_PARAMS {
    use cudarc::driver::sys;
    sys::CUDA_EXTERNAL_SEMAPHORE_SIGNAL_PARAMS {
        params: sys::CUDA_EXTERNAL_SEMAPHORE_SIGNAL_PARAMS_st__bindgen_ty_1 {
            fence: sys::CUDA_EXTERNAL_SEMAPHORE_SIGNAL_PARAMS_st__bindgen_ty_1__bindgen_ty_1 { value },
            nvSciSync: sys::CUDA_EXTERNAL_SEMAPHORE_SIGNAL_PARAMS_st__bindgen_ty_1__bindgen_ty_2 { reserved: 0 },
            keyedMutex: sys::CUDA_EXTERNAL_SEMAPHORE_SIGNAL_PARAMS_st__bindgen_ty_1__bindgen_ty_3 { key: 0 },
            reserved: [0; 12],
        },
        flags: 0,
        reserved: [0; 16],
    }
}

#[cfg(test)]
mod semaphore_descriptor_tests {
    use super::*;

    /// Regression: t2-shared's import built this with `mem::zeroed`, which
    /// aborts (the handle type has no zero variant); it needs no GPU to see.
    #[test]
    fn timeline_descriptors_are_built_without_zeroing_an_enum() {
        let desc = timeline_handle_desc(7);
        assert_eq!(desc.type_, cudarc::driver::sys::CUexternalSemaphoreHandleType::CU_EXTERNAL_SEMAPHORE_HANDLE_TYPE_TIMELINE_SEMAPHORE_FD);
        // SAFETY: `fd` is the member written.
        assert_eq!(unsafe { desc.handle.fd }, 7);
        assert_eq!((desc.flags, desc.reserved), (0, [0; 16]));
        assert_eq!(fence_wait_params(41).params.fence.value, 41);
        assert_eq!(fence_signal_params(42).params.fence.value, 42);
        assert_eq!(fence_signal_params(42).flags, 0);
    }
}

impl Drop for ImportedTimeline {
    fn drop(&mut self) {
        // SAFETY: the import is live and its owner drops it only once its
        // stream has finished (ImageCollision's drop synchronizes first).
        let _ = self.ctx.bind_to_thread();
        let _ = unsafe { cudarc::driver::sys::cuDestroyExternalSemaphore(self.raw) };
    }
}

/// A map plane on the device the kernels read: owned (the copy hand-off
/// uploads into it) or an alias into an imported buffer (the shared one:
/// the renderer's copy lands in it), which dropping leaks instead of freeing.
pub struct MapPlane<T> {
    slice: Option<CudaSlice<T>>,
    aliased: bool,
}

impl<T> MapPlane<T> {
    pub fn owned(slice: CudaSlice<T>) -> Self {
        Self { slice: Some(slice), aliased: false }
    }
}

impl<T> std::ops::Deref for MapPlane<T> {
    type Target = CudaSlice<T>;
    fn deref(&self) -> &CudaSlice<T> {
        self.slice.as_ref().expect("a plane until it is dropped")
    }
}

impl<T> std::ops::DerefMut for MapPlane<T> {
    fn deref_mut(&mut self) -> &mut CudaSlice<T> {
        self.slice.as_mut().expect("a plane until it is dropped")
    }
}

impl<T> Drop for MapPlane<T> {
    fn drop(&mut self) {
        if let (Some(slice), true) = (self.slice.take(), self.aliased) {
            // The import's mapping owns the memory.
            slice.leak();
        }
    }
}
