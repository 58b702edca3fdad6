//! t3's cloth-cloth proximity contact: the pair arithmetic its kernels run
//! (kernels/bvh/proximity.cuh), compiled for the CPU by build.rs, on the
//! cases the reference's own tests use (src/collision/proximity.rs), in f32
//! and placed a metre from the origin as garments are, where f32 keeps
//! only about 1e-7 m of a coordinate; and the whole stage as the kernels
//! run it (the same candidate search, Jacobi rounds), one thread after
//! another on the CPU, in the reference's step in place of its own
//! contact, over whole runs. Runs in CI.
mod common;
use clothbench::collision::proximity::SelfContactCounts;
use clothbench::model::Model;
use clothbench::runner::{self, NoObserver, RunOptions};
use clothbench::scene::{CollisionMethod, SelfContact};
use common::*;
use glam::DVec3;

// kernels/host_check.cpp
extern "C" {
    fn cb_pair_impact(kind: i32, x0: *const f32, u: *const f32, dt: f32, w: *mut f32, normal: *mut f32) -> i32;
    fn cb_pair_repulsion(kind: i32, x0: *const f32, u: *const f32, inv_mass: *const f32, dt: f32, h: f32, friction: f32, du: *mut f32) -> i32;
    fn cb_cubic_roots_in_unit(c: *const f32, roots: *mut f32) -> i32;
    fn cb_proximity_pair_size() -> u32;
    fn cb_proximity_sweeps() -> u32;
    fn cb_proximity_step(
        n: u32,
        x0: *const f32,
        x: *mut f32,
        v: *mut f32,
        tris: *const u32,
        n_tris: u32,
        edges: *const u32,
        tri_edges: *const u32,
        edge_first_tri: *const u32,
        n_edges: u32,
        weld_root: *const u32,
        pieces: *const u32,
        dt: f32,
        h: f32,
        friction: f32,
        untangle_speed: f32,
        plan: *const u32,
        n_ops: u32,
        counts: *mut u32,
    ) -> i32;
}

const VERTEX_TRIANGLE: i32 = 1;
const EDGE_EDGE: i32 = 0;
/// Where the cases sit: a garment's distance from the origin.
const AWAY: DVec3 = DVec3::new(0.7, 1.2, -0.3);

fn flat(p: &[DVec3; 4]) -> [f32; 12] {
    let mut out = [0f32; 12];
    for (k, q) in p.iter().enumerate() {
        out[3 * k..3 * k + 3].copy_from_slice(&[q.x as f32, q.y as f32, q.z as f32]);
    }
    out
}

/// The hit's weights and normal where the motion `u` (m/s) over `dt` makes the pair meet.
fn impact(kind: i32, x0: &[DVec3; 4], u: &[DVec3; 4], dt: f32) -> Option<([f32; 4], DVec3)> {
    let (a, b) = (flat(&x0.map(|p| p + AWAY)), flat(u));
    let (mut w, mut n) = ([0f32; 4], [0f32; 3]);
    // SAFETY: a and b hold 12 floats, w 4, n 3.
    let met = unsafe { cb_pair_impact(kind, a.as_ptr(), b.as_ptr(), dt, w.as_mut_ptr(), n.as_mut_ptr()) };
    (met == 1).then(|| (w, DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64)))
}

/// The reference's case (proximity.rs): an edge moving down through
/// another crossed under it is caught, normal towards where the first
/// started, at the edges' middles; moving apart, or passing beside, not.
#[test]
fn the_kernels_continuous_test_catches_an_edge_moving_through_another() {
    let x0 = [DVec3::new(-0.01, 0.0, 0.0), DVec3::new(0.01, 0.0, 0.0), DVec3::new(0.0, 0.005, -0.01), DVec3::new(0.0, 0.005, 0.01)];
    let down = [DVec3::ZERO, DVec3::ZERO, DVec3::new(0.0, -1.0, 0.0), DVec3::new(0.0, -1.0, 0.0)];
    let (w, n) = impact(EDGE_EDGE, &x0, &down, 0.01).expect("caught");
    assert!((n - DVec3::new(0.0, -1.0, 0.0)).length() < 1e-5, "{n}");
    assert!((w[1] - 0.5).abs() < 1e-3 && (w[3] + 0.5).abs() < 1e-3, "{w:?}");
    assert!(impact(EDGE_EDGE, &x0, &down.map(|u| -u), 0.01).is_none(), "moving apart");
    let beside = x0.map(|p| if p.y > 0.0 { p + DVec3::new(0.02, 0.0, 0.0) } else { p });
    assert!(impact(EDGE_EDGE, &beside, &down, 0.01).is_none(), "passing beside");
}

/// A vertex 3 mm above a 2 cm triangle moving down at 1 m/s for 10 ms goes
/// through it: caught, normal up (to the vertex's start); 5 mm short of it, not.
#[test]
fn the_kernels_continuous_test_catches_a_vertex_through_a_triangle() {
    let x0 = [DVec3::new(0.005, 0.003, 0.005), DVec3::ZERO, DVec3::new(0.02, 0.0, 0.0), DVec3::new(0.0, 0.0, 0.02)];
    let down = [DVec3::new(0.0, -1.0, 0.0), DVec3::ZERO, DVec3::ZERO, DVec3::ZERO];
    let (w, n) = impact(VERTEX_TRIANGLE, &x0, &down, 0.01).expect("caught");
    assert!((n - DVec3::Y).length() < 1e-5, "{n}");
    assert!((w[0] - 1.0).abs() < 1e-6 && (w[1] + w[2] + w[3] + 1.0).abs() < 1e-5, "{w:?}");
    let outside = x0.map(|p| if p.y > 0.0 { p + DVec3::new(0.03, 0.0, 0.0) } else { p });
    assert!(impact(VERTEX_TRIANGLE, &outside, &down, 0.01).is_none(), "beside the triangle");
    assert!(impact(VERTEX_TRIANGLE, &x0, &down, 0.002).is_none(), "a step too short to reach it");
}

/// A vertex 2 mm above a triangle's centroid, all at rest, all of unit
/// inverse mass, thickness 4 mm: the repulsion asks the pair to part at a
/// tenth of the overlap a step, 0.1 (h - d) / dt, shared by the impulse's
/// weights (the vertex 3/4 of it, each corner -1/12); 5 mm above, nothing.
#[test]
fn the_kernels_repulsion_parts_a_pair_within_the_thickness_as_the_reference_asks() {
    let c = DVec3::new(0.02, 0.0, 0.02) / 3.0;
    let x0 = [c + DVec3::new(0.0, 0.002, 0.0), DVec3::ZERO, DVec3::new(0.02, 0.0, 0.0), DVec3::new(0.0, 0.0, 0.02)].map(|p| p + AWAY);
    let (dt, h) = (0.001f32, 0.004f32);
    let repel = |x0: &[DVec3; 4]| {
        let (a, u, inv) = (flat(x0), [0f32; 12], [1f32; 4]);
        let mut du = [0f32; 12];
        // SAFETY: a, u, du hold 12 floats, inv 4.
        let acted = unsafe { cb_pair_repulsion(VERTEX_TRIANGLE, a.as_ptr(), u.as_ptr(), inv.as_ptr(), dt, h, 0.3, du.as_mut_ptr()) };
        (acted, du)
    };
    let (acted, du) = repel(&x0);
    assert_eq!(acted, 1);
    let want = 0.1 * (0.004 - 0.002) / 0.001;
    let parted = du[1] - (du[4] + du[7] + du[10]) / 3.0;
    assert!(((parted as f64) - want).abs() < 1e-3 * want, "relative normal velocity {parted} m/s, want {want}");
    assert!(((du[1] as f64) - 0.75 * want).abs() < 2e-3 * want && ((du[4] as f64) + want / 4.0).abs() < 2e-3 * want, "{du:?}");
    let far = [x0[0] + DVec3::new(0.0, 0.003, 0.0), x0[1], x0[2], x0[3]];
    assert_eq!(repel(&far).0, 0, "5 mm apart, past the thickness");
}

#[test]
fn the_kernels_cubic_root_finder_finds_each_root_in_the_unit_interval() {
    // (t - 0.2)(t - 0.5)(t - 0.9) = t^3 - 1.6 t^2 + 0.73 t - 0.09
    let c = [-0.09f32, 0.73, -1.6, 1.0];
    let mut r = [0f32; 3];
    // SAFETY: c holds 4 floats, r 3.
    let n = unsafe { cb_cubic_roots_in_unit(c.as_ptr(), r.as_mut_ptr()) };
    assert_eq!(n, 3, "{r:?}");
    for (got, want) in r.iter().zip([0.2, 0.5, 0.9]) {
        assert!((got - want).abs() < 1e-5, "{r:?}");
    }
    // t^2 + 1 (as a cubic with no cube): no root.
    let none = [1f32, 0.0, 1.0, 0.0];
    // SAFETY: as above.
    assert_eq!(unsafe { cb_cubic_roots_in_unit(none.as_ptr(), r.as_mut_ptr()) }, 0);
}

#[test]
fn proximity_pairs_match_the_kernels_layout() {
    // SAFETY: no arguments.
    let size = unsafe { cb_proximity_pair_size() } as usize;
    assert_eq!(size, 4 * clothbench::cuda_rays::PAIR_WORDS);
    // SAFETY: no arguments.
    let sweeps = unsafe { cb_proximity_sweeps() };
    assert_eq!(sweeps, clothbench::cuda_rays::PROXIMITY_SWEEPS, "the launch plan and the kernels' counters must agree on the sweeps");
}

/// Two triangles sharing a side: five sides, the shared one once, each
/// triangle's three, each side's first triangle the lower.
#[test]
fn triangle_sides_list_each_side_once_with_its_first_triangle() {
    let (edges, tri_edges, first) = clothbench::cuda_rays::triangle_sides(&[[0, 1, 2], [2, 1, 3]]);
    assert_eq!(edges.len(), 10, "{edges:?}");
    assert_eq!(tri_edges.len(), 6);
    let shared = tri_edges[1];
    assert_eq!(&edges[2 * shared as usize..2 * shared as usize + 2], &[1, 2]);
    assert_eq!(tri_edges[3], shared, "the second triangle's first side is the shared one");
    assert_eq!(first, vec![0, 0, 0, 1, 1]);
}

/// The reference's step with its cloth-cloth contact replaced by the
/// kernels' stage (kernels/host_check.cpp's cb_proximity_step, running the
/// device's own launch plan): the step's motion handed over in f32 and back.
fn with_the_kernels_proximity(model: &Model) -> clothbench::cpu::CpuTechnique {
    let tris: Vec<u32> = model.triangles.iter().flatten().copied().collect();
    let (edges, tri_edges, first) = clothbench::cuda_rays::triangle_sides(&model.triangles);
    let roots: Vec<u32> = (0..model.vertex_count() as u32).map(|v| model.weld_root(v)).collect();
    let sides: Vec<[u32; 2]> = edges.chunks_exact(2).map(|e| [e[0], e[1]]).collect();
    let pieces = clothbench::collision::untangle::pieces(model, &sides);
    let plan = clothbench::cuda_rays::proximity_launch_plan();
    let contact = move |m: &Model, x0: &[DVec3], x: &mut [DVec3], v: &mut [DVec3]| {
        let four = |p: &[DVec3], w: &dyn Fn(usize) -> f32| -> Vec<f32> {
            p.iter().enumerate().flat_map(|(i, q)| [q.x as f32, q.y as f32, q.z as f32, w(i)]).collect()
        };
        let a = four(x0, &|i| m.inv_mass[i] as f32);
        let (mut b, mut c) = (four(x, &|_| 0.0), four(v, &|_| 0.0));
        let mut counts = [0u32; 6];
        let col = &m.collision;
        // SAFETY: a, b, c hold 4 floats a vertex; tris 3 a triangle; edges 2
        // a side, tri_edges 3 a triangle, first 1 a side, roots and pieces 1
        // a vertex; counts the 6 the function writes.
        let overflowed = unsafe {
            cb_proximity_step(
                x.len() as u32,
                a.as_ptr(),
                b.as_mut_ptr(),
                c.as_mut_ptr(),
                tris.as_ptr(),
                m.triangles.len() as u32,
                edges.as_ptr(),
                tri_edges.as_ptr(),
                first.as_ptr(),
                first.len() as u32,
                roots.as_ptr(),
                pieces.as_ptr(),
                m.sim.dt as f32,
                col.self_thickness as f32,
                col.friction_coefficient as f32,
                clothbench::collision::proximity::UNTANGLE_SPEED as f32,
                plan.as_flattened().as_ptr(),
                plan.len() as u32,
                counts.as_mut_ptr(),
            )
        };
        assert_eq!(overflowed, 0, "a candidate search overflowed its stack");
        for i in 0..x.len() {
            // Only what the stage changed comes back (the rest stays f64).
            let (nx, nv) =
                (DVec3::new(b[4 * i] as f64, b[4 * i + 1] as f64, b[4 * i + 2] as f64), DVec3::new(c[4 * i] as f64, c[4 * i + 1] as f64, c[4 * i + 2] as f64));
            if nx != x[i].as_vec3().as_dvec3() || nv != v[i].as_vec3().as_dvec3() {
                (x[i], v[i]) = (nx, nv);
            }
        }
        SelfContactCounts { repulsions: counts[0] as usize, impacts: counts[1] as usize, unresolved: counts[2] as usize, untangled: counts[4] as usize }
    };
    clothbench::cpu::CpuTechnique::new(model, CollisionMethod::Rays).with_self_contact(Box::new(contact))
}

/// Crossings at every checked step (every 10th) of a run of `loaded` with
/// proximity on, by the kernels' stage; and the run's summary.
fn crossings_with_the_kernels_proximity(
    loaded: &mut clothbench::scene::LoadedScene,
    steps: u64,
    every: u64,
) -> (Vec<(u64, usize)>, clothbench::runner::RunOutcome) {
    loaded.scene.collision.self_contact = SelfContact::Proximity;
    let model = Model::build(loaded).unwrap();
    let mut t = with_the_kernels_proximity(&model);
    let mut opts = RunOptions::new(steps);
    opts.check_every = every;
    let out = runner::run(&model, &mut t, &mut NoObserver, opts).unwrap();
    (out.history.iter().filter_map(|m| m.self_intersections.map(|n| (m.step, n))).collect(), out)
}

/// Issue 46 item 2 for t3's contact, decided on the CPU: self-fold (rays for
/// the floor and the paper's cloth-cloth) with the kernels' proximity stage
/// has no crossing at any checked step, as the reference's own contact has
/// (tests/self_contact.rs), and comes to rest within tau + 1%.
#[test]
fn self_fold_with_the_kernels_proximity_has_no_crossing_at_any_checked_step() {
    let (counted, out) = crossings_with_the_kernels_proximity(&mut load("self-fold"), 1500, 10);
    let s = &out.summary;
    let bad: Vec<_> = counted.iter().filter(|c| c.1 > 0).collect();
    eprintln!(
        "self-fold, the kernels' proximity: {} checked steps, crossings at {bad:?}; counts {:?}; strain {:.4}, {} under the floor",
        counted.len(),
        s.self_contact,
        s.final_strain,
        s.penetrating
    );
    assert!(counted.len() >= 100, "crossings counted at every checked step: {}", counted.len());
    assert!(bad.is_empty(), "crossings at {bad:?}");
    assert!(s.self_contact.is_some_and(|c| c.repulsions > 0), "the contact acted: {:?}", s.self_contact);
    assert!(s.final_strain <= 0.11 && s.penetrating == 0, "strain {}, {} under the floor", s.final_strain, s.penetrating);
}

/// The edge-edge case (tests/self_contact.rs): two ribbons crossed like an
/// X, one dropped onto the other, edges moving through edges. With the
/// kernels' stage no checked step has a crossing and the dropped ribbon
/// ends lying on the held one (without a contact it falls through).
#[test]
fn the_kernels_proximity_keeps_the_crossed_ribbons_apart() {
    let mut loaded = from_text(CROSSED_RIBBONS);
    let (counted, out) = crossings_with_the_kernels_proximity(&mut loaded, 600, 1);
    let model = Model::build(&loaded).unwrap();
    let dropped = &model.pieces[1];
    let top = (dropped.first..dropped.first + dropped.count).map(|i| out.state.x[i as usize].y).fold(f64::NEG_INFINITY, f64::max);
    let held = (0..model.pieces[0].count).map(|i| out.state.x[i as usize].y).fold(f64::INFINITY, f64::min);
    eprintln!(
        "crossed ribbons, the kernels' proximity: crossings {counted:?}; counts {:?}; the dropped one's top {:.4} m over the held one's lowest",
        out.summary.self_contact,
        top - held
    );
    assert!(counted.len() >= 50 && counted.iter().all(|c| c.1 == 0), "{counted:?}");
    assert!(top - held > 0.0, "the dropped ribbon fell through ({:.4} m)", top - held);
}

/// The untangling as the kernels run it (issue 46 item 6 for t3): the
/// poked-through sheets (tests/common), whose poked vertex the edges
/// through the lower sheet part from the rest of its sheet, are uncrossed
/// within 50 steps, as the reference's untangling does
/// (tests/self_contact.rs), and stay so. Checked: with the plan's
/// untangling ops left out, it is never undone.
#[test]
fn the_kernels_untangling_sends_back_a_vertex_started_through_another_sheet() {
    let (model, s) = poked_through();
    let mut t = with_the_kernels_proximity(&model);
    let c = crossings_every_10(&model, &mut t, s, 300);
    eprintln!("poked through, the kernels' untangling: crossings {c:?}");
    assert!(c[0].1 > 0, "it starts crossed: {c:?}");
    let cleared = c.iter().find(|(_, n)| *n == 0).map(|(s, _)| *s).unwrap_or_else(|| panic!("never untangled: {c:?}"));
    assert!(cleared <= 50, "untangled by step {cleared}: {c:?}");
    assert!(c.iter().filter(|(s, _)| *s >= cleared).all(|(_, n)| *n == 0), "and stays so: {c:?}");
}
