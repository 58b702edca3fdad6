//! Collision methods against the ground truth.
mod common;
use clothbench::collision::image::{camera_box, decode_normal, DepthNormalMaps};
use clothbench::geometry::{inside_closed_mesh, ray_triangle, Bvh, TriMesh};
use clothbench::scene::CollisionMethod;
use common::*;
use glam::DVec3;

#[test]
fn occlusion_image_method_misses_while_rays_and_exact_do_not() {
    let scene = load("occlusion");
    let (_, image) = run_scene(&scene, CollisionMethod::Image, 800);
    let (_, rays) = run_scene(&scene, CollisionMethod::Rays, 800);
    let (_, exact) = run_scene(&scene, CollisionMethod::Exact, 800);
    let wrong = |s: &clothbench::runner::RunSummary| s.misses + s.wrong_responses;
    assert!(image.summary.misses > 0, "image method should miss vertices in the gap: {:?}", image.summary);
    assert_eq!(wrong(&exact.summary) + exact.summary.false_hits, 0, "exact: {:?}", exact.summary);
    // Rays report contacts up to their length ahead, farther than the judge's
    // band (offset plus this step's motion): those count as false hits.
    assert_eq!(wrong(&rays.summary), 0, "rays: misses {} wrong responses {}", rays.summary.misses, rays.summary.wrong_responses);
    assert!(exact.summary.reported_collisions > 0 && rays.summary.reported_collisions > 0);
}

#[test]
fn sphere_maps_match_the_analytic_sphere() {
    let (c, r) = (DVec3::new(0.1, -0.2, 0.3), 0.25);
    let mesh = TriMesh::sphere(c, r, 24, 48);
    let b = camera_box(&clothbench::body::BodyPose { mesh: mesh.clone(), ..Default::default() }, 0.0);
    let res = 64;
    let maps = DepthNormalMaps::render(&mesh, b, 2, res);
    let ext = b.max - b.min;
    let mut covered = 0;
    for row in 0..res {
        for col in 0..res {
            let x = b.min.x + (col as f64 + 0.5) * ext.x / res as f64;
            let y = b.max.y - (row as f64 + 0.5) * ext.y / res as f64;
            let rho2 = (x - c.x).powi(2) + (y - c.y).powi(2);
            let k = (row * res + col) as usize;
            let f = maps.front_depth[k] as f64;
            if rho2 < (0.95 * r).powi(2) {
                covered += 1;
                let z_true = c.z + (r * r - rho2).sqrt();
                let z_map = b.max.z - f * ext.z;
                assert!((z_map - z_true).abs() < 0.01, "pixel {row},{col}: depth {z_map} vs {z_true}");
                let n = decode_normal(maps.front_normal[k]);
                let n_true = (DVec3::new(x, y, z_true) - c) / r;
                assert!(n.dot(n_true) > 0.98, "normal {n} vs {n_true}");
                // The back camera sees the same pixel mirrored.
                let kb = (row * res + (res - 1 - col)) as usize;
                let z_back = b.min.z + maps.back_depth[kb] as f64 * ext.z;
                assert!((z_back - (c.z - (r * r - rho2).sqrt())).abs() < 0.01);
            } else if rho2 > (1.05 * r).powi(2) {
                assert_eq!(f, 1.0, "pixel {row},{col} outside the silhouette is drawn");
                assert_eq!(maps.front_normal[k][3], 0);
            }
        }
    }
    assert!(covered > 1000);
    // Inside test: centre inside, far point outside, point just in front outside.
    assert!(maps.test(c, 0.0, 0.0).is_some());
    assert!(maps.test(c + DVec3::new(0.0, 0.0, r * 1.1), 0.0, 0.0).is_none());
    let inside_front = maps.test(c + DVec3::new(0.0, 0.0, r * 0.9), 0.0, 0.0).unwrap();
    assert!(inside_front.normal.z > 0.95, "nearest surface is the front: {}", inside_front.normal);
    // Within the offset in front of the surface: a contact by the
    // within-offset test only, put out to the offset; beyond it, none.
    let offset = 0.004;
    let band = clothbench::scene::ImageContactTest::WithinOffset.band(offset);
    let near = c + DVec3::new(0.0, 0.0, r + 0.5 * offset);
    assert!(maps.test(near, offset, 0.0).is_none(), "the paper's test reports only inside");
    let within = maps.test(near, offset, band).expect("within the offset");
    assert!((within.target.z - (c.z + r + offset)).abs() < 0.01 * r, "put out to the offset: {}", within.target);
    assert!(maps.test(c + DVec3::new(0.0, 0.0, r + 1.2 * offset), offset, band).is_none(), "beyond the offset");
}

#[test]
fn bvh_ray_cast_matches_brute_force() {
    let mut mesh = TriMesh::sphere(DVec3::ZERO, 0.3, 10, 20);
    mesh.append(&TriMesh::capsule(DVec3::new(0.5, 0.0, 0.0), DVec3::new(0.5, 0.6, 0.1), 0.1, 6, 12));
    let bvh = Bvh::build(&mesh.positions, &mesh.triangles);
    let mut r = Lcg(11);
    let mut hits = 0;
    for _ in 0..500 {
        let o = DVec3::new(r.next(), r.next(), r.next()) * 1.2;
        // Aim near the meshes so about half the rays hit.
        let d = (DVec3::new(r.next() * 0.3 + 0.25, r.next() * 0.4, r.next() * 0.3) - o).normalize();
        let brute = mesh
            .triangles
            .iter()
            .filter_map(|t| {
                let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
                ray_triangle(o, d, a, b, c)
            })
            .filter(|t| *t <= 2.0)
            .fold(f64::INFINITY, f64::min);
        let got = bvh.ray_cast(&mesh.positions, &mesh.triangles, o, d, 2.0, |_| false).map_or(f64::INFINITY, |h| h.0);
        assert_eq!(brute, got, "ray from {o} along {d}");
        hits += brute.is_finite() as usize;
    }
    assert!(hits > 50);
}

#[test]
fn closed_mesh_inside_test_agrees_with_the_sphere() {
    let mesh = TriMesh::sphere(DVec3::ZERO, 0.5, 12, 24);
    let bvh = Bvh::build(&mesh.positions, &mesh.triangles);
    let mut r = Lcg(5);
    for _ in 0..400 {
        let p = DVec3::new(r.next(), r.next(), r.next()) * 0.8;
        let d = p.length();
        // Away from the faceted surface the answer is unambiguous.
        if (d - 0.5).abs() < 0.02 {
            continue;
        }
        assert_eq!(inside_closed_mesh(&bvh, &mesh.positions, &mesh.triangles, p), d < 0.49, "point {p} at {d}");
    }
}

#[test]
fn obj_body_gives_exact_ground_truth() {
    let dir = std::env::temp_dir().join(format!("clothbench-obj-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mesh = TriMesh::cuboid(DVec3::splat(-0.2), DVec3::splat(0.2));
    let obj = common::obj_text(&mesh);
    std::fs::write(dir.join("box.obj"), obj).unwrap();
    let text = r#"description = "cloth on an OBJ box"
[simulation]
dt = 0.001
[collision]
method = "exact"
[[cloth]]
grid = [12, 12]
spacing = 0.03
origin = [-0.165, 0.3, -0.165]
mass = 0.05
stretch = 60.0
shear = 20.0
bend = 2.0
damping = 0.002
[body]
kind = "obj"
path = "box.obj"
"#;
    std::fs::write(dir.join("box.toml"), text).unwrap();
    let scene = clothbench::scene::LoadedScene::load(&dir.join("box.toml")).unwrap();
    let (_, out) = run_scene(&scene, CollisionMethod::Exact, 500);
    assert!(out.summary.stable);
    assert!(out.summary.reported_collisions > 0);
    assert_eq!(out.summary.penetrating, 0);
    let c = out.state.x[6 * 12 + 6];
    assert!(c.y > 0.199 && c.y < 0.21, "cloth centre should rest on the box top: {c}");
}

#[test]
fn drop_sphere_with_rays_and_image_stays_outside() {
    let scene = load("drop-sphere");
    for m in [CollisionMethod::Rays, CollisionMethod::Image] {
        let (_, out) = run_scene(&scene, m, 1000);
        assert!(out.summary.stable);
        assert!(out.summary.reported_collisions > 0, "{m:?}");
        assert!(out.summary.max_penetration_m < 0.003, "{m:?}: penetration {}", out.summary.max_penetration_m);
    }
}

#[test]
fn self_collision_reduces_self_intersections_in_self_fold() {
    let mut scene = load("self-fold");
    let (_, with) = run_scene(&scene, CollisionMethod::Rays, 1200);
    scene.scene.collision.self_collision = false;
    let (_, without) = run_scene(&scene, CollisionMethod::Rays, 1200);
    assert!(with.summary.stable && without.summary.stable);
    assert!(
        with.summary.self_intersections < without.summary.self_intersections,
        "with self-collision {} vs without {}",
        with.summary.self_intersections,
        without.summary.self_intersections
    );
}

/// `CpuTechnique::use_maps` (how the t1 tests compare on the GPU's own
/// maps) must make the reference collide with the given maps, not its own.
#[test]
fn cpu_image_collision_uses_the_maps_it_is_given() {
    use clothbench::collision::image::{camera_box, DepthNormalMaps};
    let model = clothbench::model::Model::build(&load("drop-sphere")).unwrap();
    let body = std::sync::Arc::new(model.body.at(0.0));
    let control =
        clothbench::technique::Control { body: Some(body.clone().into()), body_moved: false, body_velocity: None, record_rays: false, readback: true };
    let bounds = camera_box(&body, model.collision.offset);
    let own = DepthNormalMaps::render(&body.mesh, bounds, model.view_axis, model.collision.map_resolution);
    let empty = DepthNormalMaps {
        front_depth: vec![1.0; own.front_depth.len()],
        back_depth: vec![1.0; own.back_depth.len()],
        front_normal: vec![[0; 4]; own.front_normal.len()],
        back_normal: vec![[0; 4]; own.back_normal.len()],
        ..own.clone()
    };
    let reported = |maps: DepthNormalMaps| {
        let mut cpu = clothbench::cpu::CpuTechnique::new(&model, CollisionMethod::Image);
        cpu.use_maps(std::sync::Arc::new(maps));
        let (mut s, mut next, mut c) = (model.initial_state(), model.initial_state(), clothbench::collision::Contacts::default());
        let mut total = 0;
        for _ in 0..400 {
            clothbench::technique::step_from(&mut cpu, &model, &s, &mut next, &control, &mut c).unwrap();
            std::mem::swap(&mut s, &mut next);
            total += c.reported_count();
        }
        total
    };
    assert!(reported(own) > 0, "the cloth reaches the sphere within 400 steps");
    assert_eq!(reported(empty), 0, "maps with nothing drawn: no collision");
}
