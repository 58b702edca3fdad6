//! The one registry of techniques: every command (`run`, `bench`,
//! `accuracy`, `stability`, `replay`) finds a technique here by name and
//! asks it what it supports; adding a technique adds one entry.

use crate::collision;
use crate::gpu::{DeviceNeeds, GpuContext};
use crate::model::Model;
use crate::scene::CollisionMethod;
use crate::technique::{Technique, TechniqueError};

/// What a technique is and how to make one.
pub struct TechniqueSpec {
    /// The name on the command line, in reports and recordings.
    pub name: &'static str,
    /// One line for `--help` and the README.
    pub summary: &'static str,
    /// Collision methods it runs; the first is the one it runs when a scene
    /// asks for another (t1 and t2 are image space by definition).
    pub collisions: &'static [CollisionMethod],
    /// The f64 reference every error figure is measured against.
    pub reference: bool,
    /// Whether its state lives on a device (a readback costs a transfer:
    /// runs check it every `--record-every` steps, not every step).
    pub state_on_device: bool,
    /// The device it opens.
    pub device: DeviceNeeds,
    /// An ablation of another technique (bench only; not in the main list).
    pub ablation_of: Option<&'static str>,
    /// Whether it runs the cloth's proximity contact (`collision.self_contact`).
    pub self_contact: bool,
    /// Bytes a step moves per vertex between device memory and the chip, by
    /// its kernels (the bench's bandwidth floor); `None` on the host.
    pub bytes_per_vertex_step: Option<fn(&Model) -> f64>,
    /// Makes one, given the entry's own name: the name it reports,
    /// records and fails under (an ablation is never its parent).
    make: fn(&'static str, &Model, CollisionMethod) -> Result<Box<dyn Technique>, TechniqueError>,
}

impl std::fmt::Debug for TechniqueSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name)
    }
}

/// Every technique this build knows, the reference first.
pub static TECHNIQUES: &[TechniqueSpec] = &[
    TechniqueSpec {
        name: "cpu",
        summary: "f64 reference of every algorithm, any collision method",
        collisions: &[CollisionMethod::Exact, CollisionMethod::Image, CollisionMethod::Rays],
        reference: true,
        state_on_device: false,
        device: DeviceNeeds::Host,
        ablation_of: None,
        self_contact: true,
        bytes_per_vertex_step: None,
        make: |_, model, method| Ok(Box::new(crate::cpu::CpuTechnique::new(model, method))),
    },
    TechniqueSpec {
        name: "t1",
        summary: "the whole simulation in wgpu compute shaders, image-space collision on maps wgpu renders",
        collisions: &[CollisionMethod::Image],
        reference: false,
        state_on_device: true,
        device: DeviceNeeds::Wgpu,
        ablation_of: None,
        self_contact: false,
        bytes_per_vertex_step: Some(|m| crate::wgpu_image::bytes_per_vertex_step(m, crate::wgpu_image::Fusion::IntegrateCollide)),
        make: |name, model, method| make_t1(name, model, method, crate::wgpu_image::Fusion::IntegrateCollide),
    },
    image_ablation(
        "t1-unfused",
        "t1 with one kernel per stage",
        "t1",
        DeviceNeeds::Wgpu,
        Some(|m| crate::wgpu_image::bytes_per_vertex_step(m, crate::wgpu_image::Fusion::None)),
        |name, model, method| make_t1(name, model, method, crate::wgpu_image::Fusion::None),
    ),
    image_ablation(
        "t1-tile",
        "t1 with batched steps of a plain grid piece tile-resident: 16x16 tiles, one dispatch per velocity-modification pass",
        "t1",
        DeviceNeeds::Wgpu,
        Some(|m| crate::wgpu_image::bytes_per_vertex_step(m, crate::wgpu_image::Fusion::Tile(TILE_16))),
        |name, model, method| make_t1_tile(name, model, method, TILE_16),
    ),
    image_ablation(
        "t1-tile-8",
        "t1-tile with 8x8 tiles",
        "t1",
        DeviceNeeds::Wgpu,
        Some(|m| crate::wgpu_image::bytes_per_vertex_step(m, crate::wgpu_image::Fusion::Tile(TILE_8))),
        |name, model, method| make_t1_tile(name, model, method, TILE_8),
    ),
    image_ablation(
        "t1-tile-8x2",
        "t1-tile with 8x8 tiles and two velocity-modification passes a dispatch (wider halos, fewer dispatches)",
        "t1",
        DeviceNeeds::Wgpu,
        Some(|m| crate::wgpu_image::bytes_per_vertex_step(m, crate::wgpu_image::Fusion::Tile(TILE_8X2))),
        |name, model, method| make_t1_tile(name, model, method, TILE_8X2),
    ),
    image_ablation(
        "t1-block",
        "t1 with each 64-step batch of a small plain grid piece (up to about 32x32) in one dispatch of one workgroup, the state in workgroup memory",
        "t1",
        DeviceNeeds::Wgpu,
        Some(|m| crate::wgpu_image::bytes_per_vertex_step(m, crate::wgpu_image::Fusion::Tile(T1_BLOCK))),
        |name, model, method| make_t1_tile(name, model, method, T1_BLOCK),
    ),
    TechniqueSpec {
        name: "t2",
        summary: "the cloth in CUDA kernels, image-space collision on maps wgpu renders and hands to CUDA on the card (shared hand-off; the copy through the host where sharing cannot be had, said in the run's device line)",
        collisions: &[CollisionMethod::Image],
        reference: false,
        state_on_device: true,
        // It runs on a plain wgpu device too (with the copy); the shared
        // hand-off asks for one with external memory first.
        device: DeviceNeeds::Wgpu,
        ablation_of: None,
        self_contact: false,
        // The same kernels and layouts as t1 unfused, one launch per stage.
        bytes_per_vertex_step: Some(|m| crate::wgpu_image::bytes_per_vertex_step(m, crate::wgpu_image::Fusion::None)),
        make: |name, model, method| Ok(Box::new(crate::cuda_image::new(name, model, method, crate::cuda_image::Handoff::SharedElseCopy)?)),
    },
    image_ablation(
        "t2-copy",
        "t2 with the maps copied through the host (texture -> wgpu buffer -> host -> CUDA)",
        "t2",
        DeviceNeeds::Wgpu,
        Some(|m| crate::wgpu_image::bytes_per_vertex_step(m, crate::wgpu_image::Fusion::None)),
        |name, model, method| Ok(Box::new(crate::cuda_image::new(name, model, method, crate::cuda_image::Handoff::Copy)?)),
    ),
    image_ablation(
        "t2-shared",
        "t2 with the shared hand-off required: maps copied on the GPU into an exported Vulkan buffer CUDA imported, ordered on the device by exported timeline semaphores; unavailable, not copied, where sharing cannot be had",
        "t2",
        DeviceNeeds::WgpuExternalMemory,
        Some(|m| crate::wgpu_image::bytes_per_vertex_step(m, crate::wgpu_image::Fusion::None)),
        |name, model, method| Ok(Box::new(crate::cuda_image::new(name, model, method, crate::cuda_image::Handoff::Shared(crate::cuda_image::SharedOrder::Semaphores))?)),
    ),
    image_ablation(
        "t2-shared-wait",
        "t2-shared with the GPU copy and the CUDA stream ordered by host waits (stream synchronize, wgpu queue wait) instead of exported timeline semaphores",
        "t2",
        DeviceNeeds::WgpuExternalMemory,
        Some(|m| crate::wgpu_image::bytes_per_vertex_step(m, crate::wgpu_image::Fusion::None)),
        |name, model, method| Ok(Box::new(crate::cuda_image::new(name, model, method, crate::cuda_image::Handoff::Shared(crate::cuda_image::SharedOrder::HostWaits))?)),
    ),
    // Up to 4096 vertices x and v stay in shared memory through a batch
    // (the links come from the cache): no traffic floor is claimed.
    image_ablation(
        "t2-block",
        "t2-copy with each quiet batch of a small cloth (up to 64x64) in one block-resident kernel launch (x and v in shared memory)",
        "t2",
        DeviceNeeds::Wgpu,
        None,
        |name, model, method| {
            grids_only(name, model)?;
            Ok(Box::new(crate::cuda_image::new(name, model, method, crate::cuda_image::Handoff::Copy)?.with_block_batches(true)))
        },
    ),
    image_ablation(
        "t2-tile",
        "t2-copy with quiet steps of a plain grid piece tile-resident: 16x16 tiles, up to 4 Gauss-Seidel or 16 Jacobi velocity-modification passes a launch (shared memory)",
        "t2",
        DeviceNeeds::Wgpu,
        Some(|m| crate::wgpu_image::bytes_per_vertex_step(m, crate::wgpu_image::Fusion::Tile(T2_TILE_16X4))),
        |name, model, method| {
            grids_only(name, model)?;
            Ok(Box::new(crate::cuda_image::new(name, model, method, crate::cuda_image::Handoff::Copy)?.with_tile(model, T2_TILE_16X4)?))
        },
    ),
    image_ablation(
        "t2-tile-32",
        "t2-tile with 32x32 tiles: less halo a tile cell, up to 2 Gauss-Seidel or 16 Jacobi passes a launch",
        "t2",
        DeviceNeeds::Wgpu,
        Some(|m| crate::wgpu_image::bytes_per_vertex_step(m, crate::wgpu_image::Fusion::Tile(T2_TILE_32))),
        |name, model, method| {
            grids_only(name, model)?;
            Ok(Box::new(crate::cuda_image::new(name, model, method, crate::cuda_image::Handoff::Copy)?.with_tile(model, T2_TILE_32)?))
        },
    ),
    image_ablation(
        "t2-tile-1",
        "t2-tile with one velocity-modification pass a launch, either method (t1-tile's shape)",
        "t2",
        DeviceNeeds::Wgpu,
        Some(|m| crate::wgpu_image::bytes_per_vertex_step(m, crate::wgpu_image::Fusion::Tile(T2_TILE_16X1))),
        |name, model, method| {
            grids_only(name, model)?;
            Ok(Box::new(crate::cuda_image::new(name, model, method, crate::cuda_image::Handoff::Copy)?.with_tile(model, T2_TILE_16X1)?))
        },
    ),
    TechniqueSpec {
        name: "t3",
        summary: "the cloth in CUDA, collision by ray casting over GPU BVHs (cloth-body and cloth-cloth)",
        collisions: &[CollisionMethod::Rays],
        reference: false,
        state_on_device: true,
        device: DeviceNeeds::Cuda,
        ablation_of: None,
        self_contact: true,
        // Tracing reads the BVHs irregularly: no traffic floor is claimed.
        bytes_per_vertex_step: None,
        make: |name, model, method| Ok(Box::new(crate::cuda_rays::new(name, model, method)?)),
    },
];

/// An ablation of `of` that runs on a device with image-space collision
/// (what every ablation so far is): the fields all of them share, once.
const fn image_ablation(
    name: &'static str,
    summary: &'static str,
    of: &'static str,
    device: DeviceNeeds,
    bytes_per_vertex_step: Option<fn(&Model) -> f64>,
    make: fn(&'static str, &Model, CollisionMethod) -> Result<Box<dyn Technique>, TechniqueError>,
) -> TechniqueSpec {
    TechniqueSpec {
        name,
        summary,
        collisions: &[CollisionMethod::Image],
        reference: false,
        state_on_device: true,
        device,
        ablation_of: Some(of),
        self_contact: false,
        bytes_per_vertex_step,
        make,
    }
}

fn make_t1(name: &'static str, model: &Model, method: CollisionMethod, fusion: crate::wgpu_image::Fusion) -> Result<Box<dyn Technique>, TechniqueError> {
    let gpu = GpuContext::shared_for(DeviceNeeds::Wgpu).map_err(|e| e.for_technique(name))?;
    Ok(Box::new(crate::wgpu_image::WgpuTechnique::named(name, gpu, model, method)?.with_fusion(fusion)))
}

const TILE_16: crate::wgpu_image::tile::TileShape = crate::wgpu_image::tile::TileShape::tiled("t1-tile", 16, 1);
const TILE_8: crate::wgpu_image::tile::TileShape = crate::wgpu_image::tile::TileShape::tiled("t1-tile-8", 8, 1);
const T1_BLOCK: crate::wgpu_image::tile::TileShape = crate::wgpu_image::tile::TileShape::whole("t1-block", 64);
const TILE_8X2: crate::wgpu_image::tile::TileShape = crate::wgpu_image::tile::TileShape::tiled("t1-tile-8x2", 8, 2);

const T2_TILE_16X4: crate::gpu::tile::TileShape = crate::gpu::tile::TileShape::tiled("t2-tile", 16, 4).with_jacobi(16);
const T2_TILE_32: crate::gpu::tile::TileShape = crate::gpu::tile::TileShape::tiled("t2-tile-32", 32, 2).with_jacobi(16);
const T2_TILE_16X1: crate::gpu::tile::TileShape = crate::gpu::tile::TileShape::tiled("t2-tile-1", 16, 1).with_jacobi(1);

/// The tile- and block-resident steps run plain grid pieces only: on a
/// pattern piece they are unavailable (a bench's skipped row), not a silent fallback.
fn grids_only(name: &'static str, model: &Model) -> Result<(), TechniqueError> {
    match model.pieces.iter().find(|p| !p.is_grid()) {
        Some(p) => Err(TechniqueError::Unavailable {
            technique: name.into(),
            reason: format!("piece `{}` is a pattern piece; the tile- and block-resident steps run plain grid pieces", p.name),
        }),
        None => Ok(()),
    }
}

fn make_t1_tile(
    name: &'static str,
    model: &Model,
    method: CollisionMethod,
    shape: crate::wgpu_image::tile::TileShape,
) -> Result<Box<dyn Technique>, TechniqueError> {
    grids_only(name, model)?;
    let gpu = GpuContext::shared_for(DeviceNeeds::Wgpu).map_err(|e| e.for_technique(name))?;
    Ok(Box::new(crate::wgpu_image::WgpuTechnique::named(name, gpu, model, method)?.with_tile(model, shape)?))
}

/// The reference technique (`cpu`).
pub fn reference() -> &'static TechniqueSpec {
    TECHNIQUES.iter().find(|t| t.reference).expect("the registry holds a reference")
}

/// The names a user may pass, main techniques first, then ablations.
pub fn names() -> Vec<&'static str> {
    let mut v: Vec<_> = TECHNIQUES.iter().filter(|t| t.ablation_of.is_none()).map(|t| t.name).collect();
    v.extend(TECHNIQUES.iter().filter(|t| t.ablation_of.is_some()).map(|t| t.name));
    v
}

/// The technique of that name, or an error listing the names there are.
pub fn find(name: &str) -> Result<&'static TechniqueSpec, TechniqueError> {
    TECHNIQUES.iter().find(|t| t.name == name).ok_or_else(|| TechniqueError::Unknown {
        name: name.to_string(),
        expected: {
            let main: Vec<_> = TECHNIQUES.iter().filter(|t| t.ablation_of.is_none()).map(|t| t.name).collect();
            let ablations: Vec<_> = TECHNIQUES.iter().filter(|t| t.ablation_of.is_some()).map(|t| t.name).collect();
            format!("{} (or the ablation {})", main.join(", "), ablations.join(", "))
        },
    })
}

impl TechniqueSpec {
    pub fn supports(&self, method: CollisionMethod) -> bool {
        self.collisions.contains(&method)
    }

    /// The collision method it runs when a scene asks for `asked`.
    pub fn collision_for(&self, asked: CollisionMethod) -> CollisionMethod {
        if self.supports(asked) {
            asked
        } else {
            self.collisions[0]
        }
    }

    /// Makes one for `model` with collision `method` (one it supports).
    pub fn make(&self, model: &Model, method: CollisionMethod) -> Result<Box<dyn Technique>, TechniqueError> {
        if !self.supports(method) && model.body.is_present() {
            return Err(TechniqueError::Unavailable {
                technique: self.name.into(),
                reason: format!(
                    "it detects collisions by {} only, not {}",
                    self.collisions.iter().map(|c| c.name()).collect::<Vec<_>>().join(", "),
                    method.name()
                ),
            });
        }
        if model.sim.velocity_modification == crate::scene::VelocityModification::JacobiChebyshev && !self.reference {
            return Err(TechniqueError::Unavailable {
                technique: self.name.into(),
                reason: "simulation.velocity_modification = \"jacobi_chebyshev\" runs on the cpu reference only".into(),
            });
        }
        if model.self_contact() && !self.self_contact {
            return Err(TechniqueError::Unavailable {
                technique: self.name.into(),
                reason: "collision.self_contact = \"proximity\" runs on the cpu reference and t3 only".into(),
            });
        }
        if method == CollisionMethod::Image && model.body.is_present() {
            collision::image::check_representable(&model.body.at(0.0), model.view_axis)
                .map_err(|reason| TechniqueError::Unavailable { technique: self.name.to_string(), reason })?;
        }
        (self.make)(self.name, model, method)
    }
}

/// Finds a technique by name and makes it (`find` then `make`).
pub fn make_technique(name: &str, model: &Model, method: CollisionMethod) -> Result<Box<dyn Technique>, TechniqueError> {
    find(name)?.make(model, method)
}
