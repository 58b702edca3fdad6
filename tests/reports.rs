//! The report commands on tiny configurations: well-formed CSV and pictures.
//! Timings are not asserted (benchmarks, not tests); error figures are.
mod common;
use common::{col, csv_rows};
use std::path::{Path, PathBuf};
use std::process::Command;

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("clothbench-report-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn is_svg(path: &Path) {
    let s = std::fs::read_to_string(path).unwrap();
    assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"), "{}", path.display());
    assert!(s.contains("<circle"), "{} has no data points", path.display());
}

#[test]
fn bench_writes_csv_picture_and_table() {
    let out = out_dir("bench");
    let st = Command::new(env!("CARGO_BIN_EXE_clothbench"))
        .args(["bench", "--techniques", "cpu,t9", "--sizes", "8,12", "--iters", "4", "--warmup", "2", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2), "a misspelt technique is bad input: {}", String::from_utf8_lossy(&st.stderr));
    assert!(String::from_utf8_lossy(&st.stderr).contains("unknown technique `t9`"));
    assert!(!out.join("bench.csv").exists(), "nothing written for bad input");
    // t3 is known but not built: a skipped row.
    let st = Command::new(env!("CARGO_BIN_EXE_clothbench"))
        .args(["bench", "--techniques", "cpu,t3", "--sizes", "8,12", "--iters", "4", "--warmup", "2", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let (h, rows) = csv_rows(&out.join("bench.csv"));
    assert_eq!(rows.len(), 4);
    for r in &rows {
        match col(&h, r, "technique") {
            "cpu" => {
                assert!(col(&h, r, "median_ms").parse::<f64>().unwrap() > 0.0);
                assert!(col(&h, r, "skipped").is_empty());
            }
            "t3" => {
                assert!(col(&h, r, "median_ms").is_empty(), "a technique that cannot run has no number");
                assert!(col(&h, r, "skipped").contains("not available"));
            }
            t => panic!("unexpected technique {t}"),
        }
    }
    is_svg(&out.join("bench.svg"));
    assert!(std::fs::read_to_string(out.join("bench.md")).unwrap().contains("skipped"));

    // The host reference is timed up to --host-max-side only, and says so.
    let st = Command::new(env!("CARGO_BIN_EXE_clothbench"))
        .args(["bench", "--techniques", "cpu", "--sizes", "8,12", "--iters", "2", "--warmup", "1", "--host-max-side", "8", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let (h, rows) = csv_rows(&out.join("bench.csv"));
    let by_side = |side: &str| rows.iter().find(|r| col(&h, r, "side") == side).unwrap();
    assert!(col(&h, by_side("8"), "skipped").is_empty());
    assert!(col(&h, by_side("12"), "skipped").contains("--host-max-side 8"), "{:?}", by_side("12"));
}

#[test]
fn techniques_lists_the_registry() {
    let st = Command::new(env!("CARGO_BIN_EXE_clothbench")).arg("techniques").output().unwrap();
    assert!(st.status.success());
    let text = String::from_utf8_lossy(&st.stdout);
    for t in clothbench::registry::TECHNIQUES {
        let line = text.lines().find(|l| l.split_whitespace().next() == Some(t.name)).unwrap_or_else(|| panic!("{} missing:\n{text}", t.name));
        for c in t.collisions {
            assert!(line.contains(c.name()), "{line}");
        }
    }
    assert!(text.contains("(reference)"));
}

#[test]
fn accuracy_error_falls_as_dt_falls() {
    let out = out_dir("accuracy");
    let st = Command::new(env!("CARGO_BIN_EXE_clothbench"))
        .args([
            "accuracy",
            "--scene",
            "drop-sphere",
            "--techniques",
            "cpu",
            "--dts",
            "0.002,0.001,0.0005",
            "--map-resolutions",
            "64",
            "--ray-lengths",
            "2,4",
            "--duration",
            "0.3",
            "--reference-factor",
            "5",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let (h, rows) = csv_rows(&out.join("accuracy.csv"));
    let err = |column: &str, dt: &str| -> f64 {
        rows.iter()
            .find(|r| col(&h, r, "collision") == "exact" && col(&h, r, "integrator") == "symplectic_euler" && col(&h, r, "dt") == dt)
            .map(|r| col(&h, r, column).parse().unwrap())
            .unwrap()
    };
    let (e1, e2, e3) = (err("rms_error_m", "0.002"), err("rms_error_m", "0.001"), err("rms_error_m", "0.0005"));
    assert!(e1 > e2 && e2 > e3, "RMS error should fall with dt: {e1:e} {e2:e} {e3:e}");
    // Friction per step made the max error stall (1.92 mm at 1 ms, 2.00 at 0.5 ms on an H100).
    let (m1, m2, m3) = (err("max_error_m", "0.002"), err("max_error_m", "0.001"), err("max_error_m", "0.0005"));
    assert!(m1 > m2 && m2 > m3, "max error should fall with dt too: {m1:e} {m2:e} {m3:e}");
    // The ray method: both modes, each over the lengths asked for.
    for setting in ["rays fixed 2 mm", "rays fixed 4 mm", "rays swept 2 mm", "rays swept 4 mm"] {
        assert!(rows.iter().any(|r| col(&h, r, "collision") == "rays" && col(&h, r, "setting") == setting), "no {setting} row");
    }
    assert!(rows.iter().any(|r| col(&h, r, "collision") == "image" && col(&h, r, "setting") == "maps 64"));
    is_svg(&out.join("accuracy-drop-sphere.svg"));
}

#[test]
fn stability_reports_every_case_without_crashing() {
    let out = out_dir("stability");
    let st = Command::new(env!("CARGO_BIN_EXE_clothbench"))
        .args(["stability", "--techniques", "cpu", "--big-side", "48", "--big-steps", "5", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let (h, rows) = csv_rows(&out.join("stability.csv"));
    let outcome =
        |case: &str| rows.iter().find(|r| col(&h, r, "case") == case).map(|r| col(&h, r, "outcome").to_string()).unwrap_or_else(|| panic!("no case {case}"));
    for integ in ["symplectic_euler", "verlet"] {
        assert_eq!(outcome(&format!("stiff dt=0.5x bound, {integ}, no velocity modification")), "stable", "{integ}");
        assert_eq!(outcome(&format!("stiff dt=0.9x bound, {integ}, no velocity modification")), "stable", "{integ}");
        assert_eq!(outcome(&format!("stiff dt=1.1x bound, {integ}, no velocity modification")), "caught", "{integ}");
        assert_eq!(outcome(&format!("stiff dt=2x bound, {integ}, no velocity modification")), "caught", "{integ}");
    }
    // Forward Euler's own bound is far lower: at the symplectic one it blows up.
    assert_eq!(outcome("stiff dt=0.9x bound, forward_euler, no velocity modification"), "caught");
    assert_eq!(outcome("velocity modification x0"), "wrong", "over-stretch without velocity modification");
    assert_eq!(outcome("trapped between arm and torso (exact)"), "stable");
    for r in &rows {
        assert!(["stable", "caught", "wrong", "skipped"].contains(&col(&h, r, "outcome")), "{r:?}");
        if col(&h, r, "outcome") != "skipped" {
            assert_eq!(col(&h, r, "recording_ok"), "true", "{r:?}");
        }
    }
    assert!(std::fs::read_to_string(out.join("stability.md")).unwrap().contains("| case |"));
}

#[test]
fn bandwidth_floor_counts_the_seam_kernels_and_no_fusion_on_garments() {
    use clothbench::wgpu_image::bytes_per_vertex_step;
    use clothbench::wgpu_image::Fusion;
    let skirt = clothbench::model::Model::build(&common::load("skirt")).unwrap();
    assert!(!skirt.seams.is_empty() && skirt.body.is_present(), "skirt is a seamed garment on a body");
    // t1 fuses no kernels where seams run between integration and collision.
    let unfused = bytes_per_vertex_step(&skirt, Fusion::None);
    assert_eq!(bytes_per_vertex_step(&skirt, Fusion::IntegrateCollide), unfused);
    // hold (68 B) + close and a rejoin after every velocity-modification pass (100 B each) per vertex.
    let mut seamless = skirt.clone();
    seamless.seams.clear();
    let passes = skirt.sim.velocity_passes as f64;
    assert!(passes > 0.0);
    assert_eq!(unfused - bytes_per_vertex_step(&seamless, Fusion::None), 68.0 + (1.0 + passes) * 100.0);
    assert!(bytes_per_vertex_step(&seamless, Fusion::IntegrateCollide) < bytes_per_vertex_step(&seamless, Fusion::None));
}

#[test]
fn reports_refuse_sizes_and_resolutions_no_scene_allows() {
    let out = out_dir("refuse");
    let o = out.to_str().unwrap();
    for (args, want) in [
        (vec!["stability", "--techniques", "cpu", "--big-side", "0", "--out", o], "--big-side"),
        (vec!["accuracy", "--techniques", "cpu", "--map-resolutions", "0", "--out", o], "--map-resolutions"),
        (vec!["accuracy", "--techniques", "cpu", "--ray-lengths", "0", "--out", o], "--ray-lengths"),
        (vec!["bench", "--techniques", "cpu", "--sizes", "5000", "--out", o], "--sizes"),
    ] {
        let st = Command::new(env!("CARGO_BIN_EXE_clothbench")).args(&args).output().unwrap();
        let e = String::from_utf8_lossy(&st.stderr);
        assert_eq!(st.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(want) && e.contains("expected"), "{args:?}: {e}");
    }
}

#[test]
fn bench_refuses_a_map_resolution_out_of_range_and_writes_nothing() {
    let out = out_dir("bench-map-resolution");
    let st = Command::new(env!("CARGO_BIN_EXE_clothbench"))
        .args(["bench", "--techniques", "cpu", "--sizes", "8", "--map-resolution", "4", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("--map-resolution: expected a map resolution in 8..=8192 pixels, got 4"));
    assert!(!out.join("bench.csv").exists());
}

/// `--velocity-passes` replaces the scene's passes (the CSV notes say how
/// many); out of range it is bad
/// input and nothing is written.
#[test]
fn bench_takes_the_velocity_passes_asked_for() {
    let out = out_dir("bench-velocity-passes");
    let run = |passes: &str| {
        Command::new(env!("CARGO_BIN_EXE_clothbench"))
            .args([
                "bench",
                "--techniques",
                "cpu",
                "--sizes",
                "16",
                "--iters",
                "4",
                "--warmup",
                "1",
                "--velocity-passes",
                passes,
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .unwrap()
    };
    let st = run("1001");
    assert_eq!(st.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&st.stderr).contains("--velocity-passes: expected at most 1000 passes, got 1001"),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    assert!(!out.join("bench.csv").exists());
    for passes in ["0", "40"] {
        let st = run(passes);
        assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
        let csv = std::fs::read_to_string(out.join("bench.csv")).unwrap();
        assert!(csv.contains(&format!("({passes} velocity-modification passes)")), "{csv}");
    }
}

/// A technique that fails (or panics) once timed: the cpu reference, but
/// `advance` errs after `ok_steps` steps.
struct FailsWhenTimed {
    inner: Box<dyn clothbench::technique::Technique>,
    ok_steps: u64,
    panics: bool,
}

impl clothbench::technique::Technique for FailsWhenTimed {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn collision(&self) -> clothbench::scene::CollisionMethod {
        self.inner.collision()
    }
    fn device(&self) -> String {
        self.inner.device()
    }
    fn stages(&self) -> Vec<clothbench::technique::PlannedStage> {
        self.inner.stages()
    }
    fn upload(&mut self, m: &clothbench::model::Model, s: &clothbench::model::State) -> Result<(), clothbench::technique::TechniqueError> {
        self.inner.upload(m, s)
    }
    fn step(&mut self, m: &clothbench::model::Model, c: &clothbench::technique::Control) -> Result<(), clothbench::technique::TechniqueError> {
        if self.ok_steps == 0 {
            assert!(!self.panics, "a device validation error (test)");
            return Err(clothbench::technique::TechniqueError::Failed { technique: "cpu".into(), message: "the device was lost (test)".into() });
        }
        self.ok_steps -= 1;
        self.inner.step(m, c)
    }
    fn download(
        &mut self,
        m: &clothbench::model::Model,
        s: &mut clothbench::model::State,
        c: &mut clothbench::collision::Contacts,
    ) -> Result<(), clothbench::technique::TechniqueError> {
        self.inner.download(m, s, c)
    }
    fn stage_times(&self) -> &clothbench::technique::StageTimes {
        self.inner.stage_times()
    }
}

/// A technique that fails or panics while timed costs its own rows only:
/// every technique and size has a row (the failing ones skipped, with the
/// reason), and the CSV on disk is valid after every row.
#[test]
fn bench_keeps_every_row_when_a_technique_fails_while_timed() {
    let out = out_dir("bench-failing");
    let opts = clothbench::report::BenchOptions {
        scene: "hang".into(),
        techniques: vec!["cpu".into(), "t1".into(), "t3".into()],
        sizes: vec![6, 8, 10],
        iters: 4,
        warmup: 2,
        out: out.clone(),
        error_max_side: 8,
        host_max_side: 512,
        map_resolution: None,
        velocity_passes: None,
        row_program: None,
    };
    let mut csv_rows_seen = Vec::new();
    let csv = out.join("bench.csv");
    let rows = clothbench::report::bench_with(
        &opts,
        |spec, model, method| {
            let side = (model.vertex_count() as f64).sqrt().round() as u32;
            // t1 stands in for a GPU technique that errs at 8 and panics at 10, so this runs anywhere.
            if spec.name == "t1" {
                let inner = clothbench::make_technique("cpu", model, method)?;
                return Ok(Box::new(FailsWhenTimed { inner, ok_steps: if side == 6 { u64::MAX } else { 3 }, panics: side == 10 }));
            }
            spec.make(model, method)
        },
        |message| {
            // Before each row: the file written so far is a valid CSV.
            if !message.starts_with("bench:") && csv.exists() {
                let (_, r) = csv_rows(&csv);
                csv_rows_seen.push(r.len());
            }
        },
    )
    .unwrap();
    assert_eq!(rows.len(), 9, "one row per technique and size: {rows:?}");
    let skipped = |t: &str, side: u32| rows.iter().find(|r| r.technique == t && r.side == side).unwrap().skipped.clone();
    assert_eq!(skipped("cpu", 8), None);
    assert_eq!(skipped("t1", 6), None, "t1 at 6 never fails");
    assert!(skipped("t1", 8).is_some_and(|w| w.contains("the device was lost")), "{:?}", skipped("t1", 8));
    assert!(skipped("t1", 10).is_some_and(|w| w.contains("panicked") && w.contains("validation")), "{:?}", skipped("t1", 10));
    // The rows after the failures still ran.
    for side in [6, 8, 10] {
        let t3 = rows.iter().find(|r| r.technique == "t3" && r.side == side).unwrap();
        assert!(t3.median_ms.is_some() || t3.skipped.as_deref().is_some_and(|w| w.contains("not available")), "t3 at {side}: {t3:?}");
    }
    let (h, written) = csv_rows(&csv);
    assert_eq!(written.len(), 9);
    assert!(written.iter().any(|r| col(&h, r, "technique") == "t1" && col(&h, r, "side") == "8" && col(&h, r, "skipped").contains("device was lost")));
    // Written as rows completed: 1, 2, ... rows seen before the next row began.
    assert_eq!(csv_rows_seen, (1..=8).collect::<Vec<_>>(), "the CSV grows a row at a time");
}

/// Regression (the GPU machine, 2026-12-21): t2-shared aborted the process
/// (a non-unwinding panic) and took every later row of the bench with it.
/// Each row runs in its own process: here a wrapper of the real binary
/// aborts on t1's rows (SIGABRT, as the abort did); the cpu rows around them
/// are measured, and t1's say how their process ended.
#[test]
fn bench_keeps_every_row_when_a_technique_aborts_the_process() {
    let out = out_dir("bench-aborting");
    std::fs::create_dir_all(&out).unwrap();
    let wrapper = out.join("aborts-on-t1.sh");
    std::fs::write(
        &wrapper,
        format!(
            "#!/bin/sh\ncase \" $* \" in *\" --technique t1 \"*) echo 'attempted to zero-initialize type X, which is invalid' >&2; kill -ABRT $$;; esac\nexec '{}' \"$@\"\n",
            env!("CARGO_BIN_EXE_clothbench")
        ),
    )
    .unwrap();
    let mut perms = std::fs::metadata(&wrapper).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o755);
    std::fs::set_permissions(&wrapper, perms).unwrap();
    let opts = clothbench::report::BenchOptions {
        scene: "hang".into(),
        techniques: vec!["cpu".into(), "t1".into(), "cpu".into()],
        sizes: vec![6, 8],
        iters: 4,
        warmup: 2,
        out: out.clone(),
        error_max_side: 8,
        host_max_side: 512,
        map_resolution: None,
        velocity_passes: None,
        row_program: Some(wrapper),
    };
    let rows = clothbench::report::bench(&opts, |_| {}).unwrap();
    assert_eq!(rows.len(), 6, "{rows:?}");
    for r in &rows {
        if r.technique == "t1" {
            let why = r.skipped.as_deref().unwrap_or("");
            assert!(why.contains("signal 6 (SIGABRT)") && why.contains("zero-initialize"), "{r:?}");
            assert!(r.median_ms.is_none());
        } else {
            assert!(r.skipped.is_none() && r.median_ms.is_some_and(|m| m > 0.0), "{r:?}");
            assert_eq!(r.max_dev_vs_cpu_m, Some(0.0), "the reference row, measured in its own process");
            assert_eq!(r.vertices, (r.side * r.side) as usize);
        }
    }
    let (h, written) = csv_rows(&out.join("bench.csv"));
    assert_eq!(written.len(), 6);
    assert_eq!(written.iter().filter(|r| col(&h, r, "skipped").contains("SIGABRT")).count(), 2);
}

/// An override outside its range is refused with the scene file's own
/// check, so with one message wherever it is given: `run` and `bench` (and
/// `accuracy`'s lists), each naming its option, exit 2, nothing written.
#[test]
fn an_override_out_of_range_is_refused_alike_by_every_command() {
    let out = out_dir("overrides");
    let o = out.to_str().unwrap();
    let refused = |args: &[&str]| -> String {
        let st = Command::new(env!("CARGO_BIN_EXE_clothbench")).args(args).output().unwrap();
        assert_eq!(st.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&st.stderr));
        let err = String::from_utf8_lossy(&st.stderr).trim().to_string();
        // The message after the option's name.
        err.split_once(": ").map(|(_, m)| m.to_string()).unwrap_or(err)
    };
    let passes = "expected at most 1000 passes, got 1001";
    assert!(refused(&["run", "hang", "--velocity-passes", "1001"]).ends_with(&format!("--velocity-passes: {passes}")));
    assert!(
        refused(&["bench", "--techniques", "cpu", "--sizes", "8", "--velocity-passes", "1001", "--out", o]).ends_with(&format!("--velocity-passes: {passes}"))
    );
    let dt = "expected a time step in seconds > 0, got -0.001";
    assert!(refused(&["run", "hang", "--dt=-0.001"]).ends_with(&format!("--dt: {dt}")));
    assert!(refused(&["accuracy", "--dts=-0.001", "--out", o]).ends_with(&format!("--dts: {dt}")));
    let maps = "expected a map resolution in 8..=8192 pixels, got 4";
    assert!(refused(&["bench", "--techniques", "cpu", "--sizes", "8", "--map-resolution", "4", "--out", o]).ends_with(&format!("--map-resolution: {maps}")));
    assert!(refused(&["accuracy", "--map-resolutions", "4", "--out", o]).ends_with(&format!("--map-resolutions: {maps}")));
    // The scene file's own check says the same of the same value.
    let dir = out_dir("overrides-scene");
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(common::scene_path("hang")).unwrap().replace("tau = 0.1", "tau = 0.1\nvelocity_passes = 1001");
    std::fs::write(dir.join("bad.toml"), text).unwrap();
    assert!(refused(&["run", dir.join("bad.toml").to_str().unwrap()]).ends_with(&format!("simulation.velocity_passes: {passes}")));
    assert!(!out.join("bench.csv").exists() && !out.join("accuracy.csv").exists(), "nothing written");
}
