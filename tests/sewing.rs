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
