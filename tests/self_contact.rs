//! Cloth-cloth contact by proximity (issue 46, item 1; `collision.self_contact
//! = "proximity"`) on the cpu reference: what the paper's rays let through,
//! it holds, counted by the judge's crossing count at every checked step.
mod common;
use clothbench::metrics::SelfIntersections;
use clothbench::model::Model;
use clothbench::scene::{CollisionMethod, SelfContact};
use common::*;

/// Crossings (the judge's count) every `every` steps of `steps`, on the cpu by `method`.
fn crossings_over(scene: &clothbench::scene::LoadedScene, method: CollisionMethod, steps: usize, every: usize) -> Vec<(usize, usize)> {
    let model = Model::build(scene).unwrap();
    let mut t = clothbench::make_technique("cpu", &model, method).unwrap();
    let (mut count, mut step, mut out) = (SelfIntersections::default(), 0, Vec::new());
    steps_from(&model, t.as_mut(), model.initial_state(), steps, |s| {
        step += 1;
        if step % every == 0 {
            out.push((step, count.count(&model, &s.x)));
        }
    });
    out
}

/// Where the dropped ribbon's highest point ends against the held one's
/// lowest after `steps` (m; positive: it hangs over it like a towel on a rail).
fn dropped_above_held(scene: &clothbench::scene::LoadedScene, steps: usize) -> f64 {
    let model = Model::build(scene).unwrap();
    let mut t = clothbench::make_technique("cpu", &model, CollisionMethod::Exact).unwrap();
    let end = steps_from(&model, t.as_mut(), model.initial_state(), steps, |_| {});
    let dropped = &model.pieces[1];
    let top = (dropped.first..dropped.first + dropped.count).map(|i| end.x[i as usize].y).fold(f64::NEG_INFINITY, f64::max);
    let held = (0..model.pieces[0].count).map(|i| end.x[i as usize].y).fold(f64::INFINITY, f64::min);
    top - held
}

/// Two horizontal ribbons passing through each other cross only for the
/// step they pass, so where each ends tells: without a cloth-cloth contact
/// the dropped one falls past the held one; with proximity it lies on it,
/// and no checked step has a crossing.
#[test]
fn proximity_keeps_the_crossed_ribbons_apart_where_without_it_they_pass_through() {
    let with = from_text(CROSSED_RIBBONS);
    let mut without = with.clone();
    without.scene.collision.self_contact = SelfContact::None;
    let fell = dropped_above_held(&without, 600);
    assert!(fell < 0.0, "without a cloth-cloth contact the dropped ribbon falls through the held one ({fell:.4} m)");
    let lies = dropped_above_held(&with, 600);
    assert!(lies > 0.0, "with proximity it lies on the held one ({lies:.4} m above its lowest point)");
    let crossings = crossings_over(&with, CollisionMethod::Exact, 600, 10);
    assert!(crossings.iter().all(|(_, n)| *n == 0), "with proximity: {crossings:?}");
}

/// The paper's rays let the folding sheet through itself (17 crossings at the
/// end, first at step 470; tests/crossings.rs): by proximity, with the floor
/// by exact, none at any checked step, strain and the floor as before.
#[test]
fn proximity_keeps_the_self_fold_free_of_crossings_at_every_checked_step() {
    let mut scene = load("self-fold");
    scene.scene.collision.method = CollisionMethod::Exact;
    scene.scene.collision.self_collision = false;
    scene.scene.collision.self_contact = SelfContact::Proximity;
    let (_, out) = run_scene(&scene, CollisionMethod::Exact, 1500);
    let counted: Vec<(u64, usize)> = out.history.iter().filter_map(|m| m.self_intersections.map(|n| (m.step, n))).collect();
    assert!(counted.len() >= 10, "crossings are counted at every checked step: {counted:?}");
    assert!(counted.iter().all(|(_, n)| *n == 0), "crossings at {:?}", counted.iter().filter(|(_, n)| *n > 0).collect::<Vec<_>>());
    let s = &out.summary;
    assert!(s.first_self_intersection.is_none(), "{:?}", s.first_self_intersection);
    assert!(s.final_strain <= scene.scene.simulation.tau + 0.01, "strain {}", s.final_strain);
    assert_eq!(s.penetrating, 0, "nothing left under the floor");
}

/// t1 and t2 refuse a scene with the proximity contact, naming the key;
/// t3 runs it (src/backends/cuda_rays/proximity.rs): where it cannot be
/// made here, it is for want of CUDA, not for the key.
#[test]
fn the_image_space_techniques_say_they_lack_the_proximity_contact_and_t3_has_it() {
    let mut scene = load("self-fold");
    scene.scene.collision.self_contact = SelfContact::Proximity;
    let model = Model::build(&scene).unwrap();
    for (name, method) in [("t1", CollisionMethod::Image), ("t2", CollisionMethod::Image)] {
        let e = clothbench::make_technique(name, &model, method).err().unwrap_or_else(|| panic!("{name} made"));
        assert!(e.to_string().contains("self_contact"), "{name}: {e}");
    }
    if let Err(e) = clothbench::make_technique("t3", &model, CollisionMethod::Rays) {
        assert!(!e.to_string().contains("self_contact"), "t3: {e}");
        eprintln!("SKIPPED t3's part: {e}");
    }
}

/// Crossings (the judge's count) every 10 steps over `steps` of the
/// poked-through sheets (tests/common: POKED_THROUGH), on the reference.
fn poked_through_crossings(steps: usize) -> Vec<(usize, usize)> {
    let (model, s) = poked_through();
    let mut t = clothbench::make_technique("cpu", &model, CollisionMethod::Exact).unwrap();
    crossings_every_10(&model, t.as_mut(), s, steps)
}

/// A crossing the run starts with is undone: the poked vertex, which the
/// edges through the lower sheet part from the rest of its sheet, is sent
/// back (without that, the contact's continuous test would hold it where it is).
#[test]
fn a_vertex_started_through_another_sheet_is_sent_back() {
    let c = poked_through_crossings(300);
    assert!(c[0].1 > 0, "it starts crossed: {c:?}");
    let cleared = c.iter().find(|(_, n)| *n == 0).map(|(s, _)| *s).unwrap_or_else(|| panic!("never untangled: {c:?}"));
    assert!(cleared <= 50, "untangled by step {cleared}: {c:?}");
    assert!(c.iter().filter(|(s, _)| *s >= cleared).all(|(_, n)| *n == 0), "and stays so: {c:?}");
}
