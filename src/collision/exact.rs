//! Exact detection against the body's true geometry (analytic primitives or
//! the closed mesh): a vertex with negative signed distance is in contact.
//! Vertices are independent, so they are queried on every core (the same
//! result as one thread, bit for bit).

use super::{Contact, Contacts};
use crate::body::BodyPose;
use glam::DVec3;
use rayon::prelude::*;

pub fn detect(body: &BodyPose, x: &[DVec3], offset: f64, contacts: &mut Contacts) {
    let one = |(p, c): (&DVec3, &mut Option<Contact>)| {
        if let Some(q) = body.query(*p) {
            if q.distance < 0.0 {
                // Static bodies: surface at rest. A moving body's surface
                // velocity is not known to the analytic shapes (see README).
                *c = Some(Contact { normal: q.normal, target: *p + q.normal * (offset - q.distance), surface_velocity: DVec3::ZERO });
            }
        }
    };
    if body.parallel_worthwhile(x.len()) {
        x.par_iter().zip(contacts.body.par_iter_mut()).for_each(one);
    } else {
        x.iter().zip(contacts.body.iter_mut()).for_each(one);
    }
}
