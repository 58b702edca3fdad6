//! t3's cloth-cloth proximity contact on the device (`collision.self_contact
//! = "proximity"`): the f32 mirror of src/collision/proximity.rs, its pair
//! arithmetic in kernels/bvh/proximity.cuh (checked on the CPU by
//! tests/cuda_arithmetic.rs), its kernels in kernels/bvh/bvh.cu.
//!
//! Each step, after the body's response, over the step's motion (the start
//! positions the pipeline copied aside, the end positions): a BVH of the
//! cloth's triangles, built once over the rest positions and refit to each
//! triangle's box over the step, gives every vertex-triangle and edge-edge
//! pair whose swept boxes come within the thickness; the pairs within it
//! at the start get the repulsion, then up to eight sweeps of the
//! continuous test stop what still meets. Unlike the reference, whose
//! impulses follow one another, a vertex takes the mean of the changes its
//! pairs give it in each round (Jacobi), as the device's velocity
//! modification does, and the repulsion takes four such rounds: with one,
//! the crossed ribbons (tests/cuda_proximity.rs) sank into each other until
//! the continuous test had to act, and passed through at step 219.
//!
//! Before the repulsion, the crossings the step starts with are undone as
//! the reference undoes them (src/collision/untangle.rs): the sides found
//! through a triangle while gathering the pairs cut the cloth, a lock-free
//! union-find on the device gives the parts they leave, each piece's
//! largest part is right, and each vertex of another part is sent back
//! through its nearest cut side and left out of the step's pairs. Those
//! launches return at once on a step that starts with no cut.

use crate::collision::proximity::{SelfContactCounts, UNTANGLE_SPEED};
use crate::cuda::bvh::{Box3, BvhKernels, DeviceBvh};
use crate::cuda::cloth::{F32s, U32s};
use crate::cuda::proximity::{ProximitySides, ProximityStep, Untangling};
use crate::cuda::{CudaError, StepParams};
use crate::model::Model;
use cudarc::driver::{CudaSlice, CudaStream};
use std::sync::Arc;

/// Pairs a step may hold, per cloth vertex; past it the next readback
/// fails, naming how many were lost (never silently dropped).
const PAIRS_PER_VERTEX: usize = 128;
/// Words of one ProximityPair (proximity.cuh): four vertices, four weights, a kind, padding.
pub const PAIR_WORDS: usize = 12;
/// Jacobi rounds of the repulsion a step: each pair's push recomputed from
/// what the round before left, each vertex taking the mean of its pairs'.
const REPULSION_ROUNDS: u32 = 4;
/// Continuous-test sweeps a step (proximity.cuh's PROXIMITY_SWEEPS).
pub const SWEEPS: u32 = 8;
/// Cuts a step may hold, per side of a triangle; past it the next readback fails.
const CUTS_PER_SIDE: usize = 4;
/// counters: pairs, pairs or cuts lost (over the run: never reset),
/// repulsions, what each sweep caught, what still meets after, the cuts
/// at the step's start, the vertices untangled (bvh.cu's PC_*).
const COUNTERS: usize = 3 + SWEEPS as usize + 3;
const COUNTER_UNTANGLED: usize = 3 + SWEEPS as usize + 2;

/// The stage's launches, in the order they run, as (op, argument): written
/// once here, run by `encode` on the device and by the host build of the
/// kernels (kernels/host_check.cpp's cb_proximity_step, which interprets
/// it), so the CPU checks of the stage test the device's order.
pub const OP_BEGIN: u32 = 0;
pub const OP_PAIRS: u32 = 1;
/// Argument: the round (the first counts the repulsions).
pub const OP_REPEL: u32 = 2;
pub const OP_MEAN: u32 = 3;
/// Argument: the sweep (SWEEPS only counts what still meets).
pub const OP_IMPACTS: u32 = 4;
pub const OP_END: u32 = 5;
/// The untangling (in this order, after the pairs).
pub const OP_UNITE: u32 = 6;
pub const OP_PARTS: u32 = 7;
pub const OP_LARGEST: u32 = 8;
pub const OP_UNTANGLE: u32 = 9;

pub fn launch_plan() -> Vec<[u32; 2]> {
    let mut plan = vec![[OP_BEGIN, 0], [OP_PAIRS, 0], [OP_UNITE, 0], [OP_PARTS, 0], [OP_LARGEST, 0], [OP_UNTANGLE, 0]];
    for round in 0..REPULSION_ROUNDS {
        plan.extend([[OP_REPEL, round], [OP_MEAN, 0]]);
    }
    for sweep in 0..SWEEPS {
        plan.extend([[OP_IMPACTS, sweep], [OP_MEAN, 0]]);
    }
    plan.extend([[OP_IMPACTS, SWEEPS], [OP_END, 0]]);
    plan
}

/// The contact's buffers on the device.
pub struct DeviceProximity {
    bvh: DeviceBvh,
    triangles: U32s,
    /// Every triangle side once (low, high vertex); each triangle's three
    /// sides; each side's first triangle (the one that asks for it).
    edges: U32s,
    tri_edges: U32s,
    edge_first_tri: U32s,
    n_edges: u32,
    pairs: U32s,
    capacity: u32,
    /// Step velocities (Vec4s) and each vertex's summed changes (w: how many).
    u: F32s,
    acc: F32s,
    counters: U32s,
    /// The untangling's (proximity::Untangling says what each holds).
    cuts: U32s,
    cut_cap: u32,
    edge_cut: U32s,
    parts: U32s,
    sizes: U32s,
    claims: CudaSlice<u64>,
    pieces: U32s,
    exempt: U32s,
    thickness: f32,
    friction: f32,
}

/// The model's triangle sides: the sides once (low, high), each triangle's
/// three, each side's first triangle.
pub fn triangle_sides(triangles: &[[u32; 3]]) -> (Vec<u32>, Vec<u32>, Vec<u32>) {
    let mut index = std::collections::HashMap::new();
    let (mut edges, mut tri_edges, mut first) = (Vec::new(), Vec::new(), Vec::new());
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            let key = (a.min(b), a.max(b));
            let e = *index.entry(key).or_insert_with(|| {
                edges.extend([key.0, key.1]);
                first.push(t as u32);
                first.len() as u32 - 1
            });
            tri_edges.push(e);
        }
    }
    (edges, tri_edges, first)
}

impl DeviceProximity {
    pub fn new(s: &Arc<CudaStream>, k: &BvhKernels, model: &Model) -> Result<Self, CudaError> {
        let up = |e: cudarc::driver::DriverError| CudaError::Driver { what: "proximity memory".into(), error: e };
        let n = model.vertex_count();
        let flat: Vec<u32> = model.triangles.iter().flatten().copied().collect();
        let triangles = s.clone_htod(&flat).map_err(up)?;
        let rest: Vec<f32> = model.rest_positions.iter().flat_map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect();
        let rest_on_device = s.clone_htod(&rest).map_err(up)?;
        let mut bvh = DeviceBvh::alloc(s, model.triangles.len() as u32)?;
        bvh.build(k, s, &rest_on_device, 3, &triangles, Box3::of(&rest, 3))?;
        let (edges, tri_edges, first) = triangle_sides(&model.triangles);
        let sides: Vec<[u32; 2]> = edges.chunks_exact(2).map(|e| [e[0], e[1]]).collect();
        let pieces = crate::collision::untangle::pieces(model, &sides);
        let capacity = PAIRS_PER_VERTEX * n;
        let cut_cap = CUTS_PER_SIDE * sides.len();
        Ok(Self {
            bvh,
            triangles,
            n_edges: first.len() as u32,
            edges: s.clone_htod(&edges).map_err(up)?,
            tri_edges: s.clone_htod(&tri_edges).map_err(up)?,
            edge_first_tri: s.clone_htod(&first).map_err(up)?,
            pairs: s.alloc_zeros::<u32>(PAIR_WORDS * capacity).map_err(up)?,
            capacity: capacity as u32,
            u: s.alloc_zeros::<f32>(4 * n).map_err(up)?,
            acc: s.alloc_zeros::<f32>(4 * n).map_err(up)?,
            counters: s.alloc_zeros::<u32>(COUNTERS).map_err(up)?,
            cuts: s.alloc_zeros::<u32>(2 * cut_cap).map_err(up)?,
            cut_cap: cut_cap as u32,
            edge_cut: s.alloc_zeros::<u32>(sides.len().max(1)).map_err(up)?,
            parts: s.alloc_zeros::<u32>(n).map_err(up)?,
            sizes: s.alloc_zeros::<u32>(n).map_err(up)?,
            claims: s.alloc_zeros::<u64>(n).map_err(up)?,
            pieces: s.clone_htod(&pieces).map_err(up)?,
            exempt: s.alloc_zeros::<u32>(n).map_err(up)?,
            thickness: model.collision.self_thickness as f32,
            friction: model.collision.friction_coefficient as f32,
        })
    }

    /// The contact over the step from `x_start` to `x` (Vec4s, w the inverse
    /// mass): `x` and `v` changed where a pair acted.
    #[allow(clippy::too_many_arguments)]
    pub fn encode(
        &mut self,
        k: &BvhKernels,
        s: &Arc<CudaStream>,
        p: &StepParams,
        x_start: &F32s,
        x: &mut F32s,
        v: &mut F32s,
        weld_root: &U32s,
    ) -> Result<(), CudaError> {
        let pk = &k.proximity;
        // Every counter but the pairs lost starts each step at 0; the lost
        // stay, so a quiet step that lost pairs fails the next readback.
        let zero = || CudaError::driver("the proximity counters");
        s.memset_zeros(&mut self.counters.slice_mut(0..1)).map_err(zero())?;
        s.memset_zeros(&mut self.counters.slice_mut(2..COUNTERS)).map_err(zero())?;
        self.bvh.refit_swept(k, s, x_start, x, &self.triangles)?;
        let sides = ProximitySides { edges: &self.edges, tri_edges: &self.tri_edges, edge_first_tri: &self.edge_first_tri, n_edges: self.n_edges, weld_root };
        let mut w = ProximityStep {
            n: p.n,
            dt: p.dt,
            x0: x_start,
            u: &mut self.u,
            acc: &mut self.acc,
            pairs: &mut self.pairs,
            cap: self.capacity,
            counters: &mut self.counters,
            untangling: Untangling {
                cuts: &mut self.cuts,
                cut_cap: self.cut_cap,
                edge_cut: &mut self.edge_cut,
                parts: &mut self.parts,
                sizes: &mut self.sizes,
                claims: &mut self.claims,
                pieces: &self.pieces,
                exempt: &mut self.exempt,
            },
        };
        for [op, arg] in launch_plan() {
            match op {
                OP_BEGIN => pk.begin(s, &mut w, x)?,
                OP_PAIRS => pk.pairs(s, &mut w, x, &self.bvh.nodes, &self.triangles, &sides, self.thickness)?,
                OP_UNITE => pk.unite(s, &mut w, &sides)?,
                OP_PARTS => pk.parts(s, &mut w)?,
                OP_LARGEST => pk.largest(s, &mut w)?,
                OP_UNTANGLE => pk.untangle(s, &mut w, &self.triangles, &sides, self.thickness, UNTANGLE_SPEED as f32)?,
                OP_REPEL => pk.repel(s, &mut w, arg, self.thickness, self.friction)?,
                OP_MEAN => pk.mean(s, &mut w)?,
                OP_IMPACTS => pk.impacts(s, &mut w, arg)?,
                OP_END => pk.end(s, &mut w, x, v)?,
                _ => return Err(CudaError::Invalid(format!("the proximity launch plan names op {op}, which no kernel runs"))),
            }
        }
        Ok(())
    }

    /// What the last step's contact did (after it ran; waits for the device).
    pub fn counts(&self, s: &Arc<CudaStream>) -> Result<SelfContactCounts, CudaError> {
        let c = s.clone_dtoh(&self.counters).map_err(CudaError::driver("the proximity counters"))?;
        if c[1] > 0 {
            return Err(CudaError::Invalid(format!(
                "the proximity contact found {} candidate pairs or cuts past its room for {} pairs ({PAIRS_PER_VERTEX} a vertex) and {} cuts ({CUTS_PER_SIDE} a side), or a query past its stack",
                c[1], self.capacity, self.cut_cap
            )));
        }
        let sweeps = &c[3..3 + SWEEPS as usize];
        Ok(SelfContactCounts {
            repulsions: c[2] as usize,
            impacts: sweeps.iter().map(|&k| k as usize).sum(),
            unresolved: c[3 + SWEEPS as usize] as usize,
            untangled: c[COUNTER_UNTANGLED] as usize,
        })
    }
}
