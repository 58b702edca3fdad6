//! Garments ride a moving body (issue 34, item 1): a contact carries the
//! body's velocity at its point, and the response and friction act relative
//! to it. Exact detection takes it from the body's motion (a rigid body's,
//! rotation included; a mesh body's vertices interpolated over the nearest
//! triangle); image space from velocity maps rendered beside the depth and
//! normal maps; rays keep theirs.
mod common;
use clothbench::scene::CollisionMethod;
use common::*;
use glam::DVec3;

fn mean(x: &[DVec3]) -> DVec3 {
    x.iter().copied().sum::<DVec3>() / x.len() as f64
}

#[test]
fn a_sheet_rides_a_sliding_sphere_with_exact_and_rays_detection() {
    for method in [CollisionMethod::Exact, CollisionMethod::Rays] {
        let (_, out) = run_scene(&from_text(SLIDING_SPHERE), method, 1700);
        let m = mean(&out.state.x);
        eprintln!("{}: mean x {:.3} m, mean y {:.3} m", method.name(), m.x, m.y);
        assert!((m.x - 0.3).abs() <= 0.03, "{}: the sheet must ride along (mean x {:.3} m, the sphere moved 0.3 m)", method.name(), m.x);
        assert!(m.y > 0.1, "{}: still on top (mean y {:.3} m)", method.name(), m.y);
    }
}

/// Image space responds relative to the velocity maps' surface velocity.
/// With its contacts within the offset (`image_contact = "within_offset"`,
/// exact's test) and cameras looking down on the sheet, the sheet rides
/// the sliding sphere as with exact and rays.
#[test]
fn a_sheet_rides_a_sliding_sphere_with_image_space_contacts_within_the_offset() {
    let (_, out) = run_scene(&from_text(&sliding_sphere_for_image_space()), CollisionMethod::Image, 1700);
    let m = mean(&out.state.x);
    eprintln!("image within the offset, cameras along y: mean x {:.3} m, mean y {:.3} m", m.x, m.y);
    assert!((m.x - 0.3).abs() <= 0.03, "the sheet must ride along (mean x {:.3} m, the sphere moved 0.3 m)", m.x);
    assert!(m.y > 0.1, "still on top (mean y {:.3} m)", m.y);
}

/// With the paper's inside-only test the sheet is dragged along (mean x
/// 0.10 m; 0.02 m when the response ignored the body's motion) but left
/// behind: about 24 of the 576 vertices touch a step against exact's 420,
/// each touching one step in many, and a contact that sticks wastes the
/// rest of its friction (Coulomb's bound is per step), so friction carries
/// little. The README says so.
#[test]
fn image_space_inside_only_drags_the_sheet_with_the_sliding_sphere_by_its_velocity_maps() {
    let (_, out) = run_scene(&from_text(SLIDING_SPHERE), CollisionMethod::Image, 1700);
    let m = mean(&out.state.x);
    eprintln!("image inside only: mean x {:.3} m, mean y {:.3} m", m.x, m.y);
    assert!(m.x > 0.08, "dragged along by the surface's velocity: mean x {:.3} m (0.02 m without velocity maps)", m.x);
}

/// A sheet on a capsule lying along z that rolls a quarter turn about its
/// own axis: friction carries the sheet round with its surface, which only
/// the rotation moves (the capsule's centre stays put).
#[test]
fn a_sheet_on_a_body_spinning_about_its_axis_is_carried_round() {
    let spin = SLIDING_SPHERE
        .replace("kind = \"sphere\"\nradius = 0.2", "kind = \"capsule\"\nradius = 0.2\ncenter = [0.0, 0.0, -0.4]\naxis = [0.0, 0.0, 0.8]")
        .replace("translate = [0.3, 0.0, 0.0]", "translate = [0.0, 0.0, 0.0]\nrotate = [0.0, 0.0, -30.0]")
        .replace("time = 0.5\ntranslate = [0.0, 0.0, 0.0]", "time = 0.5\ntranslate = [0.0, 0.0, 0.0]\nrotate = [0.0, 0.0, 0.0]");
    let loaded = from_text(&spin);
    for method in [CollisionMethod::Exact, CollisionMethod::Image] {
        let (model, out) = run_scene(&loaded, method, 1700);
        // The sheet's angle about the capsule's axis (z), from the vertical.
        let angle = |x: &[DVec3]| {
            let m = mean(x);
            m.x.atan2(m.y).to_degrees()
        };
        let (before, after) = (angle(&model.initial_state().x), angle(&out.state.x));
        eprintln!("{}: sheet angle about the axis: {before:.1} deg -> {after:.1} deg (the capsule turned 30 deg clockwise about z)", method.name());
        // Rz(-30 deg) turns +y towards +x: the sheet's angle from +y grows.
        assert!(after - before >= 15.0, "{}: carried round by at least half the capsule's turn: {before:.1} -> {after:.1} deg", method.name());
        assert!(mean(&out.state.x).y > 0.1, "{}: still on top", method.name());
    }
}

/// The velocity maps hold the surface's velocity where the body is drawn:
/// a sphere sliding and turning about its centre, rendered on the CPU,
/// gives at each drawn pixel the rigid motion's velocity at the surface
/// point the pixel sees (to the pixel's size), and nothing where it is not drawn.
#[test]
fn velocity_maps_hold_the_rigid_motion_s_velocity_at_each_drawn_pixel() {
    use clothbench::collision::image::{camera_box, DepthNormalMaps};
    let loaded = from_text(
        &SLIDING_SPHERE
            .replace("translate = [0.3, 0.0, 0.0]", "translate = [0.3, 0.0, 0.0]\nrotate = [0.0, 40.0, 0.0]")
            .replace("time = 0.5\ntranslate = [0.0, 0.0, 0.0]", "time = 0.5\ntranslate = [0.0, 0.0, 0.0]\nrotate = [0.0, 0.0, 0.0]"),
    );
    let model = clothbench::model::Model::build(&loaded).unwrap();
    let (t0, dt) = (1.0, model.sim.dt);
    let (old, new) = (model.body.at(t0), model.body.at(t0 + dt));
    let velocity = clothbench::technique::body_velocity_over(&model, &old, &new, t0);
    let per_vertex = velocity.per_vertex(&new.mesh);
    let maps = DepthNormalMaps::render_moving(&new.mesh, Some(&per_vertex), camera_box(&new, model.collision.offset), model.view_axis, 64);
    assert_eq!(maps.front_velocity.len(), 64 * 64);
    let still = DepthNormalMaps::render(&new.mesh, camera_box(&new, model.collision.offset), model.view_axis, 64);
    assert!(still.front_velocity.is_empty() && still.back_velocity.is_empty(), "a body at rest has no velocity maps");
    let (mut drawn, mut worst) = (0, 0.0f64);
    let speed = per_vertex.iter().map(|v| v.length()).fold(0.0, f64::max);
    for k in 0..64 * 64 {
        let u = glam::Vec3::from_array(maps.front_velocity[k]).as_dvec3();
        if maps.front_normal[k][3] == 0 {
            assert_eq!(u, DVec3::ZERO, "pixel {k}: no body drawn, no velocity");
            continue;
        }
        // The surface point the pixel sees: the camera's ray at its depth.
        let (row, col) = ((k / 64) as f64 + 0.5, (k % 64) as f64 + 0.5);
        let b = maps.bounds;
        let axis = maps.view_axis;
        let (h, v) = ((axis + 1) % 3, (axis + 2) % 3);
        let mut p = DVec3::ZERO;
        p[h] = b.min[h] + col / 64.0 * (b.max[h] - b.min[h]);
        p[v] = b.max[v] - row / 64.0 * (b.max[v] - b.min[v]);
        p[axis] = b.max[axis] - maps.front_depth[k] as f64 * (b.max[axis] - b.min[axis]);
        let expected = velocity.at(&new.mesh, None, p);
        worst = worst.max((u - expected).length());
        drawn += 1;
    }
    eprintln!("{drawn} drawn pixels, worst velocity error {worst:.2e} m/s (fastest vertex {speed:.3} m/s)");
    assert!(drawn > 500, "{drawn} drawn pixels");
    // The rotation's velocity varies across the sphere by |w| x the pixel's and facet's size.
    assert!(worst < 0.05 * speed, "worst {worst:.3e} m/s against a fastest vertex of {speed:.3} m/s");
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

/// The shipped walk: the skirt's two panels sewn at the sides while the body
/// walks close every seam and end within tau + 1%, on the exact and the
/// image method (each responding relative to the legs and hips under it).
#[test]
fn human_walk_closes_every_seam_and_ends_within_tau_plus_one_percent() {
    let loaded = load("human-walk");
    for method in [CollisionMethod::Exact, CollisionMethod::Image] {
        let (model, out) = run_scene(&loaded, method, model_steps(&loaded));
        let s = &out.summary;
        eprintln!(
            "{}: {} of {} pairs open, strain at the end {:.4}, closed at {:?} s",
            method.name(),
            s.seams_open,
            s.seam_pairs,
            s.final_strain,
            s.seams_closed_s
        );
        assert!(s.stable, "{}: {:?}", method.name(), s.blowup);
        assert_eq!(s.seams_open, 0, "{}: {} of {} pairs open (widest {:.3} m)", method.name(), s.seams_open, s.seam_pairs, s.seam_gap_m);
        assert!(s.final_strain <= model.sim.tau + 0.01, "{}: strain {} at the end", method.name(), s.final_strain);
    }
}

fn model_steps(loaded: &clothbench::scene::LoadedScene) -> u64 {
    loaded.scene.simulation.steps
}

/// `collision.view_axis` points the image method's cameras: looking down
/// (y) on the sliding sphere they see its top, where the sheet rests, face
/// on, and drag the sheet further than the body's own choice (z, which sees
/// that top edge-on); an axis that is not x, y or z exits 2 naming the line.
#[test]
fn the_scene_s_view_axis_points_the_cameras_at_the_contacts() {
    let along_y = SLIDING_SPHERE.replace("offset = 0.002", "offset = 0.002\nview_axis = \"y\"");
    let model = clothbench::model::Model::build(&from_text(&along_y)).unwrap();
    assert_eq!((model.view_axis, clothbench::model::Model::build(&from_text(SLIDING_SPHERE)).unwrap().view_axis), (1, 2));
    let (_, y) = run_scene(&from_text(&along_y), CollisionMethod::Image, 1700);
    let (_, z) = run_scene(&from_text(SLIDING_SPHERE), CollisionMethod::Image, 1700);
    let (my, mz) = (mean(&y.state.x).x, mean(&z.state.x).x);
    eprintln!("image: mean x {my:.3} m looking along y, {mz:.3} m along z");
    assert!(my > mz + 0.01, "along y {my:.3} m, along z {mz:.3} m");
    let dir = std::env::temp_dir().join(format!("clothbench-view-axis-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("scene.toml");
    std::fs::write(&path, SLIDING_SPHERE.replace("offset = 0.002", "offset = 0.002\nview_axis = \"w\"")).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_clothbench")).args(["run", path.to_str().unwrap(), "--steps", "2"]).output().unwrap();
    let e = String::from_utf8_lossy(&out.stderr).into_owned();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(e.contains("scene.toml:9") && e.contains("expected one of `x`, `y`, `z`"), "{e}");
}
