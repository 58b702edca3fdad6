//! What the ground truth costs on a real-sized mesh body, on one core and on
//! every core (rayon), beside the cpu technique's own step: a benchmark, not
//! a test (timings are never asserted).

use super::{ensure_dir, write_file, ReportError};
use crate::collision::Contact;
use crate::geometry::TriMesh;
use crate::metrics;
use crate::model::Model;
use crate::runner::{self, NoObserver, RunOptions};
use crate::scene::{CollisionMethod, LoadedScene};
use glam::DVec3;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

pub struct TruthBenchOptions {
    /// Segments around the tessellated sphere body (rings = segments / 6):
    /// 200 gives 26,000 triangles.
    pub segments: u32,
    /// Square cloth side in vertices.
    pub cloth_side: u32,
    /// Steps run to drape the cloth before timing.
    pub settle_steps: u64,
    /// A scene (name or file) whose body and cloth to judge instead of the
    /// sphere (e.g. human-walk: the skinned body of the step).
    pub scene: Option<String>,
    pub out: PathBuf,
}

/// One row of truth-bench.csv (columns in field order; `speedup` is
/// one_thread_ms / all_threads_ms).
#[derive(Debug, Clone, serde::Serialize)]
pub struct TruthBenchRow {
    pub scene: String,
    pub triangles: usize,
    pub vertices: usize,
    pub threads: usize,
    /// Ground truth (detection truth + penetration) per step, one thread, ms.
    pub one_thread_ms: f64,
    pub all_threads_ms: f64,
    pub speedup: f64,
    /// The cpu technique's own step (image-space collision), median, ms.
    pub technique_ms: f64,
    /// Both thread counts judged the same.
    pub identical: bool,
    /// Making the judged body of a step (a moving body: skinning, BVH refit,
    /// pseudonormals; a static one: its pose), ms.
    pub body_pose_ms: f64,
}

fn scene_text(side: u32) -> String {
    let spacing = 0.8 / (side - 1) as f64;
    format!(
        r#"description = "a cloth dropped on a finely tessellated OBJ sphere (ground-truth benchmark)"
[simulation]
dt = 0.001
[collision]
method = "image"
friction_coefficient = 0.5
offset = 0.002
[[cloth]]
grid = [{side}, {side}]
spacing = {spacing}
origin = [-0.4, 0.62, 0.4]
v_axis = [0.0, 0.0, -1.0]
mass = 0.3
stretch = 80.0
shear = 30.0
bend = 3.0
damping = 0.003
[body]
kind = "obj"
path = "sphere.obj"
"#
    )
}

pub fn truth_bench(opts: &TruthBenchOptions, mut progress: impl FnMut(&str)) -> Result<TruthBenchRow, ReportError> {
    ensure_dir(&opts.out)?;
    let dir = opts.out.join("truth-bench-body");
    ensure_dir(&dir)?;
    let scene = match &opts.scene {
        Some(name) => LoadedScene::load(&crate::scene::resolve(name))?,
        None => {
            let mesh = TriMesh::sphere(DVec3::new(0.0, 0.3, 0.0), 0.25, (opts.segments / 6).max(2), opts.segments.max(3));
            let mut obj = String::new();
            for p in &mesh.positions {
                let _ = writeln!(obj, "v {} {} {}", p.x, p.y, p.z);
            }
            for t in &mesh.triangles {
                let _ = writeln!(obj, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
            }
            write_file(&dir.join("sphere.obj"), &obj)?;
            LoadedScene::from_text("truth-bench", &dir.join("scene.toml"), &scene_text(opts.cloth_side.max(2)))?
        }
    };
    let model = Model::build(&scene)?;
    // The body of the step the cloth reached (a moving body: its pose then).
    let t_end = opts.settle_steps as f64 * model.sim.dt;
    let body = model.body.at(t_end);
    let pose_start = Instant::now();
    let poses = 5;
    for k in 0..poses {
        std::hint::black_box(model.body.at(t_end + k as f64 * model.sim.dt));
    }
    let body_pose_ms = pose_start.elapsed().as_secs_f64() / poses as f64 * 1e3;
    progress(&format!("truth bench: {} triangles, {} vertices; draping for {} steps", body.mesh.triangles.len(), model.vertex_count(), opts.settle_steps));
    let mut tech = crate::registry::reference().make(&model, CollisionMethod::Image).map_err(|e| ReportError::Invalid(e.to_string()))?;
    let run = runner::run(&model, tech.as_mut(), &mut NoObserver, RunOptions::new(opts.settle_steps)).map_err(|e| ReportError::Invalid(e.to_string()))?;
    let x = &run.state.x;
    let v = &run.state.v;
    // Report every vertex within 5 mm of the body, as a method in contact would.
    let reported: Vec<Option<Contact>> = x
        .iter()
        .map(|p| body.query(*p).filter(|q| q.distance < 0.005).map(|q| Contact { normal: q.normal, target: *p, surface_velocity: DVec3::ZERO }))
        .collect();
    // Hints as a run keeps them: from the step before (here: this step's own
    // answer, computed once outside the timing).
    let mut warm = Vec::new();
    let _ = metrics::judge(&model, &body, x, &reported, x, v, &mut warm);
    let judge = || metrics::judge(&model, &body, x, &reported, x, v, &mut warm.clone());
    let time = |f: &dyn Fn() -> (metrics::DetectionTruth, (usize, f64))| {
        let reps = 5;
        let _ = f();
        let t0 = Instant::now();
        let mut last = None;
        for _ in 0..reps {
            last = Some(f());
        }
        (t0.elapsed().as_secs_f64() / reps as f64 * 1e3, last.unwrap())
    };
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().map_err(|e| ReportError::Invalid(e.to_string()))?;
    let (one_ms, one_result) = one.install(|| time(&judge));
    let (all_ms, all_result) = time(&judge);
    let row = TruthBenchRow {
        scene: scene.name.clone(),
        triangles: body.mesh.triangles.len(),
        vertices: model.vertex_count(),
        threads: rayon::current_num_threads(),
        one_thread_ms: one_ms,
        all_threads_ms: all_ms,
        speedup: one_ms / all_ms,
        technique_ms: run.summary.ms_per_iteration.median,
        identical: one_result == all_result,
        body_pose_ms,
    };
    let csv = super::csv_text("", |w| w.serialize(&row))?;
    write_file(&opts.out.join("truth-bench.csv"), &csv)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(row)
}
