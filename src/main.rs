use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use clothbench::model::Model;
use clothbench::runner::{self, NoObserver, RunOptions, RunSummary};
use clothbench::scene::{self, CollisionMethod, Integrator, LoadedScene};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Parser)]
#[command(name = "clothbench", version, about = "Headless research workbench for GPU cloth simulation")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene headless and print a summary.
    Run(RunArgs),
    /// List the shipped scenes.
    Scenes,
}

#[derive(clap::Args)]
struct RunArgs {
    /// Scene file, or the name of a shipped scene (see `clothbench scenes`).
    scene: String,
    /// Technique: cpu, t1, t2 or t3.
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
    #[arg(long, value_parser = ["euler", "verlet"])]
    integrator: Option<String>,
    /// Write the final cloth mesh as OBJ.
    #[arg(long)]
    export_obj: Option<PathBuf>,
    /// Print one JSON object with the summary on stdout.
    #[arg(long)]
    json: bool,
}

fn main() {
    let cli = Cli::parse();
    let code = match real_main(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            2
        }
    };
    std::process::exit(code);
}

fn real_main(cli: Cli) -> Result<i32> {
    match cli.command {
        Command::Scenes => {
            for (name, desc) in scene::shipped() {
                match desc {
                    Ok(d) => println!("{name:<14} {d}"),
                    Err(e) => println!("{name:<14} (invalid: {e})"),
                }
            }
            Ok(0)
        }
        Command::Run(args) => run(args),
    }
}

/// Loads a scene and applies command-line overrides, re-validating them.
fn load_scene(args: &RunArgs) -> Result<LoadedScene> {
    let path = scene::resolve(&args.scene);
    let mut loaded = LoadedScene::load(&path)?;
    let s = &mut loaded.scene;
    if let Some(dt) = args.dt {
        if !(dt.is_finite() && dt > 0.0) {
            bail!("--dt: expected a time step in seconds > 0, got {dt}");
        }
        s.simulation.dt = dt;
    }
    if let Some(n) = args.steps {
        if n == 0 {
            bail!("--steps: expected at least 1 step");
        }
        s.simulation.steps = n;
    }
    if let Some(i) = &args.integrator {
        s.simulation.integrator = if i == "euler" { Integrator::Euler } else { Integrator::Verlet };
    }
    if let Some(c) = args.collision {
        s.collision.method = c;
        if c != CollisionMethod::Rays && s.collision.self_collision {
            eprintln!("note: self-collision needs --collision rays; it is off for this run");
            s.collision.self_collision = false;
        }
    }
    Ok(loaded)
}

fn check_writable(path: &Path) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if !dir.is_dir() {
        bail!("{}: cannot write here: directory {} does not exist", path.display(), dir.display());
    }
    let probe = dir.join(format!(".clothbench-probe-{}", std::process::id()));
    std::fs::write(&probe, b"").with_context(|| format!("{}: directory {} is not writable", path.display(), dir.display()))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

/// Writes a file through a temporary sibling and a rename, so a failure
/// leaves nothing half-written.
fn write_atomic(path: &Path, f: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>) -> Result<()> {
    let tmp = path.with_extension("partial");
    let file = std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    let mut w = std::io::BufWriter::new(file);
    f(&mut w).and_then(|_| w.flush()).with_context(|| format!("cannot write {}", tmp.display()))?;
    drop(w);
    std::fs::rename(&tmp, path).with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))?;
    Ok(())
}

fn run(args: RunArgs) -> Result<i32> {
    let loaded = load_scene(&args)?;
    if let Some(p) = &args.export_obj {
        check_writable(p)?;
    }
    let model = Model::build(&loaded)?;
    let collision = loaded.scene.collision.method;
    let mut technique = clothbench::make_technique(&args.technique, &model, collision)?;
    let bound = model.stability_bound();
    eprintln!(
        "scene {} | technique {} | collision {} | {} vertices, {} springs | dt = {} s, explicit stability bound ≈ {:.3e} s",
        loaded.name,
        technique.name(),
        collision.name(),
        model.vertex_count(),
        model.springs.len(),
        model.sim.dt,
        bound
    );
    if model.sim.dt > bound {
        eprintln!("warning: dt = {} s exceeds the explicit stability bound ≈ {:.3e} s; the run may blow up", model.sim.dt, bound);
    }
    eprintln!("stages: {}", technique.stages().join(", "));

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed));
    }
    let steps = model.sim.steps;
    let bar = if std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(steps);
        b.set_style(indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} steps {per_sec} eta {eta}").unwrap());
        Some(b)
    } else {
        None
    };
    let progress: Option<Box<dyn FnMut(u64, u64)>> = bar.clone().map(|b| Box::new(move |done, _| b.set_position(done)) as Box<dyn FnMut(u64, u64)>);
    let outcome = runner::run(&model, technique.as_mut(), &mut NoObserver, RunOptions { steps, progress, stop: Some(stop) })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if let Some(p) = &args.export_obj {
        write_atomic(p, |w| runner::write_obj(&model, &outcome.state, w))?;
        eprintln!("wrote {}", p.display());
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
        return Ok(3);
    }
    Ok(if s.interrupted { 130 } else { 0 })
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

fn print_summary(s: &RunSummary) {
    println!("scene            {}", s.scene);
    println!("technique        {} ({}), collision {}", s.technique, s.device, s.collision);
    println!("integrator       {}, dt {} s (stability bound ≈ {:.3e} s)", s.integrator, s.dt, s.stability_bound_s);
    println!("steps            {} of {}{}", s.steps, s.steps_requested, if s.interrupted { " (interrupted)" } else { "" });
    println!("vertices         {}", s.vertices);
    println!("ms/iteration     min {:.4}  median {:.4}", s.ms_per_iteration.min, s.ms_per_iteration.median);
    for (stage, ms) in &s.stage_ms {
        println!("  {stage:<22} {ms:.4} ms");
    }
    println!("max strain       {:.4} (whole run)", s.max_strain);
    println!("penetrating      {} vertices, deepest {:.3e} m (last step)", s.penetrating, s.max_penetration_m);
    println!("misses           {} (summed over the run)", s.misses);
    println!("false hits       {} (summed over the run)", s.false_hits);
    println!("self-intersect.  {} (last step)", s.self_intersections);
    println!("energy           kinetic {:.4e} J, potential {:.4e} J", s.kinetic_energy_j, s.potential_energy_j);
    println!("stable           {}", if s.stable { "yes".to_string() } else { format!("NO: {}", s.blowup.clone().unwrap_or_default()) });
    println!("stages           {}", s.stages.join(", "));
}
