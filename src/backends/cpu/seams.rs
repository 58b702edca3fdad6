//! The seams' ops on the reference: open seams pull, closed ones weld.
//! Slides come before weld groups in every op: a slide reads its segment's
//! ends as the op found them (the GPU kernels read their input buffer), and
//! no group reads a slide vertex.

use crate::model::vertex_update::bounded_seam_force;
use crate::model::Model;
use glam::DVec3;

/// Adds the open seams' forces: each open weld group's members towards each
/// other, each open slide's vertex towards its target, each vertex's pull
/// bounded so that a kick of `kick` s closes it at most at
/// `simulation.sewing_speed` relative to the seam (its weld group's mean
/// velocity of `v`, or its slide's target's): a garment carried by a walking
/// body sews as one standing still.
pub fn add_seam_forces(model: &Model, closed: &[bool], x: &[DVec3], v: &[DVec3], kick: f64, force: &mut [DVec3]) {
    let bounded = |i: usize, f: DVec3, seam_v: DVec3| bounded_seam_force(f, v[i] - seam_v, model.inv_mass[i], kick, model.sim.sewing_speed);
    for (k, sl) in model.seam_slides.iter().enumerate() {
        if !closed[model.slide_flag(k)] {
            let i = sl.vertex as usize;
            force[i] += bounded(i, (sl.target(x) - x[i]) * sl.stiffness, sl.target(v));
        }
    }
    for (g, group) in model.weld_groups.iter().enumerate() {
        if model.weld_closed(closed, g) {
            continue;
        }
        let seam_v = group.mean(v, &model.mass, &model.inv_mass);
        for &i in &group.members {
            let pull: DVec3 = group.members.iter().filter(|&&j| j != i).map(|&j| (x[j as usize] - x[i as usize]) * group.stiffness).sum();
            force[i as usize] += bounded(i as usize, pull, seam_v);
        }
    }
}

/// Closed seams hold as one: each closed slide takes its target of `v`,
/// each closed weld group its members' mean (velocities: momentum kept;
/// also used for positions). Whether any value changed.
pub fn hold_closed_seams(model: &Model, closed: &[bool], v: &mut [DVec3]) -> bool {
    let mut changed = false;
    for (k, sl) in model.seam_slides.iter().enumerate() {
        if closed[model.slide_flag(k)] {
            let target = sl.target(v);
            changed |= v[sl.vertex as usize] != target;
            v[sl.vertex as usize] = target;
        }
    }
    for g in 0..model.weld_groups.len() {
        if model.weld_closed(closed, g) {
            changed |= weld(model, g, v);
        }
    }
    changed
}

/// Every member of weld group `g` at the members' mean of `v`; whether any moved.
fn weld(model: &Model, g: usize, v: &mut [DVec3]) -> bool {
    let group = &model.weld_groups[g];
    let m = group.mean(v, &model.mass, &model.inv_mass);
    let mut changed = false;
    for &i in &group.members {
        changed |= v[i as usize] != m;
        v[i as usize] = m;
    }
    changed
}

/// Puts every closed seam's vertices back at their one point (position and
/// velocity); whether any was apart.
pub fn rejoin_closed_seams(model: &Model, closed: &[bool], x: &mut [DVec3], v: &mut [DVec3]) -> bool {
    let moved_v = hold_closed_seams(model, closed, v);
    hold_closed_seams(model, closed, x) | moved_v
}

/// Whether weld group `g` is closed or closes at positions `x`.
fn welded(model: &Model, closed: &[bool], x: &[DVec3], g: u32) -> bool {
    g != u32::MAX && (model.weld_closed(closed, g as usize) || model.weld_groups[g as usize].within_tolerance(x))
}

/// Closes every open weld group whose members are all within its tolerance
/// of each other, and every open slide within its tolerance of its target
/// or whose segment's two ends are welded (closed, or closing now: a slide
/// between two sewn points is held on their segment however far its own
/// springs hold it off, as a matched pair is sewn), joining their positions
/// and velocities.
pub fn close_seams(model: &Model, x: &mut [DVec3], v: &mut [DVec3], closed: &mut [bool]) {
    for (k, sl) in model.seam_slides.iter().enumerate() {
        let i = sl.vertex as usize;
        let ends = |c: &[bool]| welded(model, c, x, model.weld_group_of[sl.a as usize]) && welded(model, c, x, model.weld_group_of[sl.b as usize]);
        if !closed[model.slide_flag(k)] && ((sl.target(x) - x[i]).length() < sl.tolerance || ends(closed)) {
            closed[model.slide_flag(k)] = true;
            x[i] = sl.target(x);
            v[i] = sl.target(v);
        }
    }
    for (g, group) in model.weld_groups.iter().enumerate() {
        if !model.weld_closed(closed, g) && group.within_tolerance(x) {
            for &p in &group.pairs {
                closed[p as usize] = true;
            }
            weld(model, g, x);
            weld(model, g, v);
        }
    }
}

/// A closed weld group's members share one normal: the sum of all their
/// triangles' (`sums`: per vertex, its triangles' area-weighted normals, unnormalised).
pub fn weld_normal_sums(model: &Model, closed: &[bool], sums: &mut [DVec3]) {
    for (g, group) in model.weld_groups.iter().enumerate() {
        if model.weld_closed(closed, g) {
            let n: DVec3 = group.members.iter().map(|&i| sums[i as usize]).sum();
            for &i in &group.members {
                sums[i as usize] = n;
            }
        }
    }
}
