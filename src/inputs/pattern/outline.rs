//! A pattern piece's 2-D outline: a closed loop of corners joined by edges
//! (straight, or a curve flattened to a polyline), with optional holes; the
//! checks a pattern must pass (no self-intersection, holes inside their piece),
//! and arclength resampling of its edges.

use glam::DVec2;

/// One edge of an outline, from its corner to the next corner: the points
/// strictly between them (empty for a straight edge), in metres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OutlineEdge {
    pub between: Vec<DVec2>,
}

/// A closed loop: corner k's edge runs from `corners[k]` through
/// `edges[k].between` to `corners[(k + 1) % n]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Loop {
    pub corners: Vec<DVec2>,
    pub edges: Vec<OutlineEdge>,
}

/// A pattern piece's shape: the outer loop and its holes, metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Outline {
    pub outer: Loop,
    pub holes: Vec<Loop>,
}

impl Loop {
    /// A loop of straight edges through `corners`.
    pub fn polygon(corners: Vec<DVec2>) -> Loop {
        let edges = vec![OutlineEdge::default(); corners.len()];
        Loop { corners, edges }
    }

    /// The points of edge k, both corners included.
    pub fn edge_points(&self, k: usize) -> Vec<DVec2> {
        let n = self.corners.len();
        let mut p = Vec::with_capacity(self.edges[k].between.len() + 2);
        p.push(self.corners[k]);
        p.extend_from_slice(&self.edges[k].between);
        p.push(self.corners[(k + 1) % n]);
        p
    }

    /// Every point of the loop in order (corners and the points between), the first not repeated.
    pub fn points(&self) -> Vec<DVec2> {
        let mut p = Vec::new();
        for k in 0..self.corners.len() {
            p.push(self.corners[k]);
            p.extend_from_slice(&self.edges[k].between);
        }
        p
    }

    pub fn edge_length(&self, k: usize) -> f64 {
        polyline_length(&self.edge_points(k))
    }

    /// Signed area, m² (> 0 counter-clockwise).
    pub fn signed_area(&self) -> f64 {
        signed_area(&self.points())
    }
}

pub fn polyline_length(p: &[DVec2]) -> f64 {
    p.windows(2).map(|w| (w[1] - w[0]).length()).sum()
}

pub fn signed_area(p: &[DVec2]) -> f64 {
    let n = p.len();
    (0..n).map(|i| p[i].perp_dot(p[(i + 1) % n])).sum::<f64>() * 0.5
}

/// `count` + 1 points along the polyline at equal arclength steps, both ends kept.
pub fn resample(p: &[DVec2], count: usize) -> Vec<DVec2> {
    let total = polyline_length(p);
    let mut out = Vec::with_capacity(count + 1);
    out.push(p[0]);
    let (mut seg, mut walked) = (0usize, 0.0);
    for k in 1..count {
        let target = total * k as f64 / count as f64;
        while seg + 1 < p.len() - 1 && walked + (p[seg + 1] - p[seg]).length() < target {
            walked += (p[seg + 1] - p[seg]).length();
            seg += 1;
        }
        let len = (p[seg + 1] - p[seg]).length();
        let t = if len > 0.0 { ((target - walked) / len).clamp(0.0, 1.0) } else { 0.0 };
        out.push(p[seg].lerp(p[seg + 1], t));
    }
    out.push(*p.last().unwrap());
    out
}

/// Whether segments ab and cd cross or touch (collinear overlaps included).
pub fn segments_intersect(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let orient = |p: DVec2, q: DVec2, r: DVec2| (q - p).perp_dot(r - p);
    let on = |p: DVec2, q: DVec2, r: DVec2| r.x >= p.x.min(q.x) && r.x <= p.x.max(q.x) && r.y >= p.y.min(q.y) && r.y <= p.y.max(q.y);
    let (d1, d2, d3, d4) = (orient(c, d, a), orient(c, d, b), orient(a, b, c), orient(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0)) && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0)) {
        return true;
    }
    (d1 == 0.0 && on(c, d, a)) || (d2 == 0.0 && on(c, d, b)) || (d3 == 0.0 && on(a, b, c)) || (d4 == 0.0 && on(a, b, d))
}

/// Whether meeting segments ab and cd only touch: one of their ends lies
/// within [`TOUCH_M`] of the other segment.
fn touch(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    [segment_distance(c, d, a), segment_distance(c, d, b), segment_distance(a, b, c), segment_distance(a, b, d)].iter().any(|&x| x < TOUCH_M)
}

/// Point in a closed polygon (even-odd).
pub fn inside_polygon(p: &[DVec2], q: DVec2) -> bool {
    let mut inside = false;
    let n = p.len();
    for i in 0..n {
        let (a, b) = (p[i], p[(i + 1) % n]);
        if (a.y > q.y) != (b.y > q.y) && q.x < a.x + (q.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
    }
    inside
}

/// Distance from q to segment ab.
pub fn segment_distance(a: DVec2, b: DVec2, q: DVec2) -> f64 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 { ((q - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
    (a + ab * t - q).length()
}

/// The farthest an outline point may lie from its piece's origin, m: a
/// garment is metres across; 1e300 cm (a fuzzed file) made the area NaN,
/// which passed the size checks, and meshing it ran for minutes.
pub const MAX_COORDINATE_M: f64 = 1.0e4;

/// Two parts of an outline that meet with an end nearer than this to the
/// other touch rather than cross, m. GarmentCode's own check lets through
/// an armhole arc 0.009 mm from a side curve (a sampled design); flattened
/// into 64 chords each, the two cross by 0.16-0.39 mm (a chord's sagitta
/// is of that size), so the tolerance is the flattening's, not the file's.
/// GarmentCode's mesher meshes the boundary it samples; ours is checked
/// again as the mesher samples it, at the garment's edge length
/// (mesher.rs), where a true crossing is still refused.
pub const TOUCH_M: f64 = 5e-4;

/// What is wrong with an outline, for the scene's message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OutlineError {
    #[error("expected at least 3 corners, got {0}")]
    TooFewCorners(usize),
    #[error("expected finite coordinates in metres, got {0:?}")]
    NotFinite([f64; 2]),
    /// Past this every size the checks compute (area, vertex count) may overflow to infinity or NaN.
    #[error("expected coordinates within {MAX_COORDINATE_M} m of the origin, got {0:?} m")]
    TooFar([f64; 2]),
    #[error("expected an outline enclosing an area, got {0} m^2")]
    NoArea(f64),
    #[error("expected an outline that does not cross itself: edge {0} crosses edge {1}")]
    SelfIntersecting(usize, usize),
    #[error("expected hole {0} inside its piece: it reaches outside the outline or crosses it")]
    HoleOutside(usize),
    #[error("expected holes apart: hole {0} meets hole {1}")]
    HolesMeet(usize, usize),
}

/// Segments of a loop's polyline, each tagged with its edge.
fn segments(l: &Loop) -> Vec<(DVec2, DVec2, usize)> {
    let mut s = Vec::new();
    for k in 0..l.corners.len() {
        let p = l.edge_points(k);
        s.extend(p.windows(2).map(|w| (w[0], w[1], k)));
    }
    s
}

fn check_loop(l: &Loop) -> Result<(), OutlineError> {
    if l.corners.len() < 3 && l.edges.iter().all(|e| e.between.is_empty()) {
        return Err(OutlineError::TooFewCorners(l.corners.len()));
    }
    if let Some(p) = l.points().iter().find(|p| !p.is_finite()) {
        return Err(OutlineError::NotFinite([p.x, p.y]));
    }
    if let Some(p) = l.points().iter().find(|p| p.abs().max_element() > MAX_COORDINATE_M) {
        return Err(OutlineError::TooFar([p.x, p.y]));
    }
    let area = l.signed_area();
    if area.abs() < 1e-10 {
        return Err(OutlineError::NoArea(area));
    }
    match first_crossing(l) {
        Some((a, b)) => Err(OutlineError::SelfIntersecting(a, b)),
        None => Ok(()),
    }
}

/// The first two edges of a loop that cross (a touch within [`TOUCH_M`]
/// is not a crossing), by their indices.
pub fn first_crossing(l: &Loop) -> Option<(usize, usize)> {
    let s = segments(l);
    let m = s.len();
    for i in 0..m {
        for j in i + 1..m {
            // Neighbouring segments share an end: skip that touch.
            if j == i + 1 || (i == 0 && j == m - 1) {
                continue;
            }
            if segments_intersect(s[i].0, s[i].1, s[j].0, s[j].1) && !touch(s[i].0, s[i].1, s[j].0, s[j].1) {
                return Some((s[i].2, s[j].2));
            }
        }
    }
    None
}

impl Outline {
    /// Checks the outline. Either orientation is taken (corners keep the
    /// indices the scene gives them); the mesher's triangles are
    /// counter-clockwise in the pattern plane whatever the loops' direction.
    pub fn validated(self) -> Result<Outline, OutlineError> {
        check_loop(&self.outer)?;
        let outer_pts = self.outer.points();
        let outer_segs = segments(&self.outer);
        for (h, hole) in self.holes.iter().enumerate() {
            check_loop(hole)?;
            let crosses = segments(hole).iter().any(|a| outer_segs.iter().any(|b| segments_intersect(a.0, a.1, b.0, b.1)));
            if crosses || !hole.points().iter().all(|p| inside_polygon(&outer_pts, *p)) {
                return Err(OutlineError::HoleOutside(h));
            }
        }
        for i in 0..self.holes.len() {
            for j in i + 1..self.holes.len() {
                let (a, b) = (&self.holes[i], &self.holes[j]);
                let meet = segments(a).iter().any(|s| segments(b).iter().any(|t| segments_intersect(s.0, s.1, t.0, t.1)))
                    || inside_polygon(&b.points(), a.corners[0])
                    || inside_polygon(&a.points(), b.corners[0]);
                if meet {
                    return Err(OutlineError::HolesMeet(i, j));
                }
            }
        }
        Ok(self)
    }

    /// Area, m² (holes taken out).
    pub fn area(&self) -> f64 {
        self.outer.signed_area().abs() - self.holes.iter().map(|h| h.signed_area().abs()).sum::<f64>()
    }

    /// Whether q lies inside the piece (inside the outer loop, outside every hole).
    pub fn contains(&self, q: DVec2) -> bool {
        inside_polygon(&self.outer.points(), q) && !self.holes.iter().any(|h| inside_polygon(&h.points(), q))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Loop {
        Loop::polygon(vec![DVec2::new(0.0, 0.0), DVec2::new(1.0, 0.0), DVec2::new(1.0, 1.0), DVec2::new(0.0, 1.0)])
    }

    #[test]
    fn bow_tie_is_refused() {
        // Edge 2 (from (2, 1) down to (1, -1)) crosses edge 0; the area is not zero.
        let l = Loop::polygon(vec![DVec2::new(0.0, 0.0), DVec2::new(2.0, 0.0), DVec2::new(2.0, 1.0), DVec2::new(1.0, -1.0), DVec2::new(0.0, 2.0)]);
        assert!(matches!(Outline { outer: l, holes: vec![] }.validated(), Err(OutlineError::SelfIntersecting(..))));
    }

    #[test]
    fn a_touch_finer_than_half_a_millimetre_is_no_crossing() {
        // A notch whose tip reaches 0.009 mm (or 0.4 mm: the flattened
        // curves of a sampled design) past the opposite edge: a touch.
        let notch = |past: f64| {
            Loop::polygon(vec![
                DVec2::new(0.0, 0.0),
                DVec2::new(1.0, 0.0),
                DVec2::new(1.0, 1.0),
                DVec2::new(0.5, 1.0),
                DVec2::new(0.5, 0.3),
                DVec2::new(0.45, -past),
                DVec2::new(0.4, 0.3),
                DVec2::new(0.4, 1.0),
                DVec2::new(0.0, 1.0),
            ])
        };
        assert!(Outline { outer: notch(0.009e-3), holes: vec![] }.validated().is_ok());
        assert!(Outline { outer: notch(0.4e-3), holes: vec![] }.validated().is_ok());
        // 1 mm past it is a crossing.
        assert!(matches!(Outline { outer: notch(1e-3), holes: vec![] }.validated(), Err(OutlineError::SelfIntersecting(0, 4 | 5))));
    }

    #[test]
    fn hole_outside_is_refused_and_inside_is_kept() {
        let hole = |x: f64| Loop::polygon(vec![DVec2::new(x, 0.4), DVec2::new(x + 0.2, 0.4), DVec2::new(x + 0.2, 0.6), DVec2::new(x, 0.6)]);
        let bad = Outline { outer: square(), holes: vec![hole(0.9)] }.validated();
        assert_eq!(bad, Err(OutlineError::HoleOutside(0)));
        let good = Outline { outer: square(), holes: vec![hole(0.4)] }.validated().unwrap();
        assert!((good.area() - 0.96).abs() < 1e-12);
        assert!(!good.contains(DVec2::new(0.5, 0.5)) && good.contains(DVec2::new(0.2, 0.2)));
    }

    #[test]
    fn resampling_spaces_points_evenly_along_a_bent_line() {
        let p = [DVec2::new(0.0, 0.0), DVec2::new(1.0, 0.0), DVec2::new(1.0, 2.0)];
        let r = resample(&p, 6);
        assert_eq!(r.len(), 7);
        for w in r.windows(2) {
            // Chords are at most the arclength step 0.5 (shorter only across the bend).
            assert!((w[1] - w[0]).length() <= 0.5 + 1e-12);
        }
        assert_eq!(r[2], DVec2::new(1.0, 0.0));
        assert_eq!(r[6], DVec2::new(1.0, 2.0));
    }
}
