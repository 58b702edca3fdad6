//! Time per iteration against cloth size, per technique (the paper's Fig. 2),
//! each row beside its deviation from the reference and the traffic floors.

use super::*;
use crate::body::StepPose;
use crate::registry::TechniqueSpec;
use crate::technique::{Technique, TechniqueError};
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
    /// Velocity-modification passes instead of the scene's.
    pub velocity_passes: Option<u32>,
    /// Run each row as its own process of this program (`clothbench
    /// bench-row`), so a technique that aborts the process (a non-unwinding
    /// panic, a driver crash) costs its own row, not the bench; None: rows
    /// run in this process (a panic still costs only its row).
    pub row_program: Option<PathBuf>,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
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

pub fn bench(opts: &BenchOptions, progress: impl FnMut(&str)) -> Result<Vec<BenchRow>, ReportError> {
    bench_with(opts, |spec, model, method| spec.make(model, method), progress)
}

/// `bench`, making each technique with `make`. Every technique and size
/// gets a row: one that cannot be made, fails while timed or panics becomes
/// a skipped row with the reason, and the CSV, SVG and Markdown are
/// rewritten (atomically) after every row, so a bench cut off by a timeout
/// leaves valid files of the rows that finished.
pub fn bench_with(
    opts: &BenchOptions,
    make: impl Fn(&TechniqueSpec, &Model, CollisionMethod) -> Result<Box<dyn Technique>, TechniqueError>,
    mut progress: impl FnMut(&str),
) -> Result<Vec<BenchRow>, ReportError> {
    // A misspelt name or a bad size is bad input, refused before any work
    // (one that cannot run here is a skipped row).
    for t in &opts.techniques {
        spec(t)?;
    }
    for &side in &opts.sizes {
        check_side("--sizes", side)?;
    }
    let mut base = LoadedScene::load(&crate::scene::resolve(&opts.scene))?;
    crate::scene::Overrides { map_resolution: opts.map_resolution, velocity_passes: opts.velocity_passes, ..Default::default() }.apply(&mut base.scene)?;
    if let Some(cl) = base.scene.cloths.first().filter(|c| c.is_pattern()) {
        return Err(ReportError::Invalid(format!(
            "--scene {}: bench resamples the first cloth piece as an n x n grid, and `{}` is a pattern piece; time a garment with `clothbench run {} --technique T --json`",
            opts.scene, cl.name, opts.scene
        )));
    }
    ensure_dir(&opts.out)?;
    let mut rows = Vec::new();
    // The card's own streaming bandwidth, for a floor measured rather than
    // taken from a data sheet: measured once a device row has run.
    let mut bandwidth: Option<Result<crate::gpu::StreamBandwidth, String>> = None;
    for t in &opts.techniques {
        for &side in &opts.sizes {
            progress(&format!("bench {t} {side}x{side}"));
            let row = match &opts.row_program {
                Some(program) => row_in_process_of(program, opts, t, side)?,
                None => bench_row(opts, &base, t, side, &make)?,
            };
            let spec = spec(t)?;
            let on_device = spec.device != crate::gpu::DeviceNeeds::Host;
            if bandwidth.is_none() && on_device && row.skipped.is_none() {
                progress("bench: stream-copy bandwidth");
                bandwidth = Some(crate::gpu::GpuContext::shared().and_then(|g| g.stream_bandwidth()).map_err(|e| e.to_string()));
            }
            rows.push(row);
            write_bench(opts, &base, &rows, bandwidth.as_ref())?;
        }
    }
    Ok(rows)
}

/// One technique at one size, measured in this process: its row, skipped
/// with the reason where it cannot run, fails or panics.
pub fn bench_row(
    opts: &BenchOptions,
    base: &LoadedScene,
    t: &str,
    side: u32,
    make: &impl Fn(&TechniqueSpec, &Model, CollisionMethod) -> Result<Box<dyn Technique>, TechniqueError>,
) -> Result<BenchRow, ReportError> {
    let scene = resized(base, side);
    let model = Model::build(&scene)?;
    let spec = spec(t)?;
    let method = spec.collision_for(scene.scene.collision.method);
    let measured = if !spec.state_on_device && side > opts.host_max_side {
        Err(format!("{t} runs on the host: timed up to --host-max-side {}", opts.host_max_side))
    } else {
        // A panic inside a technique (a device API's validation) costs its row, not the bench.
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| measure(opts, spec, &model, side, method, make)))
            .unwrap_or_else(|panic| Err(format!("panicked: {}", panic_message(&panic))))
    };
    let mut row = measured.unwrap_or_else(|why| skipped_row(side, model.vertex_count(), why));
    row.technique = t.to_string();
    row.vertices = model.vertex_count();
    row.bytes_per_step = spec.bytes_per_vertex_step.map_or(0.0, |f| f(&model)) * model.vertex_count() as f64;
    // Device rows only: the host reference is not bound by device memory.
    row.physical_bytes_per_step = if spec.state_on_device { physical_bytes_per_vertex_step(&model) * model.vertex_count() as f64 } else { 0.0 };
    Ok(row)
}

/// `bench_row` for `clothbench bench-row`: the scene loaded and overridden
/// as `bench` does it.
pub fn bench_row_of_scene(opts: &BenchOptions, t: &str, side: u32) -> Result<BenchRow, ReportError> {
    spec(t)?;
    check_side("--side", side)?;
    let mut base = LoadedScene::load(&crate::scene::resolve(&opts.scene))?;
    crate::scene::Overrides { map_resolution: opts.map_resolution, velocity_passes: opts.velocity_passes, ..Default::default() }.apply(&mut base.scene)?;
    bench_row(opts, &base, t, side, &|spec, model, method| spec.make(model, method))
}

/// The arguments `clothbench bench-row` takes for one row of `opts`.
fn row_args(opts: &BenchOptions, t: &str, side: u32) -> Vec<String> {
    let mut args: Vec<String> =
        vec!["bench-row".into(), "--scene".into(), opts.scene.clone(), "--technique".into(), t.into(), "--side".into(), side.to_string()];
    for (flag, value) in [
        ("--iters", Some(opts.iters as u32)),
        ("--warmup", Some(opts.warmup as u32)),
        ("--error-max-side", Some(opts.error_max_side)),
        ("--host-max-side", Some(opts.host_max_side)),
        ("--map-resolution", opts.map_resolution),
        ("--velocity-passes", opts.velocity_passes),
    ] {
        if let Some(v) = value {
            args.extend([flag.to_string(), v.to_string()]);
        }
    }
    // Each row on the card the bench was given.
    if let Some(n) = crate::gpu::card::requested() {
        args.extend(["--gpu".into(), n.to_string()]);
    }
    args
}

/// One row measured by its own process (`program bench-row ...`), which
/// prints it as one JSON line: a process that aborts, is killed or prints
/// no row gives a skipped row that says how it ended.
fn row_in_process_of(program: &Path, opts: &BenchOptions, t: &str, side: u32) -> Result<BenchRow, ReportError> {
    let vertices = (side as usize) * (side as usize);
    let output = std::process::Command::new(program)
        .args(row_args(opts, t, side))
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| io(program, format!("could not start a bench row's process: {e}")))?;
    let stderr = String::from_utf8_lossy(&output.stderr);
    // The row's own messages reach the user as they would in one process.
    eprint!("{stderr}");
    let last_words = stderr.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("(nothing on stderr)").trim().to_string();
    if output.status.success() {
        let line = String::from_utf8_lossy(&output.stdout);
        return serde_json::from_str::<BenchRow>(line.trim())
            .map_err(|e| ReportError::Invalid(format!("{t} at {side}x{side}: the row's process printed no row ({e}): {last_words}")));
    }
    // 2: the program's exit code for bad input (exit::Exit::BadInput; report sits below exit).
    if output.status.code() == Some(2) {
        return Err(ReportError::Invalid(format!("{t} at {side}x{side}: {last_words}")));
    }
    let how = match (output.status.code(), std::os::unix::process::ExitStatusExt::signal(&output.status)) {
        (_, Some(signal)) => format!("the row's process was killed by signal {signal}{}", signal_name(signal)),
        (Some(code), None) => format!("the row's process exited with {code}"),
        (None, None) => "the row's process ended without a status".into(),
    };
    let mut row = skipped_row(side, vertices, format!("{how}: {last_words}"));
    row.technique = t.to_string();
    Ok(row)
}

fn signal_name(signal: i32) -> &'static str {
    match signal {
        6 => " (SIGABRT)",
        9 => " (SIGKILL)",
        11 => " (SIGSEGV)",
        7 => " (SIGBUS)",
        4 => " (SIGILL)",
        _ => "",
    }
}

/// A row with no figures: `why` it has none.
fn skipped_row(side: u32, vertices: usize, why: String) -> BenchRow {
    BenchRow {
        technique: String::new(),
        device: String::new(),
        side,
        vertices,
        median_ms: None,
        p10_ms: None,
        p90_ms: None,
        stage_ms: Vec::new(),
        max_dev_vs_cpu_m: None,
        host_encode_us: None,
        batch_steps: 0,
        bytes_per_step: 0.0,
        physical_bytes_per_step: 0.0,
        skipped: Some(why),
    }
}

/// A panic's message, for a skipped row.
fn panic_message(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic.downcast_ref::<String>().cloned().or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_else(|| "(no message)".into())
}

/// Times one technique on one model: warm-up, a probe batch, the timed
/// batches, one checked step, and the deviation from the reference. The
/// row's identity and floors are filled in by the caller.
fn measure(
    opts: &BenchOptions,
    spec: &TechniqueSpec,
    model: &Model,
    side: u32,
    method: CollisionMethod,
    make: &impl Fn(&TechniqueSpec, &Model, CollisionMethod) -> Result<Box<dyn Technique>, TechniqueError>,
) -> Result<BenchRow, String> {
    let text = |e: TechniqueError| e.to_string();
    let mut tech = make(spec, model, method).map_err(text)?;
    let body = model.body.is_present().then(|| Arc::new(model.body.at(0.0)));
    let quiet =
        Control { body: body.clone().map(StepPose::from), body_moved: !model.body.is_static(), body_velocity: None, record_rays: false, readback: false };
    let mut state = model.initial_state();
    tech.upload(model, &state).map_err(text)?;
    tech.advance(model, opts.warmup.max(1), &quiet).map_err(text)?;
    tech.finish().map_err(text)?;
    let samples = opts.iters.clamp(1, 10);
    // A first batch (not counted) estimates the time per step.
    let probe = (opts.iters / samples).max(1);
    let probe_start = Instant::now();
    tech.advance(model, probe, &quiet).map_err(text)?;
    tech.finish().map_err(text)?;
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
        tech.advance(model, batch, &quiet).map_err(text)?;
        tech.finish().map_err(text)?;
        per_iter.push(t0.elapsed().as_secs_f64() * 1e3 / batch as f64);
    }
    per_iter.sort_by(f64::total_cmp);
    let host_encode_us = tech.take_host_encode_time().filter(|e| e.1 > 0).map(|(s, n)| s / n as f64 * 1e6);
    // One checked step for per-stage times and the state.
    let loud = Control { readback: true, ..quiet.clone() };
    tech.step(model, &loud).map_err(text)?;
    tech.download(model, &mut state, &mut Default::default()).map_err(text)?;
    let stage_ms = tech.stage_times().0.iter().map(|(s, v)| (*s, v * 1e3)).collect();
    let max_dev = if spec.reference {
        Some(0.0)
    } else if side <= opts.error_max_side {
        // A fixed number of steps from the initial state, so the figure
        // does not depend on how many steps the timing took.
        let mut own = model.initial_state();
        advance_from(tech.as_mut(), model, &mut own, ERROR_STEPS, &loud).map_err(text)?;
        let mut cpu = crate::registry::reference().make(model, method).map_err(text)?;
        let mut s = model.initial_state();
        advance_from(cpu.as_mut(), model, &mut s, ERROR_STEPS, &loud).map_err(text)?;
        Some(s.x.iter().zip(&own.x).map(|(a, b)| (*a - *b).length()).fold(0.0, f64::max))
    } else {
        None
    };
    Ok(BenchRow {
        technique: String::new(),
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
        bytes_per_step: 0.0,
        physical_bytes_per_step: 0.0,
        skipped: None,
    })
}

/// The bench's three files, rewritten (atomically) after every row.
fn write_bench(
    opts: &BenchOptions,
    base: &LoadedScene,
    rows: &[BenchRow],
    bandwidth: Option<&Result<crate::gpu::StreamBandwidth, String>>,
) -> Result<(), ReportError> {
    let floors = Floors { measured: bandwidth.and_then(|b| b.as_ref().ok()).map(|b| b.bytes_per_s) };
    let csv = bench_notes(opts, base, bandwidth);
    let csv = bench_table(&csv, rows, &floors)?;
    write_file(&opts.out.join("bench.csv"), &csv)?;
    write_bench_svg(opts, rows)?;
    write_file(&opts.out.join("bench.md"), &bench_md(opts, rows, &floors))
}

/// Floors over the card's measured stream-copy bandwidth (B/s), ms a step.
struct Floors {
    measured: Option<f64>,
}

impl Floors {
    /// The kernels' own traffic over the bandwidth.
    fn kernels_ms(&self, r: &BenchRow) -> Option<f64> {
        if r.bytes_per_step > 0.0 {
            self.measured.map(|bw| r.bytes_per_step / bw * 1e3)
        } else {
            None
        }
    }

    /// What any step must move over the bandwidth.
    fn physical_ms(&self, r: &BenchRow) -> Option<f64> {
        if r.physical_bytes_per_step > 0.0 {
            self.measured.map(|bw| r.physical_bytes_per_step / bw * 1e3)
        } else {
            None
        }
    }
}

/// The CSV's `#` lines: what was timed, each technique's traffic model, the
/// floors and the measured bandwidth.
fn bench_notes(opts: &BenchOptions, base: &LoadedScene, bandwidth: Option<&Result<crate::gpu::StreamBandwidth, String>>) -> String {
    let mut csv = String::new();
    let big = resized(base, *opts.sizes.iter().max().unwrap_or(&32));
    if let Ok(m) = Model::build(&big) {
        let _ = writeln!(
            csv,
            "# scene {} ({} velocity-modification passes) ; iterations {} after {} warm-up ; time per iteration: median over min(iterations, 10) batches of steps with no readback, each at least iterations/10 steps and about {} ms long (batch_steps); max_dev_vs_cpu_m after {} steps from the initial state, the cpu reference with its own maps",
            opts.scene, m.sim.velocity_passes, opts.iters, opts.warmup, MIN_SAMPLE_S * 1e3, ERROR_STEPS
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
            let _ = writeln!(csv, "# measured stream-copy bandwidth on this GPU: {:.1} GB/s (read + write, {} MiB buffers, shaders/gpu/stream_copy.wgsl); floor_ms = bytes per step / that bandwidth", b.bytes_per_s / 1e9, b.buffer_bytes >> 20);
        }
        Some(Err(e)) => {
            let _ = writeln!(csv, "# stream-copy bandwidth not measured: {e}");
        }
        None => {}
    }
    csv
}

/// The CSV: `notes`, then a row per technique and size.
fn bench_table(notes: &str, rows: &[BenchRow], floors: &Floors) -> Result<String, ReportError> {
    let stages: Vec<Stage> = {
        let mut v: Vec<Stage> = rows.iter().flat_map(|r| r.stage_ms.iter().map(|s| s.0)).collect();
        v.sort();
        v.dedup();
        v
    };
    let floor_ms = |r: &BenchRow| floors.kernels_ms(r);
    let physical_floor_ms = |r: &BenchRow| floors.physical_ms(r);
    // Fixed columns, then one per stage any row timed (so no serde struct).
    let mut header: Vec<String> =
        "technique,device,side,vertices,median_ms,p10_ms,p90_ms,vertices_per_s,max_dev_vs_cpu_m,floor_ms,times_floor,physical_floor_ms,times_physical_floor,host_encode_us,batch_steps"
            .split(',')
            .map(str::to_string)
            .collect();
    header.extend(stages.iter().map(|s| format!("stage_{s}_ms")));
    header.push("skipped".into());
    csv_text(notes, |w| {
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
    })
}

/// Log-log time per iteration against vertices, a line per technique.
fn write_bench_svg(opts: &BenchOptions, rows: &[BenchRow]) -> Result<(), ReportError> {
    let devices = devices_of(rows);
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
    write_file(&opts.out.join("bench.svg"), &plot::loglog(&title, "cloth vertices", "ms per iteration (median)", &series))
}

/// "technique: device" of every measured row, repeats next to each other dropped.
fn devices_of(rows: &[BenchRow]) -> Vec<String> {
    let mut d: Vec<String> = rows.iter().filter(|r| r.skipped.is_none()).map(|r| format!("{}: {}", r.technique, r.device)).collect();
    d.dedup();
    d
}

/// The markdown table, with each row's distance to the floors.
fn bench_md(opts: &BenchOptions, rows: &[BenchRow], floors: &Floors) -> String {
    let measured = floors.measured;
    let floor_ms = |r: &BenchRow| floors.kernels_ms(r);
    let physical_floor_ms = |r: &BenchRow| floors.physical_ms(r);
    let mut md = format!("# Time per iteration: {}\n\n{}\n\n", opts.scene, devices_of(rows).join("  \n"));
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
    md
}
