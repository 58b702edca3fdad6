//! clothbench: a research workbench for GPU cloth simulation.
//!
//! A mass-spring cloth (Provot 1995, with Vassilev's velocity modification
//! against super-elasticity) stepped on a body by one of several techniques,
//! with exact ground truth for every collision the technique reports or misses.

// No unsafe code anywhere but the modules that talk to CUDA and Vulkan
// directly (src/cuda: cudarc's library probes and kernel launches;
// src/gpu/external.rs: the CUDA–Vulkan hand-off; src/gpu/card.rs: CUDA's
// device list), which allow it with a SAFETY comment on each block.
#![deny(unsafe_code)]

pub mod body;
pub mod collision;
pub mod cpu;
pub mod cuda;
pub mod cuda_image;
pub mod cuda_rays;
pub mod dress;
pub mod exit;
pub mod export;
#[doc(hidden)]
pub mod fuzzing;
pub mod geometry;
pub mod gpu;
pub mod metrics;
pub mod model;
pub mod output;
pub mod pattern;
pub mod record;
pub mod registry;
pub mod replay;
pub mod report;
pub mod runner;
pub mod scene;
pub mod sweep;
pub mod technique;
pub mod wgpu_image;

pub use registry::make_technique;
