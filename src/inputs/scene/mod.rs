//! Scene files: TOML descriptions of cloth pieces, pins, seams, body, motion
//! and simulation/collision settings.
//!
//! Parsing happens in two passes: serde gives the structure (unknown keys and
//! wrong types are reported with a line by `toml`), then [`Scene::validate`]
//! checks ranges and files, locating the offending key in the source text with
//! `toml_edit` so every message names file, line and field.

mod garment;
pub mod garmentcode_bodies;
mod load;
mod locate;
mod overrides;
mod pattern;
pub mod reference;
pub mod set;
mod validate;

pub use garment::{GarmentSpec, PanelMaterial, Sewing, HOLD_LABELS};
pub use load::{project_root, resolve, scenes_dir, shipped, LoadedScene};
use locate::{Key, Locator};
pub use overrides::{limits, OverrideError, Overrides};
pub use pattern::{HeldEdge, PatternSpec, WrapSpec};

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A scene parse or validation error: file, line (when known), field, what was expected.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{file}{}: {field}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct SceneError {
    pub file: String,
    pub line: Option<usize>,
    /// Dotted path of the field, e.g. `cloth[0].mass`.
    pub field: String,
    pub message: String,
}

#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// One-line description, shown by `clothbench scenes`.
    pub description: String,
    #[serde(default)]
    pub simulation: Simulation,
    #[serde(default)]
    pub collision: CollisionSettings,
    #[serde(default, rename = "cloth")]
    pub cloths: Vec<ClothPiece>,
    #[serde(default, rename = "seam")]
    pub seams: Vec<Seam>,
    /// GarmentCode patterns, each made into pieces and seams on load (so a
    /// loaded scene holds none: its `cloth` and `seam` lists hold them).
    #[serde(default, rename = "garment", skip_serializing_if = "Vec::is_empty")]
    pub garments: Vec<GarmentSpec>,
    #[serde(default)]
    pub body: Body,
}

/// How a velocity-modification pass goes over the limited springs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum VelocityModification {
    /// Gauss–Seidel over colour classes (the paper's, exact per spring):
    /// each class corrects from what the classes before it left.
    #[default]
    #[value(name = "gauss_seidel")]
    GaussSeidel,
    /// Jacobi: every vertex gathers the corrections of all its limited
    /// springs from the pass's start and takes their mean, in one sweep a
    /// pass (a pass reaches one vertex further, so passes fit a tile with a
    /// halo of one vertex each: issue 45).
    Jacobi,
    /// Jacobi passes accelerated by Chebyshev's semi-iterative method
    /// (Wang 2015): after the first `CHEBYSHEV_DELAY` passes of a step,
    /// each pass's result is extrapolated from the iterate two passes back
    /// with weights from the spectral-radius estimate `CHEBYSHEV_RHO`
    /// (src/backends/cpu/chebyshev.rs). Plain Jacobi passes never hold a
    /// cloth that is in tension everywhere (moving-body); these do. The
    /// f64 reference only.
    #[value(name = "jacobi_chebyshev")]
    JacobiChebyshev,
}

impl VelocityModification {
    /// Whether its passes are Jacobi passes (every spring from the pass's start).
    pub fn is_jacobi(self) -> bool {
        matches!(self, VelocityModification::Jacobi | VelocityModification::JacobiChebyshev)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Forward (explicit) Euler, as Provot: x += v dt and v += a dt, both
    /// from the old state. Unstable for an undamped spring at any dt.
    #[value(name = "forward_euler")]
    ForwardEuler,
    /// Symplectic (semi-implicit) Euler: v += a dt, then x += v dt with the new v.
    #[value(name = "symplectic_euler")]
    SymplecticEuler,
    /// Leapfrog Verlet: v(t+dt/2) = v(t-dt/2) + a(t) dt, x(t+dt) = x(t) + v(t+dt/2) dt
    /// (symplectic Euler's recurrence after a half kick at the start).
    Verlet,
}

impl Integrator {
    pub const ALL: [Integrator; 3] = [Integrator::ForwardEuler, Integrator::SymplecticEuler, Integrator::Verlet];

    /// The name used in scenes, on the command line, in JSON and recordings.
    pub fn name(self) -> &'static str {
        match self {
            Self::ForwardEuler => "forward_euler",
            Self::SymplecticEuler => "symplectic_euler",
            Self::Verlet => "verlet",
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Simulation {
    /// Time step, s.
    pub dt: f64,
    pub steps: u64,
    pub integrator: Integrator,
    /// Gravity, m/s².
    pub gravity: [f64; 3],
    /// Simulated time (s) before which gravity is off: a garment's panels
    /// are sewn in zero gravity first (GarmentCode's `zero_gravity_steps`),
    /// then fall onto the body. 0: from the start. Steps whose middle lies
    /// before it have none (`Model::gravity_at_step`).
    #[serde(skip_serializing_if = "is_zero")]
    pub gravity_from: f64,
    /// An extra viscous damping rate (1/s) on every vertex while gravity is
    /// off (c = rate × m, before `gravity_from`): panels sewn in zero
    /// gravity creep together instead of slamming into each other, then fall
    /// with their own damping. 0: none.
    #[serde(skip_serializing_if = "is_zero")]
    pub sewing_damping: f64,
    /// The fastest an open seam may pull a vertex along its pull, m/s: a
    /// kick raises the vertex's speed along the seam's force to this at most
    /// (model::vertex_update::bounded_seam_force), so a seam across a wide
    /// gap creeps shut instead of throwing its small vertices at hundreds
    /// of m/s. Other forces are not bounded by it.
    #[serde(default = "default_sewing_speed")]
    pub sewing_speed: f64,
    /// How long held edges (a pattern piece's `held_edges`: GarmentCode's
    /// attachment of the edges it labels, a skirt's waist held at its height
    /// while it grips) are held where they start, s: GarmentCode's 400
    /// frames at 60 a second.
    #[serde(default = "default_hold_until", skip_serializing_if = "is_default_hold_until")]
    pub hold_until: f64,
    /// How stiffly: the angular frequency of each held vertex's spring to
    /// where it started along the hold's axis, 1/s (k = m ω², critically
    /// damped; it counts in the stability bound).
    #[serde(default = "default_hold_rate", skip_serializing_if = "is_default_hold_rate")]
    pub hold_rate: f64,
    /// A dt above the explicit stability bound of the assembled springs and
    /// seams is lowered to fit (to `model::DT_FIT_SHARE` of it, the steps
    /// raised to keep the simulated time; the run's summary says so) instead
    /// of warned about. Off by default (the stability reports run past the
    /// bound on purpose); `clothbench dress` turns it on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fit_dt: bool,
    /// Super-elasticity threshold τ: springs longer than (1+τ)L are limited.
    pub tau: f64,
    /// Gauss–Seidel passes of velocity modification, each over every
    /// stretch and shear spring in colour order (0 turns it off; a run stops
    /// early once every spring is within τ).
    pub velocity_passes: u32,
    /// How each pass goes: `gauss_seidel` (the paper's, class by class),
    /// `jacobi` (every vertex the mean of its springs' corrections from the
    /// pass's start; the cpu reference, t1, the CUDA techniques and t2's
    /// tile steps) or `jacobi_chebyshev` (Jacobi passes accelerated by
    /// Chebyshev's semi-iterative method; the cpu reference only).
    #[serde(default, skip_serializing_if = "is_gauss_seidel")]
    pub velocity_modification: VelocityModification,
    /// A vertex faster than this (m/s) counts as a numerical blow-up.
    pub blowup_speed: f64,
}

fn is_gauss_seidel(v: &VelocityModification) -> bool {
    *v == VelocityModification::GaussSeidel
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for Simulation {
    fn default() -> Self {
        Self {
            dt: 1e-3,
            steps: 1000,
            integrator: Integrator::SymplecticEuler,
            gravity: [0.0, -9.81, 0.0],
            gravity_from: 0.0,
            sewing_damping: 0.0,
            sewing_speed: default_sewing_speed(),
            hold_until: default_hold_until(),
            hold_rate: default_hold_rate(),
            fit_dt: false,
            tau: 0.1,
            velocity_passes: 6,
            velocity_modification: VelocityModification::GaussSeidel,
            blowup_speed: 200.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum CollisionMethod {
    /// Against the body's true geometry.
    Exact,
    /// Image space: front/back depth and normal maps.
    Image,
    /// Ray casting over BVHs, XYZW collision buffer.
    Rays,
}

impl CollisionMethod {
    pub fn name(self) -> &'static str {
        match self {
            Self::Exact => "exact",
            Self::Image => "image",
            Self::Rays => "rays",
        }
    }
}

/// A world axis the image method's cameras may look along.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum ViewAxis {
    X = 0,
    Y = 1,
    Z = 2,
}

/// When image space reports a vertex in contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ImageContactTest {
    /// The paper's test: the vertex's depth lies between the front and
    /// back surfaces at its pixel (inside the body).
    #[default]
    Inside,
    /// Also a vertex outside whose estimated distance to the nearer surface
    /// (the depth difference along the view axis times the normal's
    /// component along it) is under the collision offset, exact's test:
    /// cloth resting at the margin is in contact every step and feels its
    /// friction, instead of one step in many. The estimate is trusted to
    /// [`ImageContactTest::TRUSTED_OFFSETS`] offsets along the view axis, beyond
    /// which a surface seen nearly edge-on would report vertices far from it.
    WithinOffset,
}

impl ImageContactTest {
    /// How far along the view axis, in collision offsets, `WithinOffset` looks out of the body.
    pub const TRUSTED_OFFSETS: f64 = 1.5;

    /// The band (m, along the view axis) outside the body in which a
    /// vertex may be in contact, for collision offset `offset` (m).
    pub fn band(self, offset: f64) -> f64 {
        match self {
            ImageContactTest::Inside => 0.0,
            ImageContactTest::WithinOffset => Self::TRUSTED_OFFSETS * offset,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum RayLengthMode {
    /// Every ray has length `ray_length`.
    Fixed,
    /// `ray_length` plus the distance the vertex moves this step (|v| dt).
    Swept,
}

#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct CollisionSettings {
    pub method: CollisionMethod,
    /// Coulomb friction coefficient μ of the cloth on the body: a contact's
    /// tangential velocity change is at most μ times its normal one, so the
    /// friction a material shows does not depend on dt.
    pub friction_coefficient: f64,
    /// C_r: fraction of the normal velocity reflected on contact.
    pub resilience: f64,
    /// Distance (m) above the surface a colliding vertex is put back to.
    pub offset: f64,
    /// Side of the square depth/normal maps, pixels.
    pub map_resolution: u32,
    /// The axis the image method's cameras look along; absent: from the
    /// body (a plane's normal, else its box's thinnest axis, z on ties).
    /// Point them at the contacts: a surface seen edge-on is where image
    /// space misjudges.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub view_axis: Option<ViewAxis>,
    /// When the image method reports a contact: `inside` (the paper's
    /// test) or `within_offset` (exact's: within the offset of the surface).
    #[serde(skip_serializing_if = "is_inside")]
    pub image_contact: ImageContactTest,
    /// Ray length (m), 3 mm in the paper.
    pub ray_length: f64,
    pub ray_mode: RayLengthMode,
    /// Cloth-cloth collisions by the paper's rays (ray method only).
    pub self_collision: bool,
    /// Cloth-cloth contact that holds: `none`, or `proximity` (vertex-triangle
    /// and edge-edge pairs nearer than `self_thickness` pushed apart, what a
    /// step still carries through caught by a continuous test over the step;
    /// with any body collision method; on the cpu reference and t3, which
    /// does not yet undo crossings a step starts with).
    #[serde(skip_serializing_if = "is_no_self_contact")]
    pub self_contact: SelfContact,
    /// The cloth's thickness for `self_contact`, m: nearer pairs are pushed apart.
    #[serde(skip_serializing_if = "is_default_thickness")]
    pub self_thickness: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum SelfContact {
    /// None besides `self_collision`'s rays.
    #[default]
    None,
    /// Vertex-triangle and edge-edge proximity and a continuous test over the step.
    Proximity,
}

fn is_no_self_contact(s: &SelfContact) -> bool {
    *s == SelfContact::None
}

/// 4 mm: a few layers of fabric, under a garment's 1-2 cm edges.
pub const DEFAULT_SELF_THICKNESS: f64 = 0.004;

fn is_default_thickness(t: &f64) -> bool {
    *t == DEFAULT_SELF_THICKNESS
}

fn is_inside(t: &ImageContactTest) -> bool {
    *t == ImageContactTest::Inside
}

impl Default for CollisionSettings {
    fn default() -> Self {
        Self {
            method: CollisionMethod::Exact,
            friction_coefficient: 0.5,
            resilience: 0.0,
            offset: 0.002,
            map_resolution: 256,
            view_axis: None,
            image_contact: ImageContactTest::Inside,
            ray_length: 0.003,
            ray_mode: RayLengthMode::Fixed,
            self_collision: false,
            self_contact: SelfContact::None,
            self_thickness: DEFAULT_SELF_THICKNESS,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ClothPiece {
    #[serde(default)]
    pub name: String,
    /// Grid size [m, n] in vertices along the u and v axes (grid pieces only).
    #[serde(default)]
    pub grid: [u32; 2],
    /// Rest distance between neighbouring vertices, m (grid pieces only).
    #[serde(default)]
    pub spacing: f64,
    /// Position of vertex (0, 0), m; for a pattern piece placed flat, where
    /// the pattern's (0, 0) goes.
    #[serde(default)]
    pub origin: [f64; 3],
    /// Direction of increasing i (normalised on load); a flat pattern's x.
    /// The cloth normal is u_axis × v_axis: point it away from the body,
    /// since the second ray of the ray method is cast opposite it.
    #[serde(default = "default_u_axis")]
    pub u_axis: [f64; 3],
    /// Direction of increasing j (normalised on load); a flat pattern's y.
    #[serde(default = "default_v_axis")]
    pub v_axis: [f64; 3],
    /// Total mass of a grid piece, kg (a pattern piece's comes from its density).
    #[serde(default)]
    pub mass: f64,
    /// Stiffness of stretch springs, N/m (a pattern piece may give
    /// `pattern.stretch_modulus` instead).
    #[serde(default)]
    pub stretch: f64,
    /// Stiffness of shear springs, N/m (grid pieces; a pattern piece's
    /// triangle edges carry its shear).
    #[serde(default)]
    pub shear: f64,
    /// Stiffness of bend springs, N/m (or `pattern.bend_modulus`).
    #[serde(default)]
    pub bend: f64,
    /// Viscous damping c per vertex, N·s/m.
    #[serde(default)]
    pub damping: f64,
    /// Pinned vertices as [i, j] grid indices.
    #[serde(default)]
    pub pins: Vec<[u32; 2]>,
    /// A shaped piece from a sewing pattern, in place of `grid`.
    #[serde(default)]
    pub pattern: Option<PatternSpec>,
    /// Wrap the pattern piece round a cylinder instead of placing it flat.
    #[serde(default)]
    pub wrap: Option<WrapSpec>,
    /// The `[[garment]]` this piece is a panel of (its pattern file, as the
    /// scene names it): a garment's panel that starts inside the body or
    /// within the collision offset is moved out, where a hand-placed piece
    /// is refused (GarmentCode places waistbands 2.6 mm from its body).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub garment: Option<String>,
    /// A garment's panels (all of its garment together) lifted against
    /// gravity by the least that takes its seams' straight lines out of
    /// the body (`[[garment]] clear_seam_lines`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub clear_seam_lines: bool,
    /// A garment's panel rolled round the body before sewing: its vertical
    /// centre line where the panel faces it, else the limb behind it
    /// (`[[garment]] wrap_round_body`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub wrap_round_body: bool,
}

impl ClothPiece {
    pub fn is_pattern(&self) -> bool {
        self.pattern.is_some()
    }
}

fn default_u_axis() -> [f64; 3] {
    [1.0, 0.0, 0.0]
}
fn default_v_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Edge {
    /// i = 0, j running.
    I0,
    /// i = m-1, j running.
    IMax,
    /// j = 0, i running.
    J0,
    /// j = n-1, i running.
    JMax,
}

impl Edge {
    pub const NAMES: [(&'static str, Edge); 4] = [("i0", Edge::I0), ("i_max", Edge::IMax), ("j0", Edge::J0), ("j_max", Edge::JMax)];

    pub fn parse(name: &str) -> Option<Edge> {
        Self::NAMES.iter().find(|(n, _)| *n == name).map(|(_, e)| *e)
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SeamSide {
    /// Name of the cloth piece.
    pub cloth: String,
    /// A grid piece's edge (`i0`, `i_max`, `j0`, `j_max`), or the name of one
    /// of a pattern piece's `edges`.
    #[serde(default)]
    pub edge: Option<String>,
    /// A pattern piece's run given directly: [first corner, last corner].
    #[serde(default)]
    pub corners: Option<[usize; 2]>,
}

#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Seam {
    pub a: SeamSide,
    pub b: SeamSide,
    /// Pull per metre of gap, N/m. Absent: per unit of each pair's mass,
    /// `model::SEAM_STIFFNESS_PER_KG` x the two vertices' masses, so a seam
    /// closes at the same rate whatever the mesh.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness: Option<f64>,
    /// Gap (m) under which a seam pair closes and is held together.
    #[serde(default = "default_seam_tolerance")]
    pub tolerance: f64,
    /// Gap (m) under which a junction closes: a weld group of three or more
    /// vertices (where seams meet: a shoulder's front, back and sleeve),
    /// every two of its members that near. Absent: `tolerance`. Every
    /// member there is held by its own cloth's strain limit, so a junction
    /// stalls a few mm short of a pair's tolerance (GarmentCode's shirt on
    /// mean_all: 3-5 mm apart at both shoulders, at rest).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub junction_tolerance: Option<f64>,
    /// Pair the edges in opposite directions.
    #[serde(default)]
    pub reverse: bool,
    /// Give both sides the same number of vertices (pattern sides are
    /// resampled to match) and pair them one to one. `false`: each side
    /// keeps the vertices of its own edge length; the side with fewer pairs
    /// with the other in order (monotone in normalised arclength), and the
    /// other's vertices left over slide on their neighbours' partners'
    /// segment (model::SeamSlide).
    #[serde(default = "yes")]
    pub match_vertices: bool,
    /// Start sewn, as GarmentCode's mesher does: every pair collapsed into
    /// one point at the mean of its two positions before the first step,
    /// the cloth then relaxed into place (model::collapse). `false`: the
    /// seam pulls its gap shut (the paper's seaming forces).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub collapse: bool,
}

/// 5 m/s: a seam of a hand-placed skirt sewn under gravity closes round
/// the waist before the panels fall past it (0.31 m in 0.04 s on
/// human-mocap-walk; at 1 m/s it closed below the waist and 9 of its 20
/// pairs stayed open), two orders below the unbounded slam. In zero gravity
/// slower is not better: at 1 m/s the pencil dress (gc-dress) closed its
/// last pairs only at 2.3 s, after gravity came on (at 5 m/s: 0.20 s).
pub(crate) fn default_sewing_speed() -> f64 {
    5.0
}

fn default_hold_until() -> f64 {
    400.0 / 60.0
}

fn is_default_hold_until(v: &f64) -> bool {
    *v == default_hold_until()
}

fn default_hold_rate() -> f64 {
    300.0
}

fn is_default_hold_rate(v: &f64) -> bool {
    *v == default_hold_rate()
}

pub(crate) fn default_seam_tolerance() -> f64 {
    0.004
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum BodyKind {
    #[default]
    None,
    Plane,
    Sphere,
    Capsule,
    Mannequin,
    Obj,
    /// One of GarmentCode's own bodies (bodies/garmentcode), by `name`:
    /// a static mesh where GarmentCode's patterns are placed.
    Garmentcode,
    /// A rigged human: bodies/makehuman unless `path` names another body directory.
    Human,
}

/// Joint angles of the mannequin, degrees.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, Default, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Pose {
    /// [flexion (raise forward), abduction (raise sideways), internal rotation], degrees.
    pub left_shoulder: [f64; 3],
    pub right_shoulder: [f64; 3],
    /// Elbow flexion, degrees.
    pub left_elbow: f64,
    pub right_elbow: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Keyframe {
    /// Time of the key, s.
    pub time: f64,
    /// Rigid translation, m.
    #[serde(default)]
    pub translate: [f64; 3],
    /// Rigid rotation about the body's `center`, `[x, y, z]` degrees: about
    /// x, then y, then z, about the world's fixed axes (docs/guide/scenes.md, "Rotation angles").
    #[serde(default)]
    pub rotate: [f64; 3],
    /// Joint angles (mannequin only).
    #[serde(default)]
    pub pose: Option<Pose>,
}

#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Body {
    pub kind: BodyKind,
    /// Plane: a point on it. Sphere: centre. Capsule: first end. Mannequin: feet. m.
    pub center: [f64; 3],
    /// Plane: normal. Capsule: second end minus first (axis vector, m).
    pub axis: [f64; 3],
    /// Sphere/capsule radius, m.
    pub radius: f64,
    /// Plane: side of the finite slab used for maps and rays, m.
    pub size: f64,
    /// Mannequin or human height, m.
    pub height: f64,
    /// Mannequin joint angles when no keyframe sets them.
    pub pose: Pose,
    /// OBJ file, or a human's body directory (body.obj, rig.json,
    /// poses.toml), relative to the scene file.
    pub path: Option<PathBuf>,
    /// GarmentCode body (`kind = "garmentcode"`): which of bodies/garmentcode
    /// (default `mean_all`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// OBJ uniform scale.
    pub scale: f64,
    /// OBJ placement: translation (m) and rotation `[x, y, z]` degrees
    /// (about x, then y, then z, about the world's fixed axes).
    pub translate: [f64; 3],
    pub rotate: [f64; 3],
    /// Motion over time, linearly interpolated; empty = static body.
    #[serde(rename = "keyframe")]
    pub keyframes: Vec<Keyframe>,
    /// Human: a pose of the body's poses.toml (`rest`, `t_pose`, `arms_front`, ...).
    pub named_pose: String,
    /// Human: joint -> `[x, y, z]` degrees (about x, then y, then z, about
    /// the parent's fixed axes), in place of the named pose's rotation of that joint.
    pub joint_angles: std::collections::BTreeMap<String, [f64; 3]>,
    /// Human: a BVH motion driving the rig.
    pub motion: Option<BodyMotion>,
    /// Human with a motion: stand it on the floor (y = 0, where its feet
    /// are at rest), raised or lowered once so its lowest point over the
    /// clip touches it.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub ground: bool,
}

/// The shipped human body, relative to the project root.
pub const SHIPPED_BODY: &str = "bodies/makehuman";

impl Body {
    /// The GarmentCode body's name (`kind = "garmentcode"`).
    pub fn garmentcode_name(&self) -> &str {
        self.name.as_deref().unwrap_or(garmentcode_bodies::DEFAULT_NAME)
    }

    /// A human body's directory (`base`: the scene file's directory): its
    /// `path`, else the shipped body.
    pub fn directory(&self, base: &Path) -> PathBuf {
        self.path.as_ref().map_or_else(|| project_root().join(SHIPPED_BODY), |p| base.join(p))
    }

    /// A motion file's path: relative to the scene file, else to the body
    /// directory (so a recording's scene finds the body's own motions).
    pub fn motion_path(&self, base: &Path, file: &Path) -> PathBuf {
        let p = base.join(file);
        if p.is_file() {
            p
        } else {
            self.directory(base).join(file)
        }
    }
}

/// A BVH motion played on a human body.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BodyMotion {
    /// BVH file, relative to the scene file.
    pub path: PathBuf,
    /// Playback speed (1 = the file's frame time).
    #[serde(default = "one")]
    pub speed: f64,
    /// Frame shown at t = 0 (fractional frames interpolate).
    #[serde(default)]
    pub start_frame: f64,
    /// Play the motion as a cycle (after the last frame, the first).
    #[serde(default = "yes")]
    pub looped: bool,
    /// Metres per unit of the file's root positions, at the shipped body's
    /// height; with `retarget`, a factor on the map's leg-length ratio.
    #[serde(default = "one")]
    pub scale: f64,
    /// A joint map (TOML) retargeting a clip made for another skeleton onto
    /// the rig, relative to the scene file or the body directory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub retarget: Option<PathBuf>,
}

fn one() -> f64 {
    1.0
}
fn yes() -> bool {
    true
}

impl Default for Body {
    fn default() -> Self {
        Self {
            kind: BodyKind::None,
            center: [0.0; 3],
            axis: [0.0, 1.0, 0.0],
            radius: 0.1,
            size: 4.0,
            height: 1.75,
            pose: Pose::default(),
            path: None,
            name: None,
            scale: 1.0,
            translate: [0.0; 3],
            rotate: [0.0; 3],
            keyframes: Vec::new(),
            named_pose: "rest".into(),
            joint_angles: Default::default(),
            motion: None,
            ground: false,
        }
    }
}
