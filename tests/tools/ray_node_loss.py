#!/usr/bin/env python3
"""A Ray cluster of a head and two worker nodes on this machine (one CPU
each, the head none, so each node runs one job at a time); runs
`clothbench sweep SPEC --out OUT --ray ADDRESS`, and removes one worker node
while both run a job. Prints one JSON line: the sweep's exit code and
stderr, and how many jobs were running when the node went.

Usage: ray_node_loss.py CLOTHBENCH SPEC OUT MARKER  (tests/sweep.rs)
"""
import json
import subprocess
import sys
import time

from ray.cluster_utils import Cluster


def running(marker):
    """clothbench job processes whose command line holds `marker`."""
    o = subprocess.run(["pgrep", "-f", marker], capture_output=True, text=True)
    count = 0
    for pid in o.stdout.split():
        try:
            with open(f"/proc/{pid}/comm") as f:
                count += f.read().strip() == "clothbench"
        except OSError:
            pass
    return count


def main():
    binary, spec, out, marker = sys.argv[1:5]
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    nodes = [cluster.add_node(num_cpus=1) for _ in range(2)]
    cluster.wait_for_nodes()
    sweep = subprocess.Popen([binary, "sweep", spec, "--out", out, "--ray", cluster.address], stderr=subprocess.PIPE, text=True)
    busy = 0
    t0 = time.time()
    while time.time() - t0 < 120 and sweep.poll() is None:
        busy = running(marker)
        if busy >= 2:
            break
        time.sleep(0.05)
    if busy >= 2:
        cluster.remove_node(nodes[1], allow_graceful=False)
    _, err = sweep.communicate(timeout=600)
    print(json.dumps({"exit_code": sweep.returncode, "stderr": err, "running_at_removal": busy}))
    cluster.shutdown()


if __name__ == "__main__":
    main()
