//! CUDA through cudarc (dynamic loading): finding the libraries, compiling
//! the kernels in `kernels/` with NVRTC. The CUDA techniques (t2, t3) share
//! it. The one module allowed `unsafe` (the crate denies it everywhere
//! else): cudarc's library probes and kernel launches are unsafe calls, and
//! the CUDA–Vulkan hand-off will be too; each block says why it is sound.
#![allow(unsafe_code)]

/// The cloth kernels' source as NVRTC compiles it: kernels/cloth.cu with
/// kernels/cloth.cuh inlined (NVRTC is given one string, no include path).
pub fn cloth_source() -> String {
    include_str!("../kernels/cloth.cu").replace("#include \"cloth.cuh\"", include_str!("../kernels/cloth.cuh"))
}

/// Names of every kernel in `cloth_source`, which a technique loads.
pub const CLOTH_KERNELS: &[&str] = &["forces", "integrate", "collide", "velocity_modification_class", "seam_hold", "seam_close", "normals"];

/// Where cudarc looks for a CUDA library, for the "unavailable" message.
fn looked_for(lib: &str) -> String {
    let names = cudarc::get_lib_name_candidates(lib);
    format!(
        "looked for {} on the loader path (LD_LIBRARY_PATH={})",
        names.iter().filter(|n| n.contains(".so")).take(4).cloned().collect::<Vec<_>>().join(", "),
        std::env::var("LD_LIBRARY_PATH").unwrap_or_default()
    )
}

/// Whether NVRTC can be loaded, or where it was looked for. Must be asked
/// before any other NVRTC call: cudarc panics where the library is missing.
pub fn nvrtc_available() -> Result<(), String> {
    // SAFETY: is_culib_present only tries to dlopen the candidate library
    // names (libloading) and drops what it opened; no symbol is called.
    if unsafe { cudarc::nvrtc::sys::is_culib_present() } {
        Ok(())
    } else {
        Err(format!("no NVRTC library: {} (pip install nvidia-cuda-nvrtc, or the CUDA toolkit's lib64)", looked_for("nvrtc")))
    }
}

/// Whether the CUDA driver library can be loaded (a GPU machine), or where
/// it was looked for.
pub fn driver_available() -> Result<(), String> {
    // SAFETY: as for NVRTC: only dlopen attempts.
    if unsafe { cudarc::driver::sys::is_culib_present() } {
        Ok(())
    } else {
        Err(format!("no CUDA driver library: {}", looked_for("cuda")))
    }
}

/// The cloth kernels compiled to PTX for `arch` (for example
/// "compute_90"), or NVRTC's log.
pub fn compile_cloth(arch: &'static str) -> Result<cudarc::nvrtc::Ptx, String> {
    nvrtc_available()?;
    let opts = cudarc::nvrtc::CompileOptions { arch: Some(arch), name: Some("cloth.cu".into()), ..Default::default() };
    cudarc::nvrtc::compile_ptx_with_opts(cloth_source(), opts).map_err(|e| format!("NVRTC could not compile kernels/cloth.cu for {arch}: {e}"))
}
