//! Ground truth and per-step metrics, the same for every technique: which
//! vertices truly penetrate the body and how deep, which of them the method
//! missed, which reported collisions were false, self-intersections, strain,
//! energy, and blow-up detection.

use crate::body::{BodyPose, Proximity};
use crate::collision::Contact;
use crate::geometry::{segment_crosses_triangle, Aabb, Bvh};
use crate::model::{Model, State};
use glam::DVec3;
use rayon::prelude::*;

/// Misses, false hits and wrong responses of one step's detection.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DetectionTruth {
    /// Vertices truly inside the body at detection time.
    pub penetrating: Vec<u32>,
    /// Penetrating vertices the method did not report.
    pub misses: Vec<u32>,
    /// Reported vertices with no body surface within contact range.
    pub false_hits: Vec<u32>,
    /// Reported vertices that after the response are still inside the body,
    /// or were moved to another side of it than the nearest true surface at
    /// detection (the occlusion case: pushed through a forearm).
    pub wrong_responses: Vec<u32>,
}

/// Distance from the body within which a report counts as a real contact,
/// the same for every method: the offset the response keeps, this step's
/// motion, and how far the body's mesh may lie outside the true surface
/// (never a method's own reach, so a longer ray cannot hide a false hit).
pub fn contact_band(model: &Model, body: &BodyPose, speed: f64) -> f64 {
    model.collision.offset + speed * model.sim.dt + body.mesh_tolerance + 1e-6
}

/// One vertex's verdict (computed in parallel, collected in order).
#[derive(Clone, Copy, Default)]
struct Verdict {
    penetrating: bool,
    miss: bool,
    false_hit: bool,
    wrong_response: bool,
    /// Penetration depth after the step, m (0 outside).
    depth_after: f64,
}

/// Compares what detection reported at `detected` (the positions it ran on)
/// with the exact geometry, and the response's result `after` (positions
/// after the step) with where the vertex should have gone; also measures the
/// penetration after the step. `v`: velocities after the step, for the
/// contact band. `hints`: each vertex's nearest body triangle last time
/// (scratch kept by the caller, so a mesh body's search starts bounded).
/// Every core is used; the result is the same as one thread's.
#[allow(clippy::too_many_arguments)]
pub fn judge(
    model: &Model,
    body: &BodyPose,
    detected: &[DVec3],
    reported: &[Option<Contact>],
    after: &[DVec3],
    v: &[DVec3],
    hints: &mut Vec<u32>,
) -> (DetectionTruth, (usize, f64)) {
    hints.resize(detected.len(), u32::MAX);
    let verdict = |(i, hint): (usize, &mut u32)| {
        let point = PointSteps { before: detected[i], after: after[i], speed: v[i].length(), pinned: model.is_pinned(i) };
        if reported.get(i).is_some_and(|c| c.is_some()) {
            reported_verdict(model, body, &point, hint)
        } else {
            unreported_verdict(model, body, &point, hint)
        }
    };
    let verdicts: Vec<Verdict> = if body.parallel_worthwhile(detected.len()) {
        hints.par_iter_mut().enumerate().map(verdict).collect()
    } else {
        hints.iter_mut().enumerate().map(verdict).collect()
    };
    tally(&verdicts)
}

/// One vertex over a step, as the judge sees it.
struct PointSteps {
    /// Where detection saw it, m.
    before: DVec3,
    /// Where the step left it, m.
    after: DVec3,
    /// Its speed after the step, m/s (the contact band).
    speed: f64,
    pinned: bool,
}

/// A reported vertex: it needs the nearest surface's distance and side, before and after.
fn reported_verdict(model: &Model, body: &BodyPose, p: &PointSteps, hint: &mut u32) -> Verdict {
    let mut out = Verdict::default();
    let Some(q) = body.query_hinted(p.before, hint) else { return out };
    out.penetrating = q.distance < 0.0;
    out.false_hit = !out.penetrating && q.distance > contact_band(model, body, p.speed);
    let mut after_hint = *hint;
    if let Some(a) = body.query_hinted(p.after, &mut after_hint) {
        out.depth_after = (-a.distance).max(0.0);
        out.wrong_response = !p.pinned && (a.distance < 0.0 || a.normal.dot(q.normal) < 0.0);
    }
    out
}

/// An unreported vertex needs only which side it is on, and a depth after
/// the step when inside: far from the surface no nearest point is sought.
fn unreported_verdict(model: &Model, body: &BodyPose, p: &PointSteps, hint: &mut u32) -> Verdict {
    let mut out = Verdict::default();
    let radius = contact_band(model, body, p.speed) + 0.01;
    let inside = |pr: Proximity| match pr {
        Proximity::Near(q) => (q.distance < 0.0, (-q.distance).max(0.0)),
        Proximity::Far { inside } => (inside, 0.0),
    };
    let Some(near) = body.proximity(p.before, radius, hint) else { return out };
    let (penetrating, _) = inside(near);
    out.penetrating = penetrating;
    out.miss = penetrating && !p.pinned;
    // Outside and moved less than its distance to the surface: still outside.
    let clearance = match near {
        Proximity::Near(q) => q.distance,
        Proximity::Far { inside: true } => 0.0,
        Proximity::Far { inside: false } => radius,
    };
    if !penetrating && (p.after - p.before).length() < clearance {
        return out;
    }
    let mut after_hint = *hint;
    if let Some((inside_after, depth)) = body.proximity(p.after, radius, &mut after_hint).map(inside) {
        // Deeper than the radius: the exact depth.
        out.depth_after = if inside_after && depth == 0.0 { body.query(p.after).map_or(0.0, |q| (-q.distance).max(0.0)) } else { depth };
    }
    out
}

/// The verdicts as lists of vertices, and (how many end inside, the deepest, m).
fn tally(verdicts: &[Verdict]) -> (DetectionTruth, (usize, f64)) {
    let mut t = DetectionTruth::default();
    let (mut count, mut deepest) = (0, 0.0f64);
    for (i, v) in verdicts.iter().enumerate() {
        let i = i as u32;
        if v.penetrating {
            t.penetrating.push(i);
        }
        if v.miss {
            t.misses.push(i);
        }
        if v.false_hit {
            t.false_hits.push(i);
        }
        if v.wrong_response {
            t.wrong_responses.push(i);
        }
        if v.depth_after > 0.0 {
            count += 1;
            deepest = deepest.max(v.depth_after);
        }
    }
    (t, (count, deepest))
}

/// [`judge`]'s verdict on detection alone, with no hints kept.
pub fn detection_truth(model: &Model, body: &BodyPose, detected: &[DVec3], reported: &[Option<Contact>], after: &[DVec3], v: &[DVec3]) -> DetectionTruth {
    judge(model, body, detected, reported, after, v, &mut Vec::new()).0
}

/// Penetration of positions x into the body: (count, deepest, m), on every core.
pub fn penetration(body: &BodyPose, x: &[DVec3]) -> (usize, f64) {
    let depth = |p: &DVec3| match body.query(*p) {
        Some(q) if q.distance < 0.0 => (1, -q.distance),
        _ => (0, 0.0),
    };
    let add = |a: (usize, f64), b: (usize, f64)| (a.0 + b.0, a.1.max(b.1));
    if body.parallel_worthwhile(x.len()) {
        x.par_iter().map(depth).reduce(|| (0, 0.0), add)
    } else {
        x.iter().map(depth).fold((0, 0.0), add)
    }
}

/// Counts cloth edges passing through cloth triangles they do not share a vertex with.
#[derive(Debug, Default)]
pub struct SelfIntersections {
    bvh: Option<Bvh>,
    candidates: Vec<u32>,
}

impl SelfIntersections {
    pub fn count(&mut self, model: &Model, x: &[DVec3]) -> usize {
        let bvh = match &mut self.bvh {
            Some(b) => {
                b.refit(x, &model.triangles);
                b
            }
            None => self.bvh.insert(Bvh::build(x, &model.triangles)),
        };
        let mut count = 0;
        for e in &model.edges {
            let (p, q) = (x[e[0] as usize], x[e[1] as usize]);
            let mut b = Aabb::EMPTY;
            b.grow(p);
            b.grow(q);
            bvh.overlapping(&b, &mut self.candidates);
            let crosses = self.candidates.iter().any(|&t| {
                let tri = model.triangles[t as usize];
                // Sharing a vertex, or a weld group's (sewn, the same point), is no crossing.
                let near = |v: u32| {
                    let root = model.weld_root(v);
                    tri.iter().any(|&t| t == v || (root != u32::MAX && model.weld_root(t) == root))
                };
                if near(e[0]) || near(e[1]) {
                    return false;
                }
                let [a, b, c] = tri.map(|i| x[i as usize]);
                segment_crosses_triangle(p, q, a, b, c)
            });
            count += crosses as usize;
        }
        count
    }
}

/// A detected numerical blow-up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("numerical blow-up at step {step} (t = {time:.6} s): vertex {vertex} {reason}; dt = {dt} s, explicit stability bound ≈ {bound:.3e} s{hint}")]
pub struct BlowUp {
    pub step: u64,
    pub time: f64,
    pub vertex: usize,
    pub reason: String,
    pub dt: f64,
    pub bound: f64,
    pub hint: String,
}

impl BlowUp {
    /// The culprit's body contact on the step that blew up, where it had
    /// one: how far from where detection saw it the response's target lay
    /// (a correction of centimetres in one step throws a vertex; an
    /// image-space false hit between overlapping limbs is one such).
    pub fn with_contact(mut self, contacts: &crate::collision::Contacts) -> Self {
        let Some(Some(c)) = contacts.body.get(self.vertex) else { return self };
        let Some(seen) = contacts.positions.get(self.vertex) else { return self };
        self.reason.push_str(&format!(
            " after a body contact whose target lay {:.3} m from where detection saw it (normal [{:.2}, {:.2}, {:.2}])",
            (c.target - *seen).length(),
            c.normal.x,
            c.normal.y,
            c.normal.z
        ));
        self
    }
}

/// Checks a state for NaN/inf, runaway speed (kinetic energy) and runaway strain.
pub fn check_blowup(model: &Model, s: &State) -> Option<BlowUp> {
    let mk = |vertex: usize, reason: String| {
        let bound = model.stability_bound();
        let hint = if model.sim.dt > bound { "; dt exceeds the bound: reduce dt or stiffness".to_string() } else { String::new() };
        BlowUp { step: s.step, time: s.time, vertex, reason, dt: model.sim.dt, bound, hint }
    };
    if let Some(i) = s.x.iter().position(|p| !p.is_finite()) {
        return Some(mk(i, "has a non-finite position".into()));
    }
    if let Some(i) = s.v.iter().position(|v| !v.is_finite()) {
        return Some(mk(i, "has a non-finite velocity".into()));
    }
    let (i, speed) = s.v.iter().map(|v| v.length()).enumerate().fold((0, 0.0), |a, (i, sp)| if sp > a.1 { (i, sp) } else { a });
    if speed > model.sim.blowup_speed {
        return Some(mk(i, format!("moves at {speed:.3e} m/s, over the blow-up speed {} m/s (runaway kinetic energy)", model.sim.blowup_speed)));
    }
    for sp in &model.springs {
        let l = (s.x[sp.j as usize] - s.x[sp.i as usize]).length();
        if l > 10.0 * sp.rest {
            return Some(mk(sp.i as usize, format!("has a spring stretched to {:.1}x its rest length", l / sp.rest)));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collision::Contacts;

    /// Regression (the walking four-gore skirt, 2026-12-24): a blow-up after
    /// an image-space correction of 8 cm named the vertex and its speed but
    /// not the contact that threw it.
    #[test]
    fn a_blow_up_names_the_culprits_body_contact_and_how_far_it_moved_it() {
        let b = || BlowUp { step: 818, time: 0.3272, vertex: 1, reason: "moves at 2.0e2 m/s".into(), dt: 4e-4, bound: 5e-4, hint: String::new() };
        let mut contacts = Contacts { positions: vec![DVec3::ZERO, DVec3::new(0.1, 0.5, 0.2)], body: vec![None, None], ..Default::default() };
        assert_eq!(b().with_contact(&contacts), b(), "no contact: unchanged");
        contacts.body[1] = Some(Contact { normal: DVec3::new(0.0, 0.0, 1.0), target: DVec3::new(0.1, 0.5, 0.28), surface_velocity: DVec3::ZERO });
        let named = b().with_contact(&contacts).to_string();
        assert!(
            named.contains("vertex 1 moves at 2.0e2 m/s after a body contact whose target lay 0.080 m from where detection saw it (normal [0.00, 0.00, 1.00])"),
            "{named}"
        );
    }
}
