#!/usr/bin/env python3
"""A seeded sample of designs from GarmentCode's own generator, for
`clothbench dress` (issue 44): its design space
(assets/design_params/default.yaml) sampled as its pattern_sampler.py
samples it, with the same preliminary checks (assert_param_combinations,
assert_total_length, is_self_intersecting), each garment built on its mean
body (assets/bodies/mean_all.yaml) and written as GarmentCode writes a
specification (`NAME_specification.json`). Trousers go to OUT/apart/ (its
sampler drapes them on the legs-apart body, mean_all_apart), the rest to
OUT/straight/ (mean_all). With --mesh-check, GarmentCode's own mesher
(pygarment.meshgen BoxMesh(...).load(), which needs cgal and libigl from
pip) is run on each and its verdict written to OUT/mesher.csv.

Run from anywhere, GarmentCode checked out beside (github.com/
maria-korosteleva/GarmentCode; pygarment needs pyyaml, numpy<2, scipy,
svgwrite, svgpathtools, matplotlib, psutil and CairoSVG):

    python3 scripts/sample-garmentcode.py --garmentcode ../GarmentCode --count 50 --seed 44 --out designs
    clothbench sweep sweeps/garmentcode-sample.toml --out designs/dressed   # its glob: designs/straight/*.json
"""
import argparse
import csv
import json
import os
import random
import sys
import traceback
from pathlib import Path


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--garmentcode", required=True, type=Path, help="a checkout of GarmentCode")
    ap.add_argument("--count", type=int, default=50, help="designs to write (default 50)")
    ap.add_argument("--seed", type=int, default=44)
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--mesh-check", action="store_true", help="run GarmentCode's BoxMesh on each design")
    args = ap.parse_args()
    gc = args.garmentcode.resolve()
    if not (gc / "pattern_sampler.py").is_file():
        sys.exit(f"--garmentcode: {gc} is not a GarmentCode checkout (no pattern_sampler.py)")
    out = args.out.resolve()
    (out / "straight").mkdir(parents=True, exist_ok=True)
    (out / "apart").mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(gc))
    os.chdir(gc)  # its programs read assets/ by relative path
    import numpy as np
    import pygarment as pyg
    from assets.bodies.body_params import BodyParameters
    from assets.garment_programs.meta_garment import IncorrectElementConfiguration, MetaGarment, TotalLengthError
    from pattern_sampler import assert_param_combinations, has_pants

    random.seed(args.seed)
    np.random.seed(args.seed)
    body = BodyParameters(gc / "assets/bodies/mean_all.yaml")
    sampler = pyg.DesignSampler(gc / "assets/design_params/default.yaml")
    rows, rejected = [], {}
    k = 0
    while k < args.count:
        design = sampler.randomize()
        name = f"design_{args.seed}_{k:03d}"
        try:
            assert_param_combinations(design)
            garment = MetaGarment(name, body, design)
            garment.assert_total_length()
            if garment.is_self_intersecting():
                rejected["self-intersecting outline"] = rejected.get("self-intersecting outline", 0) + 1
                continue
            pattern = garment.assembly()
        except (IncorrectElementConfiguration, TotalLengthError) as e:
            why = "total length exceeds the floor length" if isinstance(e, TotalLengthError) else str(e)
            rejected[why] = rejected.get(why, 0) + 1
            continue
        folder = out / ("apart" if has_pants(design) else "straight")
        spec = folder / f"{name}_specification.json"
        spec.write_text(json.dumps(pattern.spec, indent=2))
        row = {"design": name, "folder": folder.name, "upper": design["meta"]["upper"]["v"], "bottom": design["meta"]["bottom"]["v"], "waistband": design["meta"]["wb"]["v"], "panels": len(pattern.spec["pattern"]["panels"]), "mesher": "", "mesher_reason": ""}
        if args.mesh_check:
            row["mesher"], row["mesher_reason"] = mesh_check(spec)
        rows.append(row)
        print(f"{name}: {row['upper']} / {row['bottom']} / {row['waistband']}, {row['panels']} panels {row['mesher']}", flush=True)
        k += 1
    with open(out / "designs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()) if rows else ["design"])
        w.writeheader()
        w.writerows(rows)
    (out / "sample.json").write_text(json.dumps({"seed": args.seed, "count": args.count, "rejected_while_sampling": rejected, "garmentcode": str(gc)}, indent=2))
    print(f"wrote {len(rows)} designs to {out}/straight and {out}/apart, designs.csv, sample.json (rejected while sampling: {rejected})")


def mesh_check(spec: Path):
    """GarmentCode's own mesher on one specification: ('meshed', '') or ('refused', why)."""
    try:
        from pygarment.meshgen.boxmeshgen import BoxMesh

        BoxMesh(str(spec)).load()
        return "meshed", ""
    except Exception as e:  # its mesher raises many kinds; the reason is the point
        return "refused", f"{type(e).__name__}: {str(e).splitlines()[0][:120] if str(e) else traceback.format_exc().splitlines()[-1]}"


if __name__ == "__main__":
    main()
