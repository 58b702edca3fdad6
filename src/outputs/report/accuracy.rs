//! Error against a small-dt exact reference against cost, per technique,
//! collision method, time step, integrator and setting.

use super::*;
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
    check_options(opts)?;
    ensure_dir(&opts.out)?;
    let mut rows = Vec::new();
    let dt_min = opts.dts.iter().copied().fold(f64::INFINITY, f64::min);
    let ref_dt = dt_min / opts.reference_factor;
    // Compare at these simulated times (multiples of every dt in the sweep).
    let sample_dt = opts.dts.iter().copied().fold(0.0, f64::max) * 10.0;
    for scene_name in &opts.scenes {
        let base = LoadedScene::load(&crate::scene::resolve(scene_name))?;
        let mut reference = base.clone();
        Overrides { dt: Some(ref_dt), collision: Some(CollisionMethod::Exact), ..Default::default() }.apply(&mut reference.scene)?;
        reference.scene.collision.self_collision = false;
        progress(&format!("accuracy {scene_name}: reference dt {ref_dt:e}"));
        let ref_steps = (opts.duration / ref_dt).round() as u64;
        let (_, samples, _) =
            run_sampled(&reference, crate::registry::reference().name, CollisionMethod::Exact, ref_steps, (sample_dt / ref_dt).round() as u64)
                .map_err(ReportError::Invalid)?;
        let reference = Reference { samples, dt: ref_dt, sample_dt };
        let configs = configurations(opts, &base)?;
        let run_one = |c: &Config| accuracy_row(opts, scene_name, &reference, c);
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

/// Every option checked as the scene file's own checks take it, before any run.
fn check_options(opts: &AccuracyOptions) -> Result<(), ReportError> {
    // Each value as the scene file's own check takes it (scene::limits).
    for &r in &opts.map_resolutions {
        crate::scene::limits::map_resolution(r).map_err(|message| crate::scene::OverrideError { option: "--map-resolutions".into(), message })?;
    }
    for &dt in &opts.dts {
        crate::scene::limits::dt(dt).map_err(|message| crate::scene::OverrideError { option: "--dts".into(), message })?;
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
    Ok(())
}

/// One run of the sweep: technique, method, setting, its scene.
type Config = (String, CollisionMethod, String, LoadedScene);

/// The small-dt reference's sampled positions.
struct Reference {
    samples: Vec<(u64, Vec<glam::DVec3>)>,
    /// Its time step, s.
    dt: f64,
    /// Simulated time between samples, s.
    sample_dt: f64,
}

impl Reference {
    fn at(&self, time: f64) -> Option<&Vec<glam::DVec3>> {
        self.samples.iter().find(|(s, _)| ((*s as f64 * self.dt) - time).abs() < self.dt * 0.5).map(|x| &x.1)
    }
}

/// Every technique, method, time step, integrator and method setting of
/// the sweep on `base`.
fn configurations(opts: &AccuracyOptions, base: &LoadedScene) -> Result<Vec<Config>, ReportError> {
    let mut configs: Vec<Config> = Vec::new();
    for t in &opts.techniques {
        // Every method the technique has (the reference: all three).
        let methods: Vec<CollisionMethod> = spec(t)?.collisions.to_vec();
        for m in methods {
            for &dt in &opts.dts {
                for integ in Integrator::ALL {
                    let mut variants: Vec<(String, LoadedScene)> = Vec::new();
                    let mut s = base.clone();
                    Overrides { dt: Some(dt), integrator: Some(integ), collision: Some(m), ..Default::default() }.apply(&mut s.scene)?;
                    s.scene.collision.self_collision = false;
                    match m {
                        CollisionMethod::Image => {
                            for &r in &opts.map_resolutions {
                                let mut v = s.clone();
                                Overrides { map_resolution: Some(r), ..Default::default() }.apply(&mut v.scene)?;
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
    Ok(configs)
}

/// One configuration run and compared with the reference.
fn accuracy_row(opts: &AccuracyOptions, scene_name: &str, reference: &Reference, (t, m, setting, s): &Config) -> AccuracyRow {
    let (t, m, setting, s) = (t.clone(), *m, setting.clone(), s.clone());
    let dt = s.scene.simulation.dt;
    let integ = s.scene.simulation.integrator.name().to_string();
    let steps = (opts.duration / dt).round() as u64;
    let mut row = AccuracyRow {
        scene: scene_name.to_string(),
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
    match run_sampled(&s, &t, m, steps, (reference.sample_dt / dt).round() as u64) {
        Err(e) => row.skipped = Some(e),
        Ok((sum, samples, wall)) => {
            let (mut sq, mut count, mut max) = (0.0, 0usize, 0.0f64);
            for (step, x) in &samples {
                if let Some(r) = reference.at(*step as f64 * dt) {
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
