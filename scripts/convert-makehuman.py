#!/usr/bin/env python3
"""Converts MakeHuman's CC0 base mesh and default rig into bodies/makehuman/.

Usage: scripts/convert-makehuman.py SOURCE [OUT_DIR]

SOURCE is a checkout of github.com/makehumancommunity/makehuman, or its bare
git directory (the files are then read at HEAD with `git show`). OUT_DIR
defaults to bodies/makehuman. Run once; the output is committed. Needs numpy.

What it writes (all in metres, y up, facing +z, the body's left on +x, feet at
y = 0, 1.75 m tall):
  body.obj    the `body` group of makehuman/data/3dobjs/base.obj, quads split
              into triangles, vertices renumbered in the order the faces first
              use them (the order an OBJ loader gives them)
  rig.json    the default skeleton's joints (head positions: the mean of the
              base mesh's joint-helper vertices, as MakeHuman computes them),
              parents listed before children, and per body vertex at most
              MAX_INFLUENCES (joint, weight) pairs from default_weights.mhw,
              the largest ones, normalised to sum 1
  walk.bvh    a walk cycle for this rig (our own, not MakeHuman's: see
              SOURCE.md), standard BVH: offsets are the rig's head differences,
              rotations about world-aligned joint frames
  SOURCE.md   where each file came from (commit), its licence, what was changed
"""
import json
import math
import os
import subprocess
import sys

import numpy as np

MAX_INFLUENCES = 8
HEIGHT = 1.75
FILES = {
    "obj": "makehuman/data/3dobjs/base.obj",
    "skel": "makehuman/data/rigs/default.mhskel",
    "weights": "makehuman/data/rigs/default_weights.mhw",
}


def reader(source):
    if os.path.isdir(os.path.join(source, "makehuman")):
        commit = subprocess.run(["git", "-C", source, "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip() or "unknown"
        return (lambda rel: open(os.path.join(source, rel), encoding="utf-8").read()), commit
    commit = subprocess.run(["git", "--git-dir", source, "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    return (lambda rel: subprocess.run(["git", "--git-dir", source, "show", f"HEAD:{rel}"], capture_output=True, text=True, check=True).stdout), commit


def parse_obj(text):
    verts, faces, group = [], [], None
    for line in text.splitlines():
        if line.startswith("v "):
            verts.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("g "):
            group = line.split()[1]
        elif line.startswith("f ") and group == "body":
            faces.append([int(tok.split("/")[0]) - 1 for tok in line.split()[1:]])
    return np.array(verts), faces


def walk_frames(fps=30.0, period=1.1):
    """One gait cycle for the default rig: (joint -> (z, x, y) degrees) per frame, and the root's y bob (m).

    Signs for a body facing +z with y up: a rotation about -x swings a hanging
    limb forward. The left leg leads at phase 0; arms swing against the legs.
    """
    n = int(round(period * fps))
    frames = []
    for k in range(n):
        p = 2.0 * math.pi * k / n
        s, c = math.sin(p), math.cos(p)
        def knee(ph):  # flexed in swing (after toe-off), nearly straight in stance
            return 5.0 + 55.0 * max(0.0, math.sin(ph - 0.6)) ** 2
        f = {
            "upperleg01.L": (0.0, -25.0 * s, 0.0),
            "upperleg01.R": (0.0, 25.0 * s, 0.0),
            "lowerleg01.L": (0.0, knee(p + math.pi), 0.0),
            "lowerleg01.R": (0.0, knee(p), 0.0),
            "foot.L": (0.0, -8.0 * math.sin(p + 0.9), 0.0),
            "foot.R": (0.0, 8.0 * math.sin(p + 0.9), 0.0),
            "upperarm01.L": (0.0, 18.0 * s, 0.0),
            "upperarm01.R": (0.0, -18.0 * s, 0.0),
            "lowerarm01.L": (0.0, -15.0 - 8.0 * max(0.0, -s), 0.0),
            "lowerarm01.R": (0.0, -15.0 - 8.0 * max(0.0, s), 0.0),
            "spine03": (0.0, 0.0, 5.0 * s),
            "root": (0.0, 0.0, -4.0 * s),
        }
        bob = 0.012 * math.cos(2.0 * p)
        frames.append((f, bob))
    return frames, 1.0 / fps


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    read, commit = reader(sys.argv[1])
    out = sys.argv[2] if len(sys.argv) > 2 else os.path.join(os.path.dirname(__file__), "..", "bodies", "makehuman")
    os.makedirs(out, exist_ok=True)

    all_verts, quads = parse_obj(read(FILES["obj"]))
    # Renumber the body's vertices in the order its faces first use them.
    order, new_index = [], {}
    for q in quads:
        for v in q:
            if v not in new_index:
                new_index[v] = len(order)
                order.append(v)
    body = all_verts[order]
    lo, hi = body.min(0), body.max(0)
    scale = HEIGHT / (hi[1] - lo[1])
    shift = np.array([-(lo[0] + hi[0]) / 2.0, -lo[1], 0.0])
    to_metres = lambda p: (np.asarray(p) + shift) * scale
    body_m = to_metres(body)
    tris = []
    for q in quads:
        q = [new_index[v] for v in q]
        tris.extend([q[0], q[i], q[i + 1]] for i in range(1, len(q) - 1))

    skel = json.loads(read(FILES["skel"]))
    joint_pos = {k: all_verts[v].mean(0) for k, v in skel["joints"].items()}
    bones = skel["bones"]
    ordered, seen = [], set()
    def visit(name):
        if name in seen:
            return
        parent = bones[name]["parent"]
        if parent:
            visit(parent)
        seen.add(name)
        ordered.append(name)
    for name in sorted(bones):
        visit(name)
    index = {n: i for i, n in enumerate(ordered)}
    joints = [{"name": n, "parent": bones[n]["parent"], "head": [round(float(x), 6) for x in to_metres(joint_pos[bones[n]["head"]])]} for n in ordered]

    raw = json.loads(read(FILES["weights"]))["weights"]
    per_vertex = [[] for _ in order]
    for bone, pairs in raw.items():
        for v, w in pairs:
            if v in new_index and w > 0.0:
                per_vertex[new_index[v]].append((w, index[bone]))
    weights, lost = [], []
    for k, pv in enumerate(per_vertex):
        if not pv:
            sys.exit(f"body vertex {order[k]} has no weight in {FILES['weights']}")
        pv.sort(reverse=True)
        kept = pv[:MAX_INFLUENCES]
        total = sum(w for w, _ in kept)
        lost.append(1.0 - total / sum(w for w, _ in pv))
        weights.append([[j, round(w / total, 5)] for w, j in kept])

    with open(os.path.join(out, "body.obj"), "w") as f:
        f.write(f"# MakeHuman base mesh hm08, group `body` (CC0 1.0, see SOURCE.md), metres, y up, facing +z\n")
        f.write(f"# {len(body_m)} vertices, {len(tris)} triangles; made by scripts/convert-makehuman.py\n")
        for p in body_m:
            f.write(f"v {p[0]:.5f} {p[1]:.5f} {p[2]:.5f}\n")
        for t in tris:
            f.write(f"f {t[0] + 1} {t[1] + 1} {t[2] + 1}\n")
    rig = {
        "description": "MakeHuman default skeleton (CC0 1.0) on body.obj: joint heads in metres, per-vertex weights",
        "mesh": "body.obj",
        "vertex_count": len(body_m),
        "max_influences": MAX_INFLUENCES,
        "joints": joints,
        "weights": weights,
    }
    with open(os.path.join(out, "rig.json"), "w") as f:
        json.dump(rig, f, separators=(",", ":"))

    heads = {j["name"]: np.array(j["head"]) for j in joints}
    frames, frame_time = walk_frames()
    animated = ["root"] + [n for n in ordered if n != "root" and n in frames[0][0]]
    # A BVH hierarchy of the animated joints, each under its nearest animated ancestor.
    def bvh_parent(n):
        p = bones[n]["parent"]
        while p and p not in animated:
            p = bones[p]["parent"]
        return p
    children = {n: [c for c in animated if c != "root" and bvh_parent(c) == n] for n in animated}
    lines = ["HIERARCHY"]
    def emit(n, depth):
        pad = "\t" * depth
        parent = bvh_parent(n) if n != "root" else None
        off = heads[n] - (heads[parent] if parent else 0.0)
        lines.append(f"{pad}{'ROOT' if n == 'root' else 'JOINT'} {n}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}\tOFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        lines.append(f"{pad}\tCHANNELS " + ("6 Xposition Yposition Zposition " if n == "root" else "3 ") + "Zrotation Xrotation Yrotation")
        for c in children[n]:
            emit(c, depth + 1)
        if not children[n]:
            lines.append(f"{pad}\tEnd Site")
            lines.append(f"{pad}\t{{")
            lines.append(f"{pad}\t\tOFFSET 0.000000 -0.050000 0.000000")
            lines.append(f"{pad}\t}}")
        lines.append(f"{pad}}}")
    emit("root", 0)
    flat = []
    def order_of(n):
        flat.append(n)
        for c in children[n]:
            order_of(c)
    order_of("root")
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time:.6f}"]
    for f_, bob in frames:
        vals = []
        for n in flat:
            if n == "root":
                r = heads["root"]
                vals += [r[0], r[1] + bob, r[2]]
            vals += list(f_.get(n, (0.0, 0.0, 0.0)))
        lines.append(" ".join(f"{v:.6f}" for v in vals))
    with open(os.path.join(out, "walk.bvh"), "w") as f:
        f.write("\n".join(lines) + "\n")

    with open(os.path.join(out, "SOURCE.md"), "w") as f:
        f.write(f"""# bodies/makehuman

From github.com/makehumancommunity/makehuman at commit {commit}, converted by
`scripts/convert-makehuman.py` (rerun it on a checkout to remake these files).

| file | from | licence |
|---|---|---|
| body.obj | {FILES['obj']}, group `body` | CC0 1.0 (LICENSE.ASSETS.md of that repository; the file's own header says so) |
| rig.json | {FILES['skel']} and {FILES['weights']} | CC0 1.0 (both files say `"license": "CC0"`) |
| walk.bvh | written by the script (a parametric gait for this rig) | this project's |
| poses.toml | written by hand for this project | this project's |

Changes: the `body` group only ({len(body_m)} vertices, {len(tris)} triangles after
splitting each quad into two), scaled by {scale:.6f} to metres so the body is
{HEIGHT} m tall, centred on x = 0 with its feet at y = 0; joint heads computed as
MakeHuman does (the mean of each joint's helper vertices), through the same
scale; weights cut to the {MAX_INFLUENCES} largest per vertex and normalised
(the weight cut is at most {max(lost) * 100:.1f}% of a vertex's total, {np.mean(lost) * 100:.2f}% on average).

MakeHuman's own walks (data/animations/walks/walk1.bvh) are for its `soft1`
rig, with other joint names and z up, and their .mhanim headers say AGPL3, so
none ships here; walk.bvh is our own.
""")
    print(f"{out}: {len(body_m)} vertices, {len(tris)} triangles, {len(joints)} joints, walk of {len(frames)} frames; scale {scale:.6f}")


if __name__ == "__main__":
    main()
