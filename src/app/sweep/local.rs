//! The local executor: a pool of processes, sized to the cores for CPU
//! jobs, and one job at a time per GPU for GPU techniques (each pinned to
//! its card: src/backends/gpu/card.rs matches its wgpu adapter to its CUDA device).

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
    if let Some(v) = visible_devices() {
        return v.len().max(1);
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
    let started_unix_s = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64());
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
            let mut r = JobResult::of_process(job.index, s.code(), s.signal(), &stdout, &stderr, wall_s);
            r.started_unix_s = Some(started_unix_s);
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
    let (cuda, visible) = (crate::gpu::card::cuda_cards().is_some(), visible_devices());
    pool(gpu, (0..gpus).map(|k| card_env(k, cuda, visible.as_deref())).collect());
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

/// What pins a GPU job to card `k`: `CUDA_VISIBLE_DEVICES` where there is
/// a CUDA driver (the job's card 0, its wgpu adapter matched to it; under
/// the sweep's own CUDA_VISIBLE_DEVICES, its k-th entry), else
/// `CLOTHBENCH_GPU=k` (the k-th adapter in PCI order).
fn card_env(k: usize, cuda: bool, visible: Option<&[String]>) -> Vec<(String, String)> {
    if cuda {
        let card = visible.and_then(|v| v.get(k).cloned()).unwrap_or_else(|| k.to_string());
        return vec![("CUDA_VISIBLE_DEVICES".into(), card)];
    }
    vec![("CLOTHBENCH_GPU".into(), k.to_string())]
}

/// The sweep's own CUDA_VISIBLE_DEVICES, entry by entry.
fn visible_devices() -> Option<Vec<String>> {
    let v = std::env::var("CUDA_VISIBLE_DEVICES").ok()?;
    Some(v.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect())
}

#[cfg(test)]
mod tests {
    use super::card_env;

    fn env(k: usize, cuda: bool, visible: Option<&[&str]>) -> (String, String) {
        let visible: Option<Vec<String>> = visible.map(|v| v.iter().map(|s| s.to_string()).collect());
        card_env(k, cuda, visible.as_deref()).remove(0)
    }

    #[test]
    fn each_gpu_job_is_given_its_own_card_under_the_sweeps_visible_devices() {
        assert_eq!(env(1, true, None), ("CUDA_VISIBLE_DEVICES".into(), "1".into()));
        // The sweep itself given cards 2 and 5 (or by UUID): job slot 1 is card 5.
        assert_eq!(env(1, true, Some(&["2", "5"])), ("CUDA_VISIBLE_DEVICES".into(), "5".into()));
        assert_eq!(env(0, true, Some(&["GPU-7ae41913"])), ("CUDA_VISIBLE_DEVICES".into(), "GPU-7ae41913".into()));
        // No CUDA driver: nothing reads CUDA_VISIBLE_DEVICES; the adapter is numbered instead.
        assert_eq!(env(3, false, Some(&["0", "1", "2", "3"])), ("CLOTHBENCH_GPU".into(), "3".into()));
    }
}
