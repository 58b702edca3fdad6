//! The local executor: a pool of processes, sized to the cores for CPU
//! jobs, and one job at a time per GPU for GPU techniques (each pinned to
//! its card by CUDA_VISIBLE_DEVICES and the wgpu adapter index).

use super::jobs::Job;
use super::results::{with_retries, JobResult};
use std::collections::VecDeque;
use std::os::unix::process::ExitStatusExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

/// How many GPUs this machine has (`nvidia-smi -L`, narrowed by
/// CUDA_VISIBLE_DEVICES); at least 1, so GPU jobs run (and, without a
/// GPU, each fails alone as unavailable).
pub fn gpu_count() -> usize {
    if let Ok(v) = std::env::var("CUDA_VISIBLE_DEVICES") {
        return v.split(',').filter(|s| !s.trim().is_empty()).count().max(1);
    }
    Command::new("nvidia-smi")
        .arg("-L")
        .output()
        .ok()
        .map_or(1, |o| String::from_utf8_lossy(&o.stdout).lines().filter(|l| l.starts_with("GPU ")).count().max(1))
}

/// How each job is run: its time limit, its retries, and the sweep's stop flag.
#[derive(Clone)]
pub struct Policy {
    pub retries: u32,
    pub timeout_s: Option<f64>,
    /// Set by the user's interrupt.
    pub stop: Arc<AtomicBool>,
}

impl Policy {
    fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// Runs one job to a result, trying again what was not one; `None`: the
/// user's interrupt ended it (no row: a rerun runs it).
pub fn run_job(binary: &Path, job: &Job, record_to: Option<&Path>, env: &[(String, String)], policy: &Policy) -> Option<JobResult> {
    with_retries(policy.retries, || policy.stopping(), || run_once(binary, job, record_to, env, policy.timeout_s))
}

/// One try: the job's process to its end, or to the time limit.
fn run_once(binary: &Path, job: &Job, record_to: Option<&Path>, env: &[(String, String)], timeout_s: Option<f64>) -> JobResult {
    let t0 = Instant::now();
    let mut cmd = Command::new(binary);
    // Piped, a job's stderr is no terminal: it draws no progress bar.
    cmd.args(job.args(record_to)).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    for (k, v) in env {
        cmd.env(k, v);
    }
    let mut child = match cmd.spawn() {
        Ok(c) => c,
        Err(e) => return JobResult::not_run(job.index, format!("cannot start {}: {e}", binary.display())),
    };
    // Both pipes drained beside the wait, so a chatty job never blocks on a full pipe.
    let drain = |p: Option<Box<dyn std::io::Read + Send>>| std::thread::spawn(move || p.map(std::io::read_to_string).and_then(Result::ok).unwrap_or_default());
    let out = drain(child.stdout.take().map(|p| Box::new(p) as _));
    let err = drain(child.stderr.take().map(|p| Box::new(p) as _));
    let deadline = timeout_s.map(|t| t0 + Duration::from_secs_f64(t));
    let mut timed_out = false;
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break Ok(s),
            Ok(None) if deadline.is_some_and(|d| Instant::now() >= d) => {
                timed_out = true;
                let _ = child.kill();
                break child.wait();
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => break Err(e),
        }
    };
    let (stdout, stderr) = (out.join().unwrap_or_default(), err.join().unwrap_or_default());
    let wall_s = t0.elapsed().as_secs_f64();
    match status {
        Ok(s) => {
            let r = JobResult::of_process(job.index, s.code(), s.signal(), &stdout, &stderr, wall_s);
            if timed_out {
                r.timed_out(timeout_s.unwrap_or_default())
            } else {
                r
            }
        }
        Err(e) => JobResult::not_run(job.index, format!("cannot wait for {}: {e}", binary.display())),
    }
}

/// Runs `jobs` with `cpu_workers` CPU jobs and one job per GPU at once;
/// each result goes to `done` as it finishes (in the calling thread); once
/// `done` says stop, no further job starts.
pub fn run(binary: &Path, jobs: Vec<(Job, Option<PathBuf>)>, cpu_workers: usize, policy: &Policy, mut done: impl FnMut(JobResult) -> bool) {
    let (gpu, cpu): (Vec<_>, Vec<_>) = jobs.into_iter().partition(|(j, _)| j.on_gpu());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let cpu_workers = cpu_workers.clamp(1, cpu.len().max(1));
    // Each CPU job gets its share of the cores for its own threads.
    let threads = (cores / cpu_workers).max(1).to_string();
    let (tx, rx) = mpsc::channel();
    let mut handles = Vec::new();
    let mut queues = Vec::new();
    let mut pool = |queue: Vec<(Job, Option<PathBuf>)>, workers: Vec<Vec<(String, String)>>| {
        let queue = Arc::new(Mutex::new(VecDeque::from(queue)));
        queues.push(queue.clone());
        for env in workers {
            let (queue, tx, binary, policy) = (queue.clone(), tx.clone(), binary.to_path_buf(), policy.clone());
            handles.push(std::thread::spawn(move || loop {
                if policy.stopping() {
                    break; // the user's interrupt: no job starts after it
                }
                let Some((job, record)) = queue.lock().unwrap().pop_front() else { break };
                let Some(result) = run_job(&binary, &job, record.as_deref(), &env, &policy) else { continue };
                if tx.send(result).is_err() {
                    break;
                }
            }));
        }
    };
    pool(cpu, vec![vec![("RAYON_NUM_THREADS".to_string(), threads)]; cpu_workers]);
    let gpus = if gpu.is_empty() { 0 } else { gpu_count() };
    pool(gpu, (0..gpus).map(|k| vec![("CUDA_VISIBLE_DEVICES".to_string(), k.to_string()), ("CLOTHBENCH_ADAPTER".to_string(), k.to_string())]).collect());
    drop(tx);
    for r in rx {
        if !done(r) {
            // Stopped: no job starts after this; the running ones finish and are filed.
            for q in &queues {
                q.lock().unwrap().clear();
            }
        }
    }
    for h in handles {
        let _ = h.join();
    }
}
