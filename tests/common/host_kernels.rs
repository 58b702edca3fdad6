//! The CUDA kernels' arithmetic compiled for the CPU (kernels/host_check.cpp),
//! for the tests that hold it against the reference.

use clothbench::gpu::layout::LimitLink;

extern "C" {
    fn cb_jacobi_correction(
        x: *const f32,
        v: *const f32,
        limit_links: *const LimitLink,
        n: u32,
        classes: u32,
        i: u32,
        tau: f32,
        dt: f32,
        lag: f32,
        out: *mut f32,
    );
}

/// Vertex i's correction (m/s) in one Jacobi pass (kernels/cloth/cloth.cuh's
/// `jacobi_correction`): x and v as the device holds them (vec4s, 1/m in
/// x's w), `classes` colour classes of links, `lag` dt or 0 for forward Euler.
#[allow(clippy::too_many_arguments)]
pub fn jacobi_correction(x: &[[f32; 4]], v: &[[f32; 4]], links: &[LimitLink], classes: usize, i: usize, tau: f32, dt: f32, lag: f32) -> [f32; 3] {
    assert!(x.len() == v.len() && links.len() >= classes * x.len() && i < x.len(), "arrays too short for vertex {i}");
    let mut out = [0f32; 3];
    // SAFETY: x and v hold n vec4s, the links classes x n (checked above).
    unsafe {
        cb_jacobi_correction(
            x.as_ptr() as *const f32,
            v.as_ptr() as *const f32,
            links.as_ptr(),
            x.len() as u32,
            classes as u32,
            i as u32,
            tau,
            dt,
            lag,
            out.as_mut_ptr(),
        )
    };
    out
}
