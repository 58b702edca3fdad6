//! Tests that guard the reference and the judge (issue 13): each fails on the
//! wrong answer it is named after.
mod common;
use clothbench::body::Primitive;
use clothbench::collision::Contacts;
use clothbench::cpu::CpuTechnique;
use clothbench::model::Model;
use clothbench::runner::{self, NoObserver, RunOptions};
use clothbench::scene::{BodyKind, CollisionMethod, Integrator};
use clothbench::technique::{step_from, Control};
use common::*;
use glam::DVec3;
use std::sync::Arc;

/// The body of a scene alone (a plane turned every way leaves no place a
/// cloth is sure to start clear of it).
fn body_of(text: &str) -> clothbench::body::BodyModel {
    let loaded = from_text(text);
    clothbench::body::BodyModel::new(&loaded.scene.body, &loaded.path).unwrap()
}

/// A scene for looking at a body: its one small cloth far off (a cloth
/// must start clear of the body).
fn body_scene(body: &str) -> String {
    format!(
        r#"description = "body"
[[cloth]]
grid = [2, 2]
spacing = 0.1
origin = [20.0, 20.0, -20.0]
mass = 0.01
stretch = 1.0
shear = 1.0
bend = 1.0
[body]
{body}
"#
    )
}

#[test]
fn every_body_kind_faces_outward_in_every_placement() {
    let bodies = [
        "kind = \"plane\"\ncenter = [0.0, 0.0, 0.0]\naxis = [0.0, 1.0, 0.0]\nsize = 2.0",
        "kind = \"plane\"\ncenter = [0.1, -0.2, 0.3]\naxis = [0.3, 0.2, -1.0]\nsize = 1.0",
        "kind = \"plane\"\ncenter = [0.0, 0.0, 0.0]\naxis = [-1.0, 0.0, 0.0]\nsize = 1.0",
        "kind = \"sphere\"\ncenter = [0.0, 0.5, 0.0]\nradius = 0.2",
        "kind = \"capsule\"\ncenter = [0.0, 0.5, 0.0]\naxis = [0.4, 0.1, 0.0]\nradius = 0.05",
        "kind = \"mannequin\"\ncenter = [0.0, 0.0, 0.0]\nheight = 1.75",
        "kind = \"human\"",
        // (arms_front folds one triangle of the inner elbow by under 0.1 mm:
        // linear-blend skinning's crease; tests/human.rs checks its clearance.)
        "kind = \"human\"\nnamed_pose = \"t_pose\"",
    ];
    for text in bodies {
        for rotate in [[0.0, 0.0, 0.0], [30.0, -50.0, 110.0]] {
            let full = format!("{text}\n[[body.keyframe]]\ntime = 0.0\ntranslate = [0.2, 0.1, -0.3]\nrotate = [{}, {}, {}]\n", rotate[0], rotate[1], rotate[2]);
            let pose = body_of(&body_scene(&full)).at(0.0);
            for (part, v) in pose.mesh.part_volumes().iter().enumerate() {
                assert!(*v > 0.0, "{text} rotated {rotate:?}: part {part} has signed volume {v} (triangles face inward)");
            }
            // Each face's normal agrees with the analytic outward normal at its centroid.
            for t in &pose.mesh.triangles {
                let [a, b, c] = t.map(|i| pose.mesh.positions[i as usize]);
                let Some(n) = (b - a).cross(c - a).try_normalize() else { continue }; // a pole's degenerate triangle
                let centroid = (a + b + c) / 3.0;
                if pose.primitives.is_empty() {
                    // A mesh body (the human): just off each face along its normal is outside, just behind it inside.
                    let (front, back) = (pose.query(centroid + n * 1e-4).unwrap(), pose.query(centroid - n * 1e-4).unwrap());
                    assert!(front.distance > 0.0 && back.distance < 0.0, "{text}: face at {centroid} faces inward ({} / {})", front.distance, back.distance);
                    continue;
                }
                let q = pose.query(centroid).unwrap();
                if matches!(pose.primitives[0], Primitive::Plane { .. }) && q.distance < -1e-6 {
                    continue; // the slab's sides and bottom stand in for nothing real
                }
                if pose.primitives.len() == 1 {
                    assert!(n.dot(q.normal) > 0.5, "{text}: face normal {n} against outward {}", q.normal);
                }
            }
        }
    }
}

#[test]
fn plane_slab_triangles_face_up_with_the_plane_normal() {
    // The old basis (u, n, v) had determinant −1 and turned the slab inside out.
    let mesh = body_of(&body_scene("kind = \"plane\"\ncenter = [0.0, 0.0, 0.0]\naxis = [0.0, 1.0, 0.0]\nsize = 2.0")).at(0.0).mesh;
    let top: Vec<_> = mesh
        .triangles
        .iter()
        .filter(|t| t.iter().all(|&i| mesh.positions[i as usize].y.abs() < 1e-9))
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            (b - a).cross(c - a).normalize()
        })
        .collect();
    assert_eq!(top.len(), 2);
    for n in top {
        assert!(n.y > 0.99, "top face normal {n}");
    }
}

#[test]
fn self_fold_with_rays_ends_without_penetration_or_misses() {
    let scene = load("self-fold");
    let (_, out) = run_scene(&scene, CollisionMethod::Rays, 600);
    let s = &out.summary;
    assert!(s.stable, "{:?}", s.blowup);
    assert_eq!(s.penetrating, 0, "vertices inside the ground at the end (deepest {} m)", s.max_penetration_m);
    assert_eq!(s.misses, 0);
}

#[test]
fn ray_method_recovers_a_vertex_already_deep_inside() {
    let scene = load("drop-sphere");
    let model = Model::build(&scene).unwrap();
    let body = Arc::new(model.body.at(0.0));
    let Primitive::Sphere { center, radius } = body.primitives[0] else { panic!("drop-sphere has a sphere") };
    let mut s = model.initial_state();
    // The whole cloth sunk so its middle is deep inside (half the radius),
    // moving further in: both rays of 3 mm find nothing or point deeper.
    let i = (model.vertex_count() + model.pieces[0].m as usize) / 2;
    let shift = center + DVec3::new(0.0, radius * 0.5, 0.0) - s.x[i];
    s.x.iter_mut().for_each(|x| *x += shift);
    s.v.iter_mut().for_each(|v| *v = DVec3::new(0.0, -1.0, 0.0));
    assert!(body.query(s.x[i]).unwrap().distance < -radius * 0.4);
    let mut tech = CpuTechnique::new(&model, CollisionMethod::Rays);
    let mut next = s.clone();
    let mut c = Contacts::default();
    let control = Control { body: Some(body.clone().into()), body_moved: false, body_velocity: None, record_rays: false, readback: true };
    step_from(&mut tech, &model, &s, &mut next, &control, &mut c).unwrap();
    assert!(c.body[i].is_some(), "a vertex deep inside must be reported");
    let n = c.body[i].unwrap().normal;
    assert!(n.y > 0.9, "pushed out along the nearest surface's normal (up), got {n}");
    // Velocity modification keeps the cloth together, so a whole sunk cloth
    // comes out over a few steps: it must, and stay out.
    let end = steps_from(&model, &mut tech, next, 60, |_| {});
    let q = body.query(end.x[i]).unwrap();
    assert!(q.distance >= 0.0, "vertex {i} still {} m inside after 61 steps", -q.distance);
}

#[test]
fn moving_body_rays_miss_no_more_than_image() {
    let scene = load("moving-body");
    let (_, rays) = run_scene(&scene, CollisionMethod::Rays, 700);
    let (_, image) = run_scene(&scene, CollisionMethod::Image, 700);
    assert!(rays.summary.stable && image.summary.stable);
    assert!(rays.summary.misses <= image.summary.misses, "rays {} misses, image {}", rays.summary.misses, image.summary.misses);
}

#[test]
fn fast_body_with_swept_rays_does_not_tunnel() {
    let mut scene = load("moving-body");
    scene.scene.body.keyframes[1].time = 0.1; // 5.5 m/s into the cloth
                                              // Unpinned: pinned, the strain limit itself would pull the cloth through.
    scene.scene.cloths[0].pins.clear();
    scene.scene.collision.ray_mode = clothbench::scene::RayLengthMode::Swept;
    let (model, out) = run_scene(&scene, CollisionMethod::Rays, 300);
    assert!(out.summary.stable, "{:?}", out.summary.blowup);
    // A vertex that tunnelled ends inside the sphere or below it: none may
    // be inside, and none under the middle of the sphere.
    assert_eq!(out.summary.penetrating, 0, "{} vertices inside the sphere at the end", out.summary.penetrating);
    let body = model.body.at(out.state.time);
    let Primitive::Sphere { center, radius } = body.primitives[0] else { panic!() };
    let under = out.state.x.iter().filter(|p| ((p.x - center.x).powi(2) + (p.z - center.z).powi(2)).sqrt() < radius * 0.5 && p.y < center.y).count();
    assert_eq!(under, 0, "{under} vertices under the sphere's middle: they went through it");
}

/// A run of `stiff` at `factor` times the bound of `integrator`, no velocity modification.
fn stiff_at(factor: f64, integrator: Integrator) -> (f64, bool) {
    let mut scene = load("stiff");
    scene.scene.simulation.integrator = integrator;
    scene.scene.simulation.velocity_passes = 0;
    let bound = Model::build(&scene).unwrap().stability_bound();
    scene.scene.simulation.dt = bound * factor;
    let (_, out) = run_scene(&scene, CollisionMethod::Exact, (0.4 / (bound * factor)) as u64);
    (bound, out.summary.stable)
}

#[test]
fn stability_bound_holds_and_is_tight_for_symplectic_integrators() {
    for integ in [Integrator::SymplecticEuler, Integrator::Verlet] {
        assert!(stiff_at(0.9, integ).1, "{integ:?} at 0.9x its bound blew up: the bound does not hold");
        assert!(!stiff_at(1.1, integ).1, "{integ:?} at 1.1x its bound ran stable: the bound is loose");
    }
}

#[test]
fn forward_euler_bound_is_far_below_the_symplectic_one_and_holds() {
    let scene = load("stiff");
    let model = Model::build(&scene).unwrap();
    let (fe, se) = (model.stability_bound_for(Integrator::ForwardEuler), model.stability_bound_for(Integrator::SymplecticEuler));
    assert!(fe < se * 0.5, "forward Euler bound {fe} vs symplectic {se}");
    // Its bound is tiny here (little damping): 3000 steps at half of it.
    let mut scene = load("stiff");
    scene.scene.simulation.integrator = Integrator::ForwardEuler;
    scene.scene.simulation.velocity_passes = 0;
    scene.scene.simulation.dt = fe * 0.5;
    let (_, out) = run_scene(&scene, CollisionMethod::Exact, 3000);
    assert!(out.summary.stable, "forward Euler at half its bound blew up: {:?}", out.summary.blowup);
    // And at the symplectic bound's 0.9 it does blow up, where symplectic Euler does not.
    scene.scene.simulation.dt = se * 0.9;
    let (_, out) = run_scene(&scene, CollisionMethod::Exact, 2000);
    assert!(!out.summary.stable, "forward Euler at 0.9x the symplectic bound ran stable");
}

#[test]
fn stiff_scene_is_just_under_its_bound_and_runs_with_no_velocity_modification() {
    let mut scene = load("stiff");
    let model = Model::build(&scene).unwrap();
    let ratio = model.sim.dt / model.stability_bound();
    assert!((0.85..1.0).contains(&ratio), "stiff's dt is {ratio} of its bound; its description says just under");
    scene.scene.simulation.velocity_passes = 0;
    let (_, out) = run_scene(&scene, CollisionMethod::Exact, 1500);
    assert!(out.summary.stable, "{:?}", out.summary.blowup);
}

#[test]
fn the_old_bound_was_loose_by_about_two_and_a_half() {
    let model = Model::build(&load("stiff")).unwrap();
    let k_max = model.springs.iter().map(|s| s.k).fold(0.0, f64::max);
    let m_min = model.mass.iter().copied().fold(f64::INFINITY, f64::min);
    let old = 2.0 * (m_min / k_max).sqrt();
    let ratio = old / model.stability_bound();
    assert!(ratio > 2.0, "2 sqrt(m/k_max) is {ratio}x the assembled bound");
}

fn seam_scene(pins: &str) -> String {
    format!(
        r#"description = "two panels sewn along one edge"
[simulation]
dt = 0.0005
gravity = [0.0, -9.81, 0.0]
[[cloth]]
name = "a"
grid = [4, 4]
spacing = 0.02
origin = [0.0, 0.0, 0.0]
mass = 0.02
stretch = 20.0
shear = 5.0
bend = 0.5
{pins}
[[cloth]]
name = "b"
grid = [4, 4]
spacing = 0.02
origin = [0.1, 0.0, 0.0]
mass = 0.02
stretch = 20.0
shear = 5.0
bend = 0.5
[[seam]]
a = {{ cloth = "a", edge = "i_max" }}
b = {{ cloth = "b", edge = "i0" }}
stiffness = 5.0
tolerance = 0.004
"#
    )
}

#[test]
fn pinned_seam_end_never_moves_with_one_or_both_ends_pinned() {
    // One end: cloth a's i_max edge pinned; both: cloth b's i0 edge too.
    for (pins_a, pin_b) in [("pins = [[3, 0], [3, 1], [3, 2], [3, 3]]", false), ("pins = [[3, 0], [3, 1], [3, 2], [3, 3]]", true)] {
        let mut text = seam_scene(pins_a);
        if pin_b {
            text = text.replacen("origin = [0.1, 0.0, 0.0]\nmass = 0.02", "origin = [0.1, 0.0, 0.0]\npins = [[0, 0], [0, 1], [0, 2], [0, 3]]\nmass = 0.02", 1);
        }
        let model = Model::build(&from_text(&text)).unwrap();
        let pinned: Vec<usize> = (0..model.vertex_count()).filter(|&i| model.is_pinned(i)).collect();
        assert_eq!(pinned.len(), if pin_b { 8 } else { 4 });
        let mut tech = CpuTechnique::new(&model, CollisionMethod::Exact);
        let start = model.initial_state();
        let mut closed_any = false;
        steps_from(&model, &mut tech, start.clone(), 2000, |s| {
            for &p in &pinned {
                assert_eq!(s.x[p], start.x[p], "pinned vertex {p} moved (both pinned: {pin_b})");
            }
            closed_any |= s.seam_closed.iter().any(|c| *c);
        });
        if !pin_b {
            assert!(closed_any, "the free panel should be pulled onto the pinned edge");
        }
    }
}

/// A flat cloth sliding on the ground at 1 m/s: how far it goes in `t` seconds at `dt`.
fn slide_distance(dt: f64, t: f64) -> f64 {
    let text = r#"description = "sliding"
[simulation]
dt = 0.001
[collision]
method = "exact"
friction_coefficient = 0.3
offset = 0.001
[[cloth]]
grid = [4, 4]
spacing = 0.02
origin = [0.0, 0.001, 0.0]
mass = 0.02
stretch = 20.0
shear = 5.0
bend = 0.5
[body]
kind = "plane"
center = [0.0, 0.0, 0.0]
axis = [0.0, 1.0, 0.0]
size = 4.0
"#;
    let mut scene = from_text(text);
    scene.scene.simulation.dt = dt;
    let model = Model::build(&scene).unwrap();
    let mut tech = CpuTechnique::new(&model, CollisionMethod::Exact);
    let mut s = model.initial_state();
    s.v.iter_mut().for_each(|v| *v = DVec3::new(1.0, 0.0, 0.0));
    let x0 = s.x[0].x;
    let end = steps_from(&model, &mut tech, s, (t / dt).round() as usize, |_| {});
    end.x[0].x - x0
}

#[test]
fn friction_does_not_depend_on_dt() {
    // Coulomb: the cloth stops after v²/(2 μ g) = 0.17 m whatever the step.
    let (coarse, fine) = (slide_distance(1e-3, 0.5), slide_distance(2.5e-4, 0.5));
    let expected = 1.0 / (2.0 * 0.3 * 9.81);
    assert!((coarse - fine).abs() < 0.05 * expected, "slid {coarse} m at dt 1 ms, {fine} m at 0.25 ms");
    assert!((fine - expected).abs() < 0.15 * expected, "slid {fine} m, Coulomb says {expected}");
}

#[test]
fn forward_euler_moves_with_the_old_velocity() {
    // From rest, forward Euler's first step leaves x where it was; symplectic Euler moves it.
    let mut scene = from_text(&body_scene("kind = \"none\""));
    scene.scene.simulation.velocity_passes = 0;
    let first_move = |integ: Integrator| {
        let mut sc = scene.clone();
        sc.scene.simulation.integrator = integ;
        let model = Model::build(&sc).unwrap();
        let mut tech = CpuTechnique::new(&model, CollisionMethod::Exact);
        let s = steps_from(&model, &mut tech, model.initial_state(), 1, |_| {});
        (s.x[0] - model.rest_positions[0]).length()
    };
    assert_eq!(first_move(Integrator::ForwardEuler), 0.0);
    assert!(first_move(Integrator::SymplecticEuler) > 0.0);
}

#[test]
fn forward_euler_gains_energy_where_symplectic_euler_does_not() {
    // An undamped, gravity-free cloth stretched and let go: forward Euler's
    // energy grows, symplectic Euler's stays bounded.
    let text = r#"description = "free"
[simulation]
dt = 0.0005
gravity = [0.0, 0.0, 0.0]
velocity_passes = 0
[[cloth]]
grid = [6, 6]
spacing = 0.02
mass = 0.05
stretch = 40.0
shear = 15.0
bend = 2.0
"#;
    let energy_ratio = |integ: Integrator| {
        let mut sc = from_text(text);
        sc.scene.simulation.integrator = integ;
        let model = Model::build(&sc).unwrap();
        let mut s = model.initial_state();
        for (i, x) in s.x.iter_mut().enumerate() {
            *x *= 1.0 + 0.05 * ((i % 3) as f64 - 1.0);
        }
        let e0 = model.energy(&s);
        let mut tech = CpuTechnique::new(&model, CollisionMethod::Exact);
        let end = steps_from(&model, &mut tech, s, 4000, |_| {});
        let e1 = model.energy(&end);
        (e1.0 + e1.1) / (e0.0 + e0.1)
    };
    let (fe, se) = (energy_ratio(Integrator::ForwardEuler), energy_ratio(Integrator::SymplecticEuler));
    assert!(fe > 1.5, "forward Euler energy ratio {fe}");
    assert!((0.8..1.2).contains(&se), "symplectic Euler energy ratio {se}");
}

#[test]
fn integrator_names_reach_the_summary() {
    for integ in Integrator::ALL {
        let mut scene = load("hang");
        scene.scene.simulation.integrator = integ;
        let (_, out) = run_scene(&scene, CollisionMethod::Exact, 2);
        assert_eq!(out.summary.integrator, integ.name());
    }
}

fn max_strain_over(scene: &clothbench::scene::LoadedScene, method: CollisionMethod, steps: u64) -> f64 {
    let (model, out) = run_scene(scene, method, steps);
    assert!(out.summary.stable, "{}: {:?}", model.scene.name, out.summary.blowup);
    out.history.iter().map(|m| m.max_strain).fold(0.0, f64::max)
}

#[test]
fn velocity_modification_holds_strain_at_tau_at_the_default_passes() {
    let default_passes = clothbench::scene::Simulation::default().velocity_passes;
    let mut hang = load("hang");
    hang.scene.simulation.velocity_passes = default_passes;
    let tau = hang.scene.simulation.tau;
    for (name, scene, method, steps) in [("hang", hang, CollisionMethod::Exact, 2000), ("drop-sphere", load("drop-sphere"), CollisionMethod::Exact, 1500)] {
        let strain = max_strain_over(&scene, method, steps);
        assert!(strain <= tau + 0.01, "{name}: max strain {strain} over tau + 1% ({})", tau + 0.01);
    }
}

#[test]
fn velocity_modification_holds_strain_on_a_cloth_draped_over_a_body() {
    let text = r#"description = "a cloth dropped over a mannequin's head and shoulders"
[simulation]
dt = 0.001
[collision]
method = "exact"
friction_coefficient = 0.5
offset = 0.003
[[cloth]]
grid = [32, 32]
spacing = 0.025
origin = [-0.39, 1.8, 0.39]
u_axis = [1.0, 0.0, 0.0]
v_axis = [0.0, 0.0, -1.0]
mass = 0.3
stretch = 60.0
shear = 20.0
bend = 2.0
damping = 0.003
[body]
kind = "mannequin"
center = [0.0, 0.0, 0.0]
height = 1.75
"#;
    let scene = from_text(text);
    assert_eq!(scene.scene.body.kind, BodyKind::Mannequin);
    let strain = max_strain_over(&scene, CollisionMethod::Exact, 1200);
    assert!(strain <= 0.11, "draped cloth: max strain {strain}");
}

#[test]
fn judge_counts_wrong_responses_in_occlusion_for_image_only() {
    let scene = load("occlusion");
    let (_, image) = run_scene(&scene, CollisionMethod::Image, 600);
    let (_, exact) = run_scene(&scene, CollisionMethod::Exact, 600);
    assert!(image.summary.wrong_responses > 0, "image-space collision pushes vertices through the forearm; the judge must see it");
    assert_eq!(exact.summary.wrong_responses, 0, "exact collision never responds wrongly");
}

#[test]
fn false_hit_band_does_not_grow_with_the_ray_length() {
    // A ray 20 cm long reports contacts far from the body: they are false hits.
    let mut scene = load("drop-sphere");
    scene.scene.collision.ray_length = 0.2;
    let (_, long) = run_scene(&scene, CollisionMethod::Rays, 400);
    assert!(long.summary.false_hits > 0, "a 20 cm ray's far reports must count as false hits");
}

#[test]
fn misses_per_second_compare_across_dt() {
    let scene = load("occlusion");
    let per = |dt: f64| {
        let mut s = scene.clone();
        s.scene.simulation.dt = dt;
        let (_, out) = run_scene(&s, CollisionMethod::Image, (0.5 / dt).round() as u64);
        (out.summary.misses as f64, out.summary.misses_per_s)
    };
    let (sum1, rate1) = per(1e-3);
    let (sum2, rate2) = per(5e-4);
    assert!(sum1 > 0.0 && rate1 > 0.0);
    // Vertex-seconds per second: the sum over steps times dt over the time.
    assert!((rate1 - sum1 * 1e-3 / 0.5).abs() < 1e-9 && (rate2 - sum2 * 5e-4 / 0.5).abs() < 1e-9, "rates {rate1} {rate2}, sums {sum1} {sum2}");
    assert!((rate2 / rate1 - 1.0).abs() < 0.5, "rates {rate1} {rate2} should compare across dt");
}

#[test]
fn the_runner_judges_its_own_copy_of_the_detected_positions() {
    // A technique whose contacts claim other positions than it detected on
    // cannot hide a miss from the cpu technique's judge: the runner copies them.
    let scene = load("drop-sphere");
    let model = Model::build(&scene).unwrap();
    let mut tech = clothbench::make_technique("cpu", &model, CollisionMethod::Exact).unwrap();
    assert!(tech.split().is_some(), "the cpu technique splits its step so the runner owns the detected positions");
    let out = runner::run(&model, tech.as_mut(), &mut NoObserver, RunOptions::new(300)).unwrap();
    assert_eq!(out.summary.misses, 0);
}

#[test]
fn image_collision_on_a_ground_plane_looks_along_its_normal_and_runs() {
    let scene = load("self-fold");
    let model = Model::build(&scene).unwrap();
    assert_eq!(model.view_axis, 1, "the ground's maps look along y");
    let (_, out) = run_scene(&scene, CollisionMethod::Image, 400);
    assert!(out.summary.stable, "{:?}", out.summary.blowup);
    assert_eq!(out.summary.penetrating, 0);
}

#[test]
fn a_body_the_maps_cannot_see_is_refused_with_a_message() {
    // A thin plate seen face-on along its thin axis: fine.
    let mesh = clothbench::geometry::TriMesh::cuboid(DVec3::new(-0.5, -0.5, -0.001), DVec3::new(0.5, 0.5, 0.001));
    let pose = clothbench::body::BodyPose { mesh, ..Default::default() };
    assert!(clothbench::collision::image::check_representable(&pose, pose.view_axis()).is_ok());
    // The four side faces of a box without top and bottom: all parallel to
    // the view axis (z, the box's thinnest), seen edge-on by both cameras.
    let mut ring = clothbench::geometry::TriMesh::cuboid(DVec3::new(-0.5, -0.5, -0.2), DVec3::new(0.5, 0.5, 0.2));
    ring.triangles.retain(|t| {
        let [a, b, c] = t.map(|i| ring.positions[i as usize]);
        (b - a).cross(c - a).normalize().z.abs() < 0.5
    });
    let pose = clothbench::body::BodyPose { mesh: ring, ..Default::default() };
    let err = clothbench::collision::image::check_representable(&pose, pose.view_axis()).unwrap_err();
    assert!(err.contains("cannot represent") && err.contains("along z"), "{err}");
}

#[test]
fn ground_truth_is_the_same_on_every_core_as_on_one() {
    let mut scene = load("occlusion");
    // Enough vertices to spread over the cores, over the same extent.
    let c = &mut scene.scene.cloths[0];
    c.spacing *= (c.grid[0] - 1) as f64 / 149.0;
    c.grid = [150, 150];
    let model = Model::build(&scene).unwrap();
    let body = model.body.at(0.0);
    let mut r = Lcg(7);
    let b = body.mesh.bounds();
    let pts: Vec<DVec3> = (0..model.vertex_count()).map(|_| b.center() + DVec3::new(r.next(), r.next(), r.next()) * (b.max - b.min) * 0.5).collect();
    let reported: Vec<_> = (0..pts.len())
        .map(|i| (i % 3 == 0).then(|| clothbench::collision::Contact { normal: DVec3::Y, target: pts[i], surface_velocity: DVec3::ZERO }))
        .collect();
    let v = vec![DVec3::ZERO; pts.len()];
    let many = clothbench::metrics::detection_truth(&model, &body, &pts, &reported, &pts, &v);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let one = pool.install(|| clothbench::metrics::detection_truth(&model, &body, &pts, &reported, &pts, &v));
    assert_eq!(many, one);
    assert!(!many.penetrating.is_empty());
}

#[test]
fn obj_ground_truth_agrees_with_an_independent_implementation() {
    use parry3d_f64::math::Vector;
    use parry3d_f64::query::PointQuery;
    use parry3d_f64::shape::{TriMesh as ParryMesh, TriMeshFlags};
    // A closed OBJ body: a tessellated sphere, written out and loaded back.
    let mut mesh = clothbench::geometry::TriMesh::sphere(DVec3::new(0.0, 0.3, 0.0), 0.2, 8, 24);
    let dir = std::env::temp_dir().join(format!("clothbench-parry-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let obj = common::obj_text(&mesh);
    std::fs::write(dir.join("body.obj"), obj).unwrap();
    let text = body_scene("kind = \"obj\"\npath = \"body.obj\"");
    let scene = clothbench::scene::LoadedScene::from_text("obj", &dir.join("scene.toml"), &text).unwrap();
    let pose = Model::build(&scene).unwrap().body.at(0.0);
    mesh = pose.mesh.clone();
    let parry = ParryMesh::with_flags(
        mesh.positions.iter().map(|p| Vector::new(p.x, p.y, p.z)).collect(),
        mesh.triangles.clone(),
        TriMeshFlags::ORIENTED | TriMeshFlags::MERGE_DUPLICATE_VERTICES,
    )
    .unwrap();
    let mut r = Lcg(3);
    let (mut inside, mut checked) = (0, 0);
    for _ in 0..3000 {
        let p = DVec3::new(0.0, 0.3, 0.0) + DVec3::new(r.next(), r.next(), r.next()) * 0.3;
        let ours = pose.query(p).unwrap();
        let proj = parry.project_local_point(Vector::new(p.x, p.y, p.z), true);
        let theirs = (DVec3::new(proj.point.x, proj.point.y, proj.point.z) - p).length();
        if ours.distance.abs() < 1e-9 {
            continue; // on the surface: either answer is right
        }
        assert_eq!(ours.distance < 0.0, proj.is_inside, "point {p}: ours {} inside, parry {}", ours.distance < 0.0, proj.is_inside);
        if !proj.is_inside {
            assert!((ours.distance - theirs).abs() < 1e-9, "point {p}: distance {} vs parry {theirs}", ours.distance);
        }
        inside += proj.is_inside as usize;
        checked += 1;
    }
    assert!(inside > 300 && checked - inside > 300, "{inside} of {checked} inside");
    let _ = std::fs::remove_dir_all(dir);
}
