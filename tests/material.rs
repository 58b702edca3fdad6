//! A pattern piece's material given as moduli (membrane stretch modulus,
//! bending stiffness, damping per area): its damping rate and stability
//! bound follow the mesh as a membrane's should, and the same square meshed
//! at 2, 1.4 and 1 cm hangs to the same shape within 5%.
//!
//! The square is held by two 3 cm clips at its top corners, not by its two
//! corner vertices: a pinned vertex carries a point load, under which a
//! membrane's displacement is singular (it grows as the mesh is refined),
//! and the corner's one or two triangles made the sag alternate between
//! edge lengths (19.3, 24.5, 20.4, 25.4 mm at 2.2 to 1.6 cm). Held by
//! clips, the sag converges as the mesh is refined once the mesher lays a
//! boundary layer of near-equilateral triangles (pattern::mesher); without
//! the layer it scattered by ±6% with the lattice's phase against the edges.
mod common;
use clothbench::model::Model;
use clothbench::runner::{self, drape::RestCriterion, NoObserver, RunOptions};
use clothbench::scene::CollisionMethod;
use common::*;

/// A 0.2 m square held by 3 cm clips at its two top corners, no strain limit (the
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
outline = [[0.0, 0.0], [0.2, 0.0], [0.2, 0.2], [0.17, 0.2], [0.03, 0.2], [0.0, 0.2]]
edges = {{ right_clip = [2, 3], left_clip = [4, 5] }}
pinned_edges = ["right_clip", "left_clip"]
edge_length = {h}
density = 0.2
stretch_modulus = 6.0
bend_modulus = 2e-6
damping_per_area = 2.0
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
fn a_square_hangs_within_5_percent_alike_at_three_edge_lengths() {
    let runs: Vec<(f64, (f64, f64, f64))> = [0.02, 0.014, 0.01].iter().map(|&h| (h, hang(h))).collect();
    for (h, (sag, drop, bound)) in &runs {
        eprintln!("edge {h} m: top-edge sag {:.2} mm, bottom-edge middle {:.2} mm below the rest, stability bound {bound:.3e} s", sag * 1e3, drop * 1e3);
    }
    let (_, (sag0, drop0, bound0)) = runs[0];
    assert!(sag0 > 1e-3 && drop0 > 1e-3, "it hangs: sag {sag0}, drop {drop0}");
    for (h, (sag, drop, _)) in &runs[1..] {
        assert!((sag / sag0 - 1.0).abs() < 0.05, "{h} m: sag {sag} against {sag0} at 2 cm");
        assert!((drop / drop0 - 1.0).abs() < 0.05, "{h} m: drop {drop} against {drop0} at 2 cm");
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

/// A clip names a run of the outline: an unknown name is refused, naming the field and the runs there are.
#[test]
fn a_pinned_edge_naming_no_run_is_refused_naming_the_runs() {
    let bad = square(0.02).replace(r#"pinned_edges = ["right_clip", "left_clip"]"#, r#"pinned_edges = ["right_clip", "top"]"#);
    let e = clothbench::scene::LoadedScene::from_text("t", std::path::Path::new("t.toml"), &bad).unwrap_err().to_string();
    assert!(e.contains("cloth[0].pattern.pinned_edges[1]") && e.contains("left_clip, right_clip") && e.contains("\"top\""), "{e}");
}

/// Every vertex of a clip's run is pinned, and nothing else.
#[test]
fn a_clip_pins_every_vertex_of_its_run() {
    let model = Model::build(&from_text(&square(0.01))).unwrap();
    let pinned: Vec<usize> = (0..model.vertex_count()).filter(|&i| model.is_pinned(i)).collect();
    // Each 3 cm clip at 1 cm: 4 vertices on the top edge.
    assert_eq!(pinned.len(), 8, "{pinned:?}");
    for &i in &pinned {
        let p = model.flat_positions[i];
        assert!((p.y - 0.2).abs() < 1e-9 && (p.x <= 0.03 + 1e-9 || p.x >= 0.17 - 1e-9), "pinned vertex {i} at {p}");
    }
}

/// The mesher lays its boundary layer where the material is given by
/// moduli (springs derived from the mesh), not where it is given per spring
/// (those pieces keep the mesh they were tuned on), unless the piece says.
#[test]
fn a_piece_given_by_moduli_is_meshed_with_a_boundary_layer_unless_it_says_not() {
    use clothbench::pattern::BoundaryRows;
    let rows = |text: &str| from_text(text).scene.cloths[0].pattern.as_ref().unwrap().boundary_rows();
    assert_eq!(rows(&square(0.02)), BoundaryRows::Layer);
    let per_spring = square(0.02).replace("stretch_modulus = 6.0\n", "").replace("[cloth.pattern]", "stretch = 40.0\n[cloth.pattern]");
    assert_eq!(rows(&per_spring), BoundaryRows::Lattice);
    assert_eq!(rows(&square(0.02).replace("edge_length", "boundary_layer = false\nedge_length")), BoundaryRows::Lattice);
}
