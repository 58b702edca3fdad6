//! Collision detection methods. Each fills a [`Contacts`] for the positions
//! after integration; the response (shared by all) then acts on it.

pub mod exact;
pub mod image;
pub mod proximity;
pub mod rays;
pub mod untangle;

use crate::model::{collision_response, Model};
use glam::DVec3;
use std::sync::Arc;

/// A detected contact of one vertex.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Outward unit normal of the surface.
    pub normal: DVec3,
    /// Where the response puts the vertex (on the surface plus the offset), m.
    pub target: DVec3,
    /// Velocity of the surface at the contact, m/s (the response acts on the
    /// vertex's velocity relative to it); zero for a static body.
    pub surface_velocity: DVec3,
}

/// Which ray of the two a vertex casts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RayKind {
    /// Along the velocity.
    Velocity,
    /// Opposite the cloth normal, cast when the first ray hit nothing.
    AntiNormal,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayRecord {
    pub vertex: u32,
    pub kind: RayKind,
    pub origin: DVec3,
    /// Unit direction.
    pub direction: DVec3,
    /// Length cast, m.
    pub length: f64,
    /// Distance to the hit, m, if any.
    pub hit: Option<f64>,
}

/// The ray method's collision buffer of one step, counted: contacts on the
/// body and on the cloth, those made by the second (anti-normal) ray, and
/// vertices recovered from inside the body.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, schemars::JsonSchema)]
pub struct RayHitCounts {
    pub body: usize,
    pub cloth: usize,
    pub second_ray: usize,
    pub inside: usize,
}

/// Output of one step's collision detection (scratch owned by the runner).
#[derive(Debug, Clone, Default)]
pub struct Contacts {
    /// Positions the detection ran on (after integration, before response).
    pub positions: Vec<DVec3>,
    /// Contact with the body, per vertex.
    pub body: Vec<Option<Contact>>,
    /// Contact with another part of the cloth, per vertex (rays with self-collision).
    pub cloth: Vec<Option<Contact>>,
    /// XYZW collision buffer of the ray method: normal of the surface hit and
    /// the distance to it; W < 0 when neither ray hit.
    pub buffer: Vec<[f64; 4]>,
    /// Every ray cast this step.
    pub rays: Vec<RayRecord>,
    /// Maps made this step (image method; static bodies only on the first step).
    pub maps: Option<Arc<image::DepthNormalMaps>>,
    /// The ray method's counts (None for the other methods).
    pub ray_hits: Option<RayHitCounts>,
    /// What the cloth's proximity contact did this step (None when off).
    pub self_contact: Option<proximity::SelfContactCounts>,
}

impl Contacts {
    pub fn reset(&mut self, n: usize) {
        self.positions.clear();
        self.body.clear();
        self.body.resize(n, None);
        self.cloth.clear();
        self.cloth.resize(n, None);
        self.buffer.clear();
        self.rays.clear();
        self.maps = None;
        self.ray_hits = None;
        self.self_contact = None;
    }

    pub fn reported_count(&self) -> usize {
        self.body.iter().filter(|c| c.is_some()).count()
    }
}

/// Velocity-based collision response (DESIGN.md section 1) for every contact.
pub fn respond(model: &Model, contacts: &Contacts, x: &mut [DVec3], v: &mut [DVec3]) {
    let (mu, cr) = (model.collision.friction_coefficient, model.collision.resilience);
    for vi in 0..x.len() {
        if model.is_pinned(vi) {
            continue;
        }
        // A body contact wins over a cloth contact at the same vertex.
        if let Some(c) = contacts.body[vi].or(contacts.cloth[vi]) {
            v[vi] = c.surface_velocity + collision_response(v[vi] - c.surface_velocity, c.normal, mu, cr);
            x[vi] = c.target;
        }
    }
}
