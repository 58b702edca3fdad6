//! The cloth as the GPU techniques hold it (t1's WGSL and the CUDA kernels
//! read the same layouts; see shaders/wgpu_image/common.wgsl and kernels/cloth/cloth.cu):
//! per-vertex parameters, slot-major spring links, colour-major
//! velocity-modification links, triangle adjacency for normals, positions
//! with the inverse mass in w.

use crate::model::Model;
use glam::DVec3;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct VertexParams {
    inv_mass: f32,
    mass: f32,
    damping: f32,
    /// Weld member: the next member of its group's ring; slide: the segment's start; -1: no seam.
    seam_a: i32,
    seam_k: f32,
    seam_tol: f32,
    /// Weld member: its group's root; slide: the segment's end.
    seam_b: i32,
    /// Slide: where on the segment; weld member: -1.
    slide_t: f32,
    /// A held vertex's unit axis (xyz) and where along it it is held (w, m); zero: not held.
    hold: [f32; 4],
}

/// Per vertex, its seam as the kernels hold it: (seam_a, seam_b, slide_t,
/// stiffness N/m, tolerance m); weld groups as rings from their root in
/// ascending order (kernels/cloth/cloth.cuh, weld_mean).
fn seam_params(model: &Model) -> Result<Vec<(i32, i32, f32, f32, f32)>, String> {
    let mut out = vec![(-1, -1, -1.0, 0.0, 0.0); model.vertex_count()];
    for g in &model.weld_groups {
        let m = &g.members;
        for (k, &v) in m.iter().enumerate() {
            out[v as usize] = (m[(k + 1) % m.len()] as i32, m[0] as i32, -1.0, g.stiffness as f32, g.tolerance as f32);
        }
    }
    for s in &model.seam_slides {
        // One seam a vertex: a second would overwrite the first (Seams::build makes none).
        if out[s.vertex as usize].0 >= 0 {
            return Err(format!("vertex {} is in two seam constraints (seam {} among them); the GPU layout holds one a vertex", s.vertex, s.seam));
        }
        out[s.vertex as usize] = (s.a as i32, s.b as i32, s.t as f32, s.stiffness as f32, s.tolerance as f32);
    }
    Ok(out)
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Link {
    other: u32,
    rest: f32,
    k: f32,
}

/// A stretch or shear spring seen from one end, for velocity modification.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct LimitLink {
    other: u32,
    rest: f32,
}

/// Links per vertex the GPU layout gives room for: (springs, the most any
/// vertex has; velocity-modification colour classes, one link each).
pub fn link_slots(model: &Model) -> (u32, u32) {
    let n = model.vertex_count();
    let most = |count: &dyn Fn(usize) -> usize| (0..n).map(count).max().unwrap_or(0) as u32;
    (most(&|i| model.springs_of(i).len()), model.limit_classes() as u32)
}

/// Colour-major velocity-modification links: vertex i's spring of colour
/// class c (at most one) at c * n + i, or a link to itself, which changes nothing.
pub fn colour_links(model: &Model) -> Vec<LimitLink> {
    let n = model.vertex_count();
    let classes = model.limit_classes();
    let mut out: Vec<LimitLink> = (0..classes * n).map(|e| LimitLink { other: (e % n) as u32, rest: 0.0 }).collect();
    for c in 0..classes {
        let range = model.limit_colour_offsets[c] as usize..model.limit_colour_offsets[c + 1] as usize;
        for &(i, j, rest) in &model.limited_springs[range] {
            out[c * n + i as usize] = LimitLink { other: j, rest: rest as f32 };
            // A tether's pin (class 0) is shared and never moves: it keeps its self-link.
            if c > 0 {
                out[c * n + j as usize] = LimitLink { other: i, rest: rest as f32 };
            }
        }
    }
    out
}

/// Vertex i's links, slot-major: slot s at s * n + i (see shaders/wgpu_image/common.wgsl),
/// so a warp's threads read adjacent links; `pad(i)` fills the slots vertex i
/// has no link for. Measured on an H100 with per-vertex segments instead
/// (CSR), forces ran at 2.9x its bandwidth floor at 1024x1024.
fn slot_major<T: Copy, I: Iterator<Item = T>>(n: usize, slots: u32, pad: impl Fn(u32) -> T, links_of: impl Fn(usize) -> I) -> Vec<T> {
    let mut out: Vec<T> = (0..slots as usize * n).map(|e| pad((e % n) as u32)).collect();
    for i in 0..n {
        for (slot, link) in links_of(i).enumerate() {
            out[slot * n + i] = link;
        }
    }
    out
}

/// Positions as the GPU holds them: xyz in m, w the inverse mass (1/kg).
pub fn positions(x: &[DVec3], model: &Model) -> Vec<[f32; 4]> {
    x.iter().zip(&model.inv_mass).map(|(p, w)| [p.x as f32, p.y as f32, p.z as f32, *w as f32]).collect()
}

pub fn vec4s(x: &[DVec3]) -> Vec<[f32; 4]> {
    x.iter().map(|p| [p.x as f32, p.y as f32, p.z as f32, 0.0]).collect()
}

/// Everything of the model a GPU technique uploads once.
pub struct ClothLayout {
    pub vertex_params: Vec<VertexParams>,
    /// Slot-major: vertex i's slot s at s * n + i.
    pub links: Vec<Link>,
    pub spring_slots: u32,
    /// Colour-major: vertex i's link of class c at c * n + i.
    pub limit_links: Vec<LimitLink>,
    pub limit_slots: u32,
    /// Triangles of each vertex: tri_list[tri_offsets[i]..tri_offsets[i + 1]].
    pub tri_offsets: Vec<u32>,
    pub tri_list: Vec<u32>,
    /// Three vertex indices per triangle.
    pub triangles: Vec<u32>,
}

impl ClothLayout {
    /// The layout, or why the model does not fit it.
    pub fn build(model: &Model) -> Result<Self, String> {
        let n = model.vertex_count() as u32;
        let seams = seam_params(model)?;
        let mut holds = vec![[0f32; 4]; n as usize];
        for h in &model.holds {
            holds[h.vertex as usize] = [h.axis.x as f32, h.axis.y as f32, h.axis.z as f32, h.at as f32];
        }
        let vp: Vec<VertexParams> = (0..n as usize)
            .map(|i| {
                let (seam_a, seam_b, slide_t, seam_k, seam_tol) = seams[i];
                VertexParams {
                    inv_mass: model.inv_mass[i] as f32,
                    mass: model.mass[i] as f32,
                    damping: model.damping[i] as f32,
                    seam_a,
                    seam_k,
                    seam_tol,
                    seam_b,
                    slide_t,
                    hold: holds[i],
                }
            })
            .collect();
        // All springs of each vertex for the force gather, its stretch and
        // shear springs for velocity modification; padded with self-links.
        let (spring_slots, limit_slots) = link_slots(model);
        let links = slot_major(
            n as usize,
            spring_slots,
            |i| Link { other: i, rest: 0.0, k: 0.0 },
            |i| {
                model.springs_of(i).iter().map(move |&si| {
                    let s = &model.springs[si as usize];
                    let other = if s.i as usize == i { s.j } else { s.i };
                    Link { other, rest: s.rest as f32, k: s.k as f32 }
                })
            },
        );
        let mut tri_offsets = vec![0u32; n as usize + 1];
        for t in &model.triangles {
            for &v in t {
                tri_offsets[v as usize + 1] += 1;
            }
        }
        for i in 0..n as usize {
            tri_offsets[i + 1] += tri_offsets[i];
        }
        let mut fill = tri_offsets.clone();
        let mut tri_list = vec![0u32; tri_offsets[n as usize] as usize];
        for (ti, t) in model.triangles.iter().enumerate() {
            for &v in t {
                tri_list[fill[v as usize] as usize] = ti as u32;
                fill[v as usize] += 1;
            }
        }
        let tris: Vec<u32> = model.triangles.iter().flatten().copied().collect();
        Ok(Self { vertex_params: vp, links, spring_slots, limit_links: colour_links(model), limit_slots, tri_offsets, tri_list, triangles: tris })
    }
}

/// `State::seam_closed` as the kernels hold it: a flag per vertex (every
/// member of a closed weld group, a closed slide's vertex).
pub fn vertex_seam_flags(model: &Model, seam_closed: &[bool]) -> Vec<u32> {
    let mut out = vec![0u32; model.vertex_count()];
    for (g, group) in model.weld_groups.iter().enumerate() {
        if model.weld_closed(seam_closed, g) {
            group.members.iter().for_each(|&v| out[v as usize] = 1);
        }
    }
    for (k, s) in model.seam_slides.iter().enumerate() {
        if seam_closed[model.slide_flag(k)] {
            out[s.vertex as usize] = 1;
        }
    }
    out
}

/// The kernels' per-vertex flags back as `State::seam_closed`.
pub fn seam_closed_of(model: &Model, flags: &[u32]) -> Vec<bool> {
    let pairs = model.seams.iter().map(|p| flags[p.a as usize] == 1);
    pairs.chain(model.seam_slides.iter().map(|s| flags[s.vertex as usize] == 1)).collect()
}
