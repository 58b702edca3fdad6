//! The launches of t3's cloth-cloth proximity contact (kernels/bvh/bvh.cu's
//! proximity_*, their arithmetic in kernels/bvh/proximity.cuh), one typed
//! method per kernel, for src/backends/cuda_rays/proximity.rs, which owns
//! their buffers and their order.

use super::cloth::{F32s, U32s};
use super::CudaError;
use super::{launched, vertex_grid};
use cudarc::driver::{CudaFunction, CudaSlice, CudaStream, PushKernelArg};
use std::sync::Arc;

pub struct ProximityKernels {
    begin: CudaFunction,
    pairs: CudaFunction,
    unite: CudaFunction,
    parts: CudaFunction,
    largest: CudaFunction,
    untangle: CudaFunction,
    repel: CudaFunction,
    impacts: CudaFunction,
    mean: CudaFunction,
    end: CudaFunction,
}

/// What `proximity_pairs` searches: the cloth's sides (2 vertices each), each
/// triangle's three, each side's first triangle, and the weld roots.
pub struct ProximitySides<'a> {
    pub edges: &'a U32s,
    pub tri_edges: &'a U32s,
    pub edge_first_tri: &'a U32s,
    pub n_edges: u32,
    pub weld_root: &'a U32s,
}

/// The untangling's buffers: the cuts found at the step's start (`cut_cap`
/// of 2 words: side, triangle) and each side's flag, each vertex's part
/// (its root), each part's size, each piece's claim (indexed by the piece's
/// root; kernels/bvh/proximity.cuh's part_claim), each vertex's piece
/// (src/collision/untangle.rs's pieces) and its exemption from the pairs.
pub struct Untangling<'a> {
    pub cuts: &'a mut U32s,
    pub cut_cap: u32,
    pub edge_cut: &'a mut U32s,
    pub parts: &'a mut U32s,
    pub sizes: &'a mut U32s,
    pub claims: &'a mut CudaSlice<u64>,
    pub pieces: &'a U32s,
    pub exempt: &'a mut U32s,
}

/// A step's motion and the contact's working buffers: start positions x0
/// and end positions x (Vec4s, w the inverse mass), step velocities u and
/// the summed changes acc (Vec4s), the pairs (`cap` of 12 words), counters.
pub struct ProximityStep<'a> {
    pub n: u32,
    pub dt: f32,
    pub x0: &'a F32s,
    pub u: &'a mut F32s,
    pub acc: &'a mut F32s,
    pub pairs: &'a mut U32s,
    pub cap: u32,
    pub counters: &'a mut U32s,
    pub untangling: Untangling<'a>,
}

impl ProximityKernels {
    pub fn load(f: &dyn Fn(&str) -> Result<CudaFunction, CudaError>) -> Result<Self, CudaError> {
        Ok(Self {
            begin: f("proximity_begin")?,
            pairs: f("proximity_pairs")?,
            unite: f("proximity_unite")?,
            parts: f("proximity_parts")?,
            largest: f("proximity_largest")?,
            untangle: f("proximity_untangle")?,
            repel: f("proximity_repel")?,
            impacts: f("proximity_impacts")?,
            mean: f("proximity_mean")?,
            end: f("proximity_end")?,
        })
    }

    /// u = (x - x0) / dt, acc cleared; the untangling's parts, sizes, claims and exemptions reset.
    pub fn begin(&self, s: &Arc<CudaStream>, w: &mut ProximityStep<'_>, x: &F32s) -> Result<(), CudaError> {
        let inv_dt = 1.0 / w.dt;
        let t = &mut w.untangling;
        let mut b = s.launch_builder(&self.begin);
        b.arg(&w.n).arg(&inv_dt).arg(w.x0).arg(x).arg(&mut *w.u).arg(&mut *w.acc);
        b.arg(&mut *t.parts).arg(&mut *t.sizes).arg(&mut *t.claims).arg(&mut *t.exempt);
        // SAFETY: `proximity_begin`'s arguments in order; n Vec4s, u32s or u64s each.
        launched(unsafe { b.launch(vertex_grid(w.n)) })
    }

    /// The candidate pairs within `pad` over the step, from the tree's
    /// `nodes` (a DeviceBvh's, leaves over the step), and the cuts at its start.
    #[allow(clippy::too_many_arguments)]
    pub fn pairs(
        &self,
        s: &Arc<CudaStream>,
        w: &mut ProximityStep<'_>,
        x: &F32s,
        nodes: &F32s,
        tris: &U32s,
        sides: &ProximitySides<'_>,
        pad: f32,
    ) -> Result<(), CudaError> {
        let t = &mut w.untangling;
        let mut b = s.launch_builder(&self.pairs);
        b.arg(&w.n).arg(&sides.n_edges).arg(w.x0).arg(x).arg(nodes).arg(tris).arg(sides.edges).arg(sides.tri_edges);
        b.arg(sides.edge_first_tri).arg(sides.weld_root).arg(&pad).arg(&w.cap).arg(&mut *w.pairs).arg(&mut *w.counters);
        b.arg(&t.cut_cap).arg(&mut *t.cuts).arg(&mut *t.edge_cut);
        // SAFETY: `proximity_pairs`' arguments in order: the tree over the
        // triangles `tris` indexes, 2 words a side, 3 a triangle, 1 a side,
        // n weld roots, room for `cap` pairs of 12 words, the counters, room
        // for `cut_cap` cuts of 2 words, a word a side.
        launched(unsafe { b.launch(vertex_grid(w.n + sides.n_edges)) })
    }

    /// The parts the step's cuts leave: welds and uncut sides joined.
    pub fn unite(&self, s: &Arc<CudaStream>, w: &mut ProximityStep<'_>, sides: &ProximitySides<'_>) -> Result<(), CudaError> {
        let t = &mut w.untangling;
        let mut b = s.launch_builder(&self.unite);
        b.arg(&w.n).arg(&sides.n_edges).arg(sides.edges).arg(&*t.edge_cut).arg(sides.weld_root).arg(&mut *t.parts).arg(&*w.counters);
        // SAFETY: `proximity_unite`'s arguments in order: 2 words a side, a
        // word a side, n weld roots and parts, the counters.
        launched(unsafe { b.launch(vertex_grid(w.n + sides.n_edges)) })
    }

    /// Each vertex's part root kept and counted into its part's size.
    pub fn parts(&self, s: &Arc<CudaStream>, w: &mut ProximityStep<'_>) -> Result<(), CudaError> {
        let t = &mut w.untangling;
        let mut b = s.launch_builder(&self.parts);
        b.arg(&w.n).arg(&mut *t.parts).arg(&mut *t.sizes).arg(&*w.counters);
        // SAFETY: `proximity_parts`' arguments in order; n words each.
        launched(unsafe { b.launch(vertex_grid(w.n)) })
    }

    /// Each piece's largest part claimed.
    pub fn largest(&self, s: &Arc<CudaStream>, w: &mut ProximityStep<'_>) -> Result<(), CudaError> {
        let t = &mut w.untangling;
        let mut b = s.launch_builder(&self.largest);
        b.arg(&w.n).arg(&*t.parts).arg(&*t.sizes).arg(t.pieces).arg(&mut *t.claims).arg(&*w.counters);
        // SAFETY: `proximity_largest`'s arguments in order; n words each
        // (pieces are vertex indices), n u64 claims.
        launched(unsafe { b.launch(vertex_grid(w.n)) })
    }

    /// Each tangled vertex sent back through its nearest cut side, at
    /// `speed` (m/s) at most, to `h` beyond it, and made exempt.
    pub fn untangle(
        &self,
        s: &Arc<CudaStream>,
        w: &mut ProximityStep<'_>,
        tris: &U32s,
        sides: &ProximitySides<'_>,
        h: f32,
        speed: f32,
    ) -> Result<(), CudaError> {
        let t = &mut w.untangling;
        let mut b = s.launch_builder(&self.untangle);
        b.arg(&w.n).arg(&w.dt).arg(&h).arg(&speed).arg(w.x0).arg(&mut *w.u).arg(tris).arg(sides.edges).arg(&*t.cuts).arg(&t.cut_cap);
        b.arg(&*t.parts).arg(&*t.claims).arg(t.pieces).arg(&mut *t.exempt).arg(&mut *w.counters);
        // SAFETY: `proximity_untangle`'s arguments in order: n Vec4s, 3 words
        // a triangle, 2 a side, room for `cut_cap` cuts (the counter says
        // how many were written), n words or u64s each, the counters.
        launched(unsafe { b.launch(vertex_grid(w.n)) })
    }

    /// Round `round` of the repulsion of every pair within `h`, summed into acc.
    pub fn repel(&self, s: &Arc<CudaStream>, w: &mut ProximityStep<'_>, round: u32, h: f32, friction: f32) -> Result<(), CudaError> {
        let mut b = s.launch_builder(&self.repel);
        b.arg(&w.cap).arg(&round).arg(&w.dt).arg(&h).arg(&friction).arg(w.x0).arg(&*w.u).arg(&*w.pairs).arg(&mut *w.acc).arg(&mut *w.counters);
        b.arg(&*w.untangling.exempt);
        // SAFETY: `proximity_repel`'s arguments in order; threads past the pairs found return.
        launched(unsafe { b.launch(vertex_grid(w.cap)) })
    }

    /// Sweep `sweep` of the continuous test (the last only counts).
    pub fn impacts(&self, s: &Arc<CudaStream>, w: &mut ProximityStep<'_>, sweep: u32) -> Result<(), CudaError> {
        let mut b = s.launch_builder(&self.impacts);
        b.arg(&w.cap).arg(&sweep).arg(&w.dt).arg(w.x0).arg(&*w.u).arg(&*w.pairs).arg(&mut *w.acc).arg(&mut *w.counters);
        b.arg(&*w.untangling.exempt);
        // SAFETY: `proximity_impacts`' arguments in order; sweep at most
        // PROXIMITY_SWEEPS, whose counters the buffer holds.
        launched(unsafe { b.launch(vertex_grid(w.cap)) })
    }

    /// Each vertex takes the mean of its pairs' changes; acc cleared.
    pub fn mean(&self, s: &Arc<CudaStream>, w: &mut ProximityStep<'_>) -> Result<(), CudaError> {
        let mut b = s.launch_builder(&self.mean);
        b.arg(&w.n).arg(&mut *w.u).arg(&mut *w.acc);
        // SAFETY: `proximity_mean`'s arguments in order; n Vec4s each.
        launched(unsafe { b.launch(vertex_grid(w.n)) })
    }

    /// x = x0 + u dt and v changed by as much, where a pair acted.
    pub fn end(&self, s: &Arc<CudaStream>, w: &mut ProximityStep<'_>, x: &mut F32s, v: &mut F32s) -> Result<(), CudaError> {
        let inv_dt = 1.0 / w.dt;
        let mut b = s.launch_builder(&self.end);
        b.arg(&w.n).arg(&w.dt).arg(&inv_dt).arg(w.x0).arg(&*w.u).arg(x).arg(v);
        // SAFETY: `proximity_end`'s arguments in order; n Vec4s each.
        launched(unsafe { b.launch(vertex_grid(w.n)) })
    }
}
