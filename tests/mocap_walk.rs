//! The shipped motion-capture walk (CMU 07_11, retargeted onto the
//! MakeHuman rig through bodies/makehuman/cmu.retarget.toml) stood on the
//! floor: its feet meet the floor and do not slide, its root travels at the
//! clip's speed, and the body never passes through itself.
mod common;
use clothbench::model::Model;
use clothbench::scene::CollisionMethod;
use common::*;
use glam::DVec3;

const CLIP: &str = "cmu-07_11-walk.bvh";

/// A small cloth above the human on the retargeted walk (`extra`: more `[body]` lines).
fn mocap_scene(extra: &str) -> String {
    scene_with_body(&format!("kind = \"human\"\n{extra}\n[body.motion]\npath = \"{CLIP}\"\nretarget = \"cmu.retarget.toml\"\nlooped = false"))
}

fn clip_duration(model: &Model) -> f64 {
    let p = model.body.human.as_ref().unwrap().playback.as_ref().unwrap();
    (p.motion.frames.len() - 1) as f64 * p.motion.frame_time
}

/// The root joint's position (m) at time t.
fn root_at(model: &Model, t: f64) -> DVec3 {
    let h = model.body.human.as_ref().unwrap();
    model.body.at(t).joint_transforms[0].transform_point3(h.rig.joints[0].head)
}

#[test]
fn the_stance_foot_stays_on_the_floor_and_does_not_slide() {
    let model = Model::build(&from_text(&mocap_scene("ground = true"))).unwrap();
    let duration = clip_duration(&model);
    let (dt, samples) = (1e-3, 68);
    let mut heights = Vec::new();
    let mut slides = Vec::new();
    for k in 0..=samples {
        let t = (duration - dt) * k as f64 / samples as f64;
        let (a, b) = (model.body.at(t), model.body.at(t + dt));
        let (lowest, y) = a.mesh.positions.iter().enumerate().map(|(i, p)| (i, p.y)).fold((0, f64::INFINITY), |m, (i, y)| if y < m.1 { (i, y) } else { m });
        let v = (b.mesh.positions[lowest] - a.mesh.positions[lowest]) / dt;
        heights.push(y);
        slides.push(DVec3::new(v.x, 0.0, v.z).length());
    }
    let speed = (root_at(&model, duration) - root_at(&model, 0.0)).with_y(0.0).length() / duration;
    let (low, high) = heights.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &y| (l.min(y), h.max(y)));
    eprintln!("lowest point from {:.2} to {:.2} mm over the floor", low * 1e3, high * 1e3);
    assert!(low > -0.005 && high < 0.005, "the body's lowest point runs from {low} to {high} m over the floor");
    // The stance foot is planted, not dragged: its lowest vertex moves far
    // slower than the root walks (footskate from the skeletons' different
    // thigh-to-shin proportions remains: no foot IK).
    let mean_slide = slides.iter().sum::<f64>() / slides.len() as f64;
    eprintln!("stance foot slides at {mean_slide:.3} m/s on average, the root walks at {speed:.3} m/s");
    assert!(mean_slide < 0.15 * speed, "the stance foot slides at {mean_slide} m/s on average, the root walks at {speed}");
}

/// Without `ground`, the clip stands where its own floor puts it: the
/// lowest point wanders (the capture's two feet sit 2 cm apart in height).
#[test]
fn without_ground_the_retargeted_clip_floats_by_its_own_floor() {
    let model = Model::build(&from_text(&mocap_scene(""))).unwrap();
    let duration = clip_duration(&model);
    let lowest = |t: f64| model.body.at(t).mesh.positions.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    let heights: Vec<f64> = (0..=34).map(|k| lowest(duration * k as f64 / 34.0)).collect();
    let spread = heights.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b)) - heights.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    assert!(spread > 0.01, "the lowest point varies by {spread} m without ground");
}

/// The root walks at the clip's speed: the file's travel per second times
/// the map's metres per unit, which is the subject's own scale (CMU's
/// length unit is 1/0.45 inch) within 10% (the rig's legs are the
/// subject's, near enough).
#[test]
fn the_root_walks_at_the_clip_s_speed() {
    let model = Model::build(&from_text(&mocap_scene("ground = true"))).unwrap();
    let duration = clip_duration(&model);
    let p = model.body.human.as_ref().unwrap().playback.as_ref().unwrap();
    let row = |f: usize| DVec3::new(p.motion.frames[f][0], 0.0, p.motion.frames[f][2]);
    let last = p.motion.frames.len() - 1;
    let clip_speed = (row(last) - row(0)).length() / duration;
    let speed = (root_at(&model, duration) - root_at(&model, 0.0)).with_y(0.0).length() / duration;
    eprintln!("root {speed:.3} m/s, clip {clip_speed:.3} units/s, {:.5} m per unit", p.position_scale);
    assert!((speed / (clip_speed * p.position_scale) - 1.0).abs() < 0.01, "root {speed} m/s against the clip's {clip_speed} units/s x {}", p.position_scale);
    let cmu_unit = 0.0254 / 0.45;
    assert!((p.position_scale / cmu_unit - 1.0).abs() < 0.1, "{} m per unit against CMU's {cmu_unit}", p.position_scale);
    assert!(speed > 1.0 && speed < 2.0, "a walk: {speed} m/s");
}

/// The skinned body must not pass through itself (the exact inside test
/// relies on it): at every frame of the clip the legs stay apart and the
/// forearms clear of the torso (the hands swing past the hips within 6 mm).
#[test]
fn the_retargeted_walk_keeps_legs_apart_and_arms_off_the_torso() {
    let model = Model::build(&from_text(&mocap_scene("ground = true"))).unwrap();
    let rig = &model.body.human.as_ref().unwrap().rig;
    let limbs = common::limbs::Limbs::of(rig);
    let duration = clip_duration(&model);
    for k in 0..=34 {
        let t = duration * k as f64 / 34.0;
        let p = model.body.at(t).mesh.positions;
        let (legs, arms) = limbs.clearances(&p);
        assert!(legs > 0.005 && arms > 0.003, "at {t:.2} s: legs {legs} m apart, forearms {arms} m from the torso");
    }
}

/// A bad joint map exits 2 naming the map and the entry.
#[test]
fn a_map_naming_a_joint_the_clip_lacks_exits_2_naming_the_entry() {
    let dir = std::env::temp_dir().join(format!("clothbench-mocap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let body = clothbench::scene::project_root().join(clothbench::scene::SHIPPED_BODY);
    let map = std::fs::read_to_string(body.join("cmu.retarget.toml")).unwrap().replacen("source = \"LeftForeArm\"", "source = \"LeftElbow\"", 1);
    std::fs::write(dir.join("bad.retarget.toml"), map).unwrap();
    std::fs::copy(body.join(CLIP), dir.join(CLIP)).unwrap();
    let scene = dir.join("walker.toml");
    std::fs::write(&scene, mocap_scene("").replace("cmu.retarget.toml", "bad.retarget.toml")).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_clothbench")).args(["run", scene.to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("bad.retarget.toml") && err.contains("joint[") && err.contains("LeftElbow"), "{err}");
}

/// The shipped `human-mocap-walk`: the skirt sewn round the hips walks 1.7 m
/// with the body on the floor, every seam closed, within tau + 1% at the
/// end and nowhere inside the body, on exact detection and rays (image space
/// loses it: the swinging legs and hands occlude the hips, the paper's case).
#[test]
fn the_skirt_walks_with_the_motion_capture_body() {
    let loaded = load("human-mocap-walk");
    for method in [CollisionMethod::Exact, CollisionMethod::Rays] {
        let (model, out) = run_scene(&loaded, method, loaded.scene.simulation.steps);
        let s = &out.summary;
        let end = model.sim.steps as f64 * model.sim.dt;
        let walked = root_at(&model, end) - root_at(&model, 0.0);
        let mean = out.state.x.iter().copied().sum::<DVec3>() / out.state.x.len() as f64;
        let start = model.initial_state().x.iter().copied().sum::<DVec3>() / out.state.x.len() as f64;
        let carried = mean - start;
        eprintln!(
            "{}: {} of {} pairs open, strain {:.4}, {} penetrating; root walked {:.3} m, skirt {:.3} m",
            method.name(),
            s.seams_open,
            s.seam_pairs,
            s.final_strain,
            s.penetrating,
            walked.z,
            carried.z
        );
        assert!(s.stable, "{}: {:?}", method.name(), s.blowup);
        assert_eq!(s.seams_open, 0, "{}: {} of {} pairs open", method.name(), s.seams_open, s.seam_pairs);
        assert!(s.final_strain <= model.sim.tau + 0.01, "{}: strain {} at the end", method.name(), s.final_strain);
        assert_eq!(s.penetrating, 0, "{}: {} vertices inside the body at the end", method.name(), s.penetrating);
        assert!(walked.z > 1.5, "the body walks forward: {walked:?}");
        // Within 5% of the body's travel (the panels also settle round the hips as they close).
        assert!((carried.z / walked.z - 1.0).abs() < 0.05, "{}: the skirt moved {:.3} m, the body {:.3} m", method.name(), carried.z, walked.z);
    }
}
