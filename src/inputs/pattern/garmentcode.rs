//! GarmentCode's sewing-pattern JSON (github maria-korosteleva/GarmentCode,
//! MIT), read as its own loader and box-mesh generator read it
//! (pygarment/pattern/core.py, pygarment/pattern/rotation.py,
//! pygarment/meshgen/boxmeshgen.py):
//!
//! - `pattern.panels.NAME`: `vertices` ([x, y] in the file's units,
//!   `properties.units_in_meter` of them to a metre, 100 by default), and
//!   `edges`, each `endpoints` [from, to] into `vertices`, the edges one
//!   closed loop in order (GarmentCode normalises its loops so); an edge may
//!   be curved: `curvature` a quadratic (`{"type": "quadratic", "params":
//!   [[s, t]]}`, or the older bare `[s, t]`) or cubic (`params` [[s, t], [s,
//!   t]]) Bézier whose control points are relative to the edge (start + s·e
//!   + t·perp(e), e = end − start, perp(e) = (−e.y, e.x)), or a circular
//!   arc (`{"type": "circle", "params": [radius, large_arc, right]}`, the
//!   SVG arc from start to end with radius `radius` (in the file's units,
//!   as the vertices), flags `large_arc` and sweep = `right`, as boxmeshgen
//!   draws it);
//! - `translation` [x, y, z] and `rotation` (intrinsic xyz Euler angles in
//!   degrees, Maya's convention: R = Rz·Ry·Rx): a panel point (x, y) is at
//!   R·(x, y, 0) + translation;
//! - `pattern.stitches`: pairs `[{"panel", "edge"}, {"panel", "edge"}]`, an
//!   optional third element `"right_wrong"`; by default the first edge runs
//!   reversed against the second (boxmeshgen's `swap`: the end of one meets
//!   the start of the other), with `right_wrong` both run forward.

use super::outline::OutlineEdge;
use super::{Loop, Outline};
use glam::{DMat3, DVec2, DVec3};
use serde_json::Value;

/// Points each curved edge is flattened to (the mesher resamples the
/// edges by arclength at the garment's own edge length).
const CURVE_SEGMENTS: usize = 64;

/// One panel, in metres.
#[derive(Debug, Clone)]
pub struct Panel {
    pub name: String,
    /// Its outline: corner k is the start of the file's edge k.
    pub outline: Outline,
    /// Rotation into 3-D (R·(x, y, 0)).
    pub rotation: DMat3,
    /// m.
    pub translation: DVec3,
    /// Each edge's `label`, where the file gives one (`lower_interface`, `right_collar`, ...).
    pub edge_labels: Vec<Option<String>>,
}

/// A stitch: (panel index, edge index) twice; `reverse`: the first runs
/// against the second (the format's default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stitch {
    pub a: (usize, usize),
    pub b: (usize, usize),
    pub reverse: bool,
}

#[derive(Debug, Clone)]
pub struct Pattern {
    pub panels: Vec<Panel>,
    pub stitches: Vec<Stitch>,
}

/// Where the body a pattern was placed around has its origin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyFrame {
    /// GarmentCode's: the body stands on y = 0 (its mean body 1.72 m tall).
    Feet,
    /// Garment-Pattern-Generator's older files: the origin near the waist
    /// (a skirt's top at y ≈ −5 cm, its hem at −60 cm).
    Waist,
}

/// Above this, the middle of a garment's height is on a body standing on
/// y = 0 (GarmentCode's shortest skirt's is at 0.95 m, its trousers' 0.58 m);
/// below it, on a body whose origin is at the waist (Garment-Pattern-
/// Generator's tees about +0.1 m, skirts −0.3 m, trousers −0.45 m).
const FEET_FRAME_MIN_MIDDLE: f64 = 0.35;

impl Pattern {
    /// The lowest and highest y of the placed panels' outlines, m.
    pub fn height_range(&self) -> (f64, f64) {
        let mut range = (f64::INFINITY, f64::NEG_INFINITY);
        for p in &self.panels {
            for q in p.outline.outer.points() {
                let y = (p.rotation * DVec3::new(q.x, q.y, 0.0) + p.translation).y;
                range = (range.0.min(y), range.1.max(y));
            }
        }
        range
    }

    /// Which body frame the file's placement is in, told by where the
    /// middle of the garment's height is (the files say nothing of it).
    pub fn body_frame(&self) -> BodyFrame {
        let (lo, hi) = self.height_range();
        if 0.5 * (lo + hi) >= FEET_FRAME_MIN_MIDDLE {
            BodyFrame::Feet
        } else {
            BodyFrame::Waist
        }
    }
}

/// What is wrong, at a JSON path such as `pattern.panels.front.edges[3]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}: {message}")]
pub struct GarmentCodeError {
    pub path: String,
    pub message: String,
}

fn err(path: impl Into<String>, message: impl Into<String>) -> GarmentCodeError {
    GarmentCodeError { path: path.into(), message: message.into() }
}

fn number(v: &Value, path: &str) -> Result<f64, GarmentCodeError> {
    v.as_f64().filter(|x| x.is_finite()).ok_or_else(|| err(path, format!("expected a number, got {v}")))
}

fn point(v: &Value, path: &str) -> Result<DVec2, GarmentCodeError> {
    match v.as_array().map(Vec::as_slice) {
        Some([x, y]) => Ok(DVec2::new(number(x, &format!("{path}[0]"))?, number(y, &format!("{path}[1]"))?)),
        _ => Err(err(path, format!("expected [x, y], got {v}"))),
    }
}

fn vec3(v: Option<&Value>, path: &str) -> Result<DVec3, GarmentCodeError> {
    let Some(v) = v else { return Ok(DVec3::ZERO) };
    match v.as_array().map(Vec::as_slice) {
        Some([x, y, z]) => Ok(DVec3::new(number(x, &format!("{path}[0]"))?, number(y, &format!("{path}[1]"))?, number(z, &format!("{path}[2]"))?)),
        _ => Err(err(path, format!("expected [x, y, z], got {v}"))),
    }
}

/// Maya's intrinsic xyz Euler angles (degrees) as a matrix: Rz·Ry·Rx.
pub fn euler_xyz(degrees: DVec3) -> DMat3 {
    let r = degrees * (std::f64::consts::PI / 180.0);
    DMat3::from_rotation_z(r.z) * DMat3::from_rotation_y(r.y) * DMat3::from_rotation_x(r.x)
}

/// Reads a pattern file's text. Every error names the JSON path at fault.
pub fn parse(text: &str) -> Result<Pattern, GarmentCodeError> {
    let root: Value = serde_json::from_str(text).map_err(|e| err("(json)", format!("not JSON: {e}")))?;
    let pattern = root
        .get("pattern")
        .filter(|p| p.is_object())
        .ok_or_else(|| err("pattern", "expected a GarmentCode pattern: an object with `pattern.panels` and `pattern.stitches`"))?;
    let units = match root.get("properties").and_then(|p| p.get("units_in_meter")) {
        None => 100.0,
        Some(u) => number(u, "properties.units_in_meter").and_then(|u| {
            if u > 0.0 {
                Ok(u)
            } else {
                Err(err("properties.units_in_meter", format!("expected > 0, got {u}")))
            }
        })?,
    };
    let panels_value = pattern.get("panels").and_then(Value::as_object).ok_or_else(|| err("pattern.panels", "expected an object of panels by name"))?;
    if panels_value.is_empty() {
        return Err(err("pattern.panels", "expected at least one panel"));
    }
    let panels = panels_value.iter().map(|(name, p)| panel(name, p, units)).collect::<Result<Vec<_>, _>>()?;
    let stitches_value = pattern.get("stitches").and_then(Value::as_array).ok_or_else(|| err("pattern.stitches", "expected a list of stitches"))?;
    let stitches = stitches_value.iter().enumerate().map(|(k, s)| stitch(s, &format!("pattern.stitches[{k}]"), &panels)).collect::<Result<Vec<_>, _>>()?;
    Ok(Pattern { panels, stitches })
}

fn panel(name: &str, p: &Value, units: f64) -> Result<Panel, GarmentCodeError> {
    let path = format!("pattern.panels.{name}");
    let vertices = p.get("vertices").and_then(Value::as_array).ok_or_else(|| err(format!("{path}.vertices"), "expected a list of [x, y]"))?;
    // A panel kilometres across is no garment, and its sizes overflow later checks.
    let far = super::outline::MAX_COORDINATE_M;
    let vertex = |k: usize, v: &Value| {
        let at = format!("{path}.vertices[{k}]");
        let q = point(v, &at)? / units;
        if q.abs().max_element() > far {
            return Err(err(at, format!("expected a vertex within {far} m of the panel's origin, got {q:?} m")));
        }
        Ok(q)
    };
    let vertices: Vec<DVec2> = vertices.iter().enumerate().map(|(k, v)| vertex(k, v)).collect::<Result<_, _>>()?;
    let edges = p.get("edges").and_then(Value::as_array).ok_or_else(|| err(format!("{path}.edges"), "expected a list of edges"))?;
    if edges.len() < 3 {
        return Err(err(format!("{path}.edges"), format!("expected a closed loop of at least 3 edges, got {}", edges.len())));
    }
    let mut corners = Vec::with_capacity(edges.len());
    let mut outline_edges = Vec::with_capacity(edges.len());
    let mut edge_labels = Vec::with_capacity(edges.len());
    for (k, e) in edges.iter().enumerate() {
        let here = format!("{path}.edges[{k}]");
        edge_labels.push(match e.get("label") {
            None | Some(Value::Null) => None,
            Some(Value::String(l)) => Some(l.clone()),
            Some(other) => return Err(err(format!("{here}.label"), format!("expected a string, got {other}"))),
        });
        let ends = endpoints(e, &here, vertices.len())?;
        let next = endpoints(&edges[(k + 1) % edges.len()], &format!("{path}.edges[{}]", (k + 1) % edges.len()), vertices.len())?;
        if ends[1] != next[0] {
            return Err(err(
                format!("{here}.endpoints"),
                format!("expected the edges to form one loop in order: this edge ends at vertex {}, the next starts at {}", ends[1], next[0]),
            ));
        }
        let (start, end) = (vertices[ends[0]], vertices[ends[1]]);
        corners.push(start);
        outline_edges.push(OutlineEdge { between: curve_points(e.get("curvature"), start, end, units, &format!("{here}.curvature"))? });
    }
    let outline = Outline { outer: Loop { corners, edges: outline_edges }, holes: Vec::new() };
    check_simple(&outline, &path)?;
    let rotation = euler_xyz(vec3(p.get("rotation"), &format!("{path}.rotation"))?);
    let translation = vec3(p.get("translation"), &format!("{path}.translation"))? / units;
    if translation.abs().max_element() > far {
        return Err(err(format!("{path}.translation"), format!("expected a placement within {far} m of the body's origin, got {translation:?} m")));
    }
    Ok(Panel { name: name.to_string(), outline, rotation, translation, edge_labels })
}

fn endpoints(e: &Value, path: &str, vertices: usize) -> Result<[usize; 2], GarmentCodeError> {
    let ends = e.get("endpoints").and_then(Value::as_array).ok_or_else(|| err(path, "expected an edge with `endpoints` [from, to]"))?;
    let index = |k: usize| -> Result<usize, GarmentCodeError> {
        let p = format!("{path}.endpoints[{k}]");
        let v = ends.get(k).and_then(Value::as_u64).ok_or_else(|| err(&p, "expected a vertex index"))? as usize;
        if v >= vertices {
            return Err(err(&p, format!("vertex index {v} out of range: the panel has {vertices} vertices")));
        }
        Ok(v)
    };
    if ends.len() != 2 {
        return Err(err(format!("{path}.endpoints"), format!("expected [from, to], got {} entries", ends.len())));
    }
    Ok([index(0)?, index(1)?])
}

/// The points strictly between `start` and `end` (m) of a curved edge (none
/// for a straight one); `units`: the file's units to a metre, for a circle's
/// radius (Bézier controls are relative to the edge and need none).
fn curve_points(curvature: Option<&Value>, start: DVec2, end: DVec2, units: f64, path: &str) -> Result<Vec<DVec2>, GarmentCodeError> {
    let Some(c) = curvature else { return Ok(Vec::new()) };
    let e = end - start;
    let relative = |v: &Value, p: &str| point(v, p).map(|q| start + e * q.x + DVec2::new(-e.y, e.x) * q.y);
    let kind = if c.is_array() {
        "quadratic"
    } else {
        c.get("type").and_then(Value::as_str).ok_or_else(|| err(format!("{path}.type"), "expected quadratic, cubic or circle"))?
    };
    let params =
        if c.is_array() { None } else { Some(c.get("params").and_then(Value::as_array).ok_or_else(|| err(format!("{path}.params"), "expected a list"))?) };
    let param = |k: usize| -> Result<&Value, GarmentCodeError> {
        match params {
            None => Ok(c),
            Some(p) => p.get(k).ok_or_else(|| err(format!("{path}.params"), format!("expected at least {} parameters", k + 1))),
        }
    };
    let inner = |f: &dyn Fn(f64) -> DVec2| (1..CURVE_SEGMENTS).map(|k| f(k as f64 / CURVE_SEGMENTS as f64)).collect::<Vec<_>>();
    match kind {
        "quadratic" => {
            let q = relative(param(0)?, &format!("{path}.params[0]"))?;
            Ok(inner(&|t| start * (1.0 - t).powi(2) + q * (2.0 * t * (1.0 - t)) + end * t * t))
        }
        "cubic" => {
            let (q1, q2) = (relative(param(0)?, &format!("{path}.params[0]"))?, relative(param(1)?, &format!("{path}.params[1]"))?);
            Ok(inner(&|t| start * (1.0 - t).powi(3) + q1 * (3.0 * t * (1.0 - t).powi(2)) + q2 * (3.0 * t * t * (1.0 - t)) + end * t.powi(3)))
        }
        "circle" => {
            let radius_in_file = number(param(0)?, &format!("{path}.params[0]"))?;
            let radius = radius_in_file / units;
            let flag = |k: usize| -> Result<bool, GarmentCodeError> {
                let v = param(k)?;
                v.as_bool().or_else(|| v.as_f64().map(|x| x != 0.0)).ok_or_else(|| err(format!("{path}.params[{k}]"), format!("expected a flag, got {v}")))
            };
            let (large_arc, sweep) = (flag(1)?, flag(2)?);
            let (centre, r, a0, da) = svg_arc(start, end, radius, large_arc, sweep)
                .ok_or_else(|| err(format!("{path}.params[0]"), format!("expected a radius > 0, got {radius_in_file}")))?;
            Ok(inner(&|t| centre + DVec2::from_angle(a0 + da * t) * r))
        }
        other => Err(err(format!("{path}.type"), format!("expected quadratic, cubic or circle, got {other:?}"))),
    }
}

/// An SVG arc (radii r, no rotation) from `p1` to `p2` in centre form:
/// (centre, radius, start angle, sweep angle), the radius grown where it
/// cannot span the chord (SVG implementation notes, F.6.5 and F.6.6).
fn svg_arc(p1: DVec2, p2: DVec2, radius: f64, large_arc: bool, sweep: bool) -> Option<(DVec2, f64, f64, f64)> {
    if !(radius > 0.0) || p1 == p2 {
        return None;
    }
    let h = (p1 - p2) * 0.5;
    let r = radius.max(h.length());
    let s = ((r * r - h.length_squared()) / h.length_squared()).max(0.0).sqrt() * if large_arc == sweep { -1.0 } else { 1.0 };
    let c_prime = DVec2::new(h.y, -h.x) * s;
    let centre = c_prime + (p1 + p2) * 0.5;
    let u = (h - c_prime) / r;
    let v = (-h - c_prime) / r;
    let a0 = u.y.atan2(u.x);
    let mut da = u.perp_dot(v).atan2(u.dot(v));
    if !sweep && da > 0.0 {
        da -= std::f64::consts::TAU;
    } else if sweep && da < 0.0 {
        da += std::f64::consts::TAU;
    }
    Some((centre, r, a0, da))
}

/// No two non-adjacent segments of the outline cross (a touch finer than
/// `outline::TOUCH_M` passes, as GarmentCode's own check lets it through).
fn check_simple(o: &Outline, path: &str) -> Result<(), GarmentCodeError> {
    match super::outline::first_crossing(&o.outer) {
        Some((a, b)) => Err(err(path, format!("the outline crosses itself: edges[{a}] crosses edges[{b}] (a panel must be a simple closed loop)"))),
        None => Ok(()),
    }
}

fn stitch(s: &Value, path: &str, panels: &[Panel]) -> Result<Stitch, GarmentCodeError> {
    let items = s.as_array().ok_or_else(|| err(path, "expected [{panel, edge}, {panel, edge}] (and optionally \"right_wrong\")"))?;
    if !(items.len() == 2 || items.len() == 3) {
        return Err(err(path, format!("expected two stitched edges, got {} entries", items.len())));
    }
    let side = |k: usize| -> Result<(usize, usize), GarmentCodeError> {
        let here = format!("{path}[{k}]");
        let name = items[k].get("panel").and_then(Value::as_str).ok_or_else(|| err(format!("{here}.panel"), "expected a panel name"))?;
        let pi = panels.iter().position(|p| p.name == name).ok_or_else(|| {
            let names: Vec<&str> = panels.iter().map(|p| p.name.as_str()).collect();
            err(format!("{here}.panel"), format!("no panel named {name:?} (panels: {})", names.join(", ")))
        })?;
        let edge = items[k].get("edge").and_then(Value::as_u64).ok_or_else(|| err(format!("{here}.edge"), "expected an edge index"))? as usize;
        let count = panels[pi].outline.outer.corners.len();
        if edge >= count {
            return Err(err(format!("{here}.edge"), format!("edge index {edge} out of range: panel {name:?} has {count} edges")));
        }
        Ok((pi, edge))
    };
    let reverse = match items.get(2) {
        None => true,
        Some(Value::String(s)) if s == "right_wrong" => false,
        Some(v) => return Err(err(format!("{path}[2]"), format!("expected \"right_wrong\" or nothing, got {v}"))),
    };
    Ok(Stitch { a: side(0)?, b: side(1)?, reverse })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(file: &str) -> Pattern {
        let path = crate::scene::project_root().join("scenes/garmentcode").join(file);
        parse(&std::fs::read_to_string(path).unwrap()).unwrap()
    }

    #[test]
    fn garment_pattern_generator_files_are_told_by_their_waist_frame() {
        assert_eq!(shipped("skirt_2_panels.json").body_frame(), BodyFrame::Waist);
        let (lo, hi) = shipped("skirt_2_panels.json").height_range();
        assert!(hi < 0.0 && lo > -0.8, "{lo} {hi}");
        assert_eq!(shipped("shirt_mean_specification.json").body_frame(), BodyFrame::Feet);
        assert_eq!(shipped("dress_pencil_specification.json").body_frame(), BodyFrame::Feet);
    }

    #[test]
    fn maya_euler_angles_rotate_about_x_then_y_then_z() {
        // 90° about x takes y to z; then 90° about z takes x to y.
        let r = euler_xyz(DVec3::new(90.0, 0.0, 90.0));
        assert!((r * DVec3::Y - DVec3::Z).length() < 1e-12);
        assert!((r * DVec3::X - DVec3::Y).length() < 1e-12);
    }

    /// GarmentCode writes a circle's radius in the file's units, as its
    /// vertices: a half circle of radius 10 cm across a 20 cm chord must bulge
    /// 10 cm, not 10 m (a skirt of 13,000 m² was the symptom).
    #[test]
    fn circle_radius_is_in_the_files_units() {
        let text = r#"{"properties": {"units_in_meter": 100}, "pattern": {"panels": {"p": {
            "vertices": [[0, 0], [20, 0], [10, 30]],
            "edges": [{"endpoints": [0, 1], "curvature": {"type": "circle", "params": [10, 0, 1]}},
                      {"endpoints": [1, 2]}, {"endpoints": [2, 0]}]}}, "stitches": []}}"#;
        let p = parse(text).unwrap();
        let arc = &p.panels[0].outline.outer.edges[0].between;
        let bulge = arc.iter().map(|q| q.y.abs()).fold(0.0, f64::max);
        assert!((bulge - 0.10).abs() < 1e-3, "the half circle bulges {bulge} m, expected 0.10 m");
        assert!(arc.iter().all(|q| ((*q - DVec2::new(0.1, 0.0)).length() - 0.1).abs() < 1e-9));
    }

    #[test]
    fn arcs_keep_their_radius_and_take_the_flagged_side() {
        let (p1, p2) = (DVec2::new(0.0, 0.0), DVec2::new(2.0, 0.0));
        // Radius 1 across a chord of 2: a half circle, centre at the chord's middle.
        let (c, r, _, da) = svg_arc(p1, p2, 1.0, false, true).unwrap();
        assert!((c - DVec2::new(1.0, 0.0)).length() < 1e-12 && (r - 1.0).abs() < 1e-12 && (da.abs() - std::f64::consts::PI).abs() < 1e-12);
        // A larger radius: the small arc with the sweep flag one way bulges one side, the other way the other.
        let mid = |sweep: bool| {
            let (c, r, a0, da) = svg_arc(p1, p2, 2.0, false, sweep).unwrap();
            c + DVec2::from_angle(a0 + 0.5 * da) * r
        };
        assert!(mid(true).y * mid(false).y < 0.0);
        assert!((mid(true).y.abs() - (2.0 - 3f64.sqrt())).abs() < 1e-12);
    }
}
