//! GarmentCode's start (pygarment/meshgen/boxmeshgen.py, `_stitch_vertices`):
//! every stitched pair collapsed into one point at the mean of its two 3-D
//! positions before the first step, the edges keeping their flat rest
//! lengths. An explicit mass-spring cloth cannot start from that (the
//! springs beside a collapsed 0.45 m gap would be stretched tenfold and
//! throw their vertices at 10⁵ m/s²), so the cloth is relaxed into place
//! first, without dynamics: the springs velocity modification limits are
//! projected back to (1 + τ) L, each collapsed point kept one point, the
//! vertices kept clear of the body, until every limit holds and nothing is
//! inside. The run then starts sewn, at rest, within τ.

use super::{SeamPair, SeamSlide, WeldGroup};
use crate::body::BodyPose;
use glam::DVec3;

/// What the start did, for the summary.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CollapsedStart {
    /// Seam constraints (pairs and slides) that started closed.
    pub constraints: usize,
    /// Relaxation sweeps it took.
    pub sweeps: usize,
    /// The largest stretch strain of a limited spring and vertices nearer the body than the offset, after it.
    pub max_strain: f64,
    pub near_body: usize,
}

/// Relaxation sweeps at most, and how often (in sweeps) the body is checked.
const MAX_SWEEPS: usize = 4000;
const BODY_EVERY: usize = 4;

/// The cloth's limited springs (i, j, rest length m), masses and seams,
/// what relaxing reads.
pub(super) struct Cloth<'a> {
    pub limited: &'a [(u32, u32, f64)],
    pub inv_mass: &'a [f64],
    pub mass: &'a [f64],
    pub pairs: &'a [SeamPair],
    pub slides: &'a [SeamSlide],
    pub groups: &'a [WeldGroup],
}

/// Collapses the seams `collapse(seam)` names and relaxes `x` into place;
/// the seam flags that start closed (pairs' then slides', as
/// `State::seam_closed`) and what it did (`None`: nothing to collapse).
pub(super) fn sew_at_start(
    cloth: &Cloth,
    x: &mut [DVec3],
    collapse: impl Fn(u32) -> bool,
    pose: Option<&BodyPose>,
    tau: f64,
    offset: f64,
) -> (Vec<bool>, Option<CollapsedStart>) {
    let mut closed = vec![false; cloth.pairs.len() + cloth.slides.len()];
    let groups: Vec<&WeldGroup> = cloth.groups.iter().filter(|g| g.pairs.iter().any(|&p| collapse(cloth.pairs[p as usize].seam))).collect();
    let slides: Vec<(usize, &SeamSlide)> = cloth.slides.iter().enumerate().filter(|(_, s)| collapse(s.seam)).collect();
    if groups.is_empty() && slides.is_empty() {
        return (closed, None);
    }
    for g in &groups {
        g.pairs.iter().for_each(|&p| closed[p as usize] = true);
    }
    for (k, _) in &slides {
        closed[cloth.pairs.len() + k] = true;
    }
    let weld = |x: &mut [DVec3]| {
        for g in &groups {
            let m = g.mean(x, cloth.mass, cloth.inv_mass);
            g.members.iter().for_each(|&i| x[i as usize] = m);
        }
        for (_, s) in &slides {
            x[s.vertex as usize] = s.target(x);
        }
    };
    // Collapsed at once (drawn shut in 50 stages instead, the pencil dress
    // and the shirt were left 27 and 35 times over their limits, not 0.59 and 4.9).
    weld(x);
    let mut sweeps = 0;
    while sweeps < MAX_SWEEPS {
        sweeps += 1;
        let max_strain = project_limits(cloth, x, tau);
        weld(x);
        if sweeps % BODY_EVERY == 0 || max_strain <= tau {
            let near = pose.map_or(0, |p| push_out(p, x, offset));
            weld(x);
            if max_strain <= tau + 1e-3 && near == 0 {
                break;
            }
        }
    }
    let max_strain = cloth.limited.iter().map(|&(i, j, l)| (x[j as usize] - x[i as usize]).length() / l - 1.0).fold(0.0, f64::max);
    let near_body = pose.map_or(0, |p| x.iter().filter(|q| p.query(**q).is_some_and(|s| s.distance < offset)).count());
    let constraints = closed.iter().filter(|c| **c).count();
    (closed, Some(CollapsedStart { constraints, sweeps, max_strain, near_body }))
}

/// One Gauss–Seidel sweep: each limited spring longer than (1 + τ) L
/// shortened to it, or shorter than (1 − τ) L lengthened to it (shortening
/// alone lets the relaxation crumple the cloth: a sewn strip's seam drifted
/// 17 cm and its column shrank to a fifth), its ends moved by their inverse
/// masses; the largest stretch strain it found.
fn project_limits(cloth: &Cloth, x: &mut [DVec3], tau: f64) -> f64 {
    let mut worst: f64 = 0.0;
    for &(i, j, rest) in cloth.limited {
        let (i, j) = (i as usize, j as usize);
        let d = x[j] - x[i];
        let len = d.length();
        worst = worst.max(len / rest - 1.0);
        let target = len.clamp((1.0 - tau) * rest, (1.0 + tau) * rest);
        let (wi, wj) = (cloth.inv_mass[i], cloth.inv_mass[j]);
        if target != len && len > 0.0 && wi + wj > 0.0 {
            let c = d * ((len - target) / (len * (wi + wj)));
            x[i] += c * wi;
            x[j] -= c * wj;
        }
    }
    worst
}

/// Every vertex nearer the body than `offset` put 1.5 offsets out along the
/// body's normal; how many were.
fn push_out(pose: &BodyPose, x: &mut [DVec3], offset: f64) -> usize {
    let mut n = 0;
    for p in x.iter_mut() {
        if let Some(q) = pose.query(*p).filter(|q| q.distance < offset) {
            *p = q.point + q.normal * (1.5 * offset);
            n += 1;
        }
    }
    n
}
