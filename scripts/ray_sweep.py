#!/usr/bin/env python3
"""clothbench's Ray driver (`clothbench sweep SPEC --ray ...` runs it).

Every job of a sweep becomes a Ray task that runs the clothbench binary on a
worker, asking num_gpus=1 for a GPU technique and num_cpus=1 for a CPU one,
so a node with eight GPUs runs eight GPU jobs at once and CPU jobs beside
them. Each finished job comes back to this driver and is printed as one
JSON line on stdout; clothbench (on this machine) alone writes the output
directory. The Rust CLI stays the one way to run a job.

Usage: ray_sweep.py JOBS.json  (written by clothbench; see src/app/sweep/ray.rs)
Exit codes: 0 done, 2 bad job file, 3 Ray is not installed in this Python.
"""
import base64
import json
import os
import subprocess
import sys
import time

NO_RAY = 3


def run_once(job, timeout_s):
    """One try of the job's process: its exit code, or the signal that ended it, or the time limit."""
    env = dict(os.environ)
    env.update(job["env"])
    t0 = time.time()
    out = {"exit_code": None, "signal": None, "timed_out": False, "started_unix_s": t0}
    try:
        p = subprocess.run(job["argv"], capture_output=True, text=True, env=env, timeout=timeout_s)
        if p.returncode < 0:
            out["signal"] = -p.returncode
        else:
            out["exit_code"] = p.returncode
        out.update(stdout=p.stdout[-2_000_000:], stderr=p.stderr[-20_000:])
    except subprocess.TimeoutExpired as e:
        text = lambda b: (b.decode(errors="replace") if isinstance(b, bytes) else (b or ""))
        out.update(timed_out=True, timeout_s=timeout_s, stdout=text(e.stdout)[-2_000_000:], stderr=text(e.stderr)[-20_000:])
    except OSError as e:
        out.update(stdout="", stderr=f"cannot start {job['argv'][0]} on {os.uname().nodename}: {e}")
    out["wall_s"] = time.time() - t0
    return out


def run_job(job, retries, retried_exit_codes, timeout_s):
    """The job to a result: a process killed by a signal, or ending with a
    retried exit code (a device or I/O failure), runs again, up to `retries`
    times (clothbench's rule, src/app/sweep/results.rs: JobResult::worth_retrying)."""
    earlier = []
    while True:
        out = run_once(job, timeout_s)
        worth = not out["timed_out"] and (out["signal"] is not None or out["exit_code"] in retried_exit_codes)
        if not worth or len(earlier) >= retries:
            break
        last = (out["stderr"].strip().splitlines() or [""])[-1]
        earlier.append({"exit_code": out["exit_code"], "signal": out["signal"], "error": last, "wall_s": out["wall_s"]})
    out["earlier_tries"] = earlier
    out["index"] = job["index"]
    out["node"] = os.uname().nodename
    record = job.get("record")
    if record and job.get("return_recording") and os.path.isfile(record):
        with open(record, "rb") as f:
            out["recording_b64"] = base64.b64encode(f.read()).decode()
    return out


def failed(index, why):
    """A job that did not run (or whose task Ray lost): its row says why."""
    return {"index": index, "exit_code": None, "not_run": True, "stdout": "", "stderr": why, "wall_s": 0.0}


def main():
    try:
        with open(sys.argv[1]) as f:
            spec = json.load(f)
    except (IndexError, OSError, ValueError) as e:
        print(f"ray_sweep.py: expected the job file clothbench writes: {e}", file=sys.stderr)
        return 2
    try:
        import ray
    except ImportError as e:
        print(f"Python {sys.version.split()[0]} at {sys.executable} has no Ray ({e})", file=sys.stderr)
        return NO_RAY
    kwargs = {"log_to_driver": False}
    if spec["files"] == "working_dir":
        kwargs["runtime_env"] = {"working_dir": spec["root"], "excludes": spec["excludes"]}
    if spec["address"] == "auto":
        # A local instance (or the cluster RAY_ADDRESS names).
        kwargs["include_dashboard"] = False
        if spec.get("num_cpus"):
            kwargs["num_cpus"] = spec["num_cpus"]
        if spec.get("num_gpus") is not None:
            # Declared GPU resources ([ray] gpus): Ray gives each GPU task
            # one of them in CUDA_VISIBLE_DEVICES, cards or not.
            kwargs["num_gpus"] = spec["num_gpus"]
    else:
        kwargs["address"] = spec["address"]
    ray.init(**kwargs)
    gpus = ray.cluster_resources().get("GPU", 0)
    retries = spec.get("retries", 1)
    # A worker or node lost mid-task: Ray runs the task again, up to `retries` times.
    task = ray.remote(max_retries=retries)(run_job)
    policy = (retries, spec.get("retried_exit_codes", []), spec.get("timeout_s"))
    pending = {}
    for job in spec["jobs"]:
        if job["gpu"] and gpus < 1:
            print(json.dumps(failed(job["index"], f"the Ray cluster has no GPU for {job['technique']} (num_gpus=1)")), flush=True)
            continue
        options = {"num_gpus": 1, "num_cpus": 1} if job["gpu"] else {"num_cpus": 1}
        pending[task.options(**options).remote(job, *policy)] = job["index"]
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            index = pending.pop(ref)
            try:
                out = ray.get(ref)
            except Exception as e:  # a worker lost, a task that failed its retries
                out = failed(index, f"the Ray task failed: {e}")
            print(json.dumps(out), flush=True)
    ray.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
