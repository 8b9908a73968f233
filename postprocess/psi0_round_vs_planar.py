"""The cone angle of round jets beside the planar jets' ejecta angle, against D_tar/D_jet
(issue 24): analysed runs of either geometry (their config's jet.geometry says which),
the planar exact Euler solution, the axisymmetric ideal fluid
(granjet.euler.axisymmetric, solved here at a few ratios, ~10 s each) and Clanet's
water-bell fit cos Psi0 = 1 - 0.352 X^2 (J. Fluid Mech. 2001, for X < 1).

Usage: python postprocess/psi0_round_vs_planar.py RUN_DIR [RUN_DIR ...]
Writes psi0_round_vs_planar.png in the current directory.
"""

import math
import sys

import numpy as np

from granjet import config
from granjet.analysis import plots
from granjet.analysis.pipeline import load_analysis
from granjet.euler import JetImpact
from granjet.euler.axisymmetric import solve
from granjet.rundir.provenance import versions

#: the ratios the axisymmetric ideal fluid is solved at for the curve
IDEAL_RATIOS = (0.5, 0.75, 1.0, 1.5, 2.0)

if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    fig, ax = plots.figure(figsize=(6.5, 5.0))
    x = np.linspace(0.4, 2.2, 100)
    ax.plot(x, [math.degrees(JetImpact(v).ejecta_angle) for v in x], "C0-",
            label="planar Euler (exact)")
    ideal = [solve(v, "axisymmetric").psi0_deg for v in IDEAL_RATIOS]
    ax.plot(IDEAL_RATIOS, ideal, "C1o-", label="axisymmetric ideal fluid (boundary integral)")
    xc = x[x <= 1.0]
    ax.plot(xc, np.degrees(np.arccos(1 - 0.352 * xc**2)), "C1:",
            label="Clanet's water bells, cos Psi0 = 1 - 0.352 X^2")
    for run_dir in sys.argv[1:]:
        info, a = load_analysis(run_dir)
        cfg = config.load(f"{run_dir}/config.toml")
        round_ = cfg.axisymmetric
        ax.errorbar(info.target_width / info.jet_width, a["psi0_deg"], a.get("psi0_err_deg"),
                    fmt="s" if round_ else "^", color="C1" if round_ else "C0", mfc="none",
                    label=f"{'round' if round_ else 'planar'} DEM, D_jet = "
                          f"{info.jet_width:g} d")
    handles, labels = ax.get_legend_handles_labels()
    seen = dict(zip(labels, handles))
    ax.legend(seen.values(), seen.keys(), fontsize=7)
    ax.set_xlabel("D_tar / D_jet")
    ax.set_ylabel("Psi0 (deg from the downward axis)")
    print(plots.save(fig, "psi0_round_vs_planar.png",
                     plots.provenance_line(f"{len(sys.argv) - 1} runs", "-", versions())))
