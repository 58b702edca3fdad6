#!/usr/bin/env python3
"""Writes scenes/patterns/tshirt.svg: a T-shirt's four pieces (front, back,
two sleeves), drawn in millimetres, y down as SVG draws (clothbench reads
them y up). Corners are the path nodes, in the order scenes/tshirt.toml
names them; curves are cubic Beziers. Run it again after changing a number."""
import pathlib

# Body panel (front and back share the outline but the neckline), mm, y up.
HALF_WIDTH = 270.0  # chest half width
UNDERARM = 440.0  # height of the side seam
SHOULDER_OUT = (215.0, 610.0)  # armhole top / shoulder outer corner
NECK = (80.0, 670.0)  # shoulder inner corner at the neck
NECK_DROP = {"front": 90.0, "back": 25.0}  # neckline depth below the neck corners
# Sleeve, mm: cuff width, underarm height, cap height.
SLEEVE_HALF = 175.0
SLEEVE_UNDERARM = 110.0
SLEEVE_CAP = 195.0


def panel(kind):
    hw, ua = HALF_WIDTH, UNDERARM
    (sx, sy), (nx, ny) = SHOULDER_OUT, NECK
    drop = NECK_DROP[kind]
    # Corners 0..7: hem left, hem right, underarm right, shoulder out right,
    # neck right, neck left, shoulder out left, underarm left.
    return [
        ("M", [(-hw, 0)]),
        ("L", [(hw, 0)]),
        ("L", [(hw, ua)]),
        # armhole right: from the underarm in and up to the shoulder
        ("C", [(hw - 45, ua + 20), (sx - 5, sy - 90), (sx, sy)]),
        ("L", [(nx, ny)]),
        # neckline: down and across
        ("C", [(nx - 10, ny - drop), (-nx + 10, ny - drop), (-nx, ny)]),
        ("L", [(-sx, sy)]),
        ("C", [(-sx + 5, sy - 90), (-hw + 45, ua + 20), (-hw, ua)]),
        ("Z", []),
    ]


def sleeve():
    w, ua, cap = SLEEVE_HALF, SLEEVE_UNDERARM, SLEEVE_CAP
    # Corners 0..4: cuff left, cuff right, underarm right, cap top, underarm left.
    return [
        ("M", [(-w + 20, 0)]),
        ("L", [(w - 20, 0)]),
        ("L", [(w, ua)]),
        ("C", [(w - 50, ua + 10), (70, cap), (0, cap)]),
        ("C", [(-70, cap), (-w + 50, ua + 10), (-w, ua)]),
        ("Z", []),
    ]


def path_d(cmds, dx, dy):
    out = []
    for c, pts in cmds:
        out.append(c + " " + " ".join(f"{x + dx:.1f},{-y + dy:.1f}" for x, y in pts))
    return " ".join(out)


pieces = [("front", panel("front"), 300, 720), ("back", panel("back"), 900, 720), ("sleeve_left", sleeve(), 300, 1000), ("sleeve_right", sleeve(), 900, 1000)]
body = "\n".join(f'  <path id="{name}" d="{path_d(cmds, dx, dy)}" fill="none" stroke="black" stroke-width="2"/>' for name, cmds, dx, dy in pieces)
svg = f"""<?xml version="1.0" encoding="UTF-8"?>
<!-- A T-shirt pattern for scenes/tshirt.toml, in millimetres (made by scripts/make-tshirt-svg.py).
     Each path's nodes are the piece's corners, in the order the scene names them. -->
<svg xmlns="http://www.w3.org/2000/svg" width="1200" height="1050" viewBox="0 0 1200 1050">
{body}
</svg>
"""
out = pathlib.Path(__file__).resolve().parent.parent / "scenes" / "patterns" / "tshirt.svg"
out.write_text(svg)
print(out)
