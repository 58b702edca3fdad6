//! A garment's flat panels bent round the body before sewing, as garment CAD
//! arranges panels on cylinders round the torso: each panel that faces the
//! body's vertical centre line is rolled onto the cylinder about that line
//! that touches the panel's plane, so its rest lengths (from the flat
//! pattern) still hold and its side edges come round towards the partners
//! they are sewn to. GarmentCode places its panels flat, 0.5 m apart at a
//! shirt's sides, for its own start (every stitch collapsed to its
//! midpoint); pulled shut from flat by the seaming forces, the sides must
//! travel round the torso between it and the arms.

use super::pieces::Assembly;
use crate::body::BodyPose;
use crate::geometry::span;
use glam::DVec3;

/// What the wrap did to one panel.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PanelWrap {
    /// The panel (the model's piece name).
    pub piece: String,
    /// Its index among the scene's pieces.
    #[serde(skip)]
    pub index: usize,
    /// The garment's pattern file, as the scene names it.
    pub garment: String,
    /// The cylinder's radius (the axis's distance from the flat panel), m.
    pub radius_m: f64,
    /// The angle the panel now spans round the axis, degrees.
    pub arc_deg: f64,
    /// What the axis is: the body's centre line, or the limb behind the panel.
    pub about: String,
}

/// A panel is rolled only when its plane is within this of vertical
/// (|normal · up| below it): a hood's crown or a horizontal yoke stays flat.
const MAX_TILT: f64 = 0.5;

/// Nor when the axis's foot on its plane lies farther outside its width
/// than this fraction of the width: a sleeve beside the arm faces the arm,
/// not the torso's centre line, and stays flat.
const FOOT_MARGIN: f64 = 0.25;

/// Nor when its plane passes this near the axis, m (a panel seen edge-on).
const MIN_RADIUS: f64 = 0.05;

/// Nor when rolled it would span more than half a turn: a hood's side
/// panel round the head's centre line would cross its partner.
const MAX_ARC: f64 = std::f64::consts::PI;

/// How far behind a panel the limb it is rolled round may lie, m, and the
/// fewest body vertices there that make one.
const LIMB_DEPTH: f64 = 0.3;
const MIN_LIMB_VERTICES: usize = 50;

/// The vertical centre line of the body over heights `lo..hi` along `up`:
/// the median of its mesh vertices there across `up` (robust to arms either side), or None without any.
fn centre_line(pose: &BodyPose, up: DVec3, lo: f64, hi: f64) -> Option<DVec3> {
    let (e1, e2) = (up.any_orthonormal_vector(), up.cross(up.any_orthonormal_vector()));
    let (mut a, mut b): (Vec<f64>, Vec<f64>) = pose.mesh.positions.iter().filter(|p| (lo..=hi).contains(&p.dot(up))).map(|p| (p.dot(e1), p.dot(e2))).unzip();
    if a.is_empty() {
        return None;
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    Some(e1 * median(&mut a) + e2 * median(&mut b))
}

/// The panel's unit normal from its triangles (area-weighted), or None for a degenerate one.
fn panel_normal(asm: &Assembly, range: &std::ops::Range<usize>) -> Option<DVec3> {
    let n: DVec3 = asm
        .triangles
        .iter()
        .filter(|t| range.contains(&(t[0] as usize)))
        .map(|t| (asm.x[t[1] as usize] - asm.x[t[0] as usize]).cross(asm.x[t[2] as usize] - asm.x[t[0] as usize]))
        .sum();
    (n.length() > 1e-12).then(|| n.normalize())
}

/// Rolls vertices `range` of a flat panel onto the cylinder that touches
/// its plane about the line through `centre` along `axis` (projected into
/// the plane, so the roll keeps lengths), where the panel faces that line
/// (see `MAX_TILT`, `FOOT_MARGIN`, `MIN_RADIUS`, `MAX_ARC`); returns (radius, arc in radians).
fn roll(x: &mut [DVec3], normal: DVec3, centre: DVec3, axis: DVec3) -> Option<(f64, f64)> {
    if normal.dot(axis).abs() > MAX_TILT {
        return None;
    }
    let along = (axis - normal * normal.dot(axis)).normalize();
    let p0 = x[0];
    // The normal pointing away from the axis, and the axis's distance from the plane.
    let mut n = normal;
    let mut radius = (p0 - centre).dot(n);
    if radius < 0.0 {
        (n, radius) = (-n, -radius);
    }
    if radius < MIN_RADIUS {
        return None;
    }
    let across = along.cross(n);
    // The foot of the axis on the plane, level with p0.
    let foot = centre + along * (p0 - centre).dot(along) + n * radius;
    let (lo, hi) = span(x.iter().map(|p| (*p - foot).dot(across)));
    let width = hi - lo;
    if lo > FOOT_MARGIN * width || hi < -FOOT_MARGIN * width || width / radius > MAX_ARC {
        return None;
    }
    for p in x.iter_mut() {
        // In-plane coordinates from the foot: across the axis (an arc round it) and along it.
        let (u, w) = ((*p - foot).dot(across), (*p - foot).dot(along));
        let phi = u / radius;
        *p = foot - n * radius + along * w + (n * phi.cos() + across * phi.sin()) * radius;
    }
    Some((radius, width / radius))
}

/// The limb behind a panel that does not face the torso's centre line (a
/// sleeve beside the arm): the body's mesh vertices within the panel's
/// extent in its plane and at most `LIMB_DEPTH` behind it, on the side
/// with more of them; their centroid and principal direction (the arm's
/// axis), or None with fewer than `MIN_LIMB_VERTICES`.
fn limb_behind(pose: &BodyPose, x: &[DVec3], normal: DVec3) -> Option<(DVec3, DVec3)> {
    let (e1, e2) = (normal.any_orthonormal_vector(), normal.cross(normal.any_orthonormal_vector()));
    let p0 = x[0];
    let extent = |e: DVec3| span(x.iter().map(|p| (*p - p0).dot(e)));
    let (r1, r2) = (extent(e1), extent(e2));
    let within = |b: &DVec3| {
        let d = *b - p0;
        (r1.0..=r1.1).contains(&d.dot(e1)) && (r2.0..=r2.1).contains(&d.dot(e2))
    };
    let side = |sign: f64| -> Vec<DVec3> {
        pose.mesh.positions.iter().filter(|b| within(b) && (0.0..=LIMB_DEPTH).contains(&((**b - p0).dot(normal) * -sign))).copied().collect()
    };
    let (front, back) = (side(1.0), side(-1.0));
    let limb = if front.len() >= back.len() { front } else { back };
    if limb.len() < MIN_LIMB_VERTICES {
        return None;
    }
    let centroid = limb.iter().sum::<DVec3>() / limb.len() as f64;
    let cov = limb.iter().fold(glam::DMat3::ZERO, |m, b| {
        let d = *b - centroid;
        m + glam::DMat3::from_cols(d * d.x, d * d.y, d * d.z)
    });
    // Power iteration: the covariance's largest eigenvector.
    let mut dir = DVec3::ONE.normalize();
    for _ in 0..50 {
        dir = (cov * dir).normalize_or_zero();
    }
    (dir != DVec3::ZERO).then_some((centroid, dir))
}

/// Rolls every panel of the garments that ask for it (`[[garment]]
/// wrap_round_body`): one facing the body's vertical centre line at its
/// heights onto a cylinder about it, any other onto one about the limb
/// behind it, but the pieces `keep_flat`; returns what each rolled panel became.
pub(super) fn wrap_garments_round_body(scene: &crate::scene::LoadedScene, asm: &mut Assembly, pose: &BodyPose, keep_flat: &[usize]) -> Vec<PanelWrap> {
    let g = DVec3::from(scene.scene.simulation.gravity);
    let up = if g.length() > 0.0 { -g.normalize() } else { DVec3::Y };
    let mut wraps = Vec::new();
    for (ci, piece) in asm.pieces.clone().iter().enumerate() {
        let cloth = &scene.scene.cloths[ci];
        let Some(garment) = cloth.garment.as_ref().filter(|_| cloth.wrap_round_body && !keep_flat.contains(&ci)) else { continue };
        let range = piece.first as usize..(piece.first + piece.count) as usize;
        let Some(normal) = panel_normal(asm, &range) else { continue };
        let (lo, hi) = span(asm.x[range.clone()].iter().map(|p| p.dot(up)));
        let rolled = centre_line(pose, up, lo, hi)
            .and_then(|centre| roll(&mut asm.x[range.clone()], normal, centre, up))
            .map(|r| (r, "the body's centre line"))
            .or_else(|| {
                let (centre, axis) = limb_behind(pose, &asm.x[range.clone()], normal)?;
                roll(&mut asm.x[range.clone()], normal, centre, axis).map(|r| (r, "the limb behind it"))
            });
        if let Some(((radius_m, arc), about)) = rolled {
            wraps.push(PanelWrap {
                piece: piece.name.clone(),
                index: ci,
                garment: garment.clone(),
                radius_m,
                arc_deg: arc.to_degrees(),
                about: about.to_string(),
            });
        }
    }
    wraps
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat 0.4 m wide panel 0.2 m in front of the axis is rolled onto the
    /// 0.2 m cylinder: its centre line stays, its side edges come round by
    /// 0.2/0.2 rad each, and every length across and along it holds.
    #[test]
    fn a_panel_facing_the_axis_is_rolled_onto_the_cylinder_touching_it_lengths_kept() {
        let mut x: Vec<DVec3> = (0..=8).flat_map(|i| (0..=2).map(move |j| DVec3::new(-0.2 + 0.05 * i as f64, 0.1 * j as f64, 0.2))).collect();
        let flat = x.clone();
        let (radius, arc) = roll(&mut x, DVec3::Z, DVec3::ZERO, DVec3::Y).expect("it faces the axis");
        assert!((radius - 0.2).abs() < 1e-12 && (arc - 2.0).abs() < 1e-12, "{radius} {arc}");
        for p in &x {
            assert!((DVec3::new(p.x, 0.0, p.z).length() - 0.2).abs() < 1e-12, "{p} is off the cylinder");
        }
        // The middle column stays; the edge is 1 rad round.
        assert!((x[4 * 3] - flat[4 * 3]).length() < 1e-12);
        assert!((x[8 * 3] - DVec3::new(0.2 * 1f64.sin(), 0.0, 0.2 * 1f64.cos())).length() < 1e-12);
        // Arclength across and straight length along are the flat ones.
        let arc_len = |a: DVec3, b: DVec3| 0.2 * (a.x.atan2(a.z) - b.x.atan2(b.z)).abs();
        assert!((arc_len(x[3], x[0]) - 0.05).abs() < 1e-12);
        assert!(((x[1] - x[0]).length() - 0.1).abs() < 1e-12);
    }

    /// A sleeve beside the arm (its plane facing the axis far outside its
    /// width), a horizontal panel and one seen edge-on stay flat.
    #[test]
    fn panels_that_do_not_face_the_axis_stay_flat() {
        let beside = |x0: f64| -> Vec<DVec3> { (0..=4).flat_map(|i| (0..=1).map(move |j| DVec3::new(x0 + 0.05 * i as f64, 0.1 * j as f64, 0.2))).collect() };
        assert_eq!(roll(&mut beside(0.3), DVec3::Z, DVec3::ZERO, DVec3::Y), None);
        assert!(roll(&mut beside(-0.1), DVec3::Z, DVec3::ZERO, DVec3::Y).is_some());
        assert_eq!(roll(&mut beside(-0.1), DVec3::Y, DVec3::ZERO, DVec3::Y), None);
        let mut edge_on: Vec<DVec3> = beside(-0.1).iter().map(|p| DVec3::new(p.x, p.y, 0.01)).collect();
        assert_eq!(roll(&mut edge_on, DVec3::Z, DVec3::ZERO, DVec3::Y), None);
    }
}
