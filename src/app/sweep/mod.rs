//! `clothbench sweep`: many runs over scenes × techniques × parameters,
//! each job its own `clothbench` process (a crash or blow-up is that job's
//! row), locally by default or as Ray tasks on a cluster.
//!
//! spec: the sweep file and its checks; jobs: the product of its axes;
//! local and ray: the executors; results: what DIR holds.

pub mod identity;
pub mod jobs;
pub mod local;
pub mod ray;
pub mod results;
pub mod spec;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

pub use jobs::Job;
pub use results::{JobResult, Results};
pub use spec::Sweep;

#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A bad sweep file: the file, the field (axis) and what was expected.
    #[error("{file}: {field}: {message}")]
    Invalid { file: String, field: String, message: String },
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    /// What the executor needs is not here (Python, Ray), with how to get it.
    #[error("{0}")]
    Unavailable(String),
}

impl SweepError {
    pub fn invalid(file: &Path, field: &str, message: impl Into<String>) -> Self {
        SweepError::Invalid { file: file.display().to_string(), field: field.into(), message: message.into() }
    }
    pub fn io(path: &Path, message: impl Into<String>) -> Self {
        SweepError::Io { path: path.display().to_string(), message: message.into() }
    }
}

/// Where the jobs run.
pub enum Executor<'a> {
    /// This machine: `cpu_workers` CPU jobs at once, one job per GPU.
    Local { cpu_workers: usize },
    /// A Ray cluster (`auto`: a local instance).
    Ray { address: &'a str },
}

/// What `--plan` prints: the job count and the first jobs, each with its
/// command line and the effective values of the fields it sets.
pub fn describe_plan(sweep: &Sweep, first: usize) -> String {
    let jobs = jobs::jobs(sweep);
    let mut s = format!(
        "{} jobs ({} each)\n",
        jobs.len(),
        match sweep.command {
            spec::SweepCommand::Run => "a run",
            spec::SweepCommand::Bench => "a bench row",
            spec::SweepCommand::Dress => "a pattern dressed to rest",
        }
    );
    for j in jobs.iter().take(first) {
        s += &format!("#{} {}\n  clothbench {}\n", j.index + 1, j.label(), j.args(None).join(" "));
        if let Ok(scene) = j.effective_scene() {
            let doc: Option<toml::Value> = toml::from_str(&scene.text).ok();
            for set in &j.settings {
                let got = doc.as_ref().and_then(|d| set.path.split('.').try_fold(d, |v, k| k.parse::<usize>().map_or_else(|_| v.get(k), |i| v.get(i))));
                s += &format!("  {} = {} (effective)\n", set.path, got.map_or("?".into(), |v| v.to_string()));
            }
        }
    }
    if jobs.len() > first {
        s += &format!("... and {} more\n", jobs.len() - first);
    }
    s
}

/// Opens `out` for `sweep` run by `binary`: each job's identity, and the
/// rows an earlier run of the same jobs left there (`Results::resumed`).
pub fn open(sweep: &Sweep, binary: &Path, out: &Path) -> Result<Results, SweepError> {
    let list = jobs::jobs(sweep);
    let mut identities = identity::Identities::new(identity::BinaryVersion::of(binary)?);
    let ids = list.iter().map(|j| identities.job_id(j)).collect();
    Results::create(out, &list, ids)
}

/// Runs every job of `sweep` without a row in `results` with `binary`,
/// filing each as it finishes; `progress(done, failed, total)` after each
/// (rows already there counted). `stop`: set by the user's interrupt (no
/// job starts after it; the finished jobs stay filed).
pub fn run(
    sweep: &Sweep,
    mut results: Results,
    binary: &Path,
    executor: Executor<'_>,
    stop: Arc<AtomicBool>,
    mut progress: impl FnMut(usize, usize, usize),
) -> Result<Results, SweepError> {
    // The jobs `open` planned (and identified): not planned a second time.
    let todo: Vec<(Job, Option<PathBuf>)> =
        results.planned().iter().filter(|j| !results.has_row(j.index)).map(|j| (j.clone(), results.recording_path(j))).collect();
    let total = results.planned().len();
    let (mut done, mut failed) = (results.resumed, results.finished().filter(|r| r.failed()).count());
    let mut error = None;
    let out = results.dir().to_path_buf();
    let policy = local::Policy { retries: sweep.retries, timeout_s: sweep.timeout_s, stop: stop.clone() };
    let mut file = |r: JobResult| {
        done += 1;
        failed += r.failed() as usize;
        if let Err(e) = results.add(r) {
            error = Some(e);
            return false;
        }
        progress(done, failed, total);
        !stop.load(Ordering::Relaxed)
    };
    match executor {
        Executor::Local { cpu_workers } => local::run(binary, todo, cpu_workers, &policy, &mut file),
        Executor::Ray { address } => ray::run(
            binary,
            todo,
            ray::RayTarget { address, files: sweep.ray.files, retries: sweep.retries, timeout_s: sweep.timeout_s, gpus: sweep.ray.gpus },
            &out,
            &mut file,
        )?,
    }
    if let Some(e) = error {
        return Err(e);
    }
    results.summarize()?;
    Ok(results)
}
