//! `clothbench dress PATTERN.json`: the scene that dresses one GarmentCode
//! pattern on a body with no per-garment key: the pattern where its own
//! frame puts it (src/inputs/scene/garment.rs), sewn in zero gravity with the
//! bounded seam pull, panels that start against the body moved out, a dt
//! that fits the assembled stability bound, run to rest as long as
//! GarmentCode waits (40 s simulated) and judged as it judges, seams included.

use crate::scene::{self, garmentcode_bodies, CollisionMethod};
use std::path::{Path, PathBuf};

/// The human body `--body` names besides GarmentCode's.
pub const MAKEHUMAN: &str = "makehuman";

/// How long a dress waits for rest, s: GarmentCode's `max_sim_steps`
/// (2,400 frames) at its 60 frames a second.
pub const MAX_TIME_S: f64 = 40.0;

/// Steps between judged steps: one of GarmentCode's frames (1/60 s, where it
/// looks for rest) at the dress's dt of 0.3 ms. A judged step (readback,
/// ground truth against the body, self-intersections, all on the host)
/// costs about one cpu step of the garment, but tens of GPU steps: judged
/// every 10th step, `dress_pencil`'s first simulated second took 27.7 s of
/// wall time on t3, every 56th 15.5 s (H200, 2026-12-25,
/// docs/results/nvidia-h200/2026-12-25-4-tests-and-sample-t3/).
pub const CHECK_EVERY: u64 = 56;

/// The one fabric a dress uses unless told otherwise: the cotton-like
/// shirting the shipped GarmentCode scenes dress with (stretch N/m a
/// spring at 2 cm edges, bend N/m, damping N·s/m a vertex, kg/m², m).
/// GarmentCode's own default (its sim props' `garment_tri_ke` 10⁴,
/// `garment_edge_ke` 1, `fabric_density` 1) is for its XPBD triangle
/// model and has no exact equivalent in these springs.
pub const FABRIC: Fabric = Fabric { stretch: 60.0, bend: 0.3, damping: 0.002, density: 0.15, edge_length: 0.02 };

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fabric {
    pub stretch: f64,
    pub bend: f64,
    pub damping: f64,
    pub density: f64,
    pub edge_length: f64,
}

/// Where three or more stitched vertices meet (a shoulder's front, back and
/// sleeve), m: GarmentCode's shirt rolled onto mean_all came to rest with
/// every seam closed but its two shoulder junctions, 3-5 mm apart with the
/// cloth at its strain limit; closing those at 6 mm dressed it (pairs keep
/// the 4 mm tolerance: at 10 mm for every pair, looser seams closed by
/// holding the cloth past its limit, docs/results/dress.md).
const JUNCTION_TOLERANCE: f64 = 0.006;

/// Every stitch's pull, N/m: the shipped GarmentCode scenes'. Bounded by the
/// sewing speed it cannot slam; the per-mass default (about 15 N/m on this
/// fabric's vertices) left the two-panel skirt's waist pairs open on
/// mean_female where this closes them (measured, docs/results/dress.md).
pub const SEAM_STIFFNESS: f64 = 10.0;

impl DressSpec {
    /// `pattern` on `body` with the shipped fabric, no edge held.
    pub fn new(pattern: PathBuf, body: String, collision: CollisionMethod, sewing: scene::Sewing, max_time_s: f64) -> Self {
        Self { pattern, body, collision, fabric: FABRIC, sewing, hold: Hold::None, placement: Placement::default(), max_time_s }
    }
}

/// Which labelled edges a dress holds where they start (`[[garment]] hold`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Hold {
    /// None: the paper's start.
    #[default]
    None,
    /// GarmentCode's default: the four labels it attaches, for its 400 frames
    /// (`simulation.hold_until`, 6.67 s).
    Garmentcode,
}

/// Where a dress starts the garment (`[[garment]] wrap_round_body`,
/// `clear_seam_lines`). Rolled onto the body and lifted by default: with
/// junctions closing at 6 mm, GarmentCode's own shirt dresses on mean_all
/// and on the MakeHuman body that way, and did not lifted alone (its
/// underarm seams stayed 8-10 cm open); lifting alone, against as given,
/// dressed 4 of the 6 sampled designs both placements finished, where as
/// given dressed 2 (docs/results/dress.md).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Placement {
    /// Where the pattern puts it (panels inside the body still moved out).
    AsGiven,
    /// Lifted by the least that takes its seams' straight lines 3 cm clear of the body.
    ClearSeamLines,
    /// Each flat panel rolled onto the body (round its centre line, a sleeve round its arm; lengths kept), then lifted as clear-seam-lines.
    #[default]
    WrapRoundBody,
}

/// What to dress, and on what.
#[derive(Debug, Clone)]
pub struct DressSpec {
    pub pattern: PathBuf,
    /// A GarmentCode body's name, `makehuman`, or a scene (shipped name or file) whose `[body]` to take.
    pub body: String,
    pub collision: CollisionMethod,
    pub fabric: Fabric,
    pub sewing: scene::Sewing,
    pub hold: Hold,
    pub placement: Placement,
    /// Simulated seconds to wait for rest at most.
    pub max_time_s: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum DressError {
    #[error("--body: no body or scene named {name:?} (bodies: {}; or a scene: a shipped one's name, or a scene file with a [body])", .shipped.join(", "))]
    UnknownBody { name: String, shipped: Vec<String> },
    #[error("{file}: {message}")]
    File { file: String, message: String },
}

/// The bodies `--body` takes by name: GarmentCode's, then MakeHuman's.
pub fn body_names() -> Vec<String> {
    let mut names = garmentcode_bodies::shipped_names();
    names.push(MAKEHUMAN.into());
    names
}

/// The scene's `[body]` table for `--body NAME`.
fn body_table(name: &str) -> Result<String, DressError> {
    if garmentcode_bodies::shipped_names().iter().any(|n| n == name) {
        return Ok(format!("[body]\nkind = \"garmentcode\"\nname = {}\n", quoted(name)));
    }
    if name == MAKEHUMAN {
        // Its A pose: arms down and out as GarmentCode's bodies stand.
        return Ok("[body]\nkind = \"human\"\nnamed_pose = \"a_pose\"\n".into());
    }
    let path = scene::resolve(name);
    if !(path.is_file() && path.extension().is_some_and(|e| e == "toml")) {
        return Err(DressError::UnknownBody { name: name.into(), shipped: body_names() });
    }
    let file = path.display().to_string();
    let bad = |message: String| DressError::File { file: file.clone(), message };
    let text = std::fs::read_to_string(&path).map_err(|e| bad(format!("cannot read the scene: {e}")))?;
    let mut doc: toml_edit::DocumentMut = text.parse().map_err(|e| bad(format!("not TOML: {e}")))?;
    let Some(body) = doc.get_mut("body").and_then(|b| b.as_table_mut()) else {
        return Err(bad("expected a [body] table to dress the pattern on".into()));
    };
    // Its files, relative to that scene, named absolutely.
    if let Some(p) = body.get("path").and_then(|p| p.as_str()).map(PathBuf::from) {
        let full = path.parent().unwrap_or(Path::new("")).join(p);
        body["path"] = toml_edit::value(full.canonicalize().unwrap_or(full).display().to_string());
    }
    let mut out = toml_edit::DocumentMut::new();
    out["body"] = toml_edit::Item::Table(body.clone());
    Ok(out.to_string())
}

fn quoted(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// The scene text that dresses `spec.pattern` (named absolutely, so the
/// scene can be written anywhere).
pub fn scene_text(spec: &DressSpec) -> Result<String, DressError> {
    let pattern = spec
        .pattern
        .canonicalize()
        .map_err(|e| DressError::File { file: spec.pattern.display().to_string(), message: format!("cannot read the pattern: {e}") })?;
    let body = body_table(&spec.body)?;
    let f = spec.fabric;
    let dt = 0.0003;
    let steps = (spec.max_time_s / dt).ceil() as u64;
    let stem = pattern.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    Ok(format!(
        r#"description = {description}

# Written by `clothbench dress`: sewn in zero gravity for 0.5 s (seams pull
# at most at simulation.sewing_speed, 5 m/s by default), then run to rest for
# up to {max} s.
[simulation]
dt = {dt}
steps = {steps}
integrator = "symplectic_euler"
gravity_from = 0.5
velocity_passes = 16
fit_dt = true

[collision]
method = "{collision}"
friction_coefficient = 0.3
offset = 0.003
map_resolution = 256
ray_length = 0.004

{body}
[[garment]]
garmentcode = {pattern}
stretch = {stretch}
bend = {bend}
damping = {damping}
density = {density}
edge_length = {edge_length}
seam_stiffness = {seam_stiffness}
seam_tolerance = 0.004
junction_tolerance = {junction_tolerance}
sewing = "{sewing}"
{hold}{placement}"#,
        description = quoted(&format!("{stem} dressed on {} by clothbench dress", spec.body)),
        max = spec.max_time_s,
        collision = spec.collision.name(),
        pattern = quoted(&pattern.display().to_string()),
        stretch = f.stretch,
        bend = f.bend,
        damping = f.damping,
        density = f.density,
        edge_length = f.edge_length,
        seam_stiffness = SEAM_STIFFNESS,
        junction_tolerance = JUNCTION_TOLERANCE,
        sewing = match spec.sewing {
            scene::Sewing::Forces => "forces",
            scene::Sewing::Collapse => "collapse",
        },
        placement = match spec.placement {
            Placement::AsGiven => "",
            Placement::ClearSeamLines => "clear_seam_lines = true\n",
            Placement::WrapRoundBody => "clear_seam_lines = true\nwrap_round_body = true\n",
        },
        hold = match spec.hold {
            Hold::None => String::new(),
            Hold::Garmentcode => {
                let labels: Vec<String> = scene::HOLD_LABELS.iter().map(|(l, _)| quoted(l)).collect();
                format!("hold = [{}]\n", labels.join(", "))
            }
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(body: &str) -> DressSpec {
        let pattern = scene::scenes_dir().join("garmentcode/skirt_2_panels.json");
        DressSpec::new(pattern, body.into(), CollisionMethod::Exact, scene::Sewing::Forces, MAX_TIME_S)
    }

    #[test]
    fn a_dress_scene_loads_on_every_named_body() {
        for name in body_names() {
            let text = scene_text(&spec(&name)).unwrap();
            let loaded = scene::LoadedScene::from_text("dress", Path::new("/tmp/dress.toml"), &text).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"));
            assert_eq!(loaded.scene.cloths.len(), 2, "{name}");
            assert!(loaded.scene.simulation.fit_dt);
        }
    }

    #[test]
    fn a_dress_that_holds_holds_garmentcodes_four_labels() {
        let mut s = spec("mean_all");
        s.hold = Hold::Garmentcode;
        let text = scene_text(&s).unwrap();
        assert!(text.contains("hold = [\"lower_interface\", \"right_collar\", \"left_collar\", \"strapless_top\"]"), "{text}");
        let loaded = scene::LoadedScene::from_text("dress", Path::new("/tmp/dress.toml"), &text).unwrap();
        assert_eq!(loaded.scene.simulation.hold_until, 400.0 / 60.0);
        assert!(!scene_text(&spec("mean_all")).unwrap().contains("hold ="));
    }

    /// Rolled and lifted is the dress's default and goes into the scene it
    /// writes, with the junctions' 6 mm; lifted writes no roll; as given writes neither.
    #[test]
    fn the_placement_reaches_the_garment() {
        let rolled = scene::LoadedScene::from_text("dress", Path::new("/tmp/dress.toml"), &scene_text(&spec("mean_all")).unwrap()).unwrap();
        assert!(rolled.scene.cloths.iter().all(|c| c.clear_seam_lines && c.wrap_round_body));
        assert!(rolled.scene.seams.iter().all(|s| s.junction_tolerance == Some(JUNCTION_TOLERANCE) && s.tolerance == 0.004));
        let mut s = spec("mean_all");
        s.placement = Placement::ClearSeamLines;
        let lifted = scene::LoadedScene::from_text("dress", Path::new("/tmp/dress.toml"), &scene_text(&s).unwrap()).unwrap();
        assert!(lifted.scene.cloths.iter().all(|c| c.clear_seam_lines && !c.wrap_round_body));
        s.placement = Placement::AsGiven;
        let text = scene_text(&s).unwrap();
        assert!(!text.contains("clear_seam_lines") && !text.contains("wrap_round_body"), "{text}");
    }

    #[test]
    fn a_scenes_body_is_taken_from_it() {
        let text = scene_text(&spec("gc-shirt")).unwrap();
        assert!(text.contains("kind = \"human\"") && text.contains("a_pose"), "{text}");
    }

    #[test]
    fn an_unknown_body_lists_the_named_ones() {
        let e = scene_text(&spec("mean_al")).unwrap_err().to_string();
        assert!(e.contains("\"mean_al\"") && e.contains("mean_all, mean_all_apart, mean_all_tpose, mean_female, mean_male, makehuman"), "{e}");
    }
}
