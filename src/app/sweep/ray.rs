//! The Ray executor: clothbench writes the job list, starts the shipped
//! Python driver (scripts/ray_sweep.py, built in), and files each result
//! the driver streams back; workers never write the output directory.

use super::jobs::Job;
use super::results::JobResult;
use super::spec::RayFiles;
use super::SweepError;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const DRIVER: &str = include_str!("../../../scripts/ray_sweep.py");
/// The driver's exit when its Python has no Ray.
const NO_RAY: i32 = 3;
const INSTALL: &str = "install it with `python3 -m pip install 'ray[default]'` (or name another Python with CLOTHBENCH_PYTHON)";

/// Where the Ray cluster is: `auto` (a local instance) or HOST:PORT.
pub struct RayTarget<'a> {
    pub address: &'a str,
    pub files: RayFiles,
    /// Tries after the first (Ray's task retries for a lost worker; the
    /// driver's own for a process killed or ending with a retried exit code).
    pub retries: u32,
    pub timeout_s: Option<f64>,
    /// `[ray] gpus`: GPU resources a local instance declares.
    pub gpus: Option<u32>,
}

/// The Python that runs the driver: CLOTHBENCH_PYTHON, else python3.
fn python() -> String {
    std::env::var("CLOTHBENCH_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Paths as the workers see them: as they are on a shared file system,
/// relative to the shipped working directory otherwise.
struct WorkerPaths {
    root: PathBuf,
    relative: bool,
}

impl WorkerPaths {
    fn of(&self, p: &Path) -> Result<String, SweepError> {
        if !self.relative {
            return Ok(p.display().to_string());
        }
        p.strip_prefix(&self.root).map(|r| r.display().to_string()).map_err(|_| SweepError::Invalid {
            file: "--ray".into(),
            field: "ray.files".into(),
            message: format!(
                "{} is outside the working directory {} that Ray ships (run from a directory that holds it, or use files = \"shared\")",
                p.display(),
                self.root.display()
            ),
        })
    }
}

/// Each job as the driver takes it: its command line on a worker, whether
/// it needs a GPU, its environment and where its recording goes.
fn job_list(binary: &Path, jobs: &[(Job, Option<PathBuf>)], paths: &WorkerPaths) -> Result<Vec<serde_json::Value>, SweepError> {
    let mut list = Vec::new();
    for (job, record) in jobs {
        let mut argv = vec![paths.of(binary)?];
        let mut job = job.clone();
        job.scene = PathBuf::from(paths.of(&job.scene)?);
        // A shipped job records in its own working directory and sends the file back.
        let record_at = record.as_ref().map(|r| if paths.relative { PathBuf::from(r.file_name().unwrap_or_default()) } else { r.clone() });
        argv.extend(job.args(record_at.as_deref()));
        let threads = if job.on_gpu() { vec![] } else { vec![("RAYON_NUM_THREADS", "1")] };
        list.push(serde_json::json!({
            "index": job.index,
            "technique": job.technique,
            "argv": argv,
            "gpu": job.on_gpu(),
            "env": threads.into_iter().collect::<std::collections::BTreeMap<_, _>>(),
            "record": record_at.map(|r| r.display().to_string()),
            "return_recording": paths.relative,
        }));
    }
    Ok(list)
}

/// One line the driver printed as a job's result; a recording that came
/// back with it is written to `records`' path for the job.
fn result_of(v: &serde_json::Value, records: &std::collections::HashMap<usize, PathBuf>) -> Result<JobResult, SweepError> {
    let index = v["index"].as_u64().unwrap_or(u64::MAX) as usize;
    if let (Some(b64), Some(path)) = (v["recording_b64"].as_str(), records.get(&index)) {
        use base64::Engine as _;
        if let Ok(bytes) = base64::engine::general_purpose::STANDARD.decode(b64) {
            std::fs::write(path, bytes).map_err(|e| SweepError::io(path, e.to_string()))?;
        }
    }
    let stderr = v["stderr"].as_str().unwrap_or("");
    if v["not_run"].as_bool() == Some(true) {
        return Ok(JobResult::not_run(index, format!("not run: {}", stderr.trim())));
    }
    let int = |k: &str| v[k].as_i64().map(|c| c as i32);
    let mut r = JobResult::of_process(index, int("exit_code"), int("signal"), v["stdout"].as_str().unwrap_or(""), stderr, v["wall_s"].as_f64().unwrap_or(0.0));
    if v["timed_out"].as_bool() == Some(true) {
        r = r.timed_out(v["timeout_s"].as_f64().unwrap_or_default());
    }
    r.earlier_tries = serde_json::from_value(v["earlier_tries"].clone()).unwrap_or_default();
    r.started_unix_s = v["started_unix_s"].as_f64();
    Ok(r)
}

/// Runs `jobs` as Ray tasks; each result goes to `done` as the driver reports it.
pub fn run(
    binary: &Path,
    jobs: Vec<(Job, Option<PathBuf>)>,
    target: RayTarget<'_>,
    out: &Path,
    mut done: impl FnMut(JobResult) -> bool,
) -> Result<(), SweepError> {
    let root = std::env::current_dir().and_then(std::fs::canonicalize).map_err(|e| SweepError::io(Path::new("."), e.to_string()))?;
    let out = &std::fs::canonicalize(out).unwrap_or_else(|_| out.to_path_buf());
    let shipped = target.files == RayFiles::WorkingDir;
    // Shipped with the working directory, the binary and every path are relative to it.
    let binary = if shipped { stage_binary(binary, &root)? } else { binary.to_path_buf() };
    let paths = WorkerPaths { root: root.clone(), relative: shipped };
    let out_rel = out.strip_prefix(&root).map(|p| format!("{}/", p.display())).unwrap_or_default();
    let spec = serde_json::json!({
        "address": target.address,
        "files": if shipped { "working_dir" } else { "shared" },
        "root": root.display().to_string(),
        "excludes": ["target/", ".git/", out_rel],
        "num_cpus": std::thread::available_parallelism().map_or(1, |n| n.get()),
        "num_gpus": target.gpus,
        "retries": target.retries,
        "retried_exit_codes": super::results::RETRIED_EXIT_CODES,
        "timeout_s": target.timeout_s,
        "jobs": job_list(&binary, &jobs, &paths)?,
    });
    let job_file = out.join("ray-jobs.json");
    let driver = out.join("ray_sweep.py");
    for (path, text) in [(&job_file, serde_json::to_string_pretty(&spec).expect("json")), (&driver, DRIVER.to_string())] {
        std::fs::write(path, text).map_err(|e| SweepError::io(path, e.to_string()))?;
    }
    let records = jobs.iter().filter_map(|(j, r)| Some((j.index, r.clone()?))).collect();
    let py = python();
    let mut child = Command::new(&py)
        .arg(&driver)
        .arg(&job_file)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| SweepError::Unavailable(format!("--ray needs Python 3 with Ray: cannot start `{py}` ({e}); {INSTALL}")))?;
    let stderr = child.stderr.take().expect("piped");
    let errors = std::thread::spawn(move || std::io::read_to_string(stderr).unwrap_or_default());
    for line in std::io::BufReader::new(child.stdout.take().expect("piped")).lines() {
        let Ok(line) = line else { break };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) else { continue };
        if !done(result_of(&v, &records)?) {
            let _ = child.kill();
            break;
        }
    }
    let status = child.wait().map_err(|e| SweepError::io(&driver, e.to_string()))?;
    driver_outcome(status, &errors.join().unwrap_or_default(), &py, &driver)
}

/// How the driver ended: Ray missing (exit 4, how to install it), or its last error line.
fn driver_outcome(status: std::process::ExitStatus, stderr: &str, py: &str, driver: &Path) -> Result<(), SweepError> {
    match status.code() {
        Some(0) => Ok(()),
        Some(NO_RAY) => Err(SweepError::Unavailable(format!("--ray needs Ray: {}; {INSTALL}", stderr.trim()))),
        _ => Err(SweepError::Unavailable(format!(
            "the Ray driver ({py} {}) ended with {status}: {}",
            driver.display(),
            stderr.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").trim()
        ))),
    }
}

/// The binary copied into the working directory Ray ships to the workers.
fn stage_binary(binary: &Path, root: &Path) -> Result<PathBuf, SweepError> {
    let dir = root.join(".clothbench-sweep");
    std::fs::create_dir_all(&dir).map_err(|e| SweepError::io(&dir, e.to_string()))?;
    let to = dir.join("clothbench");
    std::fs::copy(binary, &to).map_err(|e| SweepError::io(&to, format!("cannot copy the binary for Ray's working_dir: {e}")))?;
    Ok(to)
}
