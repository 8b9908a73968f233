"""Ejecta angle Psi0 against D_tar/D_jet: analysed runs against the Euler curve.

Usage: python postprocess/psi0_vs_target_ratio.py RUN_DIR [RUN_DIR ...]
Writes psi0_vs_target_ratio.png in the current directory.
"""

import math
import sys

import numpy as np

from granjet.analysis import plots
from granjet.analysis.pipeline import load_analysis
from granjet.euler import JetImpact
from granjet.rundir.provenance import versions

if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    runs = [load_analysis(d) for d in sys.argv[1:]]
    ratio = [info.target_width / info.jet_width for info, _ in runs]
    r = np.geomspace(0.1, 10, 200)
    euler = [math.degrees(JetImpact(v).ejecta_angle) for v in r]
    ax = plots.series(
        ratio, [[a["psi0_deg"] for _, a in runs]], [[a["psi0_err_deg"] for _, a in runs]],
        xlabel="D_tar / D_jet", ylabel="Psi0 (deg)", title="ejecta angle", labels=["DEM"],
        curve=(r, euler, "Euler"), logx=True)
    print(plots.save(ax, "psi0_vs_target_ratio.png",
                     plots.provenance_line(f"{len(runs)} runs", "-", versions())))
