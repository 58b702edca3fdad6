//! The immutable cloth model built from a scene, the mutable state, and the
//! per-spring / per-vertex arithmetic every technique shares.

pub mod body_wrap;
pub mod collapse;
mod pieces;
pub mod placement;
pub mod plan;
pub mod seams;
pub mod vertex_update;

pub use pieces::PieceError;
pub use seams::{SeamPair, SeamSlide, Seams, WeldGroup, SEAM_STIFFNESS_PER_KG};

use crate::body::{BodyError, BodyModel};
use crate::scene::{CollisionSettings, Integrator, LoadedScene, Simulation};
use glam::DVec3;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpringKind {
    Stretch,
    Shear,
    Bend,
}

#[derive(Debug, Clone, Copy)]
pub struct Spring {
    pub i: u32,
    pub j: u32,
    /// Rest length L, m.
    pub rest: f64,
    /// Stiffness k, N/m.
    pub k: f64,
    pub kind: SpringKind,
    /// Velocity-modification colour class of a stretch or shear spring (no
    /// two springs of a class share a vertex); unused for bend springs.
    pub colour: u8,
}

/// Classes of velocity-modification constraints of a model of grid pieces,
/// run in this order in every pass: class 0 is the tethers (each free vertex
/// to its nearest pin, see [`Model::limited_springs`]), classes 1..=8 a
/// grid's stretch and shear springs, two per direction (horizontal,
/// vertical, diagonal, anti-diagonal) by the parity of the spring's first
/// index along it. No two constraints of a class move the same vertex.
/// Pattern pieces' stretch springs are coloured greedily and may need more
/// ([`Model::limit_classes`]).
pub const LIMIT_COLOURS: usize = 9;

/// A spring as seen from one of its ends, for the velocity-modification gather.
#[derive(Debug, Clone, Copy)]
pub struct LimitLink {
    pub other: u32,
    /// m.
    pub rest: f64,
}

/// One cloth piece's vertex range in the global arrays.
#[derive(Debug, Clone)]
pub struct Piece {
    pub name: String,
    pub first: u32,
    /// Its vertices: `first..first + count`.
    pub count: u32,
    /// Grid size: m vertices along u (index i), n along v (index j); 0 for a pattern piece.
    pub m: u32,
    pub n: u32,
    pub shape: PieceShape,
}

#[derive(Debug, Clone, PartialEq)]
pub enum PieceShape {
    /// An m×n grid with Provot's stretch, shear and bend springs.
    Grid,
    /// A meshed pattern: stretch springs on triangle edges, bend across shared edges.
    Pattern {
        /// For outer edge k of the outline, its vertices (global) from corner k to corner k+1.
        edge_vertices: Vec<Vec<u32>>,
    },
}

impl Piece {
    pub fn is_grid(&self) -> bool {
        self.shape == PieceShape::Grid
    }

    pub fn index(&self, i: u32, j: u32) -> u32 {
        self.first + j * self.m + i
    }
}

/// Everything about a run that does not change while it steps.
#[derive(Debug, Clone)]
pub struct Model {
    pub scene: LoadedScene,
    pub sim: Simulation,
    pub collision: CollisionSettings,
    pub pieces: Vec<Piece>,
    /// Initial positions, m.
    pub rest_positions: Vec<DVec3>,
    /// Each vertex's place in its flat piece, m: a pattern piece's outline
    /// coordinates, a grid piece's (i, j) times its spacing (UVs of an export).
    pub flat_positions: Vec<glam::DVec2>,
    /// Vertex masses, kg.
    pub mass: Vec<f64>,
    /// Inverse masses, 1/kg; 0 for pinned vertices.
    pub inv_mass: Vec<f64>,
    /// Viscous damping c per vertex, N·s/m.
    pub damping: Vec<f64>,
    pub springs: Vec<Spring>,
    /// CSR adjacency: springs of vertex v are `adjacent[adjacent_offsets[v]..adjacent_offsets[v+1]]`.
    pub adjacent_offsets: Vec<u32>,
    pub adjacent: Vec<u32>,
    /// CSR of the springs velocity modification limits (stretch and shear),
    /// per vertex: the other end and the rest length.
    pub limit_offsets: Vec<u32>,
    pub limit_links: Vec<LimitLink>,
    /// The constraints velocity modification enforces, grouped by class:
    /// (i, j, rest length m). Class 0 holds tethers (a free vertex i, its
    /// nearest pin j by distance along stretch and shear springs at rest, and
    /// that distance): a long-range limit that the spring limits imply (any
    /// chain of springs each within (1+τ)L spans at most (1+τ) its rest
    /// length), so it forbids nothing they allow, yet a hanging cloth's load
    /// reaches its pins in one pass instead of a spring per pass. Classes
    /// 1..=8 hold the stretch and shear springs.
    pub limited_springs: Vec<(u32, u32, f64)>,
    /// Colour class c is `limited_springs[limit_colour_offsets[c]..limit_colour_offsets[c+1]]`.
    pub limit_colour_offsets: Vec<u32>,
    pub triangles: Vec<[u32; 3]>,
    /// Mesh edges (stretch springs plus the split diagonal of each quad).
    pub edges: Vec<[u32; 2]>,
    /// Seam pairs (every pair, junctions' too).
    pub seams: Vec<SeamPair>,
    /// Longer sides' unmatched vertices, held to their neighbours' partners' segment.
    pub seam_slides: Vec<SeamSlide>,
    /// The pairs' vertices by what they weld into once closed.
    pub weld_groups: Vec<WeldGroup>,
    /// Per vertex, its weld group (`u32::MAX`: none).
    pub weld_group_of: Vec<u32>,
    pub body: BodyModel,
    /// World axis image-space detection looks along (0 x, 1 y, 2 z), chosen
    /// from the body at t = 0 (BodyPose::view_axis).
    pub view_axis: usize,
    /// Garment panels moved out to start clear of the body (`placement`).
    pub placement_moves: Vec<placement::PlacementMove>,
    /// Garments lifted so their seams' lines clear the body (`clear_seam_lines`).
    pub seam_lifts: Vec<placement::SeamLift>,
    /// Garment panels rolled round the body (`wrap_round_body`).
    pub panel_wraps: Vec<body_wrap::PanelWrap>,
    /// The seam flags that start closed (`[[seam]] collapse`: GarmentCode's start).
    pub initial_seam_closed: Vec<bool>,
    /// What the collapsed start did, where a seam asked for it.
    pub collapsed_start: Option<collapse::CollapsedStart>,
    /// The scene's dt when `simulation.fit_dt` lowered it to `sim.dt`, s.
    pub dt_lowered_from: Option<f64>,
    /// Vertices held where they start along an axis until `simulation.hold_until`.
    pub holds: Vec<Hold>,
}

/// A held vertex (a pattern piece's `held_edges`): a critically damped
/// spring of angular frequency `simulation.hold_rate` pulls its coordinate
/// along `axis` back to `at`, m; across the axis it is free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    pub vertex: u32,
    pub axis: DVec3,
    pub at: f64,
}

/// `simulation.fit_dt` lowers dt to this share of the stability bound: the
/// bound is of the linearised cloth at rest, and a stretched spring or a
/// contact stiffens it a little.
pub const DT_FIT_SHARE: f64 = 0.8;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    Body(#[from] BodyError),
    #[error(transparent)]
    Piece(#[from] PieceError),
}

impl Model {
    pub fn vertex_count(&self) -> usize {
        self.rest_positions.len()
    }

    pub fn is_pinned(&self, v: usize) -> bool {
        self.inv_mass[v] == 0.0
    }

    /// Largest eigenvalue ω²_max (1/s²) of M⁻¹K, K the springs' (and open
    /// seams') stiffness linearised at the rest state, by power iteration on
    /// the symmetric M^-½ K M^-½ (pins kept free, which can only raise it).
    /// The Rayleigh quotient approaches ω²_max from below; the 1% added
    /// covers what 200 iterations leave (measured in docs/results).
    pub fn max_angular_frequency_sq(&self) -> f64 {
        let n = self.vertex_count();
        if n == 0 || (self.springs.is_empty() && self.seams.is_empty() && self.seam_slides.is_empty()) {
            return 0.0;
        }
        let inv_sqrt_m: Vec<f64> = self.mass.iter().map(|m| 1.0 / m.sqrt()).collect();
        let dirs: Vec<DVec3> =
            self.springs.iter().map(|s| (self.rest_positions[s.j as usize] - self.rest_positions[s.i as usize]).normalize_or_zero()).collect();
        // A fixed, non-symmetric start so no mode is missed by symmetry.
        let mut y: Vec<DVec3> = (0..n)
            .map(|i| {
                let h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11;
                let f = |k: u64| ((h.rotate_left(k as u32 * 17) % 1000) as f64 / 1000.0) - 0.5;
                DVec3::new(f(1), f(2), f(3))
            })
            .collect();
        let mut ky = vec![DVec3::ZERO; n];
        let mut lambda = 0.0;
        for _ in 0..200 {
            let norm = y.iter().map(|v| v.length_squared()).sum::<f64>().sqrt();
            if norm == 0.0 {
                break;
            }
            y.iter_mut().for_each(|v| *v /= norm);
            ky.iter_mut().for_each(|v| *v = DVec3::ZERO);
            for (s, u) in self.springs.iter().zip(&dirs) {
                let (i, j) = (s.i as usize, s.j as usize);
                let rel = y[j] * inv_sqrt_m[j] - y[i] * inv_sqrt_m[i];
                let f = *u * (s.k * u.dot(rel));
                ky[i] += f * inv_sqrt_m[i];
                ky[j] -= f * inv_sqrt_m[j];
            }
            for (a, b, k) in self.seam_springs() {
                let (a, b) = (a as usize, b as usize);
                let f = (y[b] * inv_sqrt_m[b] - y[a] * inv_sqrt_m[a]) * k;
                ky[a] += f * inv_sqrt_m[a];
                ky[b] -= f * inv_sqrt_m[b];
            }
            // A slide pulls its vertex alone (its targets feel nothing): a spring to a fixed point.
            for sl in &self.seam_slides {
                let v = sl.vertex as usize;
                ky[v] -= y[v] * (sl.stiffness * inv_sqrt_m[v] * inv_sqrt_m[v]);
            }
            // K is positive semi-definite; -K y is stored, so negate the quotient.
            lambda = -y.iter().zip(&ky).map(|(a, b)| a.dot(*b)).sum::<f64>();
            std::mem::swap(&mut y, &mut ky);
            y.iter_mut().for_each(|v| *v = -*v);
        }
        lambda * 1.01
    }

    /// The explicit stability bound of the run's integrator, s (DESIGN.md
    /// section 1): the largest dt at which the linearised cloth does not
    /// grow, from ω²_max of the assembled springs and the least damping rate
    /// γ = c/m of any vertex. Symplectic Euler and leapfrog: ω²dt² + 2γdt < 4;
    /// forward Euler: |1 + μdt| < 1 for every mode μ, which for the stiffest
    /// underdamped mode is dt < γ/ω² (zero without damping: forward Euler
    /// amplifies every undamped oscillation).
    pub fn stability_bound(&self) -> f64 {
        self.stability_bound_for(self.sim.integrator)
    }

    pub fn stability_bound_for(&self, integrator: Integrator) -> f64 {
        let (hold, rate) = (!self.holds.is_empty(), self.sim.hold_rate);
        // A held vertex's spring adds its ω² at most (Weyl: the springs' and
        // the holds' mass-normalised stiffnesses are both positive semi-definite).
        let w2 = self.max_angular_frequency_sq() + if hold { rate * rate } else { 0.0 };
        if w2 <= 0.0 {
            return f64::INFINITY;
        }
        let bound = self.spring_bound(integrator, w2);
        // Alone, a critically damped hold (γ = 2ω, explicit) is stable below (2√2 − 2)/ω.
        if hold && integrator != Integrator::ForwardEuler {
            return bound.min((2.0 * 2f64.sqrt() - 2.0) / rate);
        }
        bound
    }

    /// The bound for the stiffest mode ω²_max = `w2` and the least damping rate.
    fn spring_bound(&self, integrator: Integrator, w2: f64) -> f64 {
        let gamma = self.damping.iter().zip(&self.mass).map(|(c, m)| c / m).fold(f64::INFINITY, f64::min).max(0.0);
        match integrator {
            Integrator::SymplecticEuler | Integrator::Verlet => (-gamma + (gamma * gamma + 4.0 * w2).sqrt()) / w2,
            Integrator::ForwardEuler => {
                if gamma * gamma < 4.0 * w2 {
                    gamma / w2
                } else {
                    // Overdamped stiffest mode: real μ, |μ| at most γ.
                    2.0 / gamma
                }
            }
        }
    }

    /// Builds the model from a validated scene.
    pub fn build(scene: &LoadedScene) -> Result<Model, ModelError> {
        let sc = &scene.scene;
        let file = scene.path.display().to_string();
        let piece_error = |ci: usize, key: &str, message: String| PieceError { file: file.clone(), field: format!("cloth[{ci}].{key}"), message };
        let outlines = Self::outlines(scene, &piece_error)?;
        let steps = pieces::seam_steps(scene, &outlines)?;
        let body = BodyModel::new(&sc.body, &scene.path)?;
        // The body at t = 0, posed once: pattern placement checks and the view axis.
        let pose = body.at(0.0);
        let with_pose = (body.is_present() && outlines.iter().any(Option::is_some)).then_some(&pose);
        let mut asm = pieces::Assembly::default();
        for (ci, cl) in sc.cloths.iter().enumerate() {
            match &outlines[ci] {
                Some(o) => asm.add_pattern(cl, o, &steps[ci], with_pose).map_err(|(key, e)| piece_error(ci, key, e))?,
                None => asm.add_grid(cl),
            }
        }
        let mut placed = placement::Placed::default();
        if body.is_present() {
            placed = placement::place_garments(scene, &mut asm, &pose, &outlines);
            placement::check_clear_of_body(scene, &asm, &pose, &piece_error)?;
        }
        let placement::Placed { moves: placement_moves, lifts: seam_lifts, wraps: panel_wraps } = placed;
        Self::check_pieces_apart(scene, &asm, &piece_error)?;
        let pieces::Assembly { pieces, mut x, mass, damping, pinned, flat, mut springs, triangles, edges, holds } = asm;
        // Springs with zero stiffness do nothing: leave them out.
        springs.retain(|s| s.k > 0.0);
        let nv = x.len();
        let (adjacent_offsets, adjacent) = spring_adjacency(&springs, nv);
        let (limit_offsets, limit_links) = limit_links_of(&springs, nv);
        let (limited_springs, limit_colour_offsets) = limited_springs_by_class(&springs, &pinned, &limit_offsets, &limit_links);
        let inv_mass: Vec<f64> = mass.iter().zip(&pinned).map(|(m, p)| if *p { 0.0 } else { 1.0 / m }).collect();
        let Seams { pairs: seams, slides: seam_slides, groups: weld_groups, group_of: weld_group_of } = pieces::seams(scene, &pieces, &outlines, &x, &mass);
        let cloth = collapse::Cloth { limited: &limited_springs, inv_mass: &inv_mass, mass: &mass, pairs: &seams, slides: &seam_slides, groups: &weld_groups };
        let collapse_seam = |s: u32| sc.seams.get(s as usize).is_some_and(|s| s.collapse);
        let pose_for_collapse = body.is_present().then_some(&pose);
        let (initial_seam_closed, collapsed_start) =
            collapse::sew_at_start(&cloth, &mut x, collapse_seam, pose_for_collapse, sc.simulation.tau, sc.collision.offset);
        Ok(Model {
            scene: scene.clone(),
            sim: sc.simulation.clone(),
            collision: sc.collision.clone(),
            pieces,
            flat_positions: flat,
            mass,
            inv_mass,
            damping,
            springs,
            adjacent_offsets,
            adjacent,
            limit_offsets,
            limit_links,
            limited_springs,
            limit_colour_offsets,
            triangles,
            edges,
            seams,
            seam_slides,
            weld_groups,
            weld_group_of,
            view_axis: sc.collision.view_axis.map_or_else(|| pose.view_axis(), |a| a as usize),
            body,
            placement_moves,
            seam_lifts,
            panel_wraps,
            initial_seam_closed,
            collapsed_start,
            dt_lowered_from: None,
            // Where each held vertex starts: after placement and a collapsed start moved it.
            holds: holds.iter().map(|&(vertex, axis)| Hold { vertex, axis, at: axis.dot(x[vertex as usize]) }).collect(),
            rest_positions: x,
        }
        .with_dt_fitted())
    }

    /// With `simulation.fit_dt`, dt lowered to `DT_FIT_SHARE` of the
    /// stability bound where it is above it, and the steps raised to cover
    /// the same simulated time.
    fn with_dt_fitted(mut self) -> Model {
        if !self.sim.fit_dt {
            // The bound's power iteration is 200 sweeps of the springs: only where asked.
            return self;
        }
        let bound = self.stability_bound();
        if self.sim.dt > bound {
            let duration = self.sim.dt * self.sim.steps as f64;
            self.dt_lowered_from = Some(self.sim.dt);
            self.sim.dt = DT_FIT_SHARE * bound;
            self.sim.steps = (duration / self.sim.dt).ceil() as u64;
        }
        self
    }

    /// Each piece's outline, read once (None for a grid piece).
    fn outlines(scene: &LoadedScene, piece_error: &impl Fn(usize, &str, String) -> PieceError) -> Result<Vec<Option<crate::pattern::Outline>>, ModelError> {
        let base = scene.base_dir();
        let mut outlines = Vec::with_capacity(scene.scene.cloths.len());
        for (ci, cl) in scene.scene.cloths.iter().enumerate() {
            outlines.push(match &cl.pattern {
                Some(spec) => Some(spec.outline(&base).map_err(|e| piece_error(ci, "pattern", e.to_string()))?),
                None => None,
            });
        }
        Ok(outlines)
    }

    /// No two pieces may start overlapping: an edge of one through a
    /// triangle of another is a crossing no response undoes.
    fn check_pieces_apart(scene: &LoadedScene, asm: &pieces::Assembly, piece_error: &impl Fn(usize, &str, String) -> PieceError) -> Result<(), ModelError> {
        let Some((mine, theirs, e)) = asm.first_overlap() else { return Ok(()) };
        let (a, b) = (&asm.pieces[mine], &asm.pieces[theirs]);
        let key = if scene.scene.cloths[mine].wrap.is_some() { "wrap" } else { "origin" };
        let message = format!(
            "pieces `{}` and `{}` start overlapping: the edge between vertices {} and {} of `{}` passes through a triangle of `{}`; place them apart",
            a.name,
            b.name,
            e[0] - a.first,
            e[1] - a.first,
            a.name,
            b.name
        );
        Err(piece_error(mine, key, message).into())
    }

    /// Velocity-modification classes: `limit_colour_offsets.len() - 1`
    /// (LIMIT_COLOURS for grid pieces, more where a pattern's colouring needs them).
    pub fn limit_classes(&self) -> usize {
        self.limit_colour_offsets.len() - 1
    }

    /// Whether every piece is a plain grid (the tile and block steps' precondition).
    pub fn all_grid(&self) -> bool {
        self.pieces.iter().all(Piece::is_grid)
    }

    /// Springs of vertex v.
    pub fn springs_of(&self, v: usize) -> &[u32] {
        &self.adjacent[self.adjacent_offsets[v] as usize..self.adjacent_offsets[v + 1] as usize]
    }

    /// Stretch and shear springs of vertex v, for velocity modification.
    pub fn limit_links_of(&self, v: usize) -> &[LimitLink] {
        &self.limit_links[self.limit_offsets[v] as usize..self.limit_offsets[v + 1] as usize]
    }

    /// Largest stretch-spring strain (|x_j − x_i| − L)/L for positions x.
    pub fn max_stretch_strain(&self, x: &[DVec3]) -> f64 {
        self.springs
            .iter()
            .filter(|s| s.kind == SpringKind::Stretch)
            .map(|s| ((x[s.j as usize] - x[s.i as usize]).length() - s.rest) / s.rest)
            .fold(0.0, f64::max)
    }

    /// Kinetic and potential (gravity + springs + open seams) energy, J.
    pub fn energy(&self, state: &State) -> (f64, f64) {
        let g = self.gravity_at_step(state.step);
        let kinetic: f64 = state.v.iter().zip(&self.mass).map(|(v, m)| 0.5 * m * v.length_squared()).sum();
        let mut potential: f64 = state.x.iter().zip(&self.mass).map(|(x, m)| -m * g.dot(*x)).sum();
        for s in &self.springs {
            let e = (state.x[s.j as usize] - state.x[s.i as usize]).length() - s.rest;
            potential += 0.5 * s.k * e * e;
        }
        for (g, group) in self.weld_groups.iter().enumerate() {
            if !self.weld_closed(&state.seam_closed, g) {
                potential += group_pairs(group).map(|(a, b)| 0.5 * group.stiffness * (state.x[b as usize] - state.x[a as usize]).length_squared()).sum::<f64>();
            }
        }
        for (k, sl) in self.seam_slides.iter().enumerate() {
            if !state.seam_closed[self.slide_flag(k)] {
                potential += 0.5 * sl.stiffness * (sl.target(&state.x) - state.x[sl.vertex as usize]).length_squared();
            }
        }
        (kinetic, potential)
    }

    pub fn initial_state(&self) -> State {
        let seam_closed = self.initial_seam_closed.clone();
        State { x: self.rest_positions.clone(), v: vec![DVec3::ZERO; self.vertex_count()], time: 0.0, step: 0, seam_closed }
    }

    /// Gravity on the kick of step `step` (m/s²): none while the step's
    /// middle, (step + ½)·dt, is before `simulation.gravity_from`.
    pub fn gravity_at_step(&self, step: u64) -> DVec3 {
        if self.gravity_off(step) {
            DVec3::ZERO
        } else {
            DVec3::from(self.sim.gravity)
        }
    }

    /// Whether step `step` is before `simulation.gravity_from`.
    fn gravity_off(&self, step: u64) -> bool {
        (step as f64 + 0.5) * self.sim.dt < self.sim.gravity_from
    }

    /// The extra viscous damping rate on the kick of step `step`, 1/s:
    /// `simulation.sewing_damping` while gravity is off, else 0.
    pub fn sewing_damping_at_step(&self, step: u64) -> f64 {
        if self.gravity_off(step) {
            self.sim.sewing_damping
        } else {
            0.0
        }
    }

    /// The held vertices' angular frequency on the kick of step `step`,
    /// 1/s: `simulation.hold_rate` while the step's middle is before
    /// `simulation.hold_until`, else 0 (released).
    pub fn hold_rate_at_step(&self, step: u64) -> f64 {
        if !self.holds.is_empty() && (step as f64 + 0.5) * self.sim.dt < self.sim.hold_until {
            self.sim.hold_rate
        } else {
            0.0
        }
    }

    /// Steps from `step` before a step's parameters change (gravity
    /// switches on, the holds let go; u64::MAX: never again): a batch of
    /// steps on the device stops there.
    pub fn steps_before_phase_changes(&self, step: u64) -> u64 {
        let release = (self.sim.hold_until / self.sim.dt - 0.5).ceil().max(0.0) as u64;
        let hold = if !self.holds.is_empty() && step < release { release - step } else { u64::MAX };
        self.steps_before_gravity_changes(step).min(hold)
    }

    /// Steps from `step` before gravity switches on (u64::MAX: it never
    /// changes again).
    fn steps_before_gravity_changes(&self, step: u64) -> u64 {
        let first_on = (self.sim.gravity_from / self.sim.dt - 0.5).ceil().max(0.0) as u64;
        if step < first_on {
            first_on - step
        } else {
            u64::MAX
        }
    }

    /// Whether weld group `g` has closed (its pairs close together).
    pub fn weld_closed(&self, seam_closed: &[bool], g: usize) -> bool {
        seam_closed[self.weld_groups[g].pairs[0] as usize]
    }

    /// Where slide `k`'s flag is in `State::seam_closed` (after the pairs').
    pub fn slide_flag(&self, k: usize) -> usize {
        self.seams.len() + k
    }

    /// The first member of vertex `v`'s weld group (`u32::MAX`: none), the
    /// same for every member: a welded point's own cloth triangles are those of all its members.
    pub fn weld_root(&self, v: u32) -> u32 {
        match self.weld_group_of[v as usize] {
            u32::MAX => u32::MAX,
            g => self.weld_groups[g as usize].members[0],
        }
    }

    /// Every open-seam spring: each weld group's members two by two, with its stiffness (N/m).
    pub fn seam_springs(&self) -> impl Iterator<Item = (u32, u32, f64)> + '_ {
        self.weld_groups.iter().flat_map(|g| group_pairs(g).map(move |(a, b)| (a, b, g.stiffness)))
    }
}

/// A weld group's members two by two (each unordered pair once).
fn group_pairs(g: &WeldGroup) -> impl Iterator<Item = (u32, u32)> + '_ {
    let m = &g.members;
    (0..m.len()).flat_map(move |i| (i + 1..m.len()).map(move |j| (m[i], m[j])))
}

/// Per vertex, the springs it is an end of: (offsets, spring indices).
fn spring_adjacency(springs: &[Spring], nv: usize) -> (Vec<u32>, Vec<u32>) {
    let mut counts = vec![0u32; nv + 1];
    for s in springs {
        counts[s.i as usize + 1] += 1;
        counts[s.j as usize + 1] += 1;
    }
    for v in 0..nv {
        counts[v + 1] += counts[v];
    }
    let mut fill = counts.clone();
    let mut adjacent = vec![0u32; counts[nv] as usize];
    for (si, s) in springs.iter().enumerate() {
        for v in [s.i, s.j] {
            adjacent[fill[v as usize] as usize] = si as u32;
            fill[v as usize] += 1;
        }
    }
    (counts, adjacent)
}

/// Per vertex, its limited (stretch and shear) springs' other ends and rest
/// lengths: (offsets, links).
fn limit_links_of(springs: &[Spring], nv: usize) -> (Vec<u32>, Vec<LimitLink>) {
    let limited = || springs.iter().filter(|s| s.kind != SpringKind::Bend);
    let mut limit_offsets = vec![0u32; nv + 1];
    for s in limited() {
        limit_offsets[s.i as usize + 1] += 1;
        limit_offsets[s.j as usize + 1] += 1;
    }
    for v in 0..nv {
        limit_offsets[v + 1] += limit_offsets[v];
    }
    let mut fill = limit_offsets.clone();
    let mut limit_links = vec![LimitLink { other: 0, rest: 0.0 }; limit_offsets[nv] as usize];
    for s in limited() {
        for (a, b) in [(s.i, s.j), (s.j, s.i)] {
            limit_links[fill[a as usize] as usize] = LimitLink { other: b, rest: s.rest };
            fill[a as usize] += 1;
        }
    }
    (limit_offsets, limit_links)
}

/// The constraints of velocity modification grouped by colour class, so a
/// Gauss–Seidel pass runs the classes in order and each class in any order
/// (or in parallel): class 0 the tethers to the pins, then the limited
/// springs by colour. (constraints, class offsets).
fn limited_springs_by_class(springs: &[Spring], pinned: &[bool], limit_offsets: &[u32], limit_links: &[LimitLink]) -> (Vec<(u32, u32, f64)>, Vec<u32>) {
    let classes = springs.iter().filter(|s| s.kind != SpringKind::Bend).map(|s| s.colour as usize + 1).max().unwrap_or(0).max(LIMIT_COLOURS);
    let mut limited_springs: Vec<(u32, u32, f64)> = nearest_pins(pinned, limit_offsets, limit_links);
    let mut limit_colour_offsets = vec![0u32; classes + 1];
    limit_colour_offsets[1] = limited_springs.len() as u32;
    for c in 1..classes {
        limited_springs.extend(springs.iter().filter(|s| s.kind != SpringKind::Bend && s.colour as usize == c).map(|s| (s.i, s.j, s.rest)));
        limit_colour_offsets[c + 1] = limited_springs.len() as u32;
    }
    (limited_springs, limit_colour_offsets)
}

/// What changes from step to step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct State {
    /// Positions, m.
    pub x: Vec<DVec3>,
    /// Velocities, m/s (for Verlet: at the half step t − dt/2).
    pub v: Vec<DVec3>,
    /// Simulated time, s.
    pub time: f64,
    pub step: u64,
    /// Which seam constraints have closed: `Model::seams`' pairs, then
    /// `Model::seam_slides` (`Model::slide_flag`); a weld group's pairs close together.
    pub seam_closed: Vec<bool>,
}

// ---- Arithmetic shared by every technique (the GPU kernels mirror these) ----

/// Hooke force on vertex i from the spring to j: k (|d| − L) d/|d|, d = x_j − x_i.
#[inline]
pub fn spring_force(xi: DVec3, xj: DVec3, rest: f64, k: f64) -> DVec3 {
    let d = xj - xi;
    let l = d.length();
    if l < 1e-12 {
        return DVec3::ZERO;
    }
    d * (k * (l - rest) / l)
}

/// For every free vertex connected to a pin through stretch and shear
/// springs, its nearest pin by rest distance along them (multi-source
/// Dijkstra) and that distance: the tethers of velocity modification.
fn nearest_pins(pinned: &[bool], offsets: &[u32], links: &[LimitLink]) -> Vec<(u32, u32, f64)> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let n = pinned.len();
    let mut best: Vec<(f64, u32)> = vec![(f64::INFINITY, u32::MAX); n];
    let mut heap = BinaryHeap::new();
    for (v, p) in pinned.iter().enumerate() {
        if *p {
            best[v] = (0.0, v as u32);
            heap.push(Reverse((0u64, v as u32)));
        }
    }
    // Distances as f64 bits order like the numbers (non-negative).
    while let Some(Reverse((bits, v))) = heap.pop() {
        let d = f64::from_bits(bits);
        if d > best[v as usize].0 {
            continue;
        }
        for l in &links[offsets[v as usize] as usize..offsets[v as usize + 1] as usize] {
            let nd = d + l.rest;
            if nd < best[l.other as usize].0 {
                best[l.other as usize] = (nd, best[v as usize].1);
                heap.push(Reverse((nd.to_bits(), l.other)));
            }
        }
    }
    (0..n).filter(|&v| !pinned[v] && best[v].1 != u32::MAX).map(|v| (v as u32, best[v].1, best[v].0)).collect()
}

/// Velocity modification against super-elasticity (Vassilev 2001), the part
/// for vertex i of spring (i, j): if the spring's predicted vector at the end
/// of the step, p = (x_j − x_i) + (v_j − v_i)·dt, is longer than (1+τ)L, the
/// relative velocity along p is reduced so that |p| becomes (1+τ)L exactly,
/// shared by inverse mass so momentum is kept. Calling it with (j, i) gives
/// j's part. Exact for one spring, so Gauss–Seidel passes over colour
/// classes converge without relaxation.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn velocity_modification(xi: DVec3, xj: DVec3, vi: DVec3, vj: DVec3, wi: f64, wj: f64, rest: f64, tau: f64, dt: f64) -> DVec3 {
    limit_length(xi, xj, vi, vj, wi, wj, (1.0 + tau) * rest, dt)
}

/// The tether form of [`velocity_modification`]: a tether already longer
/// than its limit (a body pushed the cloth away from its pin) is only kept
/// from lengthening further, not pulled back within one step, which would
/// fling the vertex through the body at (excess / dt).
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn tether_modification(xi: DVec3, xj: DVec3, vi: DVec3, vj: DVec3, wi: f64, wj: f64, rest: f64, tau: f64, dt: f64) -> DVec3 {
    limit_length(xi, xj, vi, vj, wi, wj, ((1.0 + tau) * rest).max((xj - xi).length()), dt)
}

/// The shared part: shorten the predicted vector of (i, j) to `limit`, i's share.
#[inline]
#[allow(clippy::too_many_arguments)]
fn limit_length(xi: DVec3, xj: DVec3, vi: DVec3, vj: DVec3, wi: f64, wj: f64, limit: f64, dt: f64) -> DVec3 {
    let w = wi + wj;
    let predicted = (xj - xi) + (vj - vi) * dt;
    let l2 = predicted.length_squared();
    if l2 <= limit * limit || w == 0.0 {
        return DVec3::ZERO;
    }
    let l = l2.sqrt();
    predicted * ((l - limit) / (l * dt) * wi / w)
}

/// Velocity response to a contact of normal n, for v relative to the
/// surface: when moving into it, the normal part is reflected by C_r and the
/// tangential part loses at most μ times the normal change (Coulomb), all of
/// it where that is more than it has (sticking).
#[inline]
pub fn collision_response(v: DVec3, n: DVec3, friction_coefficient: f64, resilience: f64) -> DVec3 {
    let vn = v.dot(n);
    if vn >= 0.0 {
        return v;
    }
    let tangential = v - n * vn;
    let normal_change = -(1.0 + resilience) * vn;
    let speed = tangential.length();
    let keep = if speed > friction_coefficient * normal_change { 1.0 - friction_coefficient * normal_change / speed } else { 0.0 };
    tangential * keep - n * (vn * resilience)
}
