//! Garments ride a moving body (issue 34, item 1): a contact carries the
//! body's velocity at its point, and the response and friction act relative
//! to it. Exact detection takes it from the body's motion (a rigid body's,
//! rotation included; a mesh body's vertices interpolated over the nearest
//! triangle); rays keep theirs.
mod common;
use clothbench::scene::CollisionMethod;
use common::*;
use glam::DVec3;

/// The issue's case: a 24×24 sheet settles on a sphere (friction 0.8),
/// then the sphere slides 0.3 m sideways over 1.2 s.
const SLIDE: &str = r#"description = "a sheet settles on a sphere, then the sphere slides 0.3 m sideways"
[simulation]
dt = 0.001
steps = 1700
[collision]
method = "exact"
friction_coefficient = 0.8
offset = 0.002
[[cloth]]
grid = [24, 24]
spacing = 0.015
origin = [-0.1725, 0.22, 0.1725]
u_axis = [1.0, 0.0, 0.0]
v_axis = [0.0, 0.0, -1.0]
mass = 0.1
stretch = 60.0
shear = 20.0
bend = 2.0
damping = 0.003
[body]
kind = "sphere"
radius = 0.2
[[body.keyframe]]
time = 0.5
translate = [0.0, 0.0, 0.0]
[[body.keyframe]]
time = 1.7
translate = [0.3, 0.0, 0.0]
"#;

fn mean(x: &[DVec3]) -> DVec3 {
    x.iter().copied().sum::<DVec3>() / x.len() as f64
}

#[test]
fn a_sheet_rides_a_sliding_sphere_with_exact_and_rays_detection() {
    for method in [CollisionMethod::Exact, CollisionMethod::Rays] {
        let (_, out) = run_scene(&from_text(SLIDE), method, 1700);
        let m = mean(&out.state.x);
        eprintln!("{}: mean x {:.3} m, mean y {:.3} m", method.name(), m.x, m.y);
        assert!((m.x - 0.3).abs() <= 0.03, "{}: the sheet must ride along (mean x {:.3} m, the sphere moved 0.3 m)", method.name(), m.x);
        assert!(m.y > 0.1, "{}: still on top (mean y {:.3} m)", method.name(), m.y);
    }
}

/// A sheet on a capsule lying along z that rolls a quarter turn about its
/// own axis: friction carries the sheet round with its surface, which only
/// the rotation moves (the capsule's centre stays put).
#[test]
fn a_sheet_on_a_body_spinning_about_its_axis_is_carried_round() {
    let spin = SLIDE
        .replace("kind = \"sphere\"\nradius = 0.2", "kind = \"capsule\"\nradius = 0.2\ncenter = [0.0, 0.0, -0.4]\naxis = [0.0, 0.0, 0.8]")
        .replace("translate = [0.3, 0.0, 0.0]", "translate = [0.0, 0.0, 0.0]\nrotate = [0.0, 0.0, -30.0]")
        .replace("time = 0.5\ntranslate = [0.0, 0.0, 0.0]", "time = 0.5\ntranslate = [0.0, 0.0, 0.0]\nrotate = [0.0, 0.0, 0.0]");
    let loaded = from_text(&spin);
    let (model, out) = run_scene(&loaded, CollisionMethod::Exact, 1700);
    // The sheet's angle about the capsule's axis (z), from the vertical.
    let angle = |x: &[DVec3]| {
        let m = mean(x);
        m.x.atan2(m.y).to_degrees()
    };
    let (before, after) = (angle(&model.initial_state().x), angle(&out.state.x));
    eprintln!("sheet angle about the axis: {before:.1} deg -> {after:.1} deg (the capsule turned 30 deg clockwise about z)");
    // Rz(-30 deg) turns +y towards +x: the sheet's angle from +y grows.
    assert!(after - before >= 15.0, "carried round by at least half the capsule's turn: {before:.1} -> {after:.1} deg");
    assert!(mean(&out.state.x).y > 0.1, "still on top");
}

/// At rest a body's surface velocity is zero: a static scene's contacts
/// carry none (the golden recordings pin the rest of it).
#[test]
fn a_body_at_rest_gives_contacts_no_surface_velocity() {
    let loaded = load("drop-sphere");
    let model = clothbench::model::Model::build(&loaded).unwrap();
    let body = model.body.at(0.0);
    let x: Vec<DVec3> = model.rest_positions.iter().map(|p| DVec3::new(p.x, 0.199, p.z)).collect();
    let mut contacts = clothbench::collision::Contacts::default();
    contacts.body.resize(x.len(), None);
    clothbench::collision::exact::detect(&body, None, &x, model.collision.offset, &mut contacts);
    let hit: Vec<_> = contacts.body.iter().flatten().collect();
    assert!(!hit.is_empty());
    assert!(hit.iter().all(|c| c.surface_velocity == DVec3::ZERO));
}
