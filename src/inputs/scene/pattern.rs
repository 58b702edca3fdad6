//! Pattern pieces in scene files: the `[cloth.pattern]` and `[cloth.wrap]`
//! tables and their checks (the outline read and checked, named edges and
//! pins inside it, the placement).

use super::validate::finite3;
use super::{ClothPiece, Key, Locator, Scene, SceneError};
use crate::pattern::{svg, to_origin, Loop, Outline, PatternError};
use glam::DVec2;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A pattern piece: a 2-D outline in metres (given here or read from an SVG
/// file's path), meshed into near-uniform triangles.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PatternSpec {
    /// Corners of the outline, [x, y] m, joined by straight edges (closed).
    #[serde(default)]
    pub outline: Vec<[f64; 2]>,
    /// Curved edges of `outline`: for edge k (corner k to k + 1), the points
    /// strictly between its corners, [x, y] m (a flattened curve); empty or
    /// missing, straight. What a GarmentCode garment's curved edges become.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub edge_curves: Vec<Vec<[f64; 2]>>,
    /// Holes, each a list of corners like `outline`.
    #[serde(default)]
    pub holes: Vec<Vec<[f64; 2]>>,
    /// An SVG file (relative to the scene file) to read the outline from, in
    /// place of `outline`: the path or shape of id `svg_id`; its first
    /// subpath is the outline, further subpaths holes. Corners are the
    /// path's nodes; curves are flattened.
    #[serde(default)]
    pub svg: Option<PathBuf>,
    #[serde(default)]
    pub svg_id: String,
    /// Metres per SVG user unit after the file's own transforms (0.001: drawn
    /// in millimetres). usvg sizes the root in CSS pixels: a file whose
    /// `width` is given in mm scales its viewBox to 96 px per inch, so give
    /// such a file 0.0254 / 96 (or a unitless width equal to its viewBox's).
    #[serde(default = "default_svg_units")]
    pub svg_units: f64,
    /// The SVG file's text, which recordings carry so they replay without the file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub svg_text: Option<String>,
    /// Target triangle edge length, m.
    pub edge_length: f64,
    /// Areal density, kg/m².
    pub density: f64,
    /// The membrane's stretch modulus, N/m (force per unit width at unit
    /// strain), in place of the cloth's per-spring `stretch`: each triangle's
    /// three edge springs are fitted to store that membrane's energy
    /// (Poisson's ratio 1/3) under any uniform strain, least squares
    /// (pattern::membrane; on an equilateral triangle exactly Van Gelder's
    /// modulus × area / length²), and summed over an edge's triangles.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stretch_modulus: Option<f64>,
    /// Bending stiffness, N·m, in place of the cloth's `bend`: each bend
    /// spring (across a shared edge, span d) gets modulus × (area of the
    /// two triangles) / d⁴.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bend_modulus: Option<f64>,
    /// Viscous damping per unit area, N·s/m³, in place of the cloth's
    /// per-vertex `damping`: each vertex gets it times the area it stands
    /// for, so the damping rate c/m is the same at any edge length.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_per_area: Option<f64>,
    /// Named runs of the outline for seams: name -> [first corner, last
    /// corner], the run going forward along the outline (wrapping past the last corner).
    #[serde(default)]
    pub edges: std::collections::BTreeMap<String, [usize; 2]>,
    /// Pinned corners (indices into the outline's corners).
    #[serde(default)]
    pub pins: Vec<usize>,
    /// Named runs of `edges` held whole, every vertex on them pinned: a
    /// clip of fixed width. A single pinned vertex carries a point load,
    /// which a membrane's elasticity makes singular (the sag under it grows
    /// as the mesh is refined); a clip's does not.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pinned_edges: Vec<String>,
    /// Outer edges (by index) held where they start along an axis until
    /// `simulation.hold_until`: GarmentCode's attachment of the edges its
    /// patterns label (`[[garment]] hold`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub held_edges: Vec<HeldEdge>,
    /// Whether the mesher lays a row of near-equilateral triangles along
    /// the boundary (pattern::BoundaryRows::Layer); absent: where the
    /// material is given by moduli (`stretch_modulus`), whose springs are
    /// derived from the mesh and must not follow its layout, not where it
    /// is given per spring (those pieces keep the mesh they were tuned on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boundary_layer: Option<bool>,
    /// The least mass of a vertex, as a share of a regular mesh vertex's
    /// (density × six equilateral triangles of side `edge_length`, a third
    /// each): selective mass scaling, as explicit solvers use. A vertex at
    /// an acute corner, a slit's tip or on a strip 1 mm wide stands for
    /// 1/20-1/100 of that area, and its springs, as stiff as any, set the
    /// stability bound. It adds 0-1.5 % to a sampled design's mass (the most
    /// where a whole piece is 1 mm wide). 0 keeps every vertex's mass as its
    /// triangles give it.
    #[serde(default = "default_mass_floor")]
    pub mass_floor: f64,
}

/// GarmentCode's generated designs: at 0.1, 12 of 50 still needed dt
/// below 0.3 ms (0.18-0.24 ms); at 0.2, none (docs/results/dress.md).
pub const DEFAULT_MASS_FLOOR: f64 = 0.2;

fn default_mass_floor() -> f64 {
    DEFAULT_MASS_FLOOR
}

/// An outer edge held along `axis` (world, normalised where the model is
/// built): its vertices keep their start's coordinate along it, free across.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HeldEdge {
    /// The outer edge, by index (corner k to k + 1).
    pub edge: usize,
    /// The world direction its vertices are held along (free across it).
    pub axis: [f64; 3],
}

fn default_svg_units() -> f64 {
    0.001
}

/// A cylinder a pattern piece starts wrapped round (see pattern::Placement::Wrap).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WrapSpec {
    /// The point on the axis at pattern height y = 0, m.
    pub origin: [f64; 3],
    /// Axis direction (the pattern's +y runs along it).
    #[serde(default = "default_wrap_axis")]
    pub axis: [f64; 3],
    /// Direction of angle 0 (made perpendicular to the axis).
    #[serde(default = "default_wrap_front")]
    pub front: [f64; 3],
    /// Cylinder radius, m; or give `clearance` instead.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// The smallest radius (to 0.2 mm) at which every vertex of the piece
    /// is at least this far outside the body at t = 0, m: the cylinder fits
    /// the body part it goes round.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clearance: Option<f64>,
    /// Angle of the piece's centre line from `front`, towards axis × front, degrees.
    #[serde(default)]
    pub angle: f64,
}

fn default_wrap_axis() -> [f64; 3] {
    [0.0, 1.0, 0.0]
}
fn default_wrap_front() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

impl PatternSpec {
    /// How the mesher meets the boundary: `boundary_layer`, else a layer for a material given by moduli.
    pub fn boundary_rows(&self) -> crate::pattern::BoundaryRows {
        if self.boundary_layer.unwrap_or(self.stretch_modulus.is_some()) {
            crate::pattern::BoundaryRows::Layer
        } else {
            crate::pattern::BoundaryRows::Lattice
        }
    }

    /// The piece's outline, checked: from `outline`/`holes`, or the SVG file (or
    /// the SVG text a recording carries). An SVG piece is moved so its bounding
    /// box's lower-left corner is the pattern's (0, 0), wherever it sits on the sheet.
    pub fn outline(&self, base: &Path) -> Result<Outline, PatternError> {
        let from_svg =
            |text: &str, file: String| svg::outline_from_svg(text, &self.svg_id, self.svg_units).map(to_origin).map_err(|e| PatternError::Svg(file, e));
        let outline = if let Some(text) = &self.svg_text {
            from_svg(text, "(carried in the recording)".into())?
        } else if let Some(file) = &self.svg {
            let full = base.join(file);
            let text = std::fs::read_to_string(&full).map_err(|e| PatternError::Read(full.display().to_string(), e.to_string()))?;
            from_svg(&text, full.display().to_string())?
        } else {
            let pts = |c: &[[f64; 2]]| c.iter().map(|p| DVec2::new(p[0], p[1])).collect::<Vec<_>>();
            let mut outer = Loop::polygon(pts(&self.outline));
            for (edge, curve) in outer.edges.iter_mut().zip(&self.edge_curves) {
                edge.between = pts(curve);
            }
            Outline { outer, holes: self.holes.iter().map(|h| Loop::polygon(pts(h))).collect() }
        };
        Ok(outline.validated()?)
    }
}

impl Scene {
    /// A pattern piece's own checks: its outline (read and checked), the
    /// mesher's settings, named edges and pins inside the outline, and its placement.
    /// Returns the outline's corner count (for the seams' checks).
    pub(super) fn validate_pattern(&self, loc: &Locator, base: &Path, ci: usize, cl: &ClothPiece, pat: &PatternSpec) -> Result<usize, SceneError> {
        use Key::{Index as I, Name as N};
        let p = |k: &'static str| [N("cloth"), I(ci), N(k)];
        let q = |k: &'static str| [N("cloth"), I(ci), N("pattern"), N(k)];
        if cl.grid != [0, 0] || cl.spacing != 0.0 || !cl.pins.is_empty() {
            return Err(loc.error(
                &p("grid"),
                "expected no grid, spacing or grid pins on a pattern piece (its mesh comes from pattern.edge_length; pins from pattern.pins)",
            ));
        }
        if cl.mass != 0.0 {
            return Err(loc.error(&p("mass"), "expected no mass on a pattern piece: give pattern.density (kg/m^2)"));
        }
        if cl.shear != 0.0 {
            return Err(loc.error(&p("shear"), "expected no shear stiffness on a pattern piece: its triangle edges (stretch springs) carry shear"));
        }
        if !(pat.edge_length.is_finite() && pat.edge_length > 0.0) {
            return Err(loc.error(&q("edge_length"), format!("expected a target edge length in metres > 0, got {}", pat.edge_length)));
        }
        if !(pat.mass_floor.is_finite() && (0.0..=1.0).contains(&pat.mass_floor)) {
            return Err(loc.error(&q("mass_floor"), format!("expected a share of a regular vertex's mass from 0 to 1, got {}", pat.mass_floor)));
        }
        if !(pat.density.is_finite() && pat.density > 0.0) {
            return Err(loc.error(&q("density"), format!("expected an areal density in kg/m^2 > 0, got {}", pat.density)));
        }
        self.validate_moduli(loc, ci, cl, pat)?;
        let source = match (&pat.svg, pat.outline.is_empty()) {
            (Some(_), false) => return Err(loc.error(&q("svg"), "expected either `outline` or `svg`, not both")),
            (None, true) if pat.svg_text.is_none() => return Err(loc.error(&q("outline"), "expected `outline` (corners [x, y] in metres) or `svg` (a file)")),
            (Some(_), true) => "svg",
            (None, true) => "svg_text",
            (None, false) => "outline",
        };
        if !pat.edge_curves.is_empty() && (source != "outline" || pat.edge_curves.len() != pat.outline.len()) {
            return Err(loc.error(&q("edge_curves"), format!("expected one list per outline edge ({}), with `outline`", pat.outline.len())));
        }
        if source != "outline" && !(pat.svg_units.is_finite() && pat.svg_units > 0.0) {
            return Err(loc.error(&q("svg_units"), format!("expected metres per SVG unit > 0, got {}", pat.svg_units)));
        }
        let outline = pat.outline(base).map_err(|e| {
            let field = match &e {
                crate::pattern::PatternError::Outline(crate::pattern::OutlineError::HoleOutside(_) | crate::pattern::OutlineError::HolesMeet(..))
                    if source == "outline" =>
                {
                    "holes"
                }
                _ => source,
            };
            loc.error(&q(field), e.to_string())
        })?;
        let area = outline.area();
        let estimate = area / (3f64.sqrt() / 4.0 * pat.edge_length * pat.edge_length) / 2.0;
        // Written to refuse a NaN too.
        if !(estimate <= 4.0e6) {
            return Err(loc.error(
                &q("edge_length"),
                format!("expected at most about 4 million vertices per piece: {} m^2 at {} m edges would make {estimate:.0}", area, pat.edge_length),
            ));
        }
        let corners = outline.outer.corners.len();
        Self::validate_runs_and_pins(loc, ci, pat, corners)?;
        if let Some(w) = &cl.wrap {
            self.validate_wrap(loc, ci, w)?;
        }
        Ok(corners)
    }

    /// A pattern piece's named runs and pins against its outline's `corners`:
    /// runs of two different corners, pinned corners among them, clips naming runs.
    fn validate_runs_and_pins(loc: &Locator, ci: usize, pat: &PatternSpec, corners: usize) -> Result<(), SceneError> {
        use Key::{Index as I, Name as N};
        for (name, run) in &pat.edges {
            if run.iter().any(|&c| c >= corners) || run[0] == run[1] {
                return Err(loc.error(
                    &[N("cloth"), I(ci), N("pattern"), N("edges"), N(name.as_str())],
                    format!("expected two different corners of the outline's {corners} (0..{corners}), got {run:?}"),
                ));
            }
        }
        for (pi, &c) in pat.pins.iter().enumerate() {
            if c >= corners {
                return Err(loc.error(&[N("cloth"), I(ci), N("pattern"), N("pins"), I(pi)], format!("expected a corner index below {corners}, got {c}")));
            }
        }
        for (pi, name) in pat.pinned_edges.iter().enumerate() {
            if !pat.edges.contains_key(name) {
                let known: Vec<&str> = pat.edges.keys().map(String::as_str).collect();
                return Err(loc.error(
                    &[N("cloth"), I(ci), N("pattern"), N("pinned_edges"), I(pi)],
                    format!(
                        "expected the name of a run in pattern.edges ({}), got {name:?}",
                        if known.is_empty() { "none named".to_string() } else { known.join(", ") }
                    ),
                ));
            }
        }
        for (hi, h) in pat.held_edges.iter().enumerate() {
            let at = |k: &'static str| [N("cloth"), I(ci), N("pattern"), N("held_edges"), I(hi), N(k)];
            if h.edge >= corners {
                return Err(loc.error(&at("edge"), format!("expected an outer edge index below {corners}, got {}", h.edge)));
            }
            let axis = glam::DVec3::from(h.axis);
            if !(axis.is_finite() && axis.length() > 1e-9) {
                return Err(loc.error(&at("axis"), format!("expected a non-zero direction, got {:?}", h.axis)));
            }
        }
        Ok(())
    }

    /// A pattern piece's material: per-spring keys or moduli, one of each
    /// pair (a stretch of some kind is required), the moduli finite and > 0.
    fn validate_moduli(&self, loc: &Locator, ci: usize, cl: &ClothPiece, pat: &PatternSpec) -> Result<(), SceneError> {
        use Key::{Index as I, Name as N};
        let pairs = [
            ("stretch", cl.stretch, "stretch_modulus", pat.stretch_modulus, "N/m"),
            ("bend", cl.bend, "bend_modulus", pat.bend_modulus, "N*m"),
            ("damping", cl.damping, "damping_per_area", pat.damping_per_area, "N*s/m^3"),
        ];
        for (key, per_spring, modulus_key, modulus, unit) in pairs {
            let at = [N("cloth"), I(ci), N("pattern"), N(modulus_key)];
            match modulus {
                Some(m) if per_spring != 0.0 => {
                    return Err(loc.error(&at, format!("expected either `{key}` ({per_spring} given) or `pattern.{modulus_key}` ({m}), not both")));
                }
                Some(m) if !(m.is_finite() && m > 0.0) => return Err(loc.error(&at, format!("expected a modulus in {unit} > 0, got {m}"))),
                None if key == "stretch" && !(per_spring > 0.0) => {
                    return Err(loc.error(
                        &[N("cloth"), I(ci), N("stretch")],
                        "expected `stretch` (N/m, every spring) or `pattern.stretch_modulus` (N/m, the membrane's)",
                    ));
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// A wrapped piece's cylinder: finite directions, the axis not along the
    /// front, a radius or a clearance (from a body there is), a finite angle.
    fn validate_wrap(&self, loc: &Locator, ci: usize, w: &WrapSpec) -> Result<(), SceneError> {
        use Key::{Index as I, Name as N};
        let r = |k: &'static str| [N("cloth"), I(ci), N("wrap"), N(k)];
        for (k, v) in [("origin", w.origin), ("axis", w.axis), ("front", w.front)] {
            if !finite3(v) {
                return Err(loc.error(&r(k), format!("expected three finite numbers, got {v:?}")));
            }
        }
        let (axis, front) = (glam::DVec3::from(w.axis), glam::DVec3::from(w.front));
        if axis.length() < 1e-9 {
            return Err(loc.error(&r("axis"), "expected a non-zero axis direction"));
        }
        if axis.normalize().cross(front.normalize_or_zero()).length() < 1e-6 {
            return Err(loc.error(&r("front"), "expected a front direction not parallel to the axis"));
        }
        match (w.radius, w.clearance) {
            (Some(radius), None) if !(radius.is_finite() && radius > 0.0) => {
                return Err(loc.error(&r("radius"), format!("expected a radius in metres > 0, got {radius}")));
            }
            (None, Some(c)) if !(c.is_finite() && c >= 0.0) => {
                return Err(loc.error(&r("clearance"), format!("expected a clearance in metres >= 0, got {c}")));
            }
            (None, Some(_)) if self.body.kind == super::BodyKind::None => {
                return Err(loc.error(&r("clearance"), "expected a body to keep clear of: give `radius` without one"));
            }
            (Some(_), None) | (None, Some(_)) => {}
            _ => return Err(loc.error(&[N("cloth"), I(ci), N("wrap")], "expected either `radius` (m) or `clearance` (m from the body)")),
        }
        if !w.angle.is_finite() {
            return Err(loc.error(&r("angle"), format!("expected an angle in degrees, got {}", w.angle)));
        }
        Ok(())
    }
}
