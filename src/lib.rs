//! clothbench: a research workbench for GPU cloth simulation.
//!
//! A mass-spring cloth (Provot 1995, with Vassilev's velocity modification
//! against super-elasticity) stepped on a body by one of several techniques,
//! with exact ground truth for every collision the technique reports or misses.

// No unsafe code anywhere; relaxed later only in the one module where
// CUDA–Vulkan interop needs it, with a SAFETY comment on each block.
#![forbid(unsafe_code)]

pub mod body;
pub mod collision;
pub mod cpu;
#[doc(hidden)]
pub mod fuzzing;
pub mod geometry;
pub mod gpu;
pub mod metrics;
pub mod model;
pub mod output;
pub mod record;
pub mod replay;
pub mod report;
pub mod runner;
pub mod scene;
pub mod t1;
pub mod technique;

use scene::CollisionMethod;
use technique::{Technique, TechniqueError};

/// Technique names the CLI accepts.
pub const TECHNIQUES: &[&str] = &["cpu", "t1", "t2", "t3"];
/// t1 and its variant for ablation benchmarks, with which stages share a
/// kernel: `t1-unfused` runs one kernel per stage.
pub const T1_VARIANTS: &[(&str, t1::Fusion)] = &[("t1", t1::Fusion::IntegrateCollide), ("t1-unfused", t1::Fusion::None)];

/// Which kernels a t1 variant fuses; None for other techniques.
pub fn t1_fusion(name: &str) -> Option<t1::Fusion> {
    T1_VARIANTS.iter().find(|(n, _)| *n == name).map(|(_, f)| *f)
}

/// Whether a technique name is t1 or one of its ablation variants.
pub fn is_t1(name: &str) -> bool {
    t1_fusion(name).is_some()
}

/// Builds a technique by name for a model.
pub fn make_technique(name: &str, model: &model::Model, collision: CollisionMethod) -> Result<Box<dyn Technique>, TechniqueError> {
    if collision == CollisionMethod::Image && model.body.is_present() {
        collision::image::check_representable(&model.body.at(0.0)).map_err(|reason| TechniqueError::Unavailable { technique: name.to_string(), reason })?;
    }
    if let Some(fusion) = t1_fusion(name) {
        let gpu = gpu::GpuContext::shared().map_err(|e| TechniqueError::Unavailable { technique: name.into(), reason: e.to_string() })?;
        return Ok(Box::new(t1::WgpuTechnique::new(gpu, model, collision)?.with_fusion(fusion)));
    }
    match name {
        "cpu" => Ok(Box::new(cpu::CpuTechnique::new(model, collision))),
        "t2" | "t3" => Err(TechniqueError::Unavailable {
            technique: name.to_string(),
            reason: "not implemented in this build yet; use --technique cpu (any collision method) or t1 (image space)".into(),
        }),
        other => Err(TechniqueError::Unknown {
            name: other.to_string(),
            expected: format!("{} (or the ablation {})", TECHNIQUES.join(", "), T1_VARIANTS[1..].iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")),
        }),
    }
}
