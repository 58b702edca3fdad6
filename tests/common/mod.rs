#![allow(dead_code)]
pub mod host_kernels;
pub mod limbs;
pub mod lockstep;
use clothbench::collision::Contacts;
use clothbench::model::{Model, State};
use clothbench::runner::{self, NoObserver, RunOptions, RunOutcome};
use clothbench::scene::{CollisionMethod, LoadedScene};
use clothbench::technique::{Control, Technique};
use std::path::PathBuf;
use std::sync::Arc;

/// The names of the shipped scenes (scenes/*.toml), sorted.
pub fn shipped() -> Vec<String> {
    let dir = std::path::PathBuf::from(clothbench::scene::scenes_dir());
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok()?.path().file_stem().map(|s| s.to_string_lossy().to_string()))
        .filter(|n| dir.join(format!("{n}.toml")).is_file())
        .collect();
    names.sort();
    names
}

pub fn scene_path(name: &str) -> PathBuf {
    clothbench::scene::scenes_dir().join(format!("{name}.toml"))
}

pub fn load(name: &str) -> LoadedScene {
    LoadedScene::load(&scene_path(name)).unwrap_or_else(|e| panic!("{e}"))
}

/// drop-sphere with springs a tenth as stiff: the cloth stretches past tau
/// on the sphere, so every velocity-modification pass matters.
pub fn soft_drop_sphere() -> LoadedScene {
    let mut loaded = load("drop-sphere");
    for c in &mut loaded.scene.cloths {
        c.stretch *= 0.1;
        c.shear *= 0.1;
    }
    loaded
}

pub fn from_text(text: &str) -> LoadedScene {
    LoadedScene::from_text("test", &PathBuf::from("test.toml"), text).unwrap_or_else(|e| panic!("{e}"))
}

/// A small cloth above `body` (the `[body]` table's lines).
pub fn scene_with_body(body: &str) -> String {
    format!(
        r#"description = "a small cloth above a body"
[simulation]
dt = 0.001
steps = 5
[[cloth]]
grid = [2, 2]
spacing = 0.1
origin = [0.0, 2.0, 0.0]
mass = 0.01
stretch = 1.0
shear = 1.0
bend = 1.0
[body]
{body}
"#
    )
}

pub fn run_scene(scene: &LoadedScene, method: CollisionMethod, steps: u64) -> (Model, RunOutcome) {
    let model = Model::build(scene).unwrap();
    let mut t = clothbench::make_technique("cpu", &model, method).unwrap();
    let out = runner::run(&model, t.as_mut(), &mut NoObserver, RunOptions::new(steps)).unwrap();
    (model, out)
}

/// Steps a technique by hand from a given state (no body).
pub fn steps_from(model: &Model, tech: &mut dyn Technique, mut s: State, steps: usize, mut each: impl FnMut(&State)) -> State {
    let mut next = s.clone();
    let mut contacts = Contacts::default();
    let body = model.body.is_present().then(|| Arc::new(model.body.at(0.0)));
    for _ in 0..steps {
        let control = Control { body: body.clone().map(Into::into), body_moved: false, body_velocity: None, record_rays: false, readback: true };
        clothbench::technique::step_from(tech, model, &s, &mut next, &control, &mut contacts).unwrap();
        std::mem::swap(&mut s, &mut next);
        each(&s);
    }
    s
}

/// Deterministic pseudo-random numbers in [-1, 1].
pub struct Lcg(pub u64);
impl Lcg {
    pub fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// A report CSV: its header and rows (`#` note lines skipped), read by the
/// csv crate; every row as long as the header.
pub fn csv_rows(path: &std::path::Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::ReaderBuilder::new().comment(Some(b'#')).from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows: Vec<Vec<String>> =
        r.records().map(|rec| rec.unwrap_or_else(|e| panic!("{}: {e}", path.display())).iter().map(str::to_string).collect()).collect();
    for row in &rows {
        assert_eq!(row.len(), header.len(), "{}: row {row:?} vs header {header:?}", path.display());
    }
    (header, rows)
}

/// One named column of a row.
pub fn col<'a>(header: &[String], row: &'a [String], name: &str) -> &'a str {
    &row[header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"))]
}

/// Says a test is skipped because what it needs is not here, and returns.
/// Where `CLOTHBENCH_REQUIRE_GPU=1` (scripts/gpu-run.sh sets it on the GPU
/// machine) a skip is a failure instead: there every GPU test must run.
pub fn skip(what: &str, why: impl std::fmt::Display) {
    if require_gpu() {
        panic!("CLOTHBENCH_REQUIRE_GPU=1, but {what} would be skipped: {why}");
    }
    eprintln!("SKIPPED ({what}): {why}");
}

/// Whether `CLOTHBENCH_REQUIRE_GPU=1`: every skip fails.
pub fn require_gpu() -> bool {
    std::env::var("CLOTHBENCH_REQUIRE_GPU").is_ok_and(|v| v == "1")
}

/// A GPU technique, or `None` where it is unavailable here (no driver
/// library, no device or adapter), after saying so: the tests that need it
/// then report themselves skipped. A technique that is available but fails
/// to build (an NVRTC error, a module that does not load, a failed
/// attribute query) fails the test: that is what the GPU run is for.
pub fn gpu_technique(name: &str, model: &Model, method: CollisionMethod) -> Option<Box<dyn Technique>> {
    match clothbench::make_technique(name, model, method) {
        Ok(t) => Some(t),
        Err(e) => {
            unavailable_or_panic(name, e);
            None
        }
    }
}

/// Skips (see `skip`) on `TechniqueError::Unavailable`, panics on any other error.
pub fn unavailable_or_panic(name: &str, e: clothbench::technique::TechniqueError) {
    match e {
        clothbench::technique::TechniqueError::Unavailable { .. } => skip(&format!("{name} unavailable"), e),
        other => panic!("{name} is available but failed to build: {other}"),
    }
}

/// The CLI binary: CLOTHBENCH_BIN on the GPU machine (carried beside the
/// test binaries), else the one cargo built.
pub fn clothbench_bin() -> String {
    std::env::var("CLOTHBENCH_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_clothbench").to_string())
}

/// Runs registry entry `name` on `scene` through the CLI with both
/// recordings, then replays the MCAP: the entry's own name must be what
/// `run --json` reports, what both recordings' descriptions hold and what
/// the replay reports (an ablation never passes for its parent). Skips
/// (see `skip`) where the entry is unavailable here (exit 4).
pub fn assert_identity_round_trip(name: &str, scene: &str) {
    use std::process::Command;
    let dir = std::env::temp_dir().join(format!("clothbench-identity-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (rrd, mcap) = (dir.join("run.rrd"), dir.join("run.mcap"));
    let out = Command::new(clothbench_bin())
        .args(["run", scene, "--technique", name, "--steps", "30", "--record-every", "10", "--json"])
        .args(["--rrd", rrd.to_str().unwrap(), "--mcap", mcap.to_str().unwrap()])
        .output()
        .unwrap();
    if out.status.code() == Some(4) {
        skip(&format!("{name} unavailable"), String::from_utf8_lossy(&out.stderr).trim());
        return;
    }
    assert!(out.status.success(), "run --technique {name}: {}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{name}: run --json: {e}"));
    assert_eq!(json["technique"], name, "run --json of {name}");
    for path in [&rrd, &mcap] {
        let rec = clothbench::record::reader::read(path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rec.description.technique, name, "{}'s description", path.display());
    }
    let replay = Command::new(clothbench_bin()).args(["replay", mcap.to_str().unwrap(), "--json"]).output().unwrap();
    let report: serde_json::Value =
        serde_json::from_slice(&replay.stdout).unwrap_or_else(|e| panic!("{name}: replay --json: {e}: {}", String::from_utf8_lossy(&replay.stderr)));
    assert_eq!(report["technique"], name, "replay of {name}'s recording");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A triangle mesh as OBJ text (1-based faces), for scenes with an OBJ body.
pub fn obj_text(mesh: &clothbench::geometry::TriMesh) -> String {
    let mut obj = String::new();
    for p in &mesh.positions {
        obj += &format!("v {} {} {}\n", p.x, p.y, p.z);
    }
    for t in &mesh.triangles {
        obj += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    obj
}

// kernels/host_check.cpp: t3's skinning of one body vertex (kernels/bvh/skin.cuh).
extern "C" {
    fn cb_skin_vertex(rest: *const f32, influences: *const u32, joints: *const f32, out: *mut f32);
}

/// A technique whose state is rounded to f32 after every step: the f64
/// reference so wrapped shows how far f32 rounding alone carries a whole
/// run from the reference (the chaos floor an f32 technique's whole run is
/// judged against: once contacts begin, one rounding flips a decision).
pub struct F32Rounded {
    pub inner: Box<dyn Technique>,
    state: State,
    contacts: Contacts,
    /// Whether the body too is rounded as a device skins it, and its last
    /// rounded positions (m).
    round_body: bool,
    body: Option<Vec<glam::DVec3>>,
}

impl F32Rounded {
    pub fn new(inner: Box<dyn Technique>) -> Self {
        Self { inner, state: State::default(), contacts: Contacts::default(), round_body: false, body: None }
    }

    /// Also the moving body as t3 has it on its device: a walking human
    /// skinned in f32 by t3's own skinning (kernels/bvh/skin.cuh), its
    /// velocity the f32 difference of two steps' positions over dt, as
    /// skin_body makes it (skinning differs from the f64 body by up to
    /// 2e-6 m, so by up to 2e-3 m/s at dt = 1 ms, where the state's rounding
    /// alone is 1e-7 m); another body's positions and velocities rounded to
    /// f32 (t3 uploads the host's).
    pub fn with_f32_body(inner: Box<dyn Technique>) -> Self {
        Self { round_body: true, ..Self::new(inner) }
    }

    fn rounded_control(&mut self, m: &Model, c: &Control) -> Control {
        let Some(pose) = c.body_pose().filter(|_| self.round_body && c.body_moved) else { return c.clone() };
        let mut pose = pose.clone();
        let round = |v: &[glam::DVec3]| -> Vec<glam::DVec3> { v.iter().map(|p| p.as_vec3().as_dvec3()).collect() };
        let velocity = match m.body.human.as_ref().filter(|_| !pose.joint_transforms.is_empty()) {
            Some(h) => {
                let joints = clothbench::body::skin::gpu_joint_matrices(&pose.joint_transforms);
                let influences = h.rig.gpu_influences();
                for (v, rest) in h.rest.positions.iter().enumerate() {
                    let (r, mut out) = ([rest.x as f32, rest.y as f32, rest.z as f32], [0f32; 3]);
                    // SAFETY: r and out hold 3 floats, influences 16 words for
                    // vertex v, joints 12 floats for each joint index they name.
                    unsafe { cb_skin_vertex(r.as_ptr(), influences[16 * v..].as_ptr(), joints.as_ptr(), out.as_mut_ptr()) };
                    pose.mesh.positions[v] = glam::Vec3::from(out).as_dvec3();
                }
                let inv_dt = (1.0 / m.sim.dt) as f32;
                let velocity = self.body.as_ref().map(|old| {
                    let vertices = pose.mesh.positions.iter().zip(old).map(|(a, b)| ((a.as_vec3() - b.as_vec3()) * inv_dt).as_dvec3()).collect();
                    Arc::new(clothbench::body::BodyVelocity { vertices, rigid: None })
                });
                self.body = Some(pose.mesh.positions.clone());
                velocity.or_else(|| c.body_velocity.clone())
            }
            None => {
                pose.mesh.positions = round(&pose.mesh.positions);
                c.body_velocity.as_ref().map(|v| Arc::new(clothbench::body::BodyVelocity { vertices: round(v), rigid: v.rigid }))
            }
        };
        Control { body: Some(pose.into()), body_velocity: velocity, ..c.clone() }
    }
}

impl Technique for F32Rounded {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn collision(&self) -> CollisionMethod {
        self.inner.collision()
    }
    fn device(&self) -> String {
        format!("{}, state rounded to f32 every step", self.inner.device())
    }
    fn stages(&self) -> Vec<clothbench::technique::PlannedStage> {
        self.inner.stages()
    }
    fn upload(&mut self, m: &Model, s: &State) -> Result<(), clothbench::technique::TechniqueError> {
        self.inner.upload(m, s)
    }
    fn step(&mut self, m: &Model, c: &Control) -> Result<(), clothbench::technique::TechniqueError> {
        let c = &self.rounded_control(m, c);
        self.inner.step(m, c)?;
        self.inner.download(m, &mut self.state, &mut self.contacts)?;
        for p in self.state.x.iter_mut().chain(self.state.v.iter_mut()) {
            *p = p.as_vec3().as_dvec3();
        }
        self.inner.upload(m, &self.state)
    }
    fn download(&mut self, m: &Model, s: &mut State, c: &mut Contacts) -> Result<(), clothbench::technique::TechniqueError> {
        self.inner.download(m, s, c)?;
        c.clone_from(&self.contacts);
        Ok(())
    }
    fn stage_times(&self) -> &clothbench::technique::StageTimes {
        self.inner.stage_times()
    }
}

/// Mean and worst distance between two runs' final positions, m.
pub fn distances(a: &State, b: &State) -> (f64, f64) {
    let d: Vec<f64> = a.x.iter().zip(&b.x).map(|(p, q)| (*p - *q).length()).collect();
    (d.iter().sum::<f64>() / d.len() as f64, d.iter().cloned().fold(0.0, f64::max))
}

/// The control of a model's first step: the body at its end, read back.
pub fn first_step_control(model: &Model) -> Control {
    Control {
        body: model.body.is_present().then(|| model.body.at(model.sim.dt).into()),
        body_moved: !model.body.is_static(),
        body_velocity: None,
        record_rays: false,
        readback: true,
    }
}

/// A `[[cloth]]` grid strip in the xy plane (u along x, v along y) with
/// the tests' usual light material, for seam scenes built from text.
pub fn grid_strip(name: &str, grid: [u32; 2], spacing: f64, origin: [f64; 3]) -> String {
    format!(
        "[[cloth]]\nname = \"{name}\"\ngrid = [{}, {}]\nspacing = {spacing}\norigin = [{}, {}, {}]\nu_axis = [1.0, 0.0, 0.0]\nv_axis = [0.0, 1.0, 0.0]\nmass = 0.05\nstretch = 40.0\nshear = 10.0\nbend = 0.5\ndamping = 0.0005\n",
        grid[0], grid[1], origin[0], origin[1], origin[2]
    )
}

/// The issue's case: a 24×24 sheet settles on a sphere (friction 0.8),
/// then the sphere slides 0.3 m sideways over 1.2 s.
/// The sliding sphere set up for image space as its README section says:
/// cameras looking down on the sheet (along y: the z cameras see the
/// sphere's top, where the sheet lies, edge-on) and contact within the
/// offset, as exact's, so the resting sheet feels friction every step.
pub fn sliding_sphere_for_image_space() -> String {
    SLIDING_SPHERE.replace("offset = 0.002\n", "offset = 0.002\nview_axis = \"y\"\nimage_contact = \"within_offset\"\n")
}

pub const SLIDING_SPHERE: &str = r#"description = "a sheet settles on a sphere, then the sphere slides 0.3 m sideways"
[simulation]
dt = 0.001
steps = 1700
[collision]
method = "exact"
friction_coefficient = 0.8
offset = 0.002
[[cloth]]
grid = [24, 24]
spacing = 0.015
origin = [-0.1725, 0.22, 0.1725]
u_axis = [1.0, 0.0, 0.0]
v_axis = [0.0, 0.0, -1.0]
mass = 0.1
stretch = 60.0
shear = 20.0
bend = 2.0
damping = 0.003
[body]
kind = "sphere"
radius = 0.2
[[body.keyframe]]
time = 0.5
translate = [0.0, 0.0, 0.0]
[[body.keyframe]]
time = 1.7
translate = [0.3, 0.0, 0.0]
"#;

/// A vertical 0.3 m square hanging in gravity, its top edge (edge 2)
/// held along y until 0.1 s; 0.2 s simulated.
pub const HELD_SHEET: &str = r#"description = "a sheet held by its top edge for 0.1 s"
[simulation]
dt = 0.0005
steps = 400
hold_until = 0.1
[[cloth]]
name = "sheet"
stretch = 40.0
bend = 0.2
damping = 0.0005
origin = [0.0, 1.0, 0.0]
u_axis = [1.0, 0.0, 0.0]
v_axis = [0.0, 1.0, 0.0]
[cloth.pattern]
outline = [[0.0, 0.0], [0.3, 0.0], [0.3, 0.3], [0.0, 0.3]]
edge_length = 0.03
density = 0.15
held_edges = [{ edge = 2, axis = [0.0, 1.0, 0.0] }]
"#;

/// Two ribbons crossed like an X, one held at its ends, the other dropped
/// 3 cm onto it: where they meet, no vertex of either is over the other's
/// middle for long, their edges cross each other's.
pub const CROSSED_RIBBONS: &str = r#"description = "two ribbons crossed like an X: one held, one dropped onto it"
[simulation]
dt = 0.001
steps = 600
[collision]
method = "exact"
self_contact = "proximity"
[[cloth]]
name = "held"
grid = [13, 2]
spacing = 0.02
origin = [-0.12, 0.2, -0.01]
u_axis = [1.0, 0.0, 0.0]
v_axis = [0.0, 0.0, 1.0]
mass = 0.02
stretch = 40.0
shear = 10.0
bend = 0.5
damping = 0.0005
pins = [[0, 0], [0, 1], [12, 0], [12, 1]]
[[cloth]]
name = "dropped"
grid = [2, 13]
spacing = 0.02
origin = [-0.01, 0.23, -0.12]
u_axis = [1.0, 0.0, 0.0]
v_axis = [0.0, 0.0, 1.0]
mass = 0.02
stretch = 40.0
shear = 10.0
bend = 0.5
damping = 0.0005
"#;

/// Two weightless 10x10 sheets 5 mm apart, one vertex of the upper one
/// pushed 6 mm through the lower (as a step the contact failed would leave
/// it), with proximity on: the model and its start.
pub fn poked_through() -> (Model, State) {
    let sheet = |name: &str, y: f64| {
        format!("[[cloth]]\nname = \"{name}\"\ngrid = [10, 10]\nspacing = 0.02\norigin = [0.0, {y}, 0.0]\nu_axis = [1.0, 0.0, 0.0]\nv_axis = [0.0, 0.0, 1.0]\nmass = 0.05\nstretch = 40.0\nshear = 10.0\nbend = 0.5\ndamping = 0.0005\n")
    };
    let text = format!(
        "description = \"poked through\"\n[simulation]\ndt = 0.001\nsteps = 300\ngravity = [0.0, 0.0, 0.0]\n[collision]\nself_contact = \"proximity\"\n{}{}",
        sheet("lower", 0.0),
        sheet("upper", 0.005)
    );
    let model = Model::build(&from_text(&text)).unwrap();
    let mut s = model.initial_state();
    let poked = model.pieces[1].first as usize + 5 * 10 + 5;
    s.x[poked].y = -0.006;
    (model, s)
}

/// Crossings (the judge's count) at the start and every 10 steps over `steps` of `tech` from `s`.
pub fn crossings_every_10(model: &Model, tech: &mut dyn Technique, s: State, steps: usize) -> Vec<(usize, usize)> {
    let mut count = clothbench::metrics::SelfIntersections::default();
    let (mut step, mut out) = (0, vec![(0, count.count(model, &s.x))]);
    steps_from(model, tech, s, steps, |s| {
        step += 1;
        if step % 10 == 0 {
            out.push((step, count.count(model, &s.x)));
        }
    });
    out
}

/// Garment-Pattern-Generator's four-gore skirt sewn round the walking
/// MakeHuman body (issue 45 item 5, as a new user would write it; its
/// runs: docs/results/nvidia-h100-80gb-hbm3/2026-12-24-10-walking-gore-skirt/),
/// image collision; paths from the repository's root (`from_text`).
pub const WALKING_GORE_SKIRT: &str = r#"description = "Garment-Pattern-Generator's four-gore skirt sewn round the walking MakeHuman body's hips (issue 45 item 5, as a new user would try it)"

[simulation]
dt = 0.0004
steps = 3000
integrator = "symplectic_euler"
gravity_from = 0.3

[collision]
method = "image"
friction_coefficient = 0.3
offset = 0.003
map_resolution = 256
ray_length = 0.004

[body]
kind = "human"

[body.motion]
path = "walk.bvh"
speed = 1.0

[[garment]]
garmentcode = "scenes/garmentcode/skirt_4_panels.json"
offset = [0.0, 1.13, 0.02]
stretch = 60.0
bend = 0.3
damping = 0.002
density = 0.15
edge_length = 0.02
seam_stiffness = 10.0
seam_tolerance = 0.004
"#;
