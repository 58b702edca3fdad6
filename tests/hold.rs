//! Held edges (GarmentCode's attachment constraint, issue 44 item 3): a
//! pattern piece's labelled edges held where they start along an axis until
//! `simulation.hold_until`, free across it, released after; a GarmentCode
//! garment's `hold` labels pick the edges.
mod common;
use clothbench::model::Model;
use clothbench::scene::CollisionMethod;
use common::*;

#[test]
fn a_held_edge_keeps_its_height_until_released_and_falls_after() {
    let scene = from_text(HELD_SHEET);
    let model = Model::build(&scene).unwrap();
    let held: Vec<usize> = model.holds.iter().map(|h| h.vertex as usize).collect();
    assert_eq!(held.len(), 11, "the top edge's 11 vertices at 3 cm");
    assert!(held.iter().all(|&i| (model.rest_positions[i].y - 1.3).abs() < 1e-9));
    let mut cpu = clothbench::make_technique("cpu", &model, CollisionMethod::Exact).unwrap();
    let mut s = model.initial_state();
    let mut during = 0.0f64;
    let control = clothbench::technique::Control { body: None, body_moved: false, body_velocity: None, record_rays: false, readback: true };
    for step in 0..400 {
        clothbench::technique::advance_from(cpu.as_mut(), &model, &mut s, 1, &control).unwrap();
        if step < 190 {
            during = during.max(held.iter().map(|&i| (s.x[i].y - 1.3).abs()).fold(0.0, f64::max));
        }
    }
    // Held: the sheet's weight (0.0135 kg over 11 vertices) on springs of m ω², ω = 300/s.
    assert!(during < 5e-3, "the held edge moved {during} m along its axis while held");
    let free_bottom = model.rest_positions.iter().enumerate().filter(|(_, p)| p.y < 1.0 + 1e-9).map(|(i, _)| i).collect::<Vec<_>>();
    assert!(!free_bottom.is_empty());
    let fallen = held.iter().map(|&i| 1.3 - s.x[i].y).fold(f64::INFINITY, f64::min);
    // Released at 0.1 s, 0.1 s of free fall: 4.9 cm for a free body.
    assert!(fallen > 0.02, "released, the top edge fell only {fallen} m");
    assert!(model.hold_rate_at_step(199) == 300.0 && model.hold_rate_at_step(200) == 0.0, "released at 0.1 s");
    assert_eq!(model.steps_before_phase_changes(0), 200, "a device batch ends at the release");
}

#[test]
fn a_hold_counts_in_the_stability_bound() {
    let held = Model::build(&from_text(HELD_SHEET)).unwrap();
    let free = Model::build(&from_text(&HELD_SHEET.replace("held_edges = [{ edge = 2, axis = [0.0, 1.0, 0.0] }]\n", ""))).unwrap();
    assert!(free.holds.is_empty());
    let stiff = Model::build(&from_text(&HELD_SHEET.replace("hold_until = 0.1", "hold_until = 0.1\nhold_rate = 20000.0"))).unwrap();
    assert!(held.stability_bound() <= free.stability_bound());
    let critically_damped = (2.0 * 2f64.sqrt() - 2.0) / 20000.0;
    assert!(
        stiff.stability_bound() <= critically_damped * (1.0 + 1e-12),
        "a critically damped hold of 20,000/s bounds dt by (2√2 − 2)/ω: {}",
        stiff.stability_bound()
    );
    // And the bound holds: a step 1.2 times the hold's own bound blows up, 0.9 times it does not.
    for (share, stable) in [(0.9, true), (1.2, false)] {
        let text = HELD_SHEET
            .replace("hold_until = 0.1", "hold_until = 1.0\nhold_rate = 20000.0")
            .replace("dt = 0.0005", &format!("dt = {}", share * critically_damped));
        let (_, out) = run_scene(&from_text(&text), CollisionMethod::Exact, 2000);
        assert_eq!(out.blowup.is_none(), stable, "dt = {share} of the hold's bound: {:?}", out.blowup);
    }
}

#[test]
fn a_held_edge_past_the_outline_or_without_a_direction_is_refused_naming_it() {
    for (held, field, expected) in [
        ("{ edge = 4, axis = [0.0, 1.0, 0.0] }", "cloth[0].pattern.held_edges[0].edge", "below 4"),
        ("{ edge = 2, axis = [0.0, 0.0, 0.0] }", "cloth[0].pattern.held_edges[0].axis", "non-zero direction"),
    ] {
        let text = HELD_SHEET.replace("{ edge = 2, axis = [0.0, 1.0, 0.0] }", held);
        let e = clothbench::scene::LoadedScene::from_text("held", std::path::Path::new("/tmp/held.toml"), &text).unwrap_err().to_string();
        assert!(e.contains(field) && e.contains(expected), "{e}");
    }
}

/// GarmentCode's pencil dress labels nine edges `lower_interface` (its
/// skirt's top): `hold = ["lower_interface"]` holds their vertices
/// vertically; a label GarmentCode does not hold is refused naming the key.
#[test]
fn a_garments_hold_labels_pick_the_edges_the_file_labels() {
    let dir = clothbench::scene::scenes_dir();
    let scene = |hold: &str| {
        format!(
            "description = \"held dress\"\n[[garment]]\ngarmentcode = \"{}\"\nstretch = 60.0\ndensity = 0.15\nedge_length = 0.04\nhold = [{hold}]\n[body]\nkind = \"garmentcode\"\nname = \"mean_all\"\n",
            dir.join("garmentcode/dress_pencil_specification.json").display()
        )
    };
    let load = |text: &str| clothbench::scene::LoadedScene::from_text("held", std::path::Path::new("/tmp/held.toml"), text);
    let loaded = load(&scene("\"lower_interface\"")).unwrap();
    let held: Vec<usize> = loaded.scene.cloths.iter().map(|c| c.pattern.as_ref().map_or(0, |p| p.held_edges.len())).collect();
    assert_eq!(held.iter().sum::<usize>(), 9, "{held:?}");
    let model = Model::build(&loaded).unwrap();
    assert!(model.holds.len() > 9 && model.holds.iter().all(|h| h.axis == glam::DVec3::Y), "{} held vertices", model.holds.len());
    let none = Model::build(&load(&scene("")).unwrap()).unwrap();
    assert!(none.holds.is_empty());
    let e = load(&scene("\"waistband\"")).unwrap_err().to_string();
    assert!(e.contains("garment[0].hold[0]") && e.contains("lower_interface, right_collar, left_collar, strapless_top"), "{e}");
}
