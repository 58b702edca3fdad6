//! The local executor: a pool of processes, sized to the cores for CPU
//! jobs, and one job at a time per GPU for GPU techniques (each pinned to
//! its card by CUDA_VISIBLE_DEVICES and the wgpu adapter index).

use super::jobs::Job;
use super::results::JobResult;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{mpsc, Arc, Mutex};
use std::time::Instant;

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

/// Runs one job's process to its end.
pub fn run_job(binary: &Path, job: &Job, record_to: Option<&Path>, env: &[(String, String)]) -> JobResult {
    let t0 = Instant::now();
    let mut cmd = Command::new(binary);
    // Piped, a job's stderr is no terminal: it draws no progress bar.
    cmd.args(job.args(record_to));
    for (k, v) in env {
        cmd.env(k, v);
    }
    match cmd.output() {
        Ok(o) => JobResult::of_process(
            job.index,
            o.status.code(),
            &String::from_utf8_lossy(&o.stdout),
            &String::from_utf8_lossy(&o.stderr),
            t0.elapsed().as_secs_f64(),
        ),
        Err(e) => JobResult { index: job.index, exit_code: None, error: format!("cannot start {}: {e}", binary.display()), output: None, wall_s: 0.0 },
    }
}

/// Runs `jobs` with `cpu_workers` CPU jobs and one job per GPU at once;
/// each result goes to `done` as it finishes (in the calling thread); once
/// `done` says stop, no further job starts.
pub fn run(binary: &Path, jobs: Vec<(Job, Option<PathBuf>)>, cpu_workers: usize, mut done: impl FnMut(JobResult) -> bool) {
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
            let (queue, tx, binary) = (queue.clone(), tx.clone(), binary.to_path_buf());
            handles.push(std::thread::spawn(move || loop {
                let Some((job, record)) = queue.lock().unwrap().pop_front() else { break };
                if tx.send(run_job(&binary, &job, record.as_deref(), &env)).is_err() {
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
