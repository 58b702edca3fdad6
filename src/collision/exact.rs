//! Exact detection against the body's true geometry (analytic primitives or
//! the closed mesh): a vertex with negative signed distance is in contact.

use super::{Contact, Contacts};
use crate::body::BodyPose;
use glam::DVec3;

pub fn detect(body: &BodyPose, x: &[DVec3], offset: f64, contacts: &mut Contacts) {
    for (i, p) in x.iter().enumerate() {
        if let Some(q) = body.query(*p) {
            if q.distance < 0.0 {
                contacts.body[i] = Some(Contact { normal: q.normal, target: *p + q.normal * (offset - q.distance) });
            }
        }
    }
}
