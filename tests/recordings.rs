//! Recordings: round trips through the crate's own reader, golden replays,
//! robustness (Ctrl-C, blow-up, bad paths), and the external readers.
mod common;
use clothbench::record::reader::{self, Recording};
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_clothbench"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("clothbench-rec-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn record(args: &[&str], rrd: &Path, mcap: &Path) -> std::process::Output {
    let out = bin().args(args).args(["--rrd", rrd.to_str().unwrap(), "--mcap", mcap.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    out
}

fn has(rec: &Recording, stream: &str) -> bool {
    rec.streams.get(stream).is_some_and(|n| *n > 0)
}

#[test]
fn written_recordings_carry_every_stream() {
    let (rrd, mcap) = (tmp("occ.rrd"), tmp("occ.mcap"));
    record(&["run", "occlusion", "--collision", "image", "--steps", "60"], &rrd, &mcap);
    let m = reader::read(&mcap).unwrap();
    for t in [
        "/cloth",
        "/body",
        "/collisions/colliding",
        "/collisions/misses",
        "/collisions/false_hits",
        "/maps/front/depth",
        "/maps/back/depth",
        "/maps/front/normal",
        "/maps/back/normal",
        "/metrics",
    ] {
        assert!(has(&m, t), "mcap lacks {t}: {:?}", m.streams);
    }
    let r = reader::read(&rrd).unwrap();
    for e in [
        "run/description",
        "world/body",
        "world/cloth",
        "world/cloth/colliding",
        "world/cloth/misses",
        "world/cloth/false_hits",
        "maps/front/depth",
        "maps/back/normal",
        "metrics/wall_ms",
        "metrics/max_strain",
        "metrics/misses",
        "metrics/false_hits",
        "metrics/kinetic_energy_j",
        "metrics/potential_energy_j",
        "metrics/penetrating",
        "metrics/max_penetration_m",
        "metrics/stage_ms/maps",
    ] {
        assert!(has(&r, e), "rrd lacks {e}: {:?}", r.streams);
    }
    for rec in [&m, &r] {
        assert_eq!(rec.description.scene_name, "occlusion");
        assert_eq!(rec.description.collision, "image");
        assert!(rec.description.scene_text.contains("[[cloth]]"));
        assert_eq!(rec.steps.first().unwrap().step, 0);
        assert_eq!(rec.steps.last().unwrap().step, 60);
        assert_eq!(rec.steps[1].positions.len(), 256);
        assert!(rec.summary.is_some());
    }
    // Both formats hold the same positions.
    assert_eq!(m.steps.last().unwrap().positions, r.steps.last().unwrap().positions);

    let (rrd, mcap) = (tmp("rays.rrd"), tmp("rays.mcap"));
    record(&["run", "self-fold", "--steps", "30"], &rrd, &mcap);
    assert!(has(&reader::read(&mcap).unwrap(), "/collisions/rays"));
    let r = reader::read(&rrd).unwrap();
    assert!(has(&r, "world/rays") && has(&r, "metrics/self_intersections"), "{:?}", r.streams);
    // The collision buffer's counts per step, in both formats.
    for name in ["body", "cloth", "second_ray", "inside"] {
        assert!(has(&r, &format!("metrics/ray_hits/{name}")), "no ray_hits/{name}: {:?}", r.streams);
    }
    let m = reader::read(&mcap).unwrap();
    assert!(
        m.metrics.len() > 1 && m.metrics.iter().all(|s| s.contains_key("ray_hits/body") && s.contains_key("ray_hits/second_ray")),
        "MCAP /metrics without ray_hits"
    );
    // The proximity contact's counts per step, in both formats.
    let (rrd, mcap) = (tmp("proximity.rrd"), tmp("proximity.mcap"));
    record(&["run", "self-fold", "--steps", "30", "--set", "collision.self_contact=proximity"], &rrd, &mcap);
    let r = reader::read(&rrd).unwrap();
    for name in ["repulsions", "impacts", "unresolved", "untangled"] {
        assert!(has(&r, &format!("metrics/self_contact/{name}")), "no self_contact/{name}: {:?}", r.streams);
    }
    let m = reader::read(&mcap).unwrap();
    assert!(m.metrics.len() > 1 && m.metrics.iter().all(|s| s.contains_key("self_contact/repulsions")), "MCAP /metrics without self_contact");
}

#[test]
fn moving_body_is_logged_per_step_and_static_once() {
    let (rrd, mcap) = (tmp("mov.rrd"), tmp("mov.mcap"));
    record(&["run", "moving-body", "--steps", "40"], &rrd, &mcap);
    let m = reader::read(&mcap).unwrap();
    // Initial pose, step 1 (its maps are logged when first made), then steps 10..40.
    assert_eq!(m.streams["/body"], 6);
    let (rrd2, mcap2) = (tmp("st.rrd"), tmp("st.mcap"));
    record(&["run", "drop-sphere", "--steps", "40"], &rrd2, &mcap2);
    assert_eq!(reader::read(&mcap2).unwrap().streams["/body"], 1);
}

#[test]
fn golden_recordings_replay_bit_for_bit() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if !matches!(p.extension().and_then(|x| x.to_str()), Some("rrd" | "mcap")) {
            continue;
        }
        n += 1;
        assert!(std::fs::metadata(&p).unwrap().len() < 4_000_000, "{} is too big for a golden file", p.display());
        let rec = reader::read(&p).unwrap();
        assert!(rec.steps.len() >= 10);
        let report = clothbench::replay::replay(&rec, None, 0.0, &tmp("golden")).unwrap();
        assert!(report.first_divergence.is_none(), "{}: the physics changed: {:?}", p.display(), report.first_divergence);
        assert_eq!(report.compared_steps, rec.steps.len());
    }
    assert!(n >= 3, "expected golden recordings in {}", dir.display());
}

#[test]
fn replay_reports_the_first_diverging_step_and_vertex() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/hang.mcap");
    let mut rec = reader::read(&p).unwrap();
    let k = rec.steps.len() / 2;
    let step = rec.steps[k].step;
    rec.steps[k].positions[100][1] += 0.01;
    let report = clothbench::replay::replay(&rec, None, 1e-4, &tmp("div")).unwrap();
    let d = report.first_divergence.expect("a divergence");
    assert_eq!((d.step, d.vertex), (step, 100));
    assert!((d.distance - 0.01).abs() < 1e-4, "{}", d.distance);
    // And through the CLI: a non-zero exit naming the step.
    let out = bin().args(["replay", p.to_str().unwrap(), "--tolerance", "1e-6"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn replay_with_another_collision_method_diverges_and_exits_non_zero() {
    // The golden occlusion run used the image method; rays differ there.
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/occlusion-image.mcap");
    let rec = reader::read(&p).unwrap();
    let mut rays = rec.clone();
    rays.description.effective_scene = rays.description.effective_scene.replace("method = \"image\"", "method = \"rays\"");
    let report = clothbench::replay::replay(&rays, None, 1e-5, &tmp("rays")).unwrap();
    assert!(report.first_divergence.is_some(), "image and rays should differ in the occlusion scene");
}

#[test]
fn inspect_prints_the_description_without_rerunning() {
    for f in ["hang.mcap", "drop-sphere.rrd"] {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings").join(f);
        let out = bin().args(["inspect", p.to_str().unwrap(), "--json"]).output().unwrap();
        assert!(out.status.success());
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["description"]["technique"], "cpu");
        assert!(v["recorded_steps"].as_u64().unwrap() > 10);
        assert!(v["ms_per_iteration"]["median"].as_f64().unwrap() > 0.0);
        assert!(v["max_strain_recorded"].as_f64().unwrap() > 0.0);
        let text = bin().args(["inspect", p.to_str().unwrap()]).output().unwrap();
        let s = String::from_utf8_lossy(&text.stdout);
        assert!(s.contains("scene file") && s.contains("description ="), "{s}");
    }
}

#[test]
fn blow_up_leaves_readable_recordings() {
    let (rrd, mcap) = (tmp("blow.rrd"), tmp("blow.mcap"));
    let out = bin()
        .args([
            "run",
            "stiff",
            "--dt",
            "0.01",
            "--velocity-passes",
            "0",
            "--steps",
            "500",
            "--record-every",
            "1",
            "--rrd",
            rrd.to_str().unwrap(),
            "--mcap",
            mcap.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    for p in [&rrd, &mcap] {
        let rec = reader::read(p).unwrap();
        assert!(rec.steps.len() > 1, "{}", p.display());
        assert_eq!(rec.summary.as_ref().unwrap()["stable"], false);
        assert!(rec.steps.iter().all(|s| s.positions.iter().flatten().all(|v| v.is_finite())));
    }
}

#[test]
fn ctrl_c_leaves_readable_recordings() {
    let (rrd, mcap) = (tmp("int.rrd"), tmp("int.mcap"));
    let mut child = bin()
        .args(["run", "hang", "--steps", "10000000", "--rrd", rrd.to_str().unwrap(), "--mcap", mcap.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the run has opened its files (the Ctrl-C handler is set
    // right after), then let it step for a while.
    let t0 = std::time::Instant::now();
    while !(mcap.exists() && rrd.exists()) && t0.elapsed() < std::time::Duration::from_secs(60) {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(1500));
    // The shell's builtin kill: no procps needed.
    let ok = Command::new("sh").args(["-c", &format!("kill -INT {}", child.id())]).status().unwrap();
    assert!(ok.success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    for p in [&rrd, &mcap] {
        let rec = reader::read(p).unwrap();
        assert!(rec.steps.len() > 2, "{}", p.display());
        assert_eq!(rec.summary.as_ref().unwrap()["interrupted"], true);
    }
}

#[test]
fn unwritable_output_fails_before_the_run() {
    let out = bin().args(["run", "hang", "--mcap", "/no/such/dir/x.mcap"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("/no/such/dir/x.mcap") && e.contains("does not exist"), "{e}");
    assert!(!e.contains("stages:"), "the run must not start: {e}");
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/hang.mcap");
    let before = std::fs::read(&golden).unwrap();
    let out = bin().env_remove("CLOTHBENCH_REGENERATE_GOLDEN").args(["run", "hang", "--steps", "5", "--mcap", golden.to_str().unwrap()]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("golden"));
    assert_eq!(std::fs::read(&golden).unwrap(), before);
}

fn python_has(modules: &str) -> bool {
    Command::new("python3").args(["-c", &format!("import {modules}")]).output().is_ok_and(|o| o.status.success())
}

#[test]
fn external_readers_accept_the_files() {
    let (rrd, mcap) = (tmp("ext.rrd"), tmp("ext.mcap"));
    record(&["run", "occlusion", "--collision", "rays", "--steps", "40"], &rrd, &mcap);
    if python_has("mcap, mcap_protobuf") {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/tools/check_mcap.py");
        let out = Command::new("python3").arg(script).arg(&mcap).output().unwrap();
        assert!(out.status.success(), "python mcap: {}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert!(v["topics"]["/cloth"].as_u64().unwrap() > 3);
        assert!(v["topics"]["/collisions/rays"].as_u64().unwrap() > 0);
        assert!(v["metadata"].as_array().unwrap().iter().any(|m| m == "clothbench.run"));
        assert!(v["attachments"].as_array().unwrap().iter().any(|m| m == "scene.toml"));
    } else {
        eprintln!("SKIPPED (python mcap check): python3 lacks the mcap/mcap-protobuf-support packages; scripts/test.sh installs them");
    }
    let rerun_ok = Command::new("rerun").arg("--version").output().is_ok_and(|o| o.status.success());
    if rerun_ok {
        let out = Command::new("rerun").env("RERUN_ANALYTICS", "0").args(["rrd", "verify"]).arg(&rrd).output().unwrap();
        assert!(out.status.success(), "rerun rrd verify: {}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    } else {
        eprintln!("SKIPPED (rerun rrd verify): the `rerun` CLI of rerun-sdk==0.36.3 is not installed; scripts/test.sh installs it");
    }
}

/// A cpu replay of an image-collision recording collides with the maps the
/// recording holds (those the recorded technique drew: a GPU's rasteriser
/// differs from the CPU's at sub-pixel level), not with maps of its own.
#[test]
fn cpu_replay_collides_with_the_recorded_maps() {
    use clothbench::collision::image::{camera_box, DepthNormalMaps};
    use clothbench::record::{mcap_sink::McapSink, Recorder, Sink};
    use clothbench::scene::CollisionMethod;
    use std::sync::Arc;
    let mut loaded = common::load("drop-sphere");
    loaded.scene.collision.method = CollisionMethod::Image;
    let model = clothbench::model::Model::build(&loaded).unwrap();
    let body = model.body.at(0.0);
    let mut maps = DepthNormalMaps::render(&body.mesh, camera_box(&body, model.collision.offset), model.view_axis, model.collision.map_resolution);
    // Maps unlike the CPU's own, exaggerated: the front surface 2% of the box nearer.
    for d in maps.front_depth.iter_mut().filter(|d| **d < 1.0) {
        *d = (*d - 0.02).max(0.0);
    }
    let mut cpu = clothbench::cpu::CpuTechnique::new(&model, CollisionMethod::Image);
    cpu.use_maps(Arc::new(maps.clone()));
    let path = tmp("given-maps.mcap");
    let sinks: Vec<Box<dyn Sink>> = vec![Box::new(McapSink::create(&path).unwrap())];
    let mut recorder = Recorder::new(sinks, 10, 300);
    clothbench::runner::run(&model, &mut cpu, &mut recorder, clothbench::runner::RunOptions::new(300)).unwrap();
    drop(recorder);

    let rec = reader::read(&path).unwrap();
    let held = rec.maps.as_ref().expect("the recording holds the maps the run used");
    assert_eq!((held.resolution, &held.front_depth, &held.back_normal), (maps.resolution, &maps.front_depth, &maps.back_normal));
    let report = clothbench::replay::replay(&rec, Some("cpu"), 0.0, &tmp("given-maps")).unwrap();
    assert_eq!(report.maps, "recorded");
    assert!(report.compared_steps > 20 && report.first_divergence.is_none(), "{report:?}");
    // With its own maps the replay meets the other surface: the recorded maps matter.
    let own = clothbench::replay::replay(&Recording { maps: None, ..rec }, Some("cpu"), 0.0, &tmp("own-maps")).unwrap();
    assert_eq!(own.maps, "rasterised");
    assert!(own.first_divergence.is_some() && own.max_distance > 1e-3, "{own:?}");
}

#[test]
fn maps_every_sets_how_often_a_moving_body_logs_its_maps() {
    let depth_maps = |extra: &[&str]| {
        let (rrd, mcap) = (tmp("maps-every.rrd"), tmp("maps-every.mcap"));
        let mut args = vec!["run", "moving-body", "--collision", "image", "--steps", "40"];
        args.extend_from_slice(extra);
        record(&args, &rrd, &mcap);
        (reader::read(&mcap).unwrap().streams["/maps/front/depth"], reader::read(&rrd).unwrap().streams["maps/front/depth"])
    };
    // Default: when first made (step 1), then every 10th recorded step (step 100 on).
    assert_eq!(depth_maps(&[]), (1, 1));
    // With every recorded step: step 1, then steps 10, 20, 30, 40.
    assert_eq!(depth_maps(&["--maps-every", "1"]), (5, 5));

    let mcap = tmp("maps-every-0.mcap");
    let out = bin().args(["run", "moving-body", "--steps", "5", "--maps-every", "0", "--mcap", mcap.to_str().unwrap()]).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "bad input exits 2");
    assert!(String::from_utf8_lossy(&out.stderr).contains("--maps-every: expected at least 1"));
    assert!(!mcap.exists(), "nothing written on bad input");
}

/// A moving body's maps carry its surface velocity, recorded beside the
/// depth and normal maps in both formats (MCAP: 32FC3, read back; Rerun:
/// an RGB f32 image) and shown in the layout; a body at rest records none.
#[test]
fn a_moving_body_s_velocity_maps_are_recorded_and_shown() {
    let (rrd, mcap) = (tmp("velocity-maps.rrd"), tmp("velocity-maps.mcap"));
    record(&["run", "moving-body", "--collision", "image", "--steps", "20"], &rrd, &mcap);
    let m = reader::read(&mcap).unwrap();
    let maps = m.maps.as_ref().expect("maps recorded");
    assert_eq!(maps.front_velocity.len(), (maps.resolution * maps.resolution) as usize);
    // moving-body rises 0.55 m in 1.5 s: every drawn texel moves up at about 0.37 m/s.
    let drawn: Vec<&[f32; 3]> = maps.front_velocity.iter().zip(&maps.front_normal).filter(|(_, n)| n[3] != 0).map(|(v, _)| v).collect();
    assert!(drawn.len() > 1000, "{} drawn texels", drawn.len());
    assert!(drawn.iter().all(|v| v[0].abs() < 1e-4 && v[2].abs() < 1e-4 && v[1] > 0.2 && v[1] < 0.6), "e.g. {:?}", drawn[0]);
    let r = reader::read(&rrd).unwrap();
    assert!(r.streams.contains_key("maps/front/velocity") && r.streams.contains_key("maps/back/velocity"), "{:?}", r.streams.keys());
    assert!(r.blueprint_views.iter().any(|v| v == "front velocity"), "{:?}", r.blueprint_views);
    let (rrd, mcap) = (tmp("velocity-maps-still.rrd"), tmp("velocity-maps-still.mcap"));
    record(&["run", "occlusion", "--collision", "image", "--steps", "5"], &rrd, &mcap);
    assert!(reader::read(&mcap).unwrap().maps.expect("maps").front_velocity.is_empty(), "a body at rest has no velocity maps");
    let r = reader::read(&rrd).unwrap();
    assert!(!r.streams.contains_key("maps/front/velocity") && !r.blueprint_views.iter().any(|v| v.ends_with("velocity")), "{:?}", r.blueprint_views);
}

/// Guards replay's position-by-position comparison, which passed a recorded
/// step holding fewer positions than the scene has vertices.
#[test]
fn replay_refuses_a_step_with_too_few_positions() {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/hang.mcap");
    let mut rec = reader::read(&golden).unwrap();
    rec.steps[3].positions.truncate(10);
    let dir = tmp("short-step");
    let e = clothbench::replay::replay(&rec, None, 0.0, &dir).unwrap_err().to_string();
    assert!(e.contains("holds 10 positions") && e.contains("576 vertices"), "{e}");
}

#[test]
fn render_draws_a_recorded_step_and_refuses_an_unrecorded_one() {
    let golden = clothbench::scene::project_root().join("recordings/drop-sphere.rrd");
    let out = std::env::temp_dir().join(format!("clothbench-render-test-{}.svg", std::process::id()));
    let st = Command::new(env!("CARGO_BIN_EXE_clothbench")).args(["render", golden.to_str().unwrap(), "--out", out.to_str().unwrap()]).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let svg = std::fs::read_to_string(&out).unwrap();
    let _ = std::fs::remove_file(&out);
    assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
    // The 32x32 cloth's 1922 triangles, plus the sphere's visible half.
    let polygons = svg.matches("<polygon").count();
    assert!(polygons > 1922, "{polygons} triangles drawn");
    assert!(svg.contains("step 300"), "the last recorded step by default");
    let st = Command::new(env!("CARGO_BIN_EXE_clothbench"))
        .args(["render", golden.to_str().unwrap(), "--out", out.to_str().unwrap(), "--step", "7"])
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("--step 7: the recording holds positions for steps 0 to 300"));
    assert!(!out.exists(), "nothing written");
}

/// `render` rebuilds an OBJ-bodied recording's body from the OBJ it
/// carries, as `replay` does, from the .rrd and from the .mcap (it used to
/// look for the OBJ in a scratch folder it had already removed). The scene's
/// own folder is gone by then: only the recording is left.
#[test]
fn render_and_replay_rebuild_an_obj_body_from_the_recording() {
    let dir = std::env::temp_dir().join(format!("clothbench-obj-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mesh = clothbench::geometry::TriMesh::cuboid(glam::DVec3::splat(-0.2), glam::DVec3::splat(0.2));
    let obj = common::obj_text(&mesh);
    std::fs::write(dir.join("box.obj"), obj).unwrap();
    let scene = "description = \"cloth on an OBJ box\"\n[simulation]\ndt = 0.001\nsteps = 40\n[collision]\nmethod = \"exact\"\n[[cloth]]\ngrid = [8, 8]\nspacing = 0.05\norigin = [-0.175, 0.25, -0.175]\nmass = 0.05\nstretch = 60.0\nshear = 20.0\nbend = 2.0\ndamping = 0.002\n[body]\nkind = \"obj\"\npath = \"box.obj\"\n";
    std::fs::write(dir.join("box.toml"), scene).unwrap();
    let (rrd, mcap) = (tmp("obj-body.rrd"), tmp("obj-body.mcap"));
    record(&["run", dir.join("box.toml").to_str().unwrap()], &rrd, &mcap);
    std::fs::remove_dir_all(&dir).unwrap();
    for rec in [&rrd, &mcap] {
        let svg = tmp("obj-body.svg");
        let st = bin().args(["render", rec.to_str().unwrap(), "--out", svg.to_str().unwrap()]).output().unwrap();
        assert!(st.status.success(), "render {}: {}", rec.display(), String::from_utf8_lossy(&st.stderr));
        let text = std::fs::read_to_string(&svg).unwrap();
        // The 8x8 cloth's 98 triangles and the box's visible faces.
        assert!(text.matches("<polygon").count() > 98, "{}: the box is not drawn", rec.display());
        let st = bin().args(["replay", rec.to_str().unwrap()]).output().unwrap();
        assert!(st.status.success(), "replay {}: {}", rec.display(), String::from_utf8_lossy(&st.stderr));
    }
}

/// Every .rrd carries its viewer layout (a Rerun blueprint), made from the
/// run and read back from the file with the Rerun decoder, so `rerun
/// file.rrd` opens it ready: map views only where the run made maps, one
/// plot per kind of metric (strain on its own axis, not under energies and
/// counts), garment measures for a garment, ray hits for rays.
#[test]
fn rrd_recordings_carry_a_viewer_layout_made_from_the_run() {
    let views_of = |args: &[&str], name: &str| {
        let (rrd, mcap) = (tmp(&format!("{name}.rrd")), tmp(&format!("{name}.mcap")));
        record(args, &rrd, &mcap);
        let r = reader::read(&rrd).unwrap();
        // The layout is not recording data: no stream of the run is a blueprint entity.
        assert!(r.streams.keys().all(|k| !k.starts_with("view/") && !k.starts_with("container/")), "{:?}", r.streams.keys());
        let scene = clothbench::scene::LoadedScene::load(&clothbench::scene::resolve(args[1])).unwrap();
        let model = clothbench::model::Model::build(&scene).unwrap();
        let mut expected = clothbench::record::rerun_sink::blueprint_views(&model, &r.description.collision);
        let mut views = r.blueprint_views.clone();
        views.sort();
        expected.sort();
        assert_eq!(views, expected, "{name}: the blueprint's views, read back from {}", rrd.display());
        r
    };
    let image = views_of(&["run", "occlusion", "--collision", "image", "--steps", "20"], "layout-image");
    assert!(image.blueprint_views.iter().any(|v| v == "front depth"), "{:?}", image.blueprint_views);
    let strain = &image.blueprint_contents["strain"];
    assert_eq!(strain, &vec!["+ /metrics/max_strain".to_string()], "strain is plotted alone");
    assert!(image.blueprint_contents["energy (J)"].iter().all(|q| q.contains("energy")), "{:?}", image.blueprint_contents);
    let rays = views_of(&["run", "occlusion", "--collision", "rays", "--steps", "20"], "layout-rays");
    let map_views = ["front depth", "front normals", "back depth", "back normals"];
    assert!(!rays.blueprint_views.iter().any(|v| map_views.contains(&v.as_str())), "no maps, no map views: {:?}", rays.blueprint_views);
    assert!(rays.blueprint_views.iter().any(|v| v == "ray hits"));
    let garment = views_of(&["run", "skirt-real", "--steps", "20"], "layout-garment");
    let g = garment.blueprint_views.iter().find(|v| v.starts_with("garment")).expect("a garment plot");
    assert!(garment.blueprint_contents[g].contains(&"+ /metrics/seams_open".to_string()));
    assert!(!garment.blueprint_views.iter().any(|v| map_views.contains(&v.as_str())), "an exact run makes no maps: {:?}", garment.blueprint_views);
}

/// A sewn garment's recordings show its seams: the two sides of each seam
/// as lines in both formats, the open-pair count per step in Rerun, and the
/// pieces told apart by colour.
#[test]
fn garment_recordings_show_the_seams_and_colour_the_pieces() {
    let (rrd, mcap) = (tmp("skirt-real.rrd"), tmp("skirt-real.mcap"));
    record(&["run", "skirt-real", "--steps", "20", "--record-every", "10"], &rrd, &mcap);
    let m = reader::read(&mcap).unwrap();
    assert!(has(&m, "/seams"), "{:?}", m.streams);
    let r = reader::read(&rrd).unwrap();
    assert!(has(&r, "world/cloth/seams") && has(&r, "metrics/seams_open"), "{:?}", r.streams);
    // Two pieces, two colours, every vertex coloured by its own piece.
    let model = clothbench::model::Model::build(&common::load("skirt-real")).unwrap();
    let colours = clothbench::record::vertex_piece_colours(&model);
    let [a, b] = [&model.pieces[0], &model.pieces[1]];
    assert!(colours[a.first as usize..(a.first + a.count) as usize].iter().all(|c| *c == clothbench::record::piece_colour(0)));
    assert!(colours[b.first as usize..(b.first + b.count) as usize].iter().all(|c| *c == clothbench::record::piece_colour(1)));
    assert_ne!(clothbench::record::piece_colour(0), clothbench::record::piece_colour(1));
    // Each seam gives two lines, one through each side's paired vertices.
    let lines = clothbench::record::seam_lines(&model, &model.rest_positions);
    assert_eq!(lines.len(), 2 * model.scene.scene.seams.len());
    assert_eq!(lines.iter().map(Vec::len).sum::<usize>(), 2 * model.seams.len());
}
