//! A sweep file (TOML, checked like a scene): base scenes, a command and
//! axes; the product of the axes is the job list.

use crate::scene::set::Setting;
use crate::scene::{self, CollisionMethod, LoadedScene};
use serde::Deserialize;
use std::path::{Path, PathBuf};

use super::SweepError;

/// What each job runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SweepCommand {
    /// `clothbench run SCENE --json`: one run's summary.
    Run,
    /// `clothbench bench-row`: one bench row (a technique at one cloth size).
    Bench,
    /// `clothbench dress PATTERN --json`: one GarmentCode pattern dressed
    /// to rest and judged (its OBJ in jobs/).
    Dress,
}

/// A job's recording, run jobs only.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RecordFormat {
    Mcap,
    Rrd,
}

/// How the binary, scenes and bodies reach Ray's workers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RayFiles {
    /// Every node sees the same paths (one machine, or a shared file system).
    #[default]
    Shared,
    /// Ray ships the project directory to each worker (runtime_env working_dir).
    WorkingDir,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    /// Base scenes: files relative to the sweep file, or shipped scene names.
    #[serde(default)]
    scenes: Vec<String>,
    command: SweepCommand,
    /// Steps of each run (default: each scene's).
    steps: Option<u64>,
    /// Timed iterations of each bench row (default: bench's).
    iters: Option<u64>,
    /// Dress: simulated seconds to wait for rest (default: dress's, 40 s).
    max_time: Option<f64>,
    /// Run: each run stops at rest and is judged (`run --until-rest`).
    #[serde(default)]
    until_rest: bool,
    record: Option<RecordFormat>,
    /// Tries after the first for a job that did not finish as a result
    /// (killed by a signal, its worker lost, exit 5: a device or I/O failure).
    #[serde(default = "default_retries")]
    retries: u32,
    /// Wall seconds a job may run before it is ended (its row says so).
    timeout_s: Option<f64>,
    #[serde(default)]
    ray: RaySection,
    #[serde(default, rename = "axis")]
    axes: Vec<AxisFile>,
}

fn default_retries() -> u32 {
    1
}

/// More jobs than this is a mistake (or an axis product that overflows), not a plan.
pub const MAX_JOBS: usize = 10_000_000;
/// More tries than this is no retry policy.
const MAX_RETRIES: u32 = 100;

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RaySection {
    #[serde(default)]
    pub files: RayFiles,
    /// GPUs a local instance (`--ray auto`) declares; unset, Ray counts the
    /// cards itself. A number declares that many resources named `GPU` (on a
    /// host without cards, to see the placement; or fewer than there are).
    pub gpus: Option<u32>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct AxisFile {
    /// A scene field by dotted path, or `technique`, `collision`, `scene`, `size`.
    field: String,
    #[serde(default)]
    values: Vec<toml::Value>,
    /// `scene` axes: scene files matching this pattern (relative to the sweep file; `*` in the file name).
    glob: Option<String>,
}

/// What an axis varies.
#[derive(Debug, Clone, PartialEq)]
pub enum AxisKind {
    Technique,
    Collision,
    /// The base scene itself (replaces `scenes`).
    Scene,
    /// Dress only: the GarmentCode pattern file.
    Pattern,
    /// Dress only: the body to dress on (`clothbench dress --body`).
    Body,
    /// Dress only: `forces` or `collapse` (`clothbench dress --sewing`).
    Sewing,
    /// Dress only: `none` or `garmentcode` (`clothbench dress --hold`).
    Hold,
    /// Dress only: `as-given`, `clear-seam-lines` or `wrap-round-body` (`clothbench dress --placement`).
    Placement,
    /// Bench only: the square cloth's side, vertices.
    Size,
    /// A scene field by dotted path.
    Field(String),
}

#[derive(Debug, Clone)]
pub struct Axis {
    pub kind: AxisKind,
    /// The name in the results (`technique`, `collision.map_resolution`).
    pub name: String,
    pub values: Vec<AxisValue>,
}

/// One value of an axis, as the results show it and as the job takes it.
#[derive(Debug, Clone)]
pub enum AxisValue {
    Text(String),
    Scene(PathBuf),
    Number(u32),
    Setting(Setting),
}

impl AxisValue {
    pub fn label(&self) -> String {
        match self {
            AxisValue::Text(t) => t.clone(),
            AxisValue::Scene(p) => p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
            AxisValue::Number(n) => n.to_string(),
            AxisValue::Setting(s) => s.value.to_string().trim().trim_matches('"').to_string(),
        }
    }
}

/// A checked sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub file: PathBuf,
    pub command: SweepCommand,
    pub scenes: Vec<PathBuf>,
    pub steps: Option<u64>,
    pub iters: Option<u64>,
    /// Dress: simulated seconds each garment waits for rest.
    pub max_time: Option<f64>,
    /// Run: `--until-rest`.
    pub until_rest: bool,
    pub record: Option<RecordFormat>,
    /// How often a job that did not finish as a result is tried again.
    pub retries: u32,
    /// Wall seconds a job may run (None: no limit).
    pub timeout_s: Option<f64>,
    pub ray: RaySection,
    pub axes: Vec<Axis>,
}

/// Scene fields a bench row can vary (its own options).
const BENCH_FIELDS: [&str; 2] = ["collision.map_resolution", "simulation.velocity_passes"];

impl Sweep {
    /// The sweep file's own checks: syntax, limits, axes and their values;
    /// not yet each job's effective scene ([`Sweep::validate_jobs`]).
    pub fn parse(file: &Path, text: &str) -> Result<Self, SweepError> {
        let raw: SweepFile = toml::from_str(text).map_err(|e| SweepError::invalid(file, "(syntax)", e.message().trim()))?;
        let base = file.parent().map(Path::to_path_buf).unwrap_or_default();
        check_limits(file, &raw)?;
        if raw.command == SweepCommand::Dress {
            return Self::load_dress(file, &base, &raw);
        }
        let scenes = raw.scenes.iter().enumerate().map(|(k, s)| scene_path(file, &base, s, &format!("scenes[{k}]"))).collect::<Result<Vec<_>, _>>()?;
        let mut axes = Vec::new();
        for (k, a) in raw.axes.iter().enumerate() {
            axes.push(Self::axis(file, &base, k, a, raw.command)?);
        }
        let has_scene_axis = axes.iter().any(|a| a.kind == AxisKind::Scene);
        if scenes.is_empty() && !has_scene_axis {
            return Err(SweepError::invalid(file, "scenes", "expected at least one base scene (or a `scene` axis)"));
        }
        if raw.command == SweepCommand::Bench && !axes.iter().any(|a| a.kind == AxisKind::Size) {
            return Err(SweepError::invalid(file, "axis", "expected a `size` axis for command = \"bench\" (cloth sides in vertices)"));
        }
        if raw.record.is_some() && raw.command != SweepCommand::Run {
            return Err(SweepError::invalid(file, "record", "recordings are written by run jobs only"));
        }
        if raw.max_time.is_some() {
            return Err(SweepError::invalid(file, "max_time", "only a dress sweep (command = \"dress\") waits for rest"));
        }
        if raw.until_rest && raw.command != SweepCommand::Run {
            return Err(SweepError::invalid(file, "until_rest", "run jobs only (command = \"run\")"));
        }
        let sweep = Sweep {
            file: file.to_path_buf(),
            command: raw.command,
            scenes,
            steps: raw.steps,
            iters: raw.iters,
            max_time: None,
            until_rest: raw.until_rest,
            record: raw.record,
            retries: raw.retries,
            timeout_s: raw.timeout_s,
            ray: raw.ray,
            axes,
        };
        sweep.check_job_count()?;
        Ok(sweep)
    }

    /// A dress sweep: patterns (a `pattern` axis) × bodies × techniques ×
    /// collision methods, no scenes and no scene fields.
    fn load_dress(file: &Path, base: &Path, raw: &SweepFile) -> Result<Self, SweepError> {
        if !raw.scenes.is_empty() {
            return Err(SweepError::invalid(file, "scenes", "a dress sweep takes patterns (a `pattern` axis), not scenes"));
        }
        if raw.record.is_some() || raw.steps.is_some() || raw.iters.is_some() || raw.until_rest {
            return Err(SweepError::invalid(file, "command", "a dress sweep runs each pattern to rest: no record, steps, iters or until_rest"));
        }
        let mut axes = Vec::new();
        for (k, a) in raw.axes.iter().enumerate() {
            axes.push(Self::axis(file, base, k, a, raw.command)?);
        }
        if !axes.iter().any(|a| a.kind == AxisKind::Pattern) {
            return Err(SweepError::invalid(file, "axis", "expected a `pattern` axis for command = \"dress\" (values, or a glob such as \"patterns/*.json\")"));
        }
        if let Some(t) = raw.max_time.filter(|t| !(t.is_finite() && *t > 0.0)) {
            return Err(SweepError::invalid(file, "max_time", format!("expected simulated seconds > 0, got {t}")));
        }
        let sweep = Sweep {
            file: file.to_path_buf(),
            command: raw.command,
            scenes: Vec::new(),
            steps: None,
            iters: None,
            max_time: raw.max_time,
            until_rest: false,
            record: None,
            retries: raw.retries,
            timeout_s: raw.timeout_s,
            ray: raw.ray.clone(),
            axes,
        };
        sweep.check_job_count()?;
        // What the sweep file itself names is checked: each body.
        for (k, axis) in sweep.axes.iter().enumerate().filter(|(_, a)| a.kind == AxisKind::Body) {
            for (i, v) in axis.values.iter().enumerate() {
                let name = v.label();
                let known = crate::dress::body_names().contains(&name) || scene::resolve(&name).is_file();
                if !known {
                    let message = format!("body = \"{name}\": expected one of {} or a scene", crate::dress::body_names().join(", "));
                    return Err(SweepError::invalid(file, &format!("axis[{k}].values[{i}]"), message));
                }
            }
        }
        Ok(sweep)
    }

    fn axis(file: &Path, base: &Path, k: usize, a: &AxisFile, command: SweepCommand) -> Result<Axis, SweepError> {
        let field = format!("axis[{k}]");
        let kind = axis_kind(file, &field, &a.field, command)?;
        let mut values = Vec::new();
        for (i, v) in a.values.iter().enumerate() {
            let bad = |what: String| SweepError::invalid(file, &format!("{field}.values[{i}]"), format!("{} = {v}: {what}", a.field));
            values.push(axis_value(file, base, &kind, v, &format!("{field}.values[{i}]"), bad)?);
        }
        if let Some(pattern) = &a.glob {
            let ext = match kind {
                AxisKind::Scene => "toml",
                AxisKind::Pattern => "json",
                _ => return Err(SweepError::invalid(file, &format!("{field}.glob"), "only a `scene` or `pattern` axis takes a glob")),
            };
            let found = glob_files(base, pattern, ext);
            if found.is_empty() {
                return Err(SweepError::invalid(file, &format!("{field}.glob"), format!("`{pattern}` matches no .{ext} file")));
            }
            values.extend(found.into_iter().map(AxisValue::Scene));
        }
        if values.is_empty() {
            return Err(SweepError::invalid(file, &format!("{field}.values"), format!("expected at least one value for `{}`", a.field)));
        }
        Ok(Axis { kind, name: a.field.clone(), values })
    }

    /// How many jobs the axes make.
    pub fn job_count(&self) -> usize {
        self.checked_job_count().unwrap_or(usize::MAX)
    }

    fn checked_job_count(&self) -> Option<usize> {
        let scenes = if self.axes.iter().any(|a| matches!(a.kind, AxisKind::Scene | AxisKind::Pattern)) { 1 } else { self.scenes.len() };
        self.axes.iter().try_fold(scenes, |n, a| n.checked_mul(a.values.len()))
    }

    fn check_job_count(&self) -> Result<(), SweepError> {
        match self.checked_job_count() {
            Some(n) if n <= MAX_JOBS => Ok(()),
            n => Err(SweepError::invalid(
                &self.file,
                "axis",
                format!("the axes make {} jobs; expected at most {MAX_JOBS}", n.map_or("more than 2^64".into(), |n| n.to_string())),
            )),
        }
    }
}

/// The sweep-wide numbers: retries and the time limit.
fn check_limits(file: &Path, raw: &SweepFile) -> Result<(), SweepError> {
    if raw.retries > MAX_RETRIES {
        return Err(SweepError::invalid(file, "retries", format!("expected 0..={MAX_RETRIES} tries after the first, got {}", raw.retries)));
    }
    if let Some(t) = raw.timeout_s.filter(|t| !(t.is_finite() && *t > 0.0)) {
        return Err(SweepError::invalid(file, "timeout_s", format!("expected wall seconds > 0, got {t}")));
    }
    Ok(())
}

/// What an axis named `name` varies, for `command`.
fn axis_kind(file: &Path, field: &str, name: &str, command: SweepCommand) -> Result<AxisKind, SweepError> {
    let refuse = |message: String| Err(SweepError::invalid(file, &format!("{field}.field"), message));
    Ok(match name {
        "technique" => AxisKind::Technique,
        "collision" => AxisKind::Collision,
        "pattern" if command == SweepCommand::Dress => AxisKind::Pattern,
        "body" if command == SweepCommand::Dress => AxisKind::Body,
        "sewing" if command == SweepCommand::Dress => AxisKind::Sewing,
        "hold" if command == SweepCommand::Dress => AxisKind::Hold,
        "placement" if command == SweepCommand::Dress => AxisKind::Placement,
        // A dotted path: a field of the scene dress makes (`dress --set`).
        f if command == SweepCommand::Dress && f.contains('.') => AxisKind::Field(f.to_string()),
        f if command == SweepCommand::Dress => {
            return refuse(format!(
                "a dress sweep varies pattern, body, sewing, hold, placement, technique, collision and fields of the scene dress makes by dotted path (garment.0.seam_tolerance); got `{f}`"
            ))
        }
        "pattern" | "body" | "sewing" | "hold" | "placement" => return refuse(format!("`{name}` is a dress axis (command = \"dress\")")),
        "scene" => AxisKind::Scene,
        "size" if command == SweepCommand::Bench => AxisKind::Size,
        "size" => return refuse("`size` is a bench axis (command = \"bench\")".into()),
        f if command == SweepCommand::Bench && !BENCH_FIELDS.contains(&f) => {
            return refuse(format!("a bench sweep varies technique, size, scene and {}; got `{f}` (use command = \"run\")", BENCH_FIELDS.join(", ")))
        }
        f => AxisKind::Field(f.to_string()),
    })
}

/// One value of an axis of `kind`, checked as its command will take it (`at`: its place in the file).
fn axis_value(file: &Path, base: &Path, kind: &AxisKind, v: &toml::Value, at: &str, bad: impl Fn(String) -> SweepError) -> Result<AxisValue, SweepError> {
    Ok(match kind {
        AxisKind::Technique => {
            let name = v.as_str().ok_or_else(|| bad("expected a technique name".into()))?;
            crate::registry::find(name).map_err(|e| bad(e.to_string()))?;
            AxisValue::Text(name.into())
        }
        AxisKind::Collision => {
            let name = v.as_str().ok_or_else(|| bad("expected exact, image or rays".into()))?;
            <CollisionMethod as clap::ValueEnum>::from_str(name, false).map_err(|_| bad("expected exact, image or rays".into()))?;
            AxisValue::Text(name.into())
        }
        AxisKind::Scene => {
            let s = v.as_str().ok_or_else(|| bad("expected a scene file or shipped scene name".into()))?;
            AxisValue::Scene(scene_path(file, base, s, at)?)
        }
        AxisKind::Pattern => {
            let s = v.as_str().ok_or_else(|| bad("expected a pattern file (JSON, relative to the sweep file)".into()))?;
            let p = base.join(s);
            if !p.is_file() {
                return Err(bad(format!("no pattern file {}", p.display())));
            }
            AxisValue::Scene(std::fs::canonicalize(&p).unwrap_or(p))
        }
        AxisKind::Body => AxisValue::Text(v.as_str().ok_or_else(|| bad("expected a body name or a scene".into()))?.into()),
        AxisKind::Sewing => named::<crate::scene::Sewing>(v, "forces or collapse", &bad)?,
        AxisKind::Hold => named::<crate::dress::Hold>(v, "none or garmentcode", &bad)?,
        AxisKind::Placement => named::<crate::dress::Placement>(v, "as-given, clear-seam-lines or wrap-round-body", &bad)?,
        AxisKind::Size => {
            let n = v.as_integer().filter(|n| (2..=4096).contains(n)).ok_or_else(|| bad("expected a cloth side in 2..=4096 vertices".into()))?;
            AxisValue::Number(n as u32)
        }
        AxisKind::Field(path) => AxisValue::Setting(Setting::of(path, v).map_err(bad)?),
    })
}

/// A dress option's value, checked as `clothbench dress` takes it (`expected`: its names).
fn named<T: clap::ValueEnum>(v: &toml::Value, expected: &str, bad: &impl Fn(String) -> SweepError) -> Result<AxisValue, SweepError> {
    let name = v.as_str().filter(|n| T::from_str(n, false).is_ok()).ok_or_else(|| bad(format!("expected {expected}")))?;
    Ok(AxisValue::Text(name.into()))
}

/// A scene named in a sweep: a file relative to the sweep file, or a shipped scene.
fn scene_path(file: &Path, base: &Path, s: &str, field: &str) -> Result<PathBuf, SweepError> {
    let relative = base.join(s);
    let path = if relative.is_file() { relative } else { scene::resolve(s) };
    if !path.is_file() {
        return Err(SweepError::invalid(file, field, format!("scene `{s}` is neither a file (relative to the sweep file) nor a shipped scene")));
    }
    LoadedScene::load(&path).map_err(|e| SweepError::invalid(file, field, e.to_string()))?;
    Ok(std::fs::canonicalize(&path).unwrap_or(path))
}

/// The files ending `.ext` whose path relative to `base` matches `pattern`
/// (a `*` in the file name matches any run of characters), sorted.
fn glob_files(base: &Path, pattern: &str, ext: &str) -> Vec<PathBuf> {
    let pattern = Path::new(pattern);
    let dir = base.join(pattern.parent().unwrap_or(Path::new("")));
    let name = pattern.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let (head, tail) = name.split_once('*').unwrap_or((&name, ""));
    let mut out: Vec<PathBuf> = std::fs::read_dir(&dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            let n = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            p.extension().is_some_and(|e| e == ext)
                && if name.contains('*') { n.starts_with(head) && n.ends_with(tail) && n.len() >= head.len() + tail.len() } else { n == name }
        })
        .map(|p| std::fs::canonicalize(&p).unwrap_or(p))
        .collect();
    out.sort();
    out
}
