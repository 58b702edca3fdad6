//! `clothbench sweep` (issue 35): a sweep file's axes make the job list,
//! every value is checked before any job runs, every job is its own
//! process (a blow-up is its row), results stream into DIR; and `run
//! --set`, which each job uses. The Ray executor runs on a local Ray
//! instance where Ray is installed (CI installs it; CLOTHBENCH_EXPECT_RAY=1
//! makes its absence a failure).
mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A small sheet on a sphere, a few steps: fast jobs.
const SCENE: &str = r#"description = "a small sheet on a sphere"
[simulation]
dt = 0.001
steps = 20
[collision]
method = "exact"
map_resolution = 64
[[cloth]]
grid = [8, 8]
spacing = 0.04
origin = [-0.14, 0.25, 0.14]
u_axis = [1.0, 0.0, 0.0]
v_axis = [0.0, 0.0, -1.0]
mass = 0.1
stretch = 40.0
shear = 10.0
bend = 1.0
damping = 0.003
[body]
kind = "sphere"
radius = 0.2
"#;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("clothbench-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("small.toml"), SCENE).unwrap();
    d
}

fn sweep_file(d: &Path, axes: &str) -> PathBuf {
    let p = d.join("sweep.toml");
    std::fs::write(&p, format!("scenes = [\"small.toml\"]\ncommand = \"run\"\n{axes}")).unwrap();
    p
}

fn clothbench(args: &[&str], env: &[(&str, &str)]) -> (i32, String, String) {
    clothbench_in(None, args, env)
}

fn clothbench_in(cwd: Option<&Path>, args: &[&str], env: &[(&str, &str)]) -> (i32, String, String) {
    let mut c = Command::new(clothbench_bin());
    if let Some(d) = cwd {
        c.current_dir(d);
    }
    c.args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().unwrap();
    (o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stdout).into(), String::from_utf8_lossy(&o.stderr).into())
}

const AXES: &str = "[[axis]]\nfield = \"technique\"\nvalues = [\"cpu\"]\n\n[[axis]]\nfield = \"simulation.dt\"\nvalues = [0.001, 0.0005]\n\n[[axis]]\nfield = \"collision\"\nvalues = [\"exact\", \"rays\"]\n";

#[test]
fn the_plan_is_the_product_of_the_axes_with_each_jobs_effective_settings() {
    let d = dir("plan");
    let spec = sweep_file(&d, AXES);
    let (code, out, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--plan"], &[]);
    assert_eq!(code, 0, "{err}");
    assert!(out.starts_with("4 jobs"), "{out}");
    assert!(out.contains("#1 technique=cpu, simulation.dt=0.001, collision=exact"), "{out}");
    assert!(out.contains("#4 technique=cpu, simulation.dt=0.0005, collision=rays"), "{out}");
    assert!(out.contains("--set simulation.dt=0.0005") && out.contains("simulation.dt = 0.0005 (effective)"), "{out}");
    assert!(!d.join("out").exists());
}

#[test]
fn a_bad_value_is_refused_naming_the_sweep_file_the_axis_and_the_value_and_nothing_runs() {
    let d = dir("bad");
    let out = d.join("out");
    for (axes, wants) in [
        ("[[axis]]\nfield = \"collision.map_resolution\"\nvalues = [64, 0]\n", "axis `collision.map_resolution`"),
        ("[[axis]]\nfield = \"technique\"\nvalues = [\"cpu\", \"t9\"]\n", "axis[0].values[1]"),
        ("[[axis]]\nfield = \"simulation.no_such_field\"\nvalues = [1]\n", "no_such_field"),
        ("[[axis]]\nfield = \"cloth.3.stretch\"\nvalues = [1.0]\n", "past the list's end"),
        ("[[axis]]\nfield = \"size\"\nvalues = [32]\n", "bench axis"),
    ] {
        let spec = sweep_file(&d, axes);
        let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap()], &[]);
        assert_eq!(code, 2, "{axes}: {err}");
        assert!(err.contains("sweep.toml") && err.contains(wants), "{axes}: {err}");
        assert!(!out.exists(), "{axes}: nothing may run or be written");
    }
}

#[test]
fn a_local_sweep_files_a_row_per_job_and_a_blow_up_is_only_its_own_row() {
    let d = dir("local");
    // dt = 0.2 s is far past the springs' stability bound: that job blows up.
    let spec = sweep_file(&d, "record = \"mcap\"\n[[axis]]\nfield = \"simulation.dt\"\nvalues = [0.001, 0.2, 0.0005]\n");
    let out = d.join("out");
    let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap(), "--jobs", "2"], &[]);
    assert_eq!(code, 0, "{err}");
    let (header, rows) = csv_rows(&out.join("results.csv"));
    assert_eq!(rows.len(), 3, "{rows:?}");
    for h in ["simulation.dt", "ms_per_iteration.median", "max_strain", "misses_per_s", "dt", "exit_code", "error"] {
        assert!(header.iter().any(|c| c == h), "no column {h} in {header:?}");
    }
    let by_dt = |dt: &str| rows.iter().find(|r| col(&header, r, "simulation.dt") == dt).unwrap_or_else(|| panic!("no row for dt {dt}"));
    assert_eq!(col(&header, by_dt("0.001"), "exit_code"), "0");
    assert_eq!(col(&header, by_dt("0.0005"), "exit_code"), "0");
    assert_eq!(col(&header, by_dt("0.2"), "exit_code"), "3", "the blow-up's row: {:?}", by_dt("0.2"));
    for r in &rows {
        let id = col(&header, r, "job_id");
        let job: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join(format!("jobs/{id}.json"))).unwrap()).unwrap();
        assert_eq!(job["job_id"], id);
        assert_eq!(
            (job["values"]["simulation.dt"].as_str(), job["exit_code"].as_i64()),
            (Some(col(&header, r, "simulation.dt")), col(&header, r, "exit_code").parse().ok())
        );
        assert!(out.join(format!("jobs/{id}.mcap")).is_file(), "job {id}'s recording");
        assert_eq!(col(&header, r, "tries"), "1", "a blow-up is a result, not tried again: {r:?}");
    }
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("3 jobs, 1 failed") && summary.contains("simulation_dt-vs-strain.svg"), "{summary}");
    assert!(std::fs::read_to_string(out.join("speed-vs-error.svg")).unwrap().contains("Pareto front"));
}

#[test]
fn a_bench_sweep_files_one_bench_row_per_size_and_technique() {
    let d = dir("bench");
    let spec = d.join("bench.toml");
    std::fs::write(&spec, "scenes = [\"drop-sphere\"]\ncommand = \"bench\"\niters = 5\n[[axis]]\nfield = \"size\"\nvalues = [6, 10]\n[[axis]]\nfield = \"simulation.velocity_passes\"\nvalues = [0, 2]\n").unwrap();
    let out = d.join("out");
    let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{err}");
    let (header, rows) = csv_rows(&out.join("results.csv"));
    assert_eq!(rows.len(), 4, "{rows:?}");
    for r in &rows {
        assert_eq!(col(&header, r, "exit_code"), "0", "{r:?}");
        let side: u32 = col(&header, r, "size").parse().unwrap();
        assert_eq!(col(&header, r, "vertices"), (side * side).to_string(), "{r:?}");
        assert!(col(&header, r, "median_ms").parse::<f64>().is_ok_and(|ms| ms > 0.0), "{r:?}");
    }
    assert!(out.join("size-vs-time.svg").is_file() && !out.join("size-vs-misses.svg").exists(), "a bench row has no misses to plot");
    // A bench sweep varies only what bench-row takes.
    std::fs::write(
        &spec,
        "scenes = [\"drop-sphere\"]\ncommand = \"bench\"\n[[axis]]\nfield = \"size\"\nvalues = [6]\n[[axis]]\nfield = \"simulation.dt\"\nvalues = [0.001]\n",
    )
    .unwrap();
    let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--plan"], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bench.toml: axis[1].field") && err.contains("simulation.dt"), "{err}");
}

/// Ctrl-C (SIGINT to the sweep alone) stops the sweep: no job starts after
/// it, the running one is filed, and it exits 130 with fewer rows than jobs.
#[test]
fn an_interrupted_sweep_starts_no_more_jobs_and_keeps_what_finished() {
    let d = dir("stop");
    // Each job records: a job that ran leaves its file, filed or not.
    let spec = sweep_file(
        &d,
        "steps = 100000\nrecord = \"mcap\"\n[[axis]]\nfield = \"simulation.dt\"\nvalues = [0.001, 0.0009, 0.0008, 0.0007, 0.0006, 0.0005, 0.0004, 0.0003]\n",
    );
    let out = d.join("out");
    let mut child = Command::new(clothbench_bin())
        .args(["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap(), "--jobs", "1"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let csv = out.join("results.csv");
    let t0 = std::time::Instant::now();
    while !csv.exists() {
        assert!(t0.elapsed().as_secs() < 120, "no job finished");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let killed = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    let (_, rows) = csv_rows(&csv);
    assert!(!rows.is_empty() && rows.len() < 8, "{} of 8 jobs filed", rows.len());
    let recorded = std::fs::read_dir(out.join("jobs")).unwrap().filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "mcap")).count();
    assert_eq!(recorded, rows.len(), "jobs ran after the interrupt: {recorded} recordings, {} rows", rows.len());
    assert!(out.join("summary.md").is_file());
}

#[test]
fn run_set_changes_the_effective_scene_and_a_bad_setting_names_the_field() {
    let d = dir("set");
    let scene = d.join("small.toml");
    let (code, out, err) = clothbench(&["run", scene.to_str().unwrap(), "--set", "simulation.steps=3", "--set", "cloth.0.grid=[5, 4]", "--json"], &[]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!((v["steps"].as_u64(), v["vertices"].as_u64()), (Some(3), Some(20)), "{v}");
    let (code, _, err) = clothbench(&["run", scene.to_str().unwrap(), "--set", "collision.map_resolution=0"], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("small.toml") && err.contains("map_resolution"), "{err}");
}

/// A Python without Ray (site-packages off): the sweep says how to install it, exit 4.
#[test]
fn a_ray_sweep_without_ray_says_how_to_install_it() {
    let d = dir("noray");
    let spec = sweep_file(&d, "");
    let fake = d.join("python-without-ray");
    std::fs::write(&fake, "#!/bin/sh\nexec python3 -S \"$@\"\n").unwrap();
    std::fs::set_permissions(&fake, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let out = d.join("out");
    let (code, _, err) =
        clothbench(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap(), "--ray", "auto"], &[("CLOTHBENCH_PYTHON", fake.to_str().unwrap())]);
    assert_eq!(code, 4, "{err}");
    assert!(err.contains("pip install") && err.contains("ray"), "{err}");
    assert!(!err.contains("Traceback"), "{err}");
    let (code, _, err) =
        clothbench(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap(), "--ray", "auto"], &[("CLOTHBENCH_PYTHON", "/nonexistent/python3")]);
    assert_eq!(code, 4, "{err}");
    assert!(err.contains("cannot start") && err.contains("pip install"), "{err}");
}

fn has_ray() -> bool {
    Command::new(std::env::var("CLOTHBENCH_PYTHON").unwrap_or("python3".into())).args(["-c", "import ray"]).output().is_ok_and(|o| o.status.success())
}

/// Whether Ray is here for `what`; without it the test says it is skipped,
/// and fails where CLOTHBENCH_EXPECT_RAY=1 (CI, which installs it).
fn ray_here(what: &str) -> bool {
    if has_ray() {
        return true;
    }
    if std::env::var("CLOTHBENCH_EXPECT_RAY").is_ok_and(|v| v == "1") {
        panic!("CLOTHBENCH_EXPECT_RAY=1 but python3 cannot import ray");
    }
    skip(what, "python3 has no ray (pip install 'ray[default]')");
    false
}

#[test]
fn a_ray_sweep_runs_every_job_as_a_task_on_a_local_instance() {
    if !ray_here("the Ray executor") {
        return;
    }
    let d = dir("ray");
    let spec =
        sweep_file(&d, "[[axis]]\nfield = \"collision\"\nvalues = [\"exact\", \"rays\"]\n\n[[axis]]\nfield = \"technique\"\nvalues = [\"cpu\", \"t3\"]\n");
    let out = d.join("out");
    let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap(), "--ray", "auto"], &[]);
    assert_eq!(code, 0, "{err}");
    let (header, rows) = csv_rows(&out.join("results.csv"));
    assert_eq!(rows.len(), 4, "{rows:?}");
    for r in &rows {
        let (technique, exit) = (col(&header, r, "technique"), col(&header, r, "exit_code"));
        match technique {
            "cpu" => assert_eq!(exit, "0", "{r:?}"),
            // No GPU in a CI's Ray: the GPU job is that row's failure, not the sweep's.
            _ => assert!(exit == "0" || col(&header, r, "error").starts_with("not run: the Ray cluster has no GPU"), "{r:?}"),
        }
    }
    assert!(out.join("summary.md").is_file());
    assert_eq!(header.iter().filter(|h| *h == "collision").count(), 1, "an output field named as an axis gets its own column: {header:?}");
    assert!(header.iter().any(|h| h == "result.collision"), "{header:?}");

    // The files shipped by Ray's working_dir (the current directory): the
    // recording is written on the worker and comes back with the result.
    let shipped = d.join("shipped");
    std::fs::create_dir_all(&shipped).unwrap();
    std::fs::write(shipped.join("small.toml"), SCENE).unwrap();
    std::fs::write(shipped.join("sweep.toml"), "scenes = [\"small.toml\"]\ncommand = \"run\"\nrecord = \"mcap\"\n[ray]\nfiles = \"working_dir\"\n").unwrap();
    let (code, _, err) = clothbench_in(Some(&shipped), &["sweep", "sweep.toml", "--out", "out", "--ray", "auto"], &[]);
    assert_eq!(code, 0, "{err}");
    let (header, rows) = csv_rows(&shipped.join("out/results.csv"));
    assert_eq!((rows.len(), col(&header, &rows[0], "exit_code")), (1, "0"), "{rows:?}");
    let id = col(&header, &rows[0], "job_id");
    assert!(shipped.join(format!("out/jobs/{id}.mcap")).metadata().is_ok_and(|m| m.len() > 0), "the recording came back");
}

/// A dress sweep over a folder of patterns (a glob): a job per pattern and
/// body, each `clothbench dress PATTERN --json` with its OBJ in jobs/, the
/// verdict in its row and the table in summary.md. Two skirts, 0.3 s each
/// (too short to come to rest: both rows say so, the sweep still succeeds).
#[test]
fn a_dress_sweep_dresses_every_pattern_a_glob_finds_and_tables_the_verdicts() {
    let d = dir("dress");
    std::fs::create_dir_all(d.join("patterns")).unwrap();
    let shipped = clothbench::scene::scenes_dir().join("garmentcode");
    for f in ["skirt_2_panels.json", "skirt_4_panels.json"] {
        std::fs::copy(shipped.join(f), d.join("patterns").join(f)).unwrap();
    }
    let spec = d.join("dress.toml");
    std::fs::write(&spec, "command = \"dress\"\nmax_time = 0.3\n[[axis]]\nfield = \"pattern\"\nglob = \"patterns/*.json\"\n[[axis]]\nfield = \"body\"\nvalues = [\"mean_female\"]\n").unwrap();
    let (code, plan, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--plan"], &[]);
    assert_eq!(code, 0, "{err}");
    assert!(plan.starts_with("2 jobs") && plan.contains("dress ") && plan.contains("--body mean_female"), "{plan}");
    let out = d.join("out");
    let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{err}");
    let (header, rows) = csv_rows(&out.join("results.csv"));
    assert_eq!(rows.len(), 2, "{rows:?}");
    for r in &rows {
        assert_eq!(col(&header, r, "exit_code"), "6", "not at rest in 0.3 s: {r:?}");
        assert_eq!(col(&header, r, "drape.converged"), "false", "{r:?}");
    }
    for r in &rows {
        let id = col(&header, r, "job_id");
        assert!(out.join(format!("jobs/{id}.obj")).is_file(), "job {id}'s dressed OBJ");
    }
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("## Dressed") && summary.contains("0 of 2 dressed") && summary.contains("pattern=skirt_4_panels"), "{summary}");
    assert!(summary.contains("not at rest by the last step"), "{summary}");
    // A name a dress sweep does not vary is refused; a field of the scene
    // dress makes, by dotted path, is passed down as `dress --set`.
    std::fs::write(&spec, "command = \"dress\"\n[[axis]]\nfield = \"tolerance\"\nvalues = [0.001]\n").unwrap();
    let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--plan"], &[]);
    assert!(code == 2 && err.contains("a dress sweep varies pattern, body, sewing, hold, placement, technique, collision and fields"), "{err}");
    std::fs::write(
        &spec,
        "command = \"dress\"\n[[axis]]\nfield = \"pattern\"\nvalues = [\"patterns/skirt_2_panels.json\"]\n[[axis]]\nfield = \"garment.0.seam_tolerance\"\nvalues = [0.004, 0.01]\n",
    )
    .unwrap();
    let (code, plan, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--plan"], &[]);
    assert!(code == 0 && plan.starts_with("2 jobs") && plan.contains("--set garment.0.seam_tolerance=0.01"), "{plan}{err}");
    // Sewing and hold axes are passed down to each job.
    std::fs::write(&spec, "command = \"dress\"\n[[axis]]\nfield = \"pattern\"\nvalues = [\"patterns/skirt_2_panels.json\"]\n[[axis]]\nfield = \"sewing\"\nvalues = [\"forces\", \"collapse\"]\n[[axis]]\nfield = \"hold\"\nvalues = [\"none\", \"garmentcode\"]\n").unwrap();
    let (code, plan, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--plan"], &[]);
    assert!(code == 0 && plan.starts_with("4 jobs") && plan.contains("--sewing collapse") && plan.contains("--hold garmentcode"), "{plan}{err}");
    std::fs::write(
        &spec,
        "command = \"dress\"\n[[axis]]\nfield = \"pattern\"\nvalues = [\"patterns/skirt_2_panels.json\"]\n[[axis]]\nfield = \"hold\"\nvalues = [\"waist\"]\n",
    )
    .unwrap();
    let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--plan"], &[]);
    assert!(code == 2 && err.contains("expected none or garmentcode"), "{err}");
}

/// Every shipped sweep file (sweeps/) is valid as it is: its plan lists its
/// jobs, every value checked, nothing run.
#[test]
fn every_shipped_sweep_file_plans() {
    let dir = clothbench::scene::project_root().join("sweeps");
    let files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml") && !p.file_name().unwrap().to_string_lossy().starts_with('.'))
        .collect();
    assert!(files.len() >= 4, "{files:?}");
    for f in &files {
        let (code, out, err) = clothbench(&["sweep", f.to_str().unwrap(), "--plan"], &[]);
        assert_eq!(code, 0, "{}: {err}", f.display());
        assert!(out.contains(" jobs ("), "{}: {out}", f.display());
    }
}

// ---- Resume, retries and time limits (issue 47) ----

/// The rows of DIR/results.csv, once it holds at least `n`.
fn wait_for_rows(csv: &Path, n: usize, limit_s: u64) {
    let t0 = std::time::Instant::now();
    loop {
        let rows = std::fs::read_to_string(csv).map_or(0, |t| t.lines().count().saturating_sub(1));
        if rows >= n {
            return;
        }
        assert!(t0.elapsed().as_secs() < limit_s, "fewer than {n} rows after {limit_s} s");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// Each row's job_id and wall_s.
fn ids_and_walls(csv: &Path) -> Vec<(String, String)> {
    let (header, rows) = csv_rows(csv);
    rows.iter().map(|r| (col(&header, r, "job_id").to_string(), col(&header, r, "wall_s").to_string())).collect()
}

/// Eight jobs of about 0.8 s each, one at a time.
const EIGHT: &str = "steps = 100000\n[[axis]]\nfield = \"simulation.dt\"\nvalues = [0.001, 0.0009, 0.0008, 0.0007, 0.0006, 0.0005, 0.0004, 0.0003]\n";

/// Guards a sweep that redid finished jobs: stopped after 3 of 8 (by the
/// user's Ctrl-C, and by a driver killed outright), the rerun into the same
/// folder runs exactly the others, and every job has one row.
#[test]
fn a_sweep_stopped_after_three_of_eight_jobs_reruns_exactly_the_other_five() {
    for signal in ["-INT", "-KILL"] {
        let d = dir(&format!("resume{signal}"));
        let spec = sweep_file(&d, EIGHT);
        let out = d.join("out");
        let csv = out.join("results.csv");
        let mut child = Command::new(clothbench_bin())
            .args(["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap(), "--jobs", "1"])
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        wait_for_rows(&csv, 3, 120);
        assert!(Command::new("kill").args([signal, &child.id().to_string()]).status().unwrap().success());
        child.wait().unwrap();
        // A killed driver leaves its running job orphaned: let it end before the rerun counts.
        std::thread::sleep(std::time::Duration::from_millis(1500));
        let first = ids_and_walls(&csv);
        assert!((3..8).contains(&first.len()), "{signal}: {} rows", first.len());
        let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap(), "--jobs", "1"], &[]);
        assert_eq!(code, 0, "{err}");
        let (kept, ran) = (first.len(), 8 - first.len());
        assert!(err.contains(&format!("{kept} already have a row")) && err.contains(&format!("running {ran}")), "{signal}: {err}");
        let all = ids_and_walls(&csv);
        assert_eq!(all.len(), 8, "{signal}: {all:?}");
        let unique: std::collections::BTreeSet<_> = all.iter().map(|(id, _)| id).collect();
        assert_eq!(unique.len(), 8, "{signal}: a job ran twice: {all:?}");
        for row in &first {
            assert!(all.contains(row), "{signal}: the first run's row {row:?} was redone or lost");
        }
        // A third run has nothing to do.
        let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap()], &[]);
        assert!(code == 0 && err.contains("8 already have a row") && err.contains("running 0"), "{err}");
        assert_eq!(ids_and_walls(&csv), all);
    }
}

/// A job's identity is what decides its result: one changed axis value
/// reruns only its jobs (the old rows dropped), a changed base scene reruns all.
#[test]
fn a_rerun_after_changing_one_value_runs_only_the_jobs_it_changes() {
    let d = dir("changed");
    let axes =
        |dt: &str| format!("[[axis]]\nfield = \"simulation.dt\"\nvalues = [0.001, {dt}]\n\n[[axis]]\nfield = \"collision\"\nvalues = [\"exact\", \"rays\"]\n");
    let spec = sweep_file(&d, &axes("0.0005"));
    let out = d.join("out");
    let run = || {
        let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap()], &[]);
        assert_eq!(code, 0, "{err}");
        (err, ids_and_walls(&out.join("results.csv")))
    };
    let (_, first) = run();
    assert_eq!(first.len(), 4);
    sweep_file(&d, &axes("0.0004"));
    let (err, second) = run();
    assert!(err.contains("2 already have a row") && err.contains("running 2") && err.contains("2 rows of jobs no longer planned dropped"), "{err}");
    assert_eq!(second.len(), 4);
    assert_eq!(second.iter().filter(|r| first.contains(r)).count(), 2, "the dt = 0.001 jobs kept: {first:?} {second:?}");
    // The base scene changed: every job is new.
    let scene = std::fs::read_to_string(d.join("small.toml")).unwrap().replace("damping = 0.003", "damping = 0.004");
    std::fs::write(d.join("small.toml"), scene).unwrap();
    let (err, third) = run();
    assert!(err.contains("0 already have a row") && err.contains("running 4"), "{err}");
    assert!(third.iter().all(|r| !second.contains(r)), "{second:?} {third:?}");
}

/// A file the scene reads (an OBJ body) is part of what decides a job's
/// result: changed beside an unchanged scene, the job runs again.
#[test]
fn a_rerun_after_changing_a_file_the_scene_reads_runs_its_job_again() {
    let d = dir("input-file");
    let mesh = clothbench::geometry::TriMesh::cuboid(glam::DVec3::splat(-0.2), glam::DVec3::splat(0.2));
    std::fs::write(d.join("box.obj"), common::obj_text(&mesh)).unwrap();
    let scene = SCENE.split("[body]").next().unwrap().to_string() + "[body]\nkind = \"obj\"\npath = \"box.obj\"\n";
    std::fs::write(d.join("small.toml"), scene).unwrap();
    let spec = sweep_file(&d, "");
    let out = d.join("out");
    let run = || {
        let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap()], &[]);
        assert_eq!(code, 0, "{err}");
        err
    };
    run();
    assert!(run().contains("1 already have a row"), "the unchanged job is skipped");
    let bigger = clothbench::geometry::TriMesh::cuboid(glam::DVec3::splat(-0.21), glam::DVec3::splat(0.21));
    std::fs::write(d.join("box.obj"), common::obj_text(&bigger)).unwrap();
    let err = run();
    assert!(err.contains("0 already have a row") && err.contains("running 1"), "{err}");
}

/// The pids of processes whose command line holds `marker`.
fn pids_with(marker: &str) -> Vec<String> {
    let o = Command::new("pgrep").args(["-f", marker]).output().unwrap();
    String::from_utf8_lossy(&o.stdout).lines().map(str::to_string).collect()
}

/// A job's process killed from outside (SIGKILL) is no result: it is tried
/// again and the sweep completes, the killed try in the row's record.
#[test]
fn a_job_killed_mid_run_is_tried_again_and_the_sweep_completes() {
    let d = dir("killed");
    // Its own scene name, to find its process by.
    std::fs::copy(d.join("small.toml"), d.join("killed-marker.toml")).unwrap();
    let spec = d.join("sweep.toml");
    std::fs::write(&spec, "scenes = [\"killed-marker.toml\"]\ncommand = \"run\"\nsteps = 300000\nretries = 2\n").unwrap();
    let out = d.join("out");
    let child = Command::new(clothbench_bin())
        .args(["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let marker = format!("run {}", d.join("killed-marker.toml").canonicalize().unwrap().display());
    let t0 = std::time::Instant::now();
    let job = loop {
        if let Some(p) = pids_with(&marker).into_iter().next() {
            break p;
        }
        assert!(t0.elapsed().as_secs() < 60, "the job never started");
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(Command::new("kill").args(["-KILL", &job]).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let (header, rows) = csv_rows(&out.join("results.csv"));
    assert_eq!(rows.len(), 1);
    assert_eq!((col(&header, &rows[0], "exit_code"), col(&header, &rows[0], "tries")), ("0", "2"), "{rows:?}");
    let id = col(&header, &rows[0], "job_id");
    let record: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join(format!("jobs/{id}.json"))).unwrap()).unwrap();
    assert_eq!(record["earlier_tries"][0]["signal"], 9, "{record}");
}

/// A job past `timeout_s` is ended, and its row says so (not tried again).
#[test]
fn a_job_past_its_time_limit_is_ended_and_its_row_says_so() {
    let d = dir("timeout");
    let spec = sweep_file(&d, "steps = 100000000\ntimeout_s = 0.5\n");
    let out = d.join("out");
    let t0 = std::time::Instant::now();
    let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{err}");
    assert!(t0.elapsed().as_secs() < 30, "the job was not ended at its limit");
    let (header, rows) = csv_rows(&out.join("results.csv"));
    let r = &rows[0];
    assert_eq!((col(&header, r, "timed_out"), col(&header, r, "exit_code"), col(&header, r, "tries")), ("true", "", "1"), "{r:?}");
    assert!(col(&header, r, "error").contains("timed out"), "{r:?}");
    // Limits that are no limits are refused, naming the field.
    for (bad, field) in [("timeout_s = -1.0\n", "timeout_s"), ("retries = 1000\n", "retries")] {
        let spec = sweep_file(&d, bad);
        let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--plan"], &[]);
        assert!(code == 2 && err.contains(&format!("sweep.toml: {field}")), "{err}");
    }
}

/// On Ray, a node lost mid-task (a `ray.cluster_utils.Cluster` of two
/// worker nodes, one removed while both run a job) loses no job: Ray runs
/// the lost task again, and every job has exactly one row.
#[test]
fn a_ray_sweep_that_loses_a_node_mid_task_loses_no_job() {
    if !ray_here("the Ray node-loss sweep") {
        return;
    }
    let d = dir("nodeloss");
    std::fs::copy(d.join("small.toml"), d.join("node-loss-marker.toml")).unwrap();
    let spec = d.join("sweep.toml");
    std::fs::write(
        &spec,
        "scenes = [\"node-loss-marker.toml\"]\ncommand = \"run\"\nsteps = 250000\n[[axis]]\nfield = \"simulation.dt\"\nvalues = [0.001, 0.0009, 0.0008, 0.0007, 0.0006, 0.0005]\n",
    )
    .unwrap();
    let out = d.join("out");
    let marker = format!("run {}", d.join("node-loss-marker.toml").canonicalize().unwrap().display());
    let script = clothbench::scene::project_root().join("tests/tools/ray_node_loss.py");
    let python = std::env::var("CLOTHBENCH_PYTHON").unwrap_or("python3".into());
    let o = Command::new(python).args([script.to_str().unwrap(), &clothbench_bin(), spec.to_str().unwrap(), out.to_str().unwrap(), &marker]).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let report: serde_json::Value =
        serde_json::from_str(stdout.lines().last().unwrap_or("")).unwrap_or_else(|_| panic!("{stdout}\n{}", String::from_utf8_lossy(&o.stderr)));
    assert_eq!(report["exit_code"], 0, "{report}");
    assert!(report["running_at_removal"].as_u64() >= Some(2), "both nodes were not busy when one was removed: {report}");
    let (header, rows) = csv_rows(&out.join("results.csv"));
    assert_eq!(rows.len(), 6, "{rows:?}");
    let unique: std::collections::BTreeSet<_> = rows.iter().map(|r| col(&header, r, "job_id")).collect();
    assert_eq!(unique.len(), 6, "{rows:?}");
    assert!(rows.iter().all(|r| col(&header, r, "exit_code") == "0"), "{rows:?}");
}

/// Issue 49: Ray gives each GPU job one of the GPU resources a local
/// instance declares (`[ray] gpus = 2`: fake cards on a host with none), one
/// job at a time per resource. Each t1 job (lavapipe here) names in its
/// summary the CUDA_VISIBLE_DEVICES Ray gave it; both resources are used,
/// and no two jobs given the same one ran at once.
#[test]
fn a_ray_sweep_runs_one_gpu_job_per_declared_gpu_at_a_time() {
    if !ray_here("Ray's placement of GPU jobs") {
        return;
    }
    let d = dir("ray-gpus");
    // 6 jobs of 200 steps each (a few tenths of a second on lavapipe), so they overlap.
    let spec = sweep_file(
        &d,
        "[ray]\ngpus = 2\n\n[[axis]]\nfield = \"technique\"\nvalues = [\"t1\"]\n\n[[axis]]\nfield = \"simulation.steps\"\nvalues = [200, 201, 202, 203, 204, 205]\n",
    );
    let out = d.join("out");
    let (code, _, err) = clothbench(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap(), "--ray", "auto"], &[("WGPU_BACKEND", "vulkan")]);
    assert_eq!(code, 0, "{err}");
    let (header, rows) = csv_rows(&out.join("results.csv"));
    assert_eq!(rows.len(), 6, "{rows:?}");
    if rows.iter().all(|r| col(&header, r, "exit_code") == "4") {
        skip("Ray's placement of GPU jobs", format!("t1 is unavailable here: {}", col(&header, &rows[0], "error")));
        return;
    }
    let mut spans: Vec<(String, f64, f64)> = Vec::new();
    for r in &rows {
        assert_eq!(col(&header, r, "exit_code"), "0", "{r:?}");
        let given = col(&header, r, "card.cuda_visible_devices").to_string();
        assert!(given == "0" || given == "1", "each job is given one of the two GPUs: {given:?} in {r:?}");
        let start: f64 = col(&header, r, "started_unix_s").parse().unwrap();
        let wall: f64 = col(&header, r, "wall_s").parse().unwrap();
        spans.push((given, start, start + wall));
    }
    assert!(spans.iter().any(|s| s.0 == "0") && spans.iter().any(|s| s.0 == "1"), "both GPUs used: {spans:?}");
    for (k, a) in spans.iter().enumerate() {
        for b in &spans[k + 1..] {
            // wall_s is measured around the process; 1 ms of slack for the two clocks' rounding.
            let overlap = a.1.max(b.1) < a.2.min(b.2) - 1e-3;
            assert!(!(a.0 == b.0 && overlap), "two jobs ran at once on GPU {}: {a:?} and {b:?}", a.0);
        }
    }
}
