//! Exact detection against the body's true geometry (analytic primitives or
//! the closed mesh): a vertex with negative signed distance is in contact.
//! Vertices are independent, so they are queried on every core (the same
//! result as one thread, bit for bit).

use super::{Contact, Contacts};
use crate::body::{BodyPose, BodyVelocity};
use glam::DVec3;
use rayon::prelude::*;

/// `velocity`: the body's over the step (`None` at rest); each contact
/// carries the surface's velocity at its nearest point, which the response
/// and friction act relative to.
pub fn detect(body: &BodyPose, velocity: Option<&BodyVelocity>, x: &[DVec3], offset: f64, contacts: &mut Contacts) {
    let one = |(p, c): (&DVec3, &mut Option<Contact>)| {
        if let Some(q) = body.query(*p) {
            if q.distance < offset {
                let surface_velocity = velocity.map_or(DVec3::ZERO, |v| v.at(&body.mesh, q.triangle, q.point));
                *c = Some(Contact { normal: q.normal, target: *p + q.normal * (offset - q.distance), surface_velocity });
            }
        }
    };
    if body.parallel_worthwhile(x.len()) {
        x.par_iter().zip(contacts.body.par_iter_mut()).for_each(one);
    } else {
        x.iter().zip(contacts.body.iter_mut()).for_each(one);
    }
}
