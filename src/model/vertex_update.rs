//! The per-vertex arithmetic every technique shares with the reference
//! (the GPU kernels' f32 twins: kernels/cloth/cloth.cuh and shaders/wgpu_image/common.wgsl):
//! the kick with its damping share (a closed seam's mean is `WeldGroup::mean`).

use crate::scene::Integrator;
use glam::DVec3;

/// The share of the viscous force taken at the kick's new velocity (θ in
/// `kicked_velocity`): ½ on leapfrog's full kicks, whose damping needs the
/// velocity at t, halfway between v(t − dt/2) and v(t + dt/2), to stay
/// second order (taken at v(t − dt/2) alone it is first order: the error
/// only halves with dt); 0 (all of it at the old velocity) for the two Euler
/// methods and leapfrog's first half kick, which starts from v(0) itself.
pub fn damping_theta(integrator: Integrator, step: u64) -> f64 {
    if integrator == Integrator::Verlet && step > 0 {
        0.5
    } else {
        0.0
    }
}

/// An open seam's pull `f` (N) on a vertex of velocity `v` relative to its
/// seam (the weld group's mean velocity, or the slide target's), bounded so
/// that a kick of `kick` s raises that speed along the pull to at most
/// `closing_speed` m/s (never lowers it: a vertex already closing faster
/// feels no pull). A seam is a spring with no rest length, so across a wide
/// gap it would throw a small vertex at k·gap/m·dt per step; bounded, it
/// closes at a speed the collision response and the stability bound can
/// follow. (kernels/cloth/cloth.cuh's and shaders/wgpu_image/common.wgsl's
/// `bounded_seam_force` are this in f32.)
pub fn bounded_seam_force(f: DVec3, v: DVec3, inv_mass: f64, kick: f64, closing_speed: f64) -> DVec3 {
    let len = f.length();
    let gain = inv_mass * kick;
    if len == 0.0 || gain == 0.0 {
        return f;
    }
    let room = (closing_speed - v.dot(f) / len).max(0.0);
    if len * gain > room {
        f * (room / (len * gain))
    } else {
        f
    }
}

/// The velocity after a kick of `kick` s. `force` holds every force with
/// the viscous one at the old velocity, −c v (`accumulate_forces`); taking
/// it instead as −c((1 − θ) v + θ v_new) and solving for v_new gives
/// v_new = v + f/m kick / (1 + θ h), h = c kick / m: at θ = 0 the explicit
/// kick, bit for bit. A pinned vertex (1/m = 0) keeps v.
/// (kernels/cloth/cloth.cuh's and shaders/wgpu_image/common.wgsl's `kicked_velocity` are this in f32.)
pub fn kicked_velocity(v: DVec3, force: DVec3, inv_mass: f64, damping: f64, kick: f64, theta: f64) -> DVec3 {
    if theta == 0.0 {
        return v + force * (inv_mass * kick);
    }
    v + force * (inv_mass * kick / (1.0 + theta * damping * inv_mass * kick))
}

/// A held vertex's force (`Hold`): a critically damped spring of angular
/// frequency `rate` (1/s) along the unit `axis`, pulling the coordinate
/// `axis·x` back to `at` (m), f = −m ω² (a·x − at) a − 2 m ω (a·v) a; none
/// across the axis, none once released (rate 0). GarmentCode's attachment
/// constraint, sized by the vertex's mass so every vertex is held alike.
/// (kernels/cloth/cloth.cuh's and shaders/wgpu_image/common.wgsl's `hold_force` are this in f32.)
pub fn hold_force(x: DVec3, v: DVec3, axis: DVec3, at: f64, mass: f64, rate: f64) -> DVec3 {
    axis * (-mass * rate * (rate * (axis.dot(x) - at) + 2.0 * axis.dot(v)))
}
