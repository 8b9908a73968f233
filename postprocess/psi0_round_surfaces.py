"""A round jet's Psi0 by the momentum-flux rule (granjet.fields.axisym.flux_sums) through
other closed surfaces than the control box, and without the contact stress across it:
how much the number depends on the surface (it should not where the sheet is free).

Usage: python postprocess/psi0_round_surfaces.py RUN_DIR [RADIUS,DEPTH ...]
(radius and depth of each extra surface in d; default a few around the control box).
Prints Psi0 (deg) and the exit speed (U0) per surface, over the averaging window's dumps.
"""

import math
import sys
from pathlib import Path

import numpy as np

from granjet.analysis import axisymmetric as A
from granjet.analysis.pipeline import load_run_info
from granjet.fields import axisym
from granjet.fields.budget import control_box
from granjet.fields.ejecta import angle_from_sums, speed_from_sums


def main(argv):
    run = Path(argv[0])
    info = load_run_info(run)
    D_tar, D_jet = info.target_width, info.jet_width
    box = control_box(D_tar, D_jet, info.box)
    extra = [tuple(float(v) for v in a.split(",")) for a in argv[1:]] or [
        (box[0], 2 * box[1]), (box[0] + 1, box[1] + 1), (box[0] + 1.5, box[1]),
        (box[0] + 2, box[1] + 2), (box[0] - 1, box[1] - 0.5)]
    surfaces = {"control box": box, **{f"r = {r:g}, depth {d:g}": (r, d, box[2])
                                       for r, d in extra}}
    sums = {k: np.zeros(4) for k in list(surfaces) + ["control box, no contact stress"]}
    for _, path in A.window_files(run, info):
        pos, vel, m, _, _, _, types, virial = A._frame(path)
        for k, c in surfaces.items():
            sums[k] += axisym.flux_sums(pos, vel, m, types, virial, *c).sum(axis=0)
        sums["control box, no contact stress"] += axisym.flux_sums(
            pos, vel, m, types, np.zeros_like(virial), *box).sum(axis=0)
    print(f"{run}: control box (radius, depth, top) = {box} d")
    for k, s in sums.items():
        print(f"{k:32s} Psi0 {math.degrees(angle_from_sums(s)):6.2f} deg, "
              f"exit speed {speed_from_sums(s):.4f} U0")


if __name__ == "__main__":
    main(sys.argv[1:])
