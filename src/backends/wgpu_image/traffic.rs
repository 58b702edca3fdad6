//! t1's traffic model: the bytes its kernels move per vertex and step (the
//! bench's bandwidth floor), kept beside the kernels it counts.

use super::{link_slots, Fusion};
use crate::model::Model;

/// Bytes one step of t1 must move per vertex between GPU memory and the
/// chip (the bandwidth floor's numerator): every buffer a kernel reads or
/// writes, once per kernel. A neighbour's position is not counted again: on a
/// grid it is a cache hit. Layouts as in shaders/wgpu_image/common.wgsl. Batched steps
/// (no pre-response positions written), with the kernels `fusion` shares
/// (on scenes with a body and without seams; see t1::Fusion). With seams,
/// t1 fuses nothing and runs its three seam kernels.
pub fn bytes_per_vertex_step(model: &Model, fusion: Fusion) -> f64 {
    let has_seams = !model.seams.is_empty();
    let fusion = match fusion {
        Fusion::Tile(shape) => match super::tile::grid(model).ok().and(super::tile::bytes_per_vertex_step(model, shape)) {
            Some(bytes) => return bytes,
            None => Fusion::IntegrateCollide,
        },
        f => f,
    };
    let fusion = if has_seams { Fusion::None } else { fusion };
    // Links are slot-major with as many slots per vertex as the most
    // connected vertex has springs (padding included: it is read).
    let (links, limited) = link_slots(model);
    let (links, limited) = (links as f64, limited as f64);
    let passes = model.sim.velocity_passes as f64;
    // forces: x, v, vertex params (32 B), links (12 B each); writes v.
    let forces = 16.0 + 16.0 + 32.0 + links * 12.0 + 16.0;
    // velocity modification (the partners' x and v are a neighbour's,
    // cached). Gauss–Seidel, per pass and class (tethers only with pins):
    // x (1/m in w), v, its one link (8 B); writes x and v. Jacobi, per
    // pass: x and v, every class's link (class 0's too, a self-link
    // without pins); writes x and v.
    let vmod = match model.sim.velocity_modification {
        crate::scene::VelocityModification::GaussSeidel => {
            let classes = if model.limit_colour_offsets[1] > 0 { limited } else { limited - 1.0 };
            passes * classes * (16.0 + 16.0 + 8.0 + 16.0 + 16.0)
        }
        crate::scene::VelocityModification::Jacobi | crate::scene::VelocityModification::JacobiChebyshev => {
            passes * (16.0 + 16.0 + limited * 8.0 + 16.0 + 16.0)
        }
    };
    // integration: x, v; writes x.
    let integrate = 16.0 + 16.0 + 16.0;
    let texels = 3.0 * 4.0; // two depth texels and a normal texel
    let collision = match (model.body.is_present(), fusion) {
        (false, _) => 0.0,
        // in place: x and v read again (written back only at contacts, not counted), reported flag.
        (true, Fusion::None) => 16.0 + 16.0 + 4.0 + texels,
        // fused: integration's x, v reads and x write, plus v written and the reported flag.
        (true, _) => 16.0 + 4.0 + texels,
    };
    // seams (the weld ring's and a slide's segment's reads are a few
    // vertices' worth, not counted): hold reads
    // v, vertex params and the closed flag and writes v; close and rejoin
    // read x, v, params and the flag and write x and v.
    let seams = if !has_seams {
        0.0
    } else {
        // Rejoin runs after every velocity-modification pass (at the step's
        // end without passes): a pass may part a pair.
        (16.0 + 32.0 + 4.0 + 16.0) + (1.0 + passes.max(1.0)) * (32.0 + 32.0 + 4.0 + 32.0)
    };
    forces + vmod + integrate + collision + seams
}
