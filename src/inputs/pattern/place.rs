//! Placing a flat pattern piece in the world before sewing: flat in a plane,
//! or wrapped round a cylinder about a body part as garment CAD does (the
//! pattern's x becomes arclength round the axis, its y height along it, so
//! the piece starts curved and unstrained).

use glam::{DVec2, DVec3};

#[derive(Debug, Clone, PartialEq)]
pub enum Placement {
    /// Pattern point (x, y) at origin + x u + y v (u, v orthonormal, m).
    Flat { origin: DVec3, u: DVec3, v: DVec3 },
    /// Pattern point (x, y) at angle `angle + (x − centre_x)/radius` round the
    /// axis (measured from `front` towards axis × front), at height y along it.
    Wrap {
        /// The point on the axis at pattern height y = 0, m.
        origin: DVec3,
        /// Unit axis direction.
        axis: DVec3,
        /// Unit direction of angle 0, perpendicular to the axis.
        front: DVec3,
        /// m.
        radius: f64,
        /// Angle of the piece's centre line, radians.
        angle: f64,
        /// The pattern x that sits at `angle` (the middle of the piece's extent), m.
        centre_x: f64,
    },
}

impl Placement {
    /// The world position of pattern point p. The pattern's +z side (the side
    /// a drawing is seen from) faces outward: the cloth normal u × v, or away
    /// from the axis.
    pub fn place(&self, p: DVec2) -> DVec3 {
        match *self {
            Placement::Flat { origin, u, v } => origin + u * p.x + v * p.y,
            Placement::Wrap { origin, axis, front, radius, angle, centre_x } => {
                let side = axis.cross(front);
                let phi = angle + (p.x - centre_x) / radius;
                origin + axis * p.y + (front * phi.cos() + side * phi.sin()) * radius
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrapping_keeps_lengths_along_and_across_the_axis_and_faces_outward() {
        let w = Placement::Wrap { origin: DVec3::new(0.0, 1.0, 0.0), axis: DVec3::Y, front: DVec3::Z, radius: 0.2, angle: 0.0, centre_x: 0.3 };
        let c = w.place(DVec2::new(0.3, 0.0));
        assert!((c - DVec3::new(0.0, 1.0, 0.2)).length() < 1e-12);
        // Arclength 0.2 * pi/2 along x goes a quarter turn, towards axis x front = +x.
        let q = w.place(DVec2::new(0.3 + 0.1 * std::f64::consts::PI, 0.5));
        assert!((q - DVec3::new(0.2, 1.5, 0.0)).length() < 1e-12);
        // Outward: d/dx x d/dy points away from the axis.
        let e = 1e-6;
        let p0 = DVec2::new(0.35, 0.1);
        let du = w.place(p0 + DVec2::X * e) - w.place(p0);
        let dv = w.place(p0 + DVec2::Y * e) - w.place(p0);
        let radial = w.place(p0) - DVec3::new(0.0, w.place(p0).y, 0.0);
        assert!(du.cross(dv).dot(radial) > 0.0);
        assert!((du.length() - e).abs() < 1e-9 && (dv.length() - e).abs() < 1e-12);
    }
}
