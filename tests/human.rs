//! The shipped human body (bodies/makehuman, issue 26): what ships, skinning
//! against its rest pose, poses and the walk, the occlusion case on a real
//! body, and bad inputs.
mod common;
use clothbench::model::Model;
use clothbench::scene::CollisionMethod;
use common::*;
use glam::DVec3;
use std::path::{Path, PathBuf};
use std::process::Command;

fn human_scene(body: &str) -> String {
    scene_with_body(&format!("kind = \"human\"\n{body}"))
}

fn body_dir() -> PathBuf {
    clothbench::scene::project_root().join(clothbench::scene::SHIPPED_BODY)
}

fn obj_vertices(path: &Path) -> Vec<DVec3> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            DVec3::new(v[0], v[1], v[2])
        })
        .collect()
}

#[test]
fn shipped_body_is_closed_175_m_tall_with_feet_at_zero() {
    let model = Model::build(&from_text(&human_scene(""))).unwrap();
    let pose = model.body.at(0.0);
    assert_eq!(pose.mesh.positions.len(), 13_380);
    assert_eq!(pose.mesh.triangles.len(), 26_756);
    let b = pose.mesh.bounds();
    assert!((b.max.y - b.min.y - 1.75).abs() < 1e-9 && b.min.y.abs() < 1e-9, "{b:?}");
    assert!(pose.pseudo_normals.is_some(), "the body mesh must be closed and manifold");
    assert_eq!(pose.view_axis(), 2, "seen from the front");
    // A scene's height scales it.
    let tall = Model::build(&from_text(&human_scene("height = 1.9"))).unwrap().body.at(0.0).mesh.bounds();
    assert!((tall.max.y - tall.min.y - 1.9).abs() < 1e-9);
}

#[test]
fn rest_pose_skins_to_the_files_own_vertices_in_the_files_order() {
    // The loader's vertex order is the file's (the rig's weights are per file vertex).
    let file = obj_vertices(&body_dir().join("body.obj"));
    let model = Model::build(&from_text(&human_scene(""))).unwrap();
    let skinned = model.body.at(0.0).mesh.positions;
    assert_eq!(file.len(), skinned.len());
    let worst = file.iter().zip(&skinned).map(|(a, b)| (*a - *b).length()).fold(0.0, f64::max);
    // The OBJ reader keeps f32 positions: 1e-6 m is their rounding at 1.75 m, far below any move.
    assert!(worst < 1e-6, "rest pose moved a vertex by {worst} m");
}

#[test]
fn posed_and_walking_bodies_keep_their_outward_orientation() {
    for body in ["named_pose = \"arms_front\"", "named_pose = \"t_pose\"", "[body.motion]\npath = \"walk.bvh\""] {
        let model = Model::build(&from_text(&human_scene(body))).unwrap();
        for t in [0.0, 0.3, 0.7] {
            let pose = model.body.at(t);
            let v = pose.mesh.part_volumes();
            assert!(v.iter().all(|v| *v > 0.05), "{body} at {t} s: signed volume {v:?} (a body is about 0.07 m³)");
            // A point well outside (in front of the chest) and one inside the belly.
            let out = pose.query(DVec3::new(0.0, 1.2, 0.6)).unwrap();
            let inside = pose.query(DVec3::new(0.0, 1.0, 0.03)).unwrap();
            assert!(out.distance > 0.2 && inside.distance < 0.0, "{body} at {t}: {} {}", out.distance, inside.distance);
        }
    }
}

use common::limbs::dominant;

#[test]
fn arms_front_puts_the_left_forearm_in_front_of_the_torso_without_touching_it() {
    let model = Model::build(&from_text(&human_scene("named_pose = \"arms_front\""))).unwrap();
    let h = model.body.human.as_ref().unwrap();
    let mesh = model.body.at(0.0).mesh;
    let forearm: Vec<usize> = dominant(&h.rig, &["lowerarm01.L", "lowerarm02.L", "wrist.L"]);
    let torso = dominant(&h.rig, &["spine", "breast", "pelvis", "root"]);
    let mut nearest = f64::INFINITY;
    for &f in &forearm {
        for &t in &torso {
            nearest = nearest.min((mesh.positions[f] - mesh.positions[t]).length());
        }
    }
    assert!(nearest > 0.03, "forearm {nearest} m from the torso");
    // In front: the forearm's centre is ahead (+z) of the torso surface behind it.
    let c = forearm.iter().map(|&v| mesh.positions[v]).sum::<DVec3>() / forearm.len() as f64;
    let behind =
        torso.iter().map(|&v| mesh.positions[v]).filter(|p| (p.x - c.x).abs() < 0.03 && (p.y - c.y).abs() < 0.03).map(|p| p.z).fold(f64::MIN, f64::max);
    assert!(c.z > behind + 0.05, "forearm centre z {} against the torso's {behind}", c.z);
}

#[test]
fn walking_body_moves_and_its_velocities_are_the_skinned_differences() {
    let model = Model::build(&from_text(&human_scene("[body.motion]\npath = \"walk.bvh\""))).unwrap();
    assert!(!model.body.is_static());
    let dt = 1e-3;
    let (a, b) = (model.body.at(0.25), model.body.at(0.25 + dt));
    let v = clothbench::technique::body_velocity(&a, &b, dt);
    let fastest = v.iter().map(|v| v.length()).fold(0.0, f64::max);
    // Feet and hands of a walk at 1.1 s a cycle: faster than 0.3 m/s, slower than 6.
    assert!(fastest > 0.3 && fastest < 6.0, "fastest body vertex {fastest} m/s");
    for (k, vel) in v.iter().enumerate().step_by(997) {
        assert!((*vel - (b.mesh.positions[k] - a.mesh.positions[k]) / dt).length() < 1e-9);
    }
    // One cycle later the body is where it was (the walk is a loop).
    let h = model.body.human.as_ref().unwrap();
    let period = h.playback.as_ref().unwrap().motion.frames.len() as f64 * h.playback.as_ref().unwrap().motion.frame_time;
    let c = model.body.at(0.25 + period);
    let worst = a.mesh.positions.iter().zip(&c.mesh.positions).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
    assert!(worst < 1e-9, "after a cycle a vertex is {worst} m away");
}

#[test]
fn human_occlusion_image_space_misses_where_rays_and_exact_do_not() {
    let scene = load("human-occlusion");
    let (_, image) = run_scene(&scene, CollisionMethod::Image, 1000);
    let (_, rays) = run_scene(&scene, CollisionMethod::Rays, 1000);
    let (_, exact) = run_scene(&scene, CollisionMethod::Exact, 1000);
    let s = |o: &clothbench::runner::RunOutcome| (o.summary.misses, o.summary.wrong_responses, o.summary.max_penetration_m);
    eprintln!("image {:?} rays {:?} exact {:?}", s(&image), s(&rays), s(&exact));
    assert!(image.summary.misses > 50, "image-space detection should miss behind the forearm: {:?}", s(&image));
    assert_eq!(rays.summary.misses, 0);
    assert_eq!(exact.summary.misses, 0);
    assert_eq!(exact.summary.max_penetration_m, 0.0);
}

fn clothbench(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_clothbench")).args(args).output().expect("binary runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("clothbench-human-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs a scene with this `[body]` text from `dir` and returns stderr after checking exit 2 and no stdout.
fn bad_input(dir: &Path, body: &str) -> String {
    let p = dir.join("scene.toml");
    std::fs::write(&p, human_scene(body)).unwrap();
    let out = clothbench(&["run", p.to_str().unwrap(), "--json"]);
    let e = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{body}: {e}");
    assert!(out.stdout.is_empty(), "{body}: nothing on stdout");
    e
}

#[test]
fn bad_human_inputs_exit_2_naming_file_and_field() {
    let dir = temp_dir("bad");
    let e = bad_input(&dir, "joint_angles = { \"wing.L\" = [0.0, 10.0, 0.0] }");
    assert!(e.contains("scene.toml") && e.contains("body.joint_angles.wing.L") && e.contains("rig.json"), "{e}");
    let e = bad_input(&dir, "named_pose = \"cartwheel\"");
    assert!(e.contains("body.named_pose") && e.contains("arms_front"), "{e}");

    // A BVH with a joint the rig lacks.
    let bvh = std::fs::read_to_string(body_dir().join("walk.bvh")).unwrap().replacen("JOINT spine03", "JOINT tail01", 1);
    std::fs::write(dir.join("other.bvh"), bvh).unwrap();
    let e = bad_input(&dir, "[body.motion]\npath = \"other.bvh\"");
    assert!(e.contains("other.bvh") && e.contains("joint tail01"), "{e}");
    // A BVH that does not parse: its line.
    std::fs::write(dir.join("cut.bvh"), "HIERARCHY\nROOT root\n{\nOFFSET 0 0\n").unwrap();
    let e = bad_input(&dir, "[body.motion]\npath = \"cut.bvh\"");
    assert!(e.contains("cut.bvh") && e.contains("offset z"), "{e}");
    let e = bad_input(&dir, "[body.motion]\npath = \"walk.bvh\"\nspeed = 0.0");
    assert!(e.contains("body.motion.speed"), "{e}");
    let e = bad_input(&dir, "[body.motion]\npath = \"nowhere.bvh\"");
    assert!(e.contains("body.motion.path"), "{e}");
    // The walk cut at half its frames is no cycle: refused looped, taken held.
    let walk = std::fs::read_to_string(body_dir().join("walk.bvh")).unwrap();
    let (head, frames) = walk.split_at(walk.find("Frame Time").unwrap());
    let mut rows: Vec<&str> = frames.lines().collect();
    let n = rows.len() - 1;
    rows.truncate(1 + n / 2);
    let half = format!("{}\n", format!("{head}{}", rows.join("\n")).replace(&format!("Frames: {n}"), &format!("Frames: {}", n / 2)));
    std::fs::write(dir.join("half.bvh"), half).unwrap();
    let e = bad_input(&dir, "[body.motion]\npath = \"half.bvh\"");
    assert!(e.contains("half.bvh") && e.contains("body.motion.looped") && e.contains("not a cycle"), "{e}");
    let p = dir.join("held.toml");
    std::fs::write(&p, human_scene("[body.motion]\npath = \"half.bvh\"\nlooped = false")).unwrap();
    let out = clothbench(&["run", p.to_str().unwrap()]);
    assert!(out.status.success(), "a clip that is not a cycle plays held: {}", String::from_utf8_lossy(&out.stderr));

    // A weight file for another mesh: a cube body with the shipped rig.
    let other = dir.join("cube-body");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("body.obj"), obj_text(&clothbench::geometry::TriMesh::cuboid(DVec3::ZERO, DVec3::ONE))).unwrap();
    std::fs::copy(body_dir().join("rig.json"), other.join("rig.json")).unwrap();
    std::fs::copy(body_dir().join("poses.toml"), other.join("poses.toml")).unwrap();
    let e = bad_input(&dir, "path = \"cube-body\"");
    assert!(e.contains("cube-body/rig.json") && e.contains("weights") && e.contains("another mesh"), "{e}");
    // Motion and poses only for a human.
    let p = dir.join("mannequin.toml");
    std::fs::write(&p, human_scene("").replace("kind = \"human\"", "kind = \"mannequin\"\nnamed_pose = \"arms_front\"")).unwrap();
    let out = clothbench(&["run", p.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("body.kind"));
}

#[test]
fn shipped_motion_parses_with_the_rigs_own_offsets() {
    // walk.bvh's OFFSETs are the rig's head differences (the file's own numbers).
    let text = std::fs::read_to_string(body_dir().join("walk.bvh")).unwrap();
    let m = clothbench::body::motion::parse(&text).unwrap();
    let model = Model::build(&from_text(&human_scene(""))).unwrap();
    let rig = &model.body.human.as_ref().unwrap().rig;
    let head = |n: &str| rig.joints[rig.joint_index(n).unwrap()].head;
    for j in &m.joints[1..] {
        let parent = &m.joints[j.parent.unwrap()].name;
        assert!((j.offset - (head(&j.name) - head(parent))).length() < 1e-5, "{}: {}", j.name, j.offset);
    }
    assert_eq!(m.frames.len(), 33);
    assert!((m.frame_time - 1.0 / 30.0).abs() < 1e-6);
}

#[test]
fn truth_bench_judges_the_skinned_body_of_the_step() {
    let out = std::env::temp_dir().join(format!("clothbench-truth-human-{}", std::process::id()));
    let r = clothbench::report::truth_bench::truth_bench(
        &clothbench::report::truth_bench::TruthBenchOptions {
            segments: 0,
            cloth_side: 0,
            settle_steps: 20,
            scene: Some("human-walk".into()),
            out: out.clone(),
        },
        |_| {},
    )
    .unwrap();
    assert_eq!((r.scene.as_str(), r.triangles, r.vertices), ("human-walk", 26_756, 340));
    assert!(r.identical, "one thread and every thread must judge alike");
    let (header, rows) = csv_rows(&out.join("truth-bench.csv"));
    assert_eq!(rows.len(), 1);
    assert_eq!(col(&header, &rows[0], "scene"), "human-walk");
    assert!(col(&header, &rows[0], "body_pose_ms").parse::<f64>().unwrap() > 0.0);
}

#[test]
fn the_walk_keeps_legs_apart_and_arms_off_the_torso() {
    // A body mesh that passes through itself would make the exact inside
    // test wrong: over a whole cycle the legs stay apart and the arms clear
    // of the torso (nearest skin vertices, m).
    let model = Model::build(&from_text(&human_scene("[body.motion]\npath = \"walk.bvh\""))).unwrap();
    let rig = &model.body.human.as_ref().unwrap().rig;
    let limbs = common::limbs::Limbs::of(rig);
    for k in 0..11 {
        let t = k as f64 * 0.1;
        let p = model.body.at(t).mesh.positions;
        let (legs, arms) = limbs.clearances(&p);
        assert!(legs > 0.005 && arms > 0.01, "at {t} s: legs {legs} m apart, forearms {arms} m from the torso");
    }
}

#[test]
fn a_walking_human_recording_replays_without_its_scene_files() {
    // The scene and its own copy of the motion in a directory of their own;
    // the replay runs from another working directory after the scene file is gone.
    let dir = temp_dir("replay");
    std::fs::copy(body_dir().join("walk.bvh"), dir.join("my-walk.bvh")).unwrap();
    let scene = dir.join("walker.toml");
    std::fs::write(&scene, human_scene("[body.motion]\npath = \"my-walk.bvh\"\nspeed = 1.5\nstart_frame = 3.5")).unwrap();
    let mcap = dir.join("walker.mcap");
    let out = clothbench(&["run", scene.to_str().unwrap(), "--steps", "40", "--record-every", "10", "--mcap", mcap.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    std::fs::remove_file(&scene).unwrap();
    let replay =
        Command::new(env!("CARGO_BIN_EXE_clothbench")).current_dir(std::env::temp_dir()).args(["replay", mcap.to_str().unwrap(), "--json"]).output().unwrap();
    assert_eq!(replay.status.code(), Some(0), "{}", String::from_utf8_lossy(&replay.stderr));
    let report: serde_json::Value = serde_json::from_slice(&replay.stdout).unwrap();
    assert!(report["first_divergence"].is_null(), "{report}");
    // Steps 0, 10, 20, 30, 40.
    assert_eq!(report["compared_steps"], 5, "{report}");
    assert_eq!(report["max_distance"], 0.0, "{report}");
}

/// One rotation convention for every `[x, y, z]` of a scene (docs/guide/scenes.md,
/// "Rotation angles"): about x, then y, then z, about the parent's fixed
/// axes, so [90, 0, 90] takes (x, y, z) to (z, x, y). A joint: the left
/// hand's outermost vertex turns about the upper arm's head so; a rigid
/// body: a capsule's axis +z becomes +x. (glam's EulerRot::XYZ, the rigid
/// bodies' reading before, takes +z to -y: this fails on it.)
#[test]
fn ninety_degrees_about_x_then_z_lands_where_the_readme_says() {
    let readme = |d: DVec3| DVec3::new(d.z, d.x, d.y);
    let rest = Model::build(&from_text(&human_scene(""))).unwrap();
    let posed = Model::build(&from_text(&human_scene(r#"joint_angles = { "upperarm01.L" = [90.0, 0.0, 90.0] }"#))).unwrap();
    let h = rest.body.human.as_ref().unwrap();
    let j = h.rig.joint_index("upperarm01.L").expect("the shipped rig's left upper arm");
    let head = h.rig.joints[j].head;
    let r = rest.body.at(0.0).mesh.positions;
    let tip = (0..r.len()).max_by(|&a, &b| r[a].x.total_cmp(&r[b].x)).unwrap();
    let p = posed.body.at(0.0).mesh.positions[tip];
    let want = head + readme(r[tip] - head);
    assert!((p - want).length() < 1e-9, "vertex {tip}: {p} where the README's rule puts {want}");

    let capsule = from_text(&scene_with_body(
        "kind = \"capsule\"\ncenter = [0.0, 0.0, 0.0]\naxis = [0.0, 0.0, 1.0]\nradius = 0.1\n[[body.keyframe]]\ntime = 0.0\nrotate = [90.0, 0.0, 90.0]",
    ));
    let pose = Model::build(&capsule).unwrap().body.at(0.0);
    match pose.primitives.first() {
        Some(clothbench::body::Primitive::Capsule { a, b, .. }) => {
            assert!((*b - *a - readme(DVec3::Z)).length() < 1e-12, "axis {} where the README's rule puts {}", *b - *a, readme(DVec3::Z));
        }
        other => panic!("expected a capsule, got {other:?}"),
    }
}

/// Regression (issue 37): the reference's batches (`advance`, what `bench`
/// compares every technique with) held the batch's one pose, so on a
/// walking body the reference stood still and every GPU technique ended
/// 7.8 cm from it. Batches now pose each step's body as single steps do.
#[test]
fn the_references_batches_walk_the_body_as_its_single_steps_do() {
    for scene in ["human-walk", "moving-body"] {
        let model = Model::build(&load(scene)).unwrap();
        let still = clothbench::technique::Control {
            body: Some(model.body.at(0.0).into()),
            body_moved: !model.body.is_static(),
            body_velocity: None,
            record_rays: false,
            readback: true,
        };
        let steps = 60;
        let mut batched = model.initial_state();
        let mut cpu = clothbench::make_technique("cpu", &model, CollisionMethod::Exact).unwrap();
        clothbench::technique::advance_from(cpu.as_mut(), &model, &mut batched, steps, &still).unwrap();
        let mut single = model.initial_state();
        let mut next = single.clone();
        let mut contacts = clothbench::collision::Contacts::default();
        for _ in 0..steps {
            let control = still.for_step_at(&model, single.time, true);
            clothbench::technique::step_from(cpu.as_mut(), &model, &single, &mut next, &control, &mut contacts).unwrap();
            std::mem::swap(&mut single, &mut next);
        }
        assert_eq!(batched.x, single.x, "{scene}: a batch of {steps} steps left the body where single steps moved it");
    }
}
