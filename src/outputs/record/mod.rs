//! Recordings: one recorder fans every recorded step out to its sinks (Rerun
//! `.rrd`, MCAP `.mcap`); techniques never know which sinks are attached.
//! Both formats carry the full run description, so a file alone is enough to
//! inspect or re-run what it recorded.

pub mod mcap_sink;
pub mod reader;
pub mod rerun_sink;

use crate::body::BodyPose;
use crate::model::{Model, State};
use crate::runner::{Frame, Observer, RunSummary};
use crate::technique::Technique;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Default: record every 10th step.
pub const DEFAULT_RECORD_EVERY: u64 = 10;
/// Default: remade maps (a moving body's, every step) are logged on every
/// 10th recorded step (about 1 MB a time at 256 px: files stay small).
pub const DEFAULT_MAPS_EVERY: u64 = 10;

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// Writing a recording (the run's own work).
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    /// The file the user named could not be read (bad input).
    #[error("{path}: cannot read: {message}")]
    Read { path: String, message: String },
    #[error("{path}: not a clothbench recording: {message}")]
    Format { path: String, message: String },
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
}

impl RecordError {
    pub fn io(path: &Path, e: impl std::fmt::Display) -> Self {
        RecordError::Io { path: path.display().to_string(), message: e.to_string() }
    }
    pub fn format(path: &Path, e: impl std::fmt::Display) -> Self {
        RecordError::Format { path: path.display().to_string(), message: e.to_string() }
    }
}

/// Everything needed to understand and re-run a recording.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RunDescription {
    pub program: String,
    pub version: String,
    pub git_revision: Option<String>,
    pub scene_name: String,
    /// The scene file as given.
    pub scene_text: String,
    /// The scene that actually ran (command-line overrides applied), TOML.
    pub effective_scene: String,
    /// For an OBJ body: the file's name inside the recording and its text.
    pub body_obj: Option<(String, String)>,
    pub technique: String,
    pub collision: String,
    pub device: String,
    pub stages: Vec<String>,
    pub integrator: String,
    /// s.
    pub dt: f64,
    pub steps: u64,
    pub record_every: u64,
    pub vertices: usize,
    pub triangles: usize,
}

impl RunDescription {
    pub fn new(model: &Model, technique: &dyn Technique, steps: u64, record_every: u64) -> Result<Self, RecordError> {
        let scene = &model.scene;
        let mut effective = scene.scene.clone();
        let body_obj = match &scene.scene.body.path {
            Some(p) if scene.scene.body.kind == crate::scene::BodyKind::Obj => {
                let full = scene.base_dir().join(p);
                let text = std::fs::read_to_string(&full).map_err(|e| RecordError::io(&full, e))?;
                effective.body.path = Some(PathBuf::from("body.obj"));
                Some(("body.obj".to_string(), text))
            }
            _ => None,
        };
        if scene.scene.body.kind == crate::scene::BodyKind::Human {
            // A recording's scene is rebuilt elsewhere: name the body's files
            // by absolute path, and the shipped body and its motions as shipped.
            let base = scene.base_dir();
            let dir = scene.scene.body.directory(&base);
            let shipped = crate::scene::project_root().join(crate::scene::SHIPPED_BODY);
            let same = |a: &Path, b: &Path| a.canonicalize().ok().is_some_and(|a| b.canonicalize().ok().is_some_and(|b| a == b));
            effective.body.path = if same(&dir, &shipped) { None } else { Some(dir.canonicalize().unwrap_or(dir.clone())) };
            if let Some(m) = &mut effective.body.motion {
                let full = scene.scene.body.motion_path(&base, &m.path);
                m.path = match (full.parent(), full.file_name()) {
                    (Some(p), Some(f)) if same(p, &dir) => PathBuf::from(f),
                    _ => full.canonicalize().unwrap_or(full),
                };
            }
        }
        // Pattern pieces from SVG files carry the file's text: the scene rebuilds without it.
        for cl in &mut effective.cloths {
            if let Some(spec) = &mut cl.pattern {
                if let Some(file) = spec.svg.take() {
                    let full = scene.base_dir().join(&file);
                    spec.svg_text = Some(std::fs::read_to_string(&full).map_err(|e| RecordError::io(&full, e))?);
                }
            }
        }
        effective.simulation.steps = steps;
        // The dt the run took (`fit_dt` may have lowered it): a replay runs it as it was.
        effective.simulation.dt = model.sim.dt;
        effective.simulation.fit_dt = false;
        Ok(Self {
            program: "clothbench".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            git_revision: option_env!("CLOTHBENCH_GIT_REVISION").map(str::to_string),
            scene_name: scene.name.clone(),
            scene_text: scene.text.clone(),
            effective_scene: toml::to_string(&effective).map_err(|e| RecordError::io(&scene.path, e))?,
            body_obj,
            technique: technique.name().into(),
            collision: technique.collision().name().into(),
            device: technique.device(),
            stages: crate::technique::describe_stages(&technique.stages()),
            integrator: model.sim.integrator.name().to_string(),
            dt: model.sim.dt,
            steps,
            record_every,
            vertices: model.vertex_count(),
            triangles: model.triangles.len(),
        })
    }

    /// Rebuilds the scene that ran, without the original files (the OBJ body
    /// comes from the recording, written into `scratch_dir`).
    pub fn scene(&self, scratch_dir: &Path) -> Result<crate::scene::LoadedScene, crate::scene::SceneError> {
        let path = scratch_dir.join(format!("{}.toml", self.scene_name));
        if let Some((name, text)) = &self.body_obj {
            std::fs::create_dir_all(scratch_dir).and_then(|_| std::fs::write(scratch_dir.join(name), text)).map_err(|e| crate::scene::SceneError {
                file: path.display().to_string(),
                line: None,
                field: "body.path".into(),
                message: e.to_string(),
            })?;
        }
        crate::scene::LoadedScene::from_text(&self.scene_name, &path, &self.effective_scene)
    }
}

/// What a sink is handed at the start.
pub struct RunStart<'a> {
    pub description: &'a RunDescription,
    pub model: &'a Model,
    pub initial: &'a State,
    pub body: Option<&'a BodyPose>,
}

/// A destination for recorded data.
pub trait Sink {
    fn begin(&mut self, start: &RunStart) -> Result<(), RecordError>;
    fn step(&mut self, frame: &Frame) -> Result<(), RecordError>;
    /// Flushes and closes the file; called after a blow-up or an interrupt too.
    fn end(&mut self, summary: &RunSummary) -> Result<(), RecordError>;
}

/// The one recorder every run goes through.
pub struct Recorder {
    sinks: Vec<Box<dyn Sink>>,
    record_every: u64,
    /// Remade maps go out on every this-many-th recorded step.
    maps_every: u64,
    steps: u64,
    maps_logged: bool,
    pub description: Option<RunDescription>,
}

impl Recorder {
    pub fn new(sinks: Vec<Box<dyn Sink>>, record_every: u64, steps: u64) -> Self {
        Self { sinks, record_every: record_every.max(1), maps_every: DEFAULT_MAPS_EVERY, steps, maps_logged: false, description: None }
    }

    /// Log remade maps on every `k`-th recorded step (1: with every recorded
    /// step, so each recorded state has the maps that judged it).
    pub fn with_maps_every(mut self, k: u64) -> Self {
        self.maps_every = k.max(1);
        self
    }
}

impl Observer for Recorder {
    fn begin(&mut self, model: &Model, technique: &dyn Technique, initial: &State, body: Option<&BodyPose>) -> anyhow::Result<()> {
        if self.sinks.is_empty() {
            return Ok(());
        }
        let d = RunDescription::new(model, technique, self.steps, self.record_every)?;
        let start = RunStart { description: &d, model, initial, body };
        for s in &mut self.sinks {
            s.begin(&start)?;
        }
        self.description = Some(d);
        Ok(())
    }

    fn wants(&self, step: u64) -> bool {
        !self.sinks.is_empty() && (step.is_multiple_of(self.record_every) || step == self.steps)
    }

    /// Maps go out when first made, then (a moving body remakes them every
    /// step) on every `maps_every`-th recorded step.
    fn wants_maps(&self, step: u64) -> bool {
        !self.sinks.is_empty() && (!self.maps_logged || step.is_multiple_of(self.record_every * self.maps_every))
    }

    fn step(&mut self, frame: &Frame) -> anyhow::Result<()> {
        if frame.contacts.maps.is_some() {
            self.maps_logged = true;
        }
        for s in &mut self.sinks {
            s.step(frame)?;
        }
        Ok(())
    }

    fn end(&mut self, summary: &RunSummary) -> anyhow::Result<()> {
        // Close every sink even if one fails, then report the first failure.
        let mut first = None;
        for s in &mut self.sinks {
            if let Err(e) = s.end(summary) {
                first.get_or_insert(e);
            }
        }
        first.map_or(Ok(()), |e| Err(e.into()))
    }
}

/// A colour per cloth piece (a fixed palette, repeated), RGB.
pub fn piece_colour(piece: usize) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 6] = [[80, 140, 230], [230, 120, 60], [90, 180, 100], [200, 90, 180], [220, 200, 70], [70, 190, 200]];
    PALETTE[piece % PALETTE.len()]
}

/// Each cloth vertex's piece colour.
pub fn vertex_piece_colours(model: &Model) -> Vec<[u8; 3]> {
    let mut c = vec![[0u8; 3]; model.vertex_count()];
    for (k, p) in model.pieces.iter().enumerate() {
        c[p.first as usize..(p.first + p.count) as usize].fill(piece_colour(k));
    }
    c
}

/// The seams' lines at positions x: for each seam, its two sides as
/// polylines through the paired vertices (they meet once it has closed).
pub fn seam_lines(model: &Model, x: &[glam::DVec3]) -> Vec<Vec<[f32; 3]>> {
    let mut lines: Vec<Vec<[f32; 3]>> = Vec::new();
    let mut current = u32::MAX;
    for p in &model.seams {
        if p.seam != current {
            current = p.seam;
            lines.push(Vec::new());
            lines.push(Vec::new());
        }
        let n = lines.len();
        lines[n - 2].push(x[p.a as usize].as_vec3().to_array());
        lines[n - 1].push(x[p.b as usize].as_vec3().to_array());
    }
    lines
}

/// Cloth vertex normals as f32 triples.
pub fn cloth_normals(model: &Model, x: &[glam::DVec3]) -> Vec<[f32; 3]> {
    let mut n = Vec::new();
    crate::geometry::vertex_normals(x, &model.triangles, &mut n);
    n.iter().map(|v| v.as_vec3().to_array()).collect()
}

pub fn to_f32(x: &[glam::DVec3]) -> Vec<[f32; 3]> {
    x.iter().map(|v| v.as_vec3().to_array()).collect()
}
