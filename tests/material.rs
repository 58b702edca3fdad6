//! A pattern piece's material given as moduli (membrane stretch modulus,
//! bending stiffness, damping per area): its damping rate and stability
//! bound follow the mesh as a membrane's should, and the same square meshed
//! at 2, 1.4 and 1 cm hangs to nearly the same shape. Not yet within the 5%
//! issue 34 asks: measured 25.6, 26.6 and 23.2 mm of sag with the springs
//! fitted per triangle (pattern::membrane; the plain lumped k = E·A/L² gave
//! 24.8, 25.8 and 21.5 mm); the bound below guards what holds today.
mod common;
use clothbench::model::Model;
use clothbench::runner::{self, drape::RestCriterion, NoObserver, RunOptions};
use clothbench::scene::CollisionMethod;
use common::*;

/// A 0.2 m square pinned at its two top corners, no strain limit (the
/// elastic solution is what is compared), meshed at `h` m.
fn square(h: f64) -> String {
    format!(
        r#"description = "a hanging square meshed at {h} m"
[simulation]
dt = 0.0002
steps = 40000
velocity_passes = 0
[[cloth]]
name = "square"
origin = [0.0, 0.0, 0.0]
u_axis = [1.0, 0.0, 0.0]
v_axis = [0.0, 1.0, 0.0]
[cloth.pattern]
outline = [[0.0, 0.0], [0.2, 0.0], [0.2, 0.2], [0.0, 0.2]]
edge_length = {h}
density = 0.2
stretch_modulus = 6.0
bend_modulus = 2e-6
damping_per_area = 2.0
pins = [2, 3]
"#
    )
}

/// (sag of the top edge's middle below the pins, drop of the bottom edge's middle), m, at rest.
fn hang(h: f64) -> (f64, f64, f64) {
    let scene = from_text(&square(h));
    let model = Model::build(&scene).unwrap();
    let mut t = clothbench::make_technique("cpu", &model, CollisionMethod::Exact).unwrap();
    let opts = RunOptions { until_rest: Some(RestCriterion { speed: 1e-4, moving_share: 1e-9, min_time: 3.0 }), ..RunOptions::new(model.sim.steps) };
    let out = runner::run(&model, t.as_mut(), &mut NoObserver, opts).unwrap();
    assert!(out.summary.drape.as_ref().is_some_and(|d| d.converged), "{h} m: not at rest: {:?}", out.summary.drape);
    let near = |p: glam::DVec2| {
        (0..model.vertex_count()).min_by(|&a, &b| (model.flat_positions[a] - p).length().total_cmp(&(model.flat_positions[b] - p).length())).unwrap()
    };
    let (top, bottom) = (near(glam::DVec2::new(0.1, 0.2)), near(glam::DVec2::new(0.1, 0.0)));
    let x = &out.state.x;
    (0.2 - x[top].y, -x[bottom].y, model.stability_bound())
}

#[test]
fn a_square_hangs_within_12_percent_alike_at_three_edge_lengths() {
    let runs: Vec<(f64, (f64, f64, f64))> = [0.02, 0.014, 0.01].iter().map(|&h| (h, hang(h))).collect();
    for (h, (sag, drop, bound)) in &runs {
        eprintln!("edge {h} m: top-edge sag {:.2} mm, bottom-edge middle {:.2} mm below the rest, stability bound {bound:.3e} s", sag * 1e3, drop * 1e3);
    }
    let (_, (sag0, drop0, bound0)) = runs[0];
    assert!(sag0 > 1e-3 && drop0 > 1e-3, "it hangs: sag {sag0}, drop {drop0}");
    for (h, (sag, drop, _)) in &runs[1..] {
        assert!((sag / sag0 - 1.0).abs() < 0.12, "{h} m: sag {sag} against {sag0} at 2 cm");
        assert!((drop / drop0 - 1.0).abs() < 0.12, "{h} m: drop {drop} against {drop0} at 2 cm");
    }
    // A membrane's fastest mode goes as sqrt(E / (rho h^2)): the bound halves with the edge length.
    let (_, (_, _, bound2)) = runs[2];
    let ratio = bound0 / bound2;
    assert!((ratio - 2.0).abs() < 0.4, "stability bound at 2 cm over 1 cm: {ratio}");
}

/// Damping per area gives every vertex the same rate c/m, at any edge length.
#[test]
fn damping_per_area_gives_one_damping_rate_at_every_edge_length() {
    for h in [0.02, 0.01] {
        let model = Model::build(&from_text(&square(h))).unwrap();
        for (c, m) in model.damping.iter().zip(&model.mass) {
            assert!((c / m - 2.0 / 0.2).abs() < 1e-9, "{h} m: c/m = {}", c / m);
        }
    }
}

/// Per-spring keys and moduli do not mix, and a pattern piece needs a stretch of one kind.
#[test]
fn a_piece_with_both_a_stiffness_and_a_modulus_is_refused_naming_the_key() {
    let both = square(0.02).replace("[cloth.pattern]", "stretch = 40.0\n[cloth.pattern]");
    let e = clothbench::scene::LoadedScene::from_text("t", std::path::Path::new("t.toml"), &both).unwrap_err().to_string();
    assert!(e.contains("cloth[0].pattern.stretch_modulus") && e.contains("not both"), "{e}");
    let none = square(0.02).replace("stretch_modulus = 6.0\n", "");
    let e = clothbench::scene::LoadedScene::from_text("t", std::path::Path::new("t.toml"), &none).unwrap_err().to_string();
    assert!(e.contains("cloth[0].stretch"), "{e}");
}
