//! clothbench: a research workbench for GPU cloth simulation.
//!
//! A mass-spring cloth (Provot 1995, with Vassilev's velocity modification
//! against super-elasticity) stepped on a body by one of several techniques,
//! with exact ground truth for every collision the technique reports or misses.

// No unsafe code anywhere but the modules that talk to CUDA and Vulkan
// directly (src/backends/cuda: cudarc's library probes and kernel launches;
// src/backends/gpu/external.rs: the CUDA–Vulkan hand-off; src/backends/gpu/card.rs: CUDA's
// device list), which allow it with a SAFETY comment on each block.
#![deny(unsafe_code)]

// The source is grouped by layer, each naming only what lies below it
// (tests/module_graph.rs): geometry < inputs < model < collision, metrics
// < backends < runner < outputs < app. Each module is re-exported here
// under its own name, so a path says what a thing is (`crate::scene`,
// `clothbench::cpu`) and the layer is where it lives.
pub mod app;
pub mod backends;
pub mod collision;
pub mod geometry;
pub mod inputs;
pub mod metrics;
pub mod model;
pub mod outputs;
pub mod runner;

pub use app::{dress, exit, fuzzing, replay, sweep};
pub use backends::{cpu, cuda, cuda_image, cuda_rays, gpu, registry, technique, wgpu_image};
pub use inputs::{body, pattern, scene};
pub use outputs::{export, output, record, report};

pub use registry::make_technique;
