//! The job list: the product of a sweep's axes over its base scenes, each
//! job one `clothbench` command line.

use super::spec::{AxisKind, AxisValue, RecordFormat, Sweep, SweepCommand};
use super::SweepError;
use crate::scene::set::Setting;
use crate::scene::{LoadedScene, SceneError};
use std::path::{Path, PathBuf};

/// One job of a sweep.
#[derive(Debug, Clone)]
pub struct Job {
    /// 0-based, in the product's order (the last axis varies fastest).
    pub index: usize,
    pub command: SweepCommand,
    pub scene: PathBuf,
    pub technique: String,
    pub collision: Option<String>,
    /// Dress: the body (`--body`; default dress's), the sewing (`--sewing`) and the held edges (`--hold`).
    pub body: Option<String>,
    pub sewing: Option<String>,
    pub hold: Option<String>,
    pub placement: Option<String>,
    pub size: Option<u32>,
    pub settings: Vec<Setting>,
    /// (axis name, value label) per axis, with `scene` first where the base scenes vary.
    pub values: Vec<(String, String)>,
    pub steps: Option<u64>,
    pub iters: Option<u64>,
    /// Dress: simulated seconds to wait for rest.
    pub max_time: Option<f64>,
    /// Run: stop at rest and judge the drape.
    pub until_rest: bool,
    pub record: Option<RecordFormat>,
}

// Loading a sweep ends with every job's check, so it lives here, beside the
// job list, and spec.rs (the file's own checks) needs nothing of this module.
impl Sweep {
    /// Reads and checks a sweep file: every axis value checked as the scene
    /// file checks it, every job's effective scene validated, before any job runs.
    pub fn load(file: &Path) -> Result<Self, SweepError> {
        let text = std::fs::read_to_string(file).map_err(|e| SweepError::io(file, format!("cannot read the sweep file: {e}")))?;
        Self::from_text(file, &text)
    }

    /// Checks sweep text as if read from `file` (paths in it are relative
    /// to `file`'s folder), every job's effective scene included.
    pub fn from_text(file: &Path, text: &str) -> Result<Self, SweepError> {
        let sweep = Self::parse(file, text)?;
        sweep.validate_jobs()?;
        Ok(sweep)
    }

    /// Every job's effective scene validated, before any job runs. A dress
    /// sweep's pattern that does not load is its own job's row (exit 2),
    /// not the sweep's end: a folder of patterns may hold a bad one.
    pub fn validate_jobs(&self) -> Result<(), SweepError> {
        if self.command == SweepCommand::Dress {
            return Ok(());
        }
        for job in jobs(self) {
            job.effective_scene()
                .map_err(|e| SweepError::invalid(&self.file, &job.axis_field_of_error(&e), format!("job {} ({}): {e}", job.index + 1, job.label())))?;
        }
        Ok(())
    }
}

/// Every job of `sweep`.
pub fn jobs(sweep: &Sweep) -> Vec<Job> {
    // A scene or pattern axis names each job's input itself.
    let scene_axis = sweep.axes.iter().any(|a| matches!(a.kind, AxisKind::Scene | AxisKind::Pattern));
    let bases: Vec<Option<&PathBuf>> = if scene_axis { vec![None] } else { sweep.scenes.iter().map(Some).collect() };
    let combos: usize = sweep.axes.iter().map(|a| a.values.len()).product();
    let mut out = Vec::new();
    for base in bases {
        for combo in 0..combos {
            // Mixed radix over the axes, the last fastest.
            let mut rest = combo;
            let mut pick = vec![0usize; sweep.axes.len()];
            for (k, axis) in sweep.axes.iter().enumerate().rev() {
                pick[k] = rest % axis.values.len();
                rest /= axis.values.len();
            }
            out.push(job(sweep, base, &pick, out.len()));
        }
    }
    out
}

fn job(sweep: &Sweep, base: Option<&PathBuf>, pick: &[usize], index: usize) -> Job {
    let mut j = Job {
        index,
        command: sweep.command,
        scene: base.cloned().unwrap_or_default(),
        technique: "cpu".into(),
        collision: None,
        body: None,
        sewing: None,
        hold: None,
        placement: None,
        size: None,
        settings: Vec::new(),
        values: Vec::new(),
        steps: sweep.steps,
        iters: sweep.iters,
        max_time: sweep.max_time,
        until_rest: sweep.until_rest,
        record: sweep.record,
    };
    if let (Some(b), true) = (base, sweep.scenes.len() > 1) {
        j.values.push(("scene".into(), AxisValue::Scene(b.clone()).label()));
    }
    for (axis, &k) in sweep.axes.iter().zip(pick) {
        let v = &axis.values[k];
        j.values.push((axis.name.clone(), v.label()));
        match (v, &axis.kind) {
            (AxisValue::Text(t), AxisKind::Technique) => j.technique = t.clone(),
            (AxisValue::Text(t), AxisKind::Body) => j.body = Some(t.clone()),
            (AxisValue::Text(t), AxisKind::Sewing) => j.sewing = Some(t.clone()),
            (AxisValue::Text(t), AxisKind::Hold) => j.hold = Some(t.clone()),
            (AxisValue::Text(t), AxisKind::Placement) => j.placement = Some(t.clone()),
            (AxisValue::Text(t), _) => j.collision = Some(t.clone()),
            (AxisValue::Scene(p), _) => j.scene = p.clone(),
            (AxisValue::Number(n), _) => j.size = Some(*n),
            (AxisValue::Setting(s), _) => j.settings.push(s.clone()),
        }
    }
    j
}

impl Job {
    /// `technique=t1, collision.map_resolution=256`.
    pub fn label(&self) -> String {
        self.values.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(", ")
    }

    /// Whether the job's technique runs on a GPU (one job a GPU at a time).
    pub fn on_gpu(&self) -> bool {
        crate::registry::find(&self.technique).is_ok_and(|s| s.device != crate::gpu::DeviceNeeds::Host)
    }

    /// The scene the job runs: its base with the axes' settings applied and
    /// validated; a dress job's, the scene `clothbench dress` makes of its pattern.
    pub fn effective_scene(&self) -> Result<LoadedScene, SceneError> {
        if self.command == SweepCommand::Dress {
            // The spec checked the names; dress's defaults otherwise.
            fn named<T: clap::ValueEnum>(name: Option<&str>) -> Option<T> {
                name.and_then(|n| T::from_str(n, false).ok())
            }
            let spec = crate::dress::DressSpec {
                hold: named(self.hold.as_deref()).unwrap_or_default(),
                placement: named(self.placement.as_deref()).unwrap_or_default(),
                ..crate::dress::DressSpec::new(
                    self.scene.clone(),
                    self.body.clone().unwrap_or_else(|| crate::scene::garmentcode_bodies::DEFAULT_NAME.into()),
                    named(self.collision.as_deref()).unwrap_or(crate::scene::CollisionMethod::Exact),
                    named(self.sewing.as_deref()).unwrap_or_default(),
                    self.max_time.unwrap_or(crate::dress::MAX_TIME_S),
                )
            };
            let file = self.scene.display().to_string();
            let text =
                crate::dress::scene_text(&spec).map_err(|e| SceneError { file: file.clone(), line: None, field: "(dress)".into(), message: e.to_string() })?;
            let text = crate::scene::set::apply(&text, &self.settings).map_err(|message| SceneError { file, line: None, field: "(--set)".into(), message })?;
            return LoadedScene::from_text("dress", &self.scene.with_extension("dress.toml"), &text);
        }
        LoadedScene::load_with(&self.scene, &self.settings)
    }

    /// Where in the sweep file an error of this job's scene points: the axis
    /// whose setting names the failing field, else the scenes.
    pub fn axis_field_of_error(&self, e: &SceneError) -> String {
        let field = e.field.trim_start_matches('.').replace('[', ".").replace(']', "");
        self.settings.iter().find(|s| field.starts_with(&s.path) || s.path.starts_with(&field)).map_or("scenes".into(), |s| format!("axis `{}`", s.path))
    }

    /// The job's command line (after the binary); `record_to`: its recording's path.
    pub fn args(&self, record_to: Option<&Path>) -> Vec<String> {
        let mut a: Vec<String> = Vec::new();
        let scene = self.scene.display().to_string();
        match self.command {
            SweepCommand::Run => {
                a.extend(["run".into(), scene, "--technique".into(), self.technique.clone(), "--json".into()]);
                if let Some(c) = &self.collision {
                    a.extend(["--collision".into(), c.clone()]);
                }
                if let Some(n) = self.steps {
                    a.extend(["--steps".into(), n.to_string()]);
                }
                if self.until_rest {
                    a.extend(["--until-rest".into(), "--check-every".into(), "10".into()]);
                }
                for s in &self.settings {
                    a.extend(["--set".into(), s.to_string()]);
                }
                if let (Some(format), Some(path)) = (self.record, record_to) {
                    a.extend([if format == RecordFormat::Mcap { "--mcap" } else { "--rrd" }.into(), path.display().to_string()]);
                }
            }
            SweepCommand::Dress => {
                a.extend(["dress".into(), scene, "--technique".into(), self.technique.clone(), "--json".into()]);
                if let Some(c) = &self.collision {
                    a.extend(["--collision".into(), c.clone()]);
                }
                if let Some(b) = &self.body {
                    a.extend(["--body".into(), b.clone()]);
                }
                if let Some(s) = &self.sewing {
                    a.extend(["--sewing".into(), s.clone()]);
                }
                if let Some(h) = &self.hold {
                    a.extend(["--hold".into(), h.clone()]);
                }
                if let Some(p) = &self.placement {
                    a.extend(["--placement".into(), p.clone()]);
                }
                if let Some(t) = self.max_time {
                    a.extend(["--max-time".into(), t.to_string()]);
                }
                for s in &self.settings {
                    a.extend(["--set".into(), s.to_string()]);
                }
                if let Some(path) = record_to {
                    a.extend(["--obj".into(), path.display().to_string()]);
                }
            }
            SweepCommand::Bench => {
                a.extend(["bench-row".into(), "--technique".into(), self.technique.clone(), "--side".into(), self.size.unwrap_or(64).to_string()]);
                a.extend(["--scene".into(), scene]);
                if let Some(n) = self.iters {
                    a.extend(["--iters".into(), n.to_string()]);
                }
                for s in &self.settings {
                    let option = if s.path == "collision.map_resolution" { "--map-resolution" } else { "--velocity-passes" };
                    a.extend([option.into(), s.value.to_string().trim().to_string()]);
                }
            }
        }
        a
    }
}
