//! The CUDA layer's errors, typed: whether a technique is unavailable here
//! (no CUDA library) or available but failed (a kernel that does not
//! compile, a driver call that fails) is a matter of the variant, not of
//! the wording.

use crate::technique::TechniqueError;

#[derive(Debug, thiserror::Error)]
pub enum CudaError {
    /// A CUDA library is not on this machine (the driver, NVRTC).
    #[error("{0}")]
    Missing(String),
    /// NVRTC refused a kernel source: its log.
    #[error("NVRTC could not compile kernels/{file} for {arch}: {log}")]
    Compile { file: &'static str, arch: &'static str, log: String },
    /// A driver call failed: what was being done, and the driver's error.
    #[error("{what}: {error}")]
    Driver { what: String, error: cudarc::driver::DriverError },
    /// The graphics side of a hand-off to CUDA failed (t2's maps: wgpu, Vulkan).
    #[error("{what}: {message}")]
    Interop { what: String, message: String },
    /// A request the kernels cannot take (sizes, alignments), or a result
    /// that cannot be (a capture that recorded nothing).
    #[error("{0}")]
    Invalid(String),
}

impl CudaError {
    /// A driver error while doing `what`, for `map_err`.
    pub fn driver(what: impl Into<String>) -> impl FnOnce(cudarc::driver::DriverError) -> CudaError {
        let what = what.into();
        move |error| CudaError::Driver { what, error }
    }

    /// A failure of the graphics side while doing `what`, for `map_err`.
    pub fn interop<E: std::fmt::Display>(what: impl Into<String>) -> impl FnOnce(E) -> CudaError {
        let what = what.into();
        move |e| CudaError::Interop { what, message: e.to_string() }
    }

    /// As the error of technique `technique`: unavailable where a library is
    /// missing, failed otherwise.
    pub fn for_technique(self, technique: &str) -> TechniqueError {
        match self {
            CudaError::Missing(reason) => TechniqueError::Unavailable { technique: technique.into(), reason },
            other => TechniqueError::Failed { technique: technique.into(), message: other.to_string() },
        }
    }
}
