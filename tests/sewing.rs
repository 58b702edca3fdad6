//! Sewing that cannot slam: an open seam pulls each vertex at most at the
//! scene's sewing speed, so a seam across a wide gap creeps shut, with or
//! without velocity modification, instead of throwing its small vertices
//! at hundreds of m/s on the first step.
mod common;
use clothbench::model::Model;
use common::*;

/// Two strips 0.45 m apart (GarmentCode lays a shirt's side seams out so),
/// sewn edge to edge, gravity off, no velocity modification: nothing but
/// the seam and the strips' springs moves them.
fn wide_gap(sewing_speed: f64) -> String {
    let (a, b) = (grid_strip("a", [11, 5], 0.025, [0.0, 0.0, 0.0]), grid_strip("b", [11, 5], 0.025, [0.70, 0.0, 0.0]));
    let seam = "[[seam]]\na = { cloth = \"a\", edge = \"i_max\" }\nb = { cloth = \"b\", edge = \"i0\" }\n";
    format!(
        "description = \"a seam across 0.45 m\"\n[simulation]\ndt = 0.0003\nsteps = 2000\ngravity = [0.0, 0.0, 0.0]\nvelocity_passes = 0\nsewing_speed = {sewing_speed}\n{a}{b}{seam}"
    )
}

/// The fastest vertex after each of `steps` steps, m/s, and the model's final seam state.
fn speeds(text: &str, steps: usize) -> (Vec<f64>, usize, usize) {
    let loaded = from_text(text);
    let model = Model::build(&loaded).unwrap();
    let mut tech = clothbench::make_technique("cpu", &model, clothbench::scene::CollisionMethod::Exact).unwrap();
    let mut top = Vec::new();
    let s = steps_from(&model, tech.as_mut(), model.initial_state(), steps, |s| top.push(s.v.iter().map(|v| v.length()).fold(0.0, f64::max)));
    let closed = s.seam_closed.iter().filter(|c| **c).count();
    (top, closed, s.seam_closed.len())
}

/// Stated: at step 1 no vertex is faster than the sewing speed (1 m/s by
/// default) plus 10%; while it sews, no vertex faster than 3 m/s (the
/// strips' springs, undamped and without velocity modification, carry the
/// seam's pull into them as an elastic wave that overshoots it: 2.7 m/s
/// measured; unbounded, the first step alone throws them at tens of m/s).
#[test]
fn a_seam_across_045_m_without_velocity_modification_stays_below_the_sewing_speed() {
    let (top, closed, pairs) = speeds(&wide_gap(1.0), 1000);
    assert!(top[0] <= 1.1, "step 1: a vertex at {} m/s", top[0]);
    let worst = top.iter().cloned().fold(0.0, f64::max);
    assert!(worst <= 3.0, "a vertex reached {worst} m/s while sewing");
    // And it still sews: 0.45 m at 1 m/s a side is 0.23 s; 0.3 s given.
    assert_eq!(closed, pairs, "{closed} of {pairs} seam constraints closed after 0.3 s");
}

/// The same seam unbounded (the paper's spring alone) is the slam the bound
/// exists for: tens of m/s at step 1 on these 1 g vertices.
#[test]
fn the_same_seam_unbounded_slams() {
    let (top, _, _) = speeds(&wide_gap(1e9), 1);
    assert!(top[0] > 10.0, "step 1 unbounded: only {} m/s", top[0]);
}

/// GarmentCode's start (`[[seam]] collapse`): the two strips 0.45 m apart
/// start sewn, each pair one point near the mean of its two (x = 0.475 m),
/// the strips relaxed into place within τ (each carried most of the 0.225 m
/// towards it, nothing stretched past (1 + τ) L), and stay sewn and stable,
/// the strain they start with released at under 2 m/s (with velocity
/// modification on: the relaxation leaves springs up to (1 + τ) L).
#[test]
fn a_collapsed_seam_starts_sewn_within_the_strain_limit() {
    let text = wide_gap(1.0)
        .replace("velocity_passes = 0\n", "")
        .replace("[0.70, 0.0, 0.0]", "[0.35, 0.0, 0.0]")
        .replace("b = { cloth = \"b\", edge = \"i0\" }\n", "b = { cloth = \"b\", edge = \"i0\" }\ncollapse = true\n");
    let model = Model::build(&from_text(&text)).unwrap();
    let start = model.collapsed_start.clone().expect("a collapsed start");
    let s = model.initial_state();
    assert!(s.seam_closed.iter().all(|c| *c), "every seam constraint starts closed");
    for p in &model.seams {
        assert!((s.x[p.a as usize] - s.x[p.b as usize]).length() < 1e-12, "pair {}-{} starts apart", p.a, p.b);
    }
    assert!(start.max_strain <= model.sim.tau + 2e-3, "{start:?}");
    for p in &model.seams {
        // The relaxation moves the collapsed points with the cloth, a little.
        assert!((s.x[p.a as usize].x - 0.475).abs() < 0.005, "pair {} at x = {}", p.a, s.x[p.a as usize].x);
    }
    // The strips each moved most of the way towards the seam, as a whole.
    let mean_x = |piece: usize| {
        let p = &model.pieces[piece];
        (p.first..p.first + p.count).map(|v| s.x[v as usize].x).sum::<f64>() / p.count as f64
    };
    let moved = [mean_x(0) - 0.125, 0.825 - mean_x(1)];
    assert!(moved.iter().all(|m| *m > 0.10 && *m <= 0.225), "the strips moved {moved:?} m");
    let (top, closed, pairs) = speeds(&text, 300);
    assert_eq!(closed, pairs);
    assert!(top.iter().all(|v| v.is_finite() && *v < 2.0), "a vertex reached {} m/s", top.iter().cloned().fold(0.0, f64::max));
}

/// The case: gc-shirt without velocity modification. Unbounded, its
/// seams throw a vertex at 656 m/s on step 1 (a blow-up); bounded at the
/// default sewing speed, 100 steps run stable.
#[test]
fn gc_shirt_without_velocity_modification_does_not_blow_up_at_step_1() {
    let run = |speed: Option<f64>| {
        let mut loaded = load("gc-shirt");
        loaded.scene.simulation.velocity_passes = 0;
        if let Some(s) = speed {
            loaded.scene.simulation.sewing_speed = s;
        }
        run_scene(&loaded, clothbench::scene::CollisionMethod::Exact, 100).1.summary
    };
    let unbounded = run(Some(1e9));
    assert!(!unbounded.stable && unbounded.steps == 0, "unbounded: {:?}", unbounded.blowup);
    let bounded = run(None);
    assert!(bounded.stable && bounded.steps == 100, "bounded: {:?}", bounded.blowup);
}
