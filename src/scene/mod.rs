//! Scene files: TOML descriptions of cloth pieces, pins, seams, body, motion
//! and simulation/collision settings.
//!
//! Parsing happens in two passes: serde gives the structure (unknown keys and
//! wrong types are reported with a line by `toml`), then [`Scene::validate`]
//! checks ranges and files, locating the offending key in the source text with
//! `toml_edit` so every message names file, line and field.

mod garment;
pub mod garmentcode_bodies;
mod pattern;
pub mod reference;
pub mod set;

pub use garment::{GarmentSpec, PanelMaterial, Sewing};
pub use pattern::{PatternSpec, WrapSpec};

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

/// The checks a setting passes wherever it comes from: the scene file
/// (`Scene::validate`) or an override on the command line or from a report
/// (`Overrides`). Each returns what was expected.
pub mod limits {
    pub fn dt(dt: f64) -> Result<(), String> {
        if dt.is_finite() && dt > 0.0 {
            Ok(())
        } else {
            Err(format!("expected a time step in seconds > 0, got {dt}"))
        }
    }
    pub fn steps(steps: u64) -> Result<(), String> {
        if steps >= 1 {
            Ok(())
        } else {
            Err("expected at least 1 step".into())
        }
    }
    pub fn velocity_passes(passes: u32) -> Result<(), String> {
        if passes <= 1000 {
            Ok(())
        } else {
            Err(format!("expected at most 1000 passes, got {passes}"))
        }
    }
    pub fn map_resolution(pixels: u32) -> Result<(), String> {
        if (8..=8192).contains(&pixels) {
            Ok(())
        } else {
            Err(format!("expected a map resolution in 8..=8192 pixels, got {pixels}"))
        }
    }
}

/// An override refused: the option that gave it and what was expected.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{option}: {message}")]
pub struct OverrideError {
    pub option: String,
    pub message: String,
}

/// Settings that replace the scene file's for one run: `run`'s options and
/// what the reports vary. `apply` checks each with the scene file's own
/// check (`limits`), so `run`, `bench`, `accuracy` and `stability` refuse a
/// value alike, naming the option.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// s (`--dt`).
    pub dt: Option<f64>,
    /// `--steps`.
    pub steps: Option<u64>,
    /// `--integrator`.
    pub integrator: Option<Integrator>,
    /// `--velocity-passes`.
    pub velocity_passes: Option<u32>,
    /// pixels (`--map-resolution`).
    pub map_resolution: Option<u32>,
    /// `--collision`.
    pub collision: Option<CollisionMethod>,
}

impl Overrides {
    /// Checks every given value, then sets them all; nothing is set when one is refused.
    pub fn apply(&self, scene: &mut Scene) -> Result<(), OverrideError> {
        let bad = |option: &'static str| move |message: String| OverrideError { option: option.into(), message };
        if let Some(dt) = self.dt {
            limits::dt(dt).map_err(bad("--dt"))?;
        }
        if let Some(n) = self.steps {
            limits::steps(n).map_err(bad("--steps"))?;
        }
        if let Some(p) = self.velocity_passes {
            limits::velocity_passes(p).map_err(bad("--velocity-passes"))?;
        }
        if let Some(r) = self.map_resolution {
            limits::map_resolution(r).map_err(bad("--map-resolution"))?;
        }
        let sim = &mut scene.simulation;
        sim.dt = self.dt.unwrap_or(sim.dt);
        sim.steps = self.steps.unwrap_or(sim.steps);
        sim.integrator = self.integrator.unwrap_or(sim.integrator);
        sim.velocity_passes = self.velocity_passes.unwrap_or(sim.velocity_passes);
        let col = &mut scene.collision;
        col.map_resolution = self.map_resolution.unwrap_or(col.map_resolution);
        col.method = self.collision.unwrap_or(col.method);
        Ok(())
    }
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
    /// A vertex faster than this (m/s) counts as a numerical blow-up.
    pub blowup_speed: f64,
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
            fit_dt: false,
            tau: 0.1,
            velocity_passes: 6,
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
    /// Cloth-cloth collisions (ray method only).
    pub self_collision: bool,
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

/// A scene with the text it was parsed from, so recordings can carry it.
#[derive(Debug, Clone)]
pub struct LoadedScene {
    pub name: String,
    pub path: PathBuf,
    pub text: String,
    pub scene: Scene,
}

impl LoadedScene {
    /// Reads and validates a scene file.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let text = Self::read(path)?;
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Self::from_text(&name, path, &text)
    }

    /// Reads a scene file with `settings` applied to its text, then validates
    /// the effective scene (a bad value gets the scene's own message, naming
    /// the field); the text it carries is the effective one.
    pub fn load_with(path: &Path, settings: &[set::Setting]) -> Result<Self, SceneError> {
        if settings.is_empty() {
            return Self::load(path);
        }
        let base = Self::read(path)?;
        let text =
            set::apply(&base, settings).map_err(|message| SceneError { file: path.display().to_string(), line: None, field: "(--set)".into(), message })?;
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Self::from_text(&name, path, &text)
    }

    fn read(path: &Path) -> Result<String, SceneError> {
        std::fs::read_to_string(path).map_err(|e| SceneError {
            file: path.display().to_string(),
            line: None,
            field: "(file)".into(),
            message: format!("cannot read scene file: {e}"),
        })
    }

    /// Parses scene text; `path` is used for messages and to resolve OBJ paths.
    pub fn from_text(name: &str, path: &Path, text: &str) -> Result<Self, SceneError> {
        let file = path.display().to_string();
        let mut scene: Scene = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of(text, s.start));
            SceneError { file: file.clone(), line, field: "(syntax)".into(), message: e.message().trim().to_string() }
        })?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        if scene.body.kind == BodyKind::Garmentcode {
            // Before the garments, which are placed by it.
            garmentcode_bodies::find(scene.body.garmentcode_name()).map_err(|message| SceneError {
                file: file.clone(),
                line: None,
                field: "body.name".into(),
                message,
            })?;
        }
        scene.expand_garments(&file, &base)?;
        let locator = Locator { file: &file, text, doc: toml_edit::ImDocument::parse(text.to_string()).ok() };
        scene.validate(&locator, &base)?;
        Ok(Self { name: name.to_string(), path: path.to_path_buf(), text: text.to_string(), scene })
    }

    /// Directory OBJ paths are resolved against.
    pub fn base_dir(&self) -> PathBuf {
        self.path.parent().map(Path::to_path_buf).unwrap_or_default()
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].bytes().filter(|&b| b == b'\n').count() + 1
}

/// Finds the line of a field in the source text.
struct Locator<'a> {
    file: &'a str,
    text: &'a str,
    doc: Option<toml_edit::ImDocument<String>>,
}

#[derive(Clone, Copy)]
enum Key<'a> {
    Name(&'a str),
    Index(usize),
}

impl Locator<'_> {
    fn line(&self, path: &[Key]) -> Option<usize> {
        let doc = self.doc.as_ref()?;
        let mut item: &toml_edit::Item = doc.as_item();
        let mut best = None;
        for key in path {
            let next = match *key {
                Key::Name(n) => item.get(n),
                Key::Index(i) => item.get(i),
            };
            match next {
                Some(n) => {
                    item = n;
                    let span = match n {
                        toml_edit::Item::Value(v) => v.span(),
                        toml_edit::Item::Table(t) => t.span(),
                        toml_edit::Item::ArrayOfTables(a) => a.span(),
                        toml_edit::Item::None => None,
                    };
                    if let Some(s) = span {
                        best = Some(line_of(self.text, s.start));
                    }
                }
                None => break,
            }
        }
        best
    }

    fn error(&self, path: &[Key], message: impl Into<String>) -> SceneError {
        let field = path
            .iter()
            .map(|k| match k {
                Key::Name(n) => format!(".{n}"),
                Key::Index(i) => format!("[{i}]"),
            })
            .collect::<String>()
            .trim_start_matches('.')
            .to_string();
        SceneError { file: self.file.to_string(), line: self.line(path), field, message: message.into() }
    }
}

fn finite3(v: [f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Scene {
    fn validate(&self, loc: &Locator, base: &Path) -> Result<(), SceneError> {
        self.validate_simulation(loc)?;
        self.validate_collision(loc)?;
        let corners = self.validate_cloths(loc, base)?;
        self.validate_seams(loc, &corners)?;
        self.validate_body(loc, base)?;
        let c = &self.collision;
        if c.self_collision && c.method != CollisionMethod::Rays {
            return Err(loc.error(&[Key::Name("collision"), Key::Name("self_collision")], "expected self_collision only with method = \"rays\""));
        }
        Ok(())
    }

    /// The description and `[simulation]`.
    fn validate_simulation(&self, loc: &Locator) -> Result<(), SceneError> {
        use Key::Name as N;
        let pos = |path: &[Key], v: f64, what: &str| positive(loc, path, v, what);
        let nonneg = |path: &[Key], v: f64, what: &str| non_negative(loc, path, v, what);
        let vec3 = |path: &[Key], v: [f64; 3]| finite_vec3(loc, path, v);
        let sim = &self.simulation;
        let s = N("simulation");
        if self.description.trim().is_empty() || self.description.contains('\n') {
            return Err(loc.error(&[N("description")], "expected a non-empty one-line description"));
        }
        limits::dt(sim.dt).map_err(|m| loc.error(&[s, N("dt")], m))?;
        limits::steps(sim.steps).map_err(|m| loc.error(&[s, N("steps")], m))?;
        vec3(&[s, N("gravity")], sim.gravity)?;
        nonneg(&[s, N("gravity_from")], sim.gravity_from, "a time in seconds")?;
        nonneg(&[s, N("sewing_damping")], sim.sewing_damping, "a damping rate in 1/s")?;
        pos(&[s, N("sewing_speed")], sim.sewing_speed, "a closing speed in m/s")?;
        nonneg(&[s, N("tau")], sim.tau, "the super-elasticity threshold tau")?;
        pos(&[s, N("blowup_speed")], sim.blowup_speed, "a blow-up speed in m/s")?;
        limits::velocity_passes(sim.velocity_passes).map_err(|m| loc.error(&[s, N("velocity_passes")], m))?;
        Ok(())
    }

    /// `[collision]`.
    fn validate_collision(&self, loc: &Locator) -> Result<(), SceneError> {
        use Key::Name as N;
        let pos = |path: &[Key], v: f64, what: &str| positive(loc, path, v, what);
        let nonneg = |path: &[Key], v: f64, what: &str| non_negative(loc, path, v, what);
        let c = N("collision");
        let col = &self.collision;
        if !(col.friction_coefficient.is_finite() && (0.0..=10.0).contains(&col.friction_coefficient)) {
            return Err(loc.error(&[c, N("friction_coefficient")], format!("expected a Coulomb coefficient in [0, 10], got {}", col.friction_coefficient)));
        }
        if !(col.resilience.is_finite() && (0.0..=1.0).contains(&col.resilience)) {
            return Err(loc.error(&[c, N("resilience")], format!("expected a coefficient in [0, 1], got {}", col.resilience)));
        }
        nonneg(&[c, N("offset")], col.offset, "an offset in metres")?;
        pos(&[c, N("ray_length")], col.ray_length, "a ray length in metres")?;
        limits::map_resolution(col.map_resolution).map_err(|m| loc.error(&[c, N("map_resolution")], m))?;
        Ok(())
    }

    /// Every `[[cloth]]` piece; for each, its outline's corner count where
    /// it is a pattern piece (the outline read once, here, for the seams' checks too).
    fn validate_cloths(&self, loc: &Locator, base: &Path) -> Result<Vec<Option<usize>>, SceneError> {
        use Key::{Index as I, Name as N};
        let pos = |path: &[Key], v: f64, what: &str| positive(loc, path, v, what);
        let nonneg = |path: &[Key], v: f64, what: &str| non_negative(loc, path, v, what);
        let vec3 = |path: &[Key], v: [f64; 3]| finite_vec3(loc, path, v);
        let mut corners = Vec::with_capacity(self.cloths.len());
        if self.cloths.is_empty() {
            return Err(loc.error(&[N("cloth")], "expected at least one [[cloth]] piece"));
        }
        for (ci, cl) in self.cloths.iter().enumerate() {
            let p = |k: &'static str| [N("cloth"), I(ci), N(k)];
            if let Some(pat) = &cl.pattern {
                corners.push(Some(self.validate_pattern(loc, base, ci, cl, pat)?));
            } else {
                corners.push(None);
                if cl.wrap.is_some() {
                    return Err(loc.error(&p("wrap"), "expected wrap only on a pattern piece ([cloth.pattern])"));
                }
                if cl.grid[0] < 2 || cl.grid[1] < 2 {
                    return Err(loc.error(&p("grid"), format!("expected a grid of at least 2x2 vertices, got {}x{}", cl.grid[0], cl.grid[1])));
                }
                if (cl.grid[0] as u64) * (cl.grid[1] as u64) > 16_777_216 {
                    return Err(loc.error(&p("grid"), "expected at most 2^24 vertices per piece"));
                }
                pos(&p("spacing"), cl.spacing, "a spacing in metres")?;
                pos(&p("mass"), cl.mass, "a mass in kg")?;
            }
            if !cl.is_pattern() && !(cl.stretch > 0.0) {
                return Err(loc.error(&p("stretch"), format!("expected a stretch stiffness in N/m > 0, got {}", cl.stretch)));
            }
            for key in ["stretch", "shear", "bend"] {
                let v = match key {
                    "stretch" => cl.stretch,
                    "shear" => cl.shear,
                    _ => cl.bend,
                };
                nonneg(&p(key), v, "a stiffness in N/m")?;
            }
            nonneg(&p("damping"), cl.damping, "a damping coefficient in N*s/m")?;
            vec3(&p("origin"), cl.origin)?;
            for key in ["u_axis", "v_axis"] {
                let a = if key == "u_axis" { cl.u_axis } else { cl.v_axis };
                let len = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                if !(len.is_finite() && len > 1e-9) {
                    return Err(loc.error(&p(key), format!("expected a non-zero finite direction, got {a:?}")));
                }
            }
            let (u, v) = (glam::DVec3::from(cl.u_axis).normalize(), glam::DVec3::from(cl.v_axis).normalize());
            if u.cross(v).length() < 1e-6 {
                return Err(loc.error(&p("v_axis"), "expected v_axis not parallel to u_axis"));
            }
            for (pi, pin) in cl.pins.iter().enumerate() {
                if pin[0] >= cl.grid[0] || pin[1] >= cl.grid[1] {
                    return Err(loc.error(
                        &[N("cloth"), I(ci), N("pins"), I(pi)],
                        format!("expected a pin inside the {}x{} grid, got {:?}", cl.grid[0], cl.grid[1], pin),
                    ));
                }
            }
            if self.cloths[..ci].iter().any(|o| !cl.name.is_empty() && o.name == cl.name) {
                return Err(loc.error(&p("name"), format!("expected unique cloth names, `{}` is used twice", cl.name)));
            }
        }
        Ok(corners)
    }

    /// Every `[[seam]]`: its sides name pieces, and edges or corners of them
    /// (`corners`: each pattern piece's outline corner count).
    fn validate_seams(&self, loc: &Locator, corners: &[Option<usize>]) -> Result<(), SceneError> {
        use Key::{Index as I, Name as N};
        let pos = |path: &[Key], v: f64, what: &str| positive(loc, path, v, what);
        for (si, seam) in self.seams.iter().enumerate() {
            let mut lens = [None::<u32>; 2];
            for (k, side) in [("a", &seam.a), ("b", &seam.b)] {
                let f = |name: &'static str| [N("seam"), I(si), N(k), N(name)];
                let Some((ci, cl)) = self.cloths.iter().enumerate().find(|(_, c)| c.name == side.cloth) else {
                    return Err(loc.error(&f("cloth"), format!("expected the name of a [[cloth]] piece, got `{}`", side.cloth)));
                };
                match (&cl.pattern, &side.edge, side.corners) {
                    (None, Some(e), None) => {
                        let Some(edge) = Edge::parse(e) else {
                            return Err(loc.error(&f("edge"), format!("expected a grid edge (i0, i_max, j0 or j_max) of `{}`, got `{e}`", cl.name)));
                        };
                        lens[(k == "b") as usize] = Some(match edge {
                            Edge::I0 | Edge::IMax => cl.grid[1],
                            Edge::J0 | Edge::JMax => cl.grid[0],
                        });
                    }
                    (None, _, _) => return Err(loc.error(&f("edge"), format!("expected `edge` = i0, i_max, j0 or j_max of grid piece `{}`", cl.name))),
                    (Some(pat), Some(e), None) => {
                        if !pat.edges.contains_key(e) {
                            let names: Vec<&str> = pat.edges.keys().map(String::as_str).collect();
                            return Err(
                                loc.error(&f("edge"), format!("expected one of the edges of pattern piece `{}` ({}), got `{e}`", cl.name, names.join(", ")))
                            );
                        }
                    }
                    (Some(_), None, Some(run)) => {
                        let corners = corners[ci].unwrap_or(0);
                        if run.iter().any(|&c| c >= corners) || run[0] == run[1] {
                            return Err(
                                loc.error(&f("corners"), format!("expected two different corners of `{}`'s {corners} (0..{corners}), got {run:?}", cl.name))
                            );
                        }
                    }
                    (Some(_), _, _) => {
                        return Err(loc.error(&[N("seam"), I(si), N(k)], format!("expected either `edge` (a name) or `corners` of pattern piece `{}`", cl.name)))
                    }
                }
            }
            if let [Some(a), Some(b)] = lens {
                if a != b && seam.match_vertices {
                    return Err(loc.error(&[N("seam"), I(si)], format!("expected edges of equal vertex count, got {a} and {b} (or match_vertices = false)")));
                }
            }
            if let Some(k) = seam.stiffness {
                pos(&[N("seam"), I(si), N("stiffness")], k, "a seam stiffness in N/m")?;
            }
            pos(&[N("seam"), I(si), N("tolerance")], seam.tolerance, "a seam tolerance in metres")?;
        }

        Ok(())
    }

    /// `[body]` and its keyframes.
    fn validate_body(&self, loc: &Locator, base: &Path) -> Result<(), SceneError> {
        use Key::Name as N;
        let pos = |path: &[Key], v: f64, what: &str| positive(loc, path, v, what);
        let vec3 = |path: &[Key], v: [f64; 3]| finite_vec3(loc, path, v);
        let b = N("body");
        let body = &self.body;
        vec3(&[b, N("center")], body.center)?;
        vec3(&[b, N("axis")], body.axis)?;
        vec3(&[b, N("translate")], body.translate)?;
        vec3(&[b, N("rotate")], body.rotate)?;
        match body.kind {
            BodyKind::Sphere | BodyKind::Capsule => pos(&[b, N("radius")], body.radius, "a radius in metres")?,
            BodyKind::Plane => {
                pos(&[b, N("size")], body.size, "a slab size in metres")?;
                if glam::DVec3::from(body.axis).length() < 1e-9 {
                    return Err(loc.error(&[b, N("axis")], "expected a non-zero plane normal"));
                }
            }
            BodyKind::Mannequin => pos(&[b, N("height")], body.height, "a height in metres")?,
            BodyKind::Obj => {
                pos(&[b, N("scale")], body.scale, "a scale")?;
                let Some(p) = &body.path else {
                    return Err(loc.error(&[b, N("path")], "expected the path of an OBJ file for kind = \"obj\""));
                };
                let full = base.join(p);
                if !full.is_file() {
                    return Err(loc.error(&[b, N("path")], format!("OBJ file {} does not exist", full.display())));
                }
            }
            BodyKind::Garmentcode => {
                garmentcode_bodies::find(body.garmentcode_name()).map_err(|e| loc.error(&[b, N("name")], e))?;
                if body.path.is_some() || body.scale != 1.0 {
                    return Err(
                        loc.error(&[b, N("path")], "expected no path or scale for kind = \"garmentcode\" (its bodies ship in bodies/garmentcode, in metres)")
                    );
                }
            }
            BodyKind::Human => self.validate_human(loc, base)?,
            BodyKind::None => {}
        }
        if body.name.is_some() && body.kind != BodyKind::Garmentcode {
            return Err(loc.error(&[b, N("name")], "expected kind = \"garmentcode\" for a body's name"));
        }
        if body.kind != BodyKind::Human && (body.motion.is_some() || !body.joint_angles.is_empty() || body.named_pose != "rest") {
            return Err(loc.error(&[b, N("kind")], "expected kind = \"human\" for named_pose, joint_angles or motion"));
        }
        if body.kind == BodyKind::Capsule && glam::DVec3::from(body.axis).length() < 1e-9 {
            return Err(loc.error(&[b, N("axis")], "expected a non-zero capsule axis"));
        }
        self.validate_keyframes(loc)
    }

    /// A human `[body]`: its directory, joint angles and motion.
    fn validate_human(&self, loc: &Locator, base: &Path) -> Result<(), SceneError> {
        use Key::Name as N;
        let pos = |path: &[Key], v: f64, what: &str| positive(loc, path, v, what);
        let b = N("body");
        let body = &self.body;
        pos(&[b, N("height")], body.height, "a height in metres")?;
        if let Some(p) = &body.path {
            let full = base.join(p);
            if !full.join("body.obj").is_file() {
                return Err(loc.error(&[b, N("path")], format!("expected a body directory holding body.obj, rig.json and poses.toml, got {}", full.display())));
            }
        }
        for (name, a) in &body.joint_angles {
            if !a.iter().all(|x| x.is_finite()) {
                return Err(loc.error(&[b, N("joint_angles"), N(name.as_str())], format!("expected finite angles in degrees, got {a:?}")));
            }
        }
        if let Some(m) = &body.motion {
            let k = |f: &'static str| [b, N("motion"), N(f)];
            let full = body.motion_path(base, &m.path);
            if !full.is_file() {
                return Err(loc.error(&k("path"), format!("BVH file {} does not exist (relative to the scene file or the body directory)", full.display())));
            }
            pos(&k("speed"), m.speed, "a playback speed")?;
            pos(&k("scale"), m.scale, "metres per unit of the file's positions")?;
            if !(m.start_frame.is_finite() && m.start_frame >= 0.0) {
                return Err(loc.error(&k("start_frame"), format!("expected a frame number >= 0, got {}", m.start_frame)));
            }
            if let Some(r) = &m.retarget {
                let full = body.motion_path(base, r);
                if !full.is_file() {
                    return Err(
                        loc.error(&k("retarget"), format!("joint map {} does not exist (relative to the scene file or the body directory)", full.display()))
                    );
                }
            }
        } else if body.ground {
            return Err(loc.error(&[b, N("ground")], "expected a [body.motion] to stand on the floor (ground = true)"));
        }
        Ok(())
    }

    /// `[[body.keyframe]]`: increasing times, finite placements.
    fn validate_keyframes(&self, loc: &Locator) -> Result<(), SceneError> {
        use Key::{Index as I, Name as N};
        let vec3 = |path: &[Key], v: [f64; 3]| finite_vec3(loc, path, v);
        let b = N("body");
        let body = &self.body;
        let mut last = f64::NEG_INFINITY;
        for (ki, key) in body.keyframes.iter().enumerate() {
            let p = |k: &'static str| [b, N("keyframe"), I(ki), N(k)];
            if !(key.time.is_finite() && key.time >= 0.0 && key.time > last) {
                return Err(loc.error(&p("time"), format!("expected keyframe times >= 0 and increasing, got {}", key.time)));
            }
            last = key.time;
            vec3(&p("translate"), key.translate)?;
            vec3(&p("rotate"), key.rotate)?;
            if key.pose.is_some() && body.kind != BodyKind::Mannequin {
                return Err(loc.error(&p("pose"), "expected joint angles only for kind = \"mannequin\""));
            }
        }
        if body.kind == BodyKind::None && !body.keyframes.is_empty() {
            return Err(loc.error(&[b, N("keyframe")], "expected no keyframes without a body"));
        }
        Ok(())
    }
}

fn positive(loc: &Locator, path: &[Key], v: f64, what: &str) -> Result<(), SceneError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(loc.error(path, format!("expected {what} > 0, got {v}")))
    }
}

fn non_negative(loc: &Locator, path: &[Key], v: f64, what: &str) -> Result<(), SceneError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(loc.error(path, format!("expected {what} >= 0, got {v}")))
    }
}

fn finite_vec3(loc: &Locator, path: &[Key], v: [f64; 3]) -> Result<(), SceneError> {
    if finite3(v) {
        Ok(())
    } else {
        Err(loc.error(path, format!("expected three finite numbers, got {v:?}")))
    }
}

/// Directory of the shipped scenes.
pub fn scenes_dir() -> PathBuf {
    project_root().join("scenes")
}

/// The project root: `CLOTHBENCH_ROOT`, else the working directory when it
/// holds `scenes/` (a binary carried to another machine), else the source tree.
pub fn project_root() -> PathBuf {
    if let Some(r) = std::env::var_os("CLOTHBENCH_ROOT") {
        return PathBuf::from(r);
    }
    if Path::new("scenes").is_dir() && Path::new("shaders").is_dir() {
        return std::env::current_dir().unwrap_or_default();
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Resolves a scene argument: a path to a file, or the name of a shipped scene.
pub fn resolve(arg: &str) -> PathBuf {
    let p = PathBuf::from(arg);
    if p.is_file() {
        return p;
    }
    let shipped = scenes_dir().join(format!("{arg}.toml"));
    if shipped.is_file() {
        shipped
    } else {
        p
    }
}

/// Shipped scenes as (name, description), sorted by name.
pub fn shipped() -> Vec<(String, Result<String, SceneError>)> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(scenes_dir()) {
        for e in rd.flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "toml") {
                let name = p.file_stem().unwrap().to_string_lossy().into_owned();
                out.push((name, LoadedScene::load(&p).map(|s| s.scene.description)));
            }
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}
