//! clothbench: a research workbench for GPU cloth simulation.
//!
//! A mass-spring cloth (Provot 1995, with Vassilev's velocity modification
//! against super-elasticity) stepped on a body by one of several techniques,
//! with exact ground truth for every collision the technique reports or misses.

pub mod body;
pub mod collision;
pub mod cpu;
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
/// Variants for ablation benchmarks: `t1-unfused` is t1 with integration and
/// collision as two kernels.
pub const ABLATIONS: &[&str] = &["t1-unfused"];

/// Whether a technique name is t1 or one of its ablation variants.
pub fn is_t1(name: &str) -> bool {
    name == "t1" || name == "t1-unfused"
}

/// Builds a technique by name for a model.
pub fn make_technique(name: &str, model: &model::Model, collision: CollisionMethod) -> Result<Box<dyn Technique>, TechniqueError> {
    match name {
        "cpu" => Ok(Box::new(cpu::CpuTechnique::new(model, collision))),
        "t1" | "t1-unfused" => {
            let gpu = gpu::GpuContext::new().map_err(|e| TechniqueError::Unavailable { technique: name.into(), reason: e.to_string() })?;
            Ok(Box::new(t1::WgpuTechnique::new(gpu, model, collision)?.with_fusion(name == "t1")))
        }
        "t2" | "t3" => Err(TechniqueError::Unavailable {
            technique: name.to_string(),
            reason: "not implemented in this build yet (see the open issues); use --technique cpu".into(),
        }),
        other => Err(TechniqueError::Unavailable {
            technique: other.to_string(),
            reason: format!("unknown technique; expected one of {} (or the ablation {})", TECHNIQUES.join(", "), ABLATIONS.join(", ")),
        }),
    }
}
