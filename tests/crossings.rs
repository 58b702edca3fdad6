//! The judge's count of cloth edges through cloth triangles (issue 46, item
//! 3), checked against an independent count: every edge against every
//! triangle (no BVH), crossing decided by signs of tetrahedron volumes
//! (no ray parameter). And a run says at which checked step crossings
//! first came and when they were most, not only how many are left.
mod common;
use clothbench::metrics::SelfIntersections;
use clothbench::model::Model;
use clothbench::scene::CollisionMethod;
use common::*;
use glam::DVec3;

/// Six times the signed volume of (a, b, c, d).
fn orient(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    (b - a).cross(c - a).dot(d - a)
}

/// Whether segment pq passes through triangle abc's interior: p and q on
/// opposite sides of its plane, and the line pq on one side of each of its
/// three edges.
fn crosses(p: DVec3, q: DVec3, a: DVec3, b: DVec3, c: DVec3) -> bool {
    // Signed distances to the plane; an end within 1e-10 m of it (a flat
    // sheet's vertices, whose volumes are rounding noise) is on it, not through it.
    let area2 = (b - a).cross(c - a).length();
    let (dp, dq) = (orient(a, b, c, p) / area2, orient(a, b, c, q) / area2);
    if dp * dq >= 0.0 || dp.abs() < 1e-10 || dq.abs() < 1e-10 {
        return false;
    }
    let e = [orient(p, q, a, b), orient(p, q, b, c), orient(p, q, c, a)];
    e.iter().all(|v| *v > 0.0) || e.iter().all(|v| *v < 0.0)
}

/// Edges crossing a triangle they share no vertex with (a welded group's
/// members are one vertex), every pair tried.
fn brute_force(model: &Model, x: &[DVec3]) -> usize {
    let same = |u: u32, v: u32| u == v || (model.weld_root(u) != u32::MAX && model.weld_root(u) == model.weld_root(v));
    model
        .edges
        .iter()
        .filter(|e| {
            model.triangles.iter().any(|t| {
                !t.iter().any(|&v| same(v, e[0]) || same(v, e[1]))
                    && crosses(x[e[0] as usize], x[e[1] as usize], x[t[0] as usize], x[t[1] as usize], x[t[2] as usize])
            })
        })
        .count()
}

/// Counts of edges within 1e-9 of a triangle's plane or edge are decided
/// by rounding either way in both counts; the random cases keep clear of that.
fn assert_counts_agree(what: &str, model: &Model, x: &[DVec3]) -> usize {
    let judged = SelfIntersections::default().count(model, x);
    let brute = brute_force(model, x);
    assert_eq!(judged, brute, "{what}: the judge counts {judged} edges through triangles, every pair tried {brute}");
    brute
}

#[test]
fn the_crossing_count_is_every_pairs_count_on_a_folding_cloth() {
    // self-fold by rays: 400 vertices fold on the floor and cross (17 at the end).
    let scene = load("self-fold");
    let mut seen = Vec::new();
    for steps in [1, 300, 600, 900, 1200, 1500] {
        let (model, out) = run_scene(&scene, CollisionMethod::Rays, steps);
        seen.push(assert_counts_agree(&format!("self-fold after {steps} steps"), &model, &out.state.x));
    }
    assert_eq!(seen[0], 0, "flat at the start");
    assert!(seen.iter().any(|n| *n > 0), "the cloth crosses itself at some point, so both counts are tried on crossings: {seen:?}");
}

#[test]
fn the_crossing_count_is_every_pairs_count_on_crumpled_sheets() {
    let scene = from_text(&format!("description = \"crumpled\"\n{}", grid_strip("crumple", [10, 10], 0.02, [0.0, 0.0, 0.0])));
    let model = Model::build(&scene).unwrap();
    let x0 = model.initial_state().x;
    let mut rng = Lcg(46);
    let mut total = 0;
    for k in 0..20 {
        // Each vertex thrown up to 1-3 cm off the flat sheet: a few to hundreds of crossings.
        let amp = 0.01 * (1 + k % 3) as f64;
        let x: Vec<DVec3> = x0.iter().map(|p| *p + DVec3::new(rng.next(), rng.next(), rng.next()) * amp).collect();
        total += assert_counts_agree(&format!("crumpled sheet {k}"), &model, &x);
    }
    assert!(total > 20, "the crumpled sheets cross themselves: {total}");
}

#[test]
fn a_sheet_folded_through_itself_counts_the_edges_that_pierce_it() {
    // A 10x10 sheet in the x-y plane; its last three columns folded back
    // over it and down through it: the edges that pass its plane inside it cross it.
    let scene = from_text(&format!("description = \"pierced\"\n{}", grid_strip("pierced", [10, 10], 0.02, [0.0, 0.0, 0.0])));
    let model = Model::build(&scene).unwrap();
    let mut x = model.initial_state().x;
    let judged_flat = assert_counts_agree("flat", &model, &x);
    assert_eq!(judged_flat, 0);
    let xs: Vec<f64> = x.iter().map(|p| p.x).collect();
    let x_max = xs.iter().copied().fold(f64::MIN, f64::max);
    for p in x.iter_mut().filter(|p| p.x > x_max - 0.05) {
        // Folded back over the sheet, 0.5 cm above it at its fold and 1 cm below it at its end.
        let d = x_max - p.x;
        *p = DVec3::new(x_max - 0.1 - d, p.y + 0.001, 0.004 - 0.3 * d);
    }
    let n = assert_counts_agree("folded through", &model, &x);
    assert!(n > 0, "the folded columns pass through the sheet");
}

#[test]
fn a_run_reports_the_first_and_the_worst_checked_step_with_crossings() {
    let scene = load("self-fold");
    let (_, out) = run_scene(&scene, CollisionMethod::Rays, 1500);
    let s = &out.summary;
    let counted: Vec<(u64, usize)> = out.history.iter().filter_map(|m| m.self_intersections.map(|n| (m.step, n))).collect();
    assert!(!counted.is_empty(), "self-fold by rays counts crossings at every checked step");
    let first = counted.iter().find(|(_, n)| *n > 0).copied();
    let worst = counted.iter().copied().fold(None, |w: Option<(u64, usize)>, c| if w.is_none_or(|w| c.1 > w.1) { Some(c) } else { w });
    assert_eq!(s.first_self_intersection.map(|c| (c.step, c.count)), first, "{counted:?}");
    assert_eq!(s.worst_self_intersection.map(|c| (c.step, c.count)), worst, "{counted:?}");
    let (f, w) = (first.unwrap(), worst.unwrap());
    assert!(f.0 < 1500 && w.1 >= s.self_intersections && w.1 >= f.1, "first {f:?}, worst {w:?}, last {}", s.self_intersections);
}
