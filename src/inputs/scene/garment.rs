//! `[[garment]]`: a GarmentCode sewing pattern (src/inputs/pattern/garmentcode.rs)
//! dressed on the scene's body. On load each panel becomes a pattern piece
//! and each stitch a seam (the scene then checks them as its own), so a
//! recording's scene holds the pieces themselves and replays without the file.

use super::{default_seam_tolerance, Body, BodyKind, ClothPiece, PatternSpec, Scene, SceneError, Seam, SeamSide};
use crate::pattern::garmentcode::{self, BodyFrame, Panel, Pattern};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A garment from a GarmentCode pattern file, its material given once
/// (and per panel where wanted).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GarmentSpec {
    /// The pattern's JSON file, relative to the scene file.
    pub garmentcode: PathBuf,
    /// The pieces' stretch spring stiffness, N/m.
    pub stretch: f64,
    /// Bend spring stiffness, N/m.
    #[serde(default)]
    pub bend: f64,
    /// Viscous damping per vertex, N·s/m.
    #[serde(default)]
    pub damping: f64,
    /// Areal density, kg/m².
    pub density: f64,
    /// Target triangle edge length, m.
    pub edge_length: f64,
    /// From the pattern's body frame (after `properties.units_in_meter`)
    /// to ours: a point p goes to offset + scale·p.
    #[serde(default = "default_scale")]
    pub scale: f64,
    /// m. Absent: where the pattern's own body frame puts it on this
    /// scene's body (`default_offset`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset: Option<[f64; 3]>,
    /// Every stitch's seam pull, N/m (absent: per unit of each pair's
    /// mass, as a scene seam's), and closing gap, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seam_stiffness: Option<f64>,
    #[serde(default = "default_seam_tolerance")]
    pub seam_tolerance: f64,
    /// Every stitch's closing gap where three or more of its vertices meet
    /// (`[[seam]] junction_tolerance`), m. Absent: `seam_tolerance`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub junction_tolerance: Option<f64>,
    /// How the stitches are sewn: `forces` (the paper's seaming forces pull
    /// each gap shut) or `collapse` (GarmentCode's start: each stitched pair
    /// one point from the first step, the cloth relaxed into place).
    #[serde(default)]
    pub sewing: Sewing,
    /// Edge labels whose edges are held where they start until
    /// `simulation.hold_until` (GarmentCode's attachment constraint; its
    /// defaults hold all four it knows): `lower_interface` and
    /// `strapless_top` at their height, `right_collar` and `left_collar`
    /// at their sideways place. Empty: none held.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub hold: Vec<String>,
    /// Lift the whole garment against gravity, by the least (up to 15 cm)
    /// that takes the straight line between every stitched pair 3 cm clear
    /// of the body where a lift can: GarmentCode places panels for its own
    /// start (each stitch collapsed to its midpoint), so a shoulder seam's
    /// two ends face each other through the shoulder, and pulled shut from
    /// there by the seaming forces the strap slides down the chest and the
    /// seam closes under the arm. The summary says how far it went.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub clear_seam_lines: bool,
    /// Roll each flat panel onto the cylinder touching its plane, before
    /// the lift and before sewing: a panel facing the body's vertical
    /// centre line (a torso's, a skirt's) about that line, any other (a
    /// sleeve beside the arm) about the limb behind it. Lengths are kept
    /// (it starts unstrained) and its side edges come round towards the
    /// edges they are sewn to; a rolled panel that would start through
    /// another, or that cannot be moved clear of the body, is left flat. The summary says which panels, about what, at
    /// what radius.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub wrap_round_body: bool,
    /// Per panel (by its name in the file): what differs from the above.
    #[serde(default)]
    pub panels: BTreeMap<String, PanelMaterial>,
}

/// The edge labels GarmentCode attaches (assets/Sim_props/default_sim_props.yaml,
/// `attachment_label_names`) and the world axis each is held along
/// (pygarment/meshgen/garment.py: the waist vertically, the collars sideways).
pub const HOLD_LABELS: [(&str, [f64; 3]); 4] =
    [("lower_interface", [0.0, 1.0, 0.0]), ("right_collar", [1.0, 0.0, 0.0]), ("left_collar", [1.0, 0.0, 0.0]), ("strapless_top", [0.0, 1.0, 0.0])];

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Sewing {
    #[default]
    Forces,
    Collapse,
}

/// A panel's own material, where it differs from its garment's.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PanelMaterial {
    pub stretch: Option<f64>,
    pub bend: Option<f64>,
    pub damping: Option<f64>,
    pub density: Option<f64>,
    pub edge_length: Option<f64>,
}

fn default_scale() -> f64 {
    1.0
}

/// The shipped MakeHuman body's waist height at its 1.75 m, m (0.82 m round
/// there; scenes/gc-skirt.toml).
const MAKEHUMAN_WAIST_LEVEL: f64 = 1.08;

/// How far above the waist Garment-Pattern-Generator's frame has its
/// origin, m: its skirts' tops, cut to the waist, are 5 cm below it
/// (skirt_2_panels: y = −5.0 cm at the top, a 0.80 m waist).
const WAIST_FRAME_ORIGIN_ABOVE_WAIST: f64 = 0.05;

/// Where a pattern goes when its garment gives no `offset`. GarmentCode's
/// feet-at-0 frame: unmoved on a GarmentCode body, 4 cm forward on any other
/// (the MakeHuman body's torso is about 4 cm further forward than
/// GarmentCode's mean body's). Garment-Pattern-Generator's waist frame:
/// lifted so its origin is `WAIST_FRAME_ORIGIN_ABOVE_WAIST` above the
/// waist of a GarmentCode body (its measurements) or of the shipped
/// MakeHuman body; on any other body it has no default, and the message
/// says what to give.
fn default_offset(frame: BodyFrame, body: &Body) -> Result<[f64; 3], String> {
    let garmentcode_body = (body.kind == BodyKind::Garmentcode).then(|| super::garmentcode_bodies::find(body.garmentcode_name())).transpose()?;
    let makehuman = body.kind == BodyKind::Human && body.path.is_none();
    match (frame, garmentcode_body) {
        (BodyFrame::Feet, Some(_)) => Ok([0.0; 3]),
        (BodyFrame::Feet, None) => Ok([0.0, 0.0, 0.04]),
        (BodyFrame::Waist, Some(b)) => Ok([0.0, b.waist_level + WAIST_FRAME_ORIGIN_ABOVE_WAIST, 0.0]),
        (BodyFrame::Waist, None) if makehuman => Ok([0.0, MAKEHUMAN_WAIST_LEVEL * body.height / 1.75 + WAIST_FRAME_ORIGIN_ABOVE_WAIST, 0.02]),
        (BodyFrame::Waist, None) => {
            Err("the pattern is placed around a body whose origin is at the waist (Garment-Pattern-Generator's frame), and this body has no measured waist: \
             give offset = [x, y, z] with y the waist's height in metres, or dress it on a GarmentCode body (`[body] kind = \"garmentcode\"`)"
                .into())
        }
    }
}

impl Scene {
    /// Replaces every `[[garment]]` with its pieces and seams, after the
    /// scene's own. A file that is not such a pattern is refused naming the
    /// file and the JSON path; a per-panel entry naming no panel, naming the scene key.
    pub(super) fn expand_garments(&mut self, scene_file: &str, base: &Path) -> Result<(), SceneError> {
        for (gi, g) in std::mem::take(&mut self.garments).into_iter().enumerate() {
            check_numbers(&g).map_err(|(field, message)| SceneError {
                file: scene_file.to_string(),
                line: None,
                field: format!("garment[{gi}].{field}"),
                message,
            })?;
            let file = base.join(&g.garmentcode);
            let at = |field: String, message: String| SceneError { file: file.display().to_string(), line: None, field, message };
            let text = std::fs::read_to_string(&file).map_err(|e| at("(file)".into(), format!("cannot read the GarmentCode pattern: {e}")))?;
            let pattern = garmentcode::parse(&text).map_err(|e| at(e.path, e.message))?;
            if let Some(name) = g.panels.keys().find(|n| !pattern.panels.iter().any(|p| &p.name == *n)) {
                let names: Vec<&str> = pattern.panels.iter().map(|p| p.name.as_str()).collect();
                return Err(SceneError {
                    file: scene_file.to_string(),
                    line: None,
                    field: format!("garment[{gi}].panels.{name}"),
                    message: format!("no panel {name:?} in {} (panels: {})", file.display(), names.join(", ")),
                });
            }
            if let Some((hi, l)) = g.hold.iter().enumerate().find(|(_, l)| !HOLD_LABELS.iter().any(|(n, _)| n == l)) {
                let names: Vec<&str> = HOLD_LABELS.iter().map(|(n, _)| *n).collect();
                return Err(SceneError {
                    file: scene_file.to_string(),
                    line: None,
                    field: format!("garment[{gi}].hold[{hi}]"),
                    message: format!("expected one of the labels GarmentCode holds ({}), got {l:?}", names.join(", ")),
                });
            }
            let offset = match g.offset {
                Some(o) => o,
                None => default_offset(pattern.body_frame(), &self.body).map_err(|message| SceneError {
                    file: scene_file.to_string(),
                    line: None,
                    field: format!("garment[{gi}].offset"),
                    message: format!("{}: {message}", file.display()),
                })?,
            };
            self.add_garment(&g, &pattern, offset);
        }
        Ok(())
    }

    fn add_garment(&mut self, g: &GarmentSpec, pattern: &Pattern, offset: [f64; 3]) {
        let first = self.cloths.len();
        for panel in &pattern.panels {
            self.cloths.push(piece(g, panel, offset));
        }
        for st in &pattern.stitches {
            let side = |(p, e): (usize, usize)| {
                let corners = pattern.panels[p].outline.outer.corners.len();
                SeamSide { cloth: self.cloths[first + p].name.clone(), edge: None, corners: Some([e, (e + 1) % corners]) }
            };
            self.seams.push(Seam {
                a: side(st.a),
                b: side(st.b),
                stiffness: g.seam_stiffness,
                tolerance: g.seam_tolerance,
                junction_tolerance: g.junction_tolerance,
                reverse: st.reverse,
                match_vertices: true,
                collapse: g.sewing == Sewing::Collapse,
            });
        }
    }
}

/// The garment's own numbers, checked before they are copied into its
/// pieces and seams, whose checks would name `cloth[i]` or `seam[i]`, keys
/// the scene does not have: (field, message) of the first that is wrong.
fn check_numbers(g: &GarmentSpec) -> Result<(), (&'static str, String)> {
    let positive = [
        ("stretch", Some(g.stretch), "a stretch stiffness in N/m"),
        ("density", Some(g.density), "an areal density in kg/m²"),
        ("edge_length", Some(g.edge_length), "an edge length in metres"),
        ("scale", Some(g.scale), "a scale factor"),
        ("seam_tolerance", Some(g.seam_tolerance), "a seam tolerance in metres"),
        ("junction_tolerance", g.junction_tolerance, "a junction tolerance in metres"),
        ("seam_stiffness", g.seam_stiffness, "a seam stiffness in N/m"),
    ];
    for (field, value, what) in positive {
        if let Some(v) = value.filter(|v| !(v.is_finite() && *v > 0.0)) {
            return Err((field, format!("expected {what} > 0, got {v}")));
        }
    }
    for (field, v, what) in [("bend", g.bend, "a bend stiffness in N/m"), ("damping", g.damping, "a damping in N·s/m")] {
        if !(v.is_finite() && v >= 0.0) {
            return Err((field, format!("expected {what} >= 0, got {v}")));
        }
    }
    Ok(())
}

/// A panel as a pattern piece placed flat where the file puts it, mapped
/// into the body's frame: (x, y) at offset + scale·(R·(x, y, 0) + translation).
fn piece(g: &GarmentSpec, panel: &Panel, offset: [f64; 3]) -> ClothPiece {
    let m = g.panels.get(&panel.name).cloned().unwrap_or_default();
    let s = g.scale;
    let xy = |p: glam::DVec2| [p.x * s, p.y * s];
    let outer = &panel.outline.outer;
    let origin = DVec3::from(offset) + panel.translation * s;
    ClothPiece {
        name: panel.name.clone(),
        grid: [0, 0],
        spacing: 0.0,
        origin: origin.to_array(),
        u_axis: (panel.rotation * DVec3::X).to_array(),
        v_axis: (panel.rotation * DVec3::Y).to_array(),
        mass: 0.0,
        stretch: m.stretch.unwrap_or(g.stretch),
        shear: 0.0,
        bend: m.bend.unwrap_or(g.bend),
        damping: m.damping.unwrap_or(g.damping),
        pins: Vec::new(),
        pattern: Some(PatternSpec {
            outline: outer.corners.iter().map(|&c| xy(c)).collect(),
            edge_curves: outer.edges.iter().map(|e| e.between.iter().map(|&c| xy(c)).collect()).collect(),
            holes: Vec::new(),
            svg: None,
            svg_id: String::new(),
            svg_units: 0.001,
            svg_text: None,
            edge_length: m.edge_length.unwrap_or(g.edge_length),
            density: m.density.unwrap_or(g.density),
            stretch_modulus: None,
            bend_modulus: None,
            damping_per_area: None,
            edges: BTreeMap::new(),
            pins: Vec::new(),
            pinned_edges: Vec::new(),
            held_edges: held_edges(g, panel),
            boundary_layer: None,
            mass_floor: super::pattern::DEFAULT_MASS_FLOOR,
        }),
        wrap: None,
        garment: Some(g.garmentcode.display().to_string()),
        clear_seam_lines: g.clear_seam_lines,
        wrap_round_body: g.wrap_round_body,
    }
}

/// The panel's edges whose label the garment holds, each along its label's axis.
fn held_edges(g: &GarmentSpec, panel: &Panel) -> Vec<super::HeldEdge> {
    let axis = |label: &str| HOLD_LABELS.iter().find(|(n, _)| *n == label).map(|(_, a)| *a);
    panel
        .edge_labels
        .iter()
        .enumerate()
        .filter_map(|(edge, l)| l.as_deref().filter(|l| g.hold.iter().any(|h| h == l)).and_then(axis).map(|axis| super::HeldEdge { edge, axis }))
        .collect()
}
