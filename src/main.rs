#![forbid(unsafe_code)]

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use clothbench::model::Model;
use clothbench::record::{mcap_sink::McapSink, reader, rerun_sink::RerunSink, Recorder, Sink};
use clothbench::runner::{self, RunOptions, RunSummary};
use clothbench::scene::{self, CollisionMethod, Integrator, LoadedScene};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Parser)]
#[command(name = "clothbench", version = env!("CLOTHBENCH_VERSION"), about = "Headless research workbench for GPU cloth simulation")]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// The card to run on: the N-th CUDA device as CUDA numbers them (under
    /// CUDA_VISIBLE_DEVICES as without it), the wgpu adapter matched to it
    /// by UUID or PCI bus id; without CUDA, the N-th adapter in PCI order.
    /// Default: card 0 (CLOTHBENCH_GPU=N does the same).
    #[arg(long, global = true, value_name = "N")]
    gpu: Option<usize>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene headless and print a summary.
    Run(RunArgs),
    /// Dress a GarmentCode pattern on a body: sewn in zero gravity, run to
    /// rest (up to 40 s simulated, as GarmentCode waits), judged (exit 6
    /// when the drape fails its verdict), exported as OBJ.
    Dress(DressArgs),
    /// List the shipped scenes.
    Scenes,
    /// Print every key a scene file takes, as a Markdown table (the
    /// reference in docs/guide/scene-keys.md, generated from the parser's types).
    SceneKeys,
    /// List the techniques: collision methods, device, what each is.
    Techniques,
    /// Print a recording's run description and a summary of its metrics.
    Inspect {
        /// A .rrd or .mcap file written by `clothbench run`.
        recording: PathBuf,
        /// Print one JSON object instead.
        #[arg(long)]
        json: bool,
    },
    /// A picture (SVG) of a recorded step, rendered headless from a .rrd or .mcap.
    Render {
        recording: PathBuf,
        /// The SVG to write.
        #[arg(long)]
        out: PathBuf,
        /// Recorded step to draw (default: the last one recorded).
        #[arg(long)]
        step: Option<u64>,
    },
    /// A recorded step's garment as OBJ (as `run --export-obj` writes it),
    /// with the body as posed then beside it.
    Export {
        recording: PathBuf,
        /// The garment's OBJ (the body's: its stem + `.body.obj`).
        #[arg(long)]
        out: PathBuf,
        /// Recorded step to export (default: the last one recorded).
        #[arg(long)]
        step: Option<u64>,
    },
    /// One row of `bench`, printed as one JSON line (what `bench` runs per
    /// row in its own process).
    #[command(hide = true)]
    BenchRow {
        #[arg(long)]
        technique: String,
        #[arg(long)]
        side: u32,
        #[command(flatten)]
        timing: BenchTiming,
    },
    /// Time per iteration against cloth size, per technique (CSV, SVG, markdown).
    Bench {
        #[arg(long, value_delimiter = ',', default_value = "cpu,t1,t2,t3")]
        techniques: Vec<String>,
        /// Square cloth sides in vertices (a device technique skips a size its
        /// device has not the memory for, with the reason in its row).
        #[arg(long, value_delimiter = ',', default_value = "32,64,128,256,512,1024,2048")]
        sizes: Vec<u32>,
        #[command(flatten)]
        timing: BenchTiming,
        /// Measure every row in this process instead of one process per row
        /// (by default a technique that aborts costs only its own row).
        #[arg(long)]
        in_process: bool,
        #[arg(long)]
        out: PathBuf,
    },
    /// Error against a small-dt cpu reference against cost, per technique and setting.
    Accuracy {
        #[arg(long, value_delimiter = ',', default_value = "drop-sphere,occlusion,moving-body")]
        scene: Vec<String>,
        #[arg(long, value_delimiter = ',', default_value = "cpu,t1,t2,t3")]
        techniques: Vec<String>,
        #[arg(long, value_delimiter = ',', default_value = "0.002,0.001,0.0005")]
        dts: Vec<f64>,
        #[arg(long, value_delimiter = ',', default_value = "128,256,512")]
        map_resolutions: Vec<u32>,
        /// Ray lengths (mm) the ray method is swept over, fixed and swept each (3 mm is the paper's).
        #[arg(long, value_delimiter = ',', default_value = "1,3,6")]
        ray_lengths: Vec<f64>,
        /// Simulated seconds per run.
        #[arg(long, default_value_t = 0.6)]
        duration: f64,
        #[arg(long, default_value_t = 10.0)]
        reference_factor: f64,
        #[arg(long)]
        out: PathBuf,
    },
    /// The hard cases: what survives, what is caught, what goes wrong.
    Stability {
        #[arg(long, value_delimiter = ',', default_value = "cpu,t1,t2,t3")]
        techniques: Vec<String>,
        #[arg(long, default_value_t = 1024)]
        big_side: u32,
        #[arg(long, default_value_t = 20)]
        big_steps: u64,
        #[arg(long)]
        out: PathBuf,
    },
    /// What the ground truth costs on a mesh body of tens of thousands of
    /// triangles, on one core and on every core, beside the technique's step.
    TruthBench {
        /// Segments around the tessellated sphere (200: 26,000 triangles).
        #[arg(long, default_value_t = 200)]
        segments: u32,
        #[arg(long, default_value_t = 48)]
        cloth_side: u32,
        #[arg(long, default_value_t = 300)]
        settle_steps: u64,
        /// Judge this scene's body and cloth instead (e.g. human-walk: the skinned body of the step).
        #[arg(long)]
        scene: Option<String>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Many runs from a sweep file: scenes × techniques × parameters, each
    /// job its own clothbench process; locally, or on Ray with --ray.
    Sweep {
        /// The sweep file (TOML; docs/guide/sweeps.md).
        spec: PathBuf,
        /// Print the job list (count, and the first jobs' command lines and
        /// effective settings) and exit without running anything.
        #[arg(long)]
        plan: bool,
        /// The output directory: results.csv, jobs/, summary.md and its plots.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run every job as a Ray task: `auto` for a local Ray instance (or
        /// the cluster RAY_ADDRESS names), HOST:PORT for a cluster.
        #[arg(long)]
        ray: Option<String>,
        /// CPU jobs at once on this machine (default: the cores).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Re-run a recording from the file alone and compare every recorded step.
    Replay {
        recording: PathBuf,
        /// Technique to re-run with (default: the recorded one).
        #[arg(long)]
        technique: Option<String>,
        /// Largest allowed distance between recorded and replayed positions, m
        /// (0 = bit-for-bit on the f32 positions).
        #[arg(long, default_value_t = 0.0)]
        tolerance: f64,
        #[arg(long)]
        json: bool,
    },
}

#[derive(clap::Args)]
struct RunArgs {
    /// Scene file, or the name of a shipped scene (see `clothbench scenes`).
    scene: String,
    /// Print the step plan (the ordered operations of one step, with what
    /// each reads and writes) and exit without running.
    #[arg(long)]
    plan: bool,
    /// Technique (`clothbench techniques` lists them): cpu, t1, t2 or t3.
    #[arg(long, default_value = "cpu")]
    technique: String,
    /// Collision method (default: the scene's).
    #[arg(long, value_enum)]
    collision: Option<CollisionMethod>,
    /// Number of steps (default: the scene's).
    #[arg(long)]
    steps: Option<u64>,
    /// Time step in seconds (default: the scene's).
    #[arg(long)]
    dt: Option<f64>,
    /// Integrator (default: the scene's).
    #[arg(long, value_enum)]
    integrator: Option<Integrator>,
    /// Velocity-modification passes (default: the scene's; 0 turns it off).
    #[arg(long)]
    velocity_passes: Option<u32>,
    /// Write the cloth at the last step as OBJ (one group per piece, UVs
    /// from the flat pieces, closed seams one vertex), and a scene's body as
    /// posed then beside it (PATH's stem + `.body.obj`).
    #[arg(long)]
    export_obj: Option<PathBuf>,
    /// Run to rest and judge the drape as GarmentCode's simulator does:
    /// stop once under 1.5% of the vertices move faster than 0.03 m/s (from
    /// `--rest-after` on; `--steps` or the scene's stays the limit), and
    /// report `drape` (converged, when, wall time per step, body collisions
    /// and self-intersections at rest, failed and why).
    #[arg(long)]
    until_rest: bool,
    /// Simulated seconds before rest is checked (default: the scene's
    /// `gravity_from` + 0.25 s: a garment sewn in zero gravity is still until it falls).
    #[arg(long)]
    rest_after: Option<f64>,
    /// Print one JSON object with the summary on stdout.
    #[arg(long)]
    json: bool,
    /// Set a scene field by its dotted path before the run, TOML value
    /// (`--set collision.map_resolution=256 --set cloth.0.stretch=800`);
    /// the effective scene is checked as a scene file is, and recorded.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    settings: Vec<String>,
    /// Write a Rerun recording.
    #[arg(long)]
    rrd: Option<PathBuf>,
    /// Write an MCAP recording.
    #[arg(long)]
    mcap: Option<PathBuf>,
    /// Read back, check for blow-ups and compute the ground truth every K-th
    /// step only (default: every step for cpu; for GPU techniques the record
    /// interval, so positions come back only on recorded steps and at the end).
    #[arg(long)]
    check_every: Option<u64>,
    /// Record every K-th step (and the last).
    #[arg(long, default_value_t = clothbench::record::DEFAULT_RECORD_EVERY)]
    record_every: u64,
    /// Log a moving body's maps (remade every step) on every K-th recorded
    /// step (1: with every recorded step; a map set is about 1 MB at 256 px).
    #[arg(long, default_value_t = clothbench::record::DEFAULT_MAPS_EVERY)]
    maps_every: u64,
}

#[derive(clap::Args)]
struct DressArgs {
    /// A GarmentCode pattern (JSON: GarmentCode's `*_specification.json`
    /// or Garment-Pattern-Generator's older files).
    pattern: PathBuf,
    /// The body: a GarmentCode body (mean_all, mean_all_apart for trousers,
    /// mean_all_tpose, mean_female, mean_male), `makehuman` (in its A pose),
    /// or a scene whose [body] to take.
    #[arg(long, default_value = clothbench::scene::garmentcode_bodies::DEFAULT_NAME)]
    body: String,
    /// Technique (`clothbench techniques` lists them).
    #[arg(long, default_value = "cpu")]
    technique: String,
    /// Collision method.
    #[arg(long, value_enum, default_value = "exact")]
    collision: CollisionMethod,
    /// The dressed garment's OBJ (panel groups, UVs; the body beside it as
    /// STEM.body.obj). Default: the pattern's stem + `.dressed.obj` here.
    #[arg(long)]
    obj: Option<PathBuf>,
    /// Write the scene this makes (to repeat or edit the run with `clothbench run`).
    #[arg(long)]
    scene_out: Option<PathBuf>,
    /// Simulated seconds to wait for rest at most.
    #[arg(long, default_value_t = clothbench::dress::MAX_TIME_S)]
    max_time: f64,
    /// How the stitches are sewn: the paper's seaming forces, or collapsed
    /// at the start as GarmentCode's mesher does (the cloth relaxed into place).
    #[arg(long, value_enum, default_value = "forces")]
    sewing: clothbench::scene::Sewing,
    /// Which labelled edges are held where they start while the garment
    /// grips: none, or GarmentCode's (lower_interface, right_collar,
    /// left_collar, strapless_top, for its 400 frames: 6.67 s).
    #[arg(long, value_enum, default_value = "none")]
    hold: clothbench::dress::Hold,
    /// Where the garment starts: each flat panel rolled onto the body (round
    /// its centre line, a sleeve round the arm; lengths kept) and then
    /// lifted as clear-seam-lines; lifted only, by the least that takes its
    /// seams' straight lines 3 cm clear of the body (so no seam is pulled
    /// shut through a shoulder); or where the pattern puts it.
    #[arg(long, value_enum, default_value = "wrap-round-body")]
    placement: clothbench::dress::Placement,
    /// Set a field of the scene dress makes by its dotted path, TOML value
    /// (`--set garment.0.seam_tolerance=0.004`), as `run --set` does; the
    /// scene `--scene-out` writes has it.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    settings: Vec<String>,
    /// Print one JSON object with the summary (its `drape` the verdict) on stdout.
    #[arg(long)]
    json: bool,
    /// Write a Rerun recording.
    #[arg(long)]
    rrd: Option<PathBuf>,
    /// Write an MCAP recording.
    #[arg(long)]
    mcap: Option<PathBuf>,
    /// Judge (ground truth, blow-up test, self-intersections, rest) every K
    /// steps: by default once a GarmentCode frame (1/60 s); a judged step
    /// costs about one cpu step of the garment but tens of GPU steps, and
    /// rest is a matter of tenths of a second, not of one step.
    #[arg(long, default_value_t = clothbench::dress::CHECK_EVERY)]
    check_every: u64,
}

/// What `bench` and each of its rows time, and on what.
#[derive(clap::Args)]
struct BenchTiming {
    #[arg(long, default_value = "drop-sphere")]
    scene: String,
    /// Timed iterations per size.
    #[arg(long, default_value_t = 200)]
    iters: u64,
    #[arg(long, default_value_t = 20)]
    warmup: u64,
    /// Compare with the cpu reference up to this side.
    #[arg(long, default_value_t = 128)]
    error_max_side: u32,
    /// Time host techniques (cpu) up to this side only.
    #[arg(long, default_value_t = 512)]
    host_max_side: u32,
    /// Map resolution instead of the scene's, pixels.
    #[arg(long)]
    map_resolution: Option<u32>,
    /// Velocity-modification passes instead of the scene's (0: the work Taichi's mass_spring_3d does per substep).
    #[arg(long)]
    velocity_passes: Option<u32>,
}

impl BenchTiming {
    fn options(self, techniques: Vec<String>, sizes: Vec<u32>, out: PathBuf, row_program: Option<PathBuf>) -> clothbench::report::BenchOptions {
        clothbench::report::BenchOptions {
            scene: self.scene,
            techniques,
            sizes,
            iters: self.iters,
            warmup: self.warmup,
            out,
            error_max_side: self.error_max_side,
            host_max_side: self.host_max_side,
            map_resolution: self.map_resolution,
            velocity_passes: self.velocity_passes,
            row_program,
        }
    }
}

fn main() {
    let cli = Cli::parse();
    // tests/docs.rs checks every command the README and the guide show:
    // parsed (a wrong option exits 2 with clap's message), not run.
    if std::env::var_os("CLOTHBENCH_CHECK_ARGS").is_some() {
        std::process::exit(0);
    }
    let code = match real_main(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            clothbench::exit::Exit::of_error(&e).code()
        }
    };
    std::process::exit(code);
}

fn real_main(cli: Cli) -> Result<i32> {
    if let Some(n) = cli.gpu {
        // Checked before anything runs: a card that is not here is bad input.
        clothbench::gpu::card::nth(n, &clothbench::gpu::cards_here())?;
        clothbench::gpu::card::request(n);
    }
    match cli.command {
        Command::Scenes => list_scenes(),
        Command::SceneKeys => {
            print!("{}", scene::reference::markdown());
            Ok(0)
        }
        Command::Techniques => list_techniques(),
        Command::Run(args) => run(args).map(|(code, _)| code),
        Command::Dress(args) => dress(args),
        Command::Inspect { recording, json } => inspect(&recording, json),
        Command::Render { recording, out, step } => render(&recording, &out, step),
        Command::Export { recording, out, step } => export(&recording, &out, step),
        Command::BenchRow { technique, side, timing } => {
            let opts = timing.options(vec![technique.clone()], vec![side], PathBuf::new(), None);
            let row = clothbench::report::bench_row_of_scene(&opts, &technique, side)?;
            println!("{}", serde_json::to_string(&row)?);
            Ok(0)
        }
        Command::Bench { techniques, sizes, timing, in_process, out } => bench(techniques, sizes, timing, in_process, &out),
        Command::Accuracy { scene, techniques, dts, map_resolutions, ray_lengths, duration, reference_factor, out } => {
            // accuracy() checks every option (the time steps as a scene's own).
            let opts = clothbench::report::AccuracyOptions {
                scenes: scene,
                techniques,
                dts,
                map_resolutions,
                ray_lengths: ray_lengths.iter().map(|mm| mm * 1e-3).collect(),
                duration,
                reference_factor,
                out: out.clone(),
            };
            let rows = clothbench::report::accuracy(&opts, |s| eprintln!("{s}"))?;
            eprintln!("{} runs; wrote {}/accuracy.csv, accuracy.md and one SVG per scene", rows.len(), out.display());
            Ok(0)
        }
        Command::Stability { techniques, big_side, big_steps, out } => {
            let opts = clothbench::report::StabilityOptions { techniques, out: out.clone(), big_side, big_steps };
            let rows = clothbench::report::stability(&opts, |s| eprintln!("{s}"))?;
            for r in &rows {
                println!("{:<40} {:<4} {:<8} {}", r.case, r.technique, r.outcome, r.detail);
            }
            eprintln!("wrote {}/stability.csv, stability.md", out.display());
            Ok(0)
        }
        Command::TruthBench { segments, cloth_side, settle_steps, scene, out } => {
            truth_bench(clothbench::report::truth_bench::TruthBenchOptions { segments, cloth_side, settle_steps, scene, out })
        }
        Command::Replay { recording, technique, tolerance, json } => replay(&recording, technique.as_deref(), tolerance, json),
        Command::Sweep { spec, plan, out, ray, jobs } => sweep(&spec, plan, out.as_deref(), ray.as_deref(), jobs),
    }
}

fn sweep(spec: &Path, plan: bool, out: Option<&Path>, ray: Option<&str>, jobs: Option<usize>) -> Result<i32> {
    use clothbench::sweep::{self, Executor, Sweep};
    let sweep = Sweep::load(spec)?;
    if plan {
        print!("{}", sweep::describe_plan(&sweep, 5));
        return Ok(0);
    }
    let Some(out) = out else { bail!("sweep: --out DIR is needed to run the jobs (--plan lists them)") };
    if jobs == Some(0) {
        bail!("--jobs: expected at least 1");
    }
    let binary = std::env::current_exe().context("the clothbench binary's own path")?;
    let executor = match ray {
        Some(address) => Executor::Ray { address },
        None => Executor::Local { cpu_workers: jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())) },
    };
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed));
    }
    let total = sweep.job_count();
    let results = sweep::open(&sweep, &binary, out)?;
    let skipped = results.resumed;
    let dropped = if results.dropped > 0 {
        format!("; {} rows of jobs no longer planned dropped (a changed scene, axis or binary)", results.dropped)
    } else {
        String::new()
    };
    eprintln!(
        "sweep {}: {total} jobs{}; {skipped} already have a row in {} (skipped), running {}{dropped}",
        spec.display(),
        ray.map(|a| format!(" on Ray ({a})")).unwrap_or_default(),
        out.display(),
        total - skipped
    );
    let bar = std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(total as u64);
        b.set_style(indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} jobs, {msg}, eta {eta}").unwrap());
        b.set_position(skipped as u64);
        b.set_message(format!("0 failed, {} left", total - skipped));
        b
    });
    let results = sweep::run(&sweep, results, &binary, executor, stop.clone(), |done, failed, total| match &bar {
        Some(b) => {
            b.set_position(done as u64);
            b.set_message(format!("{failed} failed, {} left", total - done));
        }
        None => eprintln!("sweep: {done}/{total} done, {failed} failed, {} left", total - done),
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let failed = results.finished().filter(|r| r.failed()).count();
    eprintln!("wrote {0}/results.csv, {0}/summary.md ({1} jobs, {failed} failed)", out.display(), results.finished().count());
    Ok(if stop.load(Ordering::Relaxed) { clothbench::exit::Exit::Interrupted.code() } else { 0 })
}

fn list_scenes() -> Result<i32> {
    for (name, desc) in scene::shipped() {
        match desc {
            Ok(d) => println!("{name:<14} {d}"),
            Err(e) => println!("{name:<14} (invalid: {e})"),
        }
    }
    Ok(0)
}

/// The registry, a technique a line.
fn list_techniques() -> Result<i32> {
    let width = clothbench::registry::TECHNIQUES.iter().map(|t| t.name.len()).max().unwrap_or(0);
    for t in clothbench::registry::TECHNIQUES {
        let methods: Vec<_> = t.collisions.iter().map(|c| c.name()).collect();
        let role = if t.reference {
            " (reference)"
        } else if let Some(of) = t.ablation_of {
            &*format!(" (ablation of {of})")
        } else {
            ""
        };
        println!("{:<width$} collision {:<17} device {:<20} {}{role}", t.name, methods.join("|"), format!("{:?}", t.device), t.summary);
    }
    Ok(0)
}

/// Draws a recorded step as SVG.
fn render(recording: &Path, out: &Path, step: Option<u64>) -> Result<i32> {
    clothbench::output::check_path(out)?;
    let rec = reader::read(recording)?;
    let scratch = std::env::temp_dir().join(format!("clothbench-render-{}", std::process::id()));
    // As replay rebuilds it (the OBJ body from the recording, read before the scratch folder goes).
    let rebuilt = clothbench::replay::rebuild(&rec, &scratch);
    let _ = std::fs::remove_dir_all(&scratch);
    let (_, model) = rebuilt.with_context(|| format!("{}: cannot rebuild the recorded scene", recording.display()))?;
    let svg = clothbench::report::render::render_svg(&rec, &model, step).map_err(|e| anyhow::anyhow!("{}: {e}", recording.display()))?;
    clothbench::output::write_atomic(out, |w| std::io::Write::write_all(w, svg.as_bytes()))?;
    eprintln!("wrote {}", out.display());
    Ok(0)
}

fn export(recording: &Path, out: &Path, step: Option<u64>) -> Result<i32> {
    clothbench::output::check_path(out)?;
    clothbench::output::check_path(&clothbench::export::body_path(out))?;
    let rec = reader::read(recording)?;
    let scratch = std::env::temp_dir().join(format!("clothbench-export-{}", std::process::id()));
    let rebuilt = clothbench::replay::rebuild(&rec, &scratch);
    let _ = std::fs::remove_dir_all(&scratch);
    let (_, model) = rebuilt.with_context(|| format!("{}: cannot rebuild the recorded scene", recording.display()))?;
    let recorded = match step {
        None => rec.steps.last(),
        Some(n) => rec.steps.iter().find(|s| s.step == n),
    };
    let Some(recorded) = recorded else {
        let have: Vec<String> = rec.steps.iter().map(|s| s.step.to_string()).collect();
        bail!("{}: --step {}: no such recorded step (recorded: {})", recording.display(), step.unwrap_or(0), have.join(", "));
    };
    let x: Vec<glam::DVec3> = recorded.positions.iter().map(|p| glam::DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)).collect();
    if x.len() != model.vertex_count() {
        bail!("{}: step {} holds {} positions, the rebuilt scene {} vertices", recording.display(), recorded.step, x.len(), model.vertex_count());
    }
    // Closed seams are recorded as their members at one point (f32): within any tolerance.
    let closed = |g: usize| model.weld_groups[g].within_tolerance(&x);
    let time = recorded.step as f64 * model.sim.dt;
    for written in clothbench::export::export(&model, &x, &closed, recorded.step, time, out)? {
        eprintln!("wrote {}", written.display());
    }
    Ok(0)
}

/// Fig. 2: every row in its own process unless `in_process`.
fn bench(techniques: Vec<String>, sizes: Vec<u32>, timing: BenchTiming, in_process: bool, out: &Path) -> Result<i32> {
    let row_program = if in_process { None } else { Some(std::env::current_exe().context("locating this program to run bench rows")?) };
    let rows = clothbench::report::bench(&timing.options(techniques, sizes, out.to_path_buf(), row_program), |s| eprintln!("{s}"))?;
    let width = rows.iter().map(|r| r.technique.len()).max().unwrap_or(0);
    for r in &rows {
        match (&r.skipped, r.median_ms) {
            (Some(why), _) => println!("{:<width$} {:>5}^2  skipped: {why}", r.technique, r.side),
            (None, Some(ms)) => println!(
                "{:<width$} {:>5}^2  {:>10.4} ms/iteration  {:.3e} vertices/s  max dev vs cpu {}",
                r.technique,
                r.side,
                ms,
                r.vertices as f64 / (ms * 1e-3),
                r.max_dev_vs_cpu_m.map_or("-".into(), |d| format!("{d:.2e} m"))
            ),
            _ => {}
        }
    }
    eprintln!("wrote {}/bench.csv, bench.svg, bench.md", out.display());
    Ok(0)
}

fn truth_bench(opts: clothbench::report::truth_bench::TruthBenchOptions) -> Result<i32> {
    let r = clothbench::report::truth_bench::truth_bench(&opts, |s| eprintln!("{s}"))?;
    println!(
        "ground truth on {} ({} triangles), {} vertices: {:.3} ms per step on 1 thread, {:.3} ms on {} ({:.2}x); making the step's body {:.3} ms; the cpu technique's own step {:.3} ms; same result: {}",
        r.scene,
        r.triangles,
        r.vertices,
        r.one_thread_ms,
        r.all_threads_ms,
        r.threads,
        r.one_thread_ms / r.all_threads_ms,
        r.body_pose_ms,
        r.technique_ms,
        r.identical
    );
    eprintln!("wrote {}/truth-bench.csv", opts.out.display());
    Ok(0)
}

/// Loads a scene and applies command-line overrides, re-validating them.
fn load_scene(args: &RunArgs) -> Result<LoadedScene> {
    let path = scene::resolve(&args.scene);
    let settings = args.settings.iter().map(|a| scene::set::Setting::parse(a)).collect::<Result<Vec<_>, _>>().map_err(anyhow::Error::msg)?;
    let mut loaded = LoadedScene::load_with(&path, &settings)?;
    let s = &mut loaded.scene;
    scene::Overrides { dt: args.dt, steps: args.steps, integrator: args.integrator, velocity_passes: args.velocity_passes, ..Default::default() }.apply(s)?;
    // A technique with one collision method (t1 and t2 are image space by
    // definition, t3 rays) runs it whatever the scene asks.
    let spec = clothbench::registry::find(&args.technique)?;
    let own = spec.collision_for(s.collision.method);
    let collision = args.collision.or((own != s.collision.method && s.body.kind != scene::BodyKind::None).then(|| {
        eprintln!("note: {} detects collisions by {}; --collision {} for this run", args.technique, own.name(), own.name());
        own
    }));
    if let Some(c) = collision {
        s.collision.method = c;
        if c != CollisionMethod::Rays && s.collision.self_collision {
            eprintln!("note: self-collision needs --collision rays; it is off for this run");
            s.collision.self_collision = false;
        }
    }
    Ok(loaded)
}

/// The step plan, one op a line: what it reads, what it writes.
fn print_plan(model: &Model, collision: CollisionMethod) {
    let plan = model.step_plan(collision);
    let names = |q: &[clothbench::model::plan::Quantity]| q.iter().map(|q| q.name()).collect::<Vec<_>>().join(", ");
    println!("step plan of {} ({} collision): {} ops", model.scene.name, collision.name(), plan.ops.len());
    for (k, op) in plan.ops.iter().enumerate() {
        println!("{k:>3}  {:<44} reads {:<38} writes {}", op.describe(), names(op.reads()), names(op.writes()));
    }
}

/// What a run is, before it starts: scene, technique, sizes, the stability
/// bound (and a warning when dt exceeds it).
fn print_run_header(name: &str, model: &Model, technique: &dyn clothbench::technique::Technique) {
    let bound = model.stability_bound();
    eprintln!(
        "scene {} | technique {} | collision {} | {} vertices, {} springs | {} dt = {} s, explicit stability bound ≈ {:.3e} s (from the assembled springs)",
        name,
        technique.name(),
        technique.collision().name(),
        model.vertex_count(),
        model.springs.len(),
        model.sim.integrator.name(),
        model.sim.dt,
        bound
    );
    for m in &model.placement_moves {
        let pushed = if m.vertices_pushed > 0 {
            format!(", then {} vertices pushed out by up to {:.1} mm", m.vertices_pushed, m.max_push_m * 1e3)
        } else {
            String::new()
        };
        eprintln!(
            "note: panel `{}` of garment {} started inside or within the collision offset of the body: moved {:.1} mm out along [{:.2}, {:.2}, {:.2}]{pushed}",
            m.piece,
            m.garment,
            m.distance_m * 1e3,
            m.direction[0],
            m.direction[1],
            m.direction[2]
        );
    }
    if !model.panel_wraps.is_empty() {
        let each: Vec<String> = model
            .panel_wraps
            .iter()
            .map(|w| format!("`{}` round {} at radius {:.0} mm over {:.0} deg", w.piece, w.about, w.radius_m * 1e3, w.arc_deg))
            .collect();
        eprintln!("note: {} panels rolled onto the body (wrap_round_body): {}", each.len(), each.join(", "));
    }
    for l in &model.seam_lifts {
        eprintln!(
            "note: garment {} lifted {:.0} mm: {} of its seam pairs' lines ran through the body or within 3 cm of it, {} of them clear after the lift",
            l.garment,
            l.lift_m * 1e3,
            l.pairs_through,
            l.pairs_cleared
        );
    }
    if let Some(c) = &model.collapsed_start {
        eprintln!(
            "note: {} seam constraints collapsed at the start (GarmentCode's), relaxed in {} sweeps: strain {:.3}, {} vertices nearer the body than the offset",
            c.constraints, c.sweeps, c.max_strain, c.near_body
        );
    }
    if let Some(was) = model.dt_lowered_from {
        eprintln!(
            "note: dt lowered from {was} s to {} s, {:.0}% of the stability bound (simulation.fit_dt); {} steps cover the same time",
            model.sim.dt,
            clothbench::model::DT_FIT_SHARE * 100.0,
            model.sim.steps
        );
    }
    if model.sim.dt > bound {
        eprintln!(
            "warning: dt = {} s exceeds the explicit stability bound ≈ {:.3e} s of {}; the run may blow up (velocity modification can hide it for a while)",
            model.sim.dt,
            bound,
            model.sim.integrator.name()
        );
    }
}

/// A progress bar on a terminal, none elsewhere.
fn progress_bar(steps: u64) -> Option<indicatif::ProgressBar> {
    std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(steps);
        b.set_style(indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} steps {per_sec} eta {eta}").unwrap());
        b
    })
}

/// Writes the scene that dresses the pattern, runs it to rest and judges it.
fn dress(args: DressArgs) -> Result<i32> {
    if !(args.max_time.is_finite() && args.max_time > 0.0) {
        bail!("--max-time: expected simulated seconds > 0, got {}", args.max_time);
    }
    let spec = clothbench::dress::DressSpec {
        hold: args.hold,
        placement: args.placement,
        ..clothbench::dress::DressSpec::new(args.pattern.clone(), args.body.clone(), args.collision, args.sewing, args.max_time)
    };
    let settings = args.settings.iter().map(|a| scene::set::Setting::parse(a)).collect::<Result<Vec<_>, _>>().map_err(anyhow::Error::msg)?;
    let text = scene::set::apply(&clothbench::dress::scene_text(&spec)?, &settings).map_err(|e| anyhow::anyhow!("--set: {e}"))?;
    let stem = args.pattern.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "garment".into());
    let obj = args.obj.clone().unwrap_or_else(|| PathBuf::from(format!("{stem}.dressed.obj")));
    let scratch = std::env::temp_dir().join(format!("clothbench-dress-{}", std::process::id()));
    let scene_path = match &args.scene_out {
        Some(p) => {
            clothbench::output::check_path(p)?;
            p.clone()
        }
        None => {
            std::fs::create_dir_all(&scratch).with_context(|| format!("{}: cannot make a scratch folder", scratch.display()))?;
            scratch.join(format!("{stem}.dress.toml"))
        }
    };
    std::fs::write(&scene_path, &text).with_context(|| format!("{}: cannot write the scene", scene_path.display()))?;
    if args.scene_out.is_some() {
        eprintln!("wrote {} (`clothbench run {} --until-rest` repeats this run)", scene_path.display(), scene_path.display());
    }
    let run_args = RunArgs {
        scene: scene_path.display().to_string(),
        plan: false,
        technique: args.technique,
        collision: None,
        steps: None,
        dt: None,
        integrator: None,
        velocity_passes: None,
        export_obj: Some(obj),
        until_rest: true,
        rest_after: None,
        json: args.json,
        settings: Vec::new(),
        rrd: args.rrd,
        mcap: args.mcap,
        check_every: Some(args.check_every),
        record_every: clothbench::record::DEFAULT_RECORD_EVERY,
        maps_every: clothbench::record::DEFAULT_MAPS_EVERY,
    };
    let ran = run(run_args);
    let _ = std::fs::remove_dir_all(&scratch);
    // The scene is a scratch file: name the pattern the user gave.
    let (code, drape) = ran.with_context(|| format!("dressing {}", args.pattern.display()))?;
    let Some(d) = drape else { return Ok(code) };
    // On stderr with --json too: a sweep's row keeps the last line as its error.
    if d.failed {
        eprintln!("NOT dressed: {}: {}", args.pattern.display(), d.reasons.join("; "));
    } else {
        eprintln!("dressed: {} at rest at {:.2} s, every seam closed", args.pattern.display(), d.time_s);
    }
    Ok(if code == 0 && d.failed { clothbench::exit::Exit::NotDressed.code() } else { code })
}

/// Runs a scene; the exit code and, for a run to rest, the drape's verdict.
fn run(args: RunArgs) -> Result<(i32, Option<runner::drape::Drape>)> {
    let loaded = load_scene(&args)?;
    if let Some(p) = &args.export_obj {
        clothbench::output::check_path(p)?;
        clothbench::output::check_path(&clothbench::export::body_path(p))?;
    }
    if args.record_every == 0 {
        bail!("--record-every: expected at least 1");
    }
    if args.maps_every == 0 {
        bail!("--maps-every: expected at least 1");
    }
    let model = Model::build(&loaded)?;
    let collision = loaded.scene.collision.method;
    if args.plan {
        print_plan(&model, collision);
        return Ok((0, None));
    }
    let mut technique = clothbench::make_technique(&args.technique, &model, collision)?;
    // Open the recordings before the run, so a bad path fails first.
    let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
    if let Some(p) = &args.rrd {
        sinks.push(Box::new(RerunSink::create(p)?));
    }
    if let Some(p) = &args.mcap {
        sinks.push(Box::new(McapSink::create(p)?));
    }
    let mut recorder = Recorder::new(sinks, args.record_every, model.sim.steps).with_maps_every(args.maps_every);
    print_run_header(&loaded.name, &model, technique.as_ref());
    eprintln!("stages: {}", clothbench::technique::describe_stages(&technique.stages()).join(", "));
    // A device technique's readback costs a transfer: checked where recorded.
    let on_device = clothbench::registry::find(technique.name()).is_ok_and(|s| s.state_on_device);
    let check_every = args.check_every.unwrap_or(if on_device { args.record_every } else { 1 });
    if check_every == 0 {
        bail!("--check-every: expected at least 1");
    }
    if check_every > 1 {
        eprintln!("checks (readback, blow-up test, ground truth) every {check_every} steps; misses and false hits are summed over checked steps");
    }

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed));
    }
    let steps = model.sim.steps;
    let bar = progress_bar(steps);
    let progress: Option<Box<dyn FnMut(u64, u64)>> = bar.clone().map(|b| Box::new(move |done, _| b.set_position(done)) as Box<dyn FnMut(u64, u64)>);
    let until_rest = rest_criterion(&args, &model)?;
    let opts = RunOptions { steps, progress, stop: Some(stop), check_every, keep_history: false, until_rest };
    let outcome = runner::run(&model, technique.as_mut(), &mut recorder, opts)?;
    drop(recorder);
    for p in args.rrd.iter().chain(&args.mcap) {
        eprintln!("wrote {}", p.display());
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if let Some(p) = &args.export_obj {
        let st = &outcome.state;
        for written in clothbench::export::export(&model, &st.x, &|g| model.weld_closed(&st.seam_closed, g), st.step, st.time, p)? {
            eprintln!("wrote {}", written.display());
        }
    }
    let s = &outcome.summary;
    if args.json {
        println!("{}", summary_json(s));
    } else {
        print_summary(s);
    }
    if let Some(b) = &outcome.blowup {
        eprintln!("error: {b}");
        eprintln!("the run stopped; everything up to step {} was kept", outcome.state.step);
    }
    Ok((clothbench::exit::Exit::of_run(&outcome).code(), outcome.summary.drape.clone()))
}

/// The summary as JSON; any non-finite figure becomes null, never a number.
fn summary_json(s: &RunSummary) -> String {
    fn scrub(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Number(n) if n.as_f64().is_some_and(|f| !f.is_finite()) => *v = serde_json::Value::Null,
            serde_json::Value::Array(a) => a.iter_mut().for_each(scrub),
            serde_json::Value::Object(o) => o.values_mut().for_each(scrub),
            _ => {}
        }
    }
    let mut v = serde_json::to_value(s).expect("summary serialises");
    scrub(&mut v);
    v.to_string()
}

/// `--until-rest`'s criterion, or none.
fn rest_criterion(args: &RunArgs, model: &Model) -> Result<Option<runner::drape::RestCriterion>> {
    if let Some(t) = args.rest_after {
        if !(t.is_finite() && t >= 0.0) {
            bail!("--rest-after: expected a time in seconds >= 0, got {t}");
        }
        if !args.until_rest {
            bail!("--rest-after: only with --until-rest");
        }
    }
    Ok(args.until_rest.then(|| runner::drape::RestCriterion::garmentcode(args.rest_after.unwrap_or(model.sim.gravity_from + 0.25))))
}

fn print_drape(d: &runner::drape::Drape) {
    let when =
        if d.converged { format!("at rest at step {} ({:.3} s)", d.step, d.time_s) } else { format!("NOT at rest by step {} ({:.3} s)", d.step, d.time_s) };
    let verdict = if d.failed { format!("FAILED: {}", d.reasons.join("; ")) } else { "ok".into() };
    println!(
        "drape            {when}; {:.3e} s wall per step, {:.1} s in all with the judged steps; {} body collisions, {} self-intersections; {verdict}",
        d.wall_s_per_step, d.wall_s, d.body_collisions, d.self_intersections
    );
}

fn print_summary(s: &RunSummary) {
    println!("scene            {}", s.scene);
    println!("technique        {} ({}), collision {}", s.technique, s.device, s.collision);
    println!("integrator       {}, dt {} s (stability bound ≈ {:.3e} s)", s.integrator, s.dt, s.stability_bound_s);
    if let Some(was) = s.dt_lowered_from {
        println!("dt lowered       from {was} s to fit the stability bound (simulation.fit_dt)");
    }
    println!("steps            {} of {}{}", s.steps, s.steps_requested, if s.interrupted { " (interrupted)" } else { "" });
    println!("vertices         {}", s.vertices);
    println!("ms/iteration     min {:.4}  median {:.4}", s.ms_per_iteration.min, s.ms_per_iteration.median);
    for (stage, ms) in &s.stage_ms {
        println!("  {stage:<22} {ms:.4} ms");
    }
    println!("max strain       {:.4} (whole run)", s.max_strain);
    println!("penetrating      {} vertices, deepest {:.3e} m (last step)", s.penetrating, s.max_penetration_m);
    println!("misses           {} (summed over checked steps; {:.3} per simulated second: mean missed vertices)", s.misses, s.misses_per_s);
    println!("false hits       {} (summed over checked steps; {:.3} per simulated second)", s.false_hits, s.false_hits_per_s);
    println!("wrong responses  {} (left inside or pushed to another side; {:.3} per simulated second)", s.wrong_responses, s.wrong_responses_per_s);
    println!("self-intersect.  {} (last step)", s.self_intersections);
    match (s.first_self_intersection, s.worst_self_intersection) {
        (Some(f), Some(w)) => println!(
            "                 first at step {} (t = {:.4} s, {}), most at step {} (t = {:.4} s, {}) of the checked steps",
            f.step, f.time_s, f.count, w.step, w.time_s, w.count
        ),
        (None, Some(_)) => println!("                 none at any checked step"),
        _ => {}
    }
    if let Some(c) = s.self_contact {
        println!(
            "self contact     {} repulsions, {} crossings caught during a step, {} left uncaught, {} tangled vertices sent back (proximity, summed over checked steps)",
            c.repulsions, c.impacts, c.unresolved, c.untangled
        );
    }
    if s.seam_pairs > 0 {
        let closed = match (s.seams_closed_s, s.seams_closed_wall_s) {
            (Some(t), Some(w)) => format!("all closed at {t:.4} s simulated, {w:.3} s wall"),
            _ => format!("{} of {} pairs still open (seams {:?}, widest gap {:.1} mm)", s.seams_open, s.seam_pairs, s.open_seams, s.seam_gap_m * 1e3),
        };
        println!("seams            {} pairs, {closed}; strain at the last step {:.4}", s.seam_pairs, s.final_strain);
        for o in &s.open_seam_detail {
            let [x, y, z] = o.at;
            println!(
                "                 seam {} ({} - {}): {} open, widest {:.1} mm at ({x:.3}, {y:.3}, {z:.3}) m",
                o.seam,
                o.sides[0],
                o.sides[1],
                o.open,
                o.gap_m * 1e3
            );
        }
    }
    if let Some(d) = &s.drape {
        print_drape(d);
    }
    println!("energy           kinetic {:.4e} J, potential {:.4e} J", s.kinetic_energy_j, s.potential_energy_j);
    println!("stable           {}", if s.stable { "yes".to_string() } else { format!("NO: {}", s.blowup.clone().unwrap_or_default()) });
    println!("stages           {}", s.stages.join(", "));
}

fn inspect(path: &Path, json: bool) -> Result<i32> {
    let rec = reader::read(path)?;
    let d = &rec.description;
    let col = |k: &str| rec.metrics.iter().filter_map(|m| m.get(k).copied()).collect::<Vec<f64>>();
    let mut wall: Vec<f64> = col("wall_s").into_iter().chain(col("wall_ms").into_iter().map(|v| v / 1e3)).collect();
    wall.sort_by(f64::total_cmp);
    let max = |k: &str| col(k).into_iter().fold(f64::NAN, f64::max);
    let sum = |k: &str| col(k).into_iter().sum::<f64>();
    let last_step = rec.steps.last().map_or(0, |s| s.step);
    let summary = serde_json::json!({
        "format": rec.format,
        "description": d,
        "recorded_steps": rec.steps.len(),
        "last_recorded_step": last_step,
        "ms_per_iteration": {
            "min": wall.first().map(|v| v * 1e3),
            "median": wall.get(wall.len() / 2).map(|v| v * 1e3),
        },
        "max_strain_recorded": finite(max("max_strain")),
        "misses_recorded_steps": sum("misses"),
        "false_hits_recorded_steps": sum("false_hits"),
        "streams": rec.streams,
        "run_summary": rec.summary,
    });
    if json {
        println!("{summary}");
        return Ok(0);
    }
    println!("recording        {} ({})", path.display(), rec.format);
    println!("program          {} {} (git {})", d.program, d.version, d.git_revision.as_deref().unwrap_or("unknown"));
    println!("scene            {}", d.scene_name);
    println!("technique        {} on {}, collision {}", d.technique, d.device, d.collision);
    println!("integrator       {}, dt {} s, {} steps, recorded every {}", d.integrator, d.dt, d.steps, d.record_every);
    println!("cloth            {} vertices, {} triangles", d.vertices, d.triangles);
    println!("stages           {}", d.stages.join(", "));
    println!("recorded steps   {} (last: step {})", rec.steps.len(), last_step);
    if let (Some(a), Some(b)) = (wall.first(), wall.get(wall.len() / 2)) {
        println!("ms/iteration     min {:.4}  median {:.4} (recorded steps)", a * 1e3, b * 1e3);
    }
    println!("worst strain     {}", finite(max("max_strain")).map_or("-".into(), |v| format!("{v:.4}")));
    println!("misses           {} (summed over recorded steps)", sum("misses"));
    println!("false hits       {} (summed over recorded steps)", sum("false_hits"));
    match &rec.summary {
        Some(s) => println!("run ended        steps {} stable {} misses {} false hits {}", s["steps"], s["stable"], s["misses"], s["false_hits"]),
        None => println!("run ended        (no summary: the run did not finish cleanly)"),
    }
    println!("streams          {}", rec.streams.iter().map(|(k, v)| format!("{k} ({v})")).collect::<Vec<_>>().join(", "));
    println!("\n--- scene file ---\n{}", d.scene_text.trim_end());
    Ok(0)
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn replay(path: &Path, technique: Option<&str>, tolerance: f64, json: bool) -> Result<i32> {
    if !(tolerance.is_finite() && tolerance >= 0.0) {
        bail!("--tolerance: expected a distance in metres >= 0, got {tolerance}");
    }
    let rec = reader::read(path)?;
    let scratch = std::env::temp_dir().join(format!("clothbench-replay-{}", std::process::id()));
    let report = clothbench::replay::replay(&rec, technique, tolerance, &scratch);
    let _ = std::fs::remove_dir_all(&scratch);
    let report = report?;
    if json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "replayed {} with {} ({}, maps {}), {} recorded steps compared, max distance {:.3e} m",
            path.display(),
            report.technique,
            report.collision,
            report.maps,
            report.compared_steps,
            report.max_distance
        );
    }
    if let Some(d) = &report.first_divergence {
        eprintln!(
            "divergence at step {}: vertex {} is {:.3e} m from its recorded position (recorded {:?}, replayed {:?}; tolerance {} m)",
            d.step, d.vertex, d.distance, d.recorded, d.replayed, tolerance
        );
    } else if !report.missing_steps.is_empty() {
        eprintln!("the replay stopped before recorded steps {:?}", report.missing_steps);
    } else if !json {
        println!("no divergence beyond {tolerance} m");
    }
    Ok(clothbench::exit::Exit::of_replay(&report).code())
}
