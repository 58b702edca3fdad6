//! Ground truth and per-step metrics, the same for every technique: which
//! vertices truly penetrate the body and how deep, which of them the method
//! missed, which reported collisions were false, self-intersections, strain,
//! energy, and blow-up detection.

use crate::body::BodyPose;
use crate::collision::Contacts;
use crate::geometry::{segment_crosses_triangle, Aabb, Bvh};
use crate::model::{Model, State};
use crate::scene::{CollisionMethod, RayLengthMode};
use glam::DVec3;

/// Misses and false hits of one step's detection.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DetectionTruth {
    /// Vertices truly inside the body at detection time.
    pub penetrating: Vec<u32>,
    /// Penetrating vertices the method did not report.
    pub misses: Vec<u32>,
    /// Reported vertices with no body surface within contact range.
    pub false_hits: Vec<u32>,
}

/// Distance from the body within which a report counts as a real contact:
/// the offset the response keeps, the ray's reach, this step's motion, and
/// how far the body's mesh may lie outside the true surface.
pub fn contact_band(model: &Model, method: CollisionMethod, body: &BodyPose, speed: f64) -> f64 {
    let c = &model.collision;
    let reach = match (method, c.ray_mode) {
        (CollisionMethod::Rays, RayLengthMode::Fixed) => c.ray_length,
        (CollisionMethod::Rays, RayLengthMode::Swept) => c.ray_length + speed * model.sim.dt,
        _ => 0.0,
    };
    let mesh = if method == CollisionMethod::Exact { 0.0 } else { body.mesh_tolerance };
    c.offset + reach + speed * model.sim.dt + mesh + 1e-6
}

/// Compares what detection reported with the exact geometry.
pub fn detection_truth(model: &Model, method: CollisionMethod, body: &BodyPose, contacts: &Contacts, v: &[DVec3]) -> DetectionTruth {
    let mut t = DetectionTruth::default();
    for (i, p) in contacts.positions.iter().enumerate() {
        let Some(q) = body.query(*p) else { continue };
        let reported = contacts.body[i].is_some();
        if q.distance < 0.0 {
            t.penetrating.push(i as u32);
            if !reported && !model.is_pinned(i) {
                t.misses.push(i as u32);
            }
        } else if reported && q.distance > contact_band(model, method, body, v[i].length()) {
            t.false_hits.push(i as u32);
        }
    }
    t
}

/// Penetration of positions x into the body: (count, deepest, m).
pub fn penetration(body: &BodyPose, x: &[DVec3]) -> (usize, f64) {
    let mut count = 0;
    let mut deepest: f64 = 0.0;
    for p in x {
        if let Some(q) = body.query(*p) {
            if q.distance < 0.0 {
                count += 1;
                deepest = deepest.max(-q.distance);
            }
        }
    }
    (count, deepest)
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
                if tri.contains(&e[0]) || tri.contains(&e[1]) {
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
