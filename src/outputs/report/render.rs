//! A picture of a recorded step, rendered headless from the recording: the
//! cloth (a colour per piece when it has several) and the body as shaded
//! triangles (orthographic three-quarter view, painter's order), and the
//! seam pairs still apart as red lines, in an SVG that any browser or the
//! README shows.

use crate::model::Model;
use crate::record::reader::{RecordedStep, Recording};
use glam::DVec3;
use std::fmt::Write as _;

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("--step {asked}: the recording holds positions for steps {held}")]
    NoSuchStep { asked: u64, held: String },
    #[error("the recording holds no positions")]
    Empty,
    #[error("recorded step {step} holds {positions} positions, but the scene has {vertices} vertices")]
    Shape { step: u64, positions: usize, vertices: usize },
}

/// The recorded step `step` (the last recorded one by default), checked against the scene.
fn recorded_step<'a>(rec: &'a Recording, model: &Model, step: Option<u64>) -> Result<&'a RecordedStep, RenderError> {
    let recorded = match step {
        Some(s) => rec.steps.iter().find(|r| r.step == s).ok_or_else(|| RenderError::NoSuchStep {
            asked: s,
            held: match (rec.steps.first(), rec.steps.last()) {
                (Some(a), Some(b)) => format!("{} to {} ({} recorded)", a.step, b.step, rec.steps.len()),
                _ => "none".into(),
            },
        })?,
        None => rec.steps.last().ok_or(RenderError::Empty)?,
    };
    if recorded.positions.len() != model.vertex_count() {
        return Err(RenderError::Shape { step: recorded.step, positions: recorded.positions.len(), vertices: model.vertex_count() });
    }
    Ok(recorded)
}

/// The orthographic camera: looking down at the scene from the front right, y up.
struct View {
    eye: DVec3,
    right: DVec3,
    up: DVec3,
    forward: DVec3,
}

/// A projected triangle: its depth, its corners and its fill.
type Drawn = (f64, [(f64, f64); 3], String);

impl View {
    fn new() -> Self {
        let eye = DVec3::new(0.9, 0.75, 1.6).normalize();
        let forward = -eye;
        let right = forward.cross(DVec3::Y).normalize();
        Self { eye, right, up: right.cross(forward), forward }
    }

    /// (horizontal, vertical, depth) of a world point.
    fn project(&self, p: DVec3) -> (f64, f64, f64) {
        (p.dot(self.right), p.dot(self.up), p.dot(self.forward))
    }

    /// Triangle abc shaded from colour `base` (a two-sided headlight with
    /// ambient); `bias` (m) pushes it back in the painter's order: the cloth
    /// lies on the body (an offset apart), whose larger triangles would
    /// otherwise sort in front of it by their centroids.
    fn triangle(&self, a: DVec3, b: DVec3, c: DVec3, base: [f64; 3], bias: f64) -> Option<Drawn> {
        let n = (b - a).cross(c - a);
        if n.length_squared() == 0.0 || !n.is_finite() {
            return None;
        }
        let shade = 0.3 + 0.7 * n.normalize().dot(self.eye).abs();
        let fill = format!("#{:02x}{:02x}{:02x}", (base[0] * shade * 255.0) as u8, (base[1] * shade * 255.0) as u8, (base[2] * shade * 255.0) as u8);
        let (pa, pb, pc) = (self.project(a), self.project(b), self.project(c));
        Some(((pa.2 + pb.2 + pc.2) / 3.0 + bias, [(pa.0, pa.1), (pb.0, pb.1), (pc.0, pc.1)], fill))
    }
}

/// The cloth's triangles (a colour per piece when it has several), then the
/// body's that face the camera; how many are the cloth's.
fn scene_triangles(view: &View, model: &Model, cloth: &[DVec3], body: Option<&crate::body::BodyPose>) -> (Vec<Drawn>, usize) {
    let mut tris = Vec::new();
    let colours = crate::record::vertex_piece_colours(model);
    for t in &model.triangles {
        let base = if model.pieces.len() > 1 { colours[t[0] as usize].map(|c| c as f64 / 255.0) } else { [0.93, 0.55, 0.25] };
        tris.extend(view.triangle(cloth[t[0] as usize], cloth[t[1] as usize], cloth[t[2] as usize], base, 0.0));
    }
    let cloth_count = tris.len();
    if let Some(b) = body {
        let bias = 0.05 * model.collision.offset.max(0.01) / 0.01;
        for t in &b.mesh.triangles {
            let p = |k: usize| b.mesh.positions[t[k] as usize];
            // The body's triangles face outwards: one facing away is hidden.
            if (p(1) - p(0)).cross(p(2) - p(0)).dot(view.eye) < 0.0 {
                continue;
            }
            tris.extend(view.triangle(p(0), p(1), p(2), [0.62, 0.68, 0.75], bias));
        }
    }
    (tris, cloth_count)
}

/// The SVG of recorded step `step` (the last recorded one by default) of
/// `rec`, whose scene rebuilt is `model`.
pub fn render_svg(rec: &Recording, model: &Model, step: Option<u64>) -> Result<String, RenderError> {
    let recorded = recorded_step(rec, model, step)?;
    let cloth: Vec<DVec3> = recorded.positions.iter().map(|p| DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)).collect();
    let time = recorded.step as f64 * model.sim.dt;
    let body = model.body.is_present().then(|| model.body.at(time));
    let view = View::new();
    let (mut tris, cloth_count) = scene_triangles(&view, model, &cloth, body.as_ref());
    // Frame: the cloth, widened to show its surroundings (a ground plane
    // or a large body would shrink the cloth to a speck).
    let (x0, y0, x1, y1) = tris[..cloth_count]
        .iter()
        .flat_map(|t| t.1)
        .fold((f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY), |(x0, y0, x1, y1), (x, y)| (x0.min(x), y0.min(y), x1.max(x), y1.max(y)));
    let (cx, cy, half) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0, 0.5 * (x1 - x0).max(y1 - y0).max(1e-6) * 1.3);
    tris.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (w, h): (f64, f64) = (720.0, 560.0);
    let scale = (w.min(h) - 40.0) / (2.0 * half);
    let to_px = |(x, y): (f64, f64)| (w / 2.0 + (x - cx) * scale, h / 2.0 + 12.0 - (y - cy) * scale);
    let mut svg =
        format!(r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}"><rect width="{w}" height="{h}" fill="#f6f7f9"/>"##);
    for (_, pts, fill) in &tris {
        let px = pts.map(to_px);
        // Off the picture (a large body around a small cloth): not drawn.
        if px.iter().all(|q| q.0 < 0.0) || px.iter().all(|q| q.0 > w) || px.iter().all(|q| q.1 < 0.0) || px.iter().all(|q| q.1 > h) {
            continue;
        }
        let p: Vec<String> = px.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
        let _ = write!(svg, r#"<polygon points="{}" fill="{fill}" stroke="{fill}" stroke-width="0.4"/>"#, p.join(" "));
    }
    // Seam pairs still apart: the gap as a red line over everything.
    for p in &model.seams {
        let (a, b) = (cloth[p.a as usize], cloth[p.b as usize]);
        if (a - b).length() >= p.tolerance {
            let (pa, pb) = (to_px((view.project(a).0, view.project(a).1)), to_px((view.project(b).0, view.project(b).1)));
            let _ = write!(svg, r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#e02020" stroke-width="1.5"/>"##, pa.0, pa.1, pb.0, pb.1);
        }
    }
    let d = &rec.description;
    let _ = write!(
        svg,
        r##"<rect x="0" y="0" width="{w}" height="32" fill="#f6f7f9" opacity="0.85"/><text x="12" y="22" font-family="sans-serif" font-size="14" fill="#222">{} | {} | collision {} | step {} (t = {:.3} s) | {} vertices</text></svg>"##,
        super::plot::esc(&d.scene_name),
        super::plot::esc(&d.technique),
        super::plot::esc(&d.collision),
        recorded.step,
        time,
        model.vertex_count()
    );
    Ok(svg)
}
