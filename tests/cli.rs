//! The command line: summaries, JSON, exit codes, clear errors, OBJ export.
mod common;
use std::process::Command;

fn clothbench(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_clothbench")).args(args).output().expect("binary runs")
}

#[test]
fn run_json_has_the_stable_field_names() {
    let out = clothbench(&["run", "drop-sphere", "--steps", "60", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object on stdout");
    for key in [
        "scene",
        "technique",
        "collision",
        "steps",
        "vertices",
        "max_strain",
        "penetrating",
        "max_penetration_m",
        "misses",
        "false_hits",
        "self_intersections",
        "stable",
        "stages",
    ] {
        assert!(v.get(key).is_some(), "missing `{key}` in {v}");
    }
    assert_eq!(v["scene"], "drop-sphere");
    assert_eq!(v["technique"], "cpu");
    assert_eq!(v["collision"], "exact");
    assert_eq!(v["steps"], 60);
    assert_eq!(v["vertices"], 1024);
    assert_eq!(v["stable"], true);
    let ms = &v["ms_per_iteration"];
    assert!(ms["min"].as_f64().unwrap() > 0.0 && ms["median"].as_f64().unwrap() >= ms["min"].as_f64().unwrap());
    assert!(v["stages"].as_array().unwrap().iter().any(|s| s == "collision (exact)"), "{}", v["stages"]);
    // Per-stage times are keyed by the one stage vocabulary.
    let timed = v["stage_ms"].as_array().unwrap();
    assert!(!timed.is_empty());
    for pair in timed {
        let name = pair[0].as_str().unwrap();
        assert!(clothbench::technique::Stage::from_name(name).is_some(), "`{name}` is not a stage name");
    }
}

#[test]
fn collision_and_dt_overrides_apply() {
    let out = clothbench(&["run", "occlusion", "--steps", "5", "--collision", "rays", "--dt", "0.0005", "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["collision"], "rays");
    assert_eq!(v["dt"], 0.0005);
}

#[test]
fn text_summary_names_the_figures() {
    let out = clothbench(&["run", "hang", "--steps", "20"]);
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    for w in ["ms/iteration", "median", "max strain", "misses", "false hits", "stable"] {
        assert!(s.contains(w), "summary lacks `{w}`:\n{s}");
    }
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("stability bound") && e.contains("stages:"), "{e}");
}

#[test]
fn scenes_lists_the_shipped_scenes() {
    let out = clothbench(&["scenes"]);
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    for name in ["hang", "drop-sphere", "skirt", "occlusion", "moving-body", "self-fold", "stiff"] {
        assert!(s.lines().any(|l| l.starts_with(name) && l.len() > name.len() + 5), "{name} missing:\n{s}");
    }
}

#[test]
fn bad_scene_fails_with_file_line_and_field() {
    let dir = std::env::temp_dir().join(format!("clothbench-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("broken.toml");
    std::fs::write(
        &p,
        "description = \"x\"\n[simulation]\ndt = -1.0\n[[cloth]]\ngrid = [4, 4]\nspacing = 0.02\nmass = 0.01\nstretch = 1.0\nshear = 1.0\nbend = 1.0\n",
    )
    .unwrap();
    let out = clothbench(&["run", p.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("broken.toml:3") && e.contains("simulation.dt"), "{e}");
    assert!(out.stdout.is_empty());
}

#[test]
fn unknown_scene_and_unavailable_technique_fail_clearly() {
    let out = clothbench(&["run", "no-such-scene"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no-such-scene"));
    let out = clothbench(&["run", "hang", "--technique", "t9", "--steps", "1"]);
    assert_eq!(out.status.code(), Some(2), "an unknown name is bad input");
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown technique"));
    // A technique whose device is missing says so and names what it looked for.
    let out = clothbench(&["run", "drop-sphere", "--technique", "t3", "--collision", "rays", "--steps", "1"]);
    assert_eq!(out.status.code(), Some(4), "a technique that cannot run here exits 4");
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("t3") && e.contains("libcuda.so"), "{e}");
}

#[test]
fn blow_up_exits_non_zero_with_a_clear_message_and_no_numbers_as_nan() {
    let out = clothbench(&["run", "stiff", "--dt", "0.01", "--velocity-passes", "0", "--steps", "500", "--json"]);
    assert_eq!(out.status.code(), Some(3));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("blow-up at step") && e.contains("stability bound"), "{e}");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(!text.contains("NaN") && !text.contains("inf"), "{text}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["stable"], false);
}

#[test]
fn export_obj_writes_the_final_mesh_and_refuses_missing_dirs() {
    let dir = std::env::temp_dir().join(format!("clothbench-obj-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("final.obj");
    let out = clothbench(&["run", "hang", "--steps", "10", "--export-obj", p.to_str().unwrap()]);
    assert!(out.status.success());
    let obj = std::fs::read_to_string(&p).unwrap();
    assert_eq!(obj.lines().filter(|l| l.starts_with("v ")).count(), 576);
    assert_eq!(obj.lines().filter(|l| l.starts_with("f ")).count(), 2 * 23 * 23);
    let bad = dir.join("missing-dir/final.obj");
    let out = clothbench(&["run", "hang", "--steps", "10", "--export-obj", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("does not exist"));
}

#[test]
fn image_collision_on_a_body_it_cannot_see_exits_4_with_the_reason() {
    let dir = std::env::temp_dir().join(format!("clothbench-edge-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // An open square tube along z (box 1 x 1 x 0.4 m, so the cameras look
    // along z): every face is parallel to the view axis, seen edge-on.
    let mut obj = String::new();
    let ring = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)];
    for (x, y) in ring {
        obj += &format!("v {x} {y} -0.2\nv {x} {y} 0.2\n");
    }
    for k in 0..4 {
        let (a, b, c, d) = (2 * k + 1, 2 * k + 2, 2 * ((k + 1) % 4) + 1, 2 * ((k + 1) % 4) + 2);
        obj += &format!("f {a} {c} {d}\nf {a} {d} {b}\n");
    }
    std::fs::write(dir.join("tube.obj"), obj).unwrap();
    let scene = "description = \"x\"\n[collision]\nmethod = \"image\"\n[[cloth]]\ngrid = [4, 4]\nspacing = 0.02\norigin = [0.0, 1.0, 0.0]\nmass = 0.01\nstretch = 1.0\nshear = 1.0\nbend = 1.0\n[body]\nkind = \"obj\"\npath = \"tube.obj\"\n";
    std::fs::write(dir.join("tube.toml"), scene).unwrap();
    let out = clothbench(&["run", dir.join("tube.toml").to_str().unwrap(), "--steps", "2"]);
    assert_eq!(out.status.code(), Some(4));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("cannot represent this body") && e.contains("--collision exact or rays"), "{e}");
    let _ = std::fs::remove_dir_all(dir);
}

/// Guards `run hang --steps 400000000`, which aborted at once: buffers were
/// sized from `--steps` (41 GB). It must run, and stop cleanly on Ctrl-C.
#[test]
fn a_very_long_run_starts_without_sizing_anything_from_its_steps() {
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_clothbench"))
        .args(["run", "hang", "--steps", "400000000", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let ok = std::process::Command::new("sh").args(["-c", &format!("kill -INT {}", child.id())]).status().unwrap();
    assert!(ok.success());
    let out = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{e}");
    assert!(!e.contains("memory allocation"), "{e}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["interrupted"], true);
    assert!(v["steps"].as_u64().unwrap() > 0);
}

/// t2 where there is no CUDA: unavailable (exit 4), naming what was looked for.
#[test]
fn t2_without_cuda_is_unavailable_and_says_what_was_looked_for() {
    if clothbench::cuda::driver_available().is_ok() {
        eprintln!("SKIPPED t2_without_cuda_is_unavailable_and_says_what_was_looked_for: this machine has a CUDA driver");
        return;
    }
    let out = clothbench(&["run", "drop-sphere", "--technique", "t2", "--steps", "5"]);
    assert_eq!(out.status.code(), Some(4));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("technique `t2` is not available") && err.contains("libcuda.so"), "{err}");
}

/// Every documented exit code comes from what ended the command, by type:
/// an error's type (never its wording: a write failure whose message says
/// "cannot read" is still a failure), a replay's divergence, a run's blow-up
/// or interrupt.
#[test]
fn each_exit_code_is_chosen_by_the_type_of_what_ended_the_command() {
    use clothbench::exit::Exit;
    use clothbench::technique::TechniqueError;
    let of = |e: anyhow::Error| Exit::of_error(&e).code();
    assert_eq!(of(TechniqueError::Unavailable { technique: "t2".into(), reason: "failed to build".into() }.into()), 4);
    assert_eq!(of(TechniqueError::Failed { technique: "t2".into(), message: "cannot read the device's memory".into() }.into()), 5);
    assert_eq!(of(TechniqueError::Unknown { name: "t9".into(), expected: "cpu".into() }.into()), 2);
    assert_eq!(of(clothbench::record::RecordError::Io { path: "out.mcap".into(), message: "cannot read back what was written".into() }.into()), 5);
    assert_eq!(of(clothbench::record::RecordError::Read { path: "in.mcap".into(), message: "No such file".into() }.into()), 2);
    assert_eq!(of(clothbench::scene::OverrideError { option: "--dt".into(), message: "expected > 0".into() }.into()), 2);
    let scene_error = clothbench::scene::LoadedScene::from_text("x", std::path::Path::new("x.toml"), "description = 1").unwrap_err();
    assert_eq!(of(scene_error.into()), 2);
    assert_eq!(of(clothbench::gpu::GpuError::Device { adapter: "a".into(), reason: "lost".into() }.into()), 5);
    assert_eq!(of(clothbench::gpu::GpuError::NoDevice { adapter: "a".into(), reason: "Parent device is lost".into() }.into()), 4);
    // Outcomes: a clean run, an interrupted one, a blow-up.
    let model = clothbench::model::Model::build(&common::load("hang")).unwrap();
    let mut t = clothbench::make_technique("cpu", &model, clothbench::scene::CollisionMethod::Exact).unwrap();
    let mut out = clothbench::runner::run(&model, t.as_mut(), &mut clothbench::runner::NoObserver, clothbench::runner::RunOptions::new(5)).unwrap();
    assert_eq!(Exit::of_run(&out), Exit::Done);
    out.summary.interrupted = true;
    assert_eq!(Exit::of_run(&out).code(), 130);
    let mut stiff = common::load("stiff");
    stiff.scene.simulation.dt *= 3.0 / 0.94;
    stiff.scene.simulation.velocity_passes = 0;
    let (_, blown) = common::run_scene(&stiff, clothbench::scene::CollisionMethod::Exact, 2000);
    assert!(blown.blowup.is_some(), "the stiff scene at 40x its dt must blow up");
    assert_eq!(Exit::of_run(&blown).code(), 3);
    // A replay that diverged, and one that did not.
    let golden = clothbench::scene::project_root().join("recordings/drop-sphere.rrd");
    let rec = clothbench::record::reader::read(&golden).unwrap();
    let scratch = std::env::temp_dir().join(format!("clothbench-exit-{}", std::process::id()));
    let report = clothbench::replay::replay(&rec, None, 0.0, &scratch).unwrap();
    assert_eq!(Exit::of_replay(&report), Exit::Done, "{report:?}");
    let mut diverged = report.clone();
    diverged.missing_steps = vec![300];
    assert_eq!(Exit::of_replay(&diverged).code(), 1);
}

/// Issue 49: a card that is not here is bad input, named with the cards
/// there are, before anything runs (on a one-GPU host `--gpu 1` lists the
/// one; here lavapipe or nothing). A run with no card asked names none on the host.
#[test]
fn a_gpu_past_the_last_card_exits_2_naming_the_cards_there_are() {
    for cmd in
        [&["run", "drop-sphere", "--steps", "1", "--gpu", "7"][..], &["bench", "--techniques", "cpu", "--sizes", "8", "--out", "/tmp/nowhere", "--gpu", "7"]]
    {
        let out = clothbench(cmd);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{cmd:?}: {err}");
        assert!(err.contains("error: --gpu 7: there is") || err.contains("error: --gpu 7: there are"), "{cmd:?}: {err}");
        assert!(!std::path::Path::new("/tmp/nowhere").exists(), "nothing written");
    }
    let out = clothbench(&["run", "drop-sphere", "--steps", "2", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("a summary");
    assert!(v.get("card").is_none(), "cpu opens no card: {v}");
}
