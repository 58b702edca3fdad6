//! Loading a scene: the file read (with `--set` settings applied to its
//! text), parsed, its garments expanded, validated; and where shipped scenes are.

use super::locate::{line_of, Locator};
use super::{garmentcode_bodies, set, BodyKind, Scene, SceneError};
use std::path::{Path, PathBuf};

/// A scene with the text it was parsed from, so recordings can carry it.
#[derive(Debug, Clone)]
pub struct LoadedScene {
    pub name: String,
    pub path: PathBuf,
    pub text: String,
    pub scene: Scene,
}

impl LoadedScene {
    /// Reads and validates a scene file.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let text = Self::read(path)?;
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Self::from_text(&name, path, &text)
    }

    /// Reads a scene file with `settings` applied to its text, then validates
    /// the effective scene (a bad value gets the scene's own message, naming
    /// the field); the text it carries is the effective one.
    pub fn load_with(path: &Path, settings: &[set::Setting]) -> Result<Self, SceneError> {
        if settings.is_empty() {
            return Self::load(path);
        }
        let base = Self::read(path)?;
        let text =
            set::apply(&base, settings).map_err(|message| SceneError { file: path.display().to_string(), line: None, field: "(--set)".into(), message })?;
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Self::from_text(&name, path, &text)
    }

    fn read(path: &Path) -> Result<String, SceneError> {
        std::fs::read_to_string(path).map_err(|e| SceneError {
            file: path.display().to_string(),
            line: None,
            field: "(file)".into(),
            message: format!("cannot read scene file: {e}"),
        })
    }

    /// Parses scene text; `path` is used for messages and to resolve OBJ paths.
    pub fn from_text(name: &str, path: &Path, text: &str) -> Result<Self, SceneError> {
        let file = path.display().to_string();
        let mut scene: Scene = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of(text, s.start));
            SceneError { file: file.clone(), line, field: "(syntax)".into(), message: e.message().trim().to_string() }
        })?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        if scene.body.kind == BodyKind::Garmentcode {
            // Before the garments, which are placed by it.
            garmentcode_bodies::find(scene.body.garmentcode_name()).map_err(|message| SceneError {
                file: file.clone(),
                line: None,
                field: "body.name".into(),
                message,
            })?;
        }
        scene.expand_garments(&file, &base)?;
        let locator = Locator { file: &file, text, doc: toml_edit::ImDocument::parse(text.to_string()).ok() };
        scene.validate(&locator, &base)?;
        Ok(Self { name: name.to_string(), path: path.to_path_buf(), text: text.to_string(), scene })
    }

    /// The files the scene reads besides its own text, that exist: the body
    /// (an OBJ, a human's mesh, rig and poses, a GarmentCode body), its motion
    /// and retargeting map, each piece's SVG or GarmentCode pattern. What a
    /// run's result depends on beyond the scene text (a sweep job's identity hashes them).
    pub fn input_files(&self) -> Vec<PathBuf> {
        let base = self.base_dir();
        let body = &self.scene.body;
        let mut files = match body.kind {
            BodyKind::Obj => body.path.iter().map(|p| base.join(p)).collect(),
            BodyKind::Human => ["body.obj", "rig.json", "poses.toml"].iter().map(|f| body.directory(&base).join(f)).collect(),
            BodyKind::Garmentcode => garmentcode_bodies::find(body.garmentcode_name()).map(|b| vec![b.obj]).unwrap_or_default(),
            _ => Vec::new(),
        };
        if let Some(m) = &body.motion {
            files.push(body.motion_path(&base, &m.path));
            files.extend(m.retarget.iter().map(|r| body.motion_path(&base, r)));
        }
        for c in &self.scene.cloths {
            files.extend(c.pattern.as_ref().and_then(|p| p.svg.as_ref()).map(|svg| base.join(svg)));
            files.extend(c.garment.as_ref().map(|g| base.join(g)));
        }
        files.sort();
        files.dedup();
        files.retain(|f| f.is_file());
        files
    }

    /// Directory OBJ paths are resolved against.
    pub fn base_dir(&self) -> PathBuf {
        self.path.parent().map(Path::to_path_buf).unwrap_or_default()
    }
}

/// Directory of the shipped scenes.
pub fn scenes_dir() -> PathBuf {
    project_root().join("scenes")
}

/// The project root: `CLOTHBENCH_ROOT`, else the working directory when it
/// holds `scenes/` (a binary carried to another machine), else the source tree.
pub fn project_root() -> PathBuf {
    if let Some(r) = std::env::var_os("CLOTHBENCH_ROOT") {
        return PathBuf::from(r);
    }
    if Path::new("scenes").is_dir() && Path::new("shaders").is_dir() {
        return std::env::current_dir().unwrap_or_default();
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Resolves a scene argument: a path to a file, or the name of a shipped scene.
pub fn resolve(arg: &str) -> PathBuf {
    let p = PathBuf::from(arg);
    if p.is_file() {
        return p;
    }
    let shipped = scenes_dir().join(format!("{arg}.toml"));
    if shipped.is_file() {
        shipped
    } else {
        p
    }
}

/// Shipped scenes as (name, description), sorted by name.
pub fn shipped() -> Vec<(String, Result<String, SceneError>)> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(scenes_dir()) {
        for e in rd.flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "toml") {
                let name = p.file_stem().unwrap().to_string_lossy().into_owned();
                out.push((name, LoadedScene::load(&p).map(|s| s.scene.description)));
            }
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}
