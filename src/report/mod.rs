//! Reports: time per iteration against cloth size (the paper's Fig. 2),
//! speed against error, and the stability suite, as CSV, SVG and markdown.
//! A technique that cannot run here is reported as skipped with its reason,
//! never as a number.

pub mod plot;
pub mod render;
pub mod truth_bench;

use crate::model::Model;
use crate::runner::{self, RunOptions};
use crate::scene::{CollisionMethod, Integrator, LoadedScene, RayLengthMode};
use crate::technique::{advance_from, Control, Stage};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    #[error("{0}")]
    Invalid(String),
}

fn io(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Io { path: path.display().to_string(), message: e.to_string() }
}

/// Writes a whole report file at once (nothing half-written).
pub fn write_file(path: &Path, text: &str) -> Result<(), ReportError> {
    crate::output::write_atomic(path, |w| std::io::Write::write_all(w, text.as_bytes())).map_err(|e| ReportError::Io { path: e.path, message: e.message })
}

fn ensure_dir(dir: &Path) -> Result<(), ReportError> {
    std::fs::create_dir_all(dir).map_err(|e| io(dir, format!("cannot create the output directory: {e}")))
}

/// A square cloth side for a report: at least 2, at most 4096 (a scene's
/// piece holds at most 2^24 vertices).
fn check_side(option: &str, side: u32) -> Result<(), ReportError> {
    if !(2..=4096).contains(&side) {
        return Err(ReportError::Invalid(format!("{option}: expected cloth sides in 2..=4096 vertices (at most 2^24 per piece), got {side}")));
    }
    Ok(())
}

/// A CSV report's text: `#` note lines, then a header and rows written by
/// the csv crate (RFC 4180 quoting, so any text, a device name or an error
/// message, comes back as written).
pub(crate) fn csv_text(notes: &str, rows: impl FnOnce(&mut csv::Writer<Vec<u8>>) -> csv::Result<()>) -> Result<String, ReportError> {
    let mut w = csv::WriterBuilder::new().from_writer(notes.as_bytes().to_vec());
    rows(&mut w).map_err(|e| ReportError::Invalid(format!("CSV: {e}")))?;
    let bytes = w.into_inner().map_err(|e| ReportError::Invalid(format!("CSV: {e}")))?;
    String::from_utf8(bytes).map_err(|e| ReportError::Invalid(format!("CSV: {e}")))
}

/// `fmt` for serde rows: an empty field for none or a non-finite value.
fn sci<S: serde::Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&fmt(*v))
}

fn fmt(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.6e}"),
        _ => String::new(),
    }
}

/// The scene with its first cloth piece resampled to n×n vertices over the
/// same extent; stiffness and damping scale with the vertex mass so the
/// per-vertex dynamics (and the stability bound) stay the same.
pub fn resized(scene: &LoadedScene, n: u32) -> LoadedScene {
    let mut s = scene.clone();
    let cl = &mut s.scene.cloths[0];
    let (m0, n0) = (cl.grid[0], cl.grid[1]);
    let extent = (m0 - 1) as f64 * cl.spacing;
    let ratio = (m0 as f64 * n0 as f64) / (n as f64 * n as f64);
    cl.spacing = extent / (n - 1) as f64;
    cl.grid = [n, n];
    cl.stretch *= ratio;
    cl.shear *= ratio;
    cl.bend *= ratio;
    cl.damping *= ratio;
    let map = |i: u32, g: u32| ((i as f64 / (g - 1) as f64) * (n - 1) as f64).round() as u32;
    cl.pins = cl.pins.iter().map(|p| [map(p[0], m0), map(p[1], n0)]).collect();
    s.scene.seams.clear();
    s.scene.cloths.truncate(1);
    s.name = format!("{}-{n}x{n}", scene.name);
    s
}

/// A technique's spec from the registry, as a report error.
fn spec(name: &str) -> Result<&'static crate::registry::TechniqueSpec, ReportError> {
    crate::registry::find(name).map_err(|e| ReportError::Invalid(e.to_string()))
}

// ---------------------------------------------------------------- bench ----

pub struct BenchOptions {
    pub scene: String,
    pub techniques: Vec<String>,
    pub sizes: Vec<u32>,
    pub iters: u64,
    pub warmup: u64,
    pub out: PathBuf,
    /// Compare with the cpu reference up to this cloth side (cost grows fast).
    pub error_max_side: u32,
    /// Host techniques (the f64 reference) are timed up to this side only:
    /// above it a step takes seconds; its rows say so.
    pub host_max_side: u32,
    /// The maps' resolution instead of the scene's (the hand-off's cost
    /// grows with it), pixels.
    pub map_resolution: Option<u32>,
}

#[derive(Debug, Clone)]
pub struct BenchRow {
    pub technique: String,
    pub device: String,
    pub side: u32,
    pub vertices: usize,
    pub median_ms: Option<f64>,
    pub p10_ms: Option<f64>,
    pub p90_ms: Option<f64>,
    pub stage_ms: Vec<(Stage, f64)>,
    pub max_dev_vs_cpu_m: Option<f64>,
    /// Steps per timed batch (at least --iters / 10 and MIN_SAMPLE_S long).
    pub batch_steps: u64,
    /// Host time encoding + submitting one batched step (GPU techniques), us.
    pub host_encode_us: Option<f64>,
    /// Bytes one step must move on a GPU (bytes_per_vertex_step x vertices).
    pub bytes_per_step: f64,
    /// Bytes any step must move at least (physical_bytes_per_vertex_step x vertices).
    pub physical_bytes_per_step: f64,
    pub skipped: Option<String>,
}

/// The physical floor's bytes per vertex and step, whatever the kernels:
/// x and v read once and written once (16 bytes each as vec4, f32), plus,
/// with a body in image space, the texels of its maps a vertex reads (two
/// depths and a normal, 4 bytes each). A regular grid needs no per-spring
/// data (a stencil), so none is counted. Issue 17's whole-step kernel aims
/// at this floor; the kernels' own traffic (`bytes_per_vertex_step` of each
/// technique) is the other floor the bench states.
pub fn physical_bytes_per_vertex_step(model: &Model) -> f64 {
    let state = 4.0 * 16.0;
    let maps = if model.body.is_present() { 3.0 * 4.0 } else { 0.0 };
    state + maps
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// Shortest wall time of one timed batch in `bench`, s.
const MIN_SAMPLE_S: f64 = 0.02;
/// Steps from the initial state after which `bench` compares a technique
/// with the cpu reference (max_dev_vs_cpu_m).
pub const ERROR_STEPS: u64 = 200;

pub fn bench(opts: &BenchOptions, mut progress: impl FnMut(&str)) -> Result<Vec<BenchRow>, ReportError> {
    // A misspelt name is bad input, refused before any work (one that cannot
    // run here is a skipped row).
    for t in &opts.techniques {
        spec(t)?;
    }
    if let Some(r) = opts.map_resolution {
        if !(8..=8192).contains(&r) {
            return Err(ReportError::Invalid(format!("--map-resolution: expected 8..=8192 pixels, got {r}")));
        }
    }
    ensure_dir(&opts.out)?;
    let mut base = LoadedScene::load(&crate::scene::resolve(&opts.scene))?;
    if let Some(r) = opts.map_resolution {
        base.scene.collision.map_resolution = r;
    }
    let mut rows = Vec::new();
    for t in &opts.techniques {
        for &side in &opts.sizes {
            check_side("--sizes", side)?;
            let scene = resized(&base, side);
            let model = Model::build(&scene)?;
            let spec = spec(t)?;
            let method = spec.collision_for(scene.scene.collision.method);
            let bytes_per_step = spec.bytes_per_vertex_step.map_or(0.0, |f| f(&model)) * model.vertex_count() as f64;
            // Device rows only: the host reference is not bound by device memory.
            let physical_bytes_per_step = if spec.state_on_device { physical_bytes_per_vertex_step(&model) * model.vertex_count() as f64 } else { 0.0 };
            progress(&format!("bench {t} {side}x{side}"));
            let made = if !spec.state_on_device && side > opts.host_max_side {
                Err(format!("{t} runs on the host: timed up to --host-max-side {}", opts.host_max_side))
            } else {
                spec.make(&model, method).map_err(|e| e.to_string())
            };
            let mut tech = match made {
                Ok(x) => x,
                Err(e) => {
                    rows.push(BenchRow {
                        technique: t.clone(),
                        device: String::new(),
                        side,
                        vertices: model.vertex_count(),
                        median_ms: None,
                        p10_ms: None,
                        p90_ms: None,
                        stage_ms: Vec::new(),
                        max_dev_vs_cpu_m: None,
                        host_encode_us: None,
                        batch_steps: 0,
                        bytes_per_step,
                        physical_bytes_per_step,
                        skipped: Some(e),
                    });
                    continue;
                }
            };
            let body = model.body.is_present().then(|| Arc::new(model.body.at(0.0)));
            let quiet = Control { body: body.clone(), body_moved: !model.body.is_static(), body_velocity: None, record_rays: false, readback: false };
            let invalid = |e: crate::technique::TechniqueError| ReportError::Invalid(e.to_string());
            let mut state = model.initial_state();
            tech.upload(&model, &state).map_err(invalid)?;
            tech.advance(&model, opts.warmup.max(1), &quiet).map_err(invalid)?;
            tech.finish().map_err(invalid)?;
            let samples = opts.iters.clamp(1, 10);
            // A first batch (not counted) estimates the time per step.
            let probe = (opts.iters / samples).max(1);
            let probe_start = Instant::now();
            tech.advance(&model, probe, &quiet).map_err(invalid)?;
            tech.finish().map_err(invalid)?;
            let warm_per_step = probe_start.elapsed().as_secs_f64() / probe as f64;
            // Host encode time so far is the warm-up's: not counted.
            tech.take_host_encode_time();
            // Each sample ends by waiting for the device: a batch lasts at
            // least MIN_SAMPLE_S so that wait (tens of us) does not count
            // as time per iteration at small sizes.
            let batch = (opts.iters / samples).max(1).max((MIN_SAMPLE_S / warm_per_step.max(1e-9)).ceil().min(1e5) as u64);
            let mut per_iter = Vec::new();
            for _ in 0..samples {
                let t0 = Instant::now();
                tech.advance(&model, batch, &quiet).map_err(invalid)?;
                tech.finish().map_err(invalid)?;
                per_iter.push(t0.elapsed().as_secs_f64() * 1e3 / batch as f64);
            }
            per_iter.sort_by(f64::total_cmp);
            let host_encode_us = tech.take_host_encode_time().filter(|e| e.1 > 0).map(|(s, n)| s / n as f64 * 1e6);
            // One checked step for per-stage times and the state.
            let loud = Control { readback: true, ..quiet.clone() };
            tech.step(&model, &loud).map_err(invalid)?;
            tech.download(&model, &mut state, &mut Default::default()).map_err(invalid)?;
            let stage_ms = tech.stage_times().0.iter().map(|(s, v)| (*s, v * 1e3)).collect();
            let max_dev = if spec.reference {
                Some(0.0)
            } else if side <= opts.error_max_side {
                // A fixed number of steps from the initial state, so the figure
                // does not depend on how many steps the timing took.
                let mut own = model.initial_state();
                advance_from(tech.as_mut(), &model, &mut own, ERROR_STEPS, &loud).map_err(invalid)?;
                let mut cpu = crate::registry::reference().make(&model, method).map_err(invalid)?;
                let mut s = model.initial_state();
                advance_from(cpu.as_mut(), &model, &mut s, ERROR_STEPS, &loud).map_err(invalid)?;
                Some(s.x.iter().zip(&own.x).map(|(a, b)| (*a - *b).length()).fold(0.0, f64::max))
            } else {
                None
            };
            rows.push(BenchRow {
                technique: t.clone(),
                device: tech.device(),
                side,
                vertices: model.vertex_count(),
                median_ms: Some(percentile(&per_iter, 0.5)),
                p10_ms: Some(percentile(&per_iter, 0.1)),
                p90_ms: Some(percentile(&per_iter, 0.9)),
                stage_ms,
                max_dev_vs_cpu_m: max_dev,
                host_encode_us,
                batch_steps: batch,
                bytes_per_step,
                physical_bytes_per_step,
                skipped: None,
            });
        }
    }
    // The card's own streaming bandwidth, for a floor measured rather than
    // taken from a data sheet (GPU techniques only).
    let on_wgpu = |r: &BenchRow| crate::registry::find(&r.technique).is_ok_and(|s| s.device != crate::gpu::DeviceNeeds::Host);
    let bandwidth = rows.iter().any(|r| on_wgpu(r) && r.skipped.is_none()).then(|| {
        progress("bench: stream-copy bandwidth");
        crate::gpu::GpuContext::shared().and_then(|g| g.stream_bandwidth()).map_err(|e| e.to_string())
    });
    write_bench(opts, &base, &rows, bandwidth.as_ref())?;
    Ok(rows)
}

fn write_bench(
    opts: &BenchOptions,
    base: &LoadedScene,
    rows: &[BenchRow],
    bandwidth: Option<&Result<crate::gpu::StreamBandwidth, String>>,
) -> Result<(), ReportError> {
    let measured = bandwidth.and_then(|b| b.as_ref().ok()).map(|b| b.bytes_per_s);
    // Floor for GPU rows: bytes per step over the measured streaming bandwidth.
    let floor_ms = |r: &BenchRow| if r.bytes_per_step > 0.0 { measured.map(|bw| r.bytes_per_step / bw * 1e3) } else { None };
    let physical_floor_ms = |r: &BenchRow| if r.physical_bytes_per_step > 0.0 { measured.map(|bw| r.physical_bytes_per_step / bw * 1e3) } else { None };
    let stages: Vec<Stage> = {
        let mut v: Vec<Stage> = rows.iter().flat_map(|r| r.stage_ms.iter().map(|s| s.0)).collect();
        v.sort();
        v.dedup();
        v
    };
    let mut csv = String::new();
    let big = resized(base, *opts.sizes.iter().max().unwrap_or(&32));
    if let Ok(m) = Model::build(&big) {
        let _ = writeln!(
            csv,
            "# scene {} ; iterations {} after {} warm-up ; time per iteration: median over min(iterations, 10) batches of steps with no readback, each at least iterations/10 steps and about {} ms long (batch_steps); max_dev_vs_cpu_m after {} steps from the initial state, the cpu reference with its own maps",
            opts.scene, opts.iters, opts.warmup, MIN_SAMPLE_S * 1e3, ERROR_STEPS
        );
        // Each device technique's traffic model, from the registry.
        for spec in opts.techniques.iter().filter_map(|t| crate::registry::find(t).ok()) {
            let Some(per_vertex) = spec.bytes_per_vertex_step else { continue };
            let bytes = per_vertex(&m) * m.vertex_count() as f64;
            let _ = writeln!(
                csv,
                "# bandwidth floor of {}: about {:.0} bytes per vertex per step ({} velocity-modification passes; every buffer a kernel touches, once per kernel); at {} vertices that is {:.3e} bytes per step, e.g. {:.3} ms at 3.35 TB/s (H100 SXM data sheet) or {:.3} ms at 4.8 TB/s (H200)",
                spec.name,
                per_vertex(&m),
                m.sim.velocity_passes,
                m.vertex_count(),
                bytes,
                bytes / 3.35e12 * 1e3,
                bytes / 4.8e12 * 1e3
            );
        }
        let physical = physical_bytes_per_vertex_step(&m);
        let _ = writeln!(
            csv,
            "# physical floor (every device technique): {physical:.0} bytes per vertex per step (x and v read and written once as f32 vec4{}); physical_floor_ms and times_physical_floor use it",
            if m.body.is_present() { ", plus two depth texels and a normal texel" } else { "" }
        );
    }
    match bandwidth {
        Some(Ok(b)) => {
            let _ = writeln!(csv, "# measured stream-copy bandwidth on this GPU: {:.1} GB/s (read + write, {} MiB buffers, shaders/stream_copy.wgsl); floor_ms = bytes per step / that bandwidth", b.bytes_per_s / 1e9, b.buffer_bytes >> 20);
        }
        Some(Err(e)) => {
            let _ = writeln!(csv, "# stream-copy bandwidth not measured: {e}");
        }
        None => {}
    }
    // Fixed columns, then one per stage any row timed (so no serde struct).
    let mut header: Vec<String> =
        "technique,device,side,vertices,median_ms,p10_ms,p90_ms,vertices_per_s,max_dev_vs_cpu_m,floor_ms,times_floor,physical_floor_ms,times_physical_floor,host_encode_us,batch_steps"
            .split(',')
            .map(str::to_string)
            .collect();
    header.extend(stages.iter().map(|s| format!("stage_{s}_ms")));
    header.push("skipped".into());
    let csv = csv_text(&csv, |w| {
        w.write_record(&header)?;
        for r in rows {
            let vps = r.median_ms.map(|m| r.vertices as f64 / (m * 1e-3));
            let mut record = vec![
                r.technique.clone(),
                r.device.clone(),
                r.side.to_string(),
                r.vertices.to_string(),
                fmt(r.median_ms),
                fmt(r.p10_ms),
                fmt(r.p90_ms),
                fmt(vps),
                fmt(r.max_dev_vs_cpu_m),
                fmt(floor_ms(r)),
                fmt(floor_ms(r).zip(r.median_ms).map(|(f, m)| m / f)),
                fmt(physical_floor_ms(r)),
                fmt(physical_floor_ms(r).zip(r.median_ms).map(|(f, m)| m / f)),
                fmt(r.host_encode_us),
                r.batch_steps.to_string(),
            ];
            record.extend(stages.iter().map(|s| fmt(r.stage_ms.iter().find(|x| x.0 == *s).map(|x| x.1))));
            record.push(r.skipped.clone().unwrap_or_default());
            w.write_record(&record)?;
        }
        Ok(())
    })?;
    write_file(&opts.out.join("bench.csv"), &csv)?;
    let devices: Vec<String> = {
        let mut d: Vec<String> = rows.iter().filter(|r| r.skipped.is_none()).map(|r| format!("{}: {}", r.technique, r.device)).collect();
        d.dedup();
        d
    };
    let series: Vec<plot::Series> = opts
        .techniques
        .iter()
        .map(|t| plot::Series {
            name: t.clone(),
            points: rows.iter().filter(|r| &r.technique == t).filter_map(|r| r.median_ms.map(|m| (r.vertices as f64, m))).collect(),
            lines: true,
        })
        .collect();
    let title = format!(
        "time per iteration, {} ({})",
        opts.scene,
        devices.iter().map(|d| d.split(',').next().unwrap_or("").to_string()).collect::<Vec<_>>().join("; ")
    );
    write_file(&opts.out.join("bench.svg"), &plot::loglog(&title, "cloth vertices", "ms per iteration (median)", &series))?;
    let mut md = format!("# Time per iteration: {}\n\n{}\n\n", opts.scene, devices.join("  \n"));
    if let Some(bw) = measured {
        let _ = writeln!(
            md,
            "Two floors over the card's measured stream-copy bandwidth ({:.1} GB/s): the kernels' own (every buffer each kernel touches) and the physical one (x and v read and written once per step, plus the map texels).\n",
            bw / 1e9
        );
    }
    md.push_str(
        "| technique | side | vertices | median ms | p10–p90 ms | vertices/s | max dev vs cpu (m) | x kernels' floor | x physical floor | host encode us/step |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        match (&r.skipped, r.median_ms) {
            (Some(why), _) => {
                let _ = writeln!(md, "| {} | {} | {} | skipped: {} | | | | | | |", r.technique, r.side, r.vertices, why);
            }
            (None, Some(m)) => {
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {:.4} | {:.4}–{:.4} | {:.3e} | {} | {} | {} | {} |",
                    r.technique,
                    r.side,
                    r.vertices,
                    m,
                    r.p10_ms.unwrap(),
                    r.p90_ms.unwrap(),
                    r.vertices as f64 / (m * 1e-3),
                    r.max_dev_vs_cpu_m.map_or("not computed".into(), |d| format!("{d:.2e}")),
                    floor_ms(r).map_or(String::new(), |f| format!("{:.1}", m / f)),
                    physical_floor_ms(r).map_or(String::new(), |f| format!("{:.1}", m / f)),
                    r.host_encode_us.map_or(String::new(), |e| format!("{e:.1}"))
                );
            }
            _ => {}
        }
    }
    write_file(&opts.out.join("bench.md"), &md)
}

// ------------------------------------------------------------- accuracy ----

pub struct AccuracyOptions {
    pub scenes: Vec<String>,
    pub techniques: Vec<String>,
    pub dts: Vec<f64>,
    pub map_resolutions: Vec<u32>,
    /// Ray lengths the ray method is swept over, m (each fixed and swept).
    pub ray_lengths: Vec<f64>,
    /// Simulated duration of every run, s.
    pub duration: f64,
    /// Reference dt = smallest dt / this.
    pub reference_factor: f64,
    pub out: PathBuf,
}

#[derive(Debug, Clone)]
/// One row of accuracy.csv (columns in field order).
#[derive(serde::Serialize)]
pub struct AccuracyRow {
    pub scene: String,
    pub technique: String,
    pub collision: String,
    pub setting: String,
    pub dt: f64,
    pub integrator: String,
    #[serde(serialize_with = "sci")]
    pub rms_error_m: Option<f64>,
    #[serde(serialize_with = "sci")]
    pub max_error_m: Option<f64>,
    pub penetrating: Option<usize>,
    #[serde(serialize_with = "sci")]
    pub max_penetration_m: Option<f64>,
    pub misses: Option<u64>,
    pub false_hits: Option<u64>,
    /// Mean missed vertices (vertex-seconds per simulated second): compares across dt.
    #[serde(serialize_with = "sci")]
    pub misses_per_s: Option<f64>,
    pub wrong_responses: Option<u64>,
    #[serde(serialize_with = "sci")]
    pub max_strain: Option<f64>,
    /// Wall seconds per simulated second.
    #[serde(serialize_with = "sci")]
    pub cost_s_per_s: Option<f64>,
    pub skipped: Option<String>,
}

/// Positions every `sample_dt` seconds of a run.
struct Sampler {
    every: u64,
    samples: Vec<(u64, Vec<glam::DVec3>)>,
}

impl runner::Observer for Sampler {
    fn wants(&self, step: u64) -> bool {
        step.is_multiple_of(self.every)
    }
    fn step(&mut self, f: &runner::Frame) -> anyhow::Result<()> {
        self.samples.push((f.state.step, f.state.x.clone()));
        Ok(())
    }
}

fn run_sampled(
    scene: &LoadedScene,
    technique: &str,
    method: CollisionMethod,
    steps: u64,
    every: u64,
) -> Result<(runner::RunSummary, Vec<(u64, Vec<glam::DVec3>)>, f64), String> {
    let model = Model::build(scene).map_err(|e| e.to_string())?;
    let mut t = crate::make_technique(technique, &model, method).map_err(|e| e.to_string())?;
    let mut s = Sampler { every, samples: Vec::new() };
    let t0 = Instant::now();
    let out = runner::run(&model, t.as_mut(), &mut s, RunOptions::new(steps)).map_err(|e| e.to_string())?;
    Ok((out.summary, s.samples, t0.elapsed().as_secs_f64()))
}

pub fn accuracy(opts: &AccuracyOptions, mut progress: impl FnMut(&str)) -> Result<Vec<AccuracyRow>, ReportError> {
    if let Some(r) = opts.map_resolutions.iter().find(|r| !(8..=8192).contains(*r)) {
        return Err(ReportError::Invalid(format!("--map-resolutions: expected map sides in 8..=8192 pixels, as scenes allow, got {r}")));
    }
    if let Some(dt) = opts.dts.iter().find(|d| !(d.is_finite() && **d > 0.0)) {
        return Err(ReportError::Invalid(format!("--dts: expected time steps in seconds > 0, got {dt}")));
    }
    if let Some(l) = opts.ray_lengths.iter().find(|l| !(l.is_finite() && **l > 0.0 && **l <= 1.0)) {
        return Err(ReportError::Invalid(format!("--ray-lengths: expected ray lengths in mm, > 0 and at most 1000, got {}", l * 1e3)));
    }
    if opts.dts.is_empty() || opts.scenes.is_empty() || opts.techniques.is_empty() {
        return Err(ReportError::Invalid("--dts, --scene and --techniques: expected at least one each".into()));
    }
    if !(opts.reference_factor.is_finite() && opts.reference_factor >= 1.0) {
        return Err(ReportError::Invalid(format!("--reference-factor: expected a factor >= 1, got {}", opts.reference_factor)));
    }
    if !(opts.duration.is_finite() && opts.duration > 0.0) {
        return Err(ReportError::Invalid(format!("--duration: expected simulated seconds > 0, got {}", opts.duration)));
    }
    ensure_dir(&opts.out)?;
    let mut rows = Vec::new();
    let dt_min = opts.dts.iter().copied().fold(f64::INFINITY, f64::min);
    let ref_dt = dt_min / opts.reference_factor;
    // Compare at these simulated times (multiples of every dt in the sweep).
    let sample_dt = opts.dts.iter().copied().fold(0.0, f64::max) * 10.0;
    for scene_name in &opts.scenes {
        let base = LoadedScene::load(&crate::scene::resolve(scene_name))?;
        let mut reference = base.clone();
        reference.scene.simulation.dt = ref_dt;
        reference.scene.collision.method = CollisionMethod::Exact;
        reference.scene.collision.self_collision = false;
        progress(&format!("accuracy {scene_name}: reference dt {ref_dt:e}"));
        let ref_steps = (opts.duration / ref_dt).round() as u64;
        let (_, ref_samples, _) =
            run_sampled(&reference, crate::registry::reference().name, CollisionMethod::Exact, ref_steps, (sample_dt / ref_dt).round() as u64)
                .map_err(ReportError::Invalid)?;
        let ref_at = |time: f64| ref_samples.iter().find(|(s, _)| ((*s as f64 * ref_dt) - time).abs() < ref_dt * 0.5).map(|x| &x.1);

        let mut configs: Vec<(String, CollisionMethod, String, LoadedScene)> = Vec::new();
        for t in &opts.techniques {
            // Every method the technique has (the reference: all three).
            let methods: Vec<CollisionMethod> = spec(t)?.collisions.to_vec();
            for m in methods {
                for &dt in &opts.dts {
                    for integ in Integrator::ALL {
                        let mut variants: Vec<(String, LoadedScene)> = Vec::new();
                        let mut s = base.clone();
                        s.scene.simulation.dt = dt;
                        s.scene.simulation.integrator = integ;
                        s.scene.collision.method = m;
                        s.scene.collision.self_collision = false;
                        match m {
                            CollisionMethod::Image => {
                                for &r in &opts.map_resolutions {
                                    let mut v = s.clone();
                                    v.scene.collision.map_resolution = r;
                                    variants.push((format!("maps {r}"), v));
                                }
                            }
                            CollisionMethod::Rays => {
                                // The scene's own length when none is given.
                                let lengths = if opts.ray_lengths.is_empty() { vec![s.scene.collision.ray_length] } else { opts.ray_lengths.clone() };
                                for mode in [RayLengthMode::Fixed, RayLengthMode::Swept] {
                                    for &length in &lengths {
                                        let mut v = s.clone();
                                        v.scene.collision.ray_mode = mode;
                                        v.scene.collision.ray_length = length;
                                        variants.push((format!("rays {:?} {} mm", mode, length * 1e3).to_lowercase(), v));
                                    }
                                }
                            }
                            CollisionMethod::Exact => variants.push(("exact".into(), s.clone())),
                        }
                        for (setting, v) in variants {
                            configs.push((t.clone(), m, setting, v));
                        }
                    }
                }
            }
        }
        // CPU runs are single-threaded: run them side by side on the cores;
        // GPU techniques one at a time.
        let run_one = |(t, m, setting, s): &(String, CollisionMethod, String, LoadedScene)| -> AccuracyRow {
            let (t, m, setting, s) = (t.clone(), *m, setting.clone(), s.clone());
            let dt = s.scene.simulation.dt;
            let integ = s.scene.simulation.integrator.name().to_string();
            let steps = (opts.duration / dt).round() as u64;
            let mut row = AccuracyRow {
                scene: scene_name.clone(),
                technique: t.clone(),
                collision: m.name().into(),
                setting,
                dt,
                integrator: integ,
                rms_error_m: None,
                max_error_m: None,
                penetrating: None,
                max_penetration_m: None,
                misses: None,
                false_hits: None,
                misses_per_s: None,
                wrong_responses: None,
                max_strain: None,
                cost_s_per_s: None,
                skipped: None,
            };
            match run_sampled(&s, &t, m, steps, (sample_dt / dt).round() as u64) {
                Err(e) => row.skipped = Some(e),
                Ok((sum, samples, wall)) => {
                    let (mut sq, mut count, mut max) = (0.0, 0usize, 0.0f64);
                    for (step, x) in &samples {
                        if let Some(r) = ref_at(*step as f64 * dt) {
                            for (a, b) in x.iter().zip(r) {
                                let d = (*a - *b).length();
                                sq += d * d;
                                count += 1;
                                max = max.max(d);
                            }
                        }
                    }
                    if !sum.stable {
                        row.skipped = Some(format!("unstable: {}", sum.blowup.clone().unwrap_or_default()));
                    }
                    row.rms_error_m = (count > 0).then(|| (sq / count as f64).sqrt());
                    row.max_error_m = (count > 0).then_some(max);
                    row.penetrating = Some(sum.penetrating);
                    row.max_penetration_m = Some(sum.max_penetration_m);
                    row.misses = Some(sum.misses);
                    row.false_hits = Some(sum.false_hits);
                    row.misses_per_s = Some(sum.misses_per_s);
                    row.wrong_responses = Some(sum.wrong_responses);
                    row.max_strain = Some(sum.max_strain);
                    row.cost_s_per_s = Some(wall / opts.duration);
                }
            }
            row
        };
        // Host techniques run in parallel, device ones one at a time.
        let (cpu_configs, gpu_configs): (Vec<_>, Vec<_>) = configs.into_iter().partition(|c| spec(&c.0).is_ok_and(|s| !s.state_on_device));
        progress(&format!("accuracy {scene_name}: {} cpu runs on {} threads, {} others", cpu_configs.len(), workers(), gpu_configs.len()));
        // rayon's pool, one run per core (each run's own ground truth shares it).
        use rayon::prelude::*;
        let results: Vec<AccuracyRow> = cpu_configs.par_iter().map(run_one).collect();
        rows.extend(results);
        for c in &gpu_configs {
            progress(&format!("accuracy {scene_name}: {} {} {}", c.0, c.1.name(), c.2));
            rows.push(run_one(c));
        }
    }
    write_accuracy(opts, &rows, ref_dt)?;
    Ok(rows)
}

fn write_accuracy(opts: &AccuracyOptions, rows: &[AccuracyRow], ref_dt: f64) -> Result<(), ReportError> {
    let notes = format!("# error against a cpu/exact reference with dt = {ref_dt:e} s over {} s simulated, compared every {} s; cost = wall seconds per simulated second (includes per-step ground truth); cpu runs ran {} at a time, one per core\n", opts.duration, opts.dts.iter().copied().fold(0.0, f64::max) * 10.0, workers());
    let csv = csv_text(&notes, |w| rows.iter().try_for_each(|r| w.serialize(r)))?;
    write_file(&opts.out.join("accuracy.csv"), &csv)?;
    let mut md = String::from("# Speed against error\n\n");
    for scene in &opts.scenes {
        let mut series: Vec<plot::Series> = Vec::new();
        for r in rows.iter().filter(|r| &r.scene == scene) {
            let key = format!("{} {}", r.technique, r.collision);
            if !series.iter().any(|s| s.name == key) {
                series.push(plot::Series { name: key.clone(), points: Vec::new(), lines: false });
            }
            if let (Some(c), Some(e)) = (r.cost_s_per_s, r.rms_error_m) {
                series.iter_mut().find(|s| s.name == key).unwrap().points.push((c, e));
            }
        }
        let file = format!("accuracy-{scene}.svg");
        write_file(
            &opts.out.join(&file),
            &plot::loglog(&format!("RMS error vs cost, {scene}"), "wall seconds per simulated second", "RMS vertex error vs reference (m)", &series),
        )?;
        let _ = writeln!(md, "## {scene}\n\n![]({file})\n\n| technique | collision | setting | dt | integrator | RMS error (m) | max error (m) | penetrating | misses | misses per s | false hits | wrong responses | max strain | cost (s/s) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        for r in rows.iter().filter(|r| &r.scene == scene) {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                r.technique,
                r.collision,
                r.setting,
                r.dt,
                r.integrator,
                r.rms_error_m.map_or("–".into(), |v| format!("{v:.2e}")),
                r.max_error_m.map_or("–".into(), |v| format!("{v:.2e}")),
                r.penetrating.map_or("–".into(), |v| v.to_string()),
                r.misses.map_or("–".into(), |v| v.to_string()),
                r.misses_per_s.map_or("–".into(), |v| format!("{v:.3}")),
                r.false_hits.map_or("–".into(), |v| v.to_string()),
                r.wrong_responses.map_or("–".into(), |v| v.to_string()),
                r.max_strain.map_or("–".into(), |v| format!("{v:.3}")),
                r.skipped.clone().map_or_else(|| r.cost_s_per_s.map_or("–".into(), |v| format!("{v:.3}")), |s| format!("skipped: {s}"))
            );
        }
        md.push('\n');
    }
    write_file(&opts.out.join("accuracy.md"), &md)
}

fn workers() -> usize {
    rayon::current_num_threads()
}

// ------------------------------------------------------------ stability ----

pub struct StabilityOptions {
    pub techniques: Vec<String>,
    pub out: PathBuf,
    /// Side of the largest cloth case (1024 by default).
    pub big_side: u32,
    pub big_steps: u64,
}

#[derive(Debug, Clone)]
/// One row of stability.csv (columns in field order).
#[derive(serde::Serialize)]
pub struct StabilityRow {
    pub case: String,
    pub technique: String,
    pub outcome: String,
    pub recording_ok: bool,
    pub detail: String,
}

struct Case {
    name: String,
    scene: LoadedScene,
    steps: u64,
    method: Option<CollisionMethod>,
}

fn cases(opts: &StabilityOptions) -> Result<Vec<Case>, ReportError> {
    check_side("--big-side", opts.big_side)?;
    let load = |n: &str| LoadedScene::load(&crate::scene::resolve(n));
    let mut v = Vec::new();
    let stiff = load("stiff")?;
    // Every integrator at the same dt: multiples of the symplectic bound
    // (the leapfrog's too), with no velocity modification, which would
    // otherwise hide a linear instability; forward Euler's own, much lower,
    // bound is said in the detail.
    let stiff_model = Model::build(&stiff)?;
    let bound = stiff_model.stability_bound_for(Integrator::SymplecticEuler);
    for factor in [0.5, 0.9, 1.1, 2.0] {
        for integ in Integrator::ALL {
            let mut s = stiff.clone();
            s.scene.simulation.dt = bound * factor;
            s.scene.simulation.integrator = integ;
            s.scene.simulation.velocity_passes = 0;
            v.push(Case {
                name: format!("stiff dt={factor}x bound, {}, no velocity modification", integ.name()),
                scene: s,
                steps: (0.5 / (bound * factor)) as u64,
                method: None,
            });
        }
    }
    let mut fast = load("moving-body")?;
    let [_, end, ..] = fast.scene.body.keyframes.as_mut_slice() else {
        return Err(ReportError::Invalid(
            "scenes/moving-body.toml: body.keyframe: expected at least two keyframes (the fast-body case speeds up the second)".into(),
        ));
    };
    end.time = 0.1; // 5.5 m/s into the cloth
                    // Unpinned, so nothing but a detection failure puts the cloth through the
                    // sphere (pinned, the strain limit would pull it through: over-constrained).
    fast.scene.cloths[0].pins.clear();
    for m in [CollisionMethod::Exact, CollisionMethod::Image, CollisionMethod::Rays] {
        v.push(Case { name: format!("fast body ({})", m.name()), scene: fast.clone(), steps: 300, method: Some(m) });
    }
    let occ = load("occlusion")?;
    for m in [CollisionMethod::Exact, CollisionMethod::Image, CollisionMethod::Rays] {
        v.push(Case { name: format!("trapped between arm and torso ({})", m.name()), scene: occ.clone(), steps: 1000, method: Some(m) });
    }
    let hang = load("hang")?;
    for passes in [0, 1, 2, 4, 6, 8, 16, 64] {
        let mut s = hang.clone();
        s.scene.simulation.velocity_passes = passes;
        v.push(Case { name: format!("velocity modification x{passes}"), scene: s, steps: 1500, method: None });
    }
    let big = resized(&load("drop-sphere")?, opts.big_side);
    v.push(Case { name: format!("{0}x{0} cloth on the sphere", opts.big_side), scene: big, steps: opts.big_steps, method: None });
    Ok(v)
}

pub fn stability(opts: &StabilityOptions, mut progress: impl FnMut(&str)) -> Result<Vec<StabilityRow>, ReportError> {
    ensure_dir(&opts.out)?;
    let mut rows = Vec::new();
    let rec_dir = opts.out.join("recordings-tmp");
    ensure_dir(&rec_dir)?;
    for case in cases(opts)? {
        for t in &opts.techniques {
            progress(&format!("stability {}: {t}", case.name));
            let default = case.method.unwrap_or(case.scene.scene.collision.method);
            let method = spec(t)?.collision_for(default);
            if case.method.is_some() && method != default {
                rows.push(StabilityRow {
                    case: case.name.clone(),
                    technique: t.clone(),
                    outcome: "skipped".into(),
                    detail: format!("{t} has no {} collision", default.name()),
                    recording_ok: false,
                });
                continue;
            }
            let mut scene = case.scene.clone();
            scene.scene.collision.method = method;
            if method != CollisionMethod::Rays {
                scene.scene.collision.self_collision = false;
            }
            let model = Model::build(&scene)?;
            let mut tech = match crate::make_technique(t, &model, method) {
                Ok(x) => x,
                Err(e) => {
                    rows.push(StabilityRow {
                        case: case.name.clone(),
                        technique: t.clone(),
                        outcome: "skipped".into(),
                        detail: e.to_string(),
                        recording_ok: false,
                    });
                    continue;
                }
            };
            let path = rec_dir.join("case.mcap");
            let sink = crate::record::mcap_sink::McapSink::create(&path).map_err(|e| ReportError::Invalid(e.to_string()))?;
            let mut rec = crate::record::Recorder::new(vec![Box::new(sink)], 50, case.steps);
            let result = runner::run(&model, tech.as_mut(), &mut rec, RunOptions::new(case.steps));
            drop(rec);
            let recording_ok = crate::record::reader::read(&path).is_ok_and(|r| !r.steps.is_empty());
            let (outcome, detail) = match result {
                Err(e) => ("error".to_string(), e.to_string()),
                Ok(out) => {
                    let s = &out.summary;
                    if let Some(b) = &out.blowup {
                        ("caught".to_string(), b.to_string())
                    } else if s.penetrating > 0 || s.misses > 0 {
                        (
                            "wrong".to_string(),
                            format!(
                                "{} vertices penetrating at the end (deepest {:.1} mm), {} misses, {} false hits",
                                s.penetrating,
                                s.max_penetration_m * 1e3,
                                s.misses,
                                s.false_hits
                            ),
                        )
                    } else if s.max_strain > model.sim.tau + 0.01 {
                        (
                            "wrong".to_string(),
                            format!(
                                "max strain {:.3} over the super-elasticity limit tau = {} (+0.01), {} velocity-modification passes",
                                s.max_strain, model.sim.tau, model.sim.velocity_passes
                            ),
                        )
                    } else {
                        (
                            "stable".to_string(),
                            format!(
                                "{} steps, max strain {:.3}, {} false hits, {:.3} ms/iteration",
                                s.steps, s.max_strain, s.false_hits, s.ms_per_iteration.median
                            ),
                        )
                    }
                }
            };
            rows.push(StabilityRow { case: case.name.clone(), technique: t.clone(), outcome, detail, recording_ok });
        }
    }
    let _ = std::fs::remove_dir_all(&rec_dir);
    let mut md = String::from("# Stability on hard cases\n\nOutcomes: **stable**; **caught** (a blow-up detected and stopped with a message); **wrong** (ran, but penetration, misses or strain over the limit); **skipped** (with the reason). Every run also wrote an MCAP recording, read back afterwards.\n\n| case | technique | outcome | recording readable | detail |\n|---|---|---|---|---|\n");
    for r in &rows {
        let _ =
            writeln!(md, "| {} | {} | {} | {} | {} |", r.case, r.technique, r.outcome, if r.recording_ok { "yes" } else { "no" }, r.detail.replace('|', "/"));
    }
    let csv = csv_text("", |w| rows.iter().try_for_each(|r| w.serialize(r)))?;
    write_file(&opts.out.join("stability.csv"), &csv)?;
    write_file(&opts.out.join("stability.md"), &md)?;
    Ok(rows)
}

#[cfg(test)]
mod tests {
    /// Guards the CSV writer that replaced `"` with `'` (data altered).
    #[test]
    fn csv_fields_keep_quotes_and_commas() {
        let device = r#"NVIDIA "H100", 80 GB"#;
        let text = super::csv_text("# a note\n", |w| w.write_record(["device", "x"]).and_then(|_| w.write_record([device, "1"]))).unwrap();
        assert!(text.starts_with("# a note\n"));
        let mut r = csv::ReaderBuilder::new().comment(Some(b'#')).from_reader(text.as_bytes());
        let row = r.records().next().unwrap().unwrap();
        assert_eq!(&row[0], device);
    }
}
