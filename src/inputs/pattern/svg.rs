//! Pattern outlines from SVG, how sewing patterns are exchanged: usvg parses
//! the file and resolves every transform (shapes become paths); the path of
//! the given id's first subpath is the outline, its further subpaths holes.
//! Corners are the path's nodes (the ends of its line and curve commands);
//! curves are flattened here to within a chord tolerance.

use super::outline::{Loop, Outline, OutlineEdge};
use glam::DVec2;
use usvg::tiny_skia_path::{PathSegment, Point};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SvgError {
    #[error("cannot parse SVG: {0}")]
    Parse(String),
    #[error("no element with id `{0}` (a path or shape drawn with a stroke or fill; ids present: {1})")]
    NoSuchId(String, String),
    #[error("element `{0}` is not a path or shape")]
    NotAPath(String),
    #[error("path `{0}` has no closed subpath of at least two nodes")]
    Empty(String),
}

/// Flattening tolerance: a curve's chords stay within this of it, in metres.
pub const FLATTEN_TOLERANCE: f64 = 0.5e-3;

/// Reads the outline of element `id` from SVG text, scaled by `metres_per_unit`.
/// SVG's y axis points down; the pattern's y axis points up (y is negated).
pub fn outline_from_svg(text: &str, id: &str, metres_per_unit: f64) -> Result<Outline, SvgError> {
    let tree = usvg::Tree::from_str(text, &usvg::Options::default(), &usvg::Resolvers::default()).map_err(|e| SvgError::Parse(e.to_string()))?;
    let Some(node) = tree.node_by_id(id) else {
        let mut ids = Vec::new();
        collect_ids(tree.root(), &mut ids);
        return Err(SvgError::NoSuchId(id.into(), if ids.is_empty() { "none".into() } else { ids.join(", ") }));
    };
    let usvg::Node::Path(path) = node else {
        return Err(SvgError::NotAPath(id.into()));
    };
    let transform = path.abs_transform();
    let to_metres = |mut p: Point| {
        transform.map_point(&mut p);
        DVec2::new(p.x as f64 * metres_per_unit, -(p.y as f64) * metres_per_unit)
    };
    let tolerance = FLATTEN_TOLERANCE / metres_per_unit.abs().max(1e-12);
    let mut loops: Vec<Loop> = Vec::new();
    let mut current: Option<(Vec<DVec2>, Vec<OutlineEdge>)> = None;
    let mut last = Point::zero();
    let finish = |cur: &mut Option<(Vec<DVec2>, Vec<OutlineEdge>)>, loops: &mut Vec<Loop>| {
        if let Some((mut corners, mut edges)) = cur.take() {
            // An explicit line back to the start leaves a repeated corner: drop it.
            if corners.len() > 1 && (corners[corners.len() - 1] - corners[0]).length() < 1e-9 && edges.last().is_some_and(|e| e.between.is_empty()) {
                corners.pop();
                edges.pop();
            }
            if corners.len() >= 2 {
                // The closing edge (last corner back to the first) is straight.
                while edges.len() < corners.len() {
                    edges.push(OutlineEdge::default());
                }
                loops.push(Loop { corners, edges });
            }
        }
    };
    for seg in path.data().segments() {
        match seg {
            PathSegment::MoveTo(p) => {
                finish(&mut current, &mut loops);
                current = Some((vec![to_metres(p)], Vec::new()));
                last = p;
            }
            PathSegment::LineTo(p) => {
                if let Some((c, e)) = current.as_mut() {
                    e.push(OutlineEdge::default());
                    c.push(to_metres(p));
                }
                last = p;
            }
            PathSegment::QuadTo(p1, p) => {
                if let Some((c, e)) = current.as_mut() {
                    let ctrl = [last, p1, p];
                    e.push(OutlineEdge { between: flatten(&ctrl, tolerance).into_iter().map(to_metres).collect() });
                    c.push(to_metres(p));
                }
                last = p;
            }
            PathSegment::CubicTo(p1, p2, p) => {
                if let Some((c, e)) = current.as_mut() {
                    let ctrl = [last, p1, p2, p];
                    e.push(OutlineEdge { between: flatten(&ctrl, tolerance).into_iter().map(to_metres).collect() });
                    c.push(to_metres(p));
                }
                last = p;
            }
            PathSegment::Close => finish(&mut current, &mut loops),
        }
    }
    finish(&mut current, &mut loops);
    if loops.is_empty() {
        return Err(SvgError::Empty(id.into()));
    }
    let outer = loops.remove(0);
    Ok(Outline { outer, holes: loops })
}

fn collect_ids(g: &usvg::Group, out: &mut Vec<String>) {
    for n in g.children() {
        if !n.id().is_empty() {
            out.push(n.id().to_string());
        }
        if let usvg::Node::Group(sub) = n {
            collect_ids(sub, out);
        }
    }
}

/// Interior points of a Bézier curve (control points `c`, degree c.len()-1)
/// at equal parameter steps, enough that the control polygon's deviation
/// bound stays under `tolerance`.
fn flatten(c: &[Point], tolerance: f64) -> Vec<Point> {
    let p: Vec<DVec2> = c.iter().map(|q| DVec2::new(q.x as f64, q.y as f64)).collect();
    let deg = p.len() - 1;
    // Second differences bound the curve's distance from its chords: n
    // segments keep within (d(d-1)/8) max|Δ²| / n² of it.
    let dd = (0..deg.saturating_sub(1)).map(|i| (p[i + 2] - p[i + 1] * 2.0 + p[i]).length()).fold(0.0, f64::max);
    let n = ((deg * deg.saturating_sub(1)) as f64 / 8.0 * dd / tolerance.max(1e-12)).sqrt().ceil().clamp(1.0, 1000.0) as usize;
    (1..n)
        .map(|k| {
            let t = k as f64 / n as f64;
            let mut q = p.clone();
            for level in 1..=deg {
                for i in 0..=deg - level {
                    q[i] = q[i].lerp(q[i + 1], t);
                }
            }
            Point::from_xy(q[0].x as f32, q[0].y as f32)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_with_a_transform_reads_in_metres_y_up() {
        let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="100" height="100">
            <g transform="translate(10,0)"><polygon id="p" points="0,0 100,0 100,50" stroke="black" fill="none"/></g></svg>"#;
        let o = outline_from_svg(svg, "p", 0.001).unwrap();
        assert_eq!(o.outer.corners.len(), 3);
        let c = &o.outer.corners;
        assert!((c[0] - DVec2::new(0.010, 0.0)).length() < 1e-6);
        assert!((c[2] - DVec2::new(0.110, -0.050)).length() < 1e-6);
    }

    #[test]
    fn curves_flatten_within_tolerance_and_keep_their_nodes_as_corners() {
        // A half-disc of radius 100 mm: one arc (usvg gives cubics) and the diameter.
        let svg = r#"<svg xmlns="http://www.w3.org/2000/svg"><path id="d" d="M 0 0 A 100 100 0 0 1 200 0 Z" stroke="black" fill="none"/></svg>"#;
        let o = outline_from_svg(svg, "d", 0.001).unwrap();
        let pts = o.outer.points();
        for p in &pts {
            let r = (*p - DVec2::new(0.1, 0.0)).length();
            // Cubics approximate the arc to 0.03% of its radius.
            assert!(r <= 0.1 * (1.0 + 4e-4), "point {p} outside the disc");
        }
        let area = o.outer.signed_area().abs();
        // Chords within the tolerance of the arc cut off at most 2/3 of tolerance x arc length.
        let half_disc = std::f64::consts::PI * 0.01 / 2.0;
        let bound = 2.0 / 3.0 * FLATTEN_TOLERANCE * std::f64::consts::PI * 0.1;
        assert!(area <= half_disc && half_disc - area <= bound, "area {area} vs {half_disc} (at most {bound} less)");
    }

    #[test]
    fn unknown_id_lists_the_ids_present() {
        let svg = r#"<svg xmlns="http://www.w3.org/2000/svg"><rect id="front" width="1" height="1" fill="red"/></svg>"#;
        let e = outline_from_svg(svg, "back", 0.001).unwrap_err();
        assert_eq!(e, SvgError::NoSuchId("back".into(), "front".into()));
        assert!(matches!(outline_from_svg("<svg", "x", 1.0), Err(SvgError::Parse(_))));
    }
}
